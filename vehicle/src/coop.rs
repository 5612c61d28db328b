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
use shared::signal::PhaseState;

use crate::SafetyContext;
use crate::ego::EgoController;
use crate::gap::{GapPolicy, emergency_brake_needed, gap_cap};
use crate::inbox::Inbox;
use reference::extrapolated;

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
/// A follower whose reference is late recognises it in the radar's car ahead up to
/// this long after its last BSM (s): a reference last heard longer ago is no longer
/// placed well enough to tell it from a car that came between.
const RADAR_ASSOCIATION_S: f64 = 3.0;
/// How far (m) the radar's car ahead may lie from where the reference's last BSM,
/// extrapolated, puts it, beyond what hard braking or acceleration since explains:
/// GPS error and the reported state's rounding.
const RADAR_MATCH_M: f64 = 3.0;
/// A plan entry and a BSM sent this long after it (s) were made from the same plan if
/// both cars heard it: the plan's period of re-broadcast, and the BSM's.
const PLAN_SETTLE_S: f64 = 0.3;
/// A reference's announced arrival this far (s) from its plan entry's is another plan.
const PLAN_MISMATCH_S: f64 = 0.25;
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
/// Largest acceleration (m/s^2, either sign) a car may start a lane change with.
const LANE_CHANGE_ACCEL_MPS2: f64 = 0.5;
/// Extra margin (m) over d_safe a lane change demands throughout the manoeuvre.
const LANE_CHANGE_MARGIN_M: f64 = 1.0;
/// What a follower leaves beyond the blind-spot sensor's reach behind a predecessor
/// still to change into its lane (m).
const LANE_CHANGE_ROOM_M: f64 = 0.5;

/// What following the reference comes to: an acceleration, or another command.
enum Follow {
    Accel(f64),
    Instead(Command),
}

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
    cruise: crate::CruiseSpeed,
    /// (plan id, tick sent) of a plan entry that expired.
    expired_plan: Option<(u32, u64)>,
    /// (plan id, tick) of the plan this car heard first at that tick.
    plan_heard: Option<(u32, u64)>,
}

impl CoopController {
    pub fn new(params: VehicleParams, step_s: f64, lane_change_s: f64) -> Self {
        Self {
            ego: EgoController::new(params.clone(), step_s),
            params,
            step_s,
            lane_change_s,
            leader: None,
            cruise: crate::CruiseSpeed::default(),
            expired_plan: None,
            plan_heard: None,
        }
    }

    /// The car has passed a stop line and approaches the next (an arterial): what it
    /// kept of the last plan is done with; the next RSU's plan comes from the inbox.
    pub fn new_approach(&mut self) {
        self.leader = None;
        self.expired_plan = None;
        self.plan_heard = None;
        self.ego.new_approach();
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
        // A lane change runs at constant speed, and is judged safe at it: none starts
        // while the car still accelerates or brakes (at the jerk bound, +3.3 m/s^2 took
        // 1.6 s to die away, and a car that changed lanes so ran into one braking).
        let starts = s.changing_lane == 0
            && s.accel_mps2.abs() <= LANE_CHANGE_ACCEL_MPS2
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
                gap: self.gap_policy(s, inbox, Some(plan), cmd.mode),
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
        self.cruise.note_entry(s.speed_mps);
        let v_cruise = self.cruise.mps(inbox.map.map(|m| m.speed_limit_mps));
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
        if self.plan_heard.is_none_or(|(id, _)| id != plan.plan_id) {
            self.plan_heard = Some((plan.plan_id, s.k));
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

        // A lane change needs the cars of the other lane heard (`lane_change_is_safe`):
        // with no car heard lately the radio is deaf, and a car waiting for the gap
        // stood at the line for good, its lane blocked behind it. It drives on in its
        // own lane as Ego-EAD until it hears the road again.
        if plan.lane != s.lane
            && s.changing_lane == 0
            && d_m > 0.0
            && !self.hears_the_road(s, inbox)
        {
            self.leader = None;
            return self.fallback(s, inbox, None, ModeReason::V2vSilent);
        }

        // Lane change first (Sec. III.C): at constant speed, into a safe gap only.
        // Not once past the line: the planned lane is the approach's, and a car that
        // crossed in another one (the gap never came) and waited there for it stood in
        // the intersection for good, its lane blocked behind it.
        if (plan.lane != s.lane && d_m > 0.0) || s.changing_lane == 1 {
            return self.lane_change(s, &plan, inbox, d_m, v_lim, cmd);
        }

        let mut green = self.plan_guard(s, &plan, d_m, inbox);
        // No SPaT for its timeout, the line still ahead and stoppable.
        let spat_lost = d_m > 0.0 && !committed && self.age_k_s(s, spat.k) > SPAT_TIMEOUT_S;
        let a = match Role::from_u8(plan.role) {
            Some(Role::ClusterLeader)
                if spat_lost && PhaseState::from_code(s.signal_seen) == Some(PhaseState::Green) =>
            {
                // No SPaT, but the camera shows the green: the leader departs through
                // it as the head of a queue does (the safety envelope judges the
                // yellow it may meet). Held to the stop line until SPaT came back, the
                // leaders of the RSU down from 22 s to 32 s stood through the whole
                // first green, and Coop-EAD got fewer cars through it than Ego-EAD.
                cmd.mode = Mode::EcoApproach as u8;
                cmd.reason = ModeReason::SpatLost as u8;
                self.leader = None;
                shared::arrival::departure_accel_mps2(s.speed_mps, v_cruise)
            }
            Some(Role::ClusterLeader) if spat_lost => {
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
                match self.follow_reference(s, inbox, &plan, &mut cmd) {
                    Follow::Accel(a) => a,
                    Follow::Instead(c) => return c,
                }
            }
            None => 0.0,
        };
        let ctx = SafetyContext {
            gap: self.gap_policy(s, inbox, Some(&plan), cmd.mode),
            step_s: self.step_s,
            v_lim_mps: v_lim,
            d_m,
            green,
        };
        cmd.accel_mps2 = crate::safe_accel(a, &mut cmd.mode, s, &self.params, &ctx);
        cmd
    }

    /// How the radar gap cap stands back from the car ahead: at the string's short
    /// gap behind a car a plan holds, at Ego-EAD's behind one none does (a human's
    /// brakes are announced by no BSM and planned by no RSU: behind a legacy car at
    /// the string gap, 6 m at 13 m/s, a Coop-EAD car braked in full for 5 s).
    /// A car that follows the radar's car as its reference (`RadarConsensus`) keeps
    /// the string gap to it.
    fn gap_policy(
        &self,
        s: &Sensed,
        inbox: &Inbox,
        plan: Option<&PlanEntry>,
        mode: u8,
    ) -> GapPolicy {
        if mode != Mode::RadarConsensus as u8 && self.radar_car_is_unplanned(s, inbox, plan) {
            GapPolicy::ego(self.params.headway_ego_s)
        } else {
            GapPolicy::coop()
        }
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

    /// Some car's BSM heard within the extrapolation limit: the radio is not deaf.
    pub(super) fn hears_the_road(&self, s: &Sensed, inbox: &Inbox) -> bool {
        inbox
            .bsms()
            .iter()
            .any(|b| self.age_s(s, b) <= EXTRAPOLATION_LIMIT_S)
    }

    fn age_k_s(&self, s: &Sensed, sent_k: u64) -> f64 {
        s.k.saturating_sub(sent_k) as f64 * self.step_s
    }

    fn age_s(&self, s: &Sensed, b: &Bsm) -> f64 {
        s.k.saturating_sub(b.k) as f64 * self.step_s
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
        // No profile it can drive to the plan's arrival (planned from a crawl past the
        // signal before, the profile failed, and the leader held 4.8 m/s over the
        // whole block and its cluster missed the green): back to cruise speed, which
        // the safety layers bound, until one can be planned.
        let Some(l) = &self.leader else {
            return back_to_cruise();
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
        // The blind-spot sensor reaches 10 m; a car closing from further back is known
        // only by its BSMs. Hearing no car at all lately is not an empty lane but a
        // deaf radio (V2V down, a burst): no lane change on it. (Without V2V a car
        // once changed in front of one closing at 7.7 m/s, which came to 0.58 m.)
        if !self.hears_the_road(s, inbox) {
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

#[cfg(test)]
mod mixed_tests;
mod reference;
#[cfg(test)]
mod tests;
