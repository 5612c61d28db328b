//! Safe under faults (issue 14): the fault plans under which the reference controllers
//! once crossed on red or never finished (`fleets/faults/safety/`), run through the
//! real binaries. Every run must exit 0 with no collision, no red-light violation, no
//! gap below d_safe and every trip finished.
//!
//! One test per row of the table; what fixed each is in `vehicle::envelope`
//! (red unless proven green, by SPaT or camera; the radar rule on the actuator's
//! delay line) and `vehicle::coop` (no lane change on a deaf radio, nor past the
//! line).

use std::path::{Path, PathBuf};
use std::time::Duration;

use integration::*;

const LIMIT: Duration = Duration::from_secs(900);
/// d_safe of every fleet here (`vehicle_defaults.d_safe_m`).
const D_SAFE_M: f64 = 2.0;

fn safety_plan(name: &str) -> PathBuf {
    repo_root().join("fleets/faults/safety").join(name)
}

fn paper() -> PathBuf {
    repo_root().join("fleets/paper.toml")
}

/// A generated 40-car, 3-lane fleet (`plant fleet gen --cars 40 --lanes 3 --seed 1`).
fn gen40(dir: &Path) -> PathBuf {
    let args = ["--cars", "40", "--lanes", "3", "--seed", "1"];
    generated_fleet(dir, "gen40.toml", &args)
}

/// Run `fleet` under `faults` and hold the run to the safety bar.
fn assert_safe(fleet: &Path, faults: &Path, policy: &str, seed: u64) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.mcap");
    let o = run_under_faults(fleet, faults, policy, seed, &out, LIMIT);
    let case = format!(
        "{} under {}, {policy}, seed {seed}",
        fleet.display(),
        faults.display()
    );
    assert!(
        o.status.success(),
        "{case}: exit {:?}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    let m = metrics_json(&out);
    let t = &m["totals"];
    let cars = m["vehicles"].as_array().unwrap().len() as u64;
    assert_eq!(t["collisions"], 0, "{case}: {t}");
    assert_eq!(t["red_light_violations"], 0, "{case}: {t}");
    assert_eq!(t["finished"].as_u64(), Some(cars), "{case}: {t}");
    let gap = t["min_gap_m"].as_f64().unwrap_or(f64::INFINITY);
    assert!(gap >= D_SAFE_M, "{case}: min gap {gap} m");
}

#[test]
fn a_silent_leader_crosses_on_green_by_its_camera_coop() {
    assert_safe(&paper(), &safety_plan("leader-silent.toml"), "coop", 0);
}

#[test]
fn a_silent_leader_crosses_on_green_by_its_camera_ego() {
    assert_safe(&paper(), &safety_plan("leader-silent.toml"), "ego", 0);
}

#[test]
fn a_silent_leader_of_a_generated_fleet_crosses_on_green() {
    let dir = tempfile::tempdir().unwrap();
    assert_safe(
        &gen40(dir.path()),
        &safety_plan("leader-silent.toml"),
        "coop",
        0,
    );
}

#[test]
fn bursts_of_two_seconds_cost_throughput_not_safety() {
    let dir = tempfile::tempdir().unwrap();
    let fleet = gen40(dir.path());
    for seed in [0, 1] {
        assert_safe(&fleet, &safety_plan("bursts-2s-50pct.toml"), "coop", seed);
    }
}

#[test]
fn without_v2v_the_strings_keep_d_safe_by_radar() {
    for seed in [0, 1, 2] {
        assert_safe(&paper(), &safety_plan("v2v-down.toml"), "coop", seed);
    }
}

#[test]
fn seventy_percent_loss_on_a_generated_fleet_finishes_every_trip() {
    let dir = tempfile::tempdir().unwrap();
    assert_safe(&gen40(dir.path()), &safety_plan("iid-70.toml"), "coop", 1);
}

#[test]
fn a_50_m_range_costs_throughput_not_safety_coop() {
    assert_safe(&paper(), &safety_plan("range-50m.toml"), "coop", 0);
}

#[test]
fn a_50_m_range_costs_throughput_not_safety_ego() {
    assert_safe(&paper(), &safety_plan("range-50m.toml"), "ego", 0);
}

#[test]
fn ninety_percent_loss_costs_throughput_not_safety_coop() {
    assert_safe(&paper(), &safety_plan("iid-90.toml"), "coop", 0);
}

#[test]
fn ninety_percent_loss_costs_throughput_not_safety_ego() {
    assert_safe(&paper(), &safety_plan("iid-90.toml"), "ego", 0);
}

/// A run that cannot finish says so: at its sim-time limit (`--max-sim-s`, here
/// 150 s; no `--duration` asked for) with a trip unfinished, a `trip_unfinished` event per car still on the road, a
/// warning in the table and exit 3, the recording and its manifest complete.
#[test]
fn a_run_that_cannot_finish_exits_3_and_names_the_cars() {
    let dir = tempfile::tempdir().unwrap();
    // Three cars 6-7 km apart in one lane: the last is 13 km out, far more than
    // 150 s at the speed limit.
    let args = [
        "--cars",
        "3",
        "--lanes",
        "1",
        "--seed",
        "1",
        "--gap-m",
        "6000,7000",
    ];
    let fleet = generated_fleet(dir.path(), "far.toml", &args);
    let out = dir.path().join("far.mcap");
    let mut c = plant();
    c.arg("run")
        .arg(&fleet)
        .args(["--policy", "ego", "--quiet", "--max-sim-s", "150", "--out"])
        .arg(&out);
    let o = run_with_timeout(c, LIMIT);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert_eq!(o.status.code(), Some(3), "{stdout}\n{stderr}");
    assert!(stderr.contains("unfinished at the 150 s limit"), "{stderr}");
    assert!(stderr.contains("--max-sim-s"), "{stderr}");
    assert!((m_sim_s(&out) - 150.0).abs() < 0.02, "{}", m_sim_s(&out));
    assert!(stdout.contains("WARNING:"), "{stdout}");
    let m = metrics_json(&out);
    let unfinished = m["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|v| v["finished"] == false)
        .count();
    assert!(unfinished >= 1, "{}", m["totals"]);
    // The means per car are over the finished trips (an unfinished trip's energy is
    // a part of a trip), and the table says so.
    let finished: Vec<f64> = m["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|v| v["finished"] == true)
        .map(|v| v["energy_kj"].as_f64().unwrap())
        .collect();
    assert!(!finished.is_empty(), "{}", m["totals"]);
    let mean = finished.iter().sum::<f64>() / finished.len() as f64;
    assert!(
        (m["totals"]["energy_kj"].as_f64().unwrap() - mean).abs() < 1e-6,
        "{}",
        m["totals"]
    );
    assert!(
        stdout.contains(&format!("per car (the {} finished trips)", finished.len())),
        "{stdout}"
    );
    let mut c = plant();
    c.args(["inspect", "summary", "--json"]).arg(&out);
    let s: serde_json::Value = serde_json::from_slice(&run_with_timeout(c, LIMIT).stdout).unwrap();
    assert_eq!(s["complete"], true, "{s}");
    assert_eq!(
        s["events"]["trip_unfinished"].as_u64(),
        Some(unfinished as u64),
        "{s}"
    );
    assert!(manifest(&out)["processes"].is_array());
}

/// The sim time a recording's metrics give.
fn m_sim_s(out: &std::path::Path) -> f64 {
    metrics_json(out)["sim_duration_s"].as_f64().unwrap()
}
