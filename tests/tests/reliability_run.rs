//! The Reliability issue on real processes: a car process killed mid-run (abort and
//! continue), two runs at once (isolated, and equal to the same runs one after the
//! other), and the permissions of our shared-memory files.

use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use integration::*;
use serde_json::Value;

const LIMIT: Duration = Duration::from_secs(300);

fn spawn_plant(args: &[&str], out: &Path) -> Child {
    let mut c = plant();
    c.args(args)
        .arg("--quiet")
        .arg("--out")
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c.spawn().unwrap()
}

/// Recorded bytes by which the paper fleet is about 10 s into its approach.
const MID_APPROACH_BYTES: u64 = 1_200_000;

/// Kill a car once the run is well into its approach (sim time near 10 s).
fn kill_car_mid_run(child: &Child, car: u32, out: &Path) {
    let start = Instant::now();
    let pid = loop {
        if let Some(p) = vehicle_pid(child.id(), car) {
            break p;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no vehicle {car}"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    wait_for_recording(out, MID_APPROACH_BYTES);
    // SAFETY: kill(2) takes plain integers and touches no memory of ours.
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
}

fn wait_out(child: Child) -> std::process::Output {
    let start = Instant::now();
    let mut child = child;
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        assert!(start.elapsed() < LIMIT, "plant did not end");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn events(file: &Path) -> Vec<Value> {
    let mut c = plant();
    c.args(["inspect", "dump", "--topic", "/plant/events"])
        .arg(file);
    let o = run_with_timeout(c, LIMIT);
    assert!(o.status.success());
    String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .collect()
}

#[test]
fn a_killed_car_stops_the_run_cleanly_or_is_braked_to_a_stop() {
    let dir = tempfile::tempdir().unwrap();

    // Abort (the default): exit 1, a finished recording with the event, nothing left.
    let out = dir.path().join("abort.mcap");
    let child = spawn_plant(&["run"], &out);
    let plant_pid = child.id();
    kill_car_mid_run(&child, 5, &out);
    let o = wait_out(child);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("vehicle 5 died"), "{err}");
    let mut c = plant();
    c.args(["inspect", "summary", "--json"]).arg(&out);
    let s: Value = serde_json::from_slice(&run_with_timeout(c, LIMIT).stdout).unwrap();
    assert_eq!(s["complete"], true, "{s}");
    assert_eq!(s["events"]["node_failed"], 1, "{s}");
    let failed: Vec<Value> = events(&out)
        .into_iter()
        .filter(|e| e["msg"]["kind"] == "node_failed")
        .collect();
    assert_eq!(failed.len(), 1);
    assert_eq!(failed[0]["msg"]["car"], 5);
    assert_eq!(failed[0]["msg"]["action"], "abort");
    for p in manifest(&out)["processes"].as_array().unwrap() {
        assert!(!process_alive(p["pid"].as_u64().unwrap() as u32), "{p}");
    }
    assert!(shm_entries_of(plant_pid).is_empty());

    // Continue: the plant brakes car 5 to a stop in its lane, the others drive on.
    let out = dir.path().join("continue.mcap");
    let child = spawn_plant(
        &["run", "--on-node-failure", "continue", "--duration", "50"],
        &out,
    );
    let plant_pid = child.id();
    kill_car_mid_run(&child, 5, &out);
    let o = wait_out(child);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let ev = events(&out);
    let failed = ev
        .iter()
        .find(|e| e["msg"]["kind"] == "node_failed")
        .expect("the failure is recorded");
    assert_eq!(failed["msg"]["car"], 5);
    assert_eq!(failed["msg"]["action"], "continue");
    let t_fail = failed["t_s"].as_f64().unwrap();
    let halted = ev
        .iter()
        .find(|e| {
            e["msg"]["kind"] == "mode_change" && e["msg"]["car"] == 5 && e["msg"]["to"] == "halted"
        })
        .expect("car 5 halted");
    assert_eq!(halted["msg"]["reason"], "node_failed");
    // Detected within the plant's 100 ms poll (plus a tick).
    assert!(
        halted["t_s"].as_f64().unwrap() - t_fail <= 0.11,
        "{halted} {failed}"
    );
    let m = metrics_json(&out);
    assert_eq!(m["totals"]["collisions"], 0, "{}", m["totals"]);
    let mut c = plant();
    c.args([
        "inspect",
        "dump",
        "--topic",
        "/vehicle/5/sensed",
        "--from",
        "45",
    ])
    .arg(&out);
    let o = run_with_timeout(c, LIMIT);
    let last: Value =
        serde_json::from_str(String::from_utf8(o.stdout).unwrap().lines().last().unwrap()).unwrap();
    assert_eq!(last["msg"]["speed_mps"], 0.0, "{last}");
    // Its radio fell silent: no BSM of car 5 after the failure.
    let mut c = plant();
    c.args(["inspect", "dump", "--topic", "/vehicle/5/bsm"])
        .arg("--from")
        .arg(format!("{}", t_fail + 0.2))
        .arg(&out);
    let o = run_with_timeout(c, LIMIT);
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(shm_entries_of(plant_pid).is_empty());
}

/// A car process that stops answering (SIGSTOP: alive, silent) fails as a dead one
/// does: named, recorded as `node_failed`, killed, the run stopped with its manifest.
#[test]
fn a_hung_car_is_named_recorded_and_stops_the_run_with_its_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("hung.mcap");
    let child = spawn_plant(&["run"], &out);
    let plant_pid = child.id();
    let start = Instant::now();
    let pid = loop {
        if let Some(p) = vehicle_pid(plant_pid, 7) {
            break p;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "no vehicle 7");
        std::thread::sleep(Duration::from_millis(10));
    };
    wait_for_recording(&out, MID_APPROACH_BYTES);
    // SAFETY: kill(2) takes plain integers and touches no memory of ours.
    unsafe { libc::kill(pid as i32, libc::SIGSTOP) };
    let o = wait_out(child);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("vehicle 7"), "{err}");
    assert!(err.contains("no answer"), "{err}");
    let failed: Vec<Value> = events(&out)
        .into_iter()
        .filter(|e| e["msg"]["kind"] == "node_failed")
        .collect();
    assert_eq!(failed.len(), 1, "{failed:?}");
    assert_eq!(failed[0]["msg"]["car"], 7);
    assert!(
        failed[0]["msg"]["status"]
            .as_str()
            .is_some_and(|s| s.contains("no answer") && s.contains("killed")),
        "{failed:?}"
    );
    for p in manifest(&out)["processes"].as_array().unwrap() {
        assert!(!process_alive(p["pid"].as_u64().unwrap() as u32), "{p}");
    }
    assert!(shm_entries_of(plant_pid).is_empty());
}

#[test]
fn a_killed_rsu_is_recorded_and_the_cars_fall_back_safely() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rsu.mcap");
    let child = spawn_plant(
        &["run", "--on-node-failure", "continue", "--duration", "100"],
        &out,
    );
    let start = Instant::now();
    let pid = loop {
        if let Some(p) = child_pid(child.id(), |a| {
            a.first().is_some_and(|a0| a0.ends_with(b"/rsu"))
        }) {
            break p;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "no rsu");
        std::thread::sleep(Duration::from_millis(10));
    };
    wait_for_recording(&out, MID_APPROACH_BYTES);
    // SAFETY: kill(2) takes plain integers and touches no memory of ours.
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let o = wait_out(child);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let ev = events(&out);
    let failed = ev
        .iter()
        .find(|e| e["msg"]["kind"] == "node_failed")
        .expect("the failure is recorded");
    assert_eq!(failed["msg"]["process"], "rsu");
    // SPaT stops: the cluster leader brakes for the line 2 s later.
    assert!(
        ev.iter()
            .any(|e| e["msg"]["kind"] == "mode_change" && e["msg"]["reason"] == "spat_lost"),
        "no car noticed the SPaT stop"
    );
    let m = metrics_json(&out);
    assert_eq!(m["totals"]["collisions"], 0, "{}", m["totals"]);
    assert_eq!(m["totals"]["red_light_violations"], 0, "{}", m["totals"]);
}

/// Our files in /dev/shm of the run launched by `pid`, with their modes.
fn shm_modes(pid: u32) -> Vec<(String, u32)> {
    fn walk(p: &Path, out: &mut Vec<(String, u32)>) {
        let Ok(meta) = std::fs::symlink_metadata(p) else {
            return;
        };
        out.push((p.display().to_string(), meta.permissions().mode()));
        if meta.is_dir()
            && let Ok(rd) = std::fs::read_dir(p)
        {
            for e in rd.flatten() {
                walk(&e.path(), out);
            }
        }
    }
    let mut out = Vec::new();
    for name in shm_entries_of(pid) {
        walk(&Path::new("/dev/shm").join(name), &mut out);
    }
    out
}

#[test]
fn two_runs_at_once_are_isolated_and_equal_to_the_same_runs_one_after_the_other() {
    let dir = tempfile::tempdir().unwrap();
    let faults = repo_root().join("fleets/faults/lossy.toml");
    let faults = faults.to_str().unwrap();
    let args = |seed: &'static str| vec!["run", "--faults", faults, "--seed", seed];
    let mut alone = Vec::new();
    for seed in ["1", "2"] {
        let out = dir.path().join(format!("alone-{seed}.mcap"));
        let o = wait_out(spawn_plant(&args(seed), &out));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        alone.push(std::fs::read(&out).unwrap());
    }
    assert_ne!(alone[0], alone[1], "different seeds, different recordings");

    let outs = [
        dir.path().join("both-1.mcap"),
        dir.path().join("both-2.mcap"),
    ];
    let a = spawn_plant(&args("1"), &outs[0]);
    let b = spawn_plant(&args("2"), &outs[1]);
    // While both run (each past start-up, when the plant restricts its files and opens
    // its recording): each has its own files, none readable or writable by others.
    for out in &outs {
        wait_for_recording(out, 1);
    }
    let (ma, mb) = (shm_modes(a.id()), shm_modes(b.id()));
    assert!(
        !ma.is_empty() && !mb.is_empty(),
        "both runs have their domain"
    );
    for (path, mode) in ma.iter().chain(&mb) {
        assert_eq!(mode & 0o077, 0, "{path} has mode {mode:o}");
    }
    let names_a: Vec<&String> = ma.iter().map(|m| &m.0).collect();
    assert!(
        mb.iter().all(|m| !names_a.contains(&&m.0)),
        "the runs share a file"
    );
    for (child, out) in [(a, &outs[0]), (b, &outs[1])] {
        let pid = child.id();
        let o = wait_out(child);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(shm_entries_of(pid).is_empty());
        let _ = out;
    }
    for (i, out) in outs.iter().enumerate() {
        assert!(
            std::fs::read(out).unwrap() == alone[i],
            "run {} at once differs from alone",
            i + 1
        );
    }
}

#[test]
fn malformed_bsms_are_rejected_counted_and_never_acted_on() {
    let dir = tempfile::tempdir().unwrap();
    // Car 3's BSMs go out with NaN position and speed, or a sender id not in the fleet.
    let faults = dir.path().join("malformed.toml");
    std::fs::write(
        &faults,
        "[[scheduled]]\nkind = \"malformed\"\ncar = 3\nfrom_s = 10.0\nto_s = 15.0\n",
    )
    .unwrap();
    let out = dir.path().join("malformed.mcap");
    let o = wait_out(spawn_plant(
        &["run", "--faults", faults.to_str().unwrap()],
        &out,
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let mut c = plant();
    c.args([
        "inspect",
        "dump",
        "--topic",
        "/channel/decisions",
        "--from",
        "10",
        "--to",
        "15.2",
    ])
    .arg(&out);
    let o = run_with_timeout(c, LIMIT);
    let (mut rejected, mut delivered) = (0u64, 0u64);
    for d in &dumped_decisions(&o.stdout) {
        let sender = d["sender"].as_u64().unwrap();
        let sent_k = d["sent_k"].as_u64().unwrap();
        if d["class"] != 0 || !(1000..1500).contains(&sent_k) || ![3, 0xDEAD_BEEF].contains(&sender)
        {
            continue;
        }
        if d["delivered"] == 1 {
            delivered += 1;
        } else {
            assert_eq!(d["reason"], 6, "dropped as malformed: {d}");
            rejected += 1;
        }
    }
    // 50 BSMs, each rejected by the 15 other cars and the RSU.
    assert!(rejected >= 50 * 16, "{rejected}");
    assert_eq!(delivered, 0, "a malformed BSM was delivered");
    let m = metrics_json(&out);
    assert_eq!(
        m["channel"]["dropped"]["malformed"], rejected,
        "{}",
        m["channel"]
    );
    assert_eq!(m["totals"]["collisions"], 0);
    // Its follower heard nothing it could use from car 3, and fell back (to car 3
    // as its radar measures it, or to ACC).
    let ev = events(&out);
    assert!(ev.iter().any(|e| {
        let m = &e["msg"];
        m["car"] == 6
            && ["reference_stale", "reference_lost"].contains(&m["reason"].as_str().unwrap_or(""))
            && (10.0..11.5).contains(&e["t_s"].as_f64().unwrap())
    }));
}

#[test]
fn malformed_spat_map_and_plans_from_the_rsu_are_rejected_and_never_acted_on() {
    let dir = tempfile::tempdir().unwrap();
    // From 5 s to 12 s everything the RSU sends is corrupt: NaN phase times or an
    // unknown phase state, a NaN stop line or a wrong lane count, NaN planned
    // arrivals or a lane the road does not have.
    let faults = dir.path().join("malformed_rsu.toml");
    std::fs::write(
        &faults,
        "[[scheduled]]\nkind = \"malformed\"\nsender = \"rsu\"\nfrom_s = 5.0\nto_s = 12.0\n",
    )
    .unwrap();
    let out = dir.path().join("malformed_rsu.mcap");
    let o = wait_out(spawn_plant(
        &[
            "run",
            "--policy",
            "coop",
            "--faults",
            faults.to_str().unwrap(),
        ],
        &out,
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let mut c = plant();
    c.args(["inspect", "dump", "--topic", "/channel/decisions"])
        .arg(&out);
    let o = run_with_timeout(c, LIMIT);
    // Per class (spat, map, plan): rejected and delivered in the window, delivered
    // outside it.
    let mut rejected = [0u64; 4];
    let mut delivered_inside = [0u64; 4];
    let mut delivered_outside = [0u64; 4];
    for d in &dumped_decisions(&o.stdout) {
        if d["sender"] != shared::msg::RSU_ID {
            continue;
        }
        let class = d["class"].as_u64().unwrap() as usize;
        let sent_k = d["sent_k"].as_u64().unwrap();
        let inside = (500..1200).contains(&sent_k);
        match (inside, d["delivered"] == 1) {
            (true, true) => delivered_inside[class] += 1,
            (true, false) => {
                assert_eq!(d["reason"], 6, "dropped as malformed: {d}");
                rejected[class] += 1;
            }
            (false, true) => delivered_outside[class] += 1,
            // Outside the fault, the RSU's real messages pass every check.
            (false, false) => assert_ne!(d["reason"], 6, "a good message refused: {d}"),
        }
    }
    assert_eq!(
        delivered_inside, [0; 4],
        "a malformed message was delivered"
    );
    // SPaT at 10 Hz and MAP at 1 Hz for 7 s, to each of 16 cars; plan entries once a
    // second, each to its own car.
    assert!(rejected[1] >= 70 * 16, "{rejected:?}");
    assert!(rejected[2] >= 7 * 16, "{rejected:?}");
    assert!(rejected[3] >= 7 * 10, "{rejected:?}");
    assert!(delivered_outside[1] > 0 && delivered_outside[3] > 0);

    // The cars treated the RSU as silent: the cluster leaders, without SPaT for 2 s,
    // braked for the line, and went back to their approach once SPaT was good again.
    let ev = events(&out);
    let change = |car: u64, to: &str, reason: &str, within: (f64, f64)| {
        ev.iter().any(|e| {
            let m = &e["msg"];
            let t = e["t_s"].as_f64().unwrap();
            m["kind"] == "mode_change"
                && m["car"] == car
                && m["to"] == to
                && m["reason"] == reason
                && (within.0..within.1).contains(&t)
        })
    };
    for car in [1, 16] {
        assert!(
            change(car, "stop_at_line", "spat_lost", (6.9, 7.3)),
            "car {car}"
        );
        assert!(
            change(car, "eco_approach", "nominal", (12.0, 13.5)),
            "car {car}"
        );
    }
    let m = metrics_json(&out);
    let t = &m["totals"];
    assert_eq!(t["collisions"], 0, "{t}");
    assert_eq!(t["red_light_violations"], 0, "{t}");
    assert_eq!(t["finished"], 16, "{t}");
    assert_eq!(
        m["channel"]["dropped"]["malformed"],
        rejected.iter().sum::<u64>(),
        "{}",
        m["channel"]
    );
}

/// Every decision in the output of `plant inspect dump` (one per element of each
/// recorded batch).
fn dumped_decisions(stdout: &[u8]) -> Vec<Value> {
    String::from_utf8_lossy(stdout)
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .flat_map(|b| decisions_of(&b["msg"]))
        .collect()
}
