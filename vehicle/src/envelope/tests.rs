use super::*;
use shared::msg::{MovementEvent, SPAT_EVENTS};

fn params() -> VehicleParams {
    Fleet::paper().defaults
}

fn map() -> OnboardMap {
    OnboardMap {
        stop_line_m: 0.0,
        speed_limit_mps: 17.88,
        yellow_s: 3.0,
    }
}

fn envelope() -> Envelope {
    Envelope::new(map(), params(), 0.01)
}

/// A car `d_m` before the line at `v_mps`, at tick `k`, its camera showing `seen`.
fn car(k: u64, d_m: f64, v_mps: f64, seen: Option<PhaseState>) -> Sensed {
    Sensed {
        k,
        t_s: k as f64 * 0.01,
        x_front_m: -d_m,
        speed_mps: v_mps,
        signal_seen: seen.map_or(0, PhaseState::code),
        gap_m: f64::NAN,
        rel_speed_mps: f64::NAN,
        lead_accel_mps2: f64::NAN,
        ..Sensed::default()
    }
}

/// A SPaT sent at tick `k`: red until `green_s`, green for 10 s, yellow 3 s.
fn spat(k: u64, green_s: f64) -> Spat {
    let mut events = [MovementEvent::default(); SPAT_EVENTS];
    let phases = [
        (PhaseState::Red, 0.0, green_s),
        (PhaseState::Green, green_s, green_s + 10.0),
        (PhaseState::Yellow, green_s + 10.0, green_s + 13.0),
    ];
    for (slot, (state, start, end)) in events.iter_mut().zip(phases) {
        *slot = MovementEvent {
            state: state.code(),
            start_s: start,
            min_end_s: end,
            max_end_s: end,
            ..MovementEvent::default()
        };
    }
    Spat {
        k,
        t_s: k as f64 * 0.01,
        events,
        ..Spat::default()
    }
}

fn inbox_with(s: Option<Spat>) -> Inbox {
    let mut inbox = Inbox::with_capacity(1);
    if let Some(s) = s {
        inbox.put_spat(s);
    }
    inbox
}

fn wanting(a: f64) -> Command {
    Command {
        accel_mps2: a,
        mode: Mode::Consensus as u8,
        ..Command::default()
    }
}

/// An actuator as the plant's: the command acts `actuator_delay_s` later, and the
/// acceleration moves towards it at the jerk bound, within its bounds.
struct Actuator {
    queue: std::collections::VecDeque<f64>,
    a: f64,
    step_da: f64,
    bounds: (f64, f64),
}

impl Actuator {
    fn new(p: &VehicleParams, dt: f64) -> Self {
        let delay_ticks = ((p.actuator_delay_s / dt).round() as usize).max(1);
        Self {
            queue: vec![0.0; delay_ticks].into(),
            a: 0.0,
            step_da: p.jerk_max_mps3 * dt,
            bounds: (-p.d_max_mps2, p.a_max_mps2),
        }
    }

    /// Send `cmd`; the acceleration of this step.
    fn apply(&mut self, cmd: f64) -> f64 {
        self.queue.push_back(cmd);
        let wanted = self.queue.pop_front().unwrap_or(0.0);
        let da = (wanted - self.a).clamp(-self.step_da, self.step_da);
        self.a = (self.a + da).clamp(self.bounds.0, self.bounds.1);
        self.a
    }
}

#[test]
fn stopping_distance_agrees_with_a_fine_simulation() {
    let p = params();
    for (v, a) in [
        (17.88, 0.0),
        (12.0, 1.5),
        (5.0, -1.0),
        (0.5, 2.0),
        (15.0, -3.5),
    ] {
        let (mut x, mut vv, mut aa, mut t) = (0.0, v, a, 0.0);
        let dt = 1e-5;
        while vv > 0.0 {
            if t >= p.actuator_delay_s {
                aa = (aa - p.jerk_max_mps3 * dt).max(-p.d_max_mps2);
            }
            x += vv * dt;
            vv += aa * dt;
            t += dt;
        }
        let closed = stopping_distance_m(v, a, &p);
        assert!((closed - x).abs() < 0.01, "v {v} a {a}: {closed} vs {x}");
    }
}

#[test]
fn nothing_heard_means_red_and_the_car_stays_able_to_stop() {
    let mut e = envelope();
    let inbox = inbox_with(None);
    // Far out: nothing to do yet.
    let mut cmd = wanting(1.0);
    e.apply(&car(0, 300.0, 15.0, None), &inbox, &mut cmd);
    assert_eq!((cmd.accel_mps2, cmd.mode), (1.0, Mode::Consensus as u8));
    // Near, at speed: brake, and say why.
    let s = car(0, 60.0, 15.0, None);
    assert_eq!(e.signal_proof(&s, &inbox, 60.0), SignalProof::Unproven);
    let mut cmd = wanting(1.0);
    e.apply(&s, &inbox, &mut cmd);
    assert!(cmd.accel_mps2 < 0.0, "{cmd:?}");
    assert_eq!(cmd.mode, Mode::StopAtLine as u8);
    assert_eq!(cmd.reason, ModeReason::SignalUnproven as u8);
    // Too close to stop: committed, left alone.
    let s = car(0, 20.0, 17.0, None);
    assert_eq!(e.signal_proof(&s, &inbox, 20.0), SignalProof::Committed);
}

#[test]
fn a_fresh_spat_proves_the_green_a_stale_or_contradicted_one_does_not() {
    let mut e = envelope();
    let d = 40.0;
    // Green from 5 s, heard at tick 100 (1 s).
    let inbox = inbox_with(Some(spat(100, 5.0)));
    // At 6 s the green is on (by a SPaT of 5.9 s): proven.
    let s = car(600, d, 12.0, Some(PhaseState::Green));
    assert_eq!(
        e.signal_proof(&s, &inbox_with(Some(spat(590, 5.0))), d),
        SignalProof::Spat { t_to_green_s: 0.0 }
    );
    // Without the camera in view, still proven by the SPaT.
    let s = car(250, 150.0, 12.0, None);
    assert!(matches!(
        e.signal_proof(&s, &inbox, 150.0),
        SignalProof::Spat { t_to_green_s } if (t_to_green_s - 2.5).abs() < 1e-9
    ));
    // Heard 2.5 s ago: stale, nothing proven (the camera is out of range).
    let s = car(350, 150.0, 12.0, None);
    assert_eq!(e.signal_proof(&s, &inbox, 150.0), SignalProof::Unproven);
    // The camera sees red where the SPaT announces green: contradicted.
    let s = car(300, d, 5.0, Some(PhaseState::Red));
    assert!(contradicts(
        &spat(100, 5.0),
        Some(PhaseState::Red),
        3.0 + 2.5,
        0.01
    ));
    assert_eq!(
        e.signal_proof(&s, &inbox, d),
        SignalProof::Spat { t_to_green_s: 2.0 }
    );
    let inbox = inbox_with(Some(spat(290, 1.0)));
    assert_eq!(e.signal_proof(&s, &inbox, d), SignalProof::Unproven);
}

#[test]
fn the_camera_proves_a_green_only_outside_the_dilemma_zone() {
    let mut e = envelope();
    let inbox = inbox_with(None);
    // 20 m at 12 m/s: it could not stop, but it reaches the line inside a yellow.
    let s = car(0, 20.0, 12.0, Some(PhaseState::Green));
    assert_eq!(e.signal_proof(&s, &inbox, 20.0), SignalProof::Camera);
    // 90 m: a yellow would find it able to stop.
    let s = car(0, 90.0, 12.0, Some(PhaseState::Green));
    assert_eq!(e.signal_proof(&s, &inbox, 90.0), SignalProof::Camera);
    // 47 m at 15 m/s: able to stop now, in the dilemma zone a moment later: brake.
    let s = car(0, 47.0, 15.0, Some(PhaseState::Green));
    assert_eq!(e.signal_proof(&s, &inbox, 47.0), SignalProof::Unproven);
    // Standing at the line, green: go.
    let s = car(0, 1.5, 0.0, Some(PhaseState::Green));
    assert_eq!(e.signal_proof(&s, &inbox, 1.5), SignalProof::Camera);
    // Yellow or red: nothing proven.
    let s = car(0, 1.5, 0.0, Some(PhaseState::Yellow));
    assert_eq!(e.signal_proof(&s, &inbox, 1.5), SignalProof::Unproven);
}

/// A plant-like actuator (delay, then acceleration moving at the jerk bound) under the
/// envelope, the controller always eager for the speed limit; the camera shows the
/// fixed-time signal `camera(t)`. Returns (state at every red crossing, crossed at).
fn drive(d0: f64, v0: f64, camera: impl Fn(f64) -> PhaseState) -> (Vec<f64>, Option<f64>) {
    let p = params();
    let dt = 0.01;
    let mut e = envelope();
    let inbox = inbox_with(None);
    let (mut x, mut v, mut a) = (-d0, v0, 0.0);
    let mut act = Actuator::new(&p, dt);
    let mut red_crossings = Vec::new();
    for k in 0..12_000u64 {
        let t = k as f64 * dt;
        let seen = (x < 0.0 && -x <= shared::msg::SIGNAL_CAMERA_RANGE_M).then(|| camera(t));
        let mut s = car(k, -x, v, seen);
        s.accel_mps2 = a;
        // An eager controller: back to the speed limit at full acceleration.
        let mut cmd = wanting((2.0 * (17.88 - v)).min(p.a_max_mps2));
        e.apply(&s, &inbox, &mut cmd);
        a = act.apply(cmd.accel_mps2);
        v = (v + a * dt).max(0.0);
        let before = x;
        x += v * dt;
        if before <= 0.0 && x > 0.0 {
            if camera(t) == PhaseState::Red {
                red_crossings.push(t);
            }
            return (red_crossings, Some(t));
        }
    }
    (red_crossings, None)
}

/// The paper's signal: red 27 s, green 8 s, yellow 2 s.
fn paper_signal(t: f64) -> PhaseState {
    match t % 37.0 {
        t if t < 27.0 => PhaseState::Red,
        t if t < 35.0 => PhaseState::Green,
        _ => PhaseState::Yellow,
    }
}

/// A car that hears nothing, by its camera alone: never on red, and through within a
/// few cycles, from every start (a 2 s yellow leaves a wide dilemma zone at speed).
#[test]
fn by_the_camera_alone_a_car_crosses_on_green_and_never_on_red() {
    for v0 in [0.0, 6.0, 13.4, 17.88] {
        for d0 in [1.5, 40.0, 150.0, 400.0] {
            if !can_stop_before(d0, v0, 0.0, &params()) {
                continue;
            }
            let (red, crossed) = drive(d0, v0, paper_signal);
            assert_eq!(red, Vec::<f64>::new(), "v0 {v0} d0 {d0}");
            let t = crossed.unwrap_or_else(|| panic!("v0 {v0} d0 {d0}: never crossed"));
            assert!(t < 3.0 * 37.0, "v0 {v0} d0 {d0}: crossed at {t}");
        }
    }
}

/// The property the envelope exists for, closed-loop through an actuator like the
/// plant's (delay, then acceleration moving at the jerk bound): a controller that
/// always wants full acceleration, with no green proven, never crosses the line,
/// from any start it can still stop from; from one it cannot, it is committed.
#[test]
fn no_controller_crosses_an_unproven_line_through_the_envelope() {
    let p = params();
    let dt = 0.01;
    for v0 in [3.0, 8.0, 12.0, 17.88] {
        for d0 in [15.0, 30.0, 60.0, 120.0, 250.0] {
            let mut e = envelope();
            let inbox = inbox_with(None);
            let (mut x, mut v, mut a) = (-d0, v0, 0.0);
            let mut act = Actuator::new(&p, dt);
            let start = car(0, d0, v0, Some(PhaseState::Red));
            let committed = !can_stop_before(d0, start.speed_mps, start.accel_mps2, &p);
            let mut crossed = false;
            for k in 0..6000u64 {
                let mut s = car(k, -x, v, Some(PhaseState::Red));
                s.accel_mps2 = a;
                // An eager controller: back to the speed limit at full acceleration.
                let mut cmd = wanting((2.0 * (17.88 - v)).min(p.a_max_mps2));
                e.apply(&s, &inbox, &mut cmd);
                a = act.apply(cmd.accel_mps2);
                v = (v + a * dt).max(0.0);
                x += v * dt;
                crossed |= x > 0.0;
            }
            assert_eq!(crossed, committed, "v0 {v0} d0 {d0}: x {x}");
        }
    }
}

/// Behind a car standing in the lane, through a plant-like actuator: a controller that
/// always wants full acceleration comes to rest no closer than d_safe.
#[test]
fn no_controller_closes_below_d_safe_on_a_standing_car() {
    let p = params();
    let dt = 0.01;
    for v0 in [0.5, 3.0, 8.0, 13.4] {
        for gap0 in [6.0, 15.0, 40.0, 80.0] {
            let mut e = envelope();
            let inbox = inbox_with(None);
            let (mut gap, mut v, mut a) = (gap0, v0, 0.0);
            let mut act = Actuator::new(&p, dt);
            let mut min_gap = gap;
            for k in 0..4000u64 {
                let mut s = car(k, 500.0, v, None);
                s.accel_mps2 = a;
                s.has_lead = 1;
                s.gap_m = gap;
                s.rel_speed_mps = -v;
                s.lead_accel_mps2 = 0.0;
                let mut cmd = wanting(p.a_max_mps2);
                e.apply(&s, &inbox, &mut cmd);
                a = act.apply(cmd.accel_mps2);
                let v_next = (v + a * dt).max(0.0);
                gap -= 0.5 * (v + v_next) * dt;
                v = v_next;
                min_gap = min_gap.min(gap);
            }
            let can_stop = stopping_distance_m(v0, 0.0, &p) <= gap0 - p.d_safe_m;
            if can_stop {
                assert!(min_gap >= p.d_safe_m, "v0 {v0} gap0 {gap0}: {min_gap}");
            }
        }
    }
}

/// Behind a car braking as hard as it can, while the controller still wants full
/// acceleration: the envelope's radar rule alone keeps d_safe, from every start the
/// rule could act on (the check fires while the gap is still large enough).
#[test]
fn no_controller_closes_below_d_safe_behind_a_car_braking_hard() {
    let p = params();
    let dt = 0.01;
    for (v0, v_lead0) in [(13.0, 17.0), (15.0, 15.0), (10.0, 17.88), (17.0, 12.0)] {
        for gap0 in [30.0, 50.0, 80.0] {
            let mut e = envelope();
            let inbox = inbox_with(None);
            let (mut gap, mut v, mut a) = (gap0, v0, 0.0);
            let (mut v_lead, mut a_lead) = (v_lead0, 0.0);
            let mut act = Actuator::new(&p, dt);
            let mut min_gap = gap;
            let mut fired_at = None;
            for k in 0..6000u64 {
                let mut s = car(k, 500.0, v, None);
                s.accel_mps2 = a;
                s.has_lead = 1;
                s.gap_m = gap;
                s.rel_speed_mps = v_lead - v;
                s.lead_accel_mps2 = a_lead;
                let mut cmd = wanting(p.a_max_mps2);
                e.apply(&s, &inbox, &mut cmd);
                if cmd.reason == ModeReason::RadarGap as u8 && fired_at.is_none() {
                    fired_at = Some(gap);
                }
                a = act.apply(cmd.accel_mps2);
                a_lead = (a_lead - p.jerk_max_mps3 * dt).max(-p.d_max_mps2);
                let v_next = (v + a * dt).max(0.0);
                let vl_next = (v_lead + a_lead * dt).max(0.0);
                gap -= 0.5 * (v + v_next) * dt - 0.5 * (v_lead + vl_next) * dt;
                v = v_next;
                v_lead = vl_next;
                min_gap = min_gap.min(gap);
            }
            // A start already inside the braking distance the rule needs is none of
            // its business; from every other it holds.
            if fired_at.is_some_and(|g| g < gap0) {
                assert!(
                    min_gap >= p.d_safe_m,
                    "v0 {v0} lead {v_lead0} gap0 {gap0}: {min_gap}"
                );
            }
        }
    }
}

/// Green announced (a fresh SPaT every tick), through a plant-like actuator: a
/// controller that aims at the line for the green's first instant, or one that just
/// wants the speed limit, never reaches the line before the green begins, from any
/// start the envelope could still hold off the line. (Aimed at the first instant,
/// a car held at 2.5 m/s under 90 % loss crossed 4 ms before it.)
#[test]
fn no_controller_reaches_the_line_before_its_green_through_the_envelope() {
    let p = params();
    let dt = 0.01;
    let mut checked = 0;
    for green_s in [1.3, 2.0, 4.0, 8.0] {
        for v0 in [2.5, 8.0, 12.0, 17.88] {
            for d0 in [3.2, 10.0, 30.0, 60.0, 120.0] {
                for eager in [false, true] {
                    let mut e = envelope();
                    let start = car(0, d0, v0, None);
                    if e.latest_arrival_s(d0, &start, -p.d_max_mps2) < green_s {
                        continue; // doomed from the start: nothing can hold it
                    }
                    checked += 1;
                    let (mut x, mut v, mut a) = (-d0, v0, 0.0);
                    let mut act = Actuator::new(&p, dt);
                    let mut crossed_s = None;
                    for k in 0..3000u64 {
                        let t = k as f64 * dt;
                        let inbox = inbox_with(Some(spat(k, green_s)));
                        let mut s = car(k, -x, v, None);
                        s.accel_mps2 = a;
                        let want = if eager || t >= green_s {
                            (2.0 * (17.88 - v)).min(p.a_max_mps2)
                        } else {
                            2.0 * (-x / (green_s - t) - v)
                        };
                        let mut cmd = wanting(want);
                        e.apply(&s, &inbox, &mut cmd);
                        a = act.apply(cmd.accel_mps2);
                        if v + a * dt < 0.0 {
                            a = -v / dt;
                        }
                        let x_next = x + v * dt + 0.5 * a * dt * dt;
                        v = (v + a * dt).max(0.0);
                        if x <= 0.0 && x_next > 0.0 && crossed_s.is_none() {
                            crossed_s = Some(t + dt * -x / (x_next - x));
                        }
                        x = x_next;
                    }
                    let crossed_s = crossed_s.unwrap_or_else(|| {
                        panic!("green {green_s} v0 {v0} d0 {d0} eager {eager}: never crossed")
                    });
                    assert!(
                        crossed_s >= green_s,
                        "green {green_s} v0 {v0} d0 {d0} eager {eager}: crossed at {crossed_s}"
                    );
                }
            }
        }
    }
    assert!(checked > 40, "{checked}");
}
