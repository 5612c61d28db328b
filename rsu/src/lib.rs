//! The roadside unit: a fixed-time signal controller that broadcasts SPaT (10 Hz) and
//! the intersection description, MAP (1 Hz). Pure message builders live here; the
//! process in `main.rs` only wires them to the lockstep.

pub mod coop;
pub mod planner;

use shared::fleet::Intersection;
use shared::msg::{MovementEvent, SPAT_EVENTS, Spat};

/// SPaT of intersection `at` at time `t_s`: the current phase and the ones after it
/// (J2735 MovementEvent list), each with its start and min/max end time.
pub fn spat_at(at: &Intersection, k: u64, t_s: f64, msg_cnt: u32) -> Spat {
    let mut events = [MovementEvent::default(); SPAT_EVENTS];
    for (slot, (state, start, end)) in events.iter_mut().zip(at.signal.events_after(t_s)) {
        *slot = MovementEvent {
            state: state.code(),
            _pad: [0; 7],
            start_s: start,
            min_end_s: end,
            max_end_s: end,
        };
    }
    Spat {
        k,
        msg_cnt,
        intersection_id: at.id,
        t_s,
        events,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::fleet::Fleet;
    use shared::signal::PhaseState;

    #[test]
    fn spat_lists_the_current_phase_then_the_next() {
        let fleet = Fleet::paper();
        let s = spat_at(fleet.first(), 0, 10.0, 1);
        assert_eq!(s.intersection_id, shared::msg::INTERSECTION_ID);
        assert_eq!(
            PhaseState::from_code(s.events[0].state),
            Some(PhaseState::Red)
        );
        assert_eq!(s.events[0].min_end_s, 27.0);
        assert_eq!(
            PhaseState::from_code(s.events[1].state),
            Some(PhaseState::Green)
        );
        assert_eq!((s.events[1].start_s, s.events[1].max_end_s), (27.0, 35.0));
        assert_eq!(
            PhaseState::from_code(s.events[2].state),
            Some(PhaseState::Yellow)
        );
    }
}
