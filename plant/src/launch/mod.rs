//! `plant run`: the launcher and the lockstep loop.
//!
//! Start-up: validate, clean what dead launchers left, create every service sized
//! from the fleet, spawn the RSU and one process per vehicle, wait until every port
//! exists. Each tick k: publish every car's sensing and the tick, wake everyone, wait
//! (event-driven) until every child said done with k, collect commands and broadcasts,
//! record, integrate to k+1. Stop: a stop tick, reap the children, remove the run's
//! shared-memory files, finish the recording.

use std::path::{Path, PathBuf};
use std::process::{Child, Command as Proc, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use shared::msg::{
    AirBsm, Bsm, Command, Decision, Map, Mode, ModeReason, PlanEntry, RSU_ID, Spat, Tick,
};
use shared::transport::{self, Domain, Role, RunServices, RunSize};

use crate::recording::writer::{Record, Recorder, RunInfo};
mod options;

pub use options::{
    BadArgument, HALT_DECEL_MPS2, NodeFailure, RunOptions, Scenario, check_duration, check_step,
};

use crate::world::{EventKind, PlantEvent, World};

/// How a run ended, for the exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Every car finished its trip, or the duration was reached.
    Complete,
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
    pub recorder_lag: crate::recording::writer::RecorderLag,
}

/// Longest sim time a run may take when no `--duration` is given and some car never
/// finishes its trip.
const MAX_SIM_S: f64 = 600.0;

/// How long the plant waits for a tick's done before it checks its children.
const DONE_POLL: Duration = Duration::from_millis(100);

/// A child that has not answered for this long while alive is a failure.
const DONE_TIMEOUT: Duration = Duration::from_secs(10);

fn sibling_binary(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the plant executable")?;
    let dir = exe
        .parent()
        .ok_or_else(|| anyhow!("the plant executable has no folder"))?;
    let path = dir.join(name);
    if !path.is_file() {
        bail!(
            "the `{name}` binary is missing next to plant ({}); build all three with \
             `cargo build --release` (the README's run command does)",
            path.display()
        );
    }
    Ok(path)
}

struct Children {
    procs: Vec<(String, Child)>,
}

impl Children {
    /// Children that have exited since the last call, not counting those in `gone`:
    /// (index in `procs`, name, exit status).
    fn newly_dead(&mut self, gone: &mut [bool]) -> Vec<(usize, String, String)> {
        let mut out = Vec::new();
        for (i, (name, c)) in self.procs.iter_mut().enumerate() {
            if gone[i] {
                continue;
            }
            if let Ok(Some(status)) = c.try_wait() {
                gone[i] = true;
                out.push((i, name.clone(), status.to_string()));
            }
        }
        out
    }

    /// Whether process `p` has exited (reaping it if so).
    fn exited(&mut self, p: usize) -> bool {
        matches!(self.procs[p].1.try_wait(), Ok(Some(_)))
    }

    fn check_alive(&mut self) -> Result<(), String> {
        for (name, c) in &mut self.procs {
            if let Ok(Some(status)) = c.try_wait() {
                return Err(format!("{name} exited early ({status})"));
            }
        }
        Ok(())
    }

    /// Wait up to `grace` for every child to exit by itself, then kill the rest.
    fn reap(&mut self, grace: Duration) {
        let start = Instant::now();
        for (_, c) in &mut self.procs {
            loop {
                match c.try_wait() {
                    Ok(Some(_)) | Err(_) => break,
                    Ok(None) if start.elapsed() < grace => {
                        std::thread::sleep(Duration::from_millis(5))
                    }
                    Ok(None) => {
                        let _ = c.kill();
                        let _ = c.wait();
                        break;
                    }
                }
            }
        }
    }

    fn pids(&self) -> Vec<(String, u32)> {
        self.procs
            .iter()
            .map(|(n, c)| (n.clone(), c.id()))
            .collect()
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        self.reap(Duration::from_millis(0));
    }
}

/// Removes the run's shared-memory files when the run ends, however it ends.
struct DomainGuard(String);

impl Drop for DomainGuard {
    fn drop(&mut self) {
        transport::remove_domain_files(&self.0);
    }
}

pub fn run(opts: RunOptions) -> Result<RunResult> {
    let rsu_bin = sibling_binary("rsu")?;
    let vehicle_bin = sibling_binary("vehicle")?;
    let fleet = &opts.fleet;
    let step_s = opts.step_s;

    let stale = transport::stale_run_ids();
    if !stale.is_empty() {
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

    // Signals: the first SIGINT/SIGTERM asks for a clean stop.
    let signal = Arc::new(AtomicUsize::new(0));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_usize(sig, Arc::clone(&signal), sig as usize)
            .context("installing the signal handler")?;
    }

    transport::raise_nofile_limit();
    // One launcher may run several runs at once (a sweep): number them.
    static RUNS: AtomicUsize = AtomicUsize::new(0);
    let run_no = RUNS.fetch_add(1, Ordering::Relaxed);
    let run_id = if run_no == 0 {
        format!("p{}", std::process::id())
    } else {
        format!("p{}r{run_no}", std::process::id())
    };
    let domain = Domain::new(&run_id)?;
    let _cleanup = DomainGuard(run_id.clone());

    let fleet_path = PathBuf::from(format!(
        "{}/{}fleet.toml",
        transport::SHM_DIR,
        domain.prefix()
    ));
    let fleet_toml = toml::to_string(fleet).context("writing the validated fleet")?;
    write_private(&fleet_path, &fleet_toml)?;

    let faults_path = PathBuf::from(format!(
        "{}/{}faults.toml",
        transport::SHM_DIR,
        domain.prefix()
    ));
    let faults_toml = toml::to_string(&opts.faults).context("writing the fault plan")?;
    write_private(&faults_path, &faults_toml)?;

    let node = domain.node("plant")?;
    let ids: Vec<u32> = fleet.cars.iter().map(|c| c.id).collect();
    let size = RunSize {
        vehicles: ids.len(),
    };
    let services = RunServices::build(&node, Role::Creator, size, &ids)?;
    let tick_pub = transport::publisher(&services.tick, "tick")?;
    let tick_notifier = transport::notifier(&services.tick_event, "tick", 0)?;
    let done = transport::listener(&services.done_event, "done")?;
    let sensed_pubs = services
        .sensed
        .iter()
        .zip(&ids)
        .map(|(f, id)| transport::publisher(f, &transport::sensed_service_name(*id)))
        .collect::<Result<Vec<_>, _>>()?;
    let bsm_sub = transport::subscriber(&services.bsm, "bsm")?;
    let air_pub = transport::slice_publisher(&services.air, "air", size.air_len())?;
    let spat_sub = transport::subscriber(&services.spat, "spat")?;
    let map_sub = transport::subscriber(&services.map, "map")?;
    let cmd_sub = transport::subscriber(&services.cmd, "cmd")?;
    let plan_sub = transport::subscriber_deep(&services.plan, "plan", size.plan_depth())?;
    let decision_sub = transport::slice_subscriber(&services.decisions, "decisions")?;

    let common = |p: &mut Proc| {
        p.arg("--run-id")
            .arg(&run_id)
            .arg("--fleet")
            .arg(&fleet_path)
            .arg("--step")
            .arg(step_s.to_string())
            .arg("--seed")
            .arg(opts.seed.to_string())
            .arg("--faults")
            .arg(&faults_path)
            .stdin(Stdio::null());
        if opts.bare {
            p.arg("--bare");
        }
        // Own process group: a Ctrl-C in the terminal reaches the plant alone, which
        // then stops its children cleanly.
        std::os::unix::process::CommandExt::process_group(p, 0);
    };
    let mut children = Children { procs: Vec::new() };
    let mut rsu = Proc::new(&rsu_bin);
    common(&mut rsu);
    rsu.arg("--slot")
        .arg(size.rsu_slot().to_string())
        .arg("--policy")
        .arg(opts.policy.name());
    children.procs.push((
        "rsu".into(),
        rsu.spawn()
            .with_context(|| format!("starting {}", rsu_bin.display()))?,
    ));
    for (slot, id) in ids.iter().enumerate() {
        let mut v = Proc::new(&vehicle_bin);
        common(&mut v);
        v.arg("--id")
            .arg(id.to_string())
            .arg("--slot")
            .arg(slot.to_string())
            .arg("--policy")
            .arg(opts.policy.name());
        children.procs.push((
            format!("vehicle {id}"),
            v.spawn()
                .with_context(|| format!("starting {}", vehicle_bin.display()))?,
        ));
    }
    services
        .wait_until_connected(Duration::from_secs(30), || children.check_alive())
        .context("starting the run")?;
    // Every node and port exists now: no other user may read or write any of it.
    transport::restrict_domain_permissions(&run_id);

    let mut recorder = if !opts.record || opts.bare {
        Recorder::disabled(&opts.out)
    } else {
        Recorder::start(
            &opts.out,
            RunInfo {
                fleet_toml: fleet_toml.clone(),
                fleet_source: opts.fleet_source.clone(),
                policy: opts.policy,
                seed: opts.seed,
                step_s,
                faults_toml: faults_toml.clone(),
                faults_source: opts.faults_source.clone(),
                car_ids: ids.clone(),
            },
        )?
    };

    let mut world = World::new(fleet, step_s);
    let n = ids.len();
    let slots = n + 1;
    let mut acked = vec![false; slots];
    // Per process of `children.procs` (0 = RSU, 1 + i = vehicle slot i): exited.
    let mut gone = vec![false; slots];
    // Per slot (vehicle slots, then the RSU's): dead and no longer waited for.
    let mut dead = vec![false; slots];
    // Per slot: the car finished its trip and its process left the lockstep (`left`),
    // or does so after this tick (`leaving`). A car that has left the scenario costs
    // nothing more: no wake-up, no sensing, nothing recorded.
    let mut left = vec![false; slots];
    let mut leaving = vec![false; slots];
    // When a car's process exits, iceoryx2 in the plant updates the connections of
    // the services it used (allocating) at their next use; the BSM services are used
    // once a BSM period. Those ticks are per-event work, like a replan in the RSU.
    let mut excused_until_k: u64 = 0;
    let mut cmds = vec![Command::default(); n];
    let mut sensed = vec![shared::msg::Sensed::default(); n];
    let mut have_cmd = vec![false; n];
    // (mode, reason) of each car's last command, for the mode-change events.
    let mut last_mode: Vec<Option<(Mode, ModeReason)>> = vec![None; n];
    let mut bsms: Vec<(usize, Bsm)> = Vec::with_capacity(n * 2);
    // What the plant relays to every receiver: all that was sent, a corrupt BSM with an
    // id no car has included.
    let mut air: Vec<AirBsm> = Vec::with_capacity(size.air_len());
    let mut spats: Vec<Spat> = Vec::with_capacity(2);
    let mut maps: Vec<Map> = Vec::with_capacity(2);
    let mut plans: Vec<PlanEntry> = Vec::with_capacity(size.plan_depth());
    let mut decisions: Vec<Decision> = Vec::with_capacity(slots * size.decisions_per_tick());
    // Per receiver's sample of the tick: (receiver, start in `decisions`, length).
    let mut decided_by: Vec<(u32, usize, usize)> = Vec::with_capacity(2 * slots);
    let mut events: Vec<PlantEvent> = Vec::with_capacity(64);
    // Car id -> slot by binary search: a linear scan per command and per BSM is
    // quadratic in the fleet.
    let mut by_id: Vec<(u32, usize)> = ids.iter().copied().zip(0..).collect();
    by_id.sort_unstable();
    let slot_of = |id: u32| {
        by_id
            .binary_search_by_key(&id, |&(x, _)| x)
            .ok()
            .map(|j| by_id[j].1)
    };

    let max_k = (opts.duration_s.unwrap_or(MAX_SIM_S) / step_s).round() as u64;
    let progress = progress_bar(opts.show_progress, n);
    let mut ending = Ending::Complete;
    let mut k: u64 = 0;
    // Allocated once: the loop itself must not allocate (Performance issue).
    let mut tick_wall_s: Vec<f64> = if opts.time_ticks {
        Vec::with_capacity(max_k.min(10_000_000) as usize + 1)
    } else {
        Vec::new()
    };
    let mut allocs = shared::alloc_count::TickAllocs::from_env("plant");
    let bsm_period = shared::msg::bsm_period_ticks(step_s);
    let loop_started = Instant::now();
    loop {
        let t_tick = Instant::now();
        let t_s = k as f64 * step_s;
        if !opts.bare {
            for (i, p) in sensed_pubs.iter().enumerate() {
                if left[i] {
                    continue;
                }
                sensed[i] = world.sensed(i, k);
                transport::send(p, sensed[i], "sensed")?;
                // The car answers this tick, then its process exits.
                leaving[i] = sensed[i].finished == 1;
            }
        }
        let tick = Tick {
            k,
            t_s,
            stop: 0,
            _pad: [0; 7],
        };
        transport::send(&tick_pub, tick, "tick")?;
        transport::notify(&tick_notifier, "tick")?;
        recorder.record(k, Record::Tick(tick));

        // Wait until every child is done with tick k.
        for ((a, d), l) in acked.iter_mut().zip(&dead).zip(&left) {
            *a = *d || *l;
        }
        let mut remaining = acked.iter().filter(|a| !**a).count();
        let waited = Instant::now();
        let mut aborted = false;
        while remaining > 0 {
            let fired = transport::wait(&done, "done", DONE_POLL, |id| {
                if id < slots && !acked[id] {
                    acked[id] = true;
                    remaining -= 1;
                }
            })?;
            if signal.load(Ordering::Relaxed) != 0 {
                break;
            }
            // Children are polled only when a wait went by with no answer: a poll is a
            // wait4 per child, far dearer than a wake-up, and a dead child is found
            // within one poll period all the same.
            if remaining > 0 && fired == 0 {
                for (p, process, status) in children.newly_dead(&mut gone) {
                    let (slot, car) = if p == 0 {
                        (n, RSU_ID)
                    } else {
                        (p - 1, ids[p - 1])
                    };
                    // A car whose trip ended exits by design.
                    if left[slot] || leaving[slot] {
                        if !acked[slot] {
                            acked[slot] = true;
                            remaining -= 1;
                        }
                        continue;
                    }
                    let action = opts.on_node_failure.name();
                    eprintln!("plant: tick {k}: {process} died ({status}); {action}");
                    recorder.record(
                        k,
                        Record::Event(PlantEvent {
                            k,
                            car,
                            kind: EventKind::NodeFailed {
                                process,
                                status,
                                action: action.into(),
                            },
                        }),
                    );
                    match opts.on_node_failure {
                        NodeFailure::Abort => aborted = true,
                        NodeFailure::Continue => {
                            dead[slot] = true;
                            if !acked[slot] {
                                acked[slot] = true;
                                remaining -= 1;
                            }
                        }
                    }
                }
                if aborted {
                    break;
                }
                if waited.elapsed() > DONE_TIMEOUT {
                    bail!(
                        "tick {k}: no answer from {} process(es) for {:?}",
                        remaining,
                        DONE_TIMEOUT
                    );
                }
            }
        }
        if aborted {
            ending = Ending::NodeFailed;
            break;
        }
        if opts.bare && signal.load(Ordering::Relaxed) == 0 {
            if opts.time_ticks {
                tick_wall_s.push(t_tick.elapsed().as_secs_f64());
            }
            k += 1;
            if k >= max_k {
                break;
            }
            continue;
        }
        let sig = signal.load(Ordering::Relaxed);
        if sig != 0 {
            ending = Ending::Signalled(sig as i32);
            break;
        }

        have_cmd.iter_mut().for_each(|h| *h = false);
        transport::drain(&cmd_sub, "cmd", |c| {
            if let Some(i) = slot_of(c.id).filter(|_| c.k == k) {
                cmds[i] = c;
                have_cmd[i] = true;
            }
        })?;
        // A car that left keeps its last command (the world moves it no more); one
        // leaving now may have exited before sending its last.
        for i in (0..n).filter(|i| left[*i] || leaving[*i]) {
            have_cmd[i] = true;
        }
        // A dead car's actuators: the plant holds its brakes, in its lane.
        for i in (0..n).filter(|i| dead[*i]) {
            cmds[i] = Command {
                k,
                id: ids[i],
                target_lane: world.cars[i].lane as u8,
                mode: Mode::Halted as u8,
                reason: ModeReason::NodeFailed as u8,
                _pad: 0,
                accel_mps2: -HALT_DECEL_MPS2,
                planned_arrival_s: f64::NAN,
            };
            have_cmd[i] = true;
        }
        if let Some(i) = have_cmd.iter().position(|h| !h) {
            bail!("tick {k}: vehicle {} said done without a command", ids[i]);
        }
        bsms.clear();
        // The plant reads after every `done` of tick k, so the BSMs sent in tick k are
        // all in: as a receiver would find them at the start of k + 1.
        if shared::msg::broadcast_arrival_tick(k + 1, bsm_period) {
            air.clear();
            transport::drain_air(&bsm_sub, "bsm", |meta, b| {
                if let Some(i) = slot_of(b.id) {
                    bsms.push((i, b));
                }
                if air.len() < air.capacity() {
                    air.push(AirBsm { meta, bsm: b });
                }
            })?;
            // In an order of our own, so that nothing a receiver does depends on
            // which car answered first (the key is every field a receiver reads).
            air.sort_unstable_by_key(|a| {
                let b = &a.bsm;
                (
                    (b.k, b.id, b.msg_cnt, a.meta.true_x_m.to_bits()),
                    (b.x_m.to_bits(), b.speed_mps.to_bits(), b.lane),
                )
            });
            // Receivers read it at k + 1, the tick a broadcast BSM would have reached
            // them in.
            transport::send_slice(&air_pub, &air, "air")?;
        }
        // Sorting in place without a scratch buffer: a car sends one BSM a tick, so
        // the key is unique.
        bsms.sort_unstable_by_key(|(i, b)| (b.k, *i));
        spats.clear();
        maps.clear();
        // SPaT and MAP go out on the BSM ticks (shared::msg::bsm_period_ticks).
        if shared::msg::broadcast_arrival_tick(k + 1, bsm_period) {
            transport::drain_air(&spat_sub, "spat", |_, s| spats.push(s))?;
            transport::drain_air(&map_sub, "map", |_, m| maps.push(m))?;
        }
        plans.clear();
        transport::drain_air(&plan_sub, "plan", |_, e| plans.push(e))?;
        decisions.clear();
        decided_by.clear();
        transport::drain_slices(&decision_sub, "decisions", |d| {
            if let Some(first) = d.first() {
                decided_by.push((first.receiver, decisions.len(), d.len()));
                decisions.extend_from_slice(d);
            }
        })?;
        // Each receiver sorted its own (shared::radio::sort_decisions); receivers in
        // id order make the recording independent of which process answered first.
        // A receiver sends one sample a tick, so the key is unique.
        decided_by.sort_unstable();
        for (i, s) in sensed.iter().enumerate().filter(|(i, _)| !left[*i]) {
            recorder.record(k, Record::Sensed(i, *s));
        }
        for (i, c) in cmds.iter().enumerate().filter(|(i, _)| !left[*i]) {
            recorder.record(k, Record::Command(i, *c));
        }
        for &(i, b) in &bsms {
            recorder.record(b.k, Record::Bsm(i, b));
        }
        for s in &spats {
            recorder.record(s.k, Record::Spat(*s));
        }
        for m in &maps {
            recorder.record(m.k, Record::Map(*m));
        }

        for e in &plans {
            recorder.record(e.k, Record::Plan(*e));
        }

        for &(receiver, start, len) in &decided_by {
            recorder.record_decisions(k, receiver, &decisions[start..start + len]);
        }

        events.clear();
        for (i, c) in cmds.iter().enumerate().filter(|(i, _)| !left[*i]) {
            let (Some(to), Some(reason)) = (Mode::from_u8(c.mode), ModeReason::from_u8(c.reason))
            else {
                continue;
            };
            if last_mode[i] != Some((to, reason)) {
                events.push(PlantEvent {
                    k,
                    car: ids[i],
                    kind: EventKind::ModeChange {
                        from: last_mode[i].map(|m| m.0),
                        from_reason: last_mode[i].map(|m| m.1),
                        to,
                        reason,
                    },
                });
                last_mode[i] = Some((to, reason));
            }
        }
        world.step(k, &cmds, &mut events);
        for (l, g) in left.iter_mut().zip(leaving.iter_mut()) {
            if std::mem::take(g) {
                *l = true;
                // From the tick the car leaves: its process may exit, and be reaped
                // by the wait above (`newly_dead`), within this very tick.
                excused_until_k = k + 2 * bsm_period + 2;
            }
        }
        for e in &events {
            recorder.record(k, Record::Event(e.clone()));
        }
        if opts.time_ticks {
            tick_wall_s.push(t_tick.elapsed().as_secs_f64());
        }
        for i in 0..n {
            if left[i] && !gone[i + 1] {
                excused_until_k = k + 2 * bsm_period + 2;
                if children.exited(i + 1) {
                    gone[i + 1] = true;
                }
            }
        }
        allocs.tick_done(k, k <= excused_until_k);
        k += 1;
        // The progress line is formatted once per 100 ticks (it allocates its text),
        // and only when shown.
        if let Some(pb) = progress.as_ref().filter(|_| k.is_multiple_of(100)) {
            pb.set_position(world.cars.iter().filter(|c| c.finished).count() as u64);
            pb.set_message(format!("t = {:.1} s", k as f64 * step_s));
        }
        if world.all_finished() || k >= max_k {
            break;
        }
    }
    let loop_wall_s = loop_started.elapsed().as_secs_f64();
    if let Some(pb) = progress {
        pb.finish_and_clear();
    }
    allocs.finish().context("writing the allocation report")?;

    // Read before the stop tick: after it the vehicle may be gone already.
    let pids = children.pids();
    let vehicle_peak_rss_kb = pids.get(1).and_then(|(_, pid)| peak_rss_kb(*pid));
    // Stop tick: every child leaves its loop and exits by itself.
    let stop = Tick {
        k,
        t_s: k as f64 * step_s,
        stop: 1,
        _pad: [0; 7],
    };
    let _ = transport::send(&tick_pub, stop, "tick");
    let _ = transport::notify(&tick_notifier, "tick");
    children.reap(Duration::from_secs(2));

    let (recording, recorder_lag) = recorder.finish()?;
    let manifest = if opts.record && !opts.bare {
        let speed = LoopSpeed {
            ticks: k,
            sim_s: k as f64 * step_s,
            wall_s: loop_wall_s,
        };
        write_manifest(&recording, &run_id, &pids, &speed, &recorder_lag)?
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
    })
}

/// Peak resident memory (`VmHWM`, kB) of a live process.
pub fn peak_rss_kb(pid: u32) -> Option<u64> {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()?
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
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

/// The volatile facts of a run (process ids, run id), kept beside the recording so
/// that the recording itself stays a pure function of its inputs.
/// How fast the lockstep loop ran (wall clock: for the manifest, never the recording).
struct LoopSpeed {
    ticks: u64,
    sim_s: f64,
    wall_s: f64,
}

fn write_manifest(
    recording: &Path,
    run_id: &str,
    pids: &[(String, u32)],
    speed: &LoopSpeed,
    lag: &crate::recording::writer::RecorderLag,
) -> Result<PathBuf> {
    let path = PathBuf::from(format!("{}.run.json", recording.display()));
    let mut procs = vec![serde_json::json!({"role": "plant", "pid": std::process::id()})];
    procs.extend(
        pids.iter()
            .map(|(role, pid)| serde_json::json!({"role": role, "pid": pid})),
    );
    let body = serde_json::json!({
        "run_id": run_id,
        "recorded_at_utc": humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
        "transport": "iceoryx2 ipc",
        "processes": procs,
        "loop": {
            "ticks": speed.ticks,
            "sim_s": speed.sim_s,
            "wall_s": speed.wall_s,
            "sim_s_per_wall_s": speed.sim_s / speed.wall_s.max(1e-9),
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

fn progress_bar(show: bool, cars: usize) -> Option<indicatif::ProgressBar> {
    if !show {
        return None;
    }
    let pb = indicatif::ProgressBar::new(cars as u64);
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} trips done, {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    Some(pb)
}
