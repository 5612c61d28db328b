//! `plant bench --arterial`: the example arterial (`fleets/arterial.toml`) with a
//! longer demand, as `plant run` runs it (recording on, one process per car entering
//! and leaving), under each policy: the speed of the loop, the processes alive at
//! most, and the memory of the whole emulator sampled while it runs (BENCHMARKS.md).

use std::fmt::Write as _;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use shared::fleet::Fleet;
use shared::policy::Policy;

use crate::launch::{RunOptions, run};

/// The example, built in so the benchmark runs from any directory.
const ARTERIAL_TOML: &str = include_str!("../../../fleets/arterial.toml");

/// How often the memory sampler reads `/proc` (wall time).
const SAMPLE_EVERY: Duration = Duration::from_millis(500);

/// The example arterial with its flows lasting `demand_s`.
pub fn example(demand_s: f64) -> Result<Fleet> {
    let mut fleet =
        Fleet::from_toml_str(ARTERIAL_TOML, "fleets/arterial.toml").map_err(|e| anyhow!("{e}"))?;
    for f in &mut fleet.flows {
        f.to_s = demand_s;
    }
    Ok(fleet)
}

/// Memory of this process and its children, summed, MB.
#[derive(Debug, Clone, Copy, Default)]
struct Memory {
    /// Resident set sizes added up: shared pages (the iceoryx2 segments) count once
    /// in every process that maps them, so this overstates.
    rss_mb: f64,
    /// Proportional set sizes: each shared page split among its processes, the
    /// machine's memory as it is actually used.
    pss_mb: f64,
    processes: usize,
}

/// One reading of `/proc`: this process and every process whose parent it is.
fn memory_now() -> Memory {
    let me = std::process::id();
    let field = |text: &str, key: &str| -> f64 {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    let mut m = Memory::default();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return m;
    };
    for entry in dir.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(status) = std::fs::read_to_string(format!("/proc/{pid}/status")) else {
            continue;
        };
        if pid != me && field(&status, "PPid:") as u32 != me {
            continue;
        }
        let rollup =
            std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).unwrap_or_default();
        m.rss_mb += field(&status, "VmRSS:") / 1024.0;
        m.pss_mb += field(&rollup, "Pss:") / 1024.0;
        m.processes += 1;
    }
    m
}

/// Samples [`memory_now`] on a thread until dropped; keeps the peaks.
struct Sampler {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Memory>>,
}

impl Sampler {
    fn start() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut peak = Memory::default();
            while !flag.load(Ordering::Relaxed) {
                let m = memory_now();
                peak.rss_mb = peak.rss_mb.max(m.rss_mb);
                peak.pss_mb = peak.pss_mb.max(m.pss_mb);
                peak.processes = peak.processes.max(m.processes);
                std::thread::sleep(SAMPLE_EVERY);
            }
            peak
        });
        Self {
            stop,
            thread: Some(thread),
        }
    }

    fn peak(mut self) -> Memory {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }
}

/// Vehicle processes over the run from the manifest: how many, and alive at most at
/// once (by their start and exit ticks).
fn vehicle_lives(manifest: &Path) -> Result<(usize, usize)> {
    let text = std::fs::read_to_string(manifest)
        .with_context(|| format!("reading {}", manifest.display()))?;
    let m: serde_json::Value = serde_json::from_str(&text)?;
    let mut changes: Vec<(f64, i64)> = Vec::new();
    for p in m["processes"].as_array().into_iter().flatten() {
        if !p["role"].as_str().is_some_and(|r| r.starts_with("vehicle")) {
            continue;
        }
        changes.push((p["started_s"].as_f64().unwrap_or(0.0), 1));
        if let Some(e) = p["exited_s"].as_f64() {
            changes.push((e, -1));
        }
    }
    let count = changes.iter().filter(|c| c.1 == 1).count();
    // Exits before starts at the same time: a process replaced at once is one alive.
    changes.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let (mut alive, mut most) = (0i64, 0i64);
    for (_, d) in changes {
        alive += d;
        most = most.max(alive);
    }
    Ok((count, most as usize))
}

/// Run the example arterial with `demand_s` of demand under each of `policies`; the
/// report as a Markdown table.
pub fn bench(demand_s: f64, policies: &[Policy], mut progress: impl FnMut(&str)) -> Result<String> {
    let dir = std::env::temp_dir().join(format!("v2x-bench-arterial-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let fleet = example(demand_s)?;
    // The runs use seed 0 (`RunOptions::new`).
    let released = fleet.clone().released(0).cars.len();
    let mut report = String::new();
    let _ = writeln!(
        report,
        "fleets/arterial.toml with {demand_s} s of demand (700 veh/h/lane on 2 lanes, \
         Poisson, seed 0), as `plant run` runs it, recording on; memory sampled from \
         /proc every {} ms.\n",
        SAMPLE_EVERY.as_millis()
    );
    let _ = writeln!(
        report,
        "| policy | vehicles released / started | trips unfinished at the end | alive at most | sim s | sim s / wall s | wall s | peak memory, all processes: PSS / RSS sum (MB) | plant peak RSS so far (MB) | recording (MB) |"
    );
    let _ = writeln!(report, "|---|---|---|---|---|---|---|---|---|---|");
    for &policy in policies {
        progress(&format!("the arterial, {policy}, {demand_s} s of demand"));
        let out = dir.join(format!("arterial-{policy}.mcap"));
        let mut o = RunOptions::new(fleet.clone(), policy, out);
        o.fleet_source = "bench: fleets/arterial.toml".into();
        o.time_ticks = true;
        let sampler = Sampler::start();
        let t0 = Instant::now();
        let r = run(o).with_context(|| format!("the arterial, {policy}"));
        let wall_s = t0.elapsed().as_secs_f64();
        let peak = sampler.peak();
        let r = r?;
        // A policy that cannot keep up with the demand reaches the run's time limit
        // with trips unfinished: still a measure of speed and memory, reported so.
        let unfinished = match r.ending {
            crate::launch::Ending::Complete => 0,
            crate::launch::Ending::Unfinished { cars, .. } => cars,
            other => {
                return Err(other
                    .stopped()
                    .map_or_else(|| anyhow!("stopped"), Into::into));
            }
        };
        let (vehicles, alive) = vehicle_lives(&r.manifest)?;
        let loop_s: f64 = r.tick_wall_s.iter().sum();
        let sim_s = r.tick_wall_s.len() as f64 * 0.01;
        let mb = std::fs::metadata(&r.recording).map_or(0, |m| m.len()) as f64 / 1e6;
        let _ = std::fs::remove_file(&r.recording);
        let _ = std::fs::remove_file(&r.manifest);
        let _ = writeln!(
            report,
            "| {policy} | {released} / {vehicles} | {unfinished} | {alive} | {sim_s:.1} | {:.1} | {wall_s:.0} | {:.0} / {:.0} | {:.1} | {mb:.0} |",
            sim_s / loop_s.max(1e-9),
            peak.pss_mb,
            peak.rss_mb,
            plant_peak_rss_mb(),
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(report)
}

/// This process's peak resident memory so far, MB.
fn plant_peak_rss_mb() -> f64 {
    // SAFETY: rusage is plain data (integers), for which all zeros is a value.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage only writes the struct it is given, which lives here.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    u.ru_maxrss as f64 / 1024.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_example_takes_the_demand_asked_for() {
        let f = example(1800.0).unwrap();
        assert_eq!(f.intersections.len(), 4);
        assert!(f.flows.iter().all(|f| f.to_s == 1800.0));
        // 700 veh/h/lane on two lanes for half an hour: about 700 cars.
        let n = f.released(0).cars.len();
        assert!((600..800).contains(&n), "{n}");
    }

    #[test]
    fn memory_counts_this_process() {
        let m = memory_now();
        assert!(m.processes >= 1 && m.rss_mb > 0.0, "{m:?}");
    }
}
