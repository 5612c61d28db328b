//! A receiver's side of the emulated radio: every message a process reads from shared
//! memory passes through here. The channel decides it (from the true distance the
//! sender's [`TxMeta`](crate::msg::TxMeta) header gives), the decision is returned for
//! the recording, and a delivered message is due `latency` ticks after it was sent.

use crate::channel::{Channel, DropReason, LinkStates, Outcome, Reception};
use crate::msg::{Bsm, Decision, MsgClass};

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
pub fn check_bsm(
    b: &Bsm,
    fleet_ids: &[u32],
    receiver: u32,
    lanes: usize,
) -> Result<(), &'static str> {
    if b.id == receiver || !fleet_ids.contains(&b.id) {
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

pub struct RadioReceiver {
    id: u32,
    channel: Channel,
    links: LinkStates,
    step_s: f64,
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
    /// `senders`: every car id of the fleet and `RSU_ID`.
    pub fn new(id: u32, channel: Channel, senders: &[u32], step_s: f64) -> Self {
        Self {
            id,
            channel,
            links: LinkStates::new(senders),
            step_s,
        }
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
