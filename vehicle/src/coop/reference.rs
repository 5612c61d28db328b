//! Following the reference (Coop-EAD string leaders and followers): the consensus
//! law (Eq. 22) on the reference's BSM, on the radar's measurement of it, or on its
//! state extrapolated from a late BSM; and when to give the formation up (the
//! reference lost, or on another plan).

use shared::fleet::VehicleParams;
use shared::msg::{Bsm, Command, Mode, ModeReason, PlanEntry, Role, Sensed};

use super::{
    APPROACH_DECEL_MPS2, CoopController, EXTRAPOLATION_LIMIT_S, Follow, GAMMA, K_CONSENSUS,
    LANE_CHANGE_ROOM_M, PLAN_MISMATCH_S, PLAN_SETTLE_S, RADAR_ASSOCIATION_S, RADAR_MATCH_M,
    REFERENCE_TIMEOUT_S,
};
use crate::inbox::Inbox;

impl CoopController {
    /// A string leader's or follower's acceleration by Eq. 22 on its reference (its
    /// BSM, the radar's measurement, or its extrapolation), or the command it drives
    /// by instead (ACC, when the reference is lost or on another plan).
    pub(super) fn follow_reference(
        &mut self,
        s: &Sensed,
        inbox: &Inbox,
        plan: &PlanEntry,
        cmd: &mut Command,
    ) -> Follow {
        let a = match inbox.bsm_of(plan.predecessor_id) {
            // A formation needs one plan: under 3 s bursts a string leader still
            // on the old plan followed a cluster leader that, on the new one,
            // followed it. With no car of the pair driving its own profile,
            // both slowed past the line, one to a stand 44 m beyond it.
            Some(b) if self.follows_another_plan(s, plan, b) => {
                self.leader = None;
                return Follow::Instead(self.fallback(
                    s,
                    inbox,
                    Some(Mode::Acc),
                    ModeReason::PlanMismatch,
                ));
            }
            // A car nobody planned is between us and the reference (a human's):
            // Eq. 22 would close on the reference through it. The string breaks
            // here; ACC behind the car the radar sees, until it is the reference.
            Some(b) if self.unplanned_car_ahead(s, inbox, plan, b) => {
                self.leader = None;
                return Follow::Instead(self.fallback(
                    s,
                    inbox,
                    Some(Mode::Acc),
                    ModeReason::UnplannedCarAhead,
                ));
            }
            Some(b) if self.age_s(s, b) <= REFERENCE_TIMEOUT_S => self.consensus_accel(s, plan, b),
            // Late, but the car the radar sees ahead is the reference: Eq. 22
            // on the radar's measurement of it, which has no age (graceful
            // degradation of CACC to ACC at the planned headway, as in Ploeg,
            // Semsar-Kazerooni et al. 2015). Under 90 % loss a follower was
            // late on most ticks, and as sensor ACC at the 2 s Ego-EAD
            // headway its string crossed at 8 m/s where the baseline's did
            // at 11: fewer cars through the green than Ego-EAD.
            Some(b) if let Some(r) = self.radar_reference(s, plan, b) => {
                cmd.mode = Mode::RadarConsensus as u8;
                cmd.reason = ModeReason::ReferenceStale as u8;
                self.consensus_accel(s, plan, &r)
            }
            Some(b) if self.age_s(s, b) <= EXTRAPOLATION_LIMIT_S => {
                cmd.mode = Mode::Extrapolating as u8;
                cmd.reason = ModeReason::ReferenceStale as u8;
                let now = extrapolated(b, self.age_s(s, b), s.k);
                self.consensus_accel(s, plan, &now)
            }
            // Never heard (V2V down), or too long ago to be recognised:
            // with nothing to tell it apart, the car the radar sees ahead in
            // the planned lane is taken for the predecessor. (As sensor ACC
            // at the Ego-EAD headway instead, with V2V down, the strings
            // crossed slower than Ego-EAD's.)
            last if let Some(r) = self.radar_reference_unheard(s, plan, last) => {
                cmd.mode = Mode::RadarConsensus as u8;
                cmd.reason = ModeReason::ReferenceLost as u8;
                self.consensus_accel(s, plan, &r)
            }
            // Nothing heard from the reference, and no car ahead to follow
            // (or not the reference): sensor-based ACC until it is heard
            // again.
            _ if s.k > 0 => {
                return Follow::Instead(self.fallback(
                    s,
                    inbox,
                    Some(Mode::Acc),
                    ModeReason::ReferenceLost,
                ));
            }
            _ => 0.0,
        };
        Follow::Accel(a)
    }

    /// Whether the reference's BSM, sent `PLAN_SETTLE_S` or more after we first heard
    /// our plan (time for it to reach both), announces a planned arrival more than
    /// `PLAN_MISMATCH_S` off the one our entry gives it: one of us follows another plan.
    fn follows_another_plan(&self, s: &Sensed, plan: &PlanEntry, b: &Bsm) -> bool {
        let settle_k = (PLAN_SETTLE_S / self.step_s).round() as u64;
        let settled = self
            .plan_heard
            .is_some_and(|(id, k)| id == plan.plan_id && b.k >= k + settle_k);
        // An arrival at another signal (the reference crossed ours and plans the next
        // one) says nothing of our plan.
        settled
            && b.arrival_intersection_id == plan.intersection_id
            && b.planned_arrival_s.is_finite()
            && plan.predecessor_arrival_s.is_finite()
            && (b.planned_arrival_s - plan.predecessor_arrival_s).abs() > PLAN_MISMATCH_S
            && self.age_s(s, b) <= EXTRAPOLATION_LIMIT_S
    }

    /// Whether the radar's car ahead in our lane is nearer than the reference's rear
    /// (extrapolated from its fresh BSM) by more than the radar match allows, and is
    /// no car the plan holds (`radar_car_is_unplanned`). Only for a follower behind
    /// its reference in our lane, neither of us changing lanes. A planned car between
    /// us (one the plan moves to another lane, as the paper's first plan does) is
    /// none.
    pub(super) fn unplanned_car_ahead(
        &self,
        s: &Sensed,
        inbox: &Inbox,
        plan: &PlanEntry,
        reference: &Bsm,
    ) -> bool {
        if !behind_in_lane(plan)
            || reference.lane != s.lane
            || reference.changing_lane == 1
            || s.changing_lane == 1
            || s.has_lead == 0
            || !s.gap_m.is_finite()
        {
            return false;
        }
        let radar_rear = s.x_front_m + s.gap_m;
        // The radar sees the reference (or, given its match, cannot tell).
        if self
            .rear_offset_m(s, reference, REFERENCE_TIMEOUT_S)
            .is_none_or(|rear| rear - radar_rear <= self.match_m(s, reference))
        {
            return false;
        }
        self.radar_car_is_unplanned(s, inbox, Some(plan))
    }

    /// Whether the radar's car ahead is one no plan holds: no BSM heard within
    /// `RADAR_ASSOCIATION_S` puts a car where the radar sees its rear (a legacy car
    /// has no radio), or the one that does announces no planned arrival once our
    /// plan has settled (a connected car a human drives; before that, a car's BSMs
    /// may not carry the plan yet). False without a car ahead, and while no car is
    /// heard at all (V2V down: then every car is unheard, and the radar's car is
    /// taken for the reference, `radar_reference_unheard`).
    pub(super) fn radar_car_is_unplanned(
        &self,
        s: &Sensed,
        inbox: &Inbox,
        plan: Option<&PlanEntry>,
    ) -> bool {
        if s.has_lead == 0 || !s.gap_m.is_finite() || !self.hears_the_road(s, inbox) {
            return false;
        }
        let radar_rear = s.x_front_m + s.gap_m;
        let settle_k = (PLAN_SETTLE_S / self.step_s).round() as u64;
        let settled = plan.is_some_and(|plan| {
            self.plan_heard
                .is_some_and(|(id, k)| id == plan.plan_id && s.k >= k + settle_k)
        });
        let planned_there = inbox.bsms().iter().any(|b| {
            b.id != s.id
                && self
                    .rear_offset_m(s, b, RADAR_ASSOCIATION_S)
                    .is_some_and(|rear| (rear - radar_rear).abs() <= self.match_m(s, b))
                && (b.planned_arrival_s.is_finite() || !settled)
        });
        !planned_there
    }

    /// Where a car's rear bumper is now by its BSM (extrapolated over its age),
    /// taking its antenna as far from its front as ours; None when the BSM is older
    /// than `max_age_s` or carries no position.
    fn rear_offset_m(&self, s: &Sensed, b: &Bsm, max_age_s: f64) -> Option<f64> {
        let age = self.age_s(s, b);
        if age > max_age_s || !b.x_m.is_finite() || !b.speed_mps.is_finite() {
            return None;
        }
        let l_jr = (b.length_m - self.params.antenna_to_front_m).max(0.0);
        Some(extrapolated(b, age, s.k).x_m - l_jr)
    }

    /// How far a BSM's rear may lie from the radar's and still be the same car: the
    /// radar match, and what braking or accelerating hard since it was sent moves it.
    fn match_m(&self, s: &Sensed, b: &Bsm) -> f64 {
        let p = &self.params;
        let age = self.age_s(s, b);
        RADAR_MATCH_M + 0.5 * p.a_max_mps2.max(p.d_max_mps2) * age * age
    }

    /// The reference as the radar measures it, when the car ahead in our lane is the
    /// reference: a follower whose predecessor was last heard in our lane (not
    /// changing lanes) within `RADAR_ASSOCIATION_S`, and whose rear bumper, extrapolated
    /// from that BSM, lies within what braking or accelerating hard since could have
    /// moved it of the rear bumper the radar sees. A string leader's reference drives
    /// in another lane: no radar sees it.
    fn radar_reference(&self, s: &Sensed, plan: &PlanEntry, last: &Bsm) -> Option<Bsm> {
        let p = &self.params;
        let age = self.age_s(s, last);
        // (A radar reading without a car ahead gives None in `radar_measured`.)
        if !behind_in_lane(plan)
            || last.lane != s.lane
            || last.changing_lane == 1
            || s.changing_lane == 1
            || age > RADAR_ASSOCIATION_S
            || !last.x_m.is_finite()
            || !last.speed_mps.is_finite()
        {
            return None;
        }
        // Antenna to rear of the reference, as `consensus_accel` takes it.
        let l_jr = (last.length_m - p.antenna_to_front_m).max(0.0);
        let heard_rear = extrapolated(last, age, s.k).x_m - l_jr;
        let radar_rear = s.x_front_m + s.gap_m;
        let tolerance = RADAR_MATCH_M + 0.5 * p.a_max_mps2.max(p.d_max_mps2) * age * age;
        if (heard_rear - radar_rear).abs() > tolerance {
            return None;
        }
        radar_measured(s, p, last)
    }

    /// The radar's car ahead as the reference of a follower that has not heard its
    /// predecessor (`last` None) or not for longer than `RADAR_ASSOCIATION_S`,
    /// taken to be a car like ours.
    fn radar_reference_unheard(
        &self,
        s: &Sensed,
        plan: &PlanEntry,
        last: Option<&Bsm>,
    ) -> Option<Bsm> {
        let p = &self.params;
        if last.is_some_and(|b| self.age_s(s, b) <= RADAR_ASSOCIATION_S)
            || !behind_in_lane(plan)
            || s.changing_lane == 1
            || s.lane != plan.lane
        {
            return None;
        }
        let template = Bsm {
            k: s.k,
            id: plan.predecessor_id,
            lane: s.lane,
            changing_lane: 0,
            length_m: p.length_m(),
            x_m: s.x_front_m,
            speed_mps: s.speed_mps,
            accel_mps2: 0.0,
            ..last.copied().unwrap_or_default()
        };
        radar_measured(s, p, &template)
    }

    /// Eq. 22 against the reference car's BSM (its last, or that extrapolated).
    ///
    /// In equilibrium Eq. 22 holds the gap `d_g = v_j (t_g + tau)` behind the
    /// reference's position as its BSM reported it, `age` ago, so the headway at the
    /// line is `t_g + (l_f + l_r) / v_j + tau + age`. We choose t_g so that this is the
    /// planned headway t_h (paper-notes 6).
    pub(super) fn consensus_accel(&self, s: &Sensed, plan: &PlanEntry, j: &Bsm) -> f64 {
        let p = &self.params;
        let x_i = s.x_front_m - p.antenna_to_front_m;
        let age = (s.k.saturating_sub(j.k)) as f64 * self.step_s;
        let tau = age + p.actuator_delay_s;
        let v_j = j.speed_mps;
        let t_h = plan.planned_arrival_s - plan.predecessor_arrival_s;
        // The reference is the car ahead in our lane, except for the first car of a
        // lane, whose reference is the cluster leader on another lane.
        let behind_in_lane = behind_in_lane(plan);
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
}

/// Whether the plan's reference drives ahead in our lane: a follower's, or a string
/// leader's past the first car of its lane. (The first car of a lane follows the
/// cluster leader on another lane.)
fn behind_in_lane(plan: &PlanEntry) -> bool {
    plan.role == Role::Follower as u8 || plan.seq > 1
}

/// `reference` as the radar measures it now: its rear bumper at the radar gap, its
/// speed and acceleration the radar's (the rest of its last BSM kept); None without
/// a car ahead.
pub(super) fn radar_measured(s: &Sensed, p: &VehicleParams, reference: &Bsm) -> Option<Bsm> {
    if s.has_lead != 1 || !s.gap_m.is_finite() || !s.rel_speed_mps.is_finite() {
        return None;
    }
    // Antenna to rear, as `consensus_accel` takes it.
    let l_jr = (reference.length_m - p.antenna_to_front_m).max(0.0);
    Some(Bsm {
        k: s.k,
        x_m: s.x_front_m + s.gap_m + l_jr,
        speed_mps: (s.speed_mps + s.rel_speed_mps).max(0.0),
        accel_mps2: if s.lead_accel_mps2.is_finite() {
            s.lead_accel_mps2
        } else {
            0.0
        },
        ..*reference
    })
}

/// The reference's state `age_s` after its BSM, at its reported acceleration (no
/// reversing), stamped as if sent at tick `now_k`.
pub(super) fn extrapolated(b: &Bsm, age_s: f64, now_k: u64) -> Bsm {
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
