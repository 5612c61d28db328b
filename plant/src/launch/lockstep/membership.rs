//! Cars joining and leaving the running lockstep: an entering car's process started
//! ahead of its entry and waited for on the tick it enters; a finished car's process
//! reaped at a known tick after its last answer. Each is per-event work, its
//! allocations excused for a window counted in ticks.

use std::time::{Duration, Instant};

use anyhow::Result;

use super::{Answerer, Barrier, Lockstep, SPAWN_AHEAD_S, Trip};
use crate::launch::children::Death;
use crate::world::Presence;

/// Cars that joined or left the running lockstep, and the wall time the lockstep
/// stood still for them: waiting for an entering car's ports (`wait_connected`), or
/// for a finished car's process to exit (`reap_left`). For the manifest and `plant
/// bench`; nothing in the run depends on it.
#[derive(Debug, Clone, Copy, Default)]
pub struct Membership {
    pub joined: u64,
    pub join_wait_s: f64,
    pub left: u64,
    pub leave_wait_s: f64,
}

impl Lockstep {
    /// Cars entering during the run: each one's process starts `SPAWN_AHEAD_S` of sim
    /// time before its entry if its entry spot is clear then, else on the first tick
    /// it is (a car held back by a queue reaching the road's start has no process
    /// until the queue lets it in: the processes alive are the cars on the road and
    /// the few about to be). Before the tick its car may enter at the end of, the
    /// plant waits until the process has every port (`RunServices::vehicle_connected`)
    /// and then tells the world the car is ready: what is sent in that tick, the car
    /// hears on entering, whichever process ran first. From the tick its car is on
    /// the road it is awaited like any other. Starting a process allocates:
    /// per-event work.
    pub(super) fn admit_entering(&mut self, k: u64) -> Result<Barrier> {
        let step_s = self.world.step_s;
        for i in 0..self.ids.len() {
            if self.slots[i].trip != Trip::Coming {
                continue;
            }
            let car = &self.world.cars[i];
            let (on_road, enter_s) = match car.presence {
                Presence::Waiting { enter_s, .. } => (false, enter_s),
                _ => (true, 0.0),
            };
            if !self.children.spawned(i)
                && enter_s <= k as f64 * step_s + SPAWN_AHEAD_S
                && self.world.entry_clear(i)
            {
                self.children.spawn_vehicle(i, self.ids[i])?;
                self.excuse_until(k + 2 * self.bsm_period + 2);
            }
            if self.children.spawned(i) && !on_road {
                // Its process is starting: the plant's ports connect to its ports
                // whenever they appear (iceoryx2 allocates then), which is work of
                // the car's arrival, not of the tick.
                self.excuse_until(k);
            }
            let may_enter_now = on_road || crate::world::entry_tick(enter_s, step_s) <= k + 1;
            if may_enter_now && self.children.spawned(i) && !self.children.connected(i) {
                if let Barrier::Aborted = self.wait_connected(k, i)? {
                    return Ok(Barrier::Aborted);
                }
                self.world.set_ready(i);
            }
            if on_road {
                self.slots[i].trip = Trip::OnRoad;
                self.excuse_until(k + 2 * self.bsm_period + 2);
            }
        }
        Ok(Barrier::Answered)
    }

    /// Wait until the process of slot `i` has every port; a death (or a hang past the
    /// answer timeout) is a node failure.
    fn wait_connected(&mut self, k: u64, i: usize) -> Result<Barrier> {
        let waited = Instant::now();
        while !self.services.vehicle_connected(i) {
            let mut remaining = 0;
            let deaths = self.children.newly_dead();
            if self.node_failures(k, deaths, &mut remaining) {
                return Ok(Barrier::Aborted);
            }
            // It died, and the plant drives the car (`--on-node-failure continue`).
            if self.slots[i].answerer == Answerer::Plant {
                break;
            }
            if waited.elapsed() > self.answer_timeout {
                let why = format!("no ports {:?} after its start", self.answer_timeout);
                let hung: Vec<Death> = self.children.kill_hung(i, &why).into_iter().collect();
                if self.node_failures(k, hung, &mut remaining) {
                    return Ok(Barrier::Aborted);
                }
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        self.children.mark_connected(i);
        self.membership.joined += 1;
        self.membership.join_wait_s += waited.elapsed().as_secs_f64();
        Ok(Barrier::Answered)
    }

    /// Excuse the allocations of every tick up to `k` (an event's work), keeping any
    /// longer window already excused.
    pub(super) fn excuse_until(&mut self, k: u64) {
        self.excused_until_k = self.excused_until_k.max(k);
    }

    /// Ticks a car's process has to exit by itself after its last answer before the
    /// plant waits for it (one BSM period).
    pub(super) fn exit_grace_ticks(&self) -> u64 {
        self.bsm_period
    }

    /// After the tick: reap the processes of cars that left, and whether this tick's
    /// allocations are excused (per-event work).
    ///
    /// Leaving is a step of the lockstep at a known tick, whatever the machine's
    /// load: a car's process exits by itself after answering its last tick (`Left {
    /// at_k }`), and `exit_grace_ticks` later the plant waits for that exit (killing a
    /// process that outlives the answer timeout: its trip is over, so this is no node
    /// failure). iceoryx2 in the plant updates its connections to the ports that went
    /// away (allocating) at each service's next use, within two BSM periods of the
    /// exit: so the work of a car's leaving falls in ticks `at_k ..= at_k + grace + 2
    /// BSM periods + 2`, the window `step` excuses, and never later.
    pub fn reap_left(&mut self, k: u64) -> bool {
        let grace = self.exit_grace_ticks();
        for i in 0..self.ids.len() {
            let Trip::Left { at_k } = self.slots[i].trip else {
                continue;
            };
            if self.children.reaped(i) {
                continue;
            }
            if k >= at_k + grace {
                let waited = Instant::now();
                self.children.wait_exit(i, self.answer_timeout);
                self.membership.leave_wait_s += waited.elapsed().as_secs_f64();
            } else {
                self.children.try_reap(i);
            }
            if self.children.reaped(i) {
                self.membership.left += 1;
            }
        }
        k <= self.excused_until_k
    }
}
