//! The cluster leader's eco-approach and departure speed profile (Section III.D,
//! Eq. 23-30), as we derive it (paper-notes point 7: Eq. 27-29 are garbled as printed).
//!
//! # Shape
//!
//! Every speed change is one *half-sine acceleration ramp* from `v_a` to `v_b` over
//! `T_r` seconds (`dv = v_b - v_a`, `w = pi / T_r`, `tau` time into the ramp):
//!
//! ```text
//! a(tau) = dv * w/2 * sin(w tau)                          peak |a|    = |dv| pi   / (2 T_r)
//! j(tau) = dv * w^2/2 * cos(w tau)                        peak |jerk| = |dv| pi^2 / (2 T_r^2)
//! v(tau) = v_a + dv/2 * (1 - cos(w tau))
//! s(tau) = v_a tau + dv/2 * (tau - sin(w tau) / w)        s(T_r) = (v_a + v_b)/2 * T_r
//! ```
//!
//! Acceleration starts and ends at zero, so speed and acceleration are continuous
//! everywhere. Jerk is not: it jumps from 0 to its peak value at each end of a ramp.
//! That is accepted (it is what a half-sine ramp is); `jerk_max` bounds the jerk
//! everywhere, including those end points, and the jumps are finite.
//!
//! The ramp duration is the shortest one that keeps the peak acceleration within
//! `a_max` (speeding up) or `d_max` (slowing down) and the peak jerk within `jerk_max`
//! ([`ramp_duration_s`]). This is the paper's "n chosen as the maximum" of Eq. 28
//! (a larger angular frequency is a shorter ramp), and its `p` of Eq. 24 is exactly our
//! `pi / T_r`.
//!
//! A non-stop plan (scenarios 1-3) is: approach ramp `v0 -> v_h`, cruise at `v_h` until
//! the stop line, reached at exactly `t_arr`, then the mirrored departure ramp
//! `v_h -> v_depart` (paper: "the departure portion takes the mirror symmetry of the
//! approach portion"), then cruise at `v_depart` forever. The distance condition
//!
//! ```text
//! d0 = (v0 + v_h)/2 * T_r + v_h * (T - T_r),   T = t_arr - t0,   T_r = T_r(v_h - v0)
//! ```
//!
//! is `v_h = (d0 - v0 T_r / 2) / (T - T_r / 2)` with `T_r` depending on `v_h`. We solve
//! it by bisection on `v_h`: the arrival time of the family,
//! `t(v_h) = T_r + (d0 - (v0 + v_h) T_r / 2) / v_h`, is strictly decreasing in `v_h`
//! wherever the ramp fits before the line (`dt/dv_h` has the sign of
//! `ramp distance - d0`), so each reachable `T` has exactly one `v_h`. Speeding up to
//! `v_max` gives the earliest arrival: `t^e = d0 / v_lim + T_r (v_lim - v_c) / (2 v_lim)`,
//! which is Eq. 23 with `p = pi / T_r` (Eq. 24), as long as the ramp fits before the
//! line; when it does not, the earliest plan is the ramp that ends exactly at the line.
//!
//! A stop plan (scenario 4, "full stop") is used when the non-stop plan would have to
//! approach slower than [`MIN_APPROACH_SPEED_MPS`] (or no non-stop plan is that late):
//! cruise at `v0`, ramp down to standstill [`STOP_MARGIN_M`] before the line, dwell,
//! then launch with a ramp `0 -> v_depart` timed so that the front bumper crosses the
//! line at exactly `t_arr` (the launch ramp is the departure; it is still under way at
//! the line). The stopping ramp is made as gentle as the schedule allows: when there
//! is time it starts now and covers the whole distance at an average speed of `v0/2`,
//! which is the paper's scenario 4 (`v_h = v_c / 2`, `t = 2 d0 / v_c`); when there is
//! less time the car first cruises, then brakes with a shorter (never too short) ramp.
//! A car that cannot stop at the margin in time (only when it is very slow) brakes to
//! standstill at once and launches from there.
//!
//! Everything is closed form except a few one-dimensional bisections, and an
//! [`ApproachProfile`] is a small `Copy` value with no heap, so it can be planned and
//! sampled on the hot path.

use std::f64::consts::PI;

/// Where a stopping car stands still: this far before the stop line (front bumper).
pub const STOP_MARGIN_M: f64 = 1.0;

/// Below this approach speed a non-stop plan is replaced by a full stop (scenario 4):
/// the car would have to arrive so late that creeping is worse than stopping.
pub const MIN_APPROACH_SPEED_MPS: f64 = 1.0;

/// An approach speed this close to the current speed is scenario 3, cruise (Eq. 30).
/// The profile still carries the tiny ramp that makes the arrival exact.
pub const CRUISE_TOLERANCE_MPS: f64 = 1e-3;

/// Lowest approach speed a non-stop plan is ever solved for. The family's arrival time
/// goes to infinity as `v_h -> 0`; this keeps it finite.
const MIN_PLANNED_SPEED_MPS: f64 = 1e-3;

/// Arrival times this close to the earliest (latest) one are planned as that one.
const TIME_TOLERANCE_S: f64 = 1e-9;

/// More segments than any plan has: cruise, brake, dwell, launch, final cruise.
const MAX_SEGMENTS: usize = 5;

/// Bisection steps; every bisection here stops earlier, when the bracket stops shrinking.
const MAX_BISECTION_STEPS: usize = 200;

/// The kinematic limits a profile respects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Speed limit `v_lim` (no planned speed exceeds it).
    pub v_max_mps: f64,
    /// Maximum acceleration `a_max`.
    pub a_max_mps2: f64,
    /// Maximum deceleration `d_max`, as a positive magnitude.
    pub d_max_mps2: f64,
    /// Maximum jerk magnitude `jerk_max`.
    pub jerk_max_mps3: f64,
}

impl Limits {
    fn check(&self) -> Result<(), ProfileError> {
        let positive = |x: f64| x.is_finite() && x > 0.0;
        if !(positive(self.a_max_mps2) && positive(self.d_max_mps2)) {
            return Err(ProfileError::InvalidInput(
                "a_max and d_max must be finite and positive",
            ));
        }
        if !positive(self.jerk_max_mps3) {
            return Err(ProfileError::InvalidInput(
                "jerk_max must be finite and positive",
            ));
        }
        if !(self.v_max_mps.is_finite() && self.v_max_mps > MIN_PLANNED_SPEED_MPS) {
            return Err(ProfileError::InvalidInput(
                "v_max must be finite and above 1 mm/s",
            ));
        }
        Ok(())
    }
}

/// The paper's four scenarios (Fig. 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scenario {
    /// Scenario 1: slow down without a full stop.
    SlowDown,
    /// Scenario 2: speed up (staying under the speed limit).
    SpeedUp,
    /// Scenario 3: cruise at the current speed (Eq. 30).
    Cruise,
    /// Scenario 4: full stop before the line, then launch.
    Stop,
}

/// The state the profile prescribes at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileSample {
    /// Distance travelled since the planning time `t0` (the line is at `d0`).
    pub s_m: f64,
    pub v_mps: f64,
    pub a_mps2: f64,
    pub jerk_mps3: f64,
}

/// Why no profile was planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProfileError {
    /// The car cannot reach the line that soon within `v_max`, `a_max` and `jerk_max`.
    #[error(
        "arrival requested before the earliest feasible arrival at {earliest_s:.3} s; plan for that time or later"
    )]
    TooEarly {
        /// Earliest feasible absolute arrival time; planning for it succeeds.
        earliest_s: f64,
    },
    /// The car can neither approach slowly enough nor stop before the line, so it
    /// cannot arrive that late (it is too close and too fast to stop within `d_max` and
    /// `jerk_max`; or, in a narrow window near the line, too late for a non-stop plan
    /// and too early for a stop).
    #[error(
        "arrival requested after the latest feasible arrival at {latest_s:.3} s, and no stop fits before the line"
    )]
    TooLate {
        /// Latest feasible non-stop absolute arrival time; planning for it succeeds.
        latest_s: f64,
    },
    /// An input is not finite, out of range, or the situation is outside the model.
    #[error("invalid profile input: {0}")]
    InvalidInput(&'static str),
}

/// One piece of a profile: a half-sine ramp by `dv_mps` over `duration_s`, or a
/// constant speed when `dv_mps == 0`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Segment {
    t_start_s: f64,
    duration_s: f64,
    s_start_m: f64,
    v_start_mps: f64,
    dv_mps: f64,
}

impl Segment {
    fn sample(&self, t_s: f64) -> ProfileSample {
        let tau = (t_s - self.t_start_s).max(0.0);
        if self.dv_mps == 0.0 {
            return ProfileSample {
                s_m: self.s_start_m + self.v_start_mps * tau,
                v_mps: self.v_start_mps,
                a_mps2: 0.0,
                jerk_mps3: 0.0,
            };
        }
        let tau = tau.min(self.duration_s);
        let w = PI / self.duration_s;
        let (sin, cos) = (w * tau).sin_cos();
        let half_dv = 0.5 * self.dv_mps;
        ProfileSample {
            s_m: self.s_start_m + self.v_start_mps * tau + half_dv * (tau - sin / w),
            v_mps: self.v_start_mps + half_dv * (1.0 - cos),
            a_mps2: half_dv * w * sin,
            jerk_mps3: half_dv * w * w * cos,
        }
    }
}

/// Appends segments end to end, carrying time, distance and speed.
struct Builder {
    segments: [Segment; MAX_SEGMENTS],
    len: usize,
    t_s: f64,
    s_m: f64,
    v_mps: f64,
}

impl Builder {
    fn new(t0_s: f64, v0_mps: f64) -> Self {
        Self {
            segments: [Segment::default(); MAX_SEGMENTS],
            len: 0,
            t_s: t0_s,
            s_m: 0.0,
            v_mps: v0_mps,
        }
    }

    /// A ramp by `dv_mps` (or a cruise when 0) lasting `duration_s`; empty ones are
    /// skipped (a ramp is empty only when its `dv` is zero or below rounding).
    fn push(&mut self, duration_s: f64, dv_mps: f64) {
        if duration_s <= 0.0 {
            self.v_mps += dv_mps;
            return;
        }
        self.segments[self.len] = Segment {
            t_start_s: self.t_s,
            duration_s,
            s_start_m: self.s_m,
            v_start_mps: self.v_mps,
            dv_mps,
        };
        self.len += 1;
        self.t_s += duration_s;
        self.s_m += (self.v_mps + 0.5 * dv_mps) * duration_s;
        self.v_mps += dv_mps;
    }

    /// Ends with a cruise at the current speed, forever.
    fn finish(mut self) -> ([Segment; MAX_SEGMENTS], usize) {
        self.push(f64::INFINITY, 0.0);
        (self.segments, self.len)
    }
}

/// Shortest half-sine ramp that changes the speed by `dv_mps` within the limits:
/// peak `|dv| pi / (2 T_r)` within `a_max` (dv > 0) or `d_max` (dv < 0), and peak
/// `|dv| pi^2 / (2 T_r^2)` within `jerk_max`. In the paper's terms `pi / T_r` is `p` of
/// Eq. 24 (and `q` of Eq. 26 when slowing down); it is the largest `n` of Eq. 28.
pub fn ramp_duration_s(dv_mps: f64, limits: &Limits) -> f64 {
    let dv = dv_mps.abs();
    if dv == 0.0 {
        return 0.0;
    }
    let accel = if dv_mps > 0.0 {
        limits.a_max_mps2
    } else {
        limits.d_max_mps2
    };
    let by_accel = PI * dv / (2.0 * accel);
    let by_jerk = PI * (dv / (2.0 * limits.jerk_max_mps3)).sqrt();
    by_accel.max(by_jerk)
}

/// Distance covered by the shortest ramp from `v_from` to `v_to`.
fn ramp_distance_m(v_from: f64, v_to: f64, limits: &Limits) -> f64 {
    0.5 * (v_from + v_to) * ramp_duration_s(v_to - v_from, limits)
}

/// Time to the line of the non-stop plan with approach speed `v_h` (ramp, then
/// cruise); valid where the ramp fits before the line.
fn nonstop_time_s(d0_m: f64, v0_mps: f64, v_h_mps: f64, limits: &Limits) -> f64 {
    let t_r = ramp_duration_s(v_h_mps - v0_mps, limits);
    t_r + (d0_m - 0.5 * (v0_mps + v_h_mps) * t_r) / v_h_mps
}

/// Largest `x` in `[lo, hi]` with `fits(x)`, given `fits(lo)` and not `fits(hi)` and a
/// single change in between.
fn last_fitting(mut lo: f64, mut hi: f64, fits: impl Fn(f64) -> bool) -> f64 {
    for _ in 0..MAX_BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if fits(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// The non-stop plans (scenarios 1-3) that exist from this state: every approach
/// speed in `[v_lo, v_hi]` has its ramp fit before the line, and its arrival time
/// decreases from `t_latest_s` (at `v_lo`) to `t_earliest_s` (at `v_hi`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NonStopFamily {
    pub(crate) v_lo_mps: f64,
    pub(crate) v_hi_mps: f64,
    pub(crate) t_earliest_s: f64,
    pub(crate) t_latest_s: f64,
}

/// `None` when there is no non-stop plan at all: the car is above `v_max` and too close
/// to the line to slow down to it. Expects checked limits and `d0_m > 0`, `v0_mps >= 0`.
pub(crate) fn nonstop_family(d0_m: f64, v0_mps: f64, limits: &Limits) -> Option<NonStopFamily> {
    let v_max = limits.v_max_mps;
    let fits = |v: f64| ramp_distance_m(v0_mps, v, limits) <= d0_m;
    // Fastest approach: v_max, or, if the ramp to it does not fit, the speed whose ramp
    // ends exactly at the line (ramp distance grows with v_h above v0).
    let v_hi = if fits(v_max) {
        v_max
    } else if v0_mps < v_max {
        last_fitting(v0_mps, v_max, fits)
    } else {
        return None;
    };
    let v_lo = slowest_fitting(d0_m, v0_mps, v_hi, limits);
    Some(NonStopFamily {
        v_lo_mps: v_lo,
        v_hi_mps: v_hi,
        t_earliest_s: nonstop_time_s(d0_m, v0_mps, v_hi, limits),
        t_latest_s: nonstop_time_s(d0_m, v0_mps, v_lo, limits),
    })
}

/// Lowest approach speed such that the ramp down to it, and to every speed between it
/// and `min(v0, v_hi)`, fits before the line.
///
/// With `x = v0 - v_h`, the ramp distance is `(2 v0 - x)/2 * max(c x, k sqrt(x))`:
/// increasing on the acceleration-bound part (`x >= x*`), and on the jerk-bound part
/// (`x <= x*`) increasing up to `x = 2 v0 / 3`, decreasing after. So it is monotone
/// between the break points `2 v0 / 3` and `x*`, and on each such piece it fits
/// everywhere if it fits at both ends.
fn slowest_fitting(d0_m: f64, v0_mps: f64, v_hi_mps: f64, limits: &Limits) -> f64 {
    let start = v0_mps.min(v_hi_mps);
    if start <= MIN_PLANNED_SPEED_MPS {
        return MIN_PLANNED_SPEED_MPS.min(v_hi_mps);
    }
    let x_a = v0_mps - start;
    let x_b = v0_mps - MIN_PLANNED_SPEED_MPS;
    let c = PI / (2.0 * limits.d_max_mps2);
    let k = PI / (2.0 * limits.jerk_max_mps3).sqrt();
    let x_star = (k / c) * (k / c);
    let mut breaks = [2.0 * v0_mps / 3.0, x_star, x_b];
    breaks.sort_by(f64::total_cmp);
    let fits = |x: f64| ramp_distance_m(v0_mps, v0_mps - x, limits) <= d0_m;
    let mut a = x_a;
    for b in breaks {
        let b = b.min(x_b);
        if b <= a {
            continue;
        }
        if !fits(b) {
            return v0_mps - last_fitting(a, b, fits);
        }
        a = b;
    }
    v0_mps - x_b
}

/// Approach speed of the non-stop plan arriving after `t_rel_s` (bisection on the
/// decreasing arrival time of the family).
fn solve_approach_speed(
    d0_m: f64,
    v0_mps: f64,
    t_rel_s: f64,
    family: &NonStopFamily,
    limits: &Limits,
) -> f64 {
    if t_rel_s <= family.t_earliest_s {
        return family.v_hi_mps;
    }
    if t_rel_s >= family.t_latest_s {
        return family.v_lo_mps;
    }
    let (mut lo, mut hi) = (family.v_lo_mps, family.v_hi_mps);
    for _ in 0..MAX_BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if nonstop_time_s(d0_m, v0_mps, mid, limits) > t_rel_s {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Time for a launch from standstill (ramp `0 -> v_launch`, then cruise) to cover
/// `distance_m`.
fn launch_time_s(distance_m: f64, v_launch_mps: f64, limits: &Limits) -> f64 {
    if distance_m <= 0.0 {
        return 0.0;
    }
    let t_r = ramp_duration_s(v_launch_mps, limits);
    let ramp_m = 0.5 * v_launch_mps * t_r;
    if distance_m >= ramp_m {
        return t_r + (distance_m - ramp_m) / v_launch_mps;
    }
    let w = PI / t_r;
    let s = |tau: f64| 0.5 * v_launch_mps * (tau - (w * tau).sin() / w);
    let (mut lo, mut hi) = (0.0_f64, t_r);
    for _ in 0..MAX_BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if s(mid) < distance_m {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// A planned eco-approach and departure: where the car is, at what speed, from its
/// planning time `t0` on, through the stop line at exactly `t_arr`, and forever after.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproachProfile {
    t0_s: f64,
    d0_m: f64,
    t_arr_s: f64,
    v_h_mps: f64,
    v_depart_mps: f64,
    scenario: Scenario,
    segments: [Segment; MAX_SEGMENTS],
    len: usize,
}

impl ApproachProfile {
    /// Plans at absolute time `t0_s`, with the stop line `d0_m` ahead and current speed
    /// `v0_mps`, to reach the line at exactly `t_arr_s` (absolute), then depart back to
    /// `v_depart_mps` (clamped to `v_max`; it must be positive, a stopped car must be
    /// able to leave).
    ///
    /// Scenario choice (Fig. 6), in order: `TooEarly` if `t_arr` is before the earliest
    /// non-stop arrival (Eq. 23, our form); a non-stop plan if its approach speed is at
    /// least [`MIN_APPROACH_SPEED_MPS`] (cruise, Eq. 30, when it is within
    /// [`CRUISE_TOLERANCE_MPS`] of `v0`; else speed up or slow down, Eq. 27 as we
    /// derive it); else a full stop if one fits; else the slow non-stop plan if `t_arr`
    /// is still within the non-stop range (up to our Eq. 25: the latest arrival of an
    /// approach, as slow as 1 mm/s, whose ramp fits before the line); else `TooLate`.
    ///
    /// A current speed above `v_max` (tracking error) is allowed: the approach ramps
    /// down to at most `v_max`, unless the line is too close for that (`InvalidInput`).
    pub fn plan(
        t0_s: f64,
        d0_m: f64,
        v0_mps: f64,
        t_arr_s: f64,
        v_depart_mps: f64,
        limits: &Limits,
    ) -> Result<Self, ProfileError> {
        limits.check()?;
        if !(t0_s.is_finite() && t_arr_s.is_finite()) {
            return Err(ProfileError::InvalidInput("times must be finite"));
        }
        if !(d0_m.is_finite() && d0_m > 0.0) {
            return Err(ProfileError::InvalidInput(
                "distance to the stop line must be finite and positive",
            ));
        }
        if !(v0_mps.is_finite() && v0_mps >= 0.0) {
            return Err(ProfileError::InvalidInput(
                "current speed must be finite and not negative",
            ));
        }
        if !(v_depart_mps.is_finite() && v_depart_mps > 0.0) {
            return Err(ProfileError::InvalidInput(
                "departure speed must be finite and positive",
            ));
        }
        let v_depart = v_depart_mps.min(limits.v_max_mps);
        let family = nonstop_family(d0_m, v0_mps, limits).ok_or(ProfileError::InvalidInput(
            "current speed above v_max and too close to the stop line to slow down to it",
        ))?;
        let t_rel = t_arr_s - t0_s;
        if t_rel < family.t_earliest_s - TIME_TOLERANCE_S {
            return Err(ProfileError::TooEarly {
                earliest_s: t0_s + family.t_earliest_s,
            });
        }
        let nonstop = (t_rel <= family.t_latest_s + TIME_TOLERANCE_S)
            .then(|| solve_approach_speed(d0_m, v0_mps, t_rel, &family, limits));
        let base = Self {
            t0_s,
            d0_m,
            t_arr_s,
            v_h_mps: 0.0,
            v_depart_mps: v_depart,
            scenario: Scenario::Stop,
            segments: [Segment::default(); MAX_SEGMENTS],
            len: 0,
        };
        if nonstop.is_none_or(|v_h| v_h < MIN_APPROACH_SPEED_MPS)
            && let Some((segments, len)) = plan_stop(t0_s, d0_m, v0_mps, t_rel, v_depart, limits)
        {
            return Ok(Self {
                segments,
                len,
                ..base
            });
        }
        let Some(v_h) = nonstop else {
            return Err(ProfileError::TooLate {
                latest_s: t0_s + family.t_latest_s,
            });
        };
        // Eq. 27 as derived: approach ramp, cruise to the line, mirrored departure ramp.
        // v_h comes from the bisection, so the ramp is exactly within the limits and the
        // line is reached within rounding of t_arr (a few 1e-13 m).
        let t_r = ramp_duration_s(v_h - v0_mps, limits);
        let mut b = Builder::new(t0_s, v0_mps);
        b.push(t_r, v_h - v0_mps);
        b.push(t_rel - t_r, 0.0);
        b.push(ramp_duration_s(v_depart - v_h, limits), v_depart - v_h);
        let (segments, len) = b.finish();
        let scenario = if (v_h - v0_mps).abs() < CRUISE_TOLERANCE_MPS {
            Scenario::Cruise
        } else if v_h > v0_mps {
            Scenario::SpeedUp
        } else {
            Scenario::SlowDown
        };
        Ok(Self {
            v_h_mps: v_h,
            scenario,
            segments,
            len,
            ..base
        })
    }

    /// The prescribed state at absolute time `t_s`. Before `t0` it is the state at `t0`;
    /// after the departure ramp it is a cruise at the departure speed, forever.
    pub fn sample(&self, t_s: f64) -> ProfileSample {
        let t = t_s.max(self.t0_s);
        let segments = &self.segments[..self.len];
        let i = segments
            .iter()
            .rposition(|seg| seg.t_start_s <= t)
            .unwrap_or(0);
        segments[i].sample(t)
    }

    /// Absolute time at which the front bumper reaches the stop line.
    pub fn arrival_s(&self) -> f64 {
        self.t_arr_s
    }

    pub fn scenario(&self) -> Scenario {
        self.scenario
    }

    /// The approach speed `v_h` held up to the line; 0 for a full stop.
    pub fn approach_speed_mps(&self) -> f64 {
        self.v_h_mps
    }

    /// Absolute planning time `t0`, where `s = 0`.
    pub fn start_s(&self) -> f64 {
        self.t0_s
    }

    /// Distance from the planning position to the stop line, `d0`.
    pub fn stop_line_m(&self) -> f64 {
        self.d0_m
    }

    /// Speed held after the departure ramp (the requested one, clamped to `v_max`).
    pub fn departure_speed_mps(&self) -> f64 {
        self.v_depart_mps
    }
}

/// Scenario 4: cruise, brake to standstill, dwell, launch through the line at `t_rel`.
/// `None` if no stop fits. Expects validated inputs.
fn plan_stop(
    t0_s: f64,
    d0_m: f64,
    v0_mps: f64,
    t_rel_s: f64,
    v_depart_mps: f64,
    limits: &Limits,
) -> Option<([Segment; MAX_SEGMENTS], usize)> {
    let t_brake_min = ramp_duration_s(-v0_mps, limits);
    let d_stop = d0_m - STOP_MARGIN_M;
    let launch = ramp_duration_s(v_depart_mps, limits);
    // Preferred: stand still STOP_MARGIN_M before the line, braking as gently as the
    // schedule allows (from now over the whole distance, the paper's v_h = v_c / 2,
    // if there is time; else after a cruise).
    if v0_mps > 0.0 && d_stop > 0.0 && 0.5 * v0_mps * t_brake_min <= d_stop {
        let t_launch_to_line = launch_time_s(STOP_MARGIN_M, v_depart_mps, limits);
        let t_brake =
            (2.0 * d_stop / v0_mps).min(2.0 * (t_rel_s - t_launch_to_line - d_stop / v0_mps));
        if t_brake >= t_brake_min * (1.0 - 1e-12) {
            let t_brake = t_brake.max(t_brake_min);
            let t_cruise = (d_stop / v0_mps - 0.5 * t_brake).max(0.0);
            let t_dwell = (t_rel_s - t_launch_to_line - t_cruise - t_brake).max(0.0);
            let mut b = Builder::new(t0_s, v0_mps);
            b.push(t_cruise, 0.0);
            b.push(t_brake, -v0_mps);
            b.push(t_dwell, 0.0);
            b.push(launch, v_depart_mps);
            return Some(b.finish());
        }
    }
    // Otherwise (a very slow car): brake to standstill now with the shortest ramp, wait,
    // and launch from there.
    let s_stop = 0.5 * v0_mps * t_brake_min;
    if v0_mps > 0.0 && s_stop > d_stop {
        return None;
    }
    let t_launch_to_line = launch_time_s(d0_m - s_stop, v_depart_mps, limits);
    let t_dwell = t_rel_s - t_brake_min - t_launch_to_line;
    if t_dwell < -TIME_TOLERANCE_S {
        return None;
    }
    let mut b = Builder::new(t0_s, v0_mps);
    b.push(t_brake_min, -v0_mps);
    b.push(t_dwell, 0.0);
    b.push(launch, v_depart_mps);
    Some(b.finish())
}

#[cfg(test)]
mod tests;
