//! Unit tests of `coop`.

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
            let a =
                -K_CONSENSUS * (xf - xj + spacing(vj) - vj * tau) - GAMMA * K_CONSENSUS * (vf - vj);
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
pub(super) fn scene(k: u64, role: Role) -> (CoopController, Sensed, Inbox) {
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

/// Car 1's BSM sent at `sent_k`, announcing the arrival the scene's plan gives it
/// (`scene` at tick 1000: 8 s on).
pub(super) fn reference_bsm(sent_k: u64, x_m: f64) -> Bsm {
    Bsm {
        k: sent_k,
        id: 1,
        msg_cnt: sent_k as u32 + 1,
        x_m,
        speed_mps: 12.0,
        accel_mps2: -1.0,
        length_m: 5.0,
        planned_arrival_s: 1000.0 * STEP + 8.0,
        ..Bsm::default()
    }
}

/// A fresh BSM from a car far ahead in our own lane: the radio is hearing the road
/// (a lane change needs that; see `a_deaf_radio_changes_no_lane`).
fn hear_the_road(inbox: &mut Inbox, k: u64) {
    inbox.put_bsm(Bsm {
        k: k.saturating_sub(1),
        id: 9,
        msg_cnt: 1,
        lane: 0,
        x_m: 2_000.0,
        speed_mps: 12.0,
        length_m: 5.0,
        ..Bsm::default()
    });
}

pub(super) fn mode_of(c: &Command) -> (Mode, ModeReason) {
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
    assert!(!c.lane_change_is_safe(&s, 1, &inbox), "a deaf radio");
    hear_the_road(&mut inbox, k);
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
        hear_the_road(&mut inbox, k);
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

/// Hearing no car at all lately is a deaf radio (V2V down, a burst), not an empty
/// lane: no lane change on it, even with the blind spot clear; the car drives on in
/// its own lane as Ego-EAD. (Under V2V down a car once changed in front of one
/// closing at 7.7 m/s from beyond the blind-spot sensor's reach, which came to
/// 0.58 m; and cars waiting for a gap they could not judge stood at the line.)
#[test]
fn a_deaf_radio_changes_no_lane() {
    let k = 1000;
    let (mut c, s, mut inbox) = scene(k, Role::Follower);
    let mut plan = inbox.plan.unwrap();
    plan.lane = 1;
    inbox.put_plan(2, plan);
    let cmd = c.step(&s, &inbox);
    assert_eq!(cmd.reason, ModeReason::V2vSilent as u8, "{cmd:?}");
    assert_eq!(cmd.target_lane, 0, "{cmd:?}");
    hear_the_road(&mut inbox, k);
    let cmd = c.step(&s, &inbox);
    assert_eq!(Mode::from_u8(cmd.mode), Some(Mode::LaneChange), "{cmd:?}");
    assert_eq!(cmd.target_lane, 1);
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
        hear_the_road(&mut inbox, k);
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
        let closing =
            e_x.signum() * (e_x.abs() / GAMMA).min((2.0 * APPROACH_DECEL_MPS2 * e_x.abs()).sqrt());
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

/// What the follower hears of its reference in `acc_fallback_keeps_a_larger_gap_than_consensus`.
#[derive(Clone, Copy, PartialEq)]
enum Heard {
    /// Every tick.
    Always,
    /// Never (V2V down): the radar's car ahead is taken for it.
    Never,
    /// 2 s late, 60 m ahead of the radar's car: that car is not the reference.
    Elsewhere,
}

/// The fallback keeps a larger headway than consensus. The same car is behind the
/// same reference (12 m/s, 10 m bumper gap, both at 12 m/s), for 15 s of simple
/// kinematics with the plant's actuator (its delay, jerk and acceleration bounds).
/// When it hears the reference every tick, the consensus law closes to the 1 s
/// string, a gap of v t_h - (l_f + l_r) = 7 m; so it does on the radar's measurement
/// when it never hears it. When what it heard last puts the reference elsewhere, ACC
/// at the Ego-EAD headway brakes at once and only opens the gap.
#[test]
fn acc_fallback_keeps_a_larger_gap_than_consensus() {
    let k0 = 1000;
    let v_ref = 12.0;
    let g0 = 10.0;
    // (first commanded acceleration, smallest gap, last gap)
    let follow = |heard: Heard| -> (f64, f64, f64) {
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
            match heard {
                // Its BSM of the last tick (antenna 3 m behind its front).
                Heard::Always => inbox.put_bsm(Bsm {
                    accel_mps2: 0.0,
                    ..reference_bsm(k - 1, ref_front - v_ref * STEP - 3.0)
                }),
                Heard::Elsewhere => inbox.put_bsm(Bsm {
                    accel_mps2: 0.0,
                    ..reference_bsm(k - 200, ref_front + 60.0 - 2.0 * v_ref - 3.0)
                }),
                Heard::Never => {}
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
            match heard {
                // The radar layers may override the law (still nominal).
                Heard::Always => assert!(
                    matches!(mode, Mode::Consensus | Mode::GapControl)
                        && reason == ModeReason::Nominal,
                    "tick {n}: {cmd:?}"
                ),
                Heard::Never => assert!(
                    matches!(mode, Mode::RadarConsensus | Mode::GapControl)
                        && reason == ModeReason::ReferenceLost,
                    "tick {n}: {cmd:?}"
                ),
                Heard::Elsewhere => assert_eq!(
                    (mode, reason),
                    (Mode::Acc, ModeReason::ReferenceLost),
                    "tick {n}: {cmd:?}"
                ),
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
    let (cons_first, cons_min, cons_last) = follow(Heard::Always);
    let (acc_first, acc_min, acc_last) = follow(Heard::Elsewhere);
    let (radar_first, radar_min, radar_last) = follow(Heard::Never);
    // On the radar the law does what it does on the BSMs, without their age.
    assert!(radar_first > 0.5, "radar {radar_first} m/s^2");
    assert!((radar_last - 7.0).abs() < 0.2, "radar gap {radar_last} m");
    assert!(radar_min > 6.5, "radar min gap {radar_min} m");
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

/// A follower whose reference's BSM is late follows the car its radar sees ahead
/// when that car is where the late BSM puts the reference; not when it is elsewhere.
#[test]
fn a_late_reference_is_followed_on_the_radar_when_the_radar_sees_it() {
    let k = 1000;
    // The reference 20 m ahead (front), its BSM 0.6 s old: antenna 3 m behind its
    // front, where it was then at 12 m/s and -1 m/s^2.
    let (mut c, s, mut inbox) = scene(k, Role::Follower);
    let x_now = 300.0 - 100.0 + 20.0 - 3.0;
    let x_then = x_now - (12.0 * 0.6 - 0.5 * 0.36);
    inbox.put_bsm(reference_bsm(k - 60, x_then));
    let radar = |gap_m: f64| Sensed {
        has_lead: 1,
        gap_m,
        rel_speed_mps: -0.6,
        lead_accel_mps2: -1.0,
        ..s
    };
    // Its rear bumper 15 m ahead: the radar sees the reference.
    let cmd = c.step(&radar(15.0), &inbox);
    assert_eq!(
        mode_of(&cmd),
        (Mode::RadarConsensus, ModeReason::ReferenceStale)
    );
    let plan = inbox.plan.unwrap();
    let measured = Bsm {
        k,
        x_m: 300.0 - 100.0 + 15.0 + 2.0,
        speed_mps: 11.4,
        accel_mps2: -1.0,
        ..reference_bsm(k - 60, x_then)
    };
    let want = c.consensus_accel(&radar(15.0), &plan, &measured);
    assert!(cmd.accel_mps2 <= want + 1e-12, "{cmd:?} {want}");
    // A car 6 m ahead is not it (the reference cannot have come 9 m closer in 0.6 s):
    // Eq. 22 on the extrapolated BSM.
    // (The radar layers may override the law: gap_control, same reason.)
    let cmd = c.step(&radar(6.0), &inbox);
    let (mode, reason) = mode_of(&cmd);
    assert!(
        matches!(mode, Mode::Extrapolating | Mode::GapControl)
            && reason == ModeReason::ReferenceStale,
        "{cmd:?}"
    );
}

/// A cluster leader without SPaT drives on when its camera shows the green, as the
/// head of a queue departs; on red it brakes for the line.
#[test]
fn a_leader_without_spat_goes_on_a_green_its_camera_sees() {
    let k = 1000;
    let (mut c, s, mut inbox) = scene(k, Role::ClusterLeader);
    inbox.spat = Some(Spat {
        k: k - 250,
        ..inbox.spat.unwrap()
    });
    // Its cruise speed is what it first drove at (12 m/s).
    c.step(&s, &inbox);
    // Its planned green has begun.
    let mut e = inbox.plan.unwrap();
    e.green_start_s = s.t_s - 1.0;
    inbox.plan = Some(e);
    let near = Sensed {
        x_front_m: 300.0 - 30.0,
        speed_mps: 6.0,
        ..s
    };
    let green = Sensed {
        signal_seen: PhaseState::Green.code(),
        ..near
    };
    let cmd = c.step(&green, &inbox);
    assert_eq!(mode_of(&cmd), (Mode::EcoApproach, ModeReason::SpatLost));
    assert!(cmd.accel_mps2 > 0.5, "{cmd:?}");
    let red = Sensed {
        signal_seen: PhaseState::Red.code(),
        ..near
    };
    let cmd = c.step(&red, &inbox);
    assert_eq!(mode_of(&cmd), (Mode::StopAtLine, ModeReason::SpatLost));
    assert!(cmd.accel_mps2 <= 0.0, "{cmd:?}");
}

/// A reference whose BSM, sent well after we heard our plan, announces another arrival
/// than our plan gives it follows another plan: no formation on it (ACC, reason
/// plan_mismatch). Within the tolerance, or just after we heard the plan (the
/// reference may not have heard it yet), it is followed.
#[test]
fn a_reference_on_another_plan_is_not_followed() {
    let k = 1000;
    let x_ref = 300.0 - 100.0 + 20.0 - 3.0;
    // Our plan heard at k; the reference's BSM sent at `sent_k`, announcing `off_s`
    // later than planned, heard the tick after.
    let reason = |off_s: f64, sent_k: u64| {
        let (mut c, s, mut inbox) = scene(k, Role::Follower);
        c.step(&s, &inbox);
        inbox.put_bsm(Bsm {
            planned_arrival_s: 1000.0 * STEP + 8.0 + off_s,
            ..reference_bsm(sent_k, x_ref + 12.0)
        });
        let now = Sensed {
            k: sent_k + 1,
            t_s: (sent_k + 1) as f64 * STEP,
            ..s
        };
        mode_of(&c.step(&now, &inbox))
    };
    assert_eq!(reason(0.5, k + 99), (Mode::Acc, ModeReason::PlanMismatch));
    assert_eq!(reason(-0.5, k + 99), (Mode::Acc, ModeReason::PlanMismatch));
    assert_eq!(reason(0.2, k + 99).1, ModeReason::Nominal);
    assert_eq!(reason(0.5, k + 10).1, ModeReason::Nominal);
}
