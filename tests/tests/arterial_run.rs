//! The arterial (issue 15, step 2) on the real binaries: a corridor of two signals,
//! one RSU process each. Every car crosses both, safely, under both policies; under
//! Coop-EAD a car crossing the first signal is planned by the second RSU for its
//! next approach, and crosses the second signal in the green that RSU gave it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use integration::*;
use serde_json::Value;

const LIMIT: Duration = Duration::from_secs(300);
const FIRST: u64 = 1;
const SECOND: u64 = 2;

fn corridor() -> PathBuf {
    repo_root().join("fleets/corridor2.toml")
}

fn run(policy: &str, out: &Path) -> Value {
    let mut c = plant();
    c.arg("run")
        .arg(corridor())
        .args(["--policy", policy, "--force", "--out"])
        .arg(out)
        .stdin(std::process::Stdio::null());
    let o = run_with_timeout(c, LIMIT);
    assert!(
        o.status.success(),
        "{policy}: {:?}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    metrics_json(out)
}

/// What the recording says happened: `(car, intersection) -> (crossing time, green
/// index)`, and every event that is neither a crossing, a mode change nor a trip end.
struct Referee {
    crossings: BTreeMap<(u64, u64), (f64, u64)>,
    other: Vec<Value>,
}

fn referee(file: &Path) -> Referee {
    let bytes = std::fs::read(file).unwrap();
    let mut r = Referee {
        crossings: BTreeMap::new(),
        other: Vec::new(),
    };
    for m in mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
    {
        if m.channel.topic != "/plant/events" {
            continue;
        }
        let e: Value = serde_json::from_slice(&m.data).unwrap();
        match e["kind"].as_str().unwrap() {
            "crossing" => {
                assert_eq!(e["state"], "green", "{e}");
                let key = (
                    e["car"].as_u64().unwrap(),
                    e["intersection"].as_u64().unwrap(),
                );
                let at = (
                    e["t_s"].as_f64().unwrap(),
                    e["green_index"].as_u64().unwrap(),
                );
                assert!(r.crossings.insert(key, at).is_none(), "crossed twice: {e}");
            }
            "mode_change" | "trip_finished" => {}
            _ => r.other.push(e),
        }
    }
    r
}

/// Every car crossed both signals, each in a green, the first one before the second;
/// nothing else happened (no collision, red light, stall or unfinished trip).
fn assert_corridor_safe(m: &Value, r: &Referee, what: &str) {
    let t = &m["totals"];
    assert_eq!(t["collisions"], 0, "{what}: {t}");
    assert_eq!(t["red_light_violations"], 0, "{what}: {t}");
    assert!(t["min_gap_m"].as_f64().unwrap() >= 2.0, "{what}: {t}");
    assert!(r.other.is_empty(), "{what}: {:?}", r.other);
    let cars: Vec<u64> = m["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["id"].as_u64().unwrap())
        .collect();
    assert_eq!(cars.len(), 12, "{what}");
    for car in cars {
        let first = r.crossings.get(&(car, FIRST));
        let second = r.crossings.get(&(car, SECOND));
        let (Some(first), Some(second)) = (first, second) else {
            panic!("{what}: car {car} crossed {first:?} and {second:?}");
        };
        assert!(first.0 < second.0, "{what}: car {car}");
    }
}

/// One plan entry: (sent tick, intersection, planned arrival, the green's start and
/// end).
type Entry = (u64, u64, f64, f64, f64);

/// Plan entries by car, in recording order.
fn plans(file: &Path) -> BTreeMap<u64, Vec<Entry>> {
    let bytes = std::fs::read(file).unwrap();
    let mut out: BTreeMap<u64, Vec<_>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
    {
        if m.channel.topic != "/rsu/plan" {
            continue;
        }
        let e: Value = serde_json::from_slice(&m.data).unwrap();
        let f = |k: &str| e[k].as_f64().unwrap();
        out.entry(e["id"].as_u64().unwrap()).or_default().push((
            e["k"].as_u64().unwrap(),
            e["intersection_id"].as_u64().unwrap(),
            f("planned_arrival_s"),
            f("green_start_s"),
            f("green_end_s"),
        ));
    }
    out
}

#[test]
fn a_two_signal_corridor_runs_both_policies_safely_and_the_second_rsu_plans_each_car() {
    let dir = tempfile::tempdir().unwrap();
    let step_s = 0.01;
    for policy in ["ego", "coop"] {
        let out = dir.path().join(format!("{policy}.mcap"));
        let m = run(policy, &out);
        let r = referee(&out);
        assert_corridor_safe(&m, &r, policy);
        // One RSU process per intersection.
        let roles: Vec<String> = manifest(&out)["processes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["role"].as_str().unwrap().to_string())
            .collect();
        assert_eq!(
            roles
                .iter()
                .filter(|r| r.starts_with("rsu"))
                .collect::<Vec<_>>(),
            ["rsu 1", "rsu 2"],
            "{policy}"
        );
        if policy == "ego" {
            assert!(plans(&out).is_empty(), "Ego-EAD plans nothing");
            continue;
        }
        // Two RSUs publish on the same services: the recording is still a pure
        // function of the scenario, whichever RSU's samples reach the plant first.
        let again = dir.path().join("coop-again.mcap");
        run(policy, &again);
        assert!(
            std::fs::read(&out).unwrap() == std::fs::read(&again).unwrap(),
            "two runs of the corridor differ"
        );
        // Each car was planned by the second RSU once it had crossed the first, and
        // crossed the second signal inside the green of the last such plan.
        let plans = plans(&out);
        for (&(car, at), &(crossed_first_s, _)) in r.crossings.range(..) {
            if at != FIRST {
                continue;
            }
            let (crossed_second_s, _) = r.crossings[&(car, SECOND)];
            let by_second: Vec<_> = plans[&car]
                .iter()
                .filter(|p| p.1 == SECOND)
                .filter(|p| p.0 as f64 * step_s >= crossed_first_s)
                .filter(|p| p.0 as f64 * step_s <= crossed_second_s)
                .collect();
            let Some(last) = by_second.last() else {
                panic!("car {car}: no plan of the second RSU between its crossings");
            };
            let (_, _, arrival_s, green_start_s, green_end_s) = **last;
            assert!(
                (green_start_s - 1e-3..=green_end_s + 3.0).contains(&crossed_second_s),
                "car {car}: crossed at {crossed_second_s} s, planned {arrival_s} s in \
                 [{green_start_s}, {green_end_s}]"
            );
            // Before the first crossing only the first RSU plans the car.
            assert!(
                plans[&car]
                    .iter()
                    .filter(|p| (p.0 as f64) * step_s < crossed_first_s - 0.5)
                    .all(|p| p.1 == FIRST),
                "car {car} was planned by the second RSU while approaching the first"
            );
        }
    }
}
