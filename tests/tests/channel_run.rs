//! The Channel issue's acceptance on real runs: the recorded decisions have the
//! configured statistics, are reproducible from the recording with the decision
//! function, and the cooperative controller stays safe under loss, latency and a
//! silent cluster leader.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use integration::*;
use serde_json::Value;
use shared::channel::{Channel, LinkStates, Outcome, Reception};
use shared::faults::FaultPlan;
use shared::msg::{Mode, ModeReason, MsgClass, RSU_ID};

const LIMIT: Duration = Duration::from_secs(600);

fn run_ok(args: &[&str], out: &Path) -> String {
    let mut c = plant();
    c.args(args).arg("--quiet").arg("--out").arg(out);
    let o = run_with_timeout(c, LIMIT);
    assert!(
        o.status.success(),
        "{args:?} failed ({:?})\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A controller's mode change as the plant recorded it.
#[derive(Debug)]
struct ModeChange {
    t_s: f64,
    car: u64,
    from: String,
    to: String,
    reason: String,
}

fn mode_changes(file: &Path) -> Vec<ModeChange> {
    let bytes = std::fs::read(file).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/plant/events")
        .filter_map(|m| {
            let e: Value = serde_json::from_slice(&m.data).unwrap();
            (e["kind"] == "mode_change").then(|| ModeChange {
                t_s: m.log_time as f64 * 1e-9,
                car: e["car"].as_u64().unwrap(),
                from: e["from"].as_str().unwrap_or("").to_string(),
                to: e["to"].as_str().unwrap().to_string(),
                reason: e["reason"].as_str().unwrap().to_string(),
            })
        })
        .collect()
}

/// The first change of `car` into `to` for `reason` within [from_s, to_s].
fn find_change<'a>(
    changes: &'a [ModeChange],
    car: u64,
    to: &str,
    reason: &str,
    window_s: (f64, f64),
) -> &'a ModeChange {
    changes
        .iter()
        .find(|c| {
            c.car == car
                && c.to == to
                && c.reason == reason
                && (window_s.0..=window_s.1).contains(&c.t_s)
        })
        .unwrap_or_else(|| {
            let mine: Vec<_> = changes.iter().filter(|c| c.car == car).collect();
            panic!("car {car}: no change to {to} ({reason}) in {window_s:?}: {mine:#?}")
        })
}

/// One change of a car's (mode, reason): log time (ns), car, from, from_reason, to,
/// reason. `from` and `from_reason` are "" for the car's first command.
type Transition = (u64, u64, String, String, String, String);

/// The mode changes of a recording, found two ways. First, walked from every car's
/// recorded commands (`/vehicle/<id>/cmd`, with mode and reason as numbers) in time
/// order. Second, as the plant's `mode_change` events on `/plant/events`. Each list is
/// sorted by time, then car.
fn mode_changes_two_ways(file: &Path) -> (Vec<Transition>, Vec<Transition>) {
    let bytes = std::fs::read(file).unwrap();
    let mut commands: BTreeMap<u64, Vec<(u64, u8, u8)>> = BTreeMap::new();
    let mut events: Vec<Transition> = Vec::new();
    for m in mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
    {
        let topic = m.channel.topic.as_str();
        if let Some(car) = topic
            .strip_prefix("/vehicle/")
            .and_then(|t| t.strip_suffix("/cmd"))
        {
            let c: Value = serde_json::from_slice(&m.data).unwrap();
            let field = |f: &str| c[f].as_u64().unwrap_or_else(|| panic!("{topic}: {c}")) as u8;
            commands.entry(car.parse().unwrap()).or_default().push((
                m.log_time,
                field("mode"),
                field("reason"),
            ));
        } else if topic == "/plant/events" {
            let e: Value = serde_json::from_slice(&m.data).unwrap();
            if e["kind"] == "mode_change" {
                let name = |f: &str| e[f].as_str().unwrap_or("").to_string();
                events.push((
                    m.log_time,
                    e["car"].as_u64().unwrap(),
                    name("from"),
                    name("from_reason"),
                    name("to"),
                    name("reason"),
                ));
            }
        }
    }
    let mut walked: Vec<Transition> = Vec::new();
    for (car, mut cmds) in commands {
        cmds.sort_by_key(|c| c.0);
        let mut last: Option<(Mode, ModeReason)> = None;
        for (t, mode, reason) in cmds {
            let now = (
                Mode::from_u8(mode).unwrap_or_else(|| panic!("car {car} at {t} ns: mode {mode}")),
                ModeReason::from_u8(reason)
                    .unwrap_or_else(|| panic!("car {car} at {t} ns: reason {reason}")),
            );
            if last != Some(now) {
                walked.push((
                    t,
                    car,
                    last.map_or("", |l| l.0.name()).to_string(),
                    last.map_or("", |l| l.1.name()).to_string(),
                    now.0.name().to_string(),
                    now.1.name().to_string(),
                ));
                last = Some(now);
            }
        }
    }
    walked.sort_by_key(|c| (c.0, c.1));
    events.sort_by_key(|c| (c.0, c.1));
    (walked, events)
}

/// Checks that every change of mode, or of its reason, in the recorded commands is a
/// `mode_change` event with that reason for the same car at the same tick, and that
/// there are no other mode_change events. Returns how many changes there are.
fn assert_every_mode_change_is_an_event(file: &Path) -> usize {
    let (walked, events) = mode_changes_two_ways(file);
    let n = walked.len().max(events.len());
    if let Some(i) = (0..n).find(|&i| walked.get(i) != events.get(i)) {
        panic!(
            "{} mode changes in the commands, {} events; first difference at #{i}:\n\
             commands: {:?}\nevents:   {:?}",
            walked.len(),
            events.len(),
            walked.get(i),
            events.get(i)
        );
    }
    walked.len()
}

/// Every recorded decision, in recording order.
fn decisions(file: &Path) -> Vec<Value> {
    let bytes = std::fs::read(file).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/channel/decisions")
        .flat_map(|m| decisions_of(&serde_json::from_slice(&m.data).unwrap()))
        .collect()
}

fn metadata(file: &Path, key: &str) -> String {
    let bytes = std::fs::read(file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let idx = summary
        .metadata_indexes
        .iter()
        .find(|i| i.name == "run")
        .unwrap();
    let start = idx.offset as usize;
    let rec = &bytes[start..start + idx.length as usize];
    match mcap::parse_record(rec[0], &rec[9..]).unwrap() {
        mcap::records::Record::Metadata(m) => m.metadata[key].clone(),
        _ => panic!("not metadata"),
    }
}

/// A recorded paper-fleet run is safe: no collision, no red-light violation, the gap
/// never below d_safe (2 m), every trip ended.
fn assert_a_safe_paper_run(file: &Path) {
    let m = metrics_json(file);
    let t = &m["totals"];
    assert_eq!(t["collisions"], 0, "{t}");
    assert_eq!(t["red_light_violations"], 0, "{t}");
    assert!(t["min_gap_m"].as_f64().unwrap() >= 2.0, "{t}");
    assert_eq!(t["finished"], 16, "{t}");
}

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn independent_loss_and_latency_have_the_configured_statistics_and_replay() {
    let dir = tempfile::tempdir().unwrap();
    let faults = write(
        dir.path(),
        "lossy.toml",
        "[latency]\nfixed_ms = 40.0\njitter = \"uniform\"\njitter_ms = 20.0\n[loss]\np = 0.2\n",
    );
    let a = dir.path().join("a.mcap");
    let b = dir.path().join("b.mcap");
    let f = faults.to_str().unwrap();
    run_ok(
        &["run", "--policy", "coop", "--faults", f, "--seed", "7"],
        &a,
    );
    run_ok(
        &["run", "--policy", "coop", "--faults", f, "--seed", "7"],
        &b,
    );
    assert!(
        std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
        "same seed, different recordings"
    );

    let all = decisions(&a);
    let bsm: Vec<&Value> = all
        .iter()
        .filter(|d| d["class"] == MsgClass::Bsm as u8)
        .collect();
    assert!(bsm.len() >= 10_000, "only {} BSM receptions", bsm.len());
    let delivered: Vec<&&Value> = bsm.iter().filter(|d| d["delivered"] == 1).collect();
    let ratio = delivered.len() as f64 / bsm.len() as f64;
    assert!((ratio - 0.8).abs() <= 0.02, "delivery ratio {ratio}");
    // Uniform jitter on [0, 20) ms: mean 50 ms; quantised up to 10 ms steps.
    let mean_ms = delivered
        .iter()
        .map(|d| d["latency_ticks"].as_f64().unwrap() * 10.0)
        .sum::<f64>()
        / delivered.len() as f64;
    assert!((mean_ms - 50.0).abs() <= 10.0, "mean latency {mean_ms} ms");
    assert!(
        delivered
            .iter()
            .all(|d| d["latency_ticks"].as_u64().unwrap() >= 1)
    );

    // Recompute every decision with the decision function: same outcomes.
    let plan = FaultPlan::from_toml_str(&metadata(&a, "faults_toml"), "recording").unwrap();
    let channel = Channel::new(plan, 7, 0.01);
    let senders: Vec<u32> = (1..=16).chain([RSU_ID]).collect();
    let mut links: BTreeMap<u32, LinkStates> = BTreeMap::new();
    for d in &all {
        let receiver = d["receiver"].as_u64().unwrap() as u32;
        let rx = Reception {
            class: MsgClass::from_u8(d["class"].as_u64().unwrap() as u8).unwrap(),
            sender: d["sender"].as_u64().unwrap() as u32,
            receiver,
            seq: d["seq"].as_u64().unwrap() as u32,
            distance_m: d["distance_m"].as_f64().unwrap(),
            sent_t_s: d["sent_k"].as_f64().unwrap() * 0.01,
        };
        let states = links
            .entry(receiver)
            .or_insert_with(|| LinkStates::new(&senders));
        let (delivered, ticks, reason) = match channel.decide(states, &rx) {
            Outcome::Delivered { latency_ticks } => (1, latency_ticks as u64, 0),
            Outcome::Dropped(r) => (0, 0, r as u64 + 1),
        };
        assert_eq!(d["delivered"], delivered, "{d}");
        assert_eq!(d["latency_ticks"].as_u64().unwrap(), ticks, "{d}");
        assert_eq!(d["reason"].as_u64().unwrap(), reason, "{d}");
    }
}

#[test]
fn gilbert_elliott_bursts_have_the_configured_mean_length() {
    let dir = tempfile::tempdir().unwrap();
    // Mean burst length 1 / r = 4 messages.
    let faults = write(
        dir.path(),
        "ge.toml",
        "[burst]\np = 0.05\nr = 0.25\nbad_loss = 1.0\ngood_loss = 0.0\n",
    );
    let out = dir.path().join("ge.mcap");
    run_ok(
        &[
            "run",
            "--policy",
            "ego",
            "--faults",
            faults.to_str().unwrap(),
        ],
        &out,
    );
    // Per link (sender -> receiver), BSMs in sequence order: lengths of loss runs.
    let mut links: BTreeMap<(u64, u64), Vec<(u64, bool)>> = BTreeMap::new();
    for d in decisions(&out)
        .iter()
        .filter(|d| d["class"] == MsgClass::Bsm as u8)
    {
        let key = (
            d["sender"].as_u64().unwrap(),
            d["receiver"].as_u64().unwrap(),
        );
        links
            .entry(key)
            .or_default()
            .push((d["seq"].as_u64().unwrap(), d["delivered"] == 0));
    }
    let (mut bursts, mut lost, mut total) = (0usize, 0usize, 0usize);
    for msgs in links.values_mut() {
        msgs.sort();
        let mut in_burst = false;
        for &(_, dropped) in msgs.iter() {
            total += 1;
            if dropped {
                lost += 1;
                if !in_burst {
                    bursts += 1;
                }
            }
            in_burst = dropped;
        }
    }
    assert!(total >= 10_000, "only {total} BSM receptions");
    let mean_burst = lost as f64 / bursts as f64;
    assert!(
        (mean_burst - 4.0).abs() <= 0.6,
        "mean burst length {mean_burst} over {bursts} bursts"
    );
}

#[test]
fn coop_stays_safe_under_loss_and_latency_and_a_silent_leader() {
    let dir = tempfile::tempdir().unwrap();
    // The grid of the issue: loss {0, 10, 30, 50 %} x latency {20, 100, 300 ms} x 5 seeds.
    let base = write(dir.path(), "base.toml", "[latency]\nfixed_ms = 20.0\n");
    let sweep = || {
        let mut c = plant();
        c.arg("sweep")
            .arg("--faults")
            .arg(&base)
            .args([
                "--vary",
                "loss.p=0,0.1,0.3,0.5",
                "--vary",
                "latency.fixed_ms=20,100,300",
                "--seeds",
                "5",
            ])
            .args(["--policy", "coop", "--quiet", "--out"])
            .arg(dir.path().join("sweep"));
        c
    };
    let o = run_with_timeout(sweep(), LIMIT);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(dir.path().join("sweep/results.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 60);
    let png = std::fs::read(dir.path().join("sweep/sweep.png")).expect("the sweep's plot");
    assert_eq!(&png[1..4], b"PNG");
    for r in &rows {
        assert_eq!(r[col("collisions")], "0", "{r:?}");
        let gap: f64 = r[col("min_gap_m")].parse().unwrap();
        assert!(gap >= 2.0, "gap {gap} below d_safe: {r:?}");
        assert_eq!(r[col("finished")], "16", "{r:?}");
    }
    resumed_sweep_keeps_finished_runs_and_redoes_the_rest(sweep(), &dir.path().join("sweep"), &csv);

    // The cluster leader (car 1) silent for 5 s mid-approach.
    let silent = write(
        dir.path(),
        "silent.toml",
        "[[scheduled]]\nkind = \"radio_silent\"\ncar = 1\nfrom_s = 12.0\nto_s = 17.0\n",
    );
    let out = dir.path().join("silent.mcap");
    run_ok(
        &[
            "run",
            "--policy",
            "coop",
            "--faults",
            silent.to_str().unwrap(),
        ],
        &out,
    );
    let m = metrics_json(&out);
    let t = &m["totals"];
    assert_eq!(t["collisions"], 0, "{t}");
    assert!(t["min_gap_m"].as_f64().unwrap() >= 2.0, "{t}");
    assert!(
        m["channel"]["dropped"]["scheduled"].as_u64().unwrap() > 0,
        "{}",
        m["channel"]
    );
    // The other lane's string leader (car 4) extrapolates it for up to 1 s after its
    // last BSM, then drives by ACC until it is heard again. Its follower (car 2) sees
    // it on its radar where the late BSM puts it, and follows it by Eq. 22 on the
    // radar's measurement; past 3 s without a BSM it takes the radar's car for it.
    // Car 1 itself hears no SPaT and brakes for the line 2 s in, until its radio
    // returns.
    assert_the_string_rides_out_a_silent_leader(&out, t);
}

/// `plant sweep --resume` after the grid of
/// `coop_stays_safe_under_loss_and_latency_and_a_silent_leader`, one of whose runs
/// lost its manifest (as a run stopped midway has none) and another whose
/// recording was made with other inputs: those two run again, the other 58 are kept
/// untouched, and the results are the same bytes (runs are deterministic). A kept
/// run whose manifest names another build is kept with a warning.
fn resumed_sweep_keeps_finished_runs_and_redoes_the_rest(
    mut again: std::process::Command,
    dir: &Path,
    csv: &str,
) {
    let recordings: Vec<std::path::PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    assert_eq!(recordings.len(), 60);
    let modified = |p: &Path| std::fs::metadata(p).unwrap().modified().unwrap();
    let before: Vec<_> = recordings.iter().map(|p| modified(p)).collect();
    let cut_short = dir.join("paper-coop-loss_p=0.3-latency_fixed_ms=100-seed2.mcap");
    let other_inputs = dir.join("paper-coop-loss_p=0-latency_fixed_ms=20-seed4.mcap");
    std::fs::remove_file(dir.join(format!(
        "{}.run.json",
        cut_short.file_name().unwrap().to_string_lossy()
    )))
    .unwrap();
    std::fs::copy(
        dir.join("paper-coop-loss_p=0-latency_fixed_ms=20-seed3.mcap"),
        &other_inputs,
    )
    .unwrap();
    let before_other = modified(&other_inputs);
    std::fs::remove_file(dir.join("results.csv")).unwrap();
    // One kept run says another build made it.
    let of_another_build =
        dir.join("paper-coop-loss_p=0.5-latency_fixed_ms=300-seed0.mcap.run.json");
    let manifest = std::fs::read_to_string(&of_another_build).unwrap();
    let build = serde_json::from_str::<Value>(&manifest).unwrap()["build"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(build.len(), 16, "{manifest}");
    std::fs::write(
        &of_another_build,
        manifest.replace(&build, "0123456789abcdef"),
    )
    .unwrap();

    again.arg("--resume");
    let o = run_with_timeout(again, LIMIT);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("60 runs (58 kept from the earlier sweep)"),
        "{stdout}"
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("warning: 1 of the kept runs were made by another build"),
        "{stderr}"
    );
    let resumed = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    assert_eq!(resumed, csv, "a resumed sweep's results differ");
    for (p, t) in recordings.iter().zip(&before) {
        let redone = p == &cut_short || p == &other_inputs;
        let t = if p == &other_inputs { &before_other } else { t };
        assert_eq!(modified(p) != *t, redone, "{}", p.display());
    }
}

/// The silent-leader run of `coop_stays_safe_under_loss_and_latency_and_a_silent_leader`:
/// who falls back to what, when, and back.
fn assert_the_string_rides_out_a_silent_leader(out: &Path, t: &Value) {
    let changes = mode_changes(out);
    // Every change of mode (or of its reason) in the recorded commands is an event.
    // The count also includes each car's first command and the changes asserted below.
    let n = assert_every_mode_change_is_an_event(out);
    assert!(n >= 16 + 8, "only {n} mode changes");
    let x = find_change(
        &changes,
        4,
        "extrapolating",
        "reference_stale",
        (12.2, 12.5),
    );
    let a = find_change(&changes, 4, "acc", "reference_lost", (x.t_s, 13.2));
    assert_eq!(a.from, "extrapolating");
    assert!(a.t_s - x.t_s <= 1.0, "{x:?} {a:?}");
    find_change(&changes, 4, "consensus", "nominal", (17.0, 17.5));
    find_change(
        &changes,
        2,
        "radar_consensus",
        "reference_stale",
        (12.2, 12.5),
    );
    let unheard = find_change(
        &changes,
        2,
        "radar_consensus",
        "reference_lost",
        (14.9, 15.6),
    );
    assert!(
        !changes
            .iter()
            .any(|c| c.car == 2 && c.to == "acc" && (12.0..17.0).contains(&c.t_s)),
        "car 2 fell back to ACC behind a car its radar sees"
    );
    // It follows the radar until it hears car 1 again, which happens when the silence
    // ends at 17.0 s (with car 4). Then it rejoins under the consensus law, reason
    // nominal. Behind a car that has been braking for the line, the radar layers may
    // override the law on that tick (`gap_control`, still nominal). So either mode
    // counts, within 1 s of the silence's end.
    let rejoin = changes
        .iter()
        .find(|c| c.car == 2 && c.t_s > unheard.t_s && c.reason == "nominal")
        .unwrap_or_else(|| panic!("car 2 never rejoins after {} s", unheard.t_s));
    assert!(
        ["consensus", "gap_control"].contains(&rejoin.to.as_str()) && rejoin.reason == "nominal",
        "car 2 does not rejoin the string: {rejoin:?}"
    );
    assert!((17.0..=18.0).contains(&rejoin.t_s), "{rejoin:?}");
    find_change(&changes, 1, "stop_at_line", "spat_lost", (13.9, 14.3));
    find_change(&changes, 1, "eco_approach", "nominal", (17.0, 17.5));
    assert_eq!(t["red_light_violations"], 0, "{t}");
}

#[test]
fn coop_survives_the_rsu_going_down_for_17_s() {
    let dir = tempfile::tempdir().unwrap();
    let faults = write(
        dir.path(),
        "rsu.toml",
        "[[scheduled]]\nkind = \"rsu_down\"\nfrom_s = 5.0\nto_s = 22.0\n",
    );
    let out = dir.path().join("rsu.mcap");
    run_ok(
        &[
            "run",
            "--policy",
            "coop",
            "--faults",
            faults.to_str().unwrap(),
        ],
        &out,
    );
    assert_a_safe_paper_run(&out);
    let changes = mode_changes(&out);
    // Every change of mode (or of its reason) in the recorded commands is an event.
    // The count includes each car's first command and the changes asserted below.
    let n = assert_every_mode_change_is_an_event(&out);
    assert!(n >= 16 + 14, "only {n} mode changes");
    // No SPaT for 2 s: the cluster leaders brake for the line.
    for car in [1, 16] {
        find_change(&changes, car, "stop_at_line", "spat_lost", (6.9, 7.2));
    }
    // The last plan was heard just before 5 s; 10 s later every car that can still
    // stop drops it and drives as Ego-EAD.
    let expired: Vec<u64> = changes
        .iter()
        .filter(|c| c.reason == "plan_expired" && (14.0..15.2).contains(&c.t_s))
        .map(|c| c.car)
        .collect();
    assert!(expired.len() >= 10, "{expired:?}");
    // The RSU back: plans and SPaT again, the leaders back on their eco-approach.
    find_change(&changes, 1, "eco_approach", "nominal", (22.0, 23.5));
    find_change(&changes, 4, "consensus", "nominal", (22.0, 23.5));
}

/// Everything at once (`fleets/faults/urban.toml`): every trip ends. A cluster leader
/// that could not stop for a plan moved to the next green crossed in the yellow and,
/// tracking that plan's profile past the line, braked to a stand beyond it for good,
/// with two cars queued behind it until the 600 s limit (fixed in vehicle/src/coop.rs,
/// `leader_accel`).
#[test]
fn coop_under_the_urban_fault_plan_finishes_every_trip() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("urban.mcap");
    let faults = repo_root().join("fleets/faults/urban.toml");
    run_ok(
        &[
            "run",
            "--policy",
            "coop",
            "--faults",
            faults.to_str().unwrap(),
        ],
        &out,
    );
    let j = metrics_json(&out);
    let t = &j["totals"];
    assert_eq!(t["finished"], 16, "{t}");
    assert_eq!(t["collisions"], 0, "{t}");
    assert_eq!(t["red_light_violations"], 0, "{t}");
    assert!(t["min_gap_m"].as_f64().unwrap() >= 2.0, "{t}");
    assert!(j["sim_duration_s"].as_f64().unwrap() < 120.0, "{j}");
}

/// The example of scheduled faults (`fleets/faults/outages.toml`) on the paper fleet
/// under Coop-EAD: each fault drops exactly what it names while it lasts, what it
/// does not name still arrives, and the run stays safe.
#[test]
// One scenario read top to bottom: each fault of the plan and what it drops.
#[allow(clippy::too_many_lines)]
fn the_scheduled_outages_example_drops_what_it_names_and_stays_safe() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("outages.mcap");
    let faults = repo_root().join("fleets/faults/outages.toml");
    let faults = faults.to_str().unwrap();
    run_ok(&["run", "--policy", "coop", "--faults", faults], &out);
    assert_a_safe_paper_run(&out);
    // The cars the faults stopped at the line leave the second green as a queue does
    // (a discharge, `shared::arrival::discharge_step`): eight of them, and every car
    // has crossed by the third green. Held at its leader's crawl, the string of
    // standing cars took two, and the last car crossed in the sixth green.
    let m = metrics_json(&out);
    let second_green: Vec<&Value> = m["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|v| v["green_index"] == 1)
        .collect();
    assert!(second_green.len() >= 7, "{second_green:?}");
    for v in m["vehicles"].as_array().unwrap() {
        assert!(v["green_index"].as_u64().unwrap() <= 2, "{v}");
    }

    const RSU: u64 = u32::MAX as u64;
    const PLAN: u64 = 3;
    let all = decisions(&out);
    fn u(d: &Value, k: &str) -> u64 {
        d[k].as_u64().unwrap()
    }
    fn sent_s(d: &Value) -> f64 {
        u(d, "sent_k") as f64 * 0.01
    }
    fn v2v(d: &Value) -> bool {
        u(d, "sender") != RSU && u(d, "receiver") != RSU
    }
    let delivered = |d: &Value| u(d, "delivered") == 1;
    // (what, matches, whether a match may be delivered): both kinds must occur.
    type Rule<'a> = (&'a str, Box<dyn Fn(&Value) -> bool>, bool);

    let rules: Vec<Rule> = vec![
        (
            "RSU down 20-25 s",
            Box::new(move |d| {
                (u(d, "sender") == RSU || u(d, "receiver") == RSU)
                    && (20.0..25.0).contains(&sent_s(d))
            }),
            false,
        ),
        (
            "RSU up before 10 s (but to car 9's plans)",
            Box::new(move |d| {
                u(d, "sender") == RSU
                    && sent_s(d) < 10.0
                    && !(u(d, "receiver") == 9 && u(d, "class") == PLAN)
            }),
            true,
        ),
        (
            "car 5 silent 10-40 s",
            Box::new(move |d| {
                (u(d, "sender") == 5 || u(d, "receiver") == 5) && (10.0..40.0).contains(&sent_s(d))
            }),
            false,
        ),
        (
            "link 3 <-> 4 down",
            Box::new(move |d| {
                let (s, r) = (u(d, "sender"), u(d, "receiver"));
                (s, r) == (3, 4) || (s, r) == (4, 3)
            }),
            false,
        ),
        (
            "3 -> 2 up (but 50-55 s)",
            Box::new(move |d| {
                (u(d, "sender"), u(d, "receiver")) == (3, 2) && !(50.0..55.0).contains(&sent_s(d))
            }),
            true,
        ),
        (
            "no plan reaches car 9",
            Box::new(move |d| {
                u(d, "sender") == RSU && u(d, "receiver") == 9 && u(d, "class") == PLAN
            }),
            false,
        ),
        (
            "car 9's BSMs reach the RSU (but 20-25 s)",
            Box::new(move |d| {
                u(d, "sender") == 9 && u(d, "receiver") == RSU && !(20.0..25.0).contains(&sent_s(d))
            }),
            true,
        ),
        (
            "all V2V down 50-55 s",
            Box::new(move |d| v2v(d) && (50.0..55.0).contains(&sent_s(d))),
            false,
        ),
        (
            "V2V up 45-50 s",
            Box::new(move |d| {
                v2v(d) && (45.0..50.0).contains(&sent_s(d)) && ![3, 4, 5].contains(&u(d, "sender"))
            }),
            true,
        ),
    ];
    for (what, matches, may_deliver) in &rules {
        let hit: Vec<&Value> = all.iter().filter(|d| matches(d)).collect();
        assert!(!hit.is_empty(), "{what}: no decision at all");
        if *may_deliver {
            assert!(hit.iter().all(|d| delivered(d)), "{what}: a drop");
        } else {
            let leak = hit.iter().find(|d| delivered(d));
            assert!(leak.is_none(), "{what}: delivered {leak:?}");
        }
    }
}

/// The paper's scenario written as one `[[intersection]]` whose RSU reaches 150 m:
/// real processes, and the recording shows every V2I message over a longer distance,
/// both ways, lost as out of range, and those within it delivered. The cars, planned
/// only once near, stay safe and all finish.
#[test]
fn an_rsu_range_cuts_v2i_beyond_it_and_the_run_stays_safe() {
    use shared::channel::DropReason;
    use shared::radio::reason_code;
    let dir = tempfile::tempdir().unwrap();
    let paper = std::fs::read_to_string(repo_root().join("fleets/paper.toml")).unwrap();
    let start = paper.find("[signal]").unwrap();
    let end = paper.find("[vehicle_defaults]").unwrap();
    let signal = paper[start..end].replacen("[signal]", "[intersection.signal]", 1);
    let fleet = format!(
        "{}\n[[intersection]]\nid = 1\nstop_line_m = 0.0\nrsu_range_m = 150.0\n{signal}{}",
        &paper[..start].replacen("stop_line_m = 0.0", "", 1),
        &paper[end..]
    );
    let fleet = write(dir.path(), "ranged.toml", &fleet);
    let out = dir.path().join("ranged.mcap");
    run_ok(&["run", fleet.to_str().unwrap(), "--policy", "coop"], &out);
    assert_a_safe_paper_run(&out);
    const RSU: u64 = u32::MAX as u64;
    let (mut cut, mut near) = (0, 0);
    for d in decisions(&out) {
        let v2i = d["sender"] == RSU || d["receiver"] == RSU;
        let dist = d["distance_m"].as_f64().unwrap().abs();
        if !v2i {
            continue;
        }
        if dist > 150.0 {
            assert_eq!(d["delivered"], 0, "{d}");
            assert_eq!(d["reason"], reason_code(DropReason::OutOfRange), "{d}");
            cut += 1;
        } else if d["delivered"] == 1 {
            near += 1;
        }
    }
    assert!(
        cut > 1000 && near > 1000,
        "cut {cut}, delivered near {near}"
    );
}
