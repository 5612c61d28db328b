//! Unit tests of Coop-EAD among cars no plan holds (issue 16): a string breaks behind
//! a human car and re-forms.

use super::tests::{mode_of, reference_bsm, scene};
use super::*;

const STEP: f64 = 0.01;

/// Where the reference is: its rear 20 m ahead of our front.
const X_REF: f64 = 300.0 - 100.0 + 20.0 + 3.0;

/// A follower at tick `k` whose radar sees a car 8 m ahead, its reference's BSM and
/// `others` in its inbox.
fn follower_behind_a_car(k: u64, others: &[Bsm]) -> (CoopController, Sensed, Inbox) {
    let (c, mut s, mut inbox) = scene(k, Role::Follower);
    inbox.put_bsm(reference_bsm(k - 1, X_REF));
    for b in others {
        inbox.put_bsm(*b);
    }
    s.has_lead = 1;
    s.gap_m = 8.0;
    s.rel_speed_mps = 0.0;
    s.lead_accel_mps2 = 0.0;
    (c, s, inbox)
}

/// The string holds: consensus or the gap law, nominal.
fn assert_nominal(cmd: &Command) {
    assert!(
        matches!(
            mode_of(cmd),
            (Mode::Consensus | Mode::GapControl, ModeReason::Nominal)
        ),
        "{cmd:?}"
    );
}

/// A car the radar sees between a follower and its reference, that no BSM tells of
/// (a legacy car), breaks the string: ACC behind it, reason `unplanned_car_ahead`.
/// A car there that BSMs announce with a planned arrival is a planned car (one the
/// plan moves to another lane): no break. A connected car with no planned arrival
/// (a human's) breaks the string once the plan has settled. When the radar's car
/// ahead is the reference again, the string re-forms.
#[test]
fn a_string_breaks_behind_a_car_nobody_planned_and_re_forms() {
    let k = 1000;
    let (mut c, s, inbox) = follower_behind_a_car(k, &[]);
    let cmd = c.step(&s, &inbox);
    assert_eq!(mode_of(&cmd), (Mode::Acc, ModeReason::UnplannedCarAhead));

    // The car between sends BSMs with a planned arrival: it is in the plan.
    let planned = Bsm {
        id: 7,
        x_m: 300.0 - 100.0 + 8.0 + 3.0,
        planned_arrival_s: k as f64 * STEP + 7.0,
        ..reference_bsm(k - 1, 0.0)
    };
    let (mut c, s, inbox) = follower_behind_a_car(k, &[planned]);
    // (The radar layers may cap the law, still nominal.)
    assert_nominal(&c.step(&s, &inbox));

    // A connected car a human drives: heard, but with no planned arrival. Not a
    // break while the plan is new (a car's first BSMs after a plan may not carry
    // it yet); a break once the plan has settled.
    let human = Bsm {
        planned_arrival_s: f64::NAN,
        ..planned
    };
    let (mut c, s, mut inbox) = follower_behind_a_car(k, &[human]);
    assert_nominal(&c.step(&s, &inbox));
    let later = k + (PLAN_SETTLE_S / STEP) as u64 + 1;
    let mut s_later = Sensed {
        k: later,
        t_s: later as f64 * STEP,
        ..s
    };
    inbox.put_bsm(Bsm {
        k: later - 1,
        ..human
    });
    inbox.put_bsm(reference_bsm(later - 1, X_REF));
    let cmd = c.step(&s_later, &inbox);
    assert_eq!(mode_of(&cmd), (Mode::Acc, ModeReason::UnplannedCarAhead));

    // The human car gone from between us: the radar sees the reference, and the
    // string re-forms.
    s_later.gap_m = 20.0;
    assert_nominal(&c.step(&s_later, &inbox));
}
