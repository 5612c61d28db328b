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
            let planned = ids_on(&out, "/rsu/plan");
            assert!(planned.len() >= 10, "{planned:?}");
            assert!(
                !planned.contains(&HV) && !planned.contains(&CV),
                "{planned:?}"
            );
        }
    }
}
