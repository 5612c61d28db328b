//! `cargo bench -p plant --bench inspect`: how `plant inspect` copes with a large
//! recording. It writes a recording of about `V2X_BENCH_GB` GB (default 1) with the
//! plant's own recorder (64 cars: sensed and command at 100 Hz, BSM at 10 Hz, SPaT,
//! channel decisions, as a run writes them, with values that vary like a run's), then
//! runs the release `plant inspect summary`, `dump` (to /dev/null) and `metrics` on
//! it as child processes and reports for each the wall time, the throughput in MB of
//! recording per second and the peak resident memory (from `wait4`).
//!
//! Method and results: BENCHMARKS.md.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use plant::experiments::fleetgen::{GenOptions, generate};
use plant::recording::writer::{Record, Recorder, RunInfo};
use shared::msg::{Bsm, Command as Cmd, Decision, MsgClass, Sensed, Spat, Tick};

const CARS: usize = 64;
const STEP_S: f64 = 0.01;

// A synthetic run written message by message, each topic in the recorder's shape.
#[allow(clippy::too_many_lines)]
fn write_recording(path: &Path, target_bytes: u64) -> (u64, f64) {
    let fleet = generate(&GenOptions {
        cars: CARS,
        lanes: 4,
        seed: 7,
        red_s: 30.0,
        green_s: 15.0,
        yellow_s: 3.0,
        gap_m: (20.0, 45.0),
    })
    .expect("a generated fleet");
    let ids: Vec<u32> = fleet.cars.iter().map(|c| c.id).collect();
    let mut rec = Recorder::start(
        path,
        RunInfo {
            fleet_toml: toml::to_string(&fleet).unwrap(),
            fleet_source: "bench: generated 64 cars".into(),
            policy: shared::policy::Policy::Coop,
            seed: 0,
            step_s: STEP_S,
            faults_toml: String::new(),
            faults_source: "ideal channel".into(),
            car_ids: ids.clone(),
            // What the inspector reads; the scene topics it only skips.
            scene: None,
        },
    )
    .expect("recorder");
    let start = Instant::now();
    let mut k: u64 = 0;
    let mut x: Vec<f64> = fleet.cars.iter().map(|c| -c.distance_m).collect();
    let mut v: Vec<f64> = fleet.cars.iter().map(|c| c.speed_mps).collect();
    loop {
        let t_s = k as f64 * STEP_S;
        rec.record(
            k,
            Record::Tick(Tick {
                k,
                t_s,
                stop: 0,
                _pad: [0; 7],
            }),
        );
        for (i, &id) in ids.iter().enumerate() {
            // A gentle, car-specific speed oscillation: numbers like a run's.
            let a = 0.8 * ((t_s * 0.3 + i as f64).sin());
            v[i] = (v[i] + a * STEP_S).clamp(0.0, 17.88);
            x[i] += v[i] * STEP_S;
            let s = Sensed {
                k,
                t_s,
                id,
                lane: (i % 4) as u8,
                has_lead: (i % 8 != 0) as u8,
                x_front_m: x[i],
                speed_mps: v[i],
                accel_mps2: a,
                gap_m: if i % 8 != 0 {
                    5.0 + a.abs() * 3.0
                } else {
                    f64::NAN
                },
                rel_speed_mps: if i % 8 != 0 { a * 0.1 } else { f64::NAN },
                lead_accel_mps2: if i % 8 != 0 { a * 0.9 } else { f64::NAN },
                ..Sensed::default()
            };
            rec.record(k, Record::Sensed(i, s));
            rec.record(
                k,
                Record::Command(
                    i,
                    Cmd {
                        k,
                        id,
                        target_lane: s.lane,
                        mode: 6,
                        accel_mps2: a * 1.01,
                        planned_arrival_s: 30.0 + i as f64,
                        ..Cmd::default()
                    },
                ),
            );
            if k % 10 == (i as u64 % 10) {
                rec.record(
                    k,
                    Record::Bsm(
                        i,
                        Bsm {
                            k,
                            id,
                            msg_cnt: (k / 10) as u32,
                            lane: s.lane,
                            x_m: x[i] - 1.0,
                            speed_mps: v[i],
                            accel_mps2: a,
                            length_m: 5.0,
                            width_m: 1.8,
                            planned_arrival_s: 30.0 + i as f64,
                            ..Bsm::default()
                        },
                    ),
                );
                // Its receptions of a few neighbours' BSMs, as one batch.
                let heard: Vec<Decision> = (1..=4u32)
                    .map(|r| Decision {
                        sent_k: k,
                        sender: ids[(i + r as usize) % CARS],
                        receiver: id,
                        seq: (k / 10) as u32,
                        class: MsgClass::Bsm as u8,
                        delivered: 1,
                        latency_ticks: 1,
                        distance_m: 10.0 * r as f64,
                        ..Decision::default()
                    })
                    .collect();
                rec.record_decisions(k, id, &heard);
            }
        }
        if k.is_multiple_of(10) {
            rec.record(
                k,
                Record::Spat(Spat {
                    k,
                    msg_cnt: (k / 10) as u32,
                    t_s,
                    ..Spat::default()
                }),
            );
            // The file grows in whole chunks; look at it now and then.
            if k.is_multiple_of(10_000)
                && std::fs::metadata(path).map_or(0, |m| m.len()) >= target_bytes
            {
                break;
            }
        }
        k += 1;
    }
    rec.finish().expect("finished recording");
    let bytes = std::fs::metadata(path).unwrap().len();
    println!(
        "wrote {} ({:.2} GB, {:.0} s of sim time, {CARS} cars) in {:.1} s",
        path.display(),
        bytes as f64 / 1e9,
        k as f64 * STEP_S,
        start.elapsed().as_secs_f64()
    );
    (bytes, k as f64 * STEP_S)
}

/// Run `plant args...` with stdout to /dev/null; wall seconds, peak RSS (MB) and the
/// exit code. The peak is the child's own `VmHWM` (reset by exec, unlike `ru_maxrss`
/// of a child, which counts the parent's pages it started with), polled every 2 ms.
fn measure(plant: &Path, args: &[&str]) -> (f64, f64, i32) {
    let start = Instant::now();
    let mut child = Command::new(plant)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn plant");
    let status_file = format!("/proc/{}/status", child.id());
    let mut peak_kb = 0u64;
    let status = loop {
        if let Ok(text) = std::fs::read_to_string(&status_file)
            && let Some(kb) = text
                .lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        {
            peak_kb = peak_kb.max(kb);
        }
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    };
    let wall = start.elapsed().as_secs_f64();
    (wall, peak_kb as f64 / 1024.0, status.code().unwrap_or(-1))
}

/// Peak resident memory (MB) no inspect command may exceed on the bench file: each
/// holds one decompressed chunk (4 MiB) and its own small state, so the bound does
/// not grow with the file (measured: 7-12 MB on 1 GB).
const PEAK_RSS_BOUND_MB: f64 = 64.0;

fn main() {
    // `cargo bench` passes `--bench`; nothing else is taken from the command line.
    let gb: f64 = std::env::var("V2X_BENCH_GB")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.0);
    let plant = PathBuf::from(env!("CARGO_BIN_EXE_plant"));
    let dir = std::env::var_os("V2X_BENCH_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("v2x-bench-inspect"));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("large.mcap");
    let (bytes, sim_s) = write_recording(&file, (gb * 1e9) as u64);
    let f = file.to_str().unwrap();
    let mb = bytes as f64 / 1e6;
    println!(
        "\n{:<34} {:>9} {:>10} {:>13}",
        "command", "wall_s", "MB/s", "peak_RSS_MB"
    );
    for (name, args) in [
        ("inspect summary", vec!["inspect", "summary", f]),
        (
            "inspect dump (all, to /dev/null)",
            vec!["inspect", "dump", f],
        ),
        (
            "inspect dump --topic '/rsu/*'",
            vec!["inspect", "dump", f, "--topic", "/rsu/*"],
        ),
        ("inspect metrics", vec!["inspect", "metrics", f]),
    ] {
        let (wall, rss, code) = measure(&plant, &args);
        assert_eq!(code, 0, "{name} failed");
        // Bounded memory: a chunk at a time (4 MiB of data), whatever the file's size.
        assert!(
            rss < PEAK_RSS_BOUND_MB,
            "{name}: peak RSS {rss:.1} MB on a {mb:.0} MB file"
        );
        println!(
            "{name:<34} {wall:>9.3} {:>10.0} {rss:>13.1}",
            if name == "inspect summary" {
                f64::NAN
            } else {
                mb / wall
            }
        );
    }
    // summary answers from the summary section, without reading the chunks.
    let out = Command::new(&plant)
        .args(["inspect", "summary", "--json", f])
        .output()
        .expect("run summary");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("\"answered_from\": \"summary section\"")
            || text.contains("\"answered_from\":\"summary section\""),
        "summary did not answer from the summary section: {text:.400}"
    );
    println!("\nrecording: {mb:.0} MB, {sim_s:.0} s sim, {CARS} cars; removed afterwards");
    let _ = std::fs::remove_file(&file);
}
