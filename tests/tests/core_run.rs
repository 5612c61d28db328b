//! The Core issue's acceptance, on the real binaries: the paper fleet under Ego-EAD
//! runs as 18 OS processes over iceoryx2, records an MCAP file, reproduces the
//! paper's Ego-EAD result, is deterministic, and leaves nothing behind.

use std::collections::BTreeSet;
use std::time::Duration;

use integration::*;

const LIMIT: Duration = Duration::from_secs(300);

fn run_paper_ego(out: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let mut c = plant();
    c.args(["run", "--policy", "ego", "--quiet", "--out"])
        .arg(out)
        .args(extra);
    let o = run_with_timeout(c, LIMIT);
    assert!(
        o.status.success(),
        "plant run failed ({:?})\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

#[test]
// The Core acceptance, read top to bottom: one run, every point asserted on it.
#[allow(clippy::too_many_lines)]
fn paper_fleet_under_ego_ead_reproduces_the_paper_and_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    let b = dir.path().join("b.mcap");
    let out_a = run_paper_ego(&a, &[]);
    let out_b = run_paper_ego(&b, &["--json"]);

    // Determinism: same fleet, seed and policy give the same bytes.
    let bytes_a = std::fs::read(&a).unwrap();
    assert!(bytes_a.len() > 1000);
    assert!(bytes_a == std::fs::read(&b).unwrap(), "two runs differ");

    // 18 separate OS processes: plant, RSU, 16 vehicles, all distinct PIDs.
    let m = manifest(&a);
    let procs = m["processes"].as_array().unwrap();
    let pids: BTreeSet<u64> = procs.iter().map(|p| p["pid"].as_u64().unwrap()).collect();
    assert_eq!(procs.len(), 18);
    assert_eq!(pids.len(), 18, "PIDs not distinct: {procs:?}");
    assert_eq!(m["transport"], "iceoryx2 ipc");
    // The manifest says how fast the loop ran and how far the recorder fell behind.
    assert!(m["loop"]["sim_s_per_wall_s"].as_f64().unwrap() > 0.0, "{m}");
    assert_eq!(m["loop"]["ticks"], 7790, "{m}");
    let rec = &m["recorder"];
    assert!(rec["max_batches_queued"].as_u64().unwrap() <= rec["batches"].as_u64().unwrap());
    assert!(rec["loop_waited_s"].as_f64().unwrap() >= 0.0, "{m}");
    // None of them is left running, and no shared-memory file of the run remains.
    for p in &pids {
        assert!(!process_alive(*p as u32), "process {p} still alive");
    }
    let plant_pid = procs[0]["pid"].as_u64().unwrap() as u32;
    assert!(
        shm_entries_of(plant_pid).is_empty(),
        "{:?}",
        shm_entries_of(plant_pid)
    );

    let j = metrics_json(&a);
    // `run --json`: stdout is one JSON object, the metrics and where the files are.
    let jb: serde_json::Value = serde_json::from_slice(&out_b.stdout).expect("run --json");
    assert_eq!(jb["metrics"], j);
    assert_eq!(jb["recording"], b.display().to_string());
    assert!(
        jb["processes"].as_str().unwrap().ends_with(".run.json"),
        "{jb}"
    );
    assert_eq!(j["policy"], "ego");
    let t = &j["totals"];
    assert_eq!(t["collisions"], 0);
    assert_eq!(t["red_light_violations"], 0);
    assert_eq!(t["crossed_first_green"], 10, "{t}");
    assert!(t["min_gap_m"].as_f64().unwrap() >= 2.0, "{t}");
    assert!(t["max_speed_mps"].as_f64().unwrap() <= 17.88 + 1e-9, "{t}");
    assert!(
        t["max_abs_accel_mps2"].as_f64().unwrap() <= 3.5 + 1e-9,
        "{t}"
    );
    assert_eq!(t["finished"], 16);

    // Table III: cluster 1 is cars 1, 2, 3, 6, 8 (lane a) and 4, 5, 7, 10, 11 (lane b).
    let first: BTreeSet<u64> = [1, 2, 3, 6, 8, 4, 5, 7, 10, 11].into();
    for v in j["vehicles"].as_array().unwrap() {
        let id = v["id"].as_u64().unwrap();
        let want = if first.contains(&id) { 0 } else { 1 };
        assert_eq!(v["green_index"], want, "car {id}: {v}");
    }
    // Every BSM, SPaT and MAP was decided at every receiver and delivered.
    let ch = &j["channel"];
    // 16 cars at 10 Hz for about 55 s each, plus SPaT at 10 Hz and MAP at 1 Hz.
    assert!(ch["sent"].as_u64().unwrap() > 8000, "{ch}");
    assert_eq!(ch["delivered"], ch["receptions"]);
    assert_eq!(ch["delivery_ratio"], 1.0);

    // A car whose trip ended left the lockstep: its process exited on its own (no
    // node failure) and nothing of it was recorded after the tick it learned it.
    let bytes = std::fs::read(&a).unwrap();
    let (mut finished_ns, mut last_sensed_ns, mut clock_end_ns) = (
        std::collections::BTreeMap::new(),
        std::collections::BTreeMap::new(),
        0u64,
    );
    for m in mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
    {
        let t = m.channel.topic.as_str();
        if t == "/clock" {
            clock_end_ns = clock_end_ns.max(m.log_time);
        } else if t == "/plant/events" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            assert_ne!(v["kind"], "node_failed", "{v}");
            if v["kind"] == "trip_finished" {
                finished_ns.insert(v["car"].as_u64().unwrap(), m.log_time);
            }
        } else if let Some(id) = t
            .strip_prefix("/vehicle/")
            .and_then(|r| r.strip_suffix("/sensed"))
        {
            let e = last_sensed_ns
                .entry(id.parse::<u64>().unwrap())
                .or_insert(0);
            *e = (*e).max(m.log_time);
        }
    }
    assert_eq!(finished_ns.len(), 16);
    for (car, done_ns) in &finished_ns {
        // Finished in the step after tick k; sensed as finished at k + 1, the last
        // (but the last car's trip ends the run).
        let want = if *done_ns == clock_end_ns {
            *done_ns
        } else {
            done_ns + 10_000_000
        };
        assert_eq!(last_sensed_ns[car], want, "car {car}");
    }
    let first_done = finished_ns.values().min().unwrap();
    assert!(
        clock_end_ns > first_done + 10_000_000_000,
        "the run went on without them"
    );

    // The run printed the same numbers `inspect metrics` computes from the file.
    let printed = String::from_utf8_lossy(&out_a.stdout);
    for v in j["vehicles"].as_array().unwrap() {
        let id = v["id"].as_u64().unwrap();
        let cross = format!("{:.2}", v["cross_time_s"].as_f64().unwrap());
        let row = printed
            .lines()
            .find(|l| l.split_whitespace().next() == Some(&id.to_string()))
            .unwrap_or_else(|| panic!("no row for car {id} in\n{printed}"));
        assert!(
            row.contains(&cross),
            "car {id}: printed `{row}`, metrics say {cross}"
        );
    }
    assert!(printed.contains("first green: 10 cars"), "{printed}");
    assert!(printed.contains(&format!("recording: {}", a.display())));
}

/// SIGINT or SIGTERM to the plant: the run stops cleanly with 128 + the signal.
fn signal_stops_the_run_cleanly_with_a_valid_recording(sig: i32) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("int.mcap");
    let mut c = plant();
    c.args(["run", "--quiet", "--out"]).arg(&out);
    c.stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped());
    let mut child = c.spawn().unwrap();
    let pid = child.id();
    // Into the lockstep loop: the recording is opened after start-up; the run takes
    // about 3 s, so 0.5 s later it is mid-run.
    let started = std::time::Instant::now();
    while !out.exists() {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the run never started"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: kill(2) takes plain integers and touches no memory of ours.
    unsafe { libc::kill(pid as i32, sig) };
    let start = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "plant did not stop on signal {sig}"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(128 + sig));
    let j = metrics_json(&out);
    assert!(j["sim_duration_s"].as_f64().unwrap() > 0.0);
    let m = manifest(&out);
    for p in m["processes"].as_array().unwrap() {
        assert!(
            !process_alive(p["pid"].as_u64().unwrap() as u32),
            "{p} still alive"
        );
    }
    assert!(shm_entries_of(pid).is_empty(), "{:?}", shm_entries_of(pid));
}

#[test]
fn sigint_stops_the_run_cleanly_with_a_valid_recording() {
    signal_stops_the_run_cleanly_with_a_valid_recording(libc::SIGINT);
}

#[test]
fn sigterm_stops_the_run_cleanly_with_a_valid_recording() {
    signal_stops_the_run_cleanly_with_a_valid_recording(libc::SIGTERM);
}

/// A car that starts standing, 200 m before the line (issue 21): under both policies
/// it drives off, crosses in the first green without stopping, and ends its trip.
/// (Before, it planned to depart at its entry speed of 0 m/s, which no profile can,
/// and stood still until the sim-time limit.)
#[test]
fn a_car_that_starts_standing_drives_off_and_crosses_in_the_first_green() {
    let dir = tempfile::tempdir().unwrap();
    let paper = std::fs::read_to_string(repo_root().join("fleets/paper.toml")).unwrap();
    let head = &paper[..paper.find("[[car]]").unwrap()];
    let fleet = dir.path().join("standing.toml");
    std::fs::write(
        &fleet,
        format!("{head}[[car]]\nid = 1\nlane = \"a\"\nspeed_mps = 0.0\ndistance_m = 200.0\n"),
    )
    .unwrap();
    for policy in ["ego", "coop"] {
        let out = dir.path().join(format!("{policy}.mcap"));
        let mut c = plant();
        c.arg("run")
            .arg(&fleet)
            .args(["--quiet", "--policy", policy, "--max-sim-s", "120", "--out"])
            .arg(&out);
        let o = run_with_timeout(c, std::time::Duration::from_secs(300));
        assert!(
            o.status.success(),
            "{policy}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let m = metrics_json(&out);
        let car = &m["vehicles"][0];
        assert_eq!(car["green_index"], 0, "{policy}: {car}");
        assert_eq!(car["stops"], 0, "{policy}: {car}");
        assert_eq!(m["totals"]["unfinished"], 0, "{policy}");
        assert_eq!(m["totals"]["red_light_violations"], 0, "{policy}");
    }
}

/// A rebuild while a run goes on (its binaries replaced by new files under it) does
/// not fail the run: the manifest's build id is taken when the run starts, the
/// plant's own from its running image. (Before, the corridor cross-check failed at its
/// end with "reading .../plant (deleted) for the build id" after a `cargo build`.)
#[test]
fn replacing_the_binaries_during_a_run_does_not_fail_it() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let bin = dir.path().join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    for b in ["plant", "rsu", "vehicle"] {
        std::fs::copy(bin_dir().join(b), bin.join(b)).unwrap();
    }
    let run = |out: &std::path::Path| {
        let mut c = std::process::Command::new(bin.join("plant"));
        c.current_dir(repo_root())
            .args(["run", "--quiet", "--policy", "ego", "--out"])
            .arg(out)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped());
        c
    };
    let first = dir.path().join("first.mcap");
    let child = run(&first).spawn().unwrap();
    wait_for_recording(&first, 200_000);
    // What a rebuild does: a new file of the same name (here the same bytes).
    for b in ["plant", "rsu", "vehicle"] {
        let fresh = bin.join(format!("{b}.new"));
        std::fs::copy(bin.join(b), &fresh).unwrap();
        std::fs::rename(&fresh, bin.join(b)).unwrap();
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let second = dir.path().join("second.mcap");
    let o = run_with_timeout(run(&second), LIMIT);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let id = |m: &std::path::Path| manifest(m)["build"].as_str().unwrap().to_string();
    assert_eq!(id(&first).len(), 16);
    assert_eq!(id(&first), id(&second), "the same bytes, the same build");
}

/// A bunched generated fleet (fronts 10-12 m apart, the tightest `fleet gen` takes):
/// under both policies no collision and no gap below d_safe. (A generated pair 5.3 m
/// apart closing at 2.7 m/s collided at 2.2 s under Ego-EAD, braking at its jerk bound
/// from the first tick: a start no brake could save, now slowed by the generator and
/// refused in a fleet file.)
#[test]
fn a_bunched_fleet_runs_without_a_collision_under_both_policies() {
    let dir = tempfile::tempdir().unwrap();
    let fleet = generated_fleet(
        dir.path(),
        "bunched.toml",
        &[
            "--cars", "16", "--lanes", "2", "--gap-m", "10,14", "--seed", "3",
        ],
    );
    for policy in ["ego", "coop"] {
        let out = dir.path().join(format!("{policy}.mcap"));
        let mut c = plant();
        c.arg("run")
            .arg(&fleet)
            .args(["--quiet", "--policy", policy, "--out"])
            .arg(&out);
        let o = run_with_timeout(c, LIMIT);
        assert!(
            o.status.success(),
            "{policy}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let totals = &metrics_json(&out)["totals"];
        assert_eq!(totals["collisions"], 0, "{policy}: {totals}");
        let min_gap = totals["min_gap_m"].as_f64().unwrap();
        assert!(min_gap >= 2.0, "{policy}: min gap {min_gap} m");
    }
}

/// A lone slow car, green from t = 0 (issue 21): at 5 m/s, 200 m out, it can cross
/// at about 13.3 s and under Ego-EAD does, within a second. (Before, Ego-EAD
/// replanned on every 0.01 s slip of its earliest arrival, restarting its ramp each
/// tick, and crossed at 30.1 s.) Coop-EAD's leader still finds no profile for a slot
/// before its own earliest arrival, holds its 5 m/s and crosses at 40 s: driving it
/// to its earliest arrival instead fixed this car but cost the arterial 15 % of
/// travel time (139 s to 160 s per trip), so the RSU's slots must become ones the
/// car can keep first (issue 21, open).
#[test]
fn a_slow_car_speeds_up_to_its_earliest_arrival_under_ego_ead() {
    let dir = tempfile::tempdir().unwrap();
    let paper = std::fs::read_to_string(repo_root().join("fleets/paper.toml")).unwrap();
    let head = &paper[..paper.find("[[car]]").unwrap()];
    let head = head.replace(
        "    { state = \"red\", duration_s = 27.0 },\n    { state = \"green\", duration_s = 8.0 },\n    { state = \"yellow\", duration_s = 2.0 },",
        "    { state = \"green\", duration_s = 60.0 },\n    { state = \"yellow\", duration_s = 3.0 },\n    { state = \"red\", duration_s = 30.0 },",
    );
    assert!(
        head.contains("duration_s = 60.0"),
        "the paper's signal plan moved"
    );
    let fleet = dir.path().join("slow.toml");
    std::fs::write(
        &fleet,
        format!("{head}[[car]]\nid = 1\nlane = \"a\"\nspeed_mps = 5.0\ndistance_m = 200.0\n"),
    )
    .unwrap();
    let out = dir.path().join("ego.mcap");
    let mut c = plant();
    c.arg("run")
        .arg(&fleet)
        .args(["--quiet", "--policy", "ego", "--out"])
        .arg(&out);
    let o = run_with_timeout(c, LIMIT);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = metrics_json(&out);
    let crossed = m["vehicles"][0]["trip"]["crossings"][0]["t_s"]
        .as_f64()
        .unwrap();
    assert!((13.0..14.5).contains(&crossed), "crossed at {crossed} s");
}
