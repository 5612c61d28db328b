//! Unit tests of `profile`.

use super::*;

/// Table I's limits, with our jerk limit (fleets/paper.toml).
const PAPER: Limits = Limits {
    v_max_mps: 17.88,
    a_max_mps2: 3.5,
    d_max_mps2: 3.5,
    jerk_max_mps3: 2.0,
};

/// Deterministic pseudo-random numbers (64-bit LCG, Knuth's constants).
struct Lcg(u64);

impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

fn within(x: f64, bound: f64) -> bool {
    x <= bound * (1.0 + 1e-9) + 1e-12
}

/// Simpson's rule of `f` over `[a, b]` with `n` (even) intervals.
fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
    let h = (b - a) / n as f64;
    let inner: f64 = (1..n)
        .map(|i| f(a + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 })
        .sum();
    (f(a) + f(b) + inner) * h / 3.0
}

/// Every property a plan must have; `v0` is the speed it was planned from.
fn check(p: &ApproachProfile, v0: f64, limits: &Limits) {
    let ctx = format!("{p:?}");
    let segs = &p.segments[..p.len];
    // Exact arrival.
    let at = p.sample(p.arrival_s());
    assert!((at.s_m - p.d0_m).abs() <= 1e-6, "arrival {at:?} {ctx}");
    // Starts from the current state.
    let first = p.sample(p.t0_s);
    assert_eq!(first.s_m, 0.0, "{ctx}");
    assert!((first.v_mps - v0).abs() <= 1e-12, "{ctx}");
    // Bounds, sampled finely over the whole plan and a while after.
    let t_end = segs[p.len - 1].t_start_s.max(p.t_arr_s) + 5.0;
    let n = 20_000;
    let v_top = limits.v_max_mps.max(v0);
    let mut prev = first;
    for i in 0..=n {
        let t = p.t0_s + (t_end - p.t0_s) * i as f64 / n as f64;
        let q = p.sample(t);
        assert!(q.v_mps >= -1e-12 && within(q.v_mps, v_top), "v {q:?} {ctx}");
        assert!(within(q.a_mps2, limits.a_max_mps2), "a {q:?} {ctx}");
        assert!(within(-q.a_mps2, limits.d_max_mps2), "d {q:?} {ctx}");
        assert!(
            within(q.jerk_mps3.abs(), limits.jerk_max_mps3),
            "j {q:?} {ctx}"
        );
        assert!(q.s_m >= prev.s_m - 1e-9, "s goes back {q:?} {ctx}");
        if t < p.t_arr_s {
            assert!(q.s_m <= p.d0_m + 1e-9, "past the line early {q:?} {ctx}");
        }
        prev = q;
    }
    // Continuity of s, v and a at every joint (jerk may jump: half-sine ends).
    for w in segs.windows(2) {
        let tb = w[1].t_start_s;
        let left = w[0].sample(tb);
        let right = w[1].sample(tb);
        let scale = 1.0 + right.s_m.abs();
        assert!((left.s_m - right.s_m).abs() <= 1e-9 * scale, "s jump {ctx}");
        assert!((left.v_mps - right.v_mps).abs() <= 1e-9, "v jump {ctx}");
        assert!((left.a_mps2 - right.a_mps2).abs() <= 1e-9, "a jump {ctx}");
    }
    // Long after: cruise at the departure speed.
    let late = p.sample(t_end + 1000.0);
    assert!((late.v_mps - p.v_depart_mps).abs() <= 1e-9, "{ctx}");
    assert_eq!(late.a_mps2, 0.0);
    // The sample integrates: v is the derivative of s, a of v, jerk of a (Simpson
    // within each segment, where the profile is smooth).
    let mut s = 0.0;
    for seg in segs.iter().filter(|seg| seg.duration_s.is_finite()) {
        let (a, b) = (seg.t_start_s, seg.t_start_s + seg.duration_s);
        s += simpson(|t| seg.sample(t).v_mps, a, b, 400);
        let dv = simpson(|t| seg.sample(t).a_mps2, a, b, 400);
        let da = simpson(|t| seg.sample(t).jerk_mps3, a, b, 400);
        let (sa, sb) = (seg.sample(a), seg.sample(b));
        assert!((sb.v_mps - sa.v_mps - dv).abs() <= 1e-7, "{ctx}");
        assert!((sb.a_mps2 - sa.a_mps2 - da).abs() <= 1e-7, "{ctx}");
        assert!(
            (sb.s_m - s).abs() <= 1e-6 * (1.0 + s),
            "∫v {s} vs s {sb:?} {ctx}"
        );
    }
    // Scenario agrees with the shape.
    match p.scenario() {
        Scenario::Cruise => assert!((p.v_h_mps - v0).abs() < CRUISE_TOLERANCE_MPS),
        Scenario::SpeedUp => assert!(p.v_h_mps > v0),
        Scenario::SlowDown => assert!(p.v_h_mps < v0),
        Scenario::Stop => {
            let stands = segs.iter().any(|seg| seg.v_start_mps + seg.dv_mps == 0.0);
            assert!(stands || v0 == 0.0, "stop without standstill {ctx}");
        }
    }
    if p.scenario() != Scenario::Stop {
        assert!(within(p.v_h_mps, limits.v_max_mps), "{ctx}");
    }
}

fn plan(d0: f64, v0: f64, t_arr: f64, limits: &Limits) -> ApproachProfile {
    let p = ApproachProfile::plan(0.0, d0, v0, t_arr, v0.max(1.0), limits)
        .unwrap_or_else(|e| panic!("{d0} m {v0} m/s at {t_arr} s: {e}"));
    check(&p, v0, limits);
    p
}

fn earliest(d0: f64, v0: f64, limits: &Limits) -> f64 {
    nonstop_family(d0, v0, limits).unwrap().t_earliest_s
}

#[test]
fn paper_car_1_scenarios() {
    // Car 1 (Table II): 300 m at 13.41 m/s; first green starts at 27 s.
    let p = plan(300.0, 13.41, 27.0, &PAPER);
    assert_eq!(p.scenario(), Scenario::SlowDown);
    assert!((10.5..11.5).contains(&p.approach_speed_mps()), "{p:?}");
    let p = plan(300.0, 13.41, 300.0 / 13.41, &PAPER);
    assert_eq!(p.scenario(), Scenario::Cruise);
    let soon = earliest(300.0, 13.41, &PAPER) + 0.5;
    let p = plan(300.0, 13.41, soon, &PAPER);
    assert_eq!(p.scenario(), Scenario::SpeedUp);
}

#[test]
fn full_stop_stands_before_the_line() {
    let p = plan(50.0, 10.0, 60.0, &PAPER);
    assert_eq!(p.scenario(), Scenario::Stop);
    assert_eq!(p.approach_speed_mps(), 0.0);
    // Standing still STOP_MARGIN_M before the line, then the launch.
    let dwell = p.segments[..p.len]
        .iter()
        .find(|seg| seg.dv_mps == 0.0 && seg.v_start_mps == 0.0)
        .expect("a dwell");
    assert!((dwell.s_start_m - (50.0 - STOP_MARGIN_M)).abs() < 1e-9);
    // Enough time: the brake ramp starts now and covers the whole distance
    // (paper scenario 4: average v_c / 2).
    assert!((dwell.t_start_s - 2.0 * 49.0 / 10.0).abs() < 1e-9, "{p:?}");
    assert!((p.sample(60.0).s_m - 50.0).abs() < 1e-9);
    assert!(p.sample(59.5).v_mps > 0.0 && p.sample(p.arrival_s()).v_mps < 10.0);
}

#[test]
fn standing_car_waits_then_launches() {
    // Standing 30 m before the line, to cross at 40 s at 10 m/s: wait, then launch.
    let p = ApproachProfile::plan(0.0, 30.0, 0.0, 40.0, 10.0, &PAPER).unwrap();
    check(&p, 0.0, &PAPER);
    assert_eq!(p.scenario(), Scenario::Stop);
    assert_eq!(p.sample(10.0).s_m, 0.0);
    assert!((p.sample(40.0).v_mps - 10.0).abs() < 1e-9);
    // Soon: a plain speed-up from standstill.
    let p = plan(30.0, 0.0, earliest(30.0, 0.0, &PAPER) + 1.0, &PAPER);
    assert_eq!(p.scenario(), Scenario::SpeedUp);
}

#[test]
fn too_early_reports_a_feasible_earliest() {
    for &(d0, v0) in &[(300.0, 13.41), (700.0, 13.3), (5.0, 0.0), (2.0, 17.0)] {
        let e = earliest(d0, v0, &PAPER);
        let err =
            ApproachProfile::plan(10.0, d0, v0, 10.0 + e - 0.01, v0.max(1.0), &PAPER).unwrap_err();
        let ProfileError::TooEarly { earliest_s } = err else {
            panic!("{err:?}");
        };
        assert!((earliest_s - (10.0 + e)).abs() < 1e-12);
        assert_eq!(
            earliest_s,
            10.0 + crate::arrival::earliest_time_to_arrival_smooth(d0, v0, &PAPER)
        );
        let p = ApproachProfile::plan(10.0, d0, v0, earliest_s, v0.max(1.0), &PAPER).unwrap();
        check(&p, v0, &PAPER);
        assert_ne!(p.scenario(), Scenario::SlowDown);
    }
    // Arriving now or in the past is too early.
    assert!(matches!(
        ApproachProfile::plan(5.0, 100.0, 10.0, 5.0, 10.0, &PAPER),
        Err(ProfileError::TooEarly { .. })
    ));
}

#[test]
fn too_late_when_too_close_to_stop() {
    // 20 m at 17 m/s cannot stop (a stop ramp needs about 70 m) nor crawl.
    let err = ApproachProfile::plan(0.0, 20.0, 17.0, 100.0, 17.0, &PAPER).unwrap_err();
    let ProfileError::TooLate { latest_s } = err else {
        panic!("{err:?}");
    };
    assert!(latest_s > earliest(20.0, 17.0, &PAPER) && latest_s < 5.0);
    let p = ApproachProfile::plan(0.0, 20.0, 17.0, latest_s, 17.0, &PAPER).unwrap();
    check(&p, 17.0, &PAPER);
    assert_eq!(p.scenario(), Scenario::SlowDown);
}

#[test]
fn invalid_inputs() {
    let bad = |d0: f64, v0: f64, t: f64, vd: f64, l: &Limits| {
        matches!(
            ApproachProfile::plan(0.0, d0, v0, t, vd, l),
            Err(ProfileError::InvalidInput(_))
        )
    };
    assert!(bad(-1.0, 10.0, 30.0, 10.0, &PAPER));
    assert!(bad(0.0, 10.0, 30.0, 10.0, &PAPER));
    assert!(bad(f64::NAN, 10.0, 30.0, 10.0, &PAPER));
    assert!(bad(100.0, -1.0, 30.0, 10.0, &PAPER));
    assert!(bad(100.0, 10.0, f64::INFINITY, 10.0, &PAPER));
    assert!(bad(100.0, 10.0, 30.0, 0.0, &PAPER));
    let no_jerk = Limits {
        jerk_max_mps3: 0.0,
        ..PAPER
    };
    assert!(bad(100.0, 10.0, 30.0, 10.0, &no_jerk));
    // Above the limit and right at the line: cannot slow down to v_max.
    assert!(bad(0.5, 25.0, 30.0, 10.0, &PAPER));
}

#[test]
fn above_the_limit_slows_to_it() {
    let p = plan(200.0, 18.5, earliest(200.0, 18.5, &PAPER), &PAPER);
    assert_eq!(p.scenario(), Scenario::SlowDown);
    assert_eq!(p.approach_speed_mps(), PAPER.v_max_mps);
}

#[test]
fn sample_clamps_before_start() {
    let p = ApproachProfile::plan(3.0, 300.0, 13.41, 30.0, 13.41, &PAPER).unwrap();
    assert_eq!(p.sample(-100.0), p.sample(3.0));
    assert_eq!(p.sample(f64::NAN), p.sample(3.0));
    assert_eq!(p.start_s(), 3.0);
    assert_eq!(p.stop_line_m(), 300.0);
    assert_eq!(p.arrival_s(), 30.0);
    assert!((p.sample(30.0).s_m - 300.0).abs() < 1e-9);
}

#[test]
fn departure_mirrors_the_approach() {
    // Same limits both ways and v_depart = v0: the departure ramp is the approach
    // ramp reflected about the arrival.
    let sym = Limits {
        jerk_max_mps3: 50.0,
        ..PAPER
    };
    let p = plan(300.0, 13.41, 27.0, &sym);
    let segs = &p.segments[..p.len];
    assert_eq!(segs[0].duration_s, segs[2].duration_s);
    assert_eq!(segs[0].dv_mps, -segs[2].dv_mps);
    for k in 0..=10 {
        let tau = segs[0].duration_s * k as f64 / 10.0;
        let before = p.sample(segs[0].t_start_s + segs[0].duration_s - tau);
        let after = p.sample(segs[2].t_start_s + tau);
        assert!((before.v_mps - after.v_mps).abs() < 1e-9);
    }
}

/// Property test: random states, limits and arrival times from the earliest one to
/// far later; every plan has all the properties, and every scenario occurs.
#[test]
fn random_plans_have_every_property() {
    let mut rng = Lcg(0x5eed_c00b_ead0);
    let mut seen = [0usize; 4];
    let mut too_late = 0;
    for case in 0..600 {
        let limits = Limits {
            v_max_mps: rng.range(8.0, 35.0),
            a_max_mps2: rng.range(0.8, 5.0),
            d_max_mps2: rng.range(0.8, 6.0),
            jerk_max_mps3: rng.range(0.3, 12.0),
        };
        let d0 = 0.5 * 1600f64.powf(rng.unit());
        let v0 = match case % 10 {
            0 => 0.0,
            1 => limits.v_max_mps,
            2 => limits.v_max_mps + 0.05,
            3 => rng.range(0.0, 1.5),
            _ => rng.range(0.0, limits.v_max_mps),
        };
        let v_depart = if case % 3 == 0 {
            v0.max(0.5)
        } else {
            rng.range(0.5, limits.v_max_mps)
        };
        let Some(family) = nonstop_family(d0, v0, &limits) else {
            assert!(v0 > limits.v_max_mps);
            continue;
        };
        let e = family.t_earliest_s;
        let t_rel = match case % 5 {
            0 => e,
            1 => e * rng.range(1.0, 1.5),
            2 => e * rng.range(1.5, 4.0),
            3 => e * rng.range(4.0, 60.0),
            // About the cruise time d0 / v0 (Eq. 30's t^cr).
            _ if v0 > 0.0 => (d0 / v0 * rng.range(1.0 - 1e-5, 1.0 + 1e-5)).max(e),
            _ => e,
        };
        let t0 = rng.range(-50.0, 50.0);
        match ApproachProfile::plan(t0, d0, v0, t0 + t_rel, v_depart, &limits) {
            Ok(p) => {
                check(&p, v0, &limits);
                seen[p.scenario() as usize] += 1;
            }
            Err(ProfileError::TooLate { latest_s }) => {
                too_late += 1;
                // Only when the car cannot stop before the line (in this sample
                // the narrow "too late to go, too early to stop" window never
                // occurs).
                let stop_m = 0.5 * v0 * ramp_duration_s(-v0, &limits);
                assert!(stop_m > d0 - STOP_MARGIN_M, "case {case}: could stop");
                assert!(latest_s < t0 + t_rel && latest_s >= t0 + e);
                let p = ApproachProfile::plan(t0, d0, v0, latest_s, v_depart, &limits)
                    .unwrap_or_else(|e| panic!("latest {latest_s} infeasible: {e}"));
                check(&p, v0, &limits);
            }
            Err(e) => panic!("case {case}: {d0} m {v0} m/s in {t_rel} s {limits:?}: {e}"),
        }
    }
    assert!(seen.iter().all(|&n| n >= 10), "scenarios {seen:?}");
    assert!(too_late > 0);
}

#[test]
fn arrival_time_decreases_with_approach_speed() {
    // The claim the bisection rests on, checked on a grid.
    for &(d0, v0) in &[(300.0, 13.41), (40.0, 17.0), (8.0, 5.0), (100.0, 0.0)] {
        let fam = nonstop_family(d0, v0, &PAPER).unwrap();
        let mut last = f64::INFINITY;
        for i in 0..=1000 {
            let v = fam.v_lo_mps + (fam.v_hi_mps - fam.v_lo_mps) * i as f64 / 1000.0;
            assert!(ramp_distance_m(v0, v, &PAPER) <= d0);
            let t = nonstop_time_s(d0, v0, v, &PAPER);
            assert!(t <= last, "{d0} {v0} {v}");
            last = t;
        }
    }
}
