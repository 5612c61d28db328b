//! Coop-EAD on board (paper Sec. III.C-D): with its entry of the RSU's cluster plan,
//! a car first changes to its planned lane (constant longitudinal speed, only into a
//! safe gap), then
//!
//! - as **cluster leader** runs the eco-approach profile to its planned arrival for
//!   the whole cluster, holds its approach speed past the line until the cluster's
//!   last planned arrival, then returns to its cruise speed;
//! - as **string leader** follows the cluster leader by Eq. 22 with the time offset
//!   of their planned arrivals (side by side when both are first in their lanes);
//! - as **follower** follows its predecessor in the lane by Eq. 22 (Fig. 4).
//!
//! A cluster the RSU plans as a queue discharge (`PlanEntry::discharge`, a string
//! slower than `shared::arrival::QUEUE_SPEED_MPS`) differs in two ways: its leader
//! departs past the line towards its cruise speed (`departure_accel_mps2`) rather
//! than hold a crawl for the whole cluster, and a follower keeps the string spacing
//! behind the car ahead, with that car's reported acceleration fed forward, rather
//! than its planned arrival gap (which the RSU timed from that spacing); a string
//! leader feeds the cluster leader's acceleration forward too.
//!
//! tau(t) is the age of the reference car's latest BSM plus the actuator delay. The
//! desired gap uses the *time gap* t_g derived from the planned headway t_h and the
//! reference speed, t_g = t_h - (l_f + l_r) / v (paper-notes 6), so that the headway
//! at the stop line is the planned one. Without a plan (none heard yet) the car drives
//! as Ego-EAD. The radar gap cap bounds every command.
//!
//! ## Gains and their stability
//!
//! Eq. 22 with gains `a_ij = K` and `gamma` gives error dynamics
//! `e'' = -K gamma e'(t - tau) - K e(t - tau)`, characteristic equation
//! `s^2 + (K gamma s + K) e^{-s tau} = 0`. With K = 0.4 1/s^2 and gamma = 2.5 s the
//! loop crosses unit gain at about 1.1 rad/s with a phase margin of about 66 degrees,
//! a delay margin of about 1 s, six times the largest tau the default channel
//! produces (100 ms BSM period + 10 ms latency + 50 ms actuator delay).
//! `tests::consensus_gains_have_a_delay_margin` computes this margin from the
//! characteristic equation, and `tests::two_car_string_converges_for_every_delay`
//! sweeps tau in a delayed simulation.

use shared::arrival::QUEUE_SPEED_MPS;
use shared::fleet::VehicleParams;
use shared::msg::{Bsm, Command, Mode, ModeReason, PlanEntry, Role, Sensed};
use shared::profile::{ApproachProfile, Limits};

use crate::SafetyContext;
use crate::ego::EgoController;
use crate::gap::{GapPolicy, emergency_brake_needed, gap_cap};
use crate::inbox::Inbox;

/// a_ij of Eq. 22 (1/s^2).
pub const K_CONSENSUS: f64 = 0.4;
/// gamma of Eq. 22 (s).
pub const GAMMA: f64 = 2.5;

/// Deceleration (m/s^2) of the braking curve that bounds the spacing term of Eq. 22
/// (the RSU plans string joins with the same value).
pub const APPROACH_DECEL_MPS2: f64 = shared::arrival::STRING_APPROACH_DECEL_MPS2;

/// Profile tracking of the cluster leader (as in Ego-EAD).
const K_SPEED: f64 = 1.0;
const K_POS: f64 = 0.25;
/// The leader's return to its cruise speed after the cluster has passed (1/s), and
/// the acceleration it allows itself for it.
const K_RETURN: f64 = 0.5;
/// A cluster leader past the line this long before its planned arrival did not cross
/// by its plan (s).
const EARLY_CROSSING_S: f64 = 1.0;
const RETURN_ACCEL_MPS2: f64 = 1.0;
/// A reference car's BSM up to this old (s) is followed as it is, by Eq. 22 with
/// tau(t) its age: three BSM periods.
const REFERENCE_TIMEOUT_S: f64 = 0.35;
/// An older one is extrapolated (at its reported acceleration) up to this age (s),
/// then the car falls back to sensor-based ACC until it hears the reference again.
pub const EXTRAPOLATION_LIMIT_S: f64 = 1.0;
/// A cluster leader that has heard no SPaT for this long (s, 20 SPaT periods) stops
/// at the line.
pub const SPAT_TIMEOUT_S: f64 = 2.0;
/// A plan not heard again for this long (s, ten re-broadcasts) has expired.
pub const PLAN_LIFETIME_S: f64 = 10.0;
/// A Coop-EAD car reaches the line at the earliest this long after its green starts
/// when the stop-line guard binds: followers of a late or noisy reference.
const GUARD_LATE_S: f64 = 0.05;
/// A stale BSM's car is assumed anywhere from this far behind where it was last
/// heard to this far ahead plus what it could have driven since (m).
const STALE_EXCLUSION_M: f64 = 50.0;
/// Extra margin (m) over d_safe a lane change demands throughout the manoeuvre.
const LANE_CHANGE_MARGIN_M: f64 = 1.0;
/// What a follower leaves beyond the blind-spot sensor's reach behind a predecessor
/// still to change into its lane (m).
const LANE_CHANGE_ROOM_M: f64 = 0.5;

#[derive(Debug, Clone, Copy)]
struct LeaderPlan {
    target_s: f64,
    profile: ApproachProfile,
    x0_front_m: f64,
}

#[derive(Debug, Clone)]
pub struct CoopController {
    params: VehicleParams,
    step_s: f64,
    lane_change_s: f64,
    ego: EgoController,
    leader: Option<LeaderPlan>,
    v_cruise_mps: Option<f64>,
    /// (plan id, tick sent) of a plan entry that expired.
    expired_plan: Option<(u32, u64)>,
}

impl CoopController {
    pub fn new(params: VehicleParams, step_s: f64, lane_change_s: f64) -> Self {
        Self {
            ego: EgoController::new(params.clone(), step_s),
            params,
            step_s,
            lane_change_s,
            leader: None,
            v_cruise_mps: None,
            expired_plan: None,
        }
    }

    /// The arrival the car plans now (its plan entry's, or Ego's without a plan).
    pub fn planned_arrival_s(&self, inbox: &Inbox) -> f64 {
        inbox
            .plan
            .map_or_else(|| self.ego.planned_arrival_s(), |e| e.planned_arrival_s)
    }

    /// The plan puts the car in another lane: change at constant speed into a safe
    /// gap, or wait for one behind the planned predecessor.
    fn lane_change(
        &mut self,
        s: &Sensed,
        plan: &PlanEntry,
        inbox: &Inbox,
        d_m: f64,
        v_lim: f64,
        mut cmd: Command,
    ) -> Command {
        cmd.mode = Mode::LaneChange as u8;
        let starts = s.changing_lane == 0
            && self.lane_change_leaves_room_to_stop(s, d_m)
            && self.lane_change_is_safe(s, plan.lane, inbox);
        if starts {
            cmd.target_lane = plan.lane;
        }
        if s.changing_lane == 0 && !starts {
            // Waiting for a gap: line up behind the planned predecessor in the
            // target lane (Eq. 22, as it will follow it there), so that the gap
            // its slot needs opens beside us; the safety layers mind our lane.
            let a = match inbox.bsm_of(plan.predecessor_id) {
                Some(b) if self.age_s(s, b) <= EXTRAPOLATION_LIMIT_S => {
                    let now = extrapolated(b, self.age_s(s, b), s.k);
                    self.consensus_accel(s, plan, &now)
                }
                _ => 0.0,
            };
            let ctx = SafetyContext {
                gap: GapPolicy::coop(),
                step_s: self.step_s,
                v_lim_mps: v_lim,
                d_m,
                green: self.plan_guard(s, plan, d_m, inbox),
            };
            let mut mode = cmd.mode;
            cmd.accel_mps2 = crate::safe_accel(a, &mut mode, s, &self.params, &ctx);
            return cmd;
        }
        let p = &self.params;
        let mut cap = gap_cap(s, p, GapPolicy::coop()).unwrap_or(f64::INFINITY);
        if emergency_brake_needed(s, p, self.step_s) {
            cap = -p.d_max_mps2;
        }
        cmd.accel_mps2 = cap.min(0.0).clamp(-p.d_max_mps2, p.a_max_mps2);
        cmd
    }

    pub fn step(&mut self, s: &Sensed, inbox: &Inbox) -> Command {
        let v_cruise = *self.v_cruise_mps.get_or_insert(s.speed_mps);
        let (Some(plan), Some(map), Some(spat)) = (inbox.plan, inbox.map, inbox.spat) else {
            return self.fallback(s, inbox, None, ModeReason::NoPlan);
        };
        let mut cmd = Command {
            k: s.k,
            id: s.id,
            target_lane: s.lane,
            mode: Mode::Consensus as u8,
            reason: ModeReason::Nominal as u8,
            _pad: 0,
            accel_mps2: 0.0,
            planned_arrival_s: plan.planned_arrival_s,
        };
        if s.finished == 1 {
            cmd.mode = Mode::Finished as u8;
            return cmd;
        }
        let v_lim = map.speed_limit_mps;
        let d_m = map.stop_line_m - s.x_front_m;
        let committed =
            shared::arrival::committed_to_line(d_m, s.speed_mps, self.params.d_max_mps2);

        // A plan not heard again for its lifetime is void (the RSU went quiet, or
        // replanned without us): drive as Ego-EAD. Not once the car is committed to
        // the line: the RSU stops planning a car that can no longer stop.
        let stale = self.age_k_s(s, plan.k) > PLAN_LIFETIME_S;
        let expired_before = self.expired_plan == Some((plan.plan_id, plan.k));
        if d_m > 0.0 && stale && (!committed || expired_before) {
            // Once expired, a plan stays void (until a newer one is heard), also when
            // the car comes close to the line on Ego-EAD.
            self.expired_plan = Some((plan.plan_id, plan.k));
            self.leader = None;
            return self.fallback(s, inbox, None, ModeReason::PlanExpired);
        }

        // Lane change first (Sec. III.C): at constant speed, into a safe gap only.
        if plan.lane != s.lane || s.changing_lane == 1 {
            return self.lane_change(s, &plan, inbox, d_m, v_lim, cmd);
        }

        let mut green = self.plan_guard(s, &plan, d_m, inbox);
        let a = match Role::from_u8(plan.role) {
            Some(Role::ClusterLeader)
                if d_m > 0.0 && !committed && self.age_k_s(s, spat.k) > SPAT_TIMEOUT_S =>
            {
                // Without SPaT the leader cannot know its green is still coming: it
                // brakes to stop at the line (unless too close to stop), and plans its
                // approach afresh when SPaT is heard again.
                cmd.mode = Mode::StopAtLine as u8;
                cmd.reason = ModeReason::SpatLost as u8;
                self.leader = None;
                green = Some((f64::INFINITY, 0.0));
                0.0
            }
            Some(Role::ClusterLeader) => {
                cmd.mode = Mode::EcoApproach as u8;
                self.leader_accel(s, &plan, d_m, v_lim, v_cruise)
            }
            Some(Role::StringLeader) | Some(Role::Follower) => {
                match inbox.bsm_of(plan.predecessor_id) {
                    Some(b) if self.age_s(s, b) <= REFERENCE_TIMEOUT_S => {
                        self.consensus_accel(s, &plan, b)
                    }
                    Some(b) if self.age_s(s, b) <= EXTRAPOLATION_LIMIT_S => {
                        cmd.mode = Mode::Extrapolating as u8;
                        cmd.reason = ModeReason::ReferenceStale as u8;
                        let now = extrapolated(b, self.age_s(s, b), s.k);
                        self.consensus_accel(s, &plan, &now)
                    }
                    // Nothing heard from the reference yet, or no longer (it ended
                    // its trip, or its radio went quiet): sensor-based ACC until it
                    // is heard again.
                    _ if s.k > 0 => {
                        return self.fallback(s, inbox, Some(Mode::Acc), ModeReason::ReferenceLost);
                    }
                    _ => 0.0,
                }
            }
            None => 0.0,
        };
        let ctx = SafetyContext {
            gap: GapPolicy::coop(),
            step_s: self.step_s,
            v_lim_mps: v_lim,
            d_m,
            green,
        };
        cmd.accel_mps2 = crate::safe_accel(a, &mut cmd.mode, s, &self.params, &ctx);
        cmd
    }

    /// Drive as Ego-EAD (its eco-approach from SPaT, its radar gap at the Ego-EAD
    /// headway), reporting `mode` (Ego's own if None) and `reason`.
    fn fallback(
        &mut self,
        s: &Sensed,
        inbox: &Inbox,
        mode: Option<Mode>,
        reason: ModeReason,
    ) -> Command {
        let mut cmd = self.ego.step(s, inbox);
        if let Some(m) = mode
            && cmd.mode != Mode::Finished as u8
        {
            cmd.mode = m as u8;
        }
        cmd.reason = reason as u8;
        cmd
    }

    /// The stop-line guard for the plan's green window (its yellow from the SPaT).
    fn plan_guard(
        &self,
        s: &Sensed,
        plan: &PlanEntry,
        d_m: f64,
        inbox: &Inbox,
    ) -> Option<(f64, f64)> {
        let yellow_s = inbox.yellow_after(plan.green_start_s);
        let w = shared::signal::GreenWindow {
            index: plan.cluster,
            start_s: plan.green_start_s,
            end_s: plan.green_end_s,
            yellow_s,
        };
        let p = &self.params;
        let limits = Limits {
            v_max_mps: inbox.map.map_or(f64::INFINITY, |m| m.speed_limit_mps),
            a_max_mps2: p.a_max_mps2,
            d_max_mps2: p.d_max_mps2,
            jerk_max_mps3: p.jerk_max_mps3,
        };
        let earliest =
            shared::arrival::earliest_time_to_arrival_smooth(d_m.max(0.0), s.speed_mps, &limits);
        crate::stop_line_guard(s.t_s, d_m, earliest, Some(&w), GUARD_LATE_S)
    }

    fn age_k_s(&self, s: &Sensed, sent_k: u64) -> f64 {
        s.k.saturating_sub(sent_k) as f64 * self.step_s
    }

    fn age_s(&self, s: &Sensed, b: &Bsm) -> f64 {
        s.k.saturating_sub(b.k) as f64 * self.step_s
    }

    /// Eq. 22 against the reference car's BSM (its last, or that extrapolated).
    ///
    /// In equilibrium Eq. 22 holds the gap `d_g = v_j (t_g + tau)` behind the
    /// reference's position as its BSM reported it, `age` ago, so the headway at the
    /// line is `t_g + (l_f + l_r) / v_j + tau + age`. We choose t_g so that this is the
    /// planned headway t_h (paper-notes 6).
    fn consensus_accel(&self, s: &Sensed, plan: &PlanEntry, j: &Bsm) -> f64 {
        let p = &self.params;
        let x_i = s.x_front_m - p.antenna_to_front_m;
        let age = (s.k.saturating_sub(j.k)) as f64 * self.step_s;
        let tau = age + p.actuator_delay_s;
        let v_j = j.speed_mps;
        let t_h = plan.planned_arrival_s - plan.predecessor_arrival_s;
        // The reference is the car ahead in our lane, except for the first car of a
        // lane, whose reference is the cluster leader on another lane.
        let behind_in_lane = plan.role == Role::Follower as u8 || plan.seq > 1;
        // In a queue discharge a follower keeps the string spacing behind the car
        // ahead, however far apart their planned arrivals are: that spacing is what
        // the RSU timed the discharge with (`shared::arrival::discharge_step`).
        let discharge = behind_in_lane && plan.discharge == 1;
        let (lengths, t_h) = if behind_in_lane {
            // l_if + l_jr: our antenna to our front, their antenna to their rear.
            let l_jr = (j.length_m - p.antenna_to_front_m).max(0.0);
            let t_h = if discharge { p.headway_coop_s } else { t_h };
            (p.antenna_to_front_m + l_jr, t_h.max(p.headway_coop_s))
        } else {
            // A string leader keeps the offset of the planned arrivals to the cluster
            // leader on another lane: no bodies to keep apart, zero when side by side,
            // and negative when its string is planned to cross first (the leader's
            // string waits for a tail that the string leader's does not).
            (0.0, t_h)
        };
        let t_g = t_h - lengths / v_j.max(1.0) - tau - age;
        let d_g = v_j * (t_g + tau) * p.braking_factor;
        let d_g = if discharge {
            d_g.max(shared::arrival::string_gap_m(v_j, p.d_safe_m))
        } else if behind_in_lane {
            d_g.max(p.d_safe_m)
        } else {
            d_g
        };
        // A predecessor still to change into our lane needs its blind spot clear
        // (`lane_change_is_safe`) behind its place. Closer, both wait for good: on a
        // generated fleet a cluster leader stood at the line beside its lane for 10 s
        // of green, its follower 2.5 m behind the place it was to take.
        // (Only in a slow string, where 1 s is too short a headway for a safe gap:
        // faster, the spacing leaves that room or nearly, and held further back at
        // 13 m/s the follower cost its string the green under `outages.toml`.)
        let slow =
            shared::arrival::min_string_headway_s(v_j, p.length_m(), p.d_safe_m, p.headway_coop_s)
                > p.headway_coop_s + 1e-9;
        let d_g = if behind_in_lane && (j.lane != s.lane || j.changing_lane == 1) && slow {
            d_g.max(shared::msg::BLIND_SPOT_M + LANE_CHANGE_ROOM_M)
        } else {
            d_g
        };
        // Eq. 22.
        // Eq. 22 written as K gamma [ e_x / gamma + (v_j - v_i) ]. Far from its place
        // a car would close (or open) the gap at e_x / gamma, which overshoots once
        // acceleration saturates; so the relative speed the spacing term asks for is
        // capped by the braking curve sqrt(2 b e_x) of a comfortable deceleration b.
        // Within 2 b gamma^2 (about 19 m) of its place this is exactly Eq. 22.
        let e_x = j.x_m - x_i - lengths - d_g;
        let closing =
            e_x.signum() * (e_x.abs() / GAMMA).min((2.0 * APPROACH_DECEL_MPS2 * e_x.abs()).sqrt());
        let feedforward = if plan.discharge == 1 && j.accel_mps2.is_finite() {
            // A queue accelerates away from the line: without the reference's own
            // acceleration, Eq. 22 holds a steady acceleration a only a / K (5 m at
            // 2 m/s^2) behind its place, and every car of the queue crossed later.
            // So for a string leader beside the departing cluster leader: without
            // it, it crossed 0.2-0.3 s late and its string 0.8 s late.
            j.accel_mps2.max(0.0)
        } else {
            0.0
        };
        feedforward + GAMMA * K_CONSENSUS * (closing + v_j - s.speed_mps)
    }

    /// The cluster leader's eco-approach (Eq. 23-30 as paper-notes 7 reads them).
    fn leader_accel(
        &mut self,
        s: &Sensed,
        plan: &PlanEntry,
        d_m: f64,
        v_lim: f64,
        v_cruise: f64,
    ) -> f64 {
        let p = &self.params;
        let limits = Limits {
            v_max_mps: v_lim,
            a_max_mps2: p.a_max_mps2,
            d_max_mps2: p.d_max_mps2,
            jerk_max_mps3: p.jerk_max_mps3,
        };
        let now = s.t_s;
        if d_m > 0.0
            && self
                .leader
                .is_none_or(|l| (l.target_s - plan.planned_arrival_s).abs() > 1e-3)
        {
            // Plan once to learn the approach speed, then again departing at that
            // speed: the leader holds it past the line until its cluster has passed.
            let first = ApproachProfile::plan(
                now,
                d_m,
                s.speed_mps,
                plan.planned_arrival_s,
                v_cruise,
                &limits,
            );
            // A cluster that leaves as a queue discharge departs towards cruise speed.
            let profile = first.and_then(|f| {
                if plan.discharge == 1 {
                    return Ok(f);
                }
                let v_h = f
                    .approach_speed_mps()
                    .max(shared::profile::MIN_APPROACH_SPEED_MPS);
                ApproachProfile::plan(now, d_m, s.speed_mps, plan.planned_arrival_s, v_h, &limits)
            });
            if let Ok(profile) = profile {
                self.leader = Some(LeaderPlan {
                    target_s: plan.planned_arrival_s,
                    profile,
                    x0_front_m: s.x_front_m,
                });
            }
        }
        let back_to_cruise =
            || (K_RETURN * (v_cruise - s.speed_mps)).clamp(-RETURN_ACCEL_MPS2, RETURN_ACCEL_MPS2);
        // A slow string is not held to its crawl past the line: its leader departs as
        // the head of a queue does, and the string follows it away.
        // So is a leader that reaches the line slower than a string can cross at one
        // speed (`QUEUE_SPEED_MPS`), whatever the plan expected: one that had to
        // stand at the line (behind a lane changer, say) held 1.3 m/s for its whole
        // cluster on a generated fleet, and its followers crossed 6-7 s late.
        if d_m <= 0.0
            && (plan.discharge == 1
                || self
                    .leader
                    .is_some_and(|l| l.profile.approach_speed_mps() < QUEUE_SPEED_MPS))
        {
            return shared::arrival::departure_accel_mps2(s.speed_mps, v_cruise);
        }
        // Past the line, a leader holds its approach speed for its cluster, and
        // nothing else: once the cluster is through, or with no profile to hold (lost
        // with SPaT), or when it crossed well before its planned arrival (it could no
        // longer stop for a plan that moved to a later green), it clears the
        // intersection at cruise speed. Tracking the profile's position there would
        // brake it to a stand beyond the line, for good.
        if d_m <= 0.0
            && (now >= plan.cluster_last_arrival_s
                || self.leader.is_none()
                || now < plan.planned_arrival_s - EARLY_CROSSING_S)
        {
            return back_to_cruise();
        }
        let Some(l) = &self.leader else {
            return 0.0;
        };
        let r = l.profile.sample(now);
        let ahead = l.profile.sample(now + p.actuator_delay_s);
        let travelled = s.x_front_m - l.x0_front_m;
        ahead.a_mps2 + K_SPEED * (r.v_mps - s.speed_mps) + K_POS * (r.s_m - travelled)
    }

    /// A lane change runs at constant speed, so none may start that would leave the
    /// car unable to stop before the line when it ends: it could not brake for a red
    /// meanwhile. (A car waiting near the line for its gap once changed lanes through
    /// the stop line into the red.) A car that stands may change in place, and past
    /// the line there is nothing to stop for.
    fn lane_change_leaves_room_to_stop(&self, s: &Sensed, d_m: f64) -> bool {
        let v = s.speed_mps;
        d_m <= 0.0
            || v <= shared::arrival::STANDSTILL_MPS
            || d_m - v * self.lane_change_s
                > shared::arrival::stopping_distance_m(v, self.params.d_max_mps2)
    }

    /// Safe to start a lane change into `lane` now. For every car heard in that lane
    /// (or changing lanes next to it, which occupies both): at constant speeds its
    /// bumper gap to us stays at least d_safe + margin over the whole manoeuvre, and
    /// at the end whichever of us follows could still stop behind the other if the
    /// one in front braked as hard as it can ([`emergency_brake_needed`]).
    fn lane_change_is_safe(&self, s: &Sensed, lane: u8, inbox: &Inbox) -> bool {
        let p = &self.params;
        // The blind-spot sensor first: a car beside us we may not have heard.
        let side_bit = if lane < s.lane { 1 } else { 2 };
        if s.blind_spot & side_bit != 0 {
            return false;
        }
        // A car in that lane we have not heard from for longer than we would
        // extrapolate a reference may be anywhere near, but only ahead of where it
        // was last heard: cars do not reverse. So one last heard well ahead of us (a
        // car that has ended its trip and left the run, say) stays ahead.
        let me_x = s.x_front_m - p.antenna_to_front_m;
        let stale_nearby = inbox.bsms().iter().any(|b| {
            (b.lane == lane || (b.changing_lane == 1 && b.lane.abs_diff(lane) <= 1))
                && self.age_s(s, b) > EXTRAPOLATION_LIMIT_S
                && b.x_m - me_x < STALE_EXCLUSION_M
                && me_x - b.x_m < STALE_EXCLUSION_M + b.speed_mps * self.age_s(s, b)
        });
        if stale_nearby {
            return false;
        }
        let need = p.d_safe_m + LANE_CHANGE_MARGIN_M;
        let t_lc = self.lane_change_s;
        // The cars heard recently enough to extrapolate (the others are above).
        inbox
            .bsms()
            .iter()
            .filter(|b| b.lane == lane || (b.changing_lane == 1 && b.lane.abs_diff(lane) <= 1))
            .filter(|b| self.age_s(s, b) <= EXTRAPOLATION_LIMIT_S)
            .all(|b| {
                let age = s.k.saturating_sub(b.k) as f64 * self.step_s;
                // Extrapolated at its reported speed, it may be off by what braking
                // or accelerating hard since its BSM would have moved it.
                let need = need + 0.5 * p.a_max_mps2.max(p.d_max_mps2) * age * age;
                // Their front bumper: antenna plus the antenna-to-front of a car like ours.
                let l_f = (b.length_m - p.antenna_to_rear_m).max(0.0);
                let gap_at = |t: f64| {
                    let other_front = b.x_m + l_f + b.speed_mps * (t + age);
                    let me_front = s.x_front_m + s.speed_mps * t;
                    if other_front >= me_front {
                        (other_front - b.length_m) - me_front
                    } else {
                        (me_front - p.length_m()) - other_front
                    }
                };
                let steps = 10;
                let clear = (0..=steps).all(|i| gap_at(t_lc * i as f64 / steps as f64) >= need);
                // Who follows whom after the change, and could the follower stop.
                let other_ahead =
                    b.x_m + l_f + b.speed_mps * (t_lc + age) >= s.x_front_m + s.speed_mps * t_lc;
                let (v_follow, v_lead, a_lead) = if other_ahead {
                    (s.speed_mps, b.speed_mps, b.accel_mps2)
                } else {
                    (b.speed_mps, s.speed_mps, 0.0)
                };
                let after = Sensed {
                    has_lead: 1,
                    gap_m: gap_at(t_lc),
                    speed_mps: v_follow,
                    rel_speed_mps: v_lead - v_follow,
                    lead_accel_mps2: a_lead,
                    accel_mps2: if other_ahead { 0.0 } else { b.accel_mps2 },
                    ..*s
                };
                clear && !emergency_brake_needed(&after, p, self.step_s)
            })
    }
}

/// The reference's state `age_s` after its BSM, at its reported acceleration (no
/// reversing), stamped as if sent at tick `now_k`.
fn extrapolated(b: &Bsm, age_s: f64, now_k: u64) -> Bsm {
    // A braking car stops; it does not reverse.
    let t_stop = if b.accel_mps2 < 0.0 {
        (b.speed_mps / -b.accel_mps2).min(age_s)
    } else {
        age_s
    };
    Bsm {
        k: now_k,
        x_m: b.x_m + b.speed_mps * t_stop + 0.5 * b.accel_mps2 * t_stop * t_stop,
        speed_mps: (b.speed_mps + b.accel_mps2 * t_stop).max(0.0),
        ..*b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Delay margin of s^2 + (K gamma s + K) e^{-s tau} = 0: the open loop
    /// L(jw) = (K gamma jw + K) / (jw)^2 crosses |L| = 1 at w_c; the phase margin over
    /// w_c is the largest tau that keeps the loop stable.
    #[test]
    fn consensus_gains_have_a_delay_margin() {
        let (k, g) = (K_CONSENSUS, GAMMA);
        // |K gamma j w + K| = w^2  =>  w^4 - (K gamma)^2 w^2 - K^2 = 0.
        let a = (k * g).powi(2);
        let w2 = (a + (a * a + 4.0 * k * k).sqrt()) / 2.0;
        let w_c = w2.sqrt();
        let phase = (g * w_c).atan() - std::f64::consts::PI; // of L(j w_c)
        let margin_rad = std::f64::consts::PI + phase;
        let delay_margin_s = margin_rad / w_c;
        assert!(
            margin_rad.to_degrees() > 60.0,
            "phase margin {}",
            margin_rad.to_degrees()
        );
        // Largest tau of the default channel: BSM period + latency + actuator delay.
        assert!(
            delay_margin_s > 5.0 * 0.16,
            "delay margin {delay_margin_s} s"
        );
    }

    /// A follower behind a leader that brakes from 12 to 8 m/s, with Eq. 22 fed a
    /// state `tau` old: the spacing error dies out for every delay in the sweep.
    #[test]
    fn two_car_string_converges_for_every_delay() {
        let dt = 0.01;
        for tau in [0.06f64, 0.11, 0.16, 0.3, 0.5] {
            let lag = (tau / dt).round() as usize;
            let (mut xl, mut vl) = (20.0, 12.0);
            let (mut xf, mut vf) = (0.0, 12.0);
            let mut hist: Vec<(f64, f64)> = vec![(xl, vl); lag + 1];
            let spacing = |v: f64| 5.0 + v * 0.6;
            let mut worst_late = 0.0f64;
            for step in 0..6000 {
                let t = step as f64 * dt;
                let al = if (2.0..4.0).contains(&t) { -2.0 } else { 0.0 };
                vl += al * dt;
                xl += vl * dt;
                hist.push((xl, vl));
                let (xj, vj) = hist[hist.len() - 1 - lag];
                let a = -K_CONSENSUS * (xf - xj + spacing(vj) - vj * tau)
                    - GAMMA * K_CONSENSUS * (vf - vj);
                vf += a.clamp(-3.5, 3.5) * dt;
                xf += vf * dt;
                if t > 50.0 {
                    worst_late = worst_late.max(((xl - xf) - spacing(vl)).abs());
                }
            }
            // The explicit integration lags the follower by one step: 8 m/s x 10 ms.
            assert!(worst_late < 0.1, "tau {tau}: spacing error {worst_late} m");
        }
    }

    use shared::fleet::Fleet;
    use shared::msg::{Map, NO_CAR, Spat};

    const STEP: f64 = 0.01;

    /// Car 2 of a two-car string in lane 0, 100 m before the line at 12 m/s; car 1
    /// (its reference, the cluster leader) 20 m ahead. `k` is the tick now.
    fn scene(k: u64, role: Role) -> (CoopController, Sensed, Inbox) {
        let fleet = Fleet::paper();
        let p = fleet.cars[1].params.clone();
        let c = CoopController::new(p, STEP, fleet.road.lane_change_s);
        let stop = 300.0;
        let s = Sensed {
            k,
            t_s: k as f64 * STEP,
            id: 2,
            x_front_m: stop - 100.0,
            speed_mps: 12.0,
            ..Sensed::default()
        };
        let mut inbox = Inbox::with_capacity(2);
        inbox.put_map(Map {
            msg_cnt: 1,
            stop_line_m: stop,
            lane_count: 2,
            speed_limit_mps: 17.88,
            ..Map::default()
        });
        inbox.put_spat(Spat {
            k,
            msg_cnt: 1,
            ..Spat::default()
        });
        let t_now = k as f64 * STEP;
        inbox.put_plan(
            2,
            PlanEntry {
                k,
                plan_id: 1,
                id: 2,
                leader_id: 1,
                predecessor_id: if role == Role::ClusterLeader {
                    NO_CAR
                } else {
                    1
                },
                role: role as u8,
                lane: 0,
                seq: if role == Role::ClusterLeader { 1 } else { 2 },
                planned_arrival_s: t_now + 9.0,
                predecessor_arrival_s: t_now + 8.0,
                cluster_last_arrival_s: t_now + 9.0,
                green_start_s: t_now + 5.0,
                green_end_s: t_now + 20.0,
                ..PlanEntry::default()
            },
        );
        (c, s, inbox)
    }

    fn reference_bsm(sent_k: u64, x_m: f64) -> Bsm {
        Bsm {
            k: sent_k,
            id: 1,
            msg_cnt: sent_k as u32 + 1,
            x_m,
            speed_mps: 12.0,
            accel_mps2: -1.0,
            length_m: 5.0,
            ..Bsm::default()
        }
    }

    fn mode_of(c: &Command) -> (Mode, ModeReason) {
        (
            Mode::from_u8(c.mode).unwrap(),
            ModeReason::from_u8(c.reason).unwrap(),
        )
    }

    /// A BSM not heard again for long (its car silent, or gone) bars lane changes
    /// into its lane where the car could be now: behind us it may have caught up, but
    /// one last heard well ahead of us is still ahead, however long ago that was. (A
    /// car that ended its trip leaves the run, and its last BSM, past the line, once
    /// kept every car behind it from ever changing into that lane.)
    #[test]
    fn a_stale_bsm_bars_a_lane_change_only_where_its_car_could_be() {
        let k = 20_000; // 200 s in
        let (c, s, mut inbox) = scene(k, Role::Follower);
        let me_x = s.x_front_m - c.params.antenna_to_front_m;
        let heard = |id: u32, x_m: f64, sent_k: u64| Bsm {
            k: sent_k,
            id,
            msg_cnt: 1,
            lane: 1,
            x_m,
            speed_mps: 15.0,
            length_m: 5.0,
            ..Bsm::default()
        };
        assert!(c.lane_change_is_safe(&s, 1, &inbox), "an empty lane");
        // Last heard 150 s ago, 400 m ahead (past the line, its trip over).
        inbox.put_bsm(heard(7, me_x + 400.0, k - 15_000));
        assert!(c.lane_change_is_safe(&s, 1, &inbox), "a departed car");
        // Last heard 10 s ago 100 m behind at 15 m/s: it may be beside us now.
        inbox.put_bsm(heard(8, me_x - 100.0, k - 1_000));
        assert!(!c.lane_change_is_safe(&s, 1, &inbox), "a silent car behind");
    }

    /// A planned lane change waits while a car heard in the target lane is beside us
    /// (or the blind-spot sensor sees one), and starts once the gap is clear.
    #[test]
    fn a_lane_change_waits_for_a_safe_gap() {
        let k = 1000;
        let target_lane = |beside_m: Option<f64>, blind_spot: u8| {
            let (mut c, mut s, mut inbox) = scene(k, Role::Follower);
            let mut plan = inbox.plan.unwrap();
            plan.lane = 1;
            inbox.put_plan(2, plan);
            s.blind_spot = blind_spot;
            if let Some(dx) = beside_m {
                inbox.put_bsm(Bsm {
                    k: k - 1,
                    id: 7,
                    msg_cnt: 1,
                    lane: 1,
                    x_m: s.x_front_m - c.params.antenna_to_front_m + dx,
                    speed_mps: s.speed_mps,
                    length_m: 5.0,
                    ..Bsm::default()
                });
            }
            let cmd = c.step(&s, &inbox);
            assert_eq!(Mode::from_u8(cmd.mode), Some(Mode::LaneChange), "{cmd:?}");
            cmd.target_lane
        };
        assert_eq!(target_lane(None, 0), 1, "a free lane");
        assert_eq!(target_lane(Some(2.0), 0), 0, "a car alongside");
        assert_eq!(target_lane(Some(-6.0), 0), 0, "a car just behind");
        assert_eq!(target_lane(Some(60.0), 0), 1, "a car well ahead");
        assert_eq!(target_lane(None, 2), 0, "the blind-spot sensor");
    }

    /// A planned lane change starts only where the car could still stop before the
    /// line once it ends (it runs at constant speed), or where the car stands.
    #[test]
    fn no_lane_change_runs_into_the_line() {
        let k = 1000;
        let starts = |d_m: f64, v_mps: f64| {
            let (mut c, mut s, mut inbox) = scene(k, Role::Follower);
            let mut plan = inbox.plan.unwrap();
            plan.lane = 1;
            inbox.put_plan(2, plan);
            s.x_front_m = 300.0 - d_m;
            s.speed_mps = v_mps;
            let cmd = c.step(&s, &inbox);
            assert_eq!(Mode::from_u8(cmd.mode), Some(Mode::LaneChange), "{cmd:?}");
            cmd.target_lane == 1
        };
        // 100 m out at 12 m/s: 36 m for the change, 21.6 m to stop after it.
        assert!(starts(100.0, 12.0));
        assert!(!starts(50.0, 12.0));
        // Creeping up to the line: wait. Standing at it: change in place.
        assert!(!starts(6.0, 2.9));
        assert!(starts(0.9, 0.0));
    }

    #[test]
    fn extrapolation_moves_the_reference_on_and_never_reverses_it() {
        let b = reference_bsm(0, 100.0);
        let e = extrapolated(&b, 0.5, 50);
        assert_eq!(e.k, 50);
        assert!((e.x_m - (100.0 + 12.0 * 0.5 - 0.5 * 0.25)).abs() < 1e-12);
        assert!((e.speed_mps - 11.5).abs() < 1e-12);
        // Braking at 1 m/s^2 from 12 m/s it stops after 12 s, 72 m on, and stays.
        let e = extrapolated(&b, 30.0, 3000);
        assert_eq!(e.speed_mps, 0.0);
        assert!((e.x_m - 172.0).abs() < 1e-9);
    }

    #[test]
    fn a_silent_reference_is_extrapolated_then_acc_then_rejoined() {
        let k = 1000;
        let x_ref = 300.0 - 100.0 + 20.0 - 1.0;
        let (mut c, s, mut inbox) = scene(k, Role::Follower);
        inbox.put_bsm(reference_bsm(k - 10, x_ref));
        let fresh = c.step(&s, &inbox);
        assert_eq!(fresh.mode, Mode::Consensus as u8, "{fresh:?}");
        assert_eq!(fresh.reason, ModeReason::Nominal as u8);

        let (mut c, s, mut inbox) = scene(k, Role::Follower);
        inbox.put_bsm(reference_bsm(k - 60, x_ref));
        let stale = c.step(&s, &inbox);
        assert_eq!(
            mode_of(&stale),
            (Mode::Extrapolating, ModeReason::ReferenceStale)
        );
        // What the extrapolating law commands is Eq. 22 against the moved-on state.
        let now = extrapolated(&reference_bsm(k - 60, x_ref), 0.6, k);
        let plan = inbox.plan.unwrap();
        let want = c.consensus_accel(&s, &plan, &now);
        assert!(stale.accel_mps2 <= want + 1e-12);

        let (mut c, s, mut inbox) = scene(k, Role::Follower);
        inbox.put_bsm(reference_bsm(k - 150, x_ref));
        let lost = c.step(&s, &inbox);
        assert_eq!(mode_of(&lost), (Mode::Acc, ModeReason::ReferenceLost));
        // Heard again: back to the consensus law.
        inbox.put_bsm(reference_bsm(k - 1, x_ref + 17.0));
        let back = c.step(&s, &inbox);
        assert_eq!(mode_of(&back), (Mode::Consensus, ModeReason::Nominal));
    }

    #[test]
    fn a_leader_without_spat_brakes_to_stop_at_the_line_unless_committed() {
        let k = 1000;
        let (mut c, s, mut inbox) = scene(k, Role::ClusterLeader);
        let ok = c.step(&s, &inbox);
        assert_eq!(mode_of(&ok), (Mode::EcoApproach, ModeReason::Nominal));
        inbox.spat = Some(Spat {
            k: k - 250,
            ..inbox.spat.unwrap()
        });
        // 100 m out at 12 m/s: it can stop; it slows along a comfortable curve.
        let s30 = Sensed {
            x_front_m: 300.0 - 30.0,
            ..s
        };
        let cmd = c.step(&s30, &inbox);
        assert_eq!(mode_of(&cmd), (Mode::StopAtLine, ModeReason::SpatLost));
        assert!(cmd.accel_mps2 < -1.0, "{cmd:?}");
        // 10 m out at 12 m/s it cannot stop (d_max): it keeps to its plan.
        let s10 = Sensed {
            x_front_m: 300.0 - 10.0,
            ..s
        };
        let cmd = c.step(&s10, &inbox);
        assert_eq!(mode_of(&cmd).0, Mode::EcoApproach);
    }

    #[test]
    fn a_plan_not_heard_for_its_lifetime_expires_into_ego_ead() {
        let k = 3000;
        let (mut c, s, mut inbox) = scene(k, Role::Follower);
        inbox.put_bsm(reference_bsm(k - 1, 300.0 - 100.0 + 19.0));
        let mut old = inbox.plan.unwrap();
        old.k = k - (PLAN_LIFETIME_S / STEP) as u64 - 1;
        inbox.plan = Some(old);
        let cmd = c.step(&s, &inbox);
        assert_eq!(cmd.reason, ModeReason::PlanExpired as u8);
        assert_ne!(cmd.mode, Mode::Consensus as u8);
        // Within its lifetime it is followed.
        old.k = k - (PLAN_LIFETIME_S / STEP) as u64 + 10;
        inbox.plan = Some(old);
        let cmd = c.step(&s, &inbox);
        assert_eq!(mode_of(&cmd), (Mode::Consensus, ModeReason::Nominal));
    }

    /// Eq. 22 takes tau(t) as the reference BSM's age plus the actuator delay. The same
    /// BSM (same reported position and speed) is heard 10 ms or 300 ms ago. The law
    /// holds d_g = b v_j (t_g + tau) behind the *reported* position, with
    /// t_g = t_h - (l_f + l_r) / v_j - tau - age. So an older BSM, whose sender has
    /// driven further since it sent it, leaves a shorter gap to the reported position,
    /// and the car asks for more acceleration: K b v_j more per second of age, while
    /// the spacing term is linear.
    /// In a slow string a follower stands back beyond the blind-spot sensor's
    /// reach from a predecessor still to change into its lane, so that it can; the
    /// same car ahead in our lane is followed at the string's spacing.
    #[test]
    fn a_follower_leaves_room_for_its_predecessor_to_change_in() {
        let k = 1000;
        let (c, mut s, inbox) = scene(k, Role::Follower);
        s.speed_mps = 2.0;
        let plan = inbox.plan.unwrap();
        let p = &c.params;
        // The predecessor's rear 5 m ahead of our front: more than d_safe, less than
        // the blind spot's 10 m.
        let x_ref = s.x_front_m + 5.0 + (5.0 - p.antenna_to_front_m);
        let ahead = |lane: u8| Bsm {
            lane,
            speed_mps: 2.0,
            accel_mps2: 0.0,
            ..reference_bsm(k - 1, x_ref)
        };
        let in_our_lane = c.consensus_accel(&s, &plan, &ahead(0));
        let beside = c.consensus_accel(&s, &plan, &ahead(1));
        assert!(
            in_our_lane > 0.0,
            "{in_our_lane}: closes up to the string spacing"
        );
        assert!(beside < 0.0, "{beside}: opens the gap for the lane change");
        // At cruise speed the spacing is the plan's, wherever the predecessor is.
        s.speed_mps = 12.0;
        let fast = |lane: u8| Bsm {
            speed_mps: 12.0,
            ..ahead(lane)
        };
        assert_eq!(
            c.consensus_accel(&s, &plan, &fast(0)),
            c.consensus_accel(&s, &plan, &fast(1))
        );
    }

    /// A cluster leader whose approach is a crawl departs past the line towards its
    /// cruise speed instead of holding the crawl for its cluster; one that crossed at
    /// string speed holds it.
    #[test]
    fn a_leader_that_crawls_to_the_line_departs_instead_of_holding() {
        let k = 1000;
        let past_line_accel = |arrive_in_s: f64| {
            let (mut c, s, mut inbox) = scene(k, Role::ClusterLeader);
            let mut plan = inbox.plan.unwrap();
            let t_arr = s.t_s + arrive_in_s;
            plan.planned_arrival_s = t_arr;
            plan.cluster_last_arrival_s = t_arr + 10.0;
            plan.green_start_s = s.t_s;
            plan.green_end_s = t_arr + 20.0;
            inbox.put_plan(2, plan);
            c.step(&s, &inbox);
            let v_h = c.leader.unwrap().profile.approach_speed_mps();
            // Just past the line, on time, at the approach speed.
            let k2 = k + (arrive_in_s / STEP) as u64;
            inbox.put_spat(Spat {
                k: k2,
                msg_cnt: 2,
                ..Spat::default()
            });
            let past = Sensed {
                k: k2,
                t_s: k2 as f64 * STEP,
                x_front_m: 300.0 + 0.5,
                speed_mps: v_h,
                ..s
            };
            (v_h, c.step(&past, &inbox).accel_mps2)
        };
        // 100 m in 60 s: a crawl below QUEUE_SPEED_MPS.
        let (v_slow, a_slow) = past_line_accel(60.0);
        assert!(v_slow < QUEUE_SPEED_MPS, "{v_slow}");
        let want = shared::arrival::departure_accel_mps2(v_slow, 12.0);
        assert!((a_slow - want).abs() < 1e-9, "{a_slow} vs {want}");
        assert!(a_slow > 1.5);
        // 100 m in 9 s: it holds its speed (the profile's, nearly no acceleration).
        let (v_fast, a_fast) = past_line_accel(9.0);
        assert!(v_fast > QUEUE_SPEED_MPS, "{v_fast}");
        assert!(a_fast.abs() < 0.5, "{a_fast}");
    }

    #[test]
    fn consensus_law_takes_tau_from_the_reference_bsm_age() {
        let k = 1000;
        // Both at 12 m/s. The reference's rear is 7 m ahead of our front bumper (its
        // antenna is 2 m ahead of its rear).
        let x_ref = 300.0 - 100.0 + 7.0 + 2.0;
        // What the controller commands with the reference's BSM sent at `sent_k`.
        let commanded = |sent_k: u64| -> f64 {
            let (mut c, s, mut inbox) = scene(k, Role::Follower);
            let b = reference_bsm(sent_k, x_ref);
            inbox.put_bsm(b);
            let cmd = c.step(&s, &inbox);
            assert_eq!(
                mode_of(&cmd),
                (Mode::Consensus, ModeReason::Nominal),
                "BSM sent at tick {sent_k}: {cmd:?}"
            );
            // No safety layer binds here (no radar target, far from the line), so
            // the command is the consensus law's.
            let plan = inbox.plan.unwrap();
            assert_eq!(cmd.accel_mps2, c.consensus_accel(&s, &plan, &b));
            cmd.accel_mps2
        };
        // Eq. 22 written out with tau = age + actuator delay (module docs).
        let p = Fleet::paper().cars[1].params.clone();
        let (x_i, v_i, v_j) = (300.0 - 100.0 - p.antenna_to_front_m, 12.0, 12.0);
        let lengths = p.antenna_to_front_m + (5.0 - p.antenna_to_front_m);
        let t_h = 1.0f64.max(p.headway_coop_s);
        let law = |age: f64| -> f64 {
            let tau = age + p.actuator_delay_s;
            let t_g = t_h - lengths / v_j - tau - age;
            let d_g = (v_j * (t_g + tau) * p.braking_factor).max(p.d_safe_m);
            let e_x = x_ref - x_i - lengths - d_g;
            let closing = e_x.signum()
                * (e_x.abs() / GAMMA).min((2.0 * APPROACH_DECEL_MPS2 * e_x.abs()).sqrt());
            GAMMA * K_CONSENSUS * (closing + v_j - v_i)
        };

        let (fresh, old) = (commanded(k - 1), commanded(k - 30));
        let (age_fresh, age_old) = (1.0 * STEP, 30.0 * STEP);
        for (a, age) in [(fresh, age_fresh), (old, age_old)] {
            let want = law(age);
            assert!((a - want).abs() < 1e-9, "age {age} s: {a} vs Eq. 22 {want}");
        }
        // The older BSM asks for more acceleration (0.048 vs 1.44 m/s^2 here), by
        // exactly K b v_j per second of age.
        assert!(old > fresh + 1.0, "300 ms old: {old}, 10 ms old: {fresh}");
        let per_s = K_CONSENSUS * p.braking_factor * v_j;
        assert!(
            ((old - fresh) - per_s * (age_old - age_fresh)).abs() < 1e-9,
            "{old} - {fresh} != {per_s} x {}",
            age_old - age_fresh
        );
    }

    /// The fallback keeps a larger headway than consensus. The same car is behind the
    /// same reference (12 m/s, 10 m bumper gap, both at 12 m/s), for 15 s of simple
    /// kinematics with the plant's actuator (its delay, jerk and acceleration bounds).
    /// When it hears the reference every tick, the consensus law closes to the 1 s
    /// string, a gap of v t_h - (l_f + l_r) = 7 m. With the reference lost, ACC at the
    /// Ego-EAD headway brakes at once and only opens the gap.
    #[test]
    fn acc_fallback_keeps_a_larger_gap_than_consensus() {
        let k0 = 1000;
        let v_ref = 12.0;
        let g0 = 10.0;
        // (first commanded acceleration, smallest gap, last gap)
        let follow = |heard: bool| -> (f64, f64, f64) {
            let (mut c, s0, mut inbox) = scene(k0, Role::Follower);
            let p = c.params.clone();
            let delay = (p.actuator_delay_s / STEP).round() as usize;
            let mut queue = std::collections::VecDeque::from(vec![0.0f64; delay]);
            // 400 m before the line: no stop-line guard binds within the run.
            let (mut x, mut v, mut a) = (300.0 - 400.0, 12.0f64, 0.0f64);
            let mut ref_front = x + g0 + 5.0;
            let (mut first, mut min_gap) = (f64::NAN, f64::INFINITY);
            for n in 0..1500u64 {
                let k = k0 + n;
                let gap = ref_front - 5.0 - x;
                min_gap = min_gap.min(gap);
                if heard {
                    // Its BSM of the last tick (antenna 3 m behind its front).
                    inbox.put_bsm(Bsm {
                        accel_mps2: 0.0,
                        ..reference_bsm(k - 1, ref_front - v_ref * STEP - 3.0)
                    });
                }
                // The plan is re-broadcast: it never expires here.
                let mut e = inbox.plan.unwrap();
                e.k = k;
                inbox.plan = Some(e);
                let s = Sensed {
                    k,
                    t_s: k as f64 * STEP,
                    x_front_m: x,
                    speed_mps: v,
                    accel_mps2: a,
                    has_lead: 1,
                    gap_m: gap,
                    rel_speed_mps: v_ref - v,
                    lead_accel_mps2: 0.0,
                    ..s0
                };
                let cmd = c.step(&s, &inbox);
                let (mode, reason) = mode_of(&cmd);
                if heard {
                    // The radar layers may override the law (still nominal).
                    assert!(
                        matches!(mode, Mode::Consensus | Mode::GapControl)
                            && reason == ModeReason::Nominal,
                        "tick {n}: {cmd:?}"
                    );
                } else {
                    assert_eq!(
                        (mode, reason),
                        (Mode::Acc, ModeReason::ReferenceLost),
                        "tick {n}: {cmd:?}"
                    );
                }
                if n == 0 {
                    first = cmd.accel_mps2;
                }
                // The plant's actuator: delayed, then jerk- and accel-bounded.
                queue.push_back(cmd.accel_mps2);
                let wanted = queue.pop_front().unwrap();
                let da = p.jerk_max_mps3 * STEP;
                a = wanted
                    .clamp(a - da, a + da)
                    .clamp(-p.d_max_mps2, p.a_max_mps2);
                if v + a * STEP < 0.0 {
                    a = -v / STEP;
                }
                x += v * STEP + 0.5 * a * STEP * STEP;
                v = (v + a * STEP).max(0.0);
                ref_front += v_ref * STEP;
            }
            (first, min_gap, ref_front - 5.0 - x)
        };
        let (cons_first, cons_min, cons_last) = follow(true);
        let (acc_first, acc_min, acc_last) = follow(false);
        // At the start the consensus law closes the 10 m gap, and ACC brakes.
        assert!(
            cons_first > 0.5 && acc_first < -1.0,
            "consensus {cons_first}, acc {acc_first} m/s^2"
        );
        assert!(acc_first < cons_first);
        // Consensus settles at its 1 s string: 7 m.
        assert!((cons_last - 7.0).abs() < 0.2, "consensus gap {cons_last} m");
        assert!(cons_min > 6.5, "consensus min gap {cons_min} m");
        // ACC never closes in. It ends beyond its radar gap at 12 m/s:
        // s0 + v T = 3 + 12 m.
        assert!(acc_min >= g0 - 0.05, "acc min gap {acc_min} m");
        assert!(
            acc_last > 15.0 && acc_last > cons_last + 5.0,
            "acc gap {acc_last} m, consensus {cons_last} m"
        );
    }
}
