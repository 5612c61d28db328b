//! The Coop-EAD issue's acceptance on the real binaries: `plant compare` on the paper
//! fleet reproduces the paper's comparison, the cars cross in the planned order and
//! lanes on time, and a generated 3-lane fleet with another signal plan runs safely
//! under both policies.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use integration::*;
use serde_json::Value;

const LIMIT: Duration = Duration::from_secs(300);

fn run_ok(mut c: std::process::Command) -> String {
    let o = run_with_timeout(
        {
            c.stdin(std::process::Stdio::null());
            c
        },
        LIMIT,
    );
    assert!(
        o.status.success(),
        "failed ({:?})\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Bounds every run must keep (Table I): no collision, no red light, gap, speed,
/// acceleration and jerk.
fn assert_safe(m: &Value, what: &str) {
    let t = &m["totals"];
    assert_eq!(t["collisions"], 0, "{what}: {t}");
    assert_eq!(t["red_light_violations"], 0, "{what}: {t}");
    assert!(num(&t["min_gap_m"]) >= 2.0, "{what}: gap below d_safe: {t}");
    assert!(num(&t["max_speed_mps"]) <= 17.88 + 1e-9, "{what}: {t}");
    assert!(num(&t["max_abs_accel_mps2"]) <= 3.5 + 1e-9, "{what}: {t}");
    assert!(num(&t["max_abs_jerk_mps3"]) <= 2.0 + 1e-6, "{what}: {t}");
    assert_eq!(
        t["finished"].as_u64().unwrap() as usize,
        m["vehicles"].as_array().unwrap().len(),
        "{what}: every trip ends"
    );
}

/// Cars cross in the planned lanes and order, within 0.5 s of their planned times.
/// Inside each string (a lane of a cluster) every follower crosses at its planned
/// headway within 0.1 s (0.25 s in a queue discharge), all at one planned headway
/// (but in a discharge); with `desired_headway_s`, every
/// measured headway is that one within 10 %.
fn assert_crossed_as_planned(m: &Value, what: &str, desired_headway_s: Option<f64>) {
    let vehicles = m["vehicles"].as_array().unwrap();
    let mut strings: BTreeMap<(u64, u64, String), Vec<&Value>> = BTreeMap::new();
    for v in vehicles {
        let id = &v["id"];
        let plan = &v["plan"];
        assert!(plan.is_object(), "{what}: car {id} has no plan");
        assert_eq!(
            v["cross_lane"], plan["lane"],
            "{what}: car {id} crossed in another lane"
        );
        let late = num(&v["cross_time_s"]) - num(&plan["arrival_s"]);
        assert!(
            late.abs() <= 0.5,
            "{what}: car {id} crossed {late:+.3} s off its plan"
        );
        let key = (
            plan["plan_id"].as_u64().unwrap(),
            plan["cluster"].as_u64().unwrap(),
            plan["lane"].as_str().unwrap().to_string(),
        );
        strings.entry(key).or_default().push(v);
    }
    for (key, mut cars) in strings {
        cars.sort_by(|a, b| num(&a["cross_time_s"]).total_cmp(&num(&b["cross_time_s"])));
        let seqs: Vec<u64> = cars
            .iter()
            .map(|c| c["plan"]["seq"].as_u64().unwrap())
            .collect();
        let mut sorted = seqs.clone();
        sorted.sort();
        assert_eq!(seqs, sorted, "{what}: string {key:?} crossed out of order");
        // A queue discharge is timed from a model of how a queue leaves a stand
        // (`shared::arrival::discharge_step`): its headways hold to 0.25 s.
        let discharge = cars.iter().all(|c| c["plan"]["discharge"] == true);
        let tolerance_s = if discharge { 0.25 } else { 0.1 };
        let mut planned_headways = Vec::new();
        for w in cars.windows(2) {
            let measured = num(&w[1]["cross_time_s"]) - num(&w[0]["cross_time_s"]);
            let planned = num(&w[1]["plan"]["arrival_s"]) - num(&w[0]["plan"]["arrival_s"]);
            let (a, b) = (&w[0]["id"], &w[1]["id"]);
            assert!(
                (measured - planned).abs() <= tolerance_s,
                "{what}: cars {a} -> {b}: headway {measured:.3} s, planned {planned:.3} s"
            );
            if let Some(desired) = desired_headway_s {
                assert!(
                    (measured - desired).abs() <= 0.1 * desired,
                    "{what}: string {key:?}: cars {a} -> {b}: headway {measured:.3} s, desired {desired} s"
                );
            }
            planned_headways.push(planned);
        }
        // A string is closed up: one planned headway for all of it (a queue
        // discharge's headways shrink instead, car by car).
        if let Some(first) = planned_headways.first().filter(|_| !discharge) {
            assert!(
                planned_headways.iter().all(|h| (h - first).abs() < 1e-6),
                "{what}: string {key:?} has holes: {planned_headways:?}"
            );
        }
    }
}

#[test]
fn compare_on_the_paper_fleet_reproduces_the_paper() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = plant();
    c.args(["compare", "--quiet", "--out-dir"]).arg(dir.path());
    let out = run_ok(c);
    // With --json, stdout is the one JSON object and nothing else.
    let json_dir = tempfile::tempdir().unwrap();
    let mut c = plant();
    c.args(["compare", "--quiet", "--json", "--out-dir"])
        .arg(json_dir.path());
    let cmp: Value = serde_json::from_str(&run_ok(c)).expect("stdout is the comparison JSON");
    let (ego, coop) = (&cmp["ego"], &cmp["coop"]);

    assert_eq!(ego["policy"], "ego");
    assert_eq!(coop["policy"], "coop");
    assert_eq!(ego["totals"]["crossed_first_green"], 10);
    assert_eq!(coop["totals"]["crossed_first_green"], 15);
    for v in coop["vehicles"].as_array().unwrap() {
        let want = if v["id"] == 16 { 1 } else { 0 };
        assert_eq!(v["green_index"], want, "coop car {}", v["id"]);
    }
    assert_eq!(num(&cmp["throughput_change_pct"]), 50.0);
    let energy = num(&cmp["energy_change_pct"]);
    assert!(
        energy <= -8.0,
        "fuel energy change {energy:+.1} %, the paper has -11 %"
    );
    assert!(num(&cmp["co2_change_pct"]) < 0.0);
    assert_safe(ego, "ego");
    assert_safe(coop, "coop");
    // Paper: the headway inside each string within 10 % of the desired 1 s.
    assert_crossed_as_planned(coop, "paper coop", Some(1.0));
    // One string per lane (Sec. III.C): the first car of a lane leads it, every
    // other car is a follower, the tails whose own earliest arrival binds included.
    let mut cluster_leaders = BTreeMap::new();
    for v in coop["vehicles"].as_array().unwrap() {
        let plan = &v["plan"];
        let role = plan["role"].as_str().unwrap();
        if plan["seq"] == 1 {
            assert!(
                role == "cluster_leader" || role == "string_leader",
                "coop car {}: {plan}",
                v["id"]
            );
        } else {
            assert_eq!(role, "follower", "coop car {}: {plan}", v["id"]);
        }
        if role == "cluster_leader" {
            *cluster_leaders.entry(plan["cluster"].as_u64()).or_insert(0) += 1;
        }
    }
    assert!(
        cluster_leaders.values().all(|&n| n == 1),
        "one cluster leader per cluster: {cluster_leaders:?}"
    );

    // The report prints the tables with signed changes.
    assert!(
        out.contains("through the first green: Ego-EAD 10, Coop-EAD 15  (throughput +50.0 %)"),
        "{out}"
    );
    assert!(out.contains("fuel energy (kJ)"), "{out}");
    // The diagrams of both runs, next to the recordings.
    for policy in ["ego", "coop"] {
        let stem = dir.path().join(format!("paper-{policy}-seed0"));
        let png = std::fs::read(stem.with_extension("png")).expect("PNG diagram");
        assert_eq!(&png[1..4], b"PNG");
        assert!(png.len() > 50_000, "{policy}: PNG of {} bytes", png.len());
        let svg = std::fs::read_to_string(stem.with_extension("svg")).expect("SVG diagram");
        assert!(svg.contains("lane a") && svg.contains("lane b"));
        assert!(stem.with_extension("mcap").is_file());
    }
}

fn metrics_of(fleet: &Path, policy: &str, out: &Path) -> Value {
    let mut c = plant();
    c.arg("run")
        .arg(fleet)
        .args(["--policy", policy, "--quiet", "--out"])
        .arg(out);
    run_ok(c);
    metrics_json(out)
}

#[test]
fn generated_three_lane_fleet_with_another_signal_plan_runs_safely() {
    let dir = tempfile::tempdir().unwrap();
    let fleet = dir.path().join("gen40.toml");
    let mut c = plant();
    c.args([
        "fleet", "gen", "--cars", "40", "--lanes", "3", "--seed", "1", "--out",
    ])
    .arg(&fleet);
    run_ok(c);
    let text = std::fs::read_to_string(&fleet).unwrap();
    assert!(text.contains("lanes = [\"a\", \"b\", \"c\"]"), "{text}");
    assert!(
        text.contains("duration_s = 15.0"),
        "another signal plan: {text}"
    );

    let ego = metrics_of(&fleet, "ego", &dir.path().join("ego.mcap"));
    assert_safe(&ego, "generated ego");
    let coop = metrics_of(&fleet, "coop", &dir.path().join("coop.mcap"));
    assert_safe(&coop, "generated coop");
    assert_crossed_as_planned(&coop, "generated coop", None);
    assert!(
        coop["totals"]["crossed_first_green"].as_u64()
            > ego["totals"]["crossed_first_green"].as_u64(),
        "cooperation passes more cars in the first green"
    );
}

/// More generated fleets (40 cars, 3 lanes), both policies: every trip ends, with no
/// collision and no red-light violation; under Coop-EAD they cross as planned. Seeds 3 and 4 once found two faults: a car
/// that had stopped within a metre of the line to wait for a lane change counted as
/// committed, so nothing planned it again and it waited there for good (seed 3); and a
/// car that started its lane change, at constant speed, too close to the line crossed
/// it in the red (seed 4).
#[test]
fn generated_fleets_of_other_seeds_run_safely_under_both_policies() {
    let dir = tempfile::tempdir().unwrap();
    for seed in ["3", "4", "5"] {
        let fleet = dir.path().join(format!("gen40-{seed}.toml"));
        let mut c = plant();
        c.args([
            "fleet", "gen", "--cars", "40", "--lanes", "3", "--seed", seed, "--out",
        ])
        .arg(&fleet);
        run_ok(c);
        for policy in ["ego", "coop"] {
            let out = dir.path().join(format!("gen40-{seed}-{policy}.mcap"));
            let m = metrics_of(&fleet, policy, &out);
            assert_safe(&m, &format!("seed {seed} {policy}"));
            // Seeds 3-5 once crossed up to 10 s off plan: a cluster leader that
            // changes lanes first was planned to approach from where it stood, a
            // follower stood too close behind a predecessor still to change in for it
            // to, and seed 3's second green is a standing queue (a discharge).
            if policy == "coop" {
                assert_crossed_as_planned(&m, &format!("seed {seed} coop"), None);
            }
        }
    }
}
