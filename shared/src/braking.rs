//! The worst case of following a car: how close a follower comes to the car ahead
//! when that car starts an emergency stop this instant. The car ahead ramps from its
//! current acceleration to its full deceleration at the jerk bound at once; the
//! follower keeps its own acceleration through its reaction time (actuator delay and
//! one plant step), then does the same. Both obey the bounds the plant enforces, so a
//! follower whose closest gap stays above d_safe, and that brakes whenever it would
//! not, cannot run into the car ahead.
//!
//! One model for the vehicle's emergency brake (`vehicle::gap`) and for the fleet
//! file's check that no car starts where no brake can keep it off the car ahead.

/// Step of the look-ahead, s.
pub const LOOKAHEAD_STEP_S: f64 = 0.05;

/// The two cars now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Following {
    /// Bumper to bumper, m.
    pub gap_m: f64,
    pub v_mps: f64,
    pub v_lead_mps: f64,
    pub a_mps2: f64,
    pub a_lead_mps2: f64,
}

/// What braking can do: both cars' full deceleration and jerk bound (the follower
/// assumes the car ahead brakes as hard as it can itself), and the follower's
/// reaction time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrakingBounds {
    pub d_max_mps2: f64,
    pub jerk_mps3: f64,
    pub react_s: f64,
}

/// The smallest gap, m, over the stop (sampled every [`LOOKAHEAD_STEP_S`] until the
/// follower stands, at most 60 s), never above `stop_below_m` once a sample falls
/// below it: the search ends there, as the answer is then known.
pub fn closest_gap_m(now: &Following, b: &BrakingBounds, stop_below_m: f64) -> f64 {
    let mut gap = now.gap_m;
    let mut closest = gap;
    let (mut v, mut v_lead) = (now.v_mps, now.v_lead_mps.max(0.0));
    let (mut a, mut a_lead) = (now.a_mps2, now.a_lead_mps2);
    let dt = LOOKAHEAD_STEP_S;
    let mut t = 0.0;
    while v > 0.0 {
        closest = closest.min(gap);
        if gap < stop_below_m {
            return closest;
        }
        if t >= b.react_s {
            a = (a - b.jerk_mps3 * dt).max(-b.d_max_mps2);
        }
        a_lead = (a_lead - b.jerk_mps3 * dt).max(-b.d_max_mps2);
        let v_next = (v + a * dt).max(0.0);
        let vl_next = (v_lead + a_lead * dt).max(0.0);
        gap -= 0.5 * (v + v_next) * dt - 0.5 * (v_lead + vl_next) * dt;
        v = v_next;
        v_lead = vl_next;
        t += dt;
        if t > 60.0 {
            break;
        }
    }
    closest.min(gap)
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER: BrakingBounds = BrakingBounds {
        d_max_mps2: 3.5,
        jerk_mps3: 2.0,
        react_s: 0.06,
    };

    fn following(gap_m: f64, v_mps: f64, v_lead_mps: f64) -> Following {
        Following {
            gap_m,
            v_mps,
            v_lead_mps,
            a_mps2: 0.0,
            a_lead_mps2: 0.0,
        }
    }

    #[test]
    fn equal_speeds_lose_only_the_reaction_distance() {
        // Both ramp alike; the follower starts braking once its 0.06 s reaction is
        // over, at the next look-ahead step (0.1 s): it loses v times that, 1.3 m at
        // 13 m/s, and nothing more.
        let g = closest_gap_m(&following(10.0, 13.0, 13.0), &PAPER, f64::NEG_INFINITY);
        assert!(g < 10.0 && g > 10.0 - 13.0 * 0.1 - 1e-9, "{g}");
    }

    #[test]
    fn a_fast_closer_on_a_short_gap_cannot_keep_it() {
        // 5.3 m behind, 2.68 m/s faster (a bunched generated fleet that collided):
        // even braking at once it closes to well below 2 m.
        let g = closest_gap_m(&following(5.3, 14.55, 11.87), &PAPER, f64::NEG_INFINITY);
        assert!(g < 2.0, "{g}");
        // With room, it can.
        let g = closest_gap_m(&following(25.0, 14.55, 11.87), &PAPER, f64::NEG_INFINITY);
        assert!(g > 2.0, "{g}");
        // A slower follower gains room.
        let g = closest_gap_m(&following(5.3, 10.0, 12.0), &PAPER, f64::NEG_INFINITY);
        assert!(g >= 5.3 - 1e-9, "{g}");
    }

    #[test]
    fn the_search_ends_once_below_the_threshold() {
        let now = following(5.3, 14.55, 11.87);
        let full = closest_gap_m(&now, &PAPER, f64::NEG_INFINITY);
        let cut = closest_gap_m(&now, &PAPER, 4.0);
        assert!(cut < 4.0 && cut >= full, "{cut} {full}");
    }
}
