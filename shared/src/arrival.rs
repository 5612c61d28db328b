//! Earliest time-to-arrival at the stop line (Section III.A, Eq. 2-8), used by the
//! initial clustering and the sequencing as each car's release time, and its smooth
//! counterpart (Section III.D, Eq. 23-24 as we derive them in [`crate::profile`]).
//!
//! Both return a duration from now (`t_i^e`); the absolute earliest arrival of Eq. 6
//! and Eq. 8 is `T_i^e = T_0 + t_i^e`.
//!
//! For the paper's vehicle 16 (700 m at 13.30 m/s, `v_lim` 17.88 m/s, `a_max`
//! 3.5 m/s^2), Eq. 8 gives 39.32 s (paper-notes: "about 39.3 s"), after the first green
//! ends at 35 s; with the half-sine ramp and our `jerk_max` of 2 m/s^3 it is 39.58 s.

use crate::profile::{Limits, nonstop_family};

/// Eq. 2-8: earliest time-to-arrival (seconds from now) at the stop line `d0_m` ahead,
/// from speed `v0_mps`, accelerating at `a_max_mps2` to `v_lim_mps` then cruising, or
/// not reaching `v_lim` before the line (Eq. 5). Infinite jerk, as in the paper.
///
/// Edge cases: `d0_m <= 0` (at or past the line) gives 0. A car at or above the limit
/// is not made to accelerate: it is assumed to hold its speed, `d0 / v0` (equal to
/// Eq. 7 at `v0 = v_lim`, and a lower bound of any legal plan, which would slow it).
/// Non-finite inputs, a negative speed, or a non-positive `v_lim` or `a_max` give NaN.
pub fn earliest_time_to_arrival(d0_m: f64, v0_mps: f64, v_lim_mps: f64, a_max_mps2: f64) -> f64 {
    let finite = d0_m.is_finite() && v0_mps.is_finite() && v_lim_mps.is_finite();
    if !(finite && a_max_mps2.is_finite() && v0_mps >= 0.0 && v_lim_mps > 0.0 && a_max_mps2 > 0.0) {
        return f64::NAN;
    }
    if d0_m <= 0.0 {
        return 0.0;
    }
    if v0_mps >= v_lim_mps {
        return d0_m / v0_mps;
    }
    // Eq. 2: distance to accelerate from v0 to v_lim at a_max.
    let d_acc = (v_lim_mps * v_lim_mps - v0_mps * v0_mps) / (2.0 * a_max_mps2);
    if d0_m < d_acc {
        // Eq. 5, t = (-v0 + sqrt(v0^2 + 2 a d0)) / a, written without the cancellation
        // of its numerator: t = 2 d0 / (v0 + sqrt(v0^2 + 2 a d0)).
        2.0 * d0_m / (v0_mps + (v0_mps * v0_mps + 2.0 * a_max_mps2 * d0_m).sqrt())
    } else {
        // Eq. 7: t_acc + (d0 - d_acc) / v_lim.
        let dv = v_lim_mps - v0_mps;
        (dv * dv + 2.0 * a_max_mps2 * d0_m) / (2.0 * a_max_mps2 * v_lim_mps)
    }
}

/// Same, but with the half-sine acceleration ramp the vehicles really drive (see
/// [`crate::profile`]), so that acceleration stays within `a_max` and jerk within
/// `jerk_max`: the car ramps up to `v_max` with the shortest such ramp, then cruises.
/// When the ramp fits before the line this is Eq. 23 with `p = pi / T_r` of Eq. 24,
/// `t^e = d0 / v_lim + T_r (v_lim - v0) / (2 v_lim)`; when it does not, it is the time of
/// the ramp that ends exactly at the line. [`crate::profile::ApproachProfile::plan`]
/// reaches the line at exactly this time, and reports it (plus `t0`) as `TooEarly`
/// for any earlier request.
///
/// It is never earlier than [`earliest_time_to_arrival`] for a car within the limit
/// (a half-sine ramp averages `2 a_max / pi` at best).
///
/// Edge cases: `d0_m <= 0` gives 0; invalid inputs (non-finite, negative speed,
/// non-positive limits) give NaN. A car above `v_max` ramps down to it; if it is too
/// close to the line for that (no profile exists, `plan` rejects it), the result is
/// the lower bound `d0 / v0`.
pub fn earliest_time_to_arrival_smooth(d0_m: f64, v0_mps: f64, limits: &Limits) -> f64 {
    let limits_ok = [
        limits.v_max_mps,
        limits.a_max_mps2,
        limits.d_max_mps2,
        limits.jerk_max_mps3,
    ]
    .iter()
    .all(|x| x.is_finite() && *x > 0.0);
    if !(limits_ok && d0_m.is_finite() && v0_mps.is_finite() && v0_mps >= 0.0) {
        return f64::NAN;
    }
    if d0_m <= 0.0 {
        return 0.0;
    }
    match nonstop_family(d0_m, v0_mps, limits) {
        Some(family) => family.t_earliest_s,
        None => d0_m / v0_mps,
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::profile::{ApproachProfile, ProfileError, Scenario};

    const PAPER: Limits = Limits {
        v_max_mps: 17.88,
        a_max_mps2: 3.5,
        d_max_mps2: 3.5,
        jerk_max_mps3: 2.0,
    };

    #[test]
    fn eq5_branch_by_hand() {
        // 6 m from 1 m/s at 2 m/s^2 (limit far away): 1 * 2 + 0.5 * 2 * 2^2 = 6, t = 2 s.
        let t = earliest_time_to_arrival(6.0, 1.0, 30.0, 2.0);
        assert!((t - 2.0).abs() < 1e-12, "{t}");
        // From standstill: d = a t^2 / 2, 25 m at 2 m/s^2 is 5 s.
        let t = earliest_time_to_arrival(25.0, 0.0, 30.0, 2.0);
        assert!((t - 5.0).abs() < 1e-12, "{t}");
    }

    #[test]
    fn eq7_branch_by_hand() {
        // 10 -> 20 m/s at 2 m/s^2: t_acc 5 s over d_acc 75 m, then 100 m at 20 m/s: 10 s.
        let t = earliest_time_to_arrival(175.0, 10.0, 20.0, 2.0);
        assert!((t - 10.0).abs() < 1e-12, "{t}");
        // Already at the limit: just cruise.
        assert!((earliest_time_to_arrival(100.0, 20.0, 20.0, 2.0) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn continuous_at_the_acceleration_distance() {
        for &(v0, v_lim, a) in &[(0.0, 17.88, 3.5), (10.0, 20.0, 2.0), (13.3, 17.88, 3.5)] {
            let d_acc = (v_lim * v_lim - v0 * v0) / (2.0 * a);
            let t_acc = (v_lim - v0) / a;
            let below = earliest_time_to_arrival(d_acc * (1.0 - 1e-12), v0, v_lim, a);
            let at = earliest_time_to_arrival(d_acc, v0, v_lim, a);
            let above = earliest_time_to_arrival(d_acc * (1.0 + 1e-12), v0, v_lim, a);
            assert!((below - t_acc).abs() < 1e-9 && (at - t_acc).abs() < 1e-9);
            assert!((above - t_acc).abs() < 1e-9, "{below} {at} {above} {t_acc}");
        }
    }

    #[test]
    fn paper_vehicle_16_misses_the_first_green() {
        // Eq. 8: (17.88 - 13.30)^2 / (2 * 3.5 * 17.88) + 700 / 17.88 = 0.1676 + 39.1499
        // = 39.3175 s; paper-notes: "about 39.3 s", after the green ends at 35 s.
        let t = earliest_time_to_arrival(700.0, 13.30, 17.88, 3.5);
        assert!((t - 39.3175).abs() < 1e-3, "{t}");
        assert!((39.25..39.35).contains(&t) && t > 35.0);
        // Smooth, jerk_max 2 m/s^3: the ramp of 4.58 m/s is jerk-bound, T_r = pi *
        // sqrt(4.58 / 4) = 3.362 s, and t = 700 / 17.88 + 3.362 * 4.58 / 35.76 = 39.58 s.
        let s = earliest_time_to_arrival_smooth(700.0, 13.30, &PAPER);
        assert!((s - 39.5805).abs() < 1e-3, "{s}");
    }

    #[test]
    fn smooth_is_eq23_when_the_ramp_fits() {
        for &(d0, v0) in &[(300.0, 13.41), (700.0, 13.3), (500.0, 0.0), (100.0, 17.0)] {
            let dv = PAPER.v_max_mps - v0;
            // Eq. 24, p = min{2 a_max / dv, sqrt(2 jerk_max / dv)}; Eq. 23.
            let p = (2.0 * PAPER.a_max_mps2 / dv).min((2.0 * PAPER.jerk_max_mps3 / dv).sqrt());
            let eq23 = (d0 - v0 * PI / (2.0 * p)) / PAPER.v_max_mps + PI / (2.0 * p);
            let t = earliest_time_to_arrival_smooth(d0, v0, &PAPER);
            assert!((t - eq23).abs() < 1e-9, "{d0} {v0}: {t} vs {eq23}");
        }
    }

    #[test]
    fn smooth_is_never_earlier_and_the_profile_reaches_it() {
        let mut checked = 0;
        for i in 0..40 {
            let d0 = 0.2 * 1.25f64.powi(i);
            for j in 0..=12 {
                let v0 = PAPER.v_max_mps * j as f64 / 12.0;
                for &jerk in &[0.5, 2.0, 1e6] {
                    let limits = Limits {
                        jerk_max_mps3: jerk,
                        ..PAPER
                    };
                    let plain = earliest_time_to_arrival(d0, v0, 17.88, 3.5);
                    let smooth = earliest_time_to_arrival_smooth(d0, v0, &limits);
                    assert!(smooth >= plain, "{d0} {v0} {jerk}: {smooth} < {plain}");
                    let t0 = 4.0;
                    let p = ApproachProfile::plan(t0, d0, v0, t0 + smooth, 10.0, &limits)
                        .unwrap_or_else(|e| panic!("{d0} {v0} {jerk}: {e}"));
                    assert!((p.sample(t0 + smooth).s_m - d0).abs() < 1e-6);
                    // Speed up or cruise; from standstill with the line very close, the
                    // launch of a "stop" (no wait) is as early.
                    let ok = match p.scenario() {
                        Scenario::SpeedUp | Scenario::Cruise => true,
                        Scenario::Stop => v0 == 0.0,
                        Scenario::SlowDown => false,
                    };
                    assert!(ok, "{d0} {v0} {jerk}: {p:?}");
                    let early =
                        ApproachProfile::plan(t0, d0, v0, t0 + smooth - 1e-6, 10.0, &limits);
                    assert_eq!(
                        early,
                        Err(ProfileError::TooEarly {
                            earliest_s: t0 + smooth
                        })
                    );
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 40 * 13 * 3);
    }

    #[test]
    fn edge_cases() {
        assert_eq!(earliest_time_to_arrival(0.0, 10.0, 17.88, 3.5), 0.0);
        assert_eq!(earliest_time_to_arrival(-5.0, 10.0, 17.88, 3.5), 0.0);
        assert!(earliest_time_to_arrival(f64::NAN, 10.0, 17.88, 3.5).is_nan());
        assert!(earliest_time_to_arrival(100.0, -1.0, 17.88, 3.5).is_nan());
        assert!(earliest_time_to_arrival(100.0, 10.0, 17.88, 0.0).is_nan());
        assert_eq!(earliest_time_to_arrival(100.0, 20.0, 17.88, 3.5), 5.0);
        assert_eq!(earliest_time_to_arrival_smooth(0.0, 10.0, &PAPER), 0.0);
        assert!(earliest_time_to_arrival_smooth(f64::INFINITY, 10.0, &PAPER).is_nan());
        // Above the limit, too close to slow down: the lower bound d0 / v0.
        assert_eq!(earliest_time_to_arrival_smooth(0.5, 25.0, &PAPER), 0.02);
    }
}

/// Below this speed (m/s) a car stands: it can stop wherever it is.
pub const STANDSTILL_MPS: f64 = 0.1;

/// Whether a car `d0_m` before the stop line at `v_mps` is committed to crossing: it
/// could not stop before the line braking at `d_max`, with a metre to spare. The RSU
/// no longer plans such a car and the car keeps its plan. A car that stands is never
/// committed, however close: it has stopped already. (With the metre alone, a car
/// that had stopped within a metre of the line, waiting to change lanes, counted as
/// committed, so nothing ever planned it again and it waited there for good.)
pub fn committed_to_line(d0_m: f64, v_mps: f64, d_max_mps2: f64) -> bool {
    d0_m > 0.0 && v_mps > STANDSTILL_MPS && d0_m <= stopping_distance_m(v_mps, d_max_mps2)
}

/// Distance (m) a car at `v_mps` needs to stop braking at `d_max`, with a metre to
/// spare.
pub fn stopping_distance_m(v_mps: f64, d_max_mps2: f64) -> f64 {
    v_mps * v_mps / (2.0 * d_max_mps2) + 1.0
}

/// Distance (m) a car at `v_mps` with acceleration `accel_mps2` covers until it
/// stands if it brakes as hard as it can from now: its deceleration ramps from where
/// it is to `d_max` at the jerk bound (the plant's bounds). Integrated in 50 ms steps
/// (exact for the ramp's piecewise-linear speed up to a step's rounding).
pub fn braking_distance_m(v_mps: f64, accel_mps2: f64, d_max_mps2: f64, jerk_mps3: f64) -> f64 {
    const DT_S: f64 = 0.05;
    let (mut v, mut a, mut d) = (v_mps.max(0.0), accel_mps2.min(d_max_mps2.abs()), 0.0);
    let mut t = 0.0;
    while v > 0.0 && t < 120.0 {
        a = (a - jerk_mps3 * DT_S).max(-d_max_mps2);
        let v_next = (v + a * DT_S).max(0.0);
        d += 0.5 * (v + v_next) * DT_S;
        v = v_next;
        t += DT_S;
    }
    d
}

#[cfg(test)]
mod commit_tests {
    use super::*;

    /// Already at full braking the distance is v^2 / 2d; a car still accelerating
    /// needs more, the more so the lower its jerk bound.
    #[test]
    fn braking_distance_counts_the_jerk_ramp() {
        let full = braking_distance_m(14.0, -3.5, 3.5, 2.0);
        assert!((full - 14.0 * 14.0 / 7.0).abs() < 0.5, "{full}");
        let ramp = braking_distance_m(14.0, 1.0, 3.5, 2.0);
        // Half a second still accelerating, then 1.75 s of the ramp to full braking.
        assert!(ramp > full + 14.0, "{ramp} vs {full}");
        assert!(braking_distance_m(14.0, 1.0, 3.5, 20.0) < ramp);
        assert_eq!(braking_distance_m(0.0, -1.0, 3.5, 2.0), 0.0);
    }

    #[test]
    fn committed_means_moving_and_unable_to_stop_before_the_line() {
        // 15 m/s braking at 3.5: 32.1 m to stop, plus the metre.
        assert!(committed_to_line(33.0, 15.0, 3.5));
        assert!(!committed_to_line(34.0, 15.0, 3.5));
        // Past the line: crossing is over, not ahead.
        assert!(!committed_to_line(-0.5, 15.0, 3.5));
        // Standing within the metre: free to be planned again.
        assert!(!committed_to_line(0.99, 0.0, 3.5));
        assert!(committed_to_line(0.99, 1.0, 3.5));
    }
}

/// Deceleration (m/s^2) with which a car catching up with a string brakes to the
/// string's speed. The vehicles' consensus controller bounds its approach by the
/// braking curve of this deceleration, and the RSU plans with the same value.
pub const STRING_APPROACH_DECEL_MPS2: f64 = 2.0;

/// Earliest time-to-arrival at the stop line `d0_m` ahead for a car that must cross
/// it at `v_end_mps` (the speed of the string it joins): accelerate at `a_max` towards
/// `v_lim`, cruise, brake at `b` to `v_end` exactly at the line (infinite jerk, like
/// Eq. 2-8). With `v_end >= v_lim` this is Eq. 2-8. A car that cannot slow down to
/// `v_end` in time crosses faster; the result is then the time of braking at `b` all
/// the way.
pub fn earliest_time_to_arrival_at_speed(
    d0_m: f64,
    v0_mps: f64,
    v_end_mps: f64,
    v_lim_mps: f64,
    a_max_mps2: f64,
    b_mps2: f64,
) -> f64 {
    if d0_m <= 0.0 {
        return 0.0;
    }
    let v_end = v_end_mps.clamp(0.0, v_lim_mps);
    let v0 = v0_mps.max(0.0);
    // Peak speed if the car accelerates then brakes with no cruise:
    // (vp^2 - v0^2) / 2a + (vp^2 - v_end^2) / 2b = d0.
    let vp2 = (2.0 * d0_m * a_max_mps2 * b_mps2 + b_mps2 * v0 * v0 + a_max_mps2 * v_end * v_end)
        / (a_max_mps2 + b_mps2);
    let vp = vp2.max(0.0).sqrt();
    if vp < v0.max(v_end) {
        // Too close to reach v_end from above or below: brake (or cruise) all the way.
        let v_avg = 0.5 * (v0 + (v0 * v0 - 2.0 * b_mps2 * d0_m).max(0.0).sqrt());
        return if v_avg > 0.0 {
            d0_m / v_avg
        } else {
            f64::INFINITY
        };
    }
    if vp <= v_lim_mps {
        return (vp - v0) / a_max_mps2 + (vp - v_end) / b_mps2;
    }
    let d_acc = (v_lim_mps * v_lim_mps - v0 * v0) / (2.0 * a_max_mps2);
    let d_dec = (v_lim_mps * v_lim_mps - v_end * v_end) / (2.0 * b_mps2);
    (v_lim_mps - v0) / a_max_mps2
        + (d0_m - d_acc - d_dec) / v_lim_mps
        + (v_lim_mps - v_end) / b_mps2
}

#[cfg(test)]
mod at_speed_tests {
    use super::*;

    #[test]
    fn at_the_limit_it_is_eq_8() {
        let t = earliest_time_to_arrival_at_speed(584.0, 13.22, 17.88, 17.88, 3.5, 1.5);
        let eq8 = earliest_time_to_arrival(584.0, 13.22, 17.88, 3.5);
        assert!((t - eq8).abs() < 1e-9, "{t} {eq8}");
    }

    #[test]
    fn joining_a_slow_string_takes_longer() {
        // Paper car 15 behind a string crossing at about 11 m/s.
        let t = earliest_time_to_arrival_at_speed(584.0, 13.22, 11.1, 17.88, 3.5, 1.5);
        let eq8 = earliest_time_to_arrival(584.0, 13.22, 17.88, 3.5);
        assert!(t > eq8 + 0.5 && t < eq8 + 1.5, "{t} vs {eq8}");
        // The braking leg: (17.88 - 11.1) / 1.5 s minus what cruising would take.
        let by_hand = (17.88 - 13.22) / 3.5
            + (584.0
                - (17.88f64.powi(2) - 13.22f64.powi(2)) / 7.0
                - (17.88f64.powi(2) - 11.1f64.powi(2)) / 3.0)
                / 17.88
            + (17.88 - 11.1) / 1.5;
        assert!((t - by_hand).abs() < 1e-9);
    }

    #[test]
    fn short_distances_do_not_reach_the_limit() {
        let t = earliest_time_to_arrival_at_speed(30.0, 10.0, 10.0, 17.88, 3.5, 1.5);
        let vp = ((2.0 * 30.0 * 3.5 * 1.5 + 1.5 * 100.0 + 3.5 * 100.0) / 5.0f64).sqrt();
        assert!((t - ((vp - 10.0) / 3.5 + (vp - 10.0) / 1.5)).abs() < 1e-9);
        assert!(t < 3.0);
    }
}

/// Margin over d_safe (m) and time gap (s) of the radar gap cap a cooperative car
/// keeps inside a string (`vehicle::gap::GapPolicy::coop`): it holds a bumper gap of
/// at least `d_safe + margin + time_gap * v`.
pub const STRING_GAP_MARGIN_M: f64 = 0.5;
pub const STRING_TIME_GAP_S: f64 = 0.2;

/// The shortest headway (front bumper to front bumper, s) a string can keep at
/// `v_mps` with cars `length_m` long: the planned `t_min_s` (Eq. 13) unless the
/// safety gap at that speed needs more. Below about 9 m/s a 1 s headway would leave
/// less than d_safe plus the margin between 5 m cars.
pub fn min_string_headway_s(v_mps: f64, length_m: f64, d_safe_m: f64, t_min_s: f64) -> f64 {
    let v = v_mps.max(0.5);
    t_min_s.max((length_m + string_gap_m(v, d_safe_m)) / v)
}

/// The bumper gap (m) a string car keeps at `v_mps` at the least: d_safe plus the
/// margin and time gap of the radar cap (`vehicle::gap::GapPolicy::coop`).
pub fn string_gap_m(v_mps: f64, d_safe_m: f64) -> f64 {
    d_safe_m + STRING_GAP_MARGIN_M + STRING_TIME_GAP_S * v_mps.max(0.0)
}

#[cfg(test)]
mod headway_tests {
    use super::*;

    #[test]
    fn one_second_holds_at_cruise_speed_but_not_when_slow() {
        assert_eq!(min_string_headway_s(11.0, 5.0, 2.0, 1.0), 1.0);
        let slow = min_string_headway_s(7.3, 5.0, 2.0, 1.0);
        assert!((slow - (5.0 + 2.5 + 0.2 * 7.3) / 7.3).abs() < 1e-12);
        assert!(slow > 1.2);
    }
}

/// How a slow string leaves the line (a queue discharge). A string whose crossing
/// speed is too low for the planned headway with a safe gap ([`is_slow_string`]) does
/// not cross at that speed: held for the whole string, a crawl of 1-2 m/s (a leader
/// that stopped at the line, or whose eco-approach to a green far ahead is that slow)
/// gave headways of 5-15 s, one or two cars per lane in a green. Instead its leader
/// departs past the line towards its cruise speed ([`departure_accel_mps2`]) and each
/// follower crosses as soon as the car ahead is a safe spacing past the line
/// ([`discharge_step`]), the way a queue leaves a green.
pub const QUEUE_DEPARTURE_ACCEL_MPS2: f64 = 2.0;
/// Gain (1/s) of the departure's approach to the cruise speed.
pub const QUEUE_DEPARTURE_GAIN: f64 = 0.5;
/// Jerk (m/s^3) with which a discharge is timed to build up its acceleration: the
/// default jerk bound the plant holds every car to. Each car is taken to cross with
/// none yet: a follower held by its gap until then (which the radar cap does from a
/// stand) does, and timed with the full acceleration at once, the queue of a
/// generated fleet crossed 0.8-1.9 s after its slots.
pub const QUEUE_DEPARTURE_JERK_MPS3: f64 = 2.0;
/// How much later (s) a follower crosses than the car ahead's departure alone
/// allows: it learns of that departure a BSM period (0.1 s) and acts on it an
/// actuator delay (0.05 s, the default fleet's) later. Measured on a standing queue
/// of a generated fleet: 0.15-0.3 s a car.
pub const QUEUE_REACTION_S: f64 = 0.15;

/// Below this crossing speed (m/s) a string leaves as a queue: held at one speed it
/// would need headways of 2.7 s and more ([`min_string_headway_s`]). (Between it and
/// the speed that keeps t_min, about 9.4 m/s, a string still crosses at one speed, at
/// its safe headway: a discharge timed there let the cars run up to 2 s off their
/// plan, where lane changers wait for their gap before the line.)
pub const QUEUE_SPEED_MPS: f64 = 3.0;

/// Whether a string crossing at `v_mps` leaves as a queue ([`QUEUE_SPEED_MPS`]).
pub fn is_slow_string(v_mps: f64) -> bool {
    v_mps < QUEUE_SPEED_MPS
}

/// Acceleration (m/s^2) of a car of a discharging string past the line at `v_mps`,
/// towards `v_cruise_mps`.
pub fn departure_accel_mps2(v_mps: f64, v_cruise_mps: f64) -> f64 {
    (QUEUE_DEPARTURE_GAIN * (v_cruise_mps - v_mps))
        .clamp(-QUEUE_DEPARTURE_ACCEL_MPS2, QUEUE_DEPARTURE_ACCEL_MPS2)
}

/// Front-to-front spacing (m) a string keeps at `v_mps`: the car and its
/// [`string_gap_m`], or the planned headway.
pub fn string_spacing_m(v_mps: f64, length_m: f64, d_safe_m: f64, t_min_s: f64) -> f64 {
    (length_m + string_gap_m(v_mps, d_safe_m)).max(v_mps.max(0.0) * t_min_s)
}

/// One car of a queue discharge: the car ahead crossed the line at `v_cross_mps`
/// and departs by [`departure_accel_mps2`] towards `v_cruise_mps` (building it up at
/// [`QUEUE_DEPARTURE_JERK_MPS3`] from none at the line); the next car
/// crosses once the car ahead is [`string_spacing_m`] (at its speed then) past the
/// line, following it with its acceleration fed forward (`vehicle::coop`), plus
/// [`QUEUE_REACTION_S`]. Returns that headway (s, never below `t_min_s`) and the
/// speed of the car ahead then, at which the next car crosses.
pub fn discharge_step(
    v_cross_mps: f64,
    v_cruise_mps: f64,
    length_m: f64,
    d_safe_m: f64,
    t_min_s: f64,
) -> (f64, f64) {
    const DT_S: f64 = 0.01;
    let v_cruise = v_cruise_mps.max(v_cross_mps);
    let (mut t, mut x, mut v, mut a) = (0.0, 0.0, v_cross_mps.max(0.0), 0.0f64);
    // Ten minutes of departure: a bound that never binds (the car ahead reaches its
    // spacing within seconds), kept so that no input can loop for ever.
    while t < 600.0 && x < string_spacing_m(v, length_m, d_safe_m, t_min_s) {
        // From no acceleration at the line, ramped at the jerk bound.
        let want = departure_accel_mps2(v, v_cruise);
        a = want.clamp(
            a - QUEUE_DEPARTURE_JERK_MPS3 * DT_S,
            a + QUEUE_DEPARTURE_JERK_MPS3 * DT_S,
        );
        x += v * DT_S + 0.5 * a * DT_S * DT_S;
        v += a * DT_S;
        t += DT_S;
    }
    ((t + QUEUE_REACTION_S).max(t_min_s), v)
}

#[cfg(test)]
mod discharge_tests {
    use super::*;

    #[test]
    fn a_queue_leaves_with_headways_that_shrink_to_the_minimum() {
        // From a standstill at the line the car ahead ramps to 2 m/s^2 in 1 s (1 m/s,
        // 1/3 m), then is 1/3 + u + u^2 m past the line u s later, at 1 + 2u m/s,
        // where the spacing is 7.5 + 0.2 (1 + 2u) m: u = 2.43, t = 3.43 s. Each car
        // after crosses faster, and the headway falls towards t_min.
        let (mut v, mut headways) = (0.0, Vec::new());
        for _ in 0..8 {
            let (h, v_next) = discharge_step(v, 17.88, 5.0, 2.0, 1.0);
            assert!(v_next > v, "the queue speeds up");
            headways.push(h);
            v = v_next;
        }
        assert!(
            (headways[0] - 3.43 - QUEUE_REACTION_S).abs() < 0.02,
            "{headways:?}"
        );
        assert!(
            headways.windows(2).all(|w| w[1] <= w[0] + 1e-9),
            "{headways:?}"
        );
        assert!(headways.iter().all(|&h| h >= 1.0));
        assert!(headways[7] < 1.1 + QUEUE_REACTION_S, "{headways:?}");
        // Far faster than a string held at its crawl: 5.2 s a car at 1.5 m/s.
        assert!(min_string_headway_s(1.5, 5.0, 2.0, 1.0) > 5.0);
    }

    #[test]
    fn the_car_ahead_is_a_safe_spacing_past_the_line_when_the_next_crosses() {
        for v0 in [0.0, 0.5, 1.0, 2.0, 2.9] {
            let (h, v) = discharge_step(v0, 15.0, 4.5, 2.0, 1.0);
            // Distance the car ahead covered under the departure law by the time the
            // next car could cross, before it reacts.
            let (mut x, mut u, mut t, mut a) = (0.0, v0, 0.0, 0.0f64);
            while t < h - QUEUE_REACTION_S - 1e-9 {
                let j = QUEUE_DEPARTURE_JERK_MPS3 * 0.001;
                a = departure_accel_mps2(u, 15.0).clamp(a - j, a + j);
                x += u * 0.001 + 0.5 * a * 1e-6;
                u += a * 0.001;
                t += 0.001;
            }
            assert!((u - v).abs() < 0.05, "{v0}: {u} vs {v}");
            let bumper_gap = x - 4.5;
            assert!(
                bumper_gap >= 2.0 + STRING_GAP_MARGIN_M + STRING_TIME_GAP_S * v - 0.05,
                "{v0}: gap {bumper_gap} at {v}"
            );
        }
    }

    #[test]
    fn the_departure_never_exceeds_its_bound_and_settles_at_cruise() {
        assert_eq!(departure_accel_mps2(0.0, 17.88), QUEUE_DEPARTURE_ACCEL_MPS2);
        assert_eq!(departure_accel_mps2(17.88, 17.88), 0.0);
        assert!(departure_accel_mps2(17.0, 17.88) < QUEUE_DEPARTURE_ACCEL_MPS2);
        assert!(is_slow_string(0.0) && is_slow_string(2.9) && !is_slow_string(3.0));
    }
}
