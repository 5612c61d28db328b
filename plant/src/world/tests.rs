//! The world's physics and referee against hand-worked cases.

use super::*;

fn cmds(world: &World, accel: f64) -> Vec<Command> {
    world
        .cars
        .iter()
        .map(|c| Command {
            id: c.id,
            target_lane: c.lane as u8,
            accel_mps2: accel,
            ..Command::default()
        })
        .collect()
}

#[test]
fn cruising_car_crosses_at_distance_over_speed() {
    let fleet = Fleet::paper();
    let mut w = World::new(&fleet, 0.01);
    let mut ev = Vec::new();
    let c = cmds(&w, 0.0);
    for k in 0..3000 {
        w.step(k, &c, &mut ev);
    }
    // Car 1: 300 m at 13.41 m/s -> 22.37 s, in red: a violation.
    let cross = ev
        .iter()
        .find_map(|e| match e.kind {
            EventKind::Crossing { t_s, .. } if e.car == 1 => Some(t_s),
            _ => None,
        })
        .expect("car 1 crosses");
    assert!((cross - 300.0 / 13.41).abs() < 1e-6, "{cross}");
    assert!(
        ev.iter()
            .any(|e| e.car == 1 && matches!(e.kind, EventKind::RedLightViolation { .. }))
    );
}

#[test]
fn actuator_delay_and_bounds_hold() {
    let fleet = Fleet::paper();
    let mut w = World::new(&fleet, 0.01);
    let mut ev = Vec::new();
    let c = cmds(&w, 10.0);
    let delay = (fleet.defaults.actuator_delay_s / 0.01).round() as u64;
    for k in 0..delay {
        w.step(k, &c, &mut ev);
        assert_eq!(w.cars[0].accel_mps2, 0.0, "delayed at tick {k}");
    }
    let mut last = 0.0;
    for k in delay..delay + 500 {
        w.step(k, &c, &mut ev);
        let a = w.cars[0].accel_mps2;
        assert!(a <= fleet.defaults.a_max_mps2 + 1e-9);
        assert!((a - last) <= fleet.defaults.jerk_max_mps3 * 0.01 + 1e-9);
        last = a;
    }
}

#[test]
fn rear_end_contact_is_one_collision() {
    let mut fleet = Fleet::paper();
    fleet.cars.truncate(2);
    fleet.cars[0].lane = 0;
    fleet.cars[1].lane = 0;
    fleet.cars[0].distance_m = 100.0;
    fleet.cars[0].speed_mps = 0.0;
    fleet.cars[1].distance_m = 120.0;
    fleet.cars[1].speed_mps = 15.0;
    let mut w = World::new(&fleet, 0.01);
    let mut ev = Vec::new();
    let mut c = cmds(&w, 0.0);
    c[0].accel_mps2 = -1.0;
    // The gap of 15 m closes at 15 m/s: contact after 1 s.
    for k in 0..101 {
        w.step(k, &c, &mut ev);
    }
    let s = w.sensed(1, 101);
    assert_eq!(s.has_lead, 1);
    assert!(s.gap_m < 0.0, "radar sees the overlap: {}", s.gap_m);
    // The cars stay in contact (the rear one drives through): still one collision.
    for k in 101..400 {
        w.step(k, &c, &mut ev);
    }
    let n = ev
        .iter()
        .filter(|e| matches!(e.kind, EventKind::Collision { .. }))
        .count();
    assert_eq!(n, 1, "{ev:?}");
}

#[test]
fn lane_change_keeps_speed_and_occupies_both_lanes() {
    let mut fleet = Fleet::paper();
    fleet.cars.truncate(2);
    fleet.cars[0].lane = 0;
    fleet.cars[0].distance_m = 200.0;
    fleet.cars[1].lane = 1;
    fleet.cars[1].distance_m = 230.0;
    let mut w = World::new(&fleet, 0.01);
    let mut ev = Vec::new();
    let mut c = cmds(&w, 1.0);
    c[0].target_lane = 1;
    let v0 = w.cars[0].speed_mps;
    w.step(0, &c, &mut ev);
    assert!(w.cars[0].changing_lane());
    for k in 1..100 {
        w.step(k, &c, &mut ev);
    }
    assert_eq!(w.cars[0].speed_mps, v0);
    // Car 1 (lane b, behind) sees car 0 while it moves into lane b.
    assert_eq!(w.sensed(1, 100).has_lead, 1);
    for k in 100..400 {
        w.step(k, &c, &mut ev);
    }
    assert!(!w.cars[0].changing_lane());
    assert!(
        ev.iter()
            .any(|e| matches!(e.kind, EventKind::LaneChangeDone { lane: 1 }))
    );
}

/// A car entering later is not on the road before its time, enters on the tick of
/// its entry time, and waits (and says how long) while its entry spot is taken.
#[test]
fn a_later_car_enters_on_its_tick_and_waits_for_a_clear_spot() {
    let mut fleet = Fleet::paper();
    fleet.cars.truncate(2);
    let (lane, distance_m) = (fleet.cars[0].lane, fleet.cars[0].distance_m);
    // Car 2 enters at 0.5 s where car 1 stands: it waits until car 1 has moved on.
    fleet.cars[1].lane = lane;
    fleet.cars[1].distance_m = distance_m;
    fleet.cars[1].enter_s = 0.505;
    fleet.cars[0].speed_mps = 0.0;
    let mut w = World::new(&fleet, 0.01);
    assert!(!w.cars[1].on_road() && !w.all_finished());
    assert!(!w.entry_clear(1), "car 1 stands on its spot");
    w.set_ready(1);
    let mut ev = Vec::new();
    let mut entered = None;
    for k in 0..2000 {
        // Car 1 stands for 1 s, then drives off; car 2 holds its speed.
        let mut c = cmds(&w, 0.0);
        c[0].accel_mps2 = if k < 100 { 0.0 } else { 2.0 };
        ev.clear();
        w.step(k, &c, &mut ev);
        if let Some(e) = ev
            .iter()
            .find(|e| matches!(e.kind, EventKind::Entered { .. }))
        {
            entered = Some(e.clone());
            break;
        }
        assert!(!w.cars[1].on_road(), "tick {k}");
    }
    let e = entered.expect("car 2 entered");
    let EventKind::Entered { delay_s } = e.kind else {
        unreachable!()
    };
    assert_eq!(e.car, 2);
    assert!(delay_s > 0.5, "waited behind car 1: {delay_s}");
    // It entered on a tick, its delay counted from its entry time's tick (0.51 s).
    assert!(((e.k + 1) as f64 * 0.01 - 0.51 - delay_s).abs() < 1e-9);
    let gap = w.cars[0].rear_m() - w.cars[1].x_front_m;
    let need = entry_gap_m(&w.cars[1], &w.cars[0]);
    assert!(need >= w.cars[1].params.d_safe_m + w.cars[1].speed_mps * ENTRY_GAP_S);
    assert!(
        gap >= need - 1e-9,
        "entered with {gap} m to car 1, needs {need}"
    );

    // Alone on the road it enters on the tick of its entry time, no delay.
    let mut fleet = Fleet::paper();
    fleet.cars.truncate(1);
    fleet.cars[0].enter_s = 0.3;
    let mut w = World::new(&fleet, 0.01);
    let mut ev = Vec::new();
    for k in 0..40 {
        // Its process is ready from tick 20 on: not before, it could not enter.
        if k == 20 {
            w.set_ready(0);
        }
        w.step(k, &cmds(&w, 0.0), &mut ev);
        let on = w.cars[0].on_road();
        assert_eq!(on, k + 1 >= 30, "tick {k}");
    }
    // A car whose process is not ready never enters, its spot clear or not.
    let mut w = World::new(&fleet, 0.01);
    for k in 0..100 {
        w.step(k, &cmds(&w, 0.0), &mut ev);
        assert!(!w.cars[0].on_road() && w.entry_clear(0));
    }
    assert!(
        ev.iter()
            .any(|e| e.kind == EventKind::Entered { delay_s: 0.0 })
    );
}
