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

/// The corridor metrics say what the referee's events say: every car crossed both
/// lines at the times of its crossing events, each intersection's cars per green add
/// up to the cars that crossed it, and a finished trip's travel time is its exit
/// minus its entry, never shorter than its length at the speed limit.
fn assert_corridor_metrics_agree(m: &Value, r: &Referee, what: &str) {
    let cars = m["vehicles"].as_array().unwrap();
    let corridor = &m["corridor"];
    for (i, x) in corridor["intersections"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        let id = x["id"].as_u64().unwrap();
        assert_eq!(id, i as u64 + 1, "{what}");
        let crossed = r.crossings.keys().filter(|(_, at)| *at == id).count() as u64;
        assert_eq!(x["crossed"].as_u64().unwrap(), crossed, "{what}: {x}");
        let per_green: u64 = x["per_green"]
            .as_array()
            .unwrap()
            .iter()
            .map(|g| g["cars"].as_u64().unwrap())
            .sum();
        assert_eq!(per_green, crossed, "{what}: {x}");
    }
    for v in cars {
        let id = v["id"].as_u64().unwrap();
        let trip = &v["trip"];
        let crossings: Vec<(u64, f64)> = trip["crossings"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| {
                (
                    c["intersection"].as_u64().unwrap(),
                    c["t_s"].as_f64().unwrap(),
                )
            })
            .collect();
        let by_referee: Vec<(u64, f64)> = [FIRST, SECOND]
            .iter()
            .map(|&at| (at, r.crossings[&(id, at)].0))
            .collect();
        assert_eq!(crossings, by_referee, "{what}: car {id}");
        let (entered, exit) = (
            trip["entered_s"].as_f64().unwrap(),
            trip["exit_s"].as_f64().unwrap(),
        );
        let travel = trip["travel_time_s"].as_f64().unwrap();
        assert!(
            (travel - (exit - entered)).abs() < 1e-9,
            "{what}: car {id} {trip}"
        );
        assert!(
            trip["delay_s"].as_f64().unwrap() > -0.5,
            "{what}: car {id} {trip}"
        );
    }
    assert_eq!(
        corridor["totals"]["finished"].as_u64().unwrap() as usize,
        cars.len(),
        "{what}"
    );
}

/// The longest queue before `line_m` in `lane` at `t_s`, recomputed from the cars'
/// sensing: standing cars (below 0.1 m/s) with their front before the line and after
/// `from_m`, the queue reaching the rear (5 m behind the front) of the last one.
fn queue_at(file: &Path, t_s: f64, from_m: f64, line_m: f64, lane: u64) -> (f64, u64) {
    let bytes = std::fs::read(file).unwrap();
    let (mut longest, mut cars) = (0.0f64, 0);
    for m in mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
    {
        if !m.channel.topic.ends_with("/sensed") || (m.log_time as f64 / 1e9 - t_s).abs() > 1e-6 {
            continue;
        }
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        let x = v["x_front_m"].as_f64().unwrap();
        if v["lane"] == lane && v["speed_mps"].as_f64().unwrap() < 0.1 && from_m <= x && x < line_m
        {
            longest = longest.max(line_m - (x - 5.0));
            cars += 1;
        }
    }
    (longest, cars)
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
        assert_corridor_metrics_agree(&m, &r, policy);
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
    // The two runs side by side print the corridor's figures; the time-space diagram
    // measures position along the arterial.
    let mut c = plant();
    c.args(["inspect", "diff"])
        .arg(dir.path().join("ego.mcap"))
        .arg(dir.path().join("coop.mcap"));
    let o = run_with_timeout(c, LIMIT);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for row in [
        "corridor (per finished trip)",
        "travel time (s)",
        "fuel (g/km)",
        "max queue per approach (m)",
        "intersection 2 lane b",
        "cars per green (mean / max)",
    ] {
        assert!(text.contains(row), "no {row:?} in\n{text}");
    }
    let mut c = plant();
    c.args(["inspect", "plot", "--out"])
        .arg(dir.path().join("coop-diagram"))
        .arg(dir.path().join("coop.mcap"));
    let o = run_with_timeout(c, LIMIT);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let svg = std::fs::read_to_string(dir.path().join("coop-diagram.svg")).unwrap();
    assert!(svg.contains("position along the arterial (m)"));
}

/// A delayed entry is counted as the referee recorded it, each car's trip starts at
/// its entry, and every approach's longest queue is what the cars' sensing at that
/// moment shows.
fn assert_entries_and_queues_agree(m: &Value, r: &Referee, out: &Path, what: &str) {
    let corridor = &m["corridor"];
    let delayed = r
        .other
        .iter()
        .filter(|e| e["kind"] == "entered" && e["delay_s"].as_f64().unwrap() > 0.0)
        .count();
    assert_eq!(corridor["totals"]["delayed_entries"], delayed, "{what}");
    for e in r.other.iter().filter(|e| e["kind"] == "entered") {
        let v = m["vehicles"]
            .as_array()
            .unwrap()
            .iter()
            .find(|v| v["id"] == e["car"])
            .unwrap();
        let at = e["k"].as_f64().unwrap() * 0.01;
        assert!(
            (v["trip"]["entered_s"].as_f64().unwrap() - at).abs() < 1e-9,
            "{what}: {e}"
        );
    }
    let lines: Vec<f64> = corridor["intersections"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["stop_line_m"].as_f64().unwrap())
        .collect();
    let mut queued = false;
    for (i, x) in corridor["intersections"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        for (lane, q) in x["approach"].as_array().unwrap().iter().enumerate() {
            let longest = q["max_queue_m"].as_f64().unwrap();
            if longest == 0.0 {
                continue;
            }
            queued = true;
            let from = if i == 0 {
                f64::NEG_INFINITY
            } else {
                lines[i - 1]
            };
            let at = q["max_queue_at_s"].as_f64().unwrap();
            let (m, n) = queue_at(out, at, from, lines[i], lane as u64);
            assert!((m - longest).abs() < 1e-9, "{what}: {q} vs {m} m");
            assert_eq!(q["max_queue_vehicles"], n, "{what}: {q}");
        }
    }
    // A minute of 700 veh/h/lane on top of the twelve cars queues somewhere.
    assert!(queued, "{what}: no queue at all");
}

/// Cars enter during the run as processes of their own: the vehicle processes alive
/// (by the manifest's start and exit of each, in sim time) rise as the flow releases
/// cars and fall as trips end; every car, present or entering, crosses both signals
/// safely; and the run is byte-identical when repeated.
#[test]
fn cars_entering_over_time_are_processes_that_come_and_go() {
    let dir = tempfile::tempdir().unwrap();
    let fleet = corridor_with_demand(dir.path(), 60.0);
    for policy in ["ego", "coop"] {
        let out = dir.path().join(format!("{policy}.mcap"));
        let mut c = plant();
        c.arg("run")
            .arg(&fleet)
            .args(["--policy", policy, "--seed", "3", "--quiet", "--out"])
            .arg(&out)
            .stdin(std::process::Stdio::null());
        let o = run_with_timeout(c, LIMIT);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let m = metrics_json(&out);
        let cars = m["vehicles"].as_array().unwrap().len();
        assert!(cars > 20, "{policy}: the flow released {} cars", cars - 12);
        let r = referee(&out);
        assert!(
            r.other.iter().all(|e| e["kind"] == "entered"
                || e["kind"].as_str().unwrap().starts_with("lane_change")),
            "{policy}: {:?}",
            r.other
        );
        assert_eq!(
            r.other.iter().filter(|e| e["kind"] == "entered").count(),
            cars - 12
        );
        let t = &m["totals"];
        assert_eq!(t["collisions"], 0, "{policy}: {t}");
        assert_eq!(t["red_light_violations"], 0, "{policy}: {t}");
        assert!(t["min_gap_m"].as_f64().unwrap() >= 2.0, "{policy}: {t}");
        assert_eq!(t["finished"].as_u64().unwrap() as usize, cars, "{policy}");
        assert_entries_and_queues_agree(&m, &r, &out, policy);
        for v in m["vehicles"].as_array().unwrap() {
            let id = v["id"].as_u64().unwrap();
            for at in [FIRST, SECOND] {
                assert!(
                    r.crossings.contains_key(&(id, at)),
                    "{policy}: car {id} at {at}"
                );
            }
        }

        let lives: Vec<(f64, Option<f64>)> = manifest(&out)["processes"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| p["role"].as_str().unwrap().starts_with("vehicle"))
            .map(|p| (p["started_s"].as_f64().unwrap(), p["exited_s"].as_f64()))
            .collect();
        assert_eq!(lives.len(), cars, "{policy}: one process per car");
        let alive = |t: f64| {
            lives
                .iter()
                .filter(|(s, e)| *s <= t && e.is_none_or(|e| e > t))
                .count()
        };
        let (peak_t, peak) = (0..2000)
            .map(|i| i as f64 * 0.1)
            .map(|t| (t, alive(t)))
            .max_by_key(|(_, n)| *n)
            .unwrap();
        assert!(
            peak > alive(0.0),
            "{policy}: {} processes at the start, never more",
            alive(0.0)
        );
        let later_low = (0..2000)
            .map(|i| peak_t + i as f64 * 0.1)
            .map(alive)
            .min()
            .unwrap();
        assert!(
            later_low < peak / 2,
            "{policy}: {peak} alive at {peak_t} s, never fewer"
        );
        if policy == "coop" {
            let again = dir.path().join("again.mcap");
            let mut c = plant();
            c.arg("run")
                .arg(&fleet)
                .args(["--policy", policy, "--seed", "3", "--quiet", "--out"])
                .arg(&again);
            let o = run_with_timeout(c, LIMIT);
            assert!(o.status.success());
            assert!(
                std::fs::read(&out).unwrap() == std::fs::read(&again).unwrap(),
                "two runs with cars entering differ"
            );
        }
    }
}
