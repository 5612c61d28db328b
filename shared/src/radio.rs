//! A receiver's side of the emulated radio: every message a process reads from shared
//! memory passes through here. The channel decides it (from the true distance the
//! sender's [`TxMeta`](crate::msg::TxMeta) header gives), the decision is returned for
//! the recording, and a delivered message is due `latency` ticks after it was sent.

use crate::channel::{Channel, DropReason, LinkStates, Outcome, Reception};
use crate::msg::{Bsm, Decision, Map, MsgClass, NO_CAR, PlanEntry, Role, Spat};
use crate::signal::PhaseState;

/// The code of a drop reason in a [`Decision`]: its discriminant + 1 (0 = delivered).
pub fn reason_code(r: DropReason) -> u8 {
    r as u8 + 1
}

/// The drop reason of a [`Decision::reason`] code.
pub fn reason_of(code: u8) -> Option<DropReason> {
    code.checked_sub(1).and_then(DropReason::from_u8)
}

/// Whether a received BSM may be acted on: its sender is a car of the fleet (and not
/// the receiver itself), and its values are finite and within physical bounds. A
/// message that fails is dropped as [`DropReason::Malformed`] before the channel
/// decides anything (the channel's per-link state exists only for the fleet's cars).
/// `fleet_ids` sorted (a receiver checks every BSM of every car: a scan would make
/// the fleet's BSM tick quadratic in each receiver).
pub fn check_bsm(
    b: &Bsm,
    fleet_ids: &[u32],
    receiver: u32,
    lanes: usize,
) -> Result<(), &'static str> {
    if b.id == receiver || fleet_ids.binary_search(&b.id).is_err() {
        return Err("sender not in the fleet");
    }
    let finite = [b.x_m, b.speed_mps, b.accel_mps2, b.length_m, b.width_m];
    if finite.iter().any(|v| !v.is_finite()) {
        return Err("a value that is not finite");
    }
    if !(0.0..=100.0).contains(&b.speed_mps)
        || b.accel_mps2.abs() > 50.0
        || !(0.0..=30.0).contains(&b.length_m)
        || (b.lane as usize) >= lanes
        || b.planned_arrival_s.is_infinite()
    {
        return Err("a value out of bounds");
    }
    Ok(())
}

/// Whether a received SPaT may be acted on: finite times, known phase states, and
/// each movement event's start, minimum and maximum end in order. (Only the RSU sends
/// SPaT; what it sends can still be corrupt.)
pub fn check_spat(s: &Spat) -> Result<(), &'static str> {
    if !s.t_s.is_finite() {
        return Err("a value that is not finite");
    }
    if s.events[0].state == 0 {
        return Err("no current phase");
    }
    let mut last_start = f64::NEG_INFINITY;
    for e in s.events.iter().filter(|e| e.state != 0) {
        if PhaseState::from_code(e.state).is_none() {
            return Err("an unknown phase state");
        }
        let times = [e.start_s, e.min_end_s, e.max_end_s];
        if times.iter().any(|v| !v.is_finite()) {
            return Err("a value that is not finite");
        }
        if !(e.start_s <= e.min_end_s && e.min_end_s <= e.max_end_s && e.start_s >= last_start) {
            return Err("phase times out of order");
        }
        last_start = e.start_s;
    }
    Ok(())
}

/// Whether a received MAP may be acted on: the fleet's lane count, finite geometry.
pub fn check_map(m: &Map, lanes: usize) -> Result<(), &'static str> {
    let finite = [m.stop_line_m, m.lane_width_m, m.speed_limit_mps, m.rsu_x_m];
    if finite.iter().any(|v| !v.is_finite()) {
        return Err("a value that is not finite");
    }
    if m.lane_count as usize != lanes || m.lane_width_m <= 0.0 || m.speed_limit_mps <= 0.0 {
        return Err("a value out of bounds");
    }
    Ok(())
}

/// Whether a received plan entry may be acted on: a known role, a lane of the road,
/// cars of the fleet, finite times (the predecessor's arrival may be absent, NaN).
/// `fleet_ids` sorted.
pub fn check_plan_entry(
    e: &PlanEntry,
    fleet_ids: &[u32],
    lanes: usize,
) -> Result<(), &'static str> {
    let known = |id: &u32| fleet_ids.binary_search(id).is_ok();
    if !known(&e.id)
        || !known(&e.leader_id)
        || !(e.predecessor_id == NO_CAR || known(&e.predecessor_id))
    {
        return Err("a car that is not in the fleet");
    }
    let finite = [
        e.planned_arrival_s,
        e.cluster_last_arrival_s,
        e.green_start_s,
        e.green_end_s,
    ];
    if finite.iter().any(|v| !v.is_finite()) || e.predecessor_arrival_s.is_infinite() {
        return Err("a value that is not finite");
    }
    if Role::from_u8(e.role).is_none()
        || e.lane as usize >= lanes
        || e.seq == 0
        || e.discharge > 1
        || e.cluster_size == 0
        || e.green_start_s > e.green_end_s
    {
        return Err("a value out of bounds");
    }
    Ok(())
}

/// The sender id a `malformed` fault puts on every other BSM: not a car of any fleet
/// (fleet ids are below it) and not the RSU's.
pub const MALFORMED_SENDER_ID: u32 = 0xDEAD_BEEF;

/// What a `malformed` fault makes of the `n`-th message a node sends: odd ones carry
/// impossible values (NaN), even ones a wrong identity or an impossible field, so
/// that receivers meet both kinds.
pub fn corrupt_bsm(b: &mut Bsm, n: u32) {
    if n % 2 == 1 {
        b.x_m = f64::NAN;
        b.speed_mps = f64::NAN;
    } else {
        b.id = MALFORMED_SENDER_ID;
    }
}

/// See [`corrupt_bsm`]: a NaN phase start, or an unknown phase state.
pub fn corrupt_spat(s: &mut Spat, n: u32) {
    if n % 2 == 1 {
        s.events[0].start_s = f64::NAN;
    } else {
        s.events[0].state = 0xEE;
    }
}

/// See [`corrupt_bsm`]: a NaN stop line, or a lane count not the road's.
pub fn corrupt_map(m: &mut Map, n: u32) {
    if n % 2 == 1 {
        m.stop_line_m = f64::NAN;
    } else {
        m.lane_count = 0xEE;
    }
}

/// See [`corrupt_bsm`]: a NaN planned arrival, or a lane the road does not have.
pub fn corrupt_plan_entry(e: &mut PlanEntry, n: u32) {
    if n % 2 == 1 {
        e.planned_arrival_s = f64::NAN;
    } else {
        e.lane = 0xEE;
    }
}

/// The decision recorded for a message rejected as malformed.
pub fn malformed(h: &Heard, receiver: u32) -> Decision {
    Decision {
        sent_k: h.sent_k,
        sender: h.sender,
        receiver,
        seq: h.seq,
        class: h.class as u8,
        delivered: 0,
        reason: reason_code(DropReason::Malformed),
        _pad: 0,
        latency_ticks: 0,
        _pad2: 0,
        distance_m: (h.sender_true_x_m - h.receiver_true_x_m).abs(),
    }
}

/// Put one receiver's decisions of a tick in the order they are recorded in: by
/// class, sender, send tick and sequence (every field in the key, so that equal keys
/// are equal decisions and the unstable, allocation-free sort is deterministic). The
/// plant records receivers in id order, so the recording never depends on the order
/// in which messages were read from shared memory.
pub fn sort_decisions(d: &mut [Decision]) {
    d.sort_unstable_by_key(|d| {
        (
            (d.receiver, d.class, d.sender, d.sent_k, d.seq),
            (
                d.delivered,
                d.reason,
                d.latency_ticks,
                d.distance_m.to_bits(),
            ),
        )
    });
}

/// One receiver's radio: the channel's decisions with their per-link state, and the
/// decisions of the current tick, gathered for the plant's recording. The RSU and
/// every vehicle receive through it alike.
pub struct RadioReceiver {
    id: u32,
    channel: Channel,
    links: LinkStates,
    step_s: f64,
    /// This tick's decisions, sent to the plant as one sample.
    decided: Vec<Decision>,
}

/// A reception to decide: what the receiver read, and where both antennas truly are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Heard {
    pub class: MsgClass,
    pub sender: u32,
    pub seq: u32,
    pub sent_k: u64,
    pub sender_true_x_m: f64,
    pub receiver_true_x_m: f64,
}

impl RadioReceiver {
    /// `senders`: every car id of the fleet and every RSU's (`crate::msg::rsu_id`).
    pub fn new(id: u32, channel: Channel, senders: &[u32], step_s: f64) -> Self {
        Self {
            id,
            channel,
            links: LinkStates::new(senders),
            step_s,
            decided: Vec::new(),
        }
    }

    /// Room for `n` decisions a tick, reserved now so that the loop never allocates.
    pub fn with_decisions_per_tick(mut self, n: usize) -> Self {
        self.decided = Vec::with_capacity(n);
        self
    }

    /// Check, then decide: a message that failed its receiver's check (`valid` false)
    /// is recorded as `malformed` and goes no further (the channel's per-link state
    /// exists only for real senders); any other is decided by the channel. The
    /// decision joins the tick's; a delivered message's due tick is returned.
    pub fn hear(&mut self, valid: bool, h: &Heard) -> Option<u64> {
        if !valid {
            self.decided.push(malformed(h, self.id));
            return None;
        }
        let (d, due) = self.receive(h);
        self.decided.push(d);
        due
    }

    /// The tick's decisions in their recorded order ([`sort_decisions`]).
    pub fn tick_decisions(&mut self) -> &[Decision] {
        sort_decisions(&mut self.decided);
        &self.decided
    }

    /// Forget the tick's decisions (they were sent).
    pub fn start_tick(&mut self) {
        self.decided.clear();
    }

    pub fn channel(&self) -> &Channel {
        &self.channel
    }

    /// Decide one reception: the decision to record, and the tick from which the
    /// message is visible if it was delivered.
    pub fn receive(&mut self, h: &Heard) -> (Decision, Option<u64>) {
        let distance_m = (h.sender_true_x_m - h.receiver_true_x_m).abs();
        let rx = Reception {
            class: h.class,
            sender: h.sender,
            receiver: self.id,
            seq: h.seq,
            distance_m,
            sent_t_s: h.sent_k as f64 * self.step_s,
        };
        let outcome = self.channel.decide(&mut self.links, &rx);
        let mut d = Decision {
            sent_k: h.sent_k,
            sender: h.sender,
            receiver: self.id,
            seq: h.seq,
            class: h.class as u8,
            delivered: 0,
            reason: 0,
            _pad: 0,
            latency_ticks: 0,
            _pad2: 0,
            distance_m,
        };
        match outcome {
            Outcome::Delivered { latency_ticks } => {
                d.delivered = 1;
                d.latency_ticks = latency_ticks;
                (d, Some(h.sent_k + latency_ticks as u64))
            }
            Outcome::Dropped(reason) => {
                d.reason = reason_code(reason);
                (d, None)
            }
        }
    }
}

#[cfg(test)]
mod check_tests {
    use super::*;

    #[test]
    // A table of malformed messages, one assertion each.
    #[allow(clippy::too_many_lines)]
    fn malformed_spat_map_and_plan_are_refused_and_corruption_is_always_caught() {
        use crate::msg::{MovementEvent, SPAT_EVENTS};
        let mut events = [MovementEvent::default(); SPAT_EVENTS];
        for (i, (e, state)) in events.iter_mut().zip([6u8, 8, 3, 6]).enumerate() {
            e.state = state;
            e.start_s = 10.0 * i as f64;
            e.min_end_s = 10.0 * (i + 1) as f64;
            e.max_end_s = e.min_end_s;
        }
        let spat = Spat {
            k: 1,
            msg_cnt: 1,
            intersection_id: 1,
            t_s: 0.5,
            events,
        };
        assert_eq!(check_spat(&spat), Ok(()));
        let bad_spat = |f: &dyn Fn(&mut Spat)| {
            let mut s = spat;
            f(&mut s);
            check_spat(&s)
        };
        assert!(bad_spat(&|s| s.t_s = f64::NAN).is_err());
        assert!(bad_spat(&|s| s.events[0].state = 0).is_err());
        assert!(bad_spat(&|s| s.events[1].state = 7).is_err());
        assert!(bad_spat(&|s| s.events[2].max_end_s = f64::INFINITY).is_err());
        assert!(bad_spat(&|s| s.events[1].min_end_s = 5.0).is_err());
        assert!(bad_spat(&|s| s.events[2].start_s = 1.0).is_err());

        let map = Map {
            stop_line_m: 0.0,
            lane_count: 2,
            lane_width_m: 3.5,
            speed_limit_mps: 15.6,
            ..Map::default()
        };
        assert_eq!(check_map(&map, 2), Ok(()));
        assert!(check_map(&map, 3).is_err());
        assert!(
            check_map(
                &Map {
                    lane_width_m: f64::NAN,
                    ..map
                },
                2
            )
            .is_err()
        );

        let ids = [1, 2, 3];
        let entry = PlanEntry {
            id: 2,
            leader_id: 1,
            predecessor_id: 1,
            cluster_size: 3,
            role: Role::Follower as u8,
            lane: 1,
            seq: 2,
            planned_arrival_s: 30.0,
            predecessor_arrival_s: 29.0,
            cluster_last_arrival_s: 31.0,
            green_start_s: 28.0,
            green_end_s: 58.0,
            ..PlanEntry::default()
        };
        assert_eq!(check_plan_entry(&entry, &ids, 2), Ok(()));
        let leader = PlanEntry {
            id: 1,
            predecessor_id: NO_CAR,
            predecessor_arrival_s: f64::NAN,
            role: Role::ClusterLeader as u8,
            seq: 1,
            ..entry
        };
        assert_eq!(check_plan_entry(&leader, &ids, 2), Ok(()));
        let bad_plan = |f: &dyn Fn(&mut PlanEntry)| {
            let mut e = entry;
            f(&mut e);
            check_plan_entry(&e, &ids, 2)
        };
        assert!(bad_plan(&|e| e.leader_id = 9).is_err());
        assert!(bad_plan(&|e| e.predecessor_id = 9).is_err());
        assert!(bad_plan(&|e| e.role = 3).is_err());
        assert!(bad_plan(&|e| e.seq = 0).is_err());
        assert!(bad_plan(&|e| e.discharge = 2).is_err());
        assert!(bad_plan(&|e| e.green_end_s = 1.0).is_err());
        assert!(bad_plan(&|e| e.predecessor_arrival_s = f64::NEG_INFINITY).is_err());

        // Whatever the fault does to a good message, the check refuses it.
        for n in 1..=4 {
            let mut s = spat;
            corrupt_spat(&mut s, n);
            assert!(check_spat(&s).is_err(), "spat {n}");
            let mut m = map;
            corrupt_map(&mut m, n);
            assert!(check_map(&m, 2).is_err(), "map {n}");
            let mut e = entry;
            corrupt_plan_entry(&mut e, n);
            assert!(check_plan_entry(&e, &ids, 2).is_err(), "plan {n}");
            let mut b = Bsm {
                id: 2,
                speed_mps: 10.0,
                length_m: 4.5,
                ..Bsm::default()
            };
            assert_eq!(check_bsm(&b, &ids, 1, 2), Ok(()));
            corrupt_bsm(&mut b, n);
            assert!(check_bsm(&b, &ids, 1, 2).is_err(), "bsm {n}");
        }
    }

    #[test]
    fn malformed_bsms_are_refused_with_a_reason() {
        let ok = Bsm {
            id: 3,
            x_m: -100.0,
            speed_mps: 12.0,
            length_m: 5.0,
            width_m: 1.8,
            lane: 1,
            planned_arrival_s: f64::NAN,
            ..Bsm::default()
        };
        let ids = [1, 2, 3];
        assert_eq!(check_bsm(&ok, &ids, 1, 2), Ok(()));
        let bad = |f: &dyn Fn(&mut Bsm)| {
            let mut b = ok;
            f(&mut b);
            check_bsm(&b, &ids, 1, 2)
        };
        assert!(bad(&|b| b.id = 9).is_err());
        assert!(bad(&|b| b.id = 1).is_err(), "its own id");
        assert!(bad(&|b| b.speed_mps = f64::NAN).is_err());
        assert!(bad(&|b| b.x_m = f64::INFINITY).is_err());
        assert!(bad(&|b| b.speed_mps = -1.0).is_err());
        assert!(bad(&|b| b.lane = 2).is_err());
        assert!(bad(&|b| b.planned_arrival_s = f64::INFINITY).is_err());
        let h = Heard {
            class: MsgClass::Bsm,
            sender: 9,
            seq: 1,
            sent_k: 5,
            sender_true_x_m: 0.0,
            receiver_true_x_m: 3.0,
        };
        let d = malformed(&h, 1);
        assert_eq!(reason_of(d.reason), Some(DropReason::Malformed));
        assert_eq!((d.delivered, d.sender, d.distance_m), (0, 9, 3.0));
    }
}
