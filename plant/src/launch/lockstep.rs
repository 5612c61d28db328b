//! The plant's side of the lockstep: one [`Lockstep::tick`] is
//! [`publish_sensing`](Lockstep::publish_sensing), [`publish_tick`](Lockstep::publish_tick),
//! [`await_done`](Lockstep::await_done), [`collect`](Lockstep::collect),
//! [`record`](Lockstep::record) and [`step`](Lockstep::step), in that order.
//!
//! Architecture invariant: nothing a tick records depends on the order in which the
//! children answered. Everything read from shared memory is put in an order of our
//! own (car slot, receiver id, every field a receiver reads) before it is relayed or
//! recorded.
//!
//! Architecture invariant: after the warm-up nothing here allocates: every buffer is
//! sized from the fleet when the lockstep is made (`tests/tests/alloc_run.rs`).

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use shared::msg::{
    AirBsm, Bsm, Command, Decision, Map, Mode, ModeReason, PlanEntry, Sensed, Spat, Tick, TxMeta,
};
use transport::{Pub, RunServices, Sub, Wake, WakeListener};

mod membership;
pub use membership::Membership;

use super::children::{Children, Death};
use super::{HALT_DECEL_MPS2, NodeFailure};
use crate::recording::writer::{Record, Recorder};
use crate::world::{EventKind, PlantEvent, World};

/// How far ahead of its entry (s of sim time) a car's process is started, so that
/// the lockstep seldom waits for it.
const SPAWN_AHEAD_S: f64 = 1.0;

/// How long the plant waits for a tick's done before it checks its children.
pub(super) const DONE_POLL: Duration = Duration::from_millis(100);

/// Where a car is in its trip, as the lockstep sees it. The RSU's slot is always
/// `OnRoad`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trip {
    /// It enters later: no process yet (or one started ahead of its entry, not
    /// waited for), no sensing, nothing recorded.
    Coming,
    OnRoad,
    /// Its sensing says the trip is over: it answers this tick, then its process
    /// exits.
    Leaving,
    /// Gone from the scenario since tick `at_k`: no sensing, no wake-up, nothing
    /// recorded; it costs nothing more once its process is reaped (`reap_left`).
    Left {
        at_k: u64,
    },
}

/// Who answers for a slot each tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answerer {
    /// Its own process.
    Process,
    /// Its process died and the run goes on (`NodeFailure::Continue`): the plant
    /// holds a car's brakes; a dead RSU sends nothing more.
    Plant,
}

/// One slot of the lockstep: vehicle slots `0..n` (in fleet order), then the RSUs'.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SlotState {
    pub trip: Trip,
    pub answerer: Answerer,
}

impl SlotState {
    const START: SlotState = SlotState {
        trip: Trip::OnRoad,
        answerer: Answerer::Process,
    };

    /// Its process is expected to say done with this tick.
    fn awaited(self) -> bool {
        self.answerer == Answerer::Process && matches!(self.trip, Trip::OnRoad | Trip::Leaving)
    }

    /// Its process may exit by design (its trip ends).
    fn may_exit(self) -> bool {
        matches!(self.trip, Trip::Leaving | Trip::Left { .. })
    }

    /// Its car is on the road this tick (sensed, recorded).
    fn on_road(self) -> bool {
        matches!(self.trip, Trip::OnRoad | Trip::Leaving)
    }
}

/// The plant's ports, opened on the run's services.
pub struct PlantPorts {
    tick: Pub<Tick>,
    tick_wake: Wake,
    done: WakeListener,
    /// Indexed by vehicle slot.
    sensed: Vec<Pub<Sensed>>,
    bsm: Sub<Bsm, TxMeta>,
    air: Pub<[AirBsm]>,
    spat: Sub<Spat, TxMeta>,
    map: Sub<Map, TxMeta>,
    cmd: Sub<Command>,
    plan: Sub<PlanEntry, TxMeta>,
    decisions: Sub<[Decision]>,
}

impl PlantPorts {
    pub fn open(services: &RunServices) -> Result<Self> {
        let size = services.size;
        Ok(Self {
            tick: transport::publisher(&services.tick, "tick")?,
            tick_wake: services.tick_event.notifier("tick", 0)?,
            done: services.done_event.listener("done")?,
            sensed: services
                .sensed
                .iter()
                .zip(&services.vehicle_ids)
                .map(|(f, id)| transport::publisher(f, &transport::sensed_service_name(*id)))
                .collect::<Result<Vec<_>, _>>()?,
            bsm: transport::subscriber(&services.bsm, "bsm")?,
            air: transport::slice_publisher(&services.air, "air", size.air_len())?,
            spat: transport::subscriber(&services.spat, "spat")?,
            map: transport::subscriber(&services.map, "map")?,
            cmd: transport::subscriber(&services.cmd, "cmd")?,
            plan: transport::subscriber_deep(&services.plan, "plan", size.plan_depth())?,
            decisions: transport::slice_subscriber(&services.decisions, "decisions")?,
        })
    }

    /// The stop tick: every child leaves its loop and exits by itself.
    pub fn send_stop(&self, k: u64, step_s: f64) {
        let stop = Tick {
            k,
            t_s: k as f64 * step_s,
            stop: 1,
            _pad: [0; 7],
        };
        let _ = transport::send(&self.tick, stop, "tick");
        let _ = self.tick_wake.notify("tick");
    }
}

/// The slot of car `id` in `by_id` (sorted (id, slot) pairs): a binary search, since a
/// linear scan per command and per BSM is quadratic in the fleet. A free function so
/// that the drains can call it while they fill the tick's buffers.
fn slot_of(by_id: &[(u32, usize)], id: u32) -> Option<usize> {
    by_id
        .binary_search_by_key(&id, |&(x, _)| x)
        .ok()
        .map(|j| by_id[j].1)
}

/// What one tick came to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Next,
    /// A child died and the run stops (`NodeFailure::Abort`).
    NodeFailed,
    /// SIGINT or SIGTERM: its number.
    Signalled(i32),
}

/// How the wait for a tick's done ended.
enum Barrier {
    Answered,
    Aborted,
    Signalled,
}

/// What the lockstep reads from shared memory in one tick, in buffers sized once.
struct TickBuffers {
    cmds: Vec<Command>,
    /// Per vehicle slot: a command for this tick came in (or none is due).
    cmd_in: Vec<bool>,
    sensed: Vec<Sensed>,
    /// (vehicle slot, BSM) of the tick's BSMs.
    bsms: Vec<(usize, Bsm)>,
    /// What the plant relays to every receiver: all that was sent, a corrupt BSM with
    /// an id no car has included.
    air: Vec<AirBsm>,
    /// SPaT, MAP and plan entries by RSU (intersection index), each in the order
    /// its RSU sent them: the order the RSUs' samples reach the plant in varies.
    spats: Vec<Vec<Spat>>,
    maps: Vec<Vec<Map>>,
    plans: Vec<Vec<PlanEntry>>,
    decisions: Vec<Decision>,
    /// Per receiver's sample of the tick: (receiver, start in `decisions`, length).
    decided_by: Vec<(u32, usize, usize)>,
    events: Vec<PlantEvent>,
    /// (mode, reason) of each car's last command, for the mode-change events.
    last_mode: Vec<Option<(Mode, ModeReason)>>,
}

impl TickBuffers {
    fn new(services: &RunServices) -> Self {
        let size = services.size;
        let n = size.vehicles;
        let slots = n + size.rsus;
        Self {
            cmds: vec![Command::default(); n],
            cmd_in: vec![false; n],
            sensed: vec![Sensed::default(); n],
            bsms: Vec::with_capacity(n * 2),
            air: Vec::with_capacity(size.air_len()),
            spats: by_rsu(size.rsus, 2),
            maps: by_rsu(size.rsus, 2),
            plans: by_rsu(size.rsus, size.plan_depth()),
            decisions: Vec::with_capacity(slots * size.decisions_per_tick()),
            decided_by: Vec::with_capacity(2 * slots),
            events: Vec::with_capacity(64),
            last_mode: vec![None; n],
        }
    }
}

/// One buffer per RSU, each with room for `each`.
fn by_rsu<T>(rsus: usize, each: usize) -> Vec<Vec<T>> {
    (0..rsus.max(1)).map(|_| Vec::with_capacity(each)).collect()
}

/// The running lockstep of one run.
pub struct Lockstep {
    ports: PlantPorts,
    pub world: World,
    pub recorder: Recorder,
    pub children: Children,
    slots: Vec<SlotState>,
    /// Per slot: said done with the tick being waited for.
    answered: Vec<bool>,
    ids: Vec<u32>,
    /// Car id -> slot by binary search: a linear scan per command and per BSM is
    /// quadratic in the fleet.
    by_id: Vec<(u32, usize)>,
    buf: TickBuffers,
    bsm_period: u64,
    on_node_failure: NodeFailure,
    /// A child that has not answered a tick for this long while alive is a failure
    /// (`--answer-timeout-s`).
    answer_timeout: Duration,
    bare: bool,
    signal: Arc<AtomicUsize>,
    /// When a car's process exits, iceoryx2 in the plant updates the connections of
    /// the services it used (allocating) at their next use; the BSM services are used
    /// once a BSM period. Those ticks are per-event work, like a replan in the RSU.
    excused_until_k: u64,
    /// The run's services (after the ports: dropped after them), kept for the
    /// connections of cars entering during the run.
    services: RunServices,
    /// What cars joining and leaving the running lockstep cost it (wall time).
    pub membership: Membership,
}

/// What the lockstep is made of.
pub struct LockstepParts {
    pub services: RunServices,
    /// Opened before the children start: the start-up barrier waits for them too.
    pub ports: PlantPorts,
    pub world: World,
    pub recorder: Recorder,
    pub children: Children,
    pub step_s: f64,
    pub on_node_failure: NodeFailure,
    pub answer_timeout: Duration,
    pub bare: bool,
    pub signal: Arc<AtomicUsize>,
}

impl Lockstep {
    /// The lockstep over `parts.services`, which it keeps.
    pub fn build(parts: LockstepParts) -> Self {
        let LockstepParts {
            services,
            ports,
            world,
            recorder,
            children,
            step_s,
            on_node_failure,
            answer_timeout,
            bare,
            signal,
        } = parts;
        let ids = services.vehicle_ids.clone();
        let mut by_id: Vec<(u32, usize)> = ids.iter().copied().zip(0..).collect();
        by_id.sort_unstable();
        let slots = ids.len() + services.size.rsus;
        let mut states = vec![SlotState::START; slots];
        for (state, car) in states.iter_mut().zip(&world.cars) {
            if !car.on_road() {
                state.trip = Trip::Coming;
            }
        }
        Self {
            ports,
            world,
            recorder,
            children,
            slots: states,
            answered: vec![false; slots],
            ids,
            by_id,
            buf: TickBuffers::new(&services),
            bsm_period: shared::msg::bsm_period_ticks(step_s),
            on_node_failure,
            answer_timeout,
            bare,
            signal,
            excused_until_k: 0,
            services,
            membership: Membership::default(),
        }
    }

    pub fn ports(&self) -> &PlantPorts {
        &self.ports
    }

    fn signalled(&self) -> usize {
        self.signal.load(Ordering::Relaxed)
    }

    /// Tick `k`, from sensing to the world's step.
    pub fn tick(&mut self, k: u64) -> Result<Flow> {
        self.children.set_tick(k);
        if !self.bare {
            if let Barrier::Aborted = self.admit_entering(k)? {
                return Ok(Flow::NodeFailed);
            }
            self.publish_sensing(k)?;
        }
        self.publish_tick(k)?;
        if let Barrier::Aborted = self.await_done(k)? {
            return Ok(Flow::NodeFailed);
        }
        let sig = self.signalled();
        if sig != 0 {
            return Ok(Flow::Signalled(sig as i32));
        }
        if self.bare {
            return Ok(Flow::Next);
        }
        self.collect(k)?;
        self.record(k);
        self.step(k);
        Ok(Flow::Next)
    }

    /// Every car still in the scenario gets its sensing for tick `k`.
    fn publish_sensing(&mut self, k: u64) -> Result<()> {
        for (i, p) in self.ports.sensed.iter().enumerate() {
            if !self.slots[i].on_road() {
                continue;
            }
            let s = self.world.sensed(i, k);
            self.buf.sensed[i] = s;
            transport::send(p, s, "sensed")?;
            // The car answers this tick, then its process exits.
            self.slots[i].trip = if s.finished == 1 {
                Trip::Leaving
            } else {
                Trip::OnRoad
            };
        }
        Ok(())
    }

    /// Publish tick `k` and wake every child.
    fn publish_tick(&mut self, k: u64) -> Result<()> {
        let tick = Tick {
            k,
            t_s: k as f64 * self.world.step_s,
            stop: 0,
            _pad: [0; 7],
        };
        transport::send(&self.ports.tick, tick, "tick")?;
        self.ports.tick_wake.notify("tick")?;
        self.recorder.record(k, Record::Tick(tick));
        Ok(())
    }

    /// Wait (event-driven) until every awaited child said done with tick `k`.
    fn await_done(&mut self, k: u64) -> Result<Barrier> {
        for (a, s) in self.answered.iter_mut().zip(&self.slots) {
            *a = !s.awaited();
        }
        let slots = self.slots.len();
        let mut remaining = self.answered.iter().filter(|a| !**a).count();
        let waited = Instant::now();
        while remaining > 0 {
            let answered = &mut self.answered;
            // Ids past the slots are the plant's watch (`transport::DoneWatch`): a
            // poll period went by.
            let mut from_children = 0;
            self.ports.done.wait_woken("done", DONE_POLL, |id| {
                if id < slots {
                    from_children += 1;
                    if !answered[id] {
                        answered[id] = true;
                        remaining -= 1;
                    }
                }
            })?;
            if self.signalled() != 0 {
                return Ok(Barrier::Signalled);
            }
            // Children are polled only when a wait went by with no answer: a poll is a
            // wait4 per child, far dearer than a wake-up, and a dead child is found
            // within one poll period all the same.
            if remaining > 0 && from_children == 0 {
                let deaths = self.children.newly_dead();
                if self.node_failures(k, deaths, &mut remaining) {
                    return Ok(Barrier::Aborted);
                }
                if remaining > 0 && waited.elapsed() > self.answer_timeout {
                    // A child alive but silent (stopped, stuck) fails as a dead one
                    // does: named, recorded, and the run ends (or goes on) by the
                    // same rule, with its manifest.
                    let why = format!("no answer to tick {k} for {:?}", self.answer_timeout);
                    let hung: Vec<Death> = (0..slots)
                        .filter(|&slot| !self.answered[slot])
                        .filter_map(|slot| self.children.kill_hung(slot, &why))
                        .collect();
                    if self.node_failures(k, hung, &mut remaining) {
                        return Ok(Barrier::Aborted);
                    }
                }
            }
        }
        Ok(Barrier::Answered)
    }

    /// Children that died (or hung, and were killed) while awaited: a car whose trip
    /// ended exits by design; any other death is a `node_failed` event. True when the
    /// run is to stop.
    fn node_failures(&mut self, k: u64, deaths: Vec<Death>, remaining: &mut usize) -> bool {
        let mut abort = false;
        for death in deaths {
            let slot = death.slot;
            let excuse = |answered: &mut [bool], remaining: &mut usize| {
                if !answered[slot] {
                    answered[slot] = true;
                    *remaining -= 1;
                }
            };
            if self.slots[slot].may_exit() {
                excuse(&mut self.answered, remaining);
                continue;
            }
            // Slots past the cars are the RSUs, in intersection order.
            let car = match self.ids.get(slot) {
                Some(&id) => id,
                None => shared::msg::rsu_id(slot - self.ids.len()),
            };
            let action = self.on_node_failure.name();
            eprintln!(
                "plant: tick {k}: {} died ({}); {action}",
                death.process, death.status
            );
            self.recorder.record(
                k,
                Record::Event(PlantEvent {
                    k,
                    car,
                    kind: EventKind::NodeFailed {
                        process: death.process,
                        status: death.status,
                        action: action.into(),
                    },
                }),
            );
            match self.on_node_failure {
                NodeFailure::Abort => abort = true,
                NodeFailure::Continue => {
                    self.slots[slot].answerer = Answerer::Plant;
                    excuse(&mut self.answered, remaining);
                }
            }
        }
        abort
    }

    /// Commands and broadcasts of tick `k`, and the relay of its BSMs.
    fn collect(&mut self, k: u64) -> Result<()> {
        self.collect_commands(k)?;
        self.relay_bsms(k)?;
        self.collect_broadcasts(k)
    }

    fn collect_commands(&mut self, k: u64) -> Result<()> {
        let n = self.ids.len();
        self.buf.cmd_in.iter_mut().for_each(|h| *h = false);
        let (by_id, buf) = (&self.by_id, &mut self.buf);
        transport::drain(&self.ports.cmd, "cmd", |c| {
            if let Some(i) = slot_of(by_id, c.id).filter(|_| c.k == k) {
                buf.cmds[i] = c;
                buf.cmd_in[i] = true;
            }
        })?;
        for i in 0..n {
            let s = self.slots[i];
            // A car that left keeps its last command (the world moves it no more); one
            // leaving now may have exited before sending its last; one to come has
            // none.
            if s.may_exit() || s.trip == Trip::Coming {
                self.buf.cmd_in[i] = true;
            }
            // A dead car's actuators: the plant holds its brakes, in its lane.
            if s.answerer == Answerer::Plant {
                self.buf.cmds[i] = Command {
                    k,
                    id: self.ids[i],
                    target_lane: self.world.cars[i].lane as u8,
                    mode: Mode::Halted as u8,
                    reason: ModeReason::NodeFailed as u8,
                    _pad: 0,
                    accel_mps2: -HALT_DECEL_MPS2,
                    planned_arrival_s: f64::NAN,
                };
                self.buf.cmd_in[i] = true;
            }
        }
        if let Some(i) = self.buf.cmd_in.iter().position(|h| !h) {
            bail!(
                "tick {k}: vehicle {} said done without a command",
                self.ids[i]
            );
        }
        Ok(())
    }

    /// The plant reads after every `done` of tick k, so the BSMs sent in tick k are all
    /// in: as a receiver would find them at the start of k + 1. It relays them on
    /// `air`, which receivers read at k + 1, the tick a broadcast BSM would have
    /// reached them in.
    fn relay_bsms(&mut self, k: u64) -> Result<()> {
        self.buf.bsms.clear();
        if shared::msg::broadcast_arrival_tick(k + 1, self.bsm_period) {
            self.buf.air.clear();
            let (by_id, buf) = (&self.by_id, &mut self.buf);
            transport::drain_air(&self.ports.bsm, "bsm", |meta, b| {
                if let Some(i) = slot_of(by_id, b.id) {
                    buf.bsms.push((i, b));
                }
                if buf.air.len() < buf.air.capacity() {
                    buf.air.push(AirBsm { meta, bsm: b });
                }
            })?;
            // In an order of our own, so that nothing a receiver does depends on
            // which car answered first (the key is every field a receiver reads).
            self.buf.air.sort_unstable_by_key(|a| {
                let b = &a.bsm;
                (
                    (b.k, b.id, b.msg_cnt, a.meta.true_x_m.to_bits()),
                    (b.x_m.to_bits(), b.speed_mps.to_bits(), b.lane),
                )
            });
            transport::send_slice(&self.ports.air, &self.buf.air, "air")?;
        }
        // Sorting in place without a scratch buffer: a car sends one BSM a tick, so
        // the key is unique.
        self.buf.bsms.sort_unstable_by_key(|(i, b)| (b.k, *i));
        Ok(())
    }

    /// SPaT and MAP (on the BSM ticks, `shared::msg::bsm_period_ticks`), plan entries
    /// and the receivers' channel decisions.
    fn collect_broadcasts(&mut self, k: u64) -> Result<()> {
        let buf = &mut self.buf;
        let rsus = buf.spats.len();
        // Only RSUs publish here; the radio header names which.
        let of = |meta: TxMeta| shared::msg::rsu_index(meta.sender).map_or(0, |i| i.min(rsus - 1));
        buf.spats.iter_mut().for_each(Vec::clear);
        buf.maps.iter_mut().for_each(Vec::clear);
        if shared::msg::broadcast_arrival_tick(k + 1, self.bsm_period) {
            transport::drain_air(&self.ports.spat, "spat", |meta, s| {
                buf.spats[of(meta)].push(s)
            })?;
            transport::drain_air(&self.ports.map, "map", |meta, m| buf.maps[of(meta)].push(m))?;
        }
        buf.plans.iter_mut().for_each(Vec::clear);
        transport::drain_air(&self.ports.plan, "plan", |meta, e| {
            buf.plans[of(meta)].push(e)
        })?;
        buf.decisions.clear();
        buf.decided_by.clear();
        transport::drain_slices(&self.ports.decisions, "decisions", |d| {
            if let Some(first) = d.first() {
                buf.decided_by
                    .push((first.receiver, buf.decisions.len(), d.len()));
                buf.decisions.extend_from_slice(d);
            }
        })?;
        // Each receiver sorted its own (shared::radio::sort_decisions); receivers in
        // id order make the recording independent of which process answered first.
        // A receiver sends one sample a tick, so the key is unique.
        buf.decided_by.sort_unstable();
        Ok(())
    }

    /// Hand the tick's messages to the recorder, cars in slot order.
    fn record(&mut self, k: u64) {
        let (buf, rec) = (&self.buf, &mut self.recorder);
        let in_scenario = |i: &usize| self.slots[*i].on_road();
        for (i, s) in buf
            .sensed
            .iter()
            .enumerate()
            .filter(|(i, _)| in_scenario(i))
        {
            rec.record(k, Record::Sensed(i, *s));
        }
        for (i, c) in buf.cmds.iter().enumerate().filter(|(i, _)| in_scenario(i)) {
            rec.record(k, Record::Command(i, *c));
        }
        for &(i, b) in &buf.bsms {
            rec.record(b.k, Record::Bsm(i, b));
        }
        // RSU by RSU, in intersection order.
        for s in buf.spats.iter().flatten() {
            rec.record(s.k, Record::Spat(*s));
        }
        for m in buf.maps.iter().flatten() {
            rec.record(m.k, Record::Map(*m));
        }
        for e in buf.plans.iter().flatten() {
            rec.record(e.k, Record::Plan(*e));
        }
        for &(receiver, start, len) in &buf.decided_by {
            rec.record_decisions(k, receiver, &buf.decisions[start..start + len]);
        }
    }

    /// Mode changes, the world's step to k + 1 and its events; cars that left.
    fn step(&mut self, k: u64) {
        self.buf.events.clear();
        self.mode_changes(k);
        self.world.step(k, &self.buf.cmds, &mut self.buf.events);
        let mut any_left = false;
        for s in &mut self.slots {
            if s.trip == Trip::Leaving {
                s.trip = Trip::Left { at_k: k };
                any_left = true;
            }
        }
        if any_left {
            // From the tick the car leaves its process may exit (and be reaped by the
            // wait, `newly_dead`); by `reap_left` it has, at a known tick.
            self.excuse_until(k + self.exit_grace_ticks() + 2 * self.bsm_period + 2);
        }
        for e in &self.buf.events {
            self.recorder.record(k, Record::Event(e.clone()));
        }
    }

    /// Every change of a car's (mode, reason) is a `mode_change` event.
    fn mode_changes(&mut self, k: u64) {
        let buf = &mut self.buf;
        for (i, c) in buf.cmds.iter().enumerate() {
            if !self.slots[i].on_road() {
                continue;
            }
            let (Some(to), Some(reason)) = (Mode::from_u8(c.mode), ModeReason::from_u8(c.reason))
            else {
                continue;
            };
            if buf.last_mode[i] != Some((to, reason)) {
                buf.events.push(PlantEvent {
                    k,
                    car: self.ids[i],
                    kind: EventKind::ModeChange {
                        from: buf.last_mode[i].map(|m| m.0),
                        from_reason: buf.last_mode[i].map(|m| m.1),
                        to,
                        reason,
                    },
                });
                buf.last_mode[i] = Some((to, reason));
            }
        }
    }
}
