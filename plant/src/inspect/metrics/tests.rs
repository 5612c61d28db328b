use super::*;
use shared::msg::Sensed;

/// The fast path reads what serde reads, on what the recorder writes.
#[test]
fn the_sensed_scan_agrees_with_serde() {
    let mut s = Sensed {
        k: 12,
        lane: 1,
        finished: 0,
        has_lead: 1,
        speed_mps: 12.345678901234567,
        accel_mps2: -0.5,
        gap_m: f64::NAN,
        ..Sensed::default()
    };
    for gap in [f64::NAN, 7.25, 1e-7] {
        s.gap_m = gap;
        let json = serde_json::to_vec(&s).unwrap();
        let by_serde: SensedFields = serde_json::from_slice(&json).unwrap();
        assert_eq!(SensedFields::scan(&json), Some(by_serde));
    }
    // Anything else falls back to serde.
    assert_eq!(SensedFields::scan(br#"{"lane": 1}"#), None);
    assert_eq!(SensedFields::scan(b"garbage"), None);
}

/// SUMO's `waitingTime` and `timeLoss`, accumulated per step: 10 s at half the ideal
/// speed lose 5 s, 4 s standing wait 4 s and lose 4 s.
#[test]
fn waiting_and_time_loss_are_summed_as_sumo_does() {
    let fleet = Fleet::paper();
    let class = EmissionClass::by_name(&fleet.defaults.emission_class).unwrap();
    let mut a = Acc::default();
    let ideal = fleet.road.speed_limit_mps;
    let step_s = 0.01;
    let at = |speed: f64| SensedFields {
        lane: 0,
        finished: 0,
        has_lead: 0,
        x_front_m: Some(0.0),
        speed_mps: Some(speed),
        accel_mps2: Some(0.0),
        gap_m: None,
    };
    for _ in 0..1000 {
        sensed(
            &mut a,
            &at(ideal / 2.0),
            &fleet.defaults,
            &class,
            (step_s, ideal),
        );
    }
    for _ in 0..400 {
        sensed(&mut a, &at(0.0), &fleet.defaults, &class, (step_s, ideal));
    }
    for _ in 0..100 {
        sensed(
            &mut a,
            &at(ideal * 1.1),
            &fleet.defaults,
            &class,
            (step_s, ideal),
        );
    }
    assert!((a.waiting_s - 4.0).abs() < 1e-9, "{}", a.waiting_s);
    assert!((a.time_loss_s - 9.0).abs() < 1e-9, "{}", a.time_loss_s);
}
