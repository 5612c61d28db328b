//! A child's side of the lockstep barrier: wait for tick k, say done with it, notice
//! an orphaning.

use super::*;

/// What ended a child's wait for the next tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TickWait {
    Tick(Tick),
    /// The plant sent the stop tick.
    Stop,
    /// The plant is gone (its process no longer our parent): exit by ourselves.
    Orphaned,
}

/// A child's side of the lockstep barrier: wait for tick k, and say done with it.
pub struct Lockstep {
    tick: Sub<Tick>,
    tick_listener: WakeListener,
    done: Wake,
    parent_pid: u32,
    last_k: Option<u64>,
}

/// A child of run `run_id` dies with its plant from here on: the kernel sends it
/// SIGTERM when the plant goes (`PR_SET_PDEATHSIG`), and a child whose plant died
/// before that call (it is no longer the plant's child) does not go on. Call it first
/// in `main`, with the run id the plant gave (`p<pid>...`, `launcher_pid`).
///
/// The plant used to set this between fork and exec (`pre_exec`), but a pre-exec hook
/// makes the standard library fork instead of `posix_spawn`, and a fork copies the
/// plant's page tables, which grow with the shared memory it maps for every car:
/// start-up grew faster than the fleet (BENCHMARKS.md, "Start-up"). Here the same
/// guarantee holds from the first step of the child's `main` (nothing before it waits
/// on the plant), and the plant spawns without copying itself.
pub fn die_with_the_plant(run_id: &str) -> Result<(), TransportError> {
    let Some(plant_pid) = launcher_pid(run_id) else {
        return Err(TransportError::Config {
            run_id: run_id.to_string(),
            detail: "a run id is p<plant pid>, as the plant gives it".into(),
        });
    };
    // SAFETY: prctl(PR_SET_PDEATHSIG) only sets this process's parent-death signal.
    if unsafe { libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) } != 0 {
        return Err(TransportError::DeathSignal(std::io::Error::last_os_error()));
    }
    if std::os::unix::process::parent_id() != plant_pid {
        return Err(TransportError::Orphaned { plant_pid });
    }
    Ok(())
}

/// How often a child waiting on a socket barrier checks that its plant is still
/// alive: a child of a killed plant exits within this (plus its current tick's
/// work). On the semaphore barrier the wait blocks until the next tick, and a child
/// of a killed plant goes by `PR_SET_PDEATHSIG` (`die_with_the_plant`).
pub const PARENT_POLL: Duration = Duration::from_millis(100);

impl Lockstep {
    pub fn new(services: &RunServices, slot: usize) -> Result<Self, TransportError> {
        Ok(Self {
            tick: subscriber(&services.tick, "tick")?,
            tick_listener: services.tick_event.listener("tick")?,
            done: services.done_event.notifier("done", slot)?,
            parent_pid: std::os::unix::process::parent_id(),
            last_k: None,
        })
    }

    /// Block until the next tick (event-driven; no spinning).
    pub fn wait_tick(&mut self) -> Result<TickWait, TransportError> {
        loop {
            // The plant publishes one tick per round, so the first new one is the
            // tick: reading on to find the queue empty would cost a receive per tick.
            let last_k = self.last_k;
            let next = receive_first(&self.tick, "tick", |t| {
                last_k.is_none_or(|k| t.k > k) || t.stop == 1
            })?;
            if let Some(t) = next {
                if t.stop == 1 {
                    return Ok(TickWait::Stop);
                }
                self.last_k = Some(t.k);
                return Ok(TickWait::Tick(t));
            }
            if std::os::unix::process::parent_id() != self.parent_pid {
                return Ok(TickWait::Orphaned);
            }
            self.tick_listener.wait_woken("tick", PARENT_POLL, |_| {})?;
        }
    }

    pub fn done(&self) -> Result<(), TransportError> {
        self.done.notify("done")
    }

    /// The benchmark baseline (`--bare`): answer every tick at once until the stop
    /// tick, doing nothing else.
    pub fn answer_every_tick(&mut self) -> Result<(), TransportError> {
        while let TickWait::Tick(_) = self.wait_tick()? {
            self.done()?;
        }
        Ok(())
    }
}
