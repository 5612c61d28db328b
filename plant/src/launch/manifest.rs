//! The volatile facts of a run (process ids, run id, the date, how fast the loop
//! ran), kept beside the recording in `<recording>.run.json` so that the recording
//! itself stays a pure function of its inputs.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::children::ChildInfo;
use crate::recording::writer::RecorderLag;

/// How fast the lockstep loop ran (wall clock: for the manifest, never the recording).
pub struct LoopSpeed {
    pub ticks: u64,
    pub sim_s: f64,
    pub wall_s: f64,
}

/// Wall time of a run's phases around the loop (s): from `plant run`'s start until
/// the run's services existed (`services_s`), until every process present at t = 0 was started (`spawn_s`) and until every port was
/// connected, the first tick's start (`first_tick_s`, which includes `spawn_s`);
/// from the stop tick until every process was reaped (`teardown_s`).
#[derive(Debug, Clone, Copy, Default)]
pub struct Phases {
    /// Until the run's domain, its services and the plant's ports existed.
    pub services_s: f64,
    pub spawn_s: f64,
    pub first_tick_s: f64,
    pub teardown_s: f64,
}

/// Write `<recording>.run.json` and return its path.
/// Each child's `started_s` and `exited_s` are sim times: the tick it was started in
/// (0 before the first), and the tick the plant saw it exited in (null: still running
/// at the stop tick). A car that enters during the run starts its process then; one
/// whose trip ends exits.
pub fn write_manifest(
    recording: &Path,
    run_id: &str,
    children: &[ChildInfo],
    speed: &LoopSpeed,
    phases: &Phases,
    membership: &super::lockstep::Membership,
    lag: &RecorderLag,
) -> Result<PathBuf> {
    let path = crate::recording::writer::manifest_path(recording);
    let mut procs = vec![serde_json::json!({"role": "plant", "pid": std::process::id()})];
    let sim_s = |k: u64| k as f64 * speed.sim_s / (speed.ticks.max(1) as f64);
    procs.extend(children.iter().map(|c| {
        serde_json::json!({
            "role": c.role,
            "pid": c.pid,
            "started_s": sim_s(c.started_k),
            "exited_s": c.exited_k.map(sim_s),
        })
    }));
    let body = serde_json::json!({
        "run_id": run_id,
        // The build that made the run (`launch::build_id`): a resumed sweep says when
        // it keeps runs of another build.
        "build": super::build::build_id()?,
        "recorded_at_utc": humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
        "transport": "iceoryx2 ipc",
        "processes": procs,
        "loop": {
            "ticks": speed.ticks,
            "sim_s": speed.sim_s,
            "wall_s": speed.wall_s,
            "sim_s_per_wall_s": speed.sim_s / speed.wall_s.max(1e-9),
        },
        "startup": {
            "services_s": phases.services_s,
            "spawn_s": phases.spawn_s,
            "first_tick_s": phases.first_tick_s,
        },
        "teardown_s": phases.teardown_s,
        // Cars that joined or left the running lockstep, and how long it stood still
        // for them (wall time).
        "membership": {
            "joined": membership.joined,
            "join_wait_s": membership.join_wait_s,
            "left": membership.left,
            "leave_wait_s": membership.leave_wait_s,
        },
        // How far the recorder's writer fell behind: batches queued at most (of the
        // bound) and the time the loop waited for it.
        "recorder": {
            "max_batches_queued": lag.max_batches_queued,
            "batches": lag.batches,
            "loop_waited_s": lag.blocked_s,
        },
    });
    std::fs::write(&path, serde_json::to_string_pretty(&body)?)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Peak resident memory (`VmHWM`, kB) of a live process.
pub fn peak_rss_kb(pid: u32) -> Option<u64> {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()?
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// The run's progress by sim time: a bar to `duration_s` with its ETA when the run
/// has a duration, else a running count (a run ends when its last trip does, which
/// nobody knows in advance). Its position is in ticks; the message says sim time,
/// the speed and the trips done.
pub fn progress_bar(show: bool, duration_ticks: Option<u64>) -> Option<indicatif::ProgressBar> {
    if !show {
        return None;
    }
    let (pb, template) = match duration_ticks {
        Some(n) => (
            indicatif::ProgressBar::new(n),
            "{spinner} [{elapsed_precise}] {bar:30} {percent:>3}% eta {eta}, {msg}",
        ),
        None => (
            indicatif::ProgressBar::no_length(),
            "{spinner} [{elapsed_precise}] {msg}",
        ),
    };
    pb.set_style(
        indicatif::ProgressStyle::with_template(template)
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    Some(pb)
}

/// A spinner for start-up (`processes` started, their ports connecting), on stderr.
pub fn startup_spinner(show: bool, processes: usize) -> Option<indicatif::ProgressBar> {
    if !show {
        return None;
    }
    let s = indicatif::ProgressBar::new_spinner();
    s.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{spinner}} [{{elapsed_precise}}] starting {processes} processes: {{msg}}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    Some(s)
}
