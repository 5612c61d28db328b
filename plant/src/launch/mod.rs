//! `plant run`: the launcher and the lockstep loop.
//!
//! Start-up ([`run`]): validate, clean what dead launchers left, create every service
//! sized from the fleet, spawn the RSU and one process per vehicle
//! ([`children`]), wait until every port exists. Each tick ([`lockstep`]): publish
//! every car's sensing and the tick, wake everyone, wait (event-driven) until every
//! child said done with k, collect commands and broadcasts, record, integrate to k+1.
//! Stop: a stop tick, reap the children, remove the run's shared-memory files, finish
//! the recording, write the manifest ([`manifest`]).

mod build;
mod children;
mod lockstep;
mod manifest;
mod options;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use transport::{Domain, Role, RunServices, RunSize};

pub use crate::BadArgument;
pub use build::build_id;
pub use lockstep::{Answerer, Membership, SlotState, Trip};
pub use manifest::{Phases, peak_rss_kb};
pub use options::{
    DEFAULT_ANSWER_TIMEOUT_S, DEFAULT_MAX_SIM_S, DEFAULT_STARTUP_TIMEOUT_S, HALT_DECEL_MPS2,
    NodeFailure, RunLimits, RunOptions, Scenario, check_duration, check_fresh, check_out_dir,
    check_out_file, check_realtime, check_step,
};

use crate::recording::writer::{Record, Recorder, RecorderLag, RunInfo};
use crate::world::World;
use children::{ChildArgs, Children};
use lockstep::{Flow, Lockstep, LockstepParts, PlantPorts};
use manifest::{LoopSpeed, progress_bar, write_manifest};

/// How a run ended, for the exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Every car finished its trip, or the `--duration` asked for was reached.
    Complete,
    /// The time limit of a run without `--duration` (`--max-sim-s`) came with this many
    /// trips unfinished: the scenario cannot finish (a `trip_unfinished` event each).
    Unfinished { cars: u32, limit_ms: u64 },
    /// SIGINT or SIGTERM: the number of the signal.
    Signalled(i32),
    /// A child process died and the run was stopped (`NodeFailure::Abort`).
    NodeFailed,
}

impl Ending {
    /// The run did not complete: why, as an error for a caller that stops there.
    pub fn stopped(self) -> Option<Stopped> {
        match self {
            Ending::Complete => None,
            Ending::Unfinished { cars, limit_ms } => Some(Stopped::Unfinished { cars, limit_ms }),
            Ending::Signalled(sig) => Some(Stopped::Signalled(sig)),
            Ending::NodeFailed => Some(Stopped::NodeFailed),
        }
    }
}

/// A run stopped before its end: the typed outcome a caller passes up (a sweep stops
/// its other runs on it; the command line turns it into the exit code).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Stopped {
    #[error("stopped by signal {0}; the recording is complete up to there")]
    Signalled(i32),
    #[error(
        "a process of the run died (see the node_failed event); stopped, the recording \
         is complete up to there"
    )]
    NodeFailed,
    #[error(
        "{cars} trip(s) unfinished at the {} s limit: the scenario cannot finish in it \
         (see the trip_unfinished and stalled_past_line events; --max-sim-s raises the \
         limit)",
        *limit_ms as f64 / 1000.0
    )]
    Unfinished { cars: u32, limit_ms: u64 },
}

pub struct RunResult {
    pub ending: Ending,
    pub recording: PathBuf,
    pub manifest: PathBuf,
    /// Wall time of every tick of the lockstep loop (s).
    pub tick_wall_s: Vec<f64>,
    /// Peak resident memory of the first vehicle process (kB), read before it exits.
    pub vehicle_peak_rss_kb: Option<u64>,
    /// How far the recorder's writer fell behind the loop.
    pub recorder_lag: RecorderLag,
    /// Wall time of start-up and teardown.
    pub phases: Phases,
    /// Cars joining and leaving the running lockstep, and what they cost it.
    pub membership: lockstep::Membership,
    /// `--live`: what the viewers got.
    pub live: Option<crate::live::LiveReport>,
}

/// Removes the run's shared-memory files when the run ends, however it ends.
struct DomainGuard(String);

impl Drop for DomainGuard {
    fn drop(&mut self) {
        transport::remove_domain_files(&self.0);
    }
}

/// The run's domain and the files its children read, made before any child starts.
struct RunDomain {
    run_id: String,
    domain: Domain,
    fleet_path: PathBuf,
    fleet_toml: String,
    faults_path: PathBuf,
    faults_toml: String,
}

/// Run one scenario to its end: start-up, the lockstep loop, the stop.
pub fn run(opts: RunOptions) -> Result<RunResult> {
    let started = Instant::now();
    children::check_binaries()?;
    // What the run runs, and its recording keeps: every flow's cars for this seed.
    let fleet = opts.fleet.clone().released(opts.seed);
    let opts = RunOptions { fleet, ..opts };
    remove_stale_runs();
    // Signals: the first SIGINT/SIGTERM asks for a clean stop.
    let signal = match &opts.stop_signal {
        Some(s) => Arc::clone(s),
        None => stop_signal()?,
    };
    transport::raise_nofile_limit();
    let d = make_domain(&opts)?;
    let _cleanup = DomainGuard(d.run_id.clone());
    // Listening before any process starts: a port in use stops the run here.
    let live = start_live(&opts, &d.run_id)?;

    let nodes = d.domain.nodes("plant", opts.wake)?;
    let ids: Vec<u32> = opts.fleet.cars.iter().map(|c| c.id).collect();
    let rsu_ids: Vec<u32> = opts.fleet.intersections.iter().map(|i| i.id).collect();
    let size = RunSize {
        vehicles: ids.len(),
        rsus: rsu_ids.len(),
    };
    let services = RunServices::build(&nodes, Role::Creator, size, &ids)?;
    let ports = PlantPorts::open(&services)?;
    // After the plant's `done` listener exists, so that the watch's notifier finds it
    // whole when it is made: on the semaphore, a full bench run hung with the plant
    // parked in `await_done` and the watch's wake-ups not reaching it (issue 17).
    // Dropped before `_cleanup` removes the domain's files.
    let _watch = transport::DoneWatch::start(&d.domain, size, opts.wake, lockstep::DONE_POLL)?;
    let services_s = started.elapsed().as_secs_f64();
    let child_args = ChildArgs {
        run_id: d.run_id.clone(),
        fleet_path: d.fleet_path.clone(),
        faults_path: d.faults_path.clone(),
        step_s: opts.step_s,
        seed: opts.seed,
        policy: opts.policy,
        bare: opts.bare,
        wake: opts.wake,
    };
    // Cars entering later start their processes as they come.
    let present: Vec<bool> = opts.fleet.cars.iter().map(|c| c.enter_s == 0.0).collect();
    let mut children = Children::spawn(child_args, &ids, |i| present[i], &rsu_ids)?;
    let spawn_s = started.elapsed().as_secs_f64();
    let startup = manifest::startup_spinner(opts.show_progress, ids.len() + rsu_ids.len());
    services
        .wait_until_connected(
            Duration::from_secs_f64(opts.startup_timeout_s),
            &present,
            |connected, wanted| {
                if let Some(s) = &startup {
                    s.set_message(format!("{connected} of {wanted} ports connected"));
                    s.tick();
                }
                children.check_alive()
            },
        )
        .context("starting the run (--startup-timeout-s sets how long it may take)")?;
    if let Some(s) = startup {
        s.finish_and_clear();
    }
    // Every node and port exists now: no other user may read or write any of it.
    transport::restrict_domain_permissions(&d.run_id);

    let recorder = start_recorder(&opts, &d, &ids, live.as_ref())?;
    let lockstep = Lockstep::build(LockstepParts {
        services,
        ports,
        world: World::new(&opts.fleet, opts.step_s),
        recorder,
        children,
        step_s: opts.step_s,
        on_node_failure: opts.on_node_failure,
        answer_timeout: Duration::from_secs_f64(opts.answer_timeout_s),
        bare: opts.bare,
        signal,
    });
    let phases = Phases {
        services_s,
        spawn_s,
        first_tick_s: started.elapsed().as_secs_f64(),
        teardown_s: 0.0,
    };
    let mut result = run_loop(&opts, &d.run_id, lockstep, phases)?;
    // The recording is finished: the viewers get what is queued for them, then go.
    result.live = live.map(|l| l.finish(Duration::from_secs(2)));
    Ok(result)
}

/// `--live`: the server, listening, its address said on stderr.
fn start_live(opts: &RunOptions, run_id: &str) -> Result<Option<crate::live::LiveServer>> {
    let Some(addr) = opts.live else {
        return Ok(None);
    };
    let server = crate::live::LiveServer::start(addr, run_id)?;
    eprintln!(
        "plant: live: ws://{} (Foxglove: Open connection > Foxglove WebSocket)",
        server.addr()
    );
    Ok(Some(server))
}

/// The recorder of the run (none for benchmarks without one), feeding `live`.
fn start_recorder(
    opts: &RunOptions,
    d: &RunDomain,
    ids: &[u32],
    live: Option<&crate::live::LiveServer>,
) -> Result<Recorder> {
    let mut recorder = if !opts.record || opts.bare {
        Recorder::disabled(&opts.out)
    } else {
        Recorder::start_with_tap(
            &opts.out,
            RunInfo {
                fleet_toml: d.fleet_toml.clone(),
                fleet_source: opts.fleet_source.clone(),
                policy: opts.policy,
                seed: opts.seed,
                step_s: opts.step_s,
                faults_toml: d.faults_toml.clone(),
                faults_source: opts.faults_source.clone(),
                car_ids: ids.to_vec(),
                scene: opts
                    .scene
                    .then(|| crate::recording::scene::SceneSetup::of(&opts.fleet)),
            },
            live.map(crate::live::LiveServer::tap),
        )?
    };
    if live.is_some() && opts.realtime.is_some() {
        recorder.hand_over_every(LIVE_HAND_OVER_TICKS);
    }
    Ok(recorder)
}

/// With `--live --realtime`, the loop hands the recorder's batch over every 10 ticks
/// (0.1 s of sim time), so a viewer is never further behind; the file is the same.
/// Paced, the loop leaves the writer the time for it. Unpaced, batches go when full
/// (about 80 ticks at 16 cars: a few ms of wall time at full speed): smaller ones
/// would make the loop wait for a writer that a loaded machine starves (measured:
/// 16 cars at half speed beside a sweep).
const LIVE_HAND_OVER_TICKS: u64 = 10;

/// `--realtime F`: wait until tick `k` is due, `k * step / F` after the loop began.
fn pace(loop_started: Instant, k: u64, step_s: f64, factor: f64) {
    let due = Duration::from_secs_f64(k as f64 * step_s / factor);
    if let Some(wait) = due.checked_sub(loop_started.elapsed()) {
        std::thread::sleep(wait);
    }
}

/// A flag that holds the number of the first SIGINT or SIGTERM received from now on.
pub fn stop_signal() -> Result<Arc<AtomicUsize>> {
    let signal = Arc::new(AtomicUsize::new(0));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_usize(sig, Arc::clone(&signal), sig as usize)
            .context("installing the signal handler")?;
    }
    Ok(signal)
}

/// What dead launchers left in `/dev/shm`: removed, and said so.
fn remove_stale_runs() {
    let stale = transport::stale_run_ids();
    if stale.is_empty() {
        return;
    }
    let files: usize = stale
        .iter()
        .map(|id| transport::remove_domain_files(id))
        .sum();
    eprintln!(
        "plant: removed {files} shared-memory files left by {} dead run(s): {}",
        stale.len(),
        stale.join(", ")
    );
}

/// The run's id and domain, and the validated fleet and fault plan its children
/// read, written where only our user may read them.
fn make_domain(opts: &RunOptions) -> Result<RunDomain> {
    // One launcher may run several runs at once (a sweep): number them.
    static RUNS: AtomicUsize = AtomicUsize::new(0);
    let run_no = RUNS.fetch_add(1, Ordering::Relaxed);
    let run_id = if run_no == 0 {
        format!("p{}", std::process::id())
    } else {
        format!("p{}r{run_no}", std::process::id())
    };
    let domain = Domain::new(&run_id)?;
    let in_shm =
        |name: &str| PathBuf::from(format!("{}/{}{name}", transport::SHM_DIR, domain.prefix()));
    let fleet_path = in_shm("fleet.toml");
    let fleet_toml = toml::to_string(&opts.fleet).context("writing the validated fleet")?;
    let faults_path = in_shm("faults.toml");
    let faults_toml = toml::to_string(&opts.faults).context("writing the fault plan")?;
    let d = RunDomain {
        run_id,
        domain,
        fleet_path,
        fleet_toml,
        faults_path,
        faults_toml,
    };
    // The guard is made by the caller right after: a failure here leaves at most the
    // files of a run whose launcher is about to exit, which the next run removes.
    write_private(&d.fleet_path, &d.fleet_toml)?;
    write_private(&d.faults_path, &d.faults_toml)?;
    Ok(d)
}

/// How long the run may go on: `--duration`, or else `--max-sim-s` from the last
/// car's entry.
fn limit_s(opts: &RunOptions) -> f64 {
    let last_entry_s = opts
        .fleet
        .cars
        .iter()
        .map(|c| c.enter_s)
        .fold(0.0, f64::max);
    opts.duration_s.unwrap_or(opts.max_sim_s + last_entry_s)
}

/// The lockstep loop to the end of the run, then the stop.
fn run_loop(
    opts: &RunOptions,
    run_id: &str,
    mut ls: Lockstep,
    phases: Phases,
) -> Result<RunResult> {
    let step_s = opts.step_s;
    let limit_s = limit_s(opts);
    let max_k = (limit_s / step_s).round() as u64;
    let cars = opts.fleet.cars.len();
    let progress = progress_bar(opts.show_progress, opts.duration_s.map(|_| max_k));
    let mut ending = Ending::Complete;
    let mut k: u64 = 0;
    // Allocated once: the loop itself must not allocate (Performance issue).
    let mut tick_wall_s: Vec<f64> = if opts.time_ticks {
        Vec::with_capacity(max_k.min(10_000_000) as usize + 1)
    } else {
        Vec::new()
    };
    let mut allocs = transport::alloc_count::TickAllocs::from_env("plant");
    let loop_started = Instant::now();
    loop {
        let t_tick = Instant::now();
        match ls.tick(k)? {
            Flow::Next => {}
            Flow::NodeFailed => {
                ending = Ending::NodeFailed;
                break;
            }
            Flow::Signalled(sig) => {
                ending = Ending::Signalled(sig);
                break;
            }
        }
        if opts.time_ticks {
            tick_wall_s.push(t_tick.elapsed().as_secs_f64());
        }
        if opts.bare {
            k += 1;
            if k >= max_k {
                break;
            }
            continue;
        }
        let excused = ls.reap_left(k);
        allocs.tick_done(k, excused);
        k += 1;
        if let Some(factor) = opts.realtime {
            pace(loop_started, k, step_s, factor);
        }
        // The progress line is formatted once per 100 ticks (it allocates its text),
        // and only when shown.
        if let Some(pb) = progress.as_ref().filter(|_| k.is_multiple_of(100)) {
            let done = ls.world.cars.iter().filter(|c| c.finished()).count();
            let sim_s = k as f64 * step_s;
            let rate = sim_s / loop_started.elapsed().as_secs_f64().max(1e-9);
            pb.set_position(k);
            pb.set_message(format!(
                "sim {sim_s:.1} s ({rate:.0}x real time), {done}/{cars} trips done"
            ));
        }
        if ls.world.all_finished() || k >= max_k {
            break;
        }
    }
    let loop_wall_s = loop_started.elapsed().as_secs_f64();
    if ending == Ending::Complete && !opts.bare && opts.duration_s.is_none() {
        let unfinished = ls.world.unfinished_trips(k);
        if !unfinished.is_empty() {
            ending = Ending::Unfinished {
                cars: unfinished.len() as u32,
                limit_ms: (limit_s * 1000.0).round() as u64,
            };
        }
        for e in unfinished {
            ls.recorder.record(k, Record::Event(e));
        }
    }
    if let Some(pb) = progress {
        pb.finish_and_clear();
    }
    allocs.finish().context("writing the allocation report")?;
    let speed = LoopSpeed {
        ticks: k,
        sim_s: k as f64 * step_s,
        wall_s: loop_wall_s,
    };
    stop(opts, run_id, ls, ending, speed, phases, tick_wall_s)
}

/// The stop tick, the children reaped, the recording finished and the manifest
/// written.
fn stop(
    opts: &RunOptions,
    run_id: &str,
    mut ls: Lockstep,
    ending: Ending,
    speed: LoopSpeed,
    mut phases: Phases,
    tick_wall_s: Vec<f64>,
) -> Result<RunResult> {
    // Read before the stop tick: after it the vehicle may be gone already.
    let pids = ls.children.pids();
    // A vehicle's process still running (the first one listed: present from the start).
    let vehicle_peak_rss_kb = pids
        .iter()
        .find(|c| c.role.starts_with("vehicle") && c.exited_k.is_none())
        .and_then(|c| peak_rss_kb(c.pid));
    let stopped = Instant::now();
    ls.ports().send_stop(speed.ticks, opts.step_s);
    ls.children.reap(Duration::from_secs(2));
    phases.teardown_s = stopped.elapsed().as_secs_f64();

    let (recording, recorder_lag) = ls.recorder.finish()?;
    let manifest = if opts.record && !opts.bare {
        write_manifest(
            &recording,
            run_id,
            &pids,
            &speed,
            &phases,
            &ls.membership,
            &recorder_lag,
        )?
    } else {
        PathBuf::new()
    };
    Ok(RunResult {
        ending,
        recording,
        manifest,
        tick_wall_s,
        recorder_lag,
        vehicle_peak_rss_kb,
        phases,
        membership: ls.membership,
        live: None,
    })
}

/// A file in `/dev/shm` that only our user may read.
fn write_private(path: &Path, text: &str) -> Result<()> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(path)
        .with_context(|| format!("writing {}", path.display()))?;
    f.write_all(text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}
