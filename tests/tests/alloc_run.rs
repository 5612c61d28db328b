//! Performance, "the hot path allocates nothing": every process counts its heap
//! allocations per tick (`transport::alloc_count`, a counting global allocator) and,
//! with `V2X_ALLOC_REPORT` set, writes its account at exit. After the warm-up ticks,
//! no tick of the plant's lockstep loop, the RSU's or any vehicle's may allocate; the
//! RSU's replanning (when a car enters range or loses its slot) is work per event and
//! is counted apart.

use std::path::Path;
use std::time::Duration;

use integration::*;
use serde_json::Value;

const LIMIT: Duration = Duration::from_secs(300);

fn accounts(args: &[&str], dir: &Path) -> Vec<Value> {
    accounts_of(args, dir).0
}

/// The accounts of every process of the run, and the run's recording.
fn accounts_of(args: &[&str], dir: &Path) -> (Vec<Value>, std::path::PathBuf) {
    let reports = dir.join(format!(
        "allocs-{}",
        args.join("-").replace(['/', '.'], "_")
    ));
    std::fs::create_dir_all(&reports).unwrap();
    let mut c = plant();
    c.args(args)
        .arg("--quiet")
        .arg("--out")
        .arg(dir.join("run.mcap"))
        .env("V2X_ALLOC_REPORT", &reports);
    let o = run_with_timeout(c, LIMIT);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut out: Vec<Value> = std::fs::read_dir(&reports)
        .unwrap()
        .flatten()
        .map(|e| serde_json::from_str(&std::fs::read_to_string(e.path()).unwrap()).unwrap())
        .collect();
    out.sort_by_key(|a| a["process"].as_str().unwrap().to_string());
    (out, dir.join("run.mcap"))
}

fn assert_no_allocation_per_tick(args: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let all = accounts(args, dir.path());
    // The plant, the RSU and 16 vehicles.
    assert_eq!(all.len(), 18, "{all:?}");
    for a in &all {
        let ticks = a["ticks"].as_u64().unwrap();
        assert!(ticks > 1000, "{a}");
        assert_eq!(a["allocating_ticks"], 0, "{args:?}: {a}");
        assert_eq!(a["allocations"], 0, "{args:?}: {a}");
        if a["process"] == "plant" {
            // Per car whose trip ended and whose process left: iceoryx2 updates the
            // plant's connections to it, a few allocations at most. Leaving is a
            // step of the lockstep: the plant reaps the process one BSM period after
            // its last tick, and excuses the two BSM periods after that (and 2
            // ticks), so at most 33 ticks per car, counted in ticks whatever the
            // machine's load (`Lockstep::reap_left`).
            assert!(a["excused_allocations"].as_u64().unwrap() <= 4 * 16, "{a}");
            assert!(a["excused_ticks"].as_u64().unwrap() <= 33 * 16, "{a}");
        } else if a["process"] != "rsu" {
            assert_eq!(a["excused_ticks"], 0, "{a}");
        } else {
            // Replans are few: when cars are first heard (warm-up), and when one
            // cannot keep its slot.
            assert!(a["excused_ticks"].as_u64().unwrap() < 20, "{a}");
        }
    }
    eprintln!(
        "{args:?}:\n{}",
        all.iter()
            .map(Value::to_string)
            .collect::<Vec<_>>()
            .join("\n")
    );
}

#[test]
fn no_lockstep_loop_allocates_per_tick_under_ego_ead() {
    assert_no_allocation_per_tick(&["run", "--policy", "ego"]);
}

#[test]
fn no_lockstep_loop_allocates_per_tick_under_coop_ead_with_a_lossy_channel() {
    let faults = repo_root().join("fleets/faults/lossy.toml");
    assert_no_allocation_per_tick(&[
        "run",
        "--policy",
        "coop",
        "--faults",
        faults.to_str().unwrap(),
    ]);
}

/// On a corridor with cars entering and leaving all through the run, no loop
/// allocates but for the work of a car arriving or leaving: the plant while a car's
/// process starts and its ports connect (from its spawn to two BSM periods after its
/// entry) and two BSM periods after its exit, each RSU when a car becomes its
/// newcomer; no vehicle at all, also when it turns to the next intersection (each
/// after its own warm-up from its first tick).
#[test]
fn cars_entering_and_leaving_a_corridor_allocate_only_per_event() {
    let dir = tempfile::tempdir().unwrap();
    let fleet = corridor_with_demand(dir.path(), 60.0);
    let (all, recording) = accounts_of(
        &[
            "run",
            fleet.to_str().unwrap(),
            "--policy",
            "coop",
            "--seed",
            "3",
        ],
        dir.path(),
    );
    let cars = metrics_json(&recording)["vehicles"]
        .as_array()
        .unwrap()
        .len() as u64;
    assert!(cars > 20, "{cars}");
    // The plant, two RSUs and every car.
    assert_eq!(all.len() as u64, cars + 3, "{all:?}");
    for a in &all {
        assert_eq!(a["allocating_ticks"], 0, "{a}");
        assert_eq!(a["allocations"], 0, "{a}");
        let excused = a["excused_ticks"].as_u64().unwrap();
        let process = a["process"].as_str().unwrap();
        if process == "plant" {
            // From a car's spawn to two BSM periods after its entry (its process
            // starting, the plant's ports connecting to it), and two after its exit:
            // a bounded amount of work per car.
            let per_car = a["excused_allocations"].as_u64().unwrap() as f64 / cars as f64;
            eprintln!("plant: {per_car:.1} excused allocations per car, {a}");
            assert!(per_car < 300.0, "{per_car} allocations per car: {a}");
            assert!(excused > 0, "{a}");
        } else if process.starts_with("rsu") {
            // Replans when cars become newcomers or lose their slots: a few per car.
            assert!(excused <= 4 * cars, "{a}");
        } else {
            assert_eq!(excused, 0, "{a}");
        }
    }
}
