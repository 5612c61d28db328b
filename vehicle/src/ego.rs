//! Ego-EAD baseline (paper-notes point 8): each car plans alone from SPaT. Its target
//! arrival is the earliest green time not earlier than its own earliest arrival and at
//! least one headway (2 s) after the car ahead in its lane (whose planned arrival its
//! BSM carries); no lane changes, no clusters. It then follows a jerk- and
//! accel-bounded trigonometric-linear profile to the line (one of the paper's four
//! scenarios) and the mirrored ramp back after it. The radar gap cap keeps it off the
//! car ahead whatever the profile says.

use shared::arrival::earliest_time_to_arrival_smooth;
use shared::fleet::VehicleParams;
use shared::msg::{Command, Mode, ModeReason, Sensed};
use shared::profile::{ApproachProfile, Limits, ProfileError};
use shared::signal::GreenWindow;

use crate::SafetyContext;
use crate::gap::{GapPolicy, emergency_brake_needed, gap_cap};
use crate::inbox::Inbox;

/// Feedback gains of the profile tracker: speed error (1/s) and distance error
/// (1/s^2). Critically damped enough at the 60 ms loop delay (the delay margin of
/// s^2 + 1.0 s + 0.25 is well above 1 s).
const K_SPEED: f64 = 1.0;
const K_POS: f64 = 0.25;

/// A target that moved by less than this is not worth a new profile.
const REPLAN_S: f64 = 0.01;
/// A target that slipped later by less than this, in the same green, keeps the plan
/// (s): the car tracks its profile a little late. A profile starts from zero
/// acceleration, so replanning on every slip restarted the ramp each tick: a car at
/// 5 m/s whose earliest arrival was 13.9 s never sped up and crossed at 30 s
/// (issue 21).
const KEEP_LATE_S: f64 = 0.5;
/// Acceleration (m/s^2) a car that has heard nothing takes back to its speed after a
/// stop.
const RESUME_ACCEL_MPS2: f64 = 1.0;

/// Where the car is between two signals of an arterial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Leg {
    /// Planning its arrival at the line ahead (the only leg at a lone intersection).
    Approach,
    /// Just past a line: back up to its cruise speed before it plans the next one.
    /// (Planned at once from the crawl it crossed at, the earliest arrival slipped a
    /// little every tick, each slip a new profile that began its ramp afresh: the car
    /// crawled 250 m to the next line at 0.1 m/s^2 and missed two greens.)
    Departure,
}

/// A departure is over within this much (m/s) of the cruise speed...
const DEPARTED_MPS: f64 = 0.5;
/// ...or this close (m) to the next line: the approach needs room to plan in.
const APPROACH_FROM_M: f64 = 100.0;

#[derive(Debug, Clone, Copy)]
struct Plan {
    target_s: f64,
    profile: ApproachProfile,
    /// Front bumper position when the profile was planned (its s = 0).
    x0_front_m: f64,
}

#[derive(Debug, Clone)]
pub struct EgoController {
    params: VehicleParams,
    step_s: f64,
    headway_s: f64,
    plan: Option<Plan>,
    leg: Leg,
    /// Speed the car departs back to after the line.
    cruise: crate::CruiseSpeed,
    /// The tick of the last step: a plan is kept across a slip only if the car drove
    /// it without a break (Coop-EAD steps this controller only while it falls back, so
    /// a plan from an earlier episode is stale).
    last_k: Option<u64>,
    windows: Vec<GreenWindow>,
}

impl EgoController {
    pub fn new(params: VehicleParams, step_s: f64) -> Self {
        let headway_s = params.headway_ego_s;
        Self {
            params,
            step_s,
            headway_s,
            plan: None,
            leg: Leg::Approach,
            cruise: crate::CruiseSpeed::default(),
            last_k: None,
            windows: Vec::with_capacity(8),
        }
    }

    /// The car has passed a stop line and approaches the next (an arterial): the
    /// profile to the line passed is done with. Its cruise speed stays.
    pub fn new_approach(&mut self) {
        self.plan = None;
        self.leg = Leg::Departure;
    }

    /// The stop-line arrival the car currently plans, NaN if none.
    pub fn planned_arrival_s(&self) -> f64 {
        self.plan.map_or(f64::NAN, |p| p.target_s)
    }

    fn limits(&self, v_lim: f64) -> Limits {
        Limits {
            v_max_mps: v_lim,
            a_max_mps2: self.params.a_max_mps2,
            d_max_mps2: self.params.d_max_mps2,
            jerk_max_mps3: self.params.jerk_max_mps3,
        }
    }

    /// One control step at tick `s.k`: the command for the actuators.
    pub fn step(&mut self, s: &Sensed, inbox: &Inbox) -> Command {
        let mut cmd = Command {
            k: s.k,
            id: s.id,
            target_lane: s.lane,
            mode: Mode::Waiting as u8,
            reason: ModeReason::Nominal as u8,
            _pad: 0,
            accel_mps2: 0.0,
            planned_arrival_s: f64::NAN,
        };
        if s.finished == 1 {
            cmd.mode = Mode::Finished as u8;
            return cmd;
        }
        self.cruise.note_entry(s.speed_mps);
        let (Some(map), Some(_)) = (inbox.map, inbox.spat) else {
            // Nothing heard yet: hold the speed the car came with (back to it after
            // a stop), mind the gap; the safety envelope stops it at the line unless
            // its camera proves a green.
            let p = &self.params;
            let v_cruise = self.cruise.mps(inbox.map.map(|m| m.speed_limit_mps));
            let mut cap = gap_cap(s, p, GapPolicy::ego(self.headway_s)).unwrap_or(f64::INFINITY);
            if emergency_brake_needed(s, p, self.step_s) {
                cap = -p.d_max_mps2;
            }
            let hold = (K_SPEED * (v_cruise - s.speed_mps)).min(RESUME_ACCEL_MPS2);
            cmd.accel_mps2 = hold.min(cap).clamp(-p.d_max_mps2, p.a_max_mps2);
            return cmd;
        };
        // Ticks without MAP and SPaT hold the speed, off the plan: a break.
        let driven_on = self.last_k.is_some_and(|k| k + 1 == s.k);
        self.last_k = Some(s.k);
        let v_lim = map.speed_limit_mps;
        let limits = self.limits(v_lim);
        let d_m = map.stop_line_m - s.x_front_m;
        let now = s.t_s;

        let v_cruise = self.cruise.mps(Some(v_lim));
        if self.leg == Leg::Departure
            && (s.speed_mps >= v_cruise - DEPARTED_MPS || d_m < APPROACH_FROM_M)
        {
            self.leg = Leg::Approach;
        }
        if d_m > 0.0 && self.leg == Leg::Approach {
            self.replan_if_needed(s, inbox, (d_m, now, driven_on), &limits);
        }

        let p = &self.params;
        let mut a = 0.0;
        if let Some(plan) = &self.plan {
            let r = plan.profile.sample(now);
            let ahead = plan.profile.sample(now + p.actuator_delay_s);
            let travelled = s.x_front_m - plan.x0_front_m;
            a = ahead.a_mps2 + K_SPEED * (r.v_mps - s.speed_mps) + K_POS * (r.s_m - travelled);
            cmd.mode = if d_m > 0.0 {
                Mode::EcoApproach as u8
            } else {
                Mode::Departing as u8
            };
            cmd.planned_arrival_s = plan.target_s;
        } else if d_m <= 0.0 || self.leg == Leg::Departure {
            // Past the line with no profile (the car came through without one: it had
            // no green to plan for, and crossed as committed or on its camera), or
            // departing from one into the next block: clear the intersection back to
            // cruise speed. Holding its speed, a car that crossed at a crawl or stood
            // would never leave.
            a = shared::arrival::departure_accel_mps2(s.speed_mps, v_cruise);
            cmd.mode = Mode::Departing as u8;
        }
        // Cross only in the green the plan aims at (or its yellow, if already there).
        let window = self
            .plan
            .and_then(|plan| self.windows.iter().find(|w| w.contains(plan.target_s)));
        let earliest =
            shared::arrival::earliest_time_to_arrival_smooth(d_m.max(0.0), s.speed_mps, &limits);
        let green = crate::stop_line_guard(now, d_m, earliest, window, 0.0);
        let ctx = SafetyContext {
            gap: GapPolicy::ego(self.headway_s),
            step_s: self.step_s,
            v_lim_mps: v_lim,
            d_m,
            green,
        };
        cmd.accel_mps2 = crate::safe_accel(a, &mut cmd.mode, s, p, &ctx);
        cmd
    }

    /// `driven_on`: the car drove its plan on the tick before (see [`Self::keeps`]).
    fn replan_if_needed(
        &mut self,
        s: &Sensed,
        inbox: &Inbox,
        (d_m, now, driven_on): (f64, f64, bool),
        limits: &Limits,
    ) {
        let p = &self.params;
        let earliest = now + earliest_time_to_arrival_smooth(d_m, s.speed_mps, limits);
        let my_x = s.x_front_m - p.antenna_to_front_m;
        // The car ahead's arrival at our line; once it crossed and plans the next
        // signal, it has none here.
        let here = inbox.map.map(|m| m.intersection_id);
        let after_pred = inbox
            .predecessor(s.lane, my_x)
            .filter(|b| here.is_none_or(|id| id == b.arrival_intersection_id))
            .map(|b| b.planned_arrival_s)
            .filter(|t| t.is_finite())
            .map_or(f64::NEG_INFINITY, |t| t + self.headway_s);
        let candidate = earliest.max(after_pred);
        inbox.green_windows(&mut self.windows);
        let Some(target) = first_green_time(&self.windows, candidate) else {
            return;
        };
        if self
            .plan
            .is_some_and(|pl| self.keeps(pl.target_s, target, driven_on))
        {
            return;
        }
        let v_depart = self.cruise.mps(inbox.map.map(|m| m.speed_limit_mps));
        let mut try_target = target;
        for _ in 0..4 {
            match ApproachProfile::plan(now, d_m, s.speed_mps, try_target, v_depart, limits) {
                Ok(profile) => {
                    self.plan = Some(Plan {
                        target_s: try_target,
                        profile,
                        x0_front_m: s.x_front_m,
                    });
                    return;
                }
                Err(ProfileError::TooEarly { earliest_s }) => {
                    match first_green_time(&self.windows, earliest_s) {
                        Some(t) if t > try_target => try_target = t,
                        _ => return,
                    }
                }
                Err(_) => return,
            }
        }
    }
}

impl EgoController {
    /// Whether a plan for `planned_s` still stands when the target is `target_s`: it
    /// moved by less than [`REPLAN_S`], or, for a plan the car drove without a break
    /// (`driven_on`), slipped later by less than [`KEEP_LATE_S`] within the same green.
    fn keeps(&self, planned_s: f64, target_s: f64, driven_on: bool) -> bool {
        let moved = target_s - planned_s;
        if moved.abs() < REPLAN_S {
            return true;
        }
        if !driven_on {
            return false;
        }
        let same_green = self
            .windows
            .iter()
            .find(|w| w.contains(planned_s))
            .is_some_and(|w| w.contains(target_s));
        moved > 0.0 && moved < KEEP_LATE_S && same_green
    }
}

/// The earliest time >= `t` inside a green window (end inclusive), if the windows
/// known reach that far.
pub fn first_green_time(windows: &[GreenWindow], t: f64) -> Option<f64> {
    windows
        .iter()
        .find(|w| w.end_s + GreenWindow::EPS_S >= t)
        .map(|w| t.max(w.start_s))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn windows() -> Vec<GreenWindow> {
        vec![
            GreenWindow {
                index: 0,
                start_s: 27.0,
                end_s: 35.0,
                yellow_s: 2.0,
            },
            GreenWindow {
                index: 1,
                start_s: 64.0,
                end_s: 72.0,
                yellow_s: 2.0,
            },
        ]
    }

    /// A plan stands across a small later slip in its green if the car drove it
    /// without a break; not across a big slip, a move to another green, or a break
    /// (Coop-EAD's fallback picks this controller up after a while: its old plan is
    /// stale).
    #[test]
    fn a_plan_is_kept_across_a_small_slip_only_if_driven_on() {
        let mut c = EgoController::new(shared::fleet::Fleet::paper().defaults, 0.01);
        c.windows = windows();
        assert!(
            c.keeps(30.0, 30.005, false),
            "below REPLAN_S: nothing to do"
        );
        assert!(c.keeps(30.0, 30.3, true));
        assert!(!c.keeps(30.0, 30.3, false), "a break: plan afresh");
        assert!(!c.keeps(30.0, 30.6, true), "past KEEP_LATE_S");
        assert!(!c.keeps(34.8, 35.2, true), "out of its green");
        assert!(!c.keeps(30.0, 29.7, true), "earlier: worth a new profile");
    }

    #[test]
    fn headway_chain_fills_the_first_green_then_moves_on() {
        let w = windows();
        assert_eq!(first_green_time(&w, 17.0), Some(27.0));
        // Five cars 2 s apart: 27, 29, 31, 33, 35; the sixth goes to 64.
        let mut t = 27.0;
        for _ in 0..4 {
            t = first_green_time(&w, t + 2.0).unwrap();
        }
        assert_eq!(t, 35.0);
        assert_eq!(first_green_time(&w, t + 2.0), Some(64.0));
        assert_eq!(first_green_time(&w, 80.0), None);
    }
}
