//! The roadside unit: a fixed-time signal controller that broadcasts SPaT (10 Hz) and
//! the intersection description, MAP (1 Hz). Pure message builders live here; the
//! process in `main.rs` only wires them to the lockstep.

pub mod coop;
pub mod planner;

use shared::fleet::Fleet;
use shared::msg::{Map, MovementEvent, SPAT_EVENTS, Spat};
use shared::signal::SignalPlan;

pub const INTERSECTION_ID: u32 = 1;

/// SPaT at time `t_s`: the current phase and the ones after it (J2735 MovementEvent
/// list), each with its start and min/max end time.
pub fn spat_at(plan: &SignalPlan, k: u64, t_s: f64, msg_cnt: u32) -> Spat {
    let mut events = [MovementEvent::default(); SPAT_EVENTS];
    for (slot, (state, start, end)) in events.iter_mut().zip(plan.events_after(t_s)) {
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
        intersection_id: INTERSECTION_ID,
        t_s,
        events,
    }
}

pub fn map_of(fleet: &Fleet, k: u64, msg_cnt: u32) -> Map {
    Map {
        k,
        msg_cnt,
        intersection_id: INTERSECTION_ID,
        stop_line_m: fleet.road.stop_line_m,
        lane_count: fleet.road.lanes.len() as u32,
        _pad: 0,
        lane_width_m: fleet.road.lane_width_m,
        speed_limit_mps: fleet.road.speed_limit_mps,
        rsu_x_m: fleet.road.stop_line_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::signal::PhaseState;

    #[test]
    fn spat_lists_the_current_phase_then_the_next() {
        let fleet = Fleet::paper();
        let s = spat_at(&fleet.signal, 0, 10.0, 1);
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
