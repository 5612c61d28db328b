//! Mixed traffic (issue 16, first step) on the real binaries: the paper fleet with its
//! second car a legacy car (`hv`: no radio, a human drives by IDM) between two
//! automated ones of lane a, and a connected human-driven car (`cv`). Under both
//! policies: the legacy car sends nothing, the RSU never plans either human car, the
//! automated cars keep d_safe to whatever their radar sees (the legacy car among it)
//! and cross on green, and every trip ends.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Duration;

use integration::*;
use serde_json::Value;

const LIMIT: Duration = Duration::from_secs(300);
const HV: u64 = 2;
const CV: u64 = 13;

/// The paper fleet with car 2 an `hv` and car 13 a `cv`. A human brakes harder and
/// faster than the automation's comfort bounds allow (emergency braking about
/// 7 m/s^2, no jerk limit to speak of).
fn mixed_fleet(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(repo_root().join("fleets/paper.toml")).unwrap();
    let human = "overrides = { d_max_mps2 = 7.0, jerk_max_mps3 = 20.0 }\n";
    let mut out = String::new();
    for line in text.lines() {
        out.push_str(line);
        out.push('\n');
        if line.trim() == format!("id = {HV}") {
            out.push_str("kind = \"hv\"\n");
            out.push_str(human);
        } else if line.trim() == format!("id = {CV}") {
            out.push_str("kind = \"cv\"\n");
            out.push_str(human);
        }
    }
    assert_eq!(out.matches("kind = ").count(), 2, "the paper fleet changed");
    let path = dir.join("mixed.toml");
    std::fs::write(&path, out).unwrap();
    path
}

/// Per topic, the ids (`id` field) of its messages.
fn ids_on(file: &Path, topic: &str) -> BTreeSet<u64> {
    let bytes = std::fs::read(file).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == topic)
        .map(|m| {
            serde_json::from_slice::<Value>(&m.data).unwrap()["id"]
                .as_u64()
                .unwrap()
        })
        .collect()
}

/// The cars whose `/vehicle/<id>/bsm` topic holds a message.
fn bsm_senders(file: &Path) -> BTreeSet<u64> {
    let bytes = std::fs::read(file).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter_map(|m| {
            let rest = m.channel.topic.strip_prefix("/vehicle/")?;
            let (id, kind) = rest.split_once('/')?;
            (kind == "bsm").then(|| id.parse::<u64>().unwrap())
        })
        .collect()
}

/// Every Coop-EAD string that broke for a car nobody planned broke behind a human
/// car: at the tick of the mode change, the radar's car ahead of the breaking car is
/// the `hv` or the `cv` (its rear where the human car's sensing puts it). At least
/// one string breaks (the `hv` sits between two automated cars of lane a).
fn broken_strings_lead_to_a_human(file: &Path) {
    let bytes = std::fs::read(file).unwrap();
    let messages: Vec<(String, Value)> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .map(|m| {
            let v = serde_json::from_slice::<Value>(&m.data).unwrap();
            (m.channel.topic.clone(), v)
        })
        .collect();
    let breaks: Vec<(u64, u64)> = messages
        .iter()
        .filter(|(t, e)| {
            t == "/plant/events"
                && e["kind"] == "mode_change"
                && e["reason"] == "unplanned_car_ahead"
        })
        .map(|(_, e)| (e["car"].as_u64().unwrap(), e["k"].as_u64().unwrap()))
        .collect();
    assert!(!breaks.is_empty(), "no string broke behind the hv");
    let sensed = |id: u64, k: u64| {
        let topic = format!("/vehicle/{id}/sensed");
        messages
            .iter()
            .find(|(t, m)| *t == topic && m["k"].as_u64() == Some(k))
            .map(|(_, m)| m.clone())
    };
    for (car, k) in breaks {
        assert!(
            ![HV, CV].contains(&car),
            "a human's string broke: car {car}"
        );
        let me = sensed(car, k).unwrap_or_else(|| panic!("car {car} sensed nothing at {k}"));
        let radar_rear = me["x_front_m"].as_f64().unwrap() + me["gap_m"].as_f64().unwrap();
        // The human cars on the road then (a finished one senses nothing).
        let human_rears: Vec<(u64, f64)> = [HV, CV]
            .iter()
            .filter_map(|&h| Some((h, sensed(h, k)?["x_front_m"].as_f64()? - 5.0)))
            .collect();
        assert!(
            human_rears
                .iter()
                .any(|(_, rear)| (rear - radar_rear).abs() < 0.5),
            "car {car} broke its string at tick {k} behind no human: radar rear {radar_rear} m, \
             humans' rears {human_rears:?}"
        );
    }
}

#[test]
fn a_legacy_car_between_two_automated_ones_is_seen_only_by_radar_and_never_planned() {
    let dir = tempfile::tempdir().unwrap();
    let fleet = mixed_fleet(dir.path());
    for policy in ["ego", "coop"] {
        let out = dir.path().join(format!("{policy}.mcap"));
        let mut c = plant();
        c.arg("run")
            .arg(&fleet)
            .args(["--policy", policy, "--quiet", "--out"])
            .arg(&out);
        let o = run_with_timeout(c, LIMIT);
        assert!(
            o.status.success(),
            "{policy}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let m = metrics_json(&out);
        let t = &m["totals"];
        assert_eq!(t["collisions"], 0, "{policy}: {t}");
        assert_eq!(t["red_light_violations"], 0, "{policy}: {t}");
        assert_eq!(t["unfinished"], 0, "{policy}: {t}");
        let vehicles = m["vehicles"].as_array().unwrap();
        for v in vehicles {
            let id = v["id"].as_u64().unwrap();
            let kind = v["kind"].as_str().unwrap();
            let want = match id {
                HV => "hv",
                CV => "cv",
                _ => "cav",
            };
            assert_eq!(kind, want, "{policy}: car {id}");
            // d_safe of every automated car to what its radar saw ahead.
            if kind == "cav"
                && let Some(g) = v["min_gap_m"].as_f64()
            {
                assert!(g >= 2.0, "{policy}: car {id} closed to {g} m");
            }
        }
        // The legacy car sends nothing; the connected one does.
        let senders = bsm_senders(&out);
        assert!(!senders.contains(&HV), "{policy}: the hv sent BSMs");
        assert!(senders.contains(&CV), "{policy}: the cv sent no BSM");
        assert_eq!(senders.len(), 15, "{policy}: {senders:?}");
        // Every human command says a human drove.
        let bytes = std::fs::read(&out).unwrap();
        let human_modes: BTreeSet<String> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| m.channel.topic == "/plant/events")
            .map(|m| serde_json::from_slice::<Value>(&m.data).unwrap())
            .filter(|e| {
                e["kind"] == "mode_change" && [HV, CV].contains(&e["car"].as_u64().unwrap())
            })
            .map(|e| e["to"].as_str().unwrap().to_string())
            .collect();
        assert_eq!(
            human_modes,
            BTreeSet::from(["human".to_string()]),
            "{policy}"
        );
        if policy == "coop" {
            broken_strings_lead_to_a_human(&out);
            let planned = ids_on(&out, "/rsu/plan");
            assert!(planned.len() >= 10, "{planned:?}");
            assert!(
                !planned.contains(&HV) && !planned.contains(&CV),
                "{planned:?}"
            );
        }
    }
}

/// `plant sweep --vary cav_share=...` on a corridor with demand: every flow's share
/// of automated cars is set per run (the rest legacy cars; the fleet's own cars keep
/// their kind), `results.csv` carries the
/// corridor's figures, `corridor.png` plots them, and our controllers stay safe among
/// the humans. A share that is none, or a fleet without flows, is exit 2.
#[test]
fn a_penetration_sweep_sets_the_share_of_automated_cars() {
    let dir = tempfile::tempdir().unwrap();
    let fleet = corridor_with_demand(dir.path(), 60.0);
    let out = dir.path().join("sweep");
    let mut c = plant();
    c.arg("sweep")
        .arg(&fleet)
        .args([
            "--vary",
            "cav_share=0,0.5,1",
            "--seeds",
            "1",
            "--policy",
            "both",
        ])
        .args(["--max-sim-s", "900", "--quiet", "--out"])
        .arg(&out);
    let o = run_with_timeout(c, Duration::from_secs(900));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for png in ["sweep.png", "corridor.png"] {
        let bytes = std::fs::read(out.join(png)).unwrap_or_else(|e| panic!("{png}: {e}"));
        assert_eq!(&bytes[1..4], b"PNG");
    }
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name}: {header:?}"))
    };
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 6);
    for r in &rows {
        assert_eq!(r[col("collisions")], "0", "{r:?}");
        assert_eq!(r[col("red_light_violations")], "0", "{r:?}");
        for figure in [
            "travel_time_s",
            "stops_per_car",
            "fuel_g_per_km",
            "throughput_veh_per_h",
        ] {
            let v: f64 = r[col(figure)].parse().unwrap();
            assert!(v.is_finite() && v >= 0.0, "{figure} {v}: {r:?}");
        }
        assert!(
            r[col("travel_time_s")].parse::<f64>().unwrap() > 0.0,
            "{r:?}"
        );
        // The share is what the recording's cars are.
        let share: f64 = r[col("cav_share")].parse().unwrap();
        let m = metrics_json(Path::new(r[col("recording")]));
        let vehicles = m["vehicles"].as_array().unwrap();
        assert_eq!(
            r[col("finished")].parse::<usize>().unwrap(),
            vehicles.len(),
            "{r:?}"
        );
        // The flow's cars (the fleet's [[car]]s at t = 0 keep their own kind, cav).
        let kinds: Vec<&str> = vehicles
            .iter()
            .filter(|v| v["trip"]["entered_s"].as_f64().unwrap() > 0.0)
            .map(|v| v["kind"].as_str().unwrap())
            .collect();
        assert!(kinds.len() >= 10, "{kinds:?}");
        let cavs = kinds.iter().filter(|k| **k == "cav").count();
        match share {
            0.0 => assert_eq!(cavs, 0, "{kinds:?}"),
            1.0 => assert_eq!(cavs, kinds.len(), "{kinds:?}"),
            _ => assert!(cavs > 0 && cavs < kinds.len(), "{kinds:?}"),
        }
        assert!(kinds.iter().all(|k| ["cav", "hv"].contains(k)), "{kinds:?}");
    }

    // Bad input: exit 2, naming the key and the problem, nothing written.
    for (args, says) in [
        (
            vec![fleet.to_str().unwrap(), "--vary", "cav_share=1.5"],
            "must be in [0, 1]",
        ),
        (vec!["--vary", "cav_share=0.5"], "has no [[flow]]"),
    ] {
        let bad = dir.path().join("bad");
        let o = plant()
            .arg("sweep")
            .args(&args)
            .args(["--quiet", "--out"])
            .arg(&bad)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("cav_share") && err.contains(says),
            "{args:?}: {err}"
        );
        assert!(!bad.exists(), "{args:?} wrote {}", bad.display());
    }
}
