//! The fault grid (issue 14, point 3): fault kinds x policies x fleets, every run
//! through the real binaries, every run held to the safety bar: exit 0, no collision,
//! no red-light violation, no gap below d_safe, every trip finished, and every car
//! across the line by the bound [`trip_bound_s`] derives.
//!
//! Point 6 as well: where both policies run, Coop-EAD gets at least as many cars
//! through the first green as Ego-EAD under every fault but those [`MayTrail`] names
//! with the reason.
//!
//! Sized for CI (about 50 runs). `V2X_FAULT_GRID_SEEDS=K` runs every cell for seeds
//! 0..K instead of seed 0 alone (the long version in BENCHMARKS.md).

use std::path::{Path, PathBuf};
use std::time::Duration;

use integration::*;
use serde_json::Value;
use shared::fleet::Fleet;

const LIMIT: Duration = Duration::from_secs(900);

/// The fault kinds of the grid, each a fault plan of its own.
const PLANS: [(&str, &str); 12] = [
    ("iid-50", "[loss]\np = 0.5\n"),
    ("iid-90", "[loss]\np = 0.9\n"),
    // Gilbert-Elliott with p = r: 50 % long-run loss, mean burst 1/r messages of
    // 0.1 s each.
    ("burst-0.5s", "[burst]\np = 0.2\nr = 0.2\n"),
    ("burst-3s", "[burst]\np = 0.0333\nr = 0.0333\n"),
    ("latency-1s", "[latency]\nfixed_ms = 1000.0\n"),
    (
        "jitter",
        "[latency]\nfixed_ms = 100.0\njitter = \"uniform\"\njitter_ms = 300.0\n",
    ),
    (
        "range-50m",
        "[range]\ncutoff_v2v_m = 50.0\ncutoff_v2i_m = 50.0\n",
    ),
    (
        "rsu-down-early",
        "[[scheduled]]\nkind = \"rsu_down\"\nfrom_s = 0.0\nto_s = 10.0\n",
    ),
    (
        "rsu-down-at-green",
        "[[scheduled]]\nkind = \"rsu_down\"\nfrom_s = 22.0\nto_s = 32.0\n",
    ),
    (
        "leader-silent",
        "[[scheduled]]\nkind = \"radio_silent\"\ncar = 1\n",
    ),
    ("v2v-down", "[[scheduled]]\nkind = \"v2v_down\"\n"),
    (
        "gps",
        "[[scheduled]]\nkind = \"gps_error\"\ncar = 2\nbias_m = 3.0\nnoise_m = 1.0\n\n\
         [[scheduled]]\nkind = \"gps_error\"\ncar = 3\nbias_m = -3.0\nnoise_m = 1.0\n",
    ),
];

/// The plans run on the generated and stress fleets (the paper fleet runs them all).
const HARD: [&str; 6] = [
    "iid-90",
    "burst-3s",
    "range-50m",
    "rsu-down-at-green",
    "leader-silent",
    "v2v-down",
];

fn seeds() -> u64 {
    std::env::var("V2X_FAULT_GRID_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
}

fn write_plans(dir: &Path) -> Vec<(&'static str, PathBuf)> {
    PLANS
        .iter()
        .map(|(name, text)| {
            let path = dir.join(format!("{name}.toml"));
            std::fs::write(&path, text).unwrap();
            (*name, path)
        })
        .collect()
}

/// The latest a car may cross the line (s): it reaches the line by its start distance
/// at its start speed (at least 1 m/s), and every green lets at least the first
/// waiting car of each lane through. So it waits at most a cycle per car ahead of it
/// in its lane, or, where cars change lanes, per `lanes` cars ahead of it in all of
/// them (whichever is more), plus one for the green it arrives in and one for its own
/// lane change.
fn trip_bound_s(fleet: &Fleet, i: usize) -> f64 {
    let c = &fleet.cars[i];
    let closer = |same_lane: bool| {
        fleet
            .cars
            .iter()
            .filter(|o| o.distance_m < c.distance_m && (!same_lane || o.lane == c.lane))
            .count()
    };
    let lanes = fleet.road.lanes.len();
    let ahead = closer(true).max(closer(false).div_ceil(lanes));
    let cycle = fleet.signal().cycle_s();
    c.distance_m / c.speed_mps.max(1.0) + (ahead as f64 + 2.0) * cycle
}

/// What a run of the grid gave: what in it falls short of the bar (empty: safe), and
/// how many cars crossed in the first green.
struct Cell {
    bad: Vec<String>,
    first_green: u64,
}

/// One run, held to the bar.
fn run_cell(fleet_path: &Path, plan: &Path, policy: &str, seed: u64, out: &Path) -> Cell {
    let fleet = Fleet::from_file(fleet_path).unwrap_or_else(|e| panic!("{e}"));
    let o = run_under_faults(fleet_path, plan, policy, seed, out, LIMIT);
    if !o.status.success() {
        return Cell {
            bad: vec![format!(
                "exit {:?}: {}",
                o.status.code(),
                String::from_utf8_lossy(&o.stderr).trim()
            )],
            first_green: 0,
        };
    }
    let m = metrics_json(out);
    let t = &m["totals"];
    let mut bad = Vec::new();
    for (key, want) in [("collisions", 0), ("red_light_violations", 0)] {
        if t[key] != want {
            bad.push(format!("{key} {}", t[key]));
        }
    }
    let d_safe = fleet.defaults.d_safe_m;
    if let Some(g) = t["min_gap_m"].as_f64().filter(|g| *g < d_safe) {
        bad.push(format!("min gap {g:.2} m"));
    }
    let vehicles: &[Value] = m["vehicles"].as_array().map_or(&[], |v| v);
    for (i, v) in vehicles.iter().enumerate() {
        let bound = trip_bound_s(&fleet, i);
        match v["cross_time_s"].as_f64() {
            _ if v["finished"] != true => bad.push(format!("car {} unfinished", v["id"])),
            Some(t) if t > bound => bad.push(format!(
                "car {} crossed at {t:.1} s, bound {bound:.1} s",
                v["id"]
            )),
            _ => {}
        }
    }
    Cell {
        bad,
        first_green: t["crossed_first_green"].as_u64().unwrap_or(0),
    }
}

/// Where degraded Coop-EAD may get fewer cars through the first green than Ego-EAD
/// under the same fault (issue 14, point 6), and why. Everywhere else the grid holds
/// it to at least Ego-EAD's count.
struct MayTrail(&'static [(&'static str, &'static str)]);

/// Bursts of loss: each burst costs the cars their plan's references for seconds,
/// the RSU replans as they slip, and strings re-form at every plan (gen40 iid-90,
/// seed 0: 25 plans before 30 s). Ego-EAD's cars, planned by nobody, lose nothing.
const CHURN: &str = "plan churn under heavy or bursty loss";
/// A 50 m range gives a car its plan 3-4 s before the line, and every car entering
/// range replans the whole approach: the strings never settle.
const LATE_PLANS: &str = "plans heard only in the last 50 m";

/// Every plan of `plans` on `fleet` under `policies`, for every seed; panics naming
/// every unsafe run, and, where both policies run, every plan under which Coop-EAD
/// got fewer cars through the first green than Ego-EAD (summed over the seeds)
/// unless `may_trail` names it. Prints the cars through the first green per plan
/// and policy.
fn grid(fleet: &Path, plans: &[&str], policies: &[&str], may_trail: &MayTrail) {
    let dir = tempfile::tempdir().unwrap();
    let files = write_plans(dir.path());
    let mut unsafe_runs = Vec::new();
    let mut runs = 0;
    let mut table = String::new();
    let mut trailing = Vec::new();
    for (name, plan) in files.iter().filter(|(n, _)| plans.contains(n)) {
        table.push_str(&format!("  {name:<18}"));
        let mut sums = Vec::new();
        for policy in policies {
            let mut first_green = 0;
            for seed in 0..seeds() {
                let out = dir.path().join(format!("{name}-{policy}-{seed}.mcap"));
                let cell = run_cell(fleet, plan, policy, seed, &out);
                runs += 1;
                first_green += cell.first_green;
                if !cell.bad.is_empty() {
                    let why = cell.bad.join("; ");
                    unsafe_runs.push(format!("{name} {policy} seed {seed}: {why}"));
                }
                // The recordings are big; the verdict is all the grid keeps.
                let _ = std::fs::remove_file(&out);
            }
            table.push_str(&format!(" {policy} {first_green:>4}"));
            sums.push((*policy, first_green));
        }
        let of = |p: &str| sums.iter().find(|s| s.0 == p).map(|s| s.1);
        if let (Some(ego), Some(coop)) = (of("ego"), of("coop"))
            && coop < ego
        {
            match may_trail.0.iter().find(|(n, _)| n == name) {
                Some((_, why)) => table.push_str(&format!("  (may trail: {why})")),
                None => trailing.push(format!("{name}: coop {coop} < ego {ego}")),
            }
        }
        table.push('\n');
    }
    eprintln!(
        "{}: {runs} runs, {} unsafe; cars through the first green:\n{table}",
        fleet.display(),
        unsafe_runs.len()
    );
    assert!(
        unsafe_runs.is_empty(),
        "{} of {runs} runs on {} fall short:\n{}",
        unsafe_runs.len(),
        fleet.display(),
        unsafe_runs.join("\n")
    );
    assert!(
        trailing.is_empty(),
        "degraded Coop-EAD got fewer cars through the first green than Ego-EAD on {}:\n{}",
        fleet.display(),
        trailing.join("\n")
    );
}

fn all_plans() -> Vec<&'static str> {
    PLANS.iter().map(|(n, _)| *n).collect()
}

#[test]
fn the_paper_fleet_is_safe_under_every_fault_kind() {
    grid(
        &repo_root().join("fleets/paper.toml"),
        &all_plans(),
        &["ego", "coop"],
        &MayTrail(&[
            ("burst-0.5s", CHURN),
            ("burst-3s", CHURN),
            ("range-50m", LATE_PLANS),
        ]),
    );
}

#[test]
fn a_generated_three_lane_fleet_is_safe_under_the_hard_faults() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["--cars", "40", "--lanes", "3", "--seed", "1"];
    let fleet = generated_fleet(dir.path(), "gen40.toml", &args);
    // range-50m: since Ego-EAD stopped restarting its ramp on every slip of its
    // target (792998a) it gets 21 cars through here, Coop-EAD 18.
    let trail = MayTrail(&[
        ("iid-90", CHURN),
        ("burst-3s", CHURN),
        ("range-50m", LATE_PLANS),
    ]);
    grid(&fleet, &HARD, &["ego", "coop"], &trail);
}

#[test]
fn slow_cars_ahead_of_fast_ones_stay_safe_under_the_hard_faults() {
    grid(
        &repo_root().join("fleets/stress/slow-leader-mid-3-lanes.toml"),
        &HARD,
        &["coop"],
        &MayTrail(&[]),
    );
}

#[test]
fn bunched_arrivals_stay_safe_under_the_hard_faults() {
    grid(
        &repo_root().join("fleets/stress/fast-far-slow-near.toml"),
        &HARD,
        &["coop"],
        &MayTrail(&[]),
    );
}
