//! `plant bench`: the cost of the emulator against the cost of waking every process
//! once per tick, measured side by side in one invocation (BENCHMARKS.md).
//!
//! For each fleet size it runs, `reps` times each, interleaved:
//! - **bare**: the same processes, services and wake-up path (`--bare`: the children
//!   answer every tick at once; the plant publishes the tick, notifies, waits for
//!   every done), with no physics, controllers, channel or recording;
//! - **full**: a real Coop-EAD run with recording on, and again with recording off.
//!
//! Every run lasts `sim_s` of sim time at the 10 ms step. Per run: per-tick wall time
//! (median, p99), sim seconds per wall second, CPU seconds of all processes, per-car
//! per-tick cost, peak resident memory of the plant and of one vehicle process, and
//! recording bytes per sim second.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use shared::fleet::Fleet;
use shared::policy::Policy;

use crate::experiments::fleetgen::{GenOptions, generate};
use crate::launch::{RunOptions, run};
use transport::WakeKind;

#[derive(Debug, Clone)]
pub struct BenchOptions {
    pub cars: Vec<usize>,
    pub reps: usize,
    pub sim_s: f64,
    /// Policy of the full runs.
    pub policy: Policy,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    /// The bare barrier on the given event mechanism.
    Bare(WakeKind),
    Full,
    /// Recording on without the scene topics (`plant run --no-scene`).
    FullNoScene,
    /// Recording on and `--live` on loopback with no client connected.
    FullLive,
    FullNoRecording,
}

impl Mode {
    /// Interleaved in this order; the full runs use the default mechanism.
    const ALL: [Mode; 6] = [
        Mode::Bare(WakeKind::Socket),
        Mode::Bare(WakeKind::Semaphore),
        Mode::Full,
        Mode::FullNoScene,
        Mode::FullLive,
        Mode::FullNoRecording,
    ];

    fn name(self) -> &'static str {
        match self {
            Mode::Bare(WakeKind::Socket) => "bare barrier, socket",
            Mode::Bare(WakeKind::Semaphore) => "bare barrier, semaphore",
            Mode::Full => "full, recording on",
            Mode::FullNoScene => "full, recording on, scene off",
            Mode::FullLive => "full, recording on, --live without a client",
            Mode::FullNoRecording => "full, recording off",
        }
    }

    fn records(self) -> bool {
        matches!(self, Mode::Full | Mode::FullNoScene | Mode::FullLive)
    }
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    median_us: f64,
    p99_us: f64,
    sim_per_wall: f64,
    cpu_s: f64,
    vehicle_rss_mb: f64,
    rec_bytes_per_sim_s: f64,
    /// Most batches queued for the recorder's writer, and how long the loop waited
    /// for it (ms).
    rec_queued: f64,
    rec_blocked_ms: f64,
    /// Context switches per tick, voluntary and involuntary, all processes.
    csw_per_tick: (f64, f64),
}

pub(crate) fn fleet_of(cars: usize) -> Result<Fleet> {
    if cars == 16 {
        return Ok(Fleet::paper());
    }
    generate(&GenOptions {
        cars,
        lanes: 4,
        seed: 1,
        red_s: 30.0,
        green_s: 15.0,
        yellow_s: 3.0,
        gap_m: (20.0, 45.0),
    })
    .map_err(|e| anyhow::anyhow!("generating {cars} cars: {e}"))
}

/// What `getrusage` says of this process and its reaped children so far, added up.
#[derive(Debug, Clone, Copy)]
struct Usage {
    /// CPU seconds, user + system.
    cpu_s: f64,
    /// Context switches: voluntary (a process blocked: a wait), involuntary
    /// (preempted).
    voluntary: f64,
    involuntary: f64,
}

fn usage() -> Usage {
    let get = |who| {
        // SAFETY: rusage is plain data (integers), for which all zeros is a value.
        let mut u: libc::rusage = unsafe { std::mem::zeroed() };
        // SAFETY: getrusage only writes the struct it is given, which lives here.
        unsafe { libc::getrusage(who, &mut u) };
        u
    };
    let (me, kids) = (get(libc::RUSAGE_SELF), get(libc::RUSAGE_CHILDREN));
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    Usage {
        cpu_s: t(me.ru_utime) + t(me.ru_stime) + t(kids.ru_utime) + t(kids.ru_stime),
        voluntary: (me.ru_nvcsw + kids.ru_nvcsw) as f64,
        involuntary: (me.ru_nivcsw + kids.ru_nivcsw) as f64,
    }
}

fn one(fleet: &Fleet, mode: Mode, opts: &BenchOptions, dir: &Path) -> Result<Sample> {
    let sim_s = opts.sim_s;
    let out = dir.join("bench.mcap");
    let mut o = RunOptions::new(fleet.clone(), opts.policy, out.clone());
    o.fleet_source = format!("bench: {} cars", fleet.cars.len());
    o.duration_s = Some(sim_s);
    o.record = mode.records();
    o.scene = mode != Mode::FullNoScene;
    if mode == Mode::FullLive {
        o.live = Some(std::net::SocketAddr::from(([127, 0, 0, 1], 0)));
    }
    // The full runs on the socket, the default and the unit of the table's last
    // column: on the semaphore a full 64-car run hung in `await_done` (2026-12-25,
    // the plant parked on the semaphore with no wake-up coming; issue 17).
    o.wake = WakeKind::Socket;
    if let Mode::Bare(wake) = mode {
        o.bare = true;
        o.wake = wake;
    }
    o.time_ticks = true;
    let u0 = usage();
    let r = run(o)?;
    let u1 = usage();
    if let Ok(dir) = std::env::var("V2X_TICK_TRACE") {
        let text: String = r
            .tick_wall_s
            .iter()
            .map(|t| format!("{:.0}\n", t * 1e6))
            .collect();
        let _ = std::fs::write(
            format!("{dir}/ticks-{}-{mode:?}.txt", fleet.cars.len()),
            text,
        );
    }
    let mut ticks = r.tick_wall_s.clone();
    ticks.sort_by(f64::total_cmp);
    let q = |p: f64| ticks[((ticks.len() - 1) as f64 * p).round() as usize];
    let loop_s: f64 = ticks.iter().sum();
    let bytes = std::fs::metadata(&r.recording).map_or(0, |m| m.len());
    if mode.records() {
        let _ = std::fs::remove_file(&r.recording);
        let _ = std::fs::remove_file(&r.manifest);
    }
    Ok(Sample {
        median_us: q(0.5) * 1e6,
        p99_us: q(0.99) * 1e6,
        sim_per_wall: ticks.len() as f64 * 0.01 / loop_s,
        cpu_s: u1.cpu_s - u0.cpu_s,
        // Of the whole run, start-up and teardown included, per tick of its loop.
        csw_per_tick: (
            (u1.voluntary - u0.voluntary) / ticks.len().max(1) as f64,
            (u1.involuntary - u0.involuntary) / ticks.len().max(1) as f64,
        ),
        vehicle_rss_mb: r.vehicle_peak_rss_kb.unwrap_or(0) as f64 / 1024.0,
        rec_bytes_per_sim_s: if mode.records() {
            bytes as f64 / sim_s
        } else {
            0.0
        },
        rec_queued: r.recorder_lag.max_batches_queued as f64,
        rec_blocked_ms: r.recorder_lag.blocked_s * 1e3,
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn min(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}

/// Run the benchmark; the report as text (a Markdown table).
pub fn bench(opts: &BenchOptions, mut progress: impl FnMut(&str)) -> Result<String> {
    let dir = tempfile_dir()?;
    let mut report = String::new();
    let _ = writeln!(
        report,
        "policy {}, {} s of sim time per run at the 10 ms step, {} repetitions, modes \
         interleaved; min / median over the repetitions.\n",
        opts.policy, opts.sim_s, opts.reps
    );
    let _ = writeln!(
        report,
        "| cars | processes | mode | tick median (us) | tick p99 (us) | sim s / wall s | CPU s | per car-tick (us) | context switches / tick (voluntary, involuntary) | vehicle RSS (MB) | recording (kB / sim s) | writer lag (batches queued, loop blocked ms) | / bare socket |"
    );
    let _ = writeln!(
        report,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let mut wake_ratios = Vec::new();
    for &cars in &opts.cars {
        let fleet = fleet_of(cars)?;
        let modes = Mode::ALL;
        let mut samples: Vec<Vec<Sample>> = vec![Vec::new(); modes.len()];
        for rep in 0..opts.reps {
            for (i, m) in modes.iter().enumerate() {
                progress(&format!(
                    "{cars} cars: {} ({}/{})",
                    m.name(),
                    rep + 1,
                    opts.reps
                ));
                samples[i].push(
                    one(&fleet, *m, opts, &dir)
                        .with_context(|| format!("{cars} cars, {}", m.name()))?,
                );
            }
        }
        wake_ratios.push((cars, rows(&mut report, cars, &modes, &samples)));
    }
    let _ = writeln!(
        report,
        "\nbare barrier, semaphore / socket (median tick, in this run): {}",
        wake_ratios
            .iter()
            .map(|(cars, r)| format!("{cars} cars {r:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if opts.cars.contains(&16) {
        paper_to_the_end(opts, &dir, &mut progress, &mut report)?;
    }
    // SAFETY: rusage is plain data (integers), for which all zeros is a value.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage only writes the struct it is given, which lives here.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let _ = writeln!(
        report,
        "\nplant peak RSS over all runs: {:.1} MB",
        u.ru_maxrss as f64 / 1024.0
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(report)
}

/// The table's rows of one fleet size, from its samples by mode (in `Mode::ALL`'s
/// order); returns the semaphore barrier's median tick over the socket one's.
fn rows(report: &mut String, cars: usize, modes: &[Mode], samples: &[Vec<Sample>]) -> f64 {
    // Full against bare on the same (default) mechanism; the socket barrier
    // against the semaphore one.
    let bare_median = |wake: WakeKind| {
        let i = modes
            .iter()
            .position(|m| *m == Mode::Bare(wake))
            .unwrap_or(0);
        median(samples[i].iter().map(|s| s.median_us).collect())
    };
    let baseline = bare_median(WakeKind::Socket);
    for (i, m) in modes.iter().enumerate() {
        let s = &samples[i];
        let col = |f: fn(&Sample) -> f64| {
            let v: Vec<f64> = s.iter().map(f).collect();
            (min(&v), median(v))
        };
        let (med_min, med_med) = col(|x| x.median_us);
        let (p99_min, p99_med) = col(|x| x.p99_us);
        let (spw_min, spw_med) = col(|x| x.sim_per_wall);
        let (cpu_min, cpu_med) = col(|x| x.cpu_s);
        let rss = median(s.iter().map(|x| x.vehicle_rss_mb).collect());
        let vol = median(s.iter().map(|x| x.csw_per_tick.0).collect());
        let invol = median(s.iter().map(|x| x.csw_per_tick.1).collect());
        let rec = median(s.iter().map(|x| x.rec_bytes_per_sim_s).collect());
        let queued = s.iter().map(|x| x.rec_queued).fold(0.0, f64::max);
        let blocked = s.iter().map(|x| x.rec_blocked_ms).fold(0.0, f64::max);
        let ratio = format!("{:.2}", med_med / baseline);
        let _ = writeln!(
            report,
            "| {cars} | {} | {} | {med_min:.0} / {med_med:.0} | {p99_min:.0} / {p99_med:.0} | {spw_min:.1} / {spw_med:.1} | {cpu_min:.2} / {cpu_med:.2} | {:.2} | {vol:.1}, {invol:.1} | {rss:.1} | {} | {} | {ratio} |",
            cars + 2,
            m.name(),
            med_med / cars as f64,
            if m.records() {
                format!("{:.0}", rec / 1e3)
            } else {
                "-".into()
            },
            if m.records() {
                format!(
                    "{queued:.0} of {}, {blocked:.1}",
                    crate::recording::writer::BATCHES
                )
            } else {
                "-".into()
            },
        );
    }
    bare_median(WakeKind::Semaphore) / baseline
}

/// The paper scenario as `plant run` runs it (default settings, recording on), from
/// the first tick to the last car's trip end, under both policies: the speed a user
/// sees. The lockstep loop's sim s / wall s, and the wall time of the whole command
/// (start-up, loop, reaping, the metrics read back from the recording).
fn paper_to_the_end(
    opts: &BenchOptions,
    dir: &Path,
    progress: &mut impl FnMut(&str),
    report: &mut String,
) -> Result<()> {
    let _ = writeln!(
        report,
        "\nThe paper scenario to the end (`plant run`, default settings, recording on), \
         {} repetitions; min / median:\n",
        opts.reps
    );
    let _ = writeln!(
        report,
        "| policy | sim s | loop: sim s / wall s | whole command: wall s | recording (MB) |"
    );
    let _ = writeln!(report, "|---|---|---|---|---|");
    for policy in Policy::ALL {
        let (mut speed, mut whole, mut sim, mut mb) = (Vec::new(), Vec::new(), 0.0, 0.0);
        for rep in 0..opts.reps {
            progress(&format!(
                "paper scenario, {policy} ({}/{})",
                rep + 1,
                opts.reps
            ));
            let out = dir.join("paper.mcap");
            let mut o = RunOptions::new(Fleet::paper(), policy, out.clone());
            o.fleet_source = "bench: the paper fleet".into();
            o.time_ticks = true;
            let t0 = Instant::now();
            let r = run(o).with_context(|| format!("the paper scenario, {policy}"))?;
            // As `plant run` does before it prints its table.
            crate::inspect::metrics::from_file(&r.recording)?;
            whole.push(t0.elapsed().as_secs_f64());
            let loop_s: f64 = r.tick_wall_s.iter().sum();
            sim = r.tick_wall_s.len() as f64 * 0.01;
            speed.push(sim / loop_s);
            mb = std::fs::metadata(&r.recording).map_or(0, |m| m.len()) as f64 / 1e6;
            let _ = std::fs::remove_file(&r.recording);
            let _ = std::fs::remove_file(&r.manifest);
        }
        let _ = writeln!(
            report,
            "| {policy} | {sim:.2} | {:.1} / {:.1} | {:.2} / {:.2} | {mb:.1} |",
            min(&speed),
            median(speed.clone()),
            min(&whole),
            median(whole.clone()),
        );
    }
    Ok(())
}

fn tempfile_dir() -> Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!("v2x-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}
