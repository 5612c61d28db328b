//! The Inspect issue on real recordings: `summary` (from the summary section, and by
//! a scan when the file is cut short), `dump` with its filters, `diff`, and files cut
//! short or damaged at many places: no panic, every message of every whole chunk
//! before the damage recovered, exit codes as documented.

use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;
use std::time::Duration;

use integration::*;
use serde_json::Value;

const LIMIT: Duration = Duration::from_secs(300);

/// One Coop-EAD and one Ego-EAD recording of the paper fleet, shared by the tests.
fn recordings() -> &'static (PathBuf, PathBuf) {
    static R: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    R.get_or_init(|| {
        // Under cargo's target/tmp: shared by the tests of this binary, left for the next.
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("inspect-recordings");
        std::fs::create_dir_all(&dir).unwrap();
        let mut out = Vec::new();
        for policy in ["coop", "ego"] {
            let file = dir.join(format!("{policy}.mcap"));
            let mut c = plant();
            c.args(["run", "--quiet", "--force", "--policy", policy, "--out"])
                .arg(&file);
            let o = run_with_timeout(c, LIMIT);
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            out.push(file);
        }
        (out[0].clone(), out[1].clone())
    })
}

fn inspect(args: &[&str], file: &Path) -> Output {
    let mut c = plant();
    c.arg("inspect").arg(args[0]).arg(file).args(&args[1..]);
    run_with_timeout(c, LIMIT)
}

fn ok_stdout(o: &Output, what: &str) -> String {
    assert!(
        o.status.success(),
        "{what}: {:?}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout.clone()).unwrap()
}

fn dump_lines(file: &Path, extra: &[&str]) -> Vec<Value> {
    let mut args = vec!["dump"];
    args.extend_from_slice(extra);
    let out = ok_stdout(&inspect(&args, file), "dump");
    out.lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

#[test]
fn summary_answers_from_the_summary_section_and_agrees_with_the_messages() {
    let (coop, _) = recordings();
    let text = ok_stdout(&inspect(&["summary"], coop), "summary");
    assert!(text.contains("answered from the summary section"), "{text}");
    assert!(text.contains("policy coop, seed 0"), "{text}");
    assert!(text.contains("18 processes"), "{text}");
    let s: Value =
        serde_json::from_str(&ok_stdout(&inspect(&["summary", "--json"], coop), "json")).unwrap();
    assert_eq!(s["complete"], true);
    assert_eq!(s["cars"], 16);
    assert_eq!(s["processes"], 18);
    assert!(s["recorded_at_utc"].as_str().unwrap().ends_with('Z'));
    assert!(
        (s["sim_duration_s"].as_f64().unwrap() - 72.0).abs() < 0.02,
        "{s}"
    );
    let topics = s["topics"].as_array().unwrap();
    // Six run-wide topics, three per car, and the five scene topics.
    assert_eq!(topics.len(), 6 + 3 * 16 + 5);
    let total: u64 = topics.iter().map(|t| t["messages"].as_u64().unwrap()).sum();
    assert_eq!(s["messages"].as_u64().unwrap(), total);
    let clock = topics.iter().find(|t| t["topic"] == "/clock").unwrap();
    assert!(
        (clock["rate_hz"].as_f64().unwrap() - 100.0).abs() < 0.5,
        "{clock}"
    );
    let cars = topics.iter().find(|t| t["topic"] == "/scene/cars").unwrap();
    assert!(
        (cars["rate_hz"].as_f64().unwrap() - 10.0).abs() < 0.1,
        "{cars}"
    );
    assert_eq!(s["events"]["crossing"], 16);
    assert!(s["events"]["mode_change"].as_u64().unwrap() > 16);

    // The same numbers as every message read one by one, and as the metrics.
    let lines = dump_lines(coop, &[]);
    assert_eq!(lines.len() as u64, total);
    let m = metrics_json(coop);
    assert_eq!(s["radio"]["sent"], m["channel"]["sent"]);
    assert_eq!(s["radio"]["receptions"], m["channel"]["receptions"]);
    assert_eq!(s["radio"]["delivered"], m["channel"]["delivered"]);
    for t in topics {
        let n = lines.iter().filter(|l| l["topic"] == t["topic"]).count() as u64;
        assert_eq!(n, t["messages"].as_u64().unwrap(), "{t}");
    }
}

#[test]
fn dump_streams_in_log_time_order_and_filters() {
    let (coop, _) = recordings();
    let all = dump_lines(coop, &[]);
    let times: Vec<f64> = all.iter().map(|l| l["t_s"].as_f64().unwrap()).collect();
    assert!(
        times.windows(2).all(|w| w[0] <= w[1]),
        "not in log-time order"
    );
    assert!(all.iter().all(|l| l["msg"].is_object()));

    let bsm = dump_lines(coop, &["--topic", "/vehicle/*/bsm"]);
    assert!(!bsm.is_empty());
    assert!(bsm.iter().all(|l| {
        let t = l["topic"].as_str().unwrap();
        t.starts_with("/vehicle/") && t.ends_with("/bsm")
    }));
    assert_eq!(
        bsm.len(),
        all.iter()
            .filter(|l| l["topic"].as_str().unwrap().ends_with("/bsm"))
            .count()
    );
    let two = dump_lines(coop, &["--topic", "/rsu/spat", "--topic", "/clock"]);
    assert!(
        two.iter()
            .all(|l| l["topic"] == "/rsu/spat" || l["topic"] == "/clock")
    );
    assert!(two.iter().any(|l| l["topic"] == "/rsu/spat"));

    let car3 = dump_lines(coop, &["--car", "3", "--from", "20", "--to", "21"]);
    assert!(car3.iter().any(|l| l["topic"] == "/vehicle/3/sensed"));
    assert!(car3.iter().any(|l| l["topic"] == "/channel/decisions"));
    for l in &car3 {
        let t = l["t_s"].as_f64().unwrap();
        assert!((20.0..=21.0).contains(&t), "{l}");
        let topic = l["topic"].as_str().unwrap();
        let m = &l["msg"];
        // A decision batch lists its senders in a column.
        let names_3 = ["id", "car", "sender", "receiver"]
            .iter()
            .any(|k| m[*k] == 3 || m[*k].as_array().is_some_and(|a| a.contains(&3.into())));
        assert!(topic.starts_with("/vehicle/3/") || names_3, "{l}");
    }

    // --from after --to is the user's mistake.
    let o = inspect(&["dump", "--from", "5", "--to", "1"], coop);
    assert_eq!(o.status.code(), Some(2));

    // A selection that matches nothing says so on stderr, exit 1, nothing on stdout.
    for sel in [&["--topic", "/nothing/*"][..], &["--car", "99"]] {
        let mut args = vec!["dump"];
        args.extend_from_slice(sel);
        let o = inspect(&args, coop);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{sel:?}: {err}");
        assert!(o.stdout.is_empty(), "{sel:?}");
        assert!(
            err.contains("no message matches") && err.contains(sel[1]),
            "{err}"
        );
    }
}

/// `--json` output is for scripts: numbers as numbers, and a topic's rate over its
/// own span (car 1's BSMs are 10 Hz until its trip ends, whatever the run's length).
#[test]
fn summary_json_has_numbers_and_per_topic_rates() {
    let (coop, _) = recordings();
    let s: Value =
        serde_json::from_str(&ok_stdout(&inspect(&["summary", "--json"], coop), "json")).unwrap();
    assert_eq!(s["seed"], 0, "{}", s["seed"]);
    assert_eq!(s["step_s"], 0.01, "{}", s["step_s"]);
    let topics = s["topics"].as_array().unwrap();
    let bsm1 = topics
        .iter()
        .find(|t| t["topic"] == "/vehicle/1/bsm")
        .unwrap();
    let rate = bsm1["rate_hz"].as_f64().unwrap();
    assert!((rate - 10.0).abs() < 0.01, "{bsm1}");
    // Car 1 ends its trip well before the run does: over the run's length its rate
    // would have come out far below 10 Hz.
    assert!(bsm1["last_s"].as_f64().unwrap() < 0.8 * s["sim_duration_s"].as_f64().unwrap());
}

#[test]
fn diff_puts_two_runs_side_by_side_with_signed_changes() {
    let (coop, ego) = recordings();
    let mut c = plant();
    c.args(["inspect", "diff"]).arg(ego).arg(coop);
    let text = ok_stdout(&run_with_timeout(c, LIMIT), "diff");
    assert!(
        text.contains("A: ") && text.contains("(ego, seed 0)"),
        "{text}"
    );
    assert!(
        text.contains("B: ") && text.contains("(coop, seed 0)"),
        "{text}"
    );
    let energy = text
        .lines()
        .find(|l| l.trim_start().starts_with("fuel energy (kJ)"))
        .unwrap();
    assert!(
        energy.trim_end().ends_with('%') && energy.contains(" -"),
        "{energy}"
    );
    assert!(text.contains("cars through the first green"), "{text}");
    let mut c = plant();
    c.args(["inspect", "diff", "--json"]).arg(ego).arg(coop);
    let j: Value =
        serde_json::from_str(&ok_stdout(&run_with_timeout(c, LIMIT), "diff json")).unwrap();
    assert_eq!(j["throughput_change_pct"], 50.0);
    assert!(j["energy_change_pct"].as_f64().unwrap() <= -8.0, "{j}");
    assert_eq!(j["a"]["policy"], "ego");
}

/// Message ids (topic, seq) in dump order.
fn ids(lines: &[Value]) -> Vec<(String, u64)> {
    lines
        .iter()
        .map(|l| {
            (
                l["topic"].as_str().unwrap().to_string(),
                l["seq"].as_u64().unwrap(),
            )
        })
        .collect()
}

/// The byte offset where each chunk ends and how many messages precede its end.
fn chunk_ends(file: &Path) -> Vec<(u64, u64)> {
    let bytes = std::fs::read(file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut ends = Vec::new();
    let mut n = 0;
    for ci in &summary.chunk_indexes {
        let idx = summary.read_message_indexes(&bytes, ci).unwrap();
        n += idx.values().map(|v| v.len() as u64).sum::<u64>();
        ends.push((ci.chunk_start_offset + ci.chunk_length, n));
    }
    ends
}

#[test]
// One fuzz loop over cuts and damage, every command checked at each.
#[allow(clippy::too_many_lines)]
fn files_cut_short_or_damaged_give_every_whole_chunk_and_never_panic() {
    let (coop, _) = recordings();
    let full = ids(&dump_lines(coop, &[]));
    let bytes = std::fs::read(coop).unwrap();
    let ends = chunk_ends(coop);
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("cut.mcap");
    // Where the run metadata record ends: before it, `metrics` has nothing to report on.
    let run_metadata_end = {
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let run = summary
            .metadata_indexes
            .iter()
            .find(|m| m.name == "run")
            .expect("the run metadata is indexed");
        run.offset + run.length
    };

    // Cut at 40 places across the file, at the first bytes, and inside the footer.
    let len = bytes.len() as u64;
    let mut offsets: Vec<u64> = (1..40).map(|i| len * i / 40 + i * 7).collect();
    offsets.extend([0, 5, 8, 9, 100, 2000, len - 1, len - 20]);
    offsets.extend([run_metadata_end - 1, run_metadata_end]);
    for at in offsets {
        std::fs::write(&cut, &bytes[..at as usize]).unwrap();
        // Shorter than the 8 bytes of magic: not MCAP, exit 2 for every command.
        if at < 8 {
            for cmd in ["dump", "summary", "metrics"] {
                let o = inspect(&[cmd], &cut);
                assert_eq!(o.status.code(), Some(2), "{cmd} cut at {at}: not MCAP");
                let err = String::from_utf8_lossy(&o.stderr);
                assert!(err.contains("not an MCAP recording"), "{cmd}: {err}");
            }
            continue;
        }
        let o = inspect(&["dump"], &cut);
        let code = o.status.code();
        assert_eq!(
            code,
            Some(0),
            "cut at {at}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let got: Vec<Value> = String::from_utf8(o.stdout)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let got = ids(&got);
        let whole = ends
            .iter()
            .filter(|(end, _)| *end <= at)
            .map(|e| e.1)
            .max()
            .unwrap_or(0);
        assert!(
            got.len() as u64 >= whole,
            "cut at {at}: {} of {whole}",
            got.len()
        );
        assert_eq!(got[..], full[..got.len()], "cut at {at}: not a prefix");
        if at < len - 40 {
            let err = String::from_utf8_lossy(&o.stderr).to_string();
            assert!(err.contains("cut short or damaged"), "cut at {at}: {err}");
        }

        // From the magic on, summary scans what is there, as dump does: exit 0, and the
        // same messages (at least those of every whole chunk before the cut).
        let o = inspect(&["summary", "--json"], &cut);
        assert_eq!(
            o.status.code(),
            Some(0),
            "summary cut at {at}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let s: Value = serde_json::from_slice(&o.stdout)
            .unwrap_or_else(|e| panic!("summary cut at {at}: {e}"));
        let messages = s["messages"]
            .as_u64()
            .unwrap_or_else(|| panic!("summary cut at {at}: {s}"));
        assert!(messages >= whole, "summary at {at}: {messages} of {whole}");
        assert_eq!(messages, got.len() as u64, "summary at {at}: not dump's");
        assert_eq!(s["complete"], false, "summary cut at {at}");
        assert_eq!(s["answered_from"], "full scan", "summary cut at {at}");

        // metrics: 2 while the run metadata is not whole (nothing to report on), 0 on.
        let o = inspect(&["metrics", "--json"], &cut);
        let want = if at >= run_metadata_end { 0 } else { 2 };
        assert_eq!(
            o.status.code(),
            Some(want),
            "metrics cut at {at}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }

    // Damage: bytes overwritten at 30 pseudo-random places, one file each.
    let mut x: u64 = 0x9e3779b97f4a7c15;
    for _ in 0..30 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let at = (x % len) as usize;
        let mut damaged = bytes.clone();
        for (i, b) in damaged[at..(at + 16).min(bytes.len())]
            .iter_mut()
            .enumerate()
        {
            *b ^= 0x5a ^ i as u8;
        }
        std::fs::write(&cut, &damaged).unwrap();
        for cmd in ["dump", "summary", "metrics"] {
            let o = inspect(&[cmd], &cut);
            let code = o.status.code();
            assert!(
                matches!(code, Some(0) | Some(1) | Some(2)),
                "{cmd}, damage at {at}: {:?} {}",
                o.status,
                String::from_utf8_lossy(&o.stderr)
            );
            if cmd == "dump" && code == Some(0) {
                let got: Vec<Value> = String::from_utf8(o.stdout)
                    .unwrap()
                    .lines()
                    .map(|l| serde_json::from_str(l).unwrap())
                    .collect();
                let got = ids(&got);
                // Never garbage: what comes out is the recording's own beginning.
                assert_eq!(got[..], full[..got.len()], "damage at {at}");
            }
        }
    }

    // Not MCAP at all: exit 2 and the reason, for every command.
    let toml = repo_root().join("fleets/paper.toml");
    for cmd in ["summary", "dump", "metrics"] {
        let o = inspect(&[cmd], &toml);
        assert_eq!(o.status.code(), Some(2), "{cmd}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("not an MCAP recording"), "{cmd}: {err}");
        assert!(err.contains("paper.toml"), "{cmd}: {err}");
    }
}

#[test]
fn export_and_plot_refuse_a_file_that_is_not_mcap_and_name_it_once() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let toml = dir.path().join("fleet.mcap");
    std::fs::copy(repo_root().join("fleets/paper.toml"), &toml).unwrap();
    let csv = dir.path().join("csv");
    let export = ["export", "--csv", csv.to_str().unwrap()];
    for file in [&empty, &toml] {
        let name = file.display().to_string();
        for args in [&export[..], &["plot"][..]] {
            let o = inspect(args, file);
            let err = String::from_utf8_lossy(&o.stderr);
            // The user's input: exit 2, not 1.
            assert_eq!(o.status.code(), Some(2), "{args:?} {name}: {err}");
            assert!(err.contains("not an MCAP recording"), "{args:?}: {err}");
            assert_eq!(err.matches(name.as_str()).count(), 1, "{args:?}: {err}");
        }
    }
    assert!(!csv.exists(), "nothing is written");
}

/// `dump | head`: the reader closes the pipe early; dump stops quietly, exit 0 and
/// nothing on stderr (it once printed "Broken pipe" as an error).
#[test]
fn dump_into_a_pipe_closed_early_ends_quietly() {
    use std::io::Read;
    let (coop, _) = recordings();
    let mut c = plant();
    c.args(["inspect", "dump"])
        .arg(coop)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped());
    let mut child = c.spawn().unwrap();
    let mut first = [0u8; 4096];
    child.stdout.take().unwrap().read_exact(&mut first).unwrap();
    // The read end is closed here, with megabytes still to come.
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{:?}", o.status);
    assert!(
        o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(first.starts_with(b"{\"t_s\":"));
}

/// `inspect plot` draws the time-distance diagram of any recording: a PNG and an
/// SVG, one panel per lane, named where it says.
#[test]
fn plot_draws_the_diagram_of_a_recording() {
    let (coop, _) = recordings();
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("diagram");
    let mut c = plant();
    c.args(["inspect", "plot"])
        .arg(coop)
        .arg("--out")
        .arg(&stem);
    let o = run_with_timeout(c, LIMIT);
    let printed = ok_stdout(&o, "plot");
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    assert!(printed.contains(&png.display().to_string()), "{printed}");
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    assert!(bytes.len() > 50_000, "PNG of {} bytes", bytes.len());
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        text.contains("lane a") && text.contains("lane b"),
        "{text:.300}"
    );
}

/// `inspect export --long-csv --fcd` on a real recording: one row per car and tick up
/// to each trip's end (the per-car CSVs' samples), the FCD's vehicle elements the same
/// rows, `--period-s 1` a row a second whose fuel still sums to the trip's; a period
/// that is not a multiple of the step is exit 2 with nothing written.
#[test]
fn export_writes_every_car_in_one_long_csv_and_as_sumo_fcd() {
    let (coop, _) = recordings();
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name);
    let export = |extra: &[&str]| {
        let mut c = plant();
        c.args(["inspect", "export"]).arg(coop).args(extra);
        run_with_timeout(c, LIMIT)
    };
    let (long, fcd, cars) = (p("long.csv"), p("fcd.xml"), p("cars"));
    let o = export(&[
        "--csv",
        cars.to_str().unwrap(),
        "--long-csv",
        long.to_str().unwrap(),
        "--fcd",
        fcd.to_str().unwrap(),
    ]);
    let printed = ok_stdout(&o, "export");
    assert!(printed.contains(&fcd.display().to_string()), "{printed}");

    let text = std::fs::read_to_string(&long).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("time_s,id,kind,x_m,lane,speed_mps,accel_mps2,mode,fuel_g,co2_g")
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // As many rows per car as its per-car CSV, in (time, id) order.
    for id in 1..=16 {
        let own = std::fs::read_to_string(cars.join(format!("car_{id}.csv"))).unwrap();
        let n = rows.iter().filter(|r| r[1] == id.to_string()).count();
        assert_eq!(n, own.lines().count() - 1, "car {id}");
    }
    let key = |r: &Vec<&str>| (r[0].parse::<f64>().unwrap(), r[1].parse::<u32>().unwrap());
    assert!(rows.windows(2).all(|w| key(&w[0]) < key(&w[1])));
    let fcd_text = std::fs::read_to_string(&fcd).unwrap();
    assert_eq!(fcd_text.matches("<vehicle ").count(), rows.len());
    assert!(fcd_text.trim_end().ends_with("</fcd-export>"));

    // A row a second: fewer rows, the same fuel per car.
    let sparse = p("sparse.csv");
    ok_stdout(
        &export(&["--long-csv", sparse.to_str().unwrap(), "--period-s", "1"]),
        "export --period-s 1",
    );
    let fuel_of = |text: &str, id: &str| -> f64 {
        text.lines()
            .skip(1)
            .map(|l| l.split(',').collect::<Vec<_>>())
            .filter(|r| r[1] == id)
            .map(|r| r[8].parse::<f64>().unwrap())
            .sum()
    };
    let sparse_text = std::fs::read_to_string(&sparse).unwrap();
    assert!(sparse_text.lines().count() * 50 < text.lines().count());
    for id in ["1", "9", "16"] {
        let (a, b) = (fuel_of(&text, id), fuel_of(&sparse_text, id));
        assert!((a - b).abs() < 1e-9 * a, "car {id}: {a} vs {b}");
    }

    // A bad period: exit 2, named, nothing written.
    let none = p("none.csv");
    let o = export(&["--long-csv", none.to_str().unwrap(), "--period-s", "0.015"]);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--period-s 0.015"), "{err}");
    assert!(!none.exists());
}

/// `inspect plot`'s options on a real recording: one lane, a time window, no ids, a
/// size; a lane the recording does not have and a window that ends before it starts
/// are exit 2 with nothing drawn.
#[test]
fn plot_takes_a_window_lanes_a_size_and_no_labels() {
    let (coop, _) = recordings();
    let dir = tempfile::tempdir().unwrap();
    let plot = |stem: &str, extra: &[&str]| {
        let mut c = plant();
        c.args(["inspect", "plot"])
            .arg(coop)
            .arg("--out")
            .arg(dir.path().join(stem))
            .args(extra);
        run_with_timeout(c, LIMIT)
    };
    let ids = |svg: &str| {
        // The ids are the texts drawn in a line colour; the axes' are black.
        svg.split("<text")
            .skip(1)
            .filter(|t| !t.contains("fill=\"#000000\""))
            .count()
    };
    ok_stdout(&plot("all", &[]), "plot");
    let all = std::fs::read_to_string(dir.path().join("all.svg")).unwrap();
    assert_eq!(ids(&all), 16, "one id per car of the paper fleet");

    let o = plot(
        "b",
        &[
            "--lanes", "b", "--from", "20", "--to", "40", "--size", "1000x600",
        ],
    );
    ok_stdout(&o, "plot --lanes b");
    let b = std::fs::read_to_string(dir.path().join("b.svg")).unwrap();
    assert!(b.contains("lane b") && !b.contains("lane a"));
    assert!(
        b.contains("width=\"1000\"") && b.contains("height=\"600\""),
        "{b:.300}"
    );
    // Lane b holds 8 of the paper's cars.
    assert_eq!(ids(&b), 8);

    ok_stdout(&plot("bare", &["--no-labels"]), "plot --no-labels");
    let bare = std::fs::read_to_string(dir.path().join("bare.svg")).unwrap();
    assert_eq!(ids(&bare), 0);

    for (stem, args, says) in [
        ("x", &["--lanes", "z"][..], "no lane \"z\""),
        (
            "y",
            &["--from", "30", "--to", "10"][..],
            "--from 30 is not before --to 10",
        ),
        ("z", &["--size", "10x10"][..], "WIDTHxHEIGHT"),
    ] {
        let o = plot(stem, args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {o:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!dir.path().join(format!("{stem}.png")).exists());
        assert!(!dir.path().join(format!("{stem}.svg")).exists());
    }
}

/// The newest message on `topic` at or before `at_ns`, decoded.
fn newest_on(file: &Path, topic: &str, at_ns: u64) -> Value {
    let bytes = std::fs::read(file).unwrap();
    let mut newest = None;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == topic && m.log_time <= at_ns {
            newest = Some(serde_json::from_slice(&m.data).unwrap());
        }
    }
    newest.unwrap_or_else(|| panic!("no {topic} at or before {at_ns} ns"))
}

/// `inspect scene` draws the recording's own `/scene/cars` cubes: the pixel at each
/// car's centre has its cube's colour, at an equal scale on both axes. A recording
/// made with `--no-scene` has no scene topics, and `inspect scene` on it is exit 2
/// with nothing written.
#[test]
fn scene_draws_each_car_where_and_as_its_scene_update_says() {
    let (coop, _) = recordings();
    let dir = tempfile::tempdir().unwrap();
    let png_path = dir.path().join("scene.png");
    let (from_m, to_m, (w, h)) = (-160.0, 40.0, (1600u32, 400u32));
    let mut c = plant();
    c.args(["inspect", "scene"])
        .arg(coop)
        .args([
            "--at", "20", "--from", "-160", "--to", "40", "--size", "1600x400", "--out",
        ])
        .arg(&png_path);
    ok_stdout(&run_with_timeout(c, LIMIT), "scene");

    let decoder = png::Decoder::new(std::fs::File::open(&png_path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut pixels = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut pixels).unwrap();
    assert_eq!((info.width, info.height), (w, h));
    let channels = info.line_size / w as usize;

    let at_ns = 20_000_000_000;
    let road = newest_on(coop, "/scene/road", at_ns);
    let road_y = road["entities"][0]["cubes"][0]["pose"]["position"]["y"]
        .as_f64()
        .unwrap();
    let cars = newest_on(coop, "/scene/cars", at_ns);
    let px_per_m = f64::from(w) / (to_m - from_m);
    let top_m = road_y + f64::from(h) / px_per_m / 2.0;
    let mut seen = 0;
    for e in cars["entities"].as_array().unwrap() {
        let cube = &e["cubes"][0];
        let x = cube["pose"]["position"]["x"].as_f64().unwrap();
        let y = cube["pose"]["position"]["y"].as_f64().unwrap();
        if !(from_m + 5.0..to_m - 5.0).contains(&x) {
            continue;
        }
        let (px, py) = (
            ((x - from_m) * px_per_m).round() as usize,
            ((top_m - y) * px_per_m).round() as usize,
        );
        let at = py * info.line_size + px * channels;
        let got = &pixels[at..at + 3];
        let want: Vec<u8> = ["r", "g", "b"]
            .iter()
            .map(|k| (cube["color"][k].as_f64().unwrap() * 255.0).round() as u8)
            .collect();
        assert_eq!(got, &want[..], "{}: pixel ({px}, {py})", e["id"]);
        seen += 1;
    }
    assert!(seen >= 8, "only {seen} cars in the window at 20 s");

    let bare = dir.path().join("bare.mcap");
    let mut c = plant();
    c.args(["run", "--quiet", "--no-scene", "--duration", "2", "--out"])
        .arg(&bare);
    ok_stdout(&run_with_timeout(c, LIMIT), "run --no-scene");
    let bytes = std::fs::read(&bare).unwrap();
    let topics: Vec<String> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap().channel.topic.clone())
        .collect();
    assert!(!topics.is_empty());
    assert!(
        topics
            .iter()
            .all(|t| !t.starts_with("/scene") && t != "/tf"),
        "--no-scene recorded scene topics"
    );
    let refused = dir.path().join("refused.png");
    let mut c = plant();
    c.args(["inspect", "scene"])
        .arg(&bare)
        .args(["--at", "1", "--out"])
        .arg(&refused);
    let o = run_with_timeout(c, LIMIT);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("no scene topics"));
    assert!(!refused.exists());
}
