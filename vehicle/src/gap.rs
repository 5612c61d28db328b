//! Car-following safety from the forward radar. It never plans; it only caps the
//! acceleration any other controller asks for, so that no profile can close the gap
//! below d_safe.
//!
//! The cap is the interaction term of the Intelligent Driver Model (Treiber, Hennecke,
//! Helbing 2000): a = a_max (1 - (s* / s)^2), s* = s0 + v T + v dv / (2 sqrt(a_max b)),
//! with s0 a margin above d_safe and a time gap T below the one the controller keeps,
//! so it stays out of the way of a car that keeps its planned headway.

use shared::fleet::VehicleParams;
use shared::msg::Sensed;

/// Comfortable deceleration of the IDM term, m/s^2.
const COMFORT_DECEL_MPS2: f64 = 2.0;

/// How the cap stands back: the IDM's time gap T and the margin above d_safe of s0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GapPolicy {
    pub time_gap_s: f64,
    pub margin_m: f64,
}

impl GapPolicy {
    /// Ego-EAD keeps 2 s headways: T is half of that, s0 = d_safe + 1 m.
    pub fn ego(headway_s: f64) -> Self {
        Self {
            time_gap_s: 0.5 * headway_s,
            margin_m: 1.0,
        }
    }

    /// Coop-EAD strings run at 1 s headways (a few metres at low speed): the cap only
    /// guards d_safe and the closing speed.
    pub fn coop() -> Self {
        // The RSU plans string headways that leave this gap (min_string_headway_s).
        Self {
            time_gap_s: shared::arrival::STRING_TIME_GAP_S,
            margin_m: shared::arrival::STRING_GAP_MARGIN_M,
        }
    }
}

/// Upper bound on acceleration from the radar reading, or None with no car ahead.
pub fn gap_cap(s: &Sensed, p: &VehicleParams, policy: GapPolicy) -> Option<f64> {
    if s.has_lead != 1 || !s.gap_m.is_finite() {
        return None;
    }
    let v = s.speed_mps;
    let closing = -s.rel_speed_mps;
    let s0 = p.d_safe_m + policy.margin_m;
    let desired = s0
        + v * policy.time_gap_s
        + v * closing / (2.0 * (p.a_max_mps2 * COMFORT_DECEL_MPS2).sqrt());
    let gap = s.gap_m.max(0.1);
    let ratio = desired.max(0.0) / gap;
    Some(p.a_max_mps2 * (1.0 - ratio * ratio))
}

/// Margin over d_safe the emergency check keeps (m).
const EMERGENCY_MARGIN_M: f64 = 0.5;

/// Whether the car must brake with everything now to keep d_safe if the car ahead
/// starts an emergency stop at this instant (`shared::braking`: the car ahead ramps
/// from its current acceleration, its radar's, to full deceleration at the jerk
/// bound; we keep ours through the actuator delay and one plant step, then do the
/// same). Both obey the bounds the plant enforces, so a car that brakes whenever this
/// check fires cannot run into the car ahead.
pub fn emergency_brake_needed(s: &Sensed, p: &VehicleParams, step_s: f64) -> bool {
    if s.has_lead != 1 || !s.gap_m.is_finite() {
        return false;
    }
    let now = shared::braking::Following {
        gap_m: s.gap_m,
        v_mps: s.speed_mps,
        v_lead_mps: s.speed_mps + s.rel_speed_mps,
        a_mps2: s.accel_mps2,
        a_lead_mps2: if s.lead_accel_mps2.is_finite() {
            s.lead_accel_mps2
        } else {
            -p.d_max_mps2
        },
    };
    let bounds = shared::braking::BrakingBounds {
        d_max_mps2: p.d_max_mps2,
        jerk_mps3: p.jerk_max_mps3,
        react_s: p.actuator_delay_s + step_s,
    };
    let keep = p.d_safe_m + EMERGENCY_MARGIN_M;
    shared::braking::closest_gap_m(&now, &bounds, keep) < keep
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::fleet::Fleet;

    #[test]
    fn emergency_check_allows_a_one_second_string_and_catches_a_fast_closer() {
        let p = Fleet::paper().defaults;
        // 1 s headway at 11 m/s, equal speeds: 6 m gap is safe.
        let mut s = sensed(6.0, 11.0, 0.0);
        assert!(!emergency_brake_needed(&s, &p, 0.01));
        // Closing at 5 m/s on 20 m while accelerating: brake now.
        s = sensed(20.0, 17.0, -5.0);
        s.accel_mps2 = 1.5;
        assert!(emergency_brake_needed(&s, &p, 0.01));
        // Far away: nothing to do.
        assert!(!emergency_brake_needed(
            &sensed(200.0, 17.0, -5.0),
            &p,
            0.01
        ));
    }

    fn sensed(gap: f64, v: f64, rel: f64) -> Sensed {
        Sensed {
            has_lead: 1,
            gap_m: gap,
            speed_mps: v,
            rel_speed_mps: rel,
            lead_accel_mps2: 0.0,
            ..Sensed::default()
        }
    }

    #[test]
    fn planned_headway_leaves_the_cap_above_zero() {
        let p = Fleet::paper().defaults;
        // 2 s headway at 12 m/s: 24 m front to front, 19 m gap.
        let cap = gap_cap(&sensed(19.0, 12.0, 0.0), &p, GapPolicy::ego(2.0)).unwrap();
        assert!(cap > 0.5, "{cap}");
    }

    #[test]
    fn closing_fast_on_a_short_gap_brakes_hard() {
        let p = Fleet::paper().defaults;
        let cap = gap_cap(&sensed(8.0, 15.0, -8.0), &p, GapPolicy::ego(2.0)).unwrap();
        assert!(cap < -3.0, "{cap}");
    }

    #[test]
    fn no_lead_no_cap() {
        let p = Fleet::paper().defaults;
        assert_eq!(gap_cap(&Sensed::default(), &p, GapPolicy::ego(2.0)), None);
    }
}
