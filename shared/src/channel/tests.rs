//! Unit tests of `channel`.

use super::*;
use crate::faults::{Burst, Fault, Scheduled};
use crate::msg::RSU_ID;

const STEP: f64 = 0.01;

fn plan(text: &str) -> FaultPlan {
    FaultPlan::from_toml_str(text, "test.toml").unwrap_or_else(|e| panic!("{e}"))
}

fn rx(class: MsgClass, sender: u32, receiver: u32, seq: u32, d: f64, t: f64) -> Reception {
    Reception {
        class,
        sender,
        receiver,
        seq,
        distance_m: d,
        sent_t_s: t,
    }
}

/// A BSM of car 1 at car 2, message `seq`, sent at seq * 0.1 s.
fn bsm(seq: u32, d: f64) -> Reception {
    rx(MsgClass::Bsm, 1, 2, seq, d, seq as f64 * 0.1)
}

#[test]
fn latency_is_quantised_up_and_never_zero() {
    assert_eq!(latency_ticks(0.0, 0.01), 1);
    assert_eq!(latency_ticks(0.010, 0.01), 1);
    assert_eq!(latency_ticks(0.011, 0.01), 2);
    assert_eq!(latency_ticks(0.1, 0.01), 10);
    assert_eq!(latency_ticks(0.005, 0.1), 1);
}

#[test]
fn hold_buffer_releases_in_due_order() {
    let mut h = HoldBuffer::with_capacity(3);
    assert!(h.hold(5, 'a'));
    assert!(h.hold(3, 'b'));
    assert!(h.hold(4, 'c'));
    assert!(!h.hold(9, 'd'));
    let mut out = vec![];
    h.release_due(4, |m| out.push(m));
    assert_eq!(out, vec!['b', 'c']);
    assert_eq!(h.len(), 1);
}

#[test]
fn the_ideal_channel_delivers_everything_after_one_step() {
    let ch = Channel::new(FaultPlan::ideal(), 7, STEP);
    let mut links = LinkStates::new(&[1, 2, RSU_ID]);
    for seq in 0..1000 {
        for (class, s, r) in [
            (MsgClass::Bsm, 1, 2),
            (MsgClass::Bsm, 2, RSU_ID),
            (MsgClass::Spat, RSU_ID, 1),
            (MsgClass::Plan, RSU_ID, 2),
        ] {
            let d = [0.0, 1e4, f64::NAN][seq as usize % 3];
            let o = ch.decide(&mut links, &rx(class, s, r, seq, d, seq as f64 * STEP));
            assert_eq!(o, Outcome::Delivered { latency_ticks: 1 });
        }
    }
    assert_eq!(FaultPlan::ideal().max_latency_s(), 0.010);
}

/// Delivery ratio over `n` BSMs of one link, and the drop reasons seen.
fn delivery_ratio(ch: &Channel, n: u32) -> (f64, Vec<DropReason>) {
    let mut links = LinkStates::new(&[1, 2]);
    let mut delivered = 0;
    let mut reasons = vec![];
    for seq in 0..n {
        match ch.decide(&mut links, &bsm(seq, 10.0)) {
            Outcome::Delivered { .. } => delivered += 1,
            Outcome::Dropped(r) => {
                if !reasons.contains(&r) {
                    reasons.push(r);
                }
            }
        }
    }
    (delivered as f64 / n as f64, reasons)
}

#[test]
fn independent_loss_delivers_one_minus_p() {
    for p in [0.1, 0.3, 0.5] {
        let ch = Channel::new(plan(&format!("[loss]\np = {p}\n")), 42, STEP);
        let (ratio, reasons) = delivery_ratio(&ch, 20_000);
        eprintln!(
            "loss p = {p}: delivery ratio {ratio:.4} (1 - p = {:.4})",
            1.0 - p
        );
        assert!(
            (ratio - (1.0 - p)).abs() < 0.02,
            "p = {p}: delivery ratio {ratio}"
        );
        assert_eq!(reasons, vec![DropReason::RandomLoss]);
    }
}

#[test]
fn mean_latency_is_fixed_plus_jitter_mean_within_one_step() {
    let cases = [
        ("fixed_ms = 20.0", 20.0),
        (
            "fixed_ms = 20.0\njitter = \"uniform\"\njitter_ms = 10.0",
            25.0,
        ),
        (
            "fixed_ms = 30.0\njitter = \"normal\"\njitter_ms = 5.0",
            30.0,
        ),
        (
            "fixed_ms = 10.0\njitter = \"exponential\"\njitter_ms = 5.0",
            15.0,
        ),
        ("fixed_ms = 0.0", 0.0),
    ];
    for step in [0.01, 0.001] {
        for (table, mean_ms) in cases {
            let p = plan(&format!("[latency]\n{table}\n"));
            assert!((p.latency.mean_ms() - mean_ms).abs() < 1e-12);
            let max_ticks = latency_ticks(p.max_latency_s(), step);
            let ch = Channel::new(p, 3, step);
            let mut links = LinkStates::new(&[1, 2]);
            let n = 20_000;
            let mut sum_ms = 0.0;
            for seq in 0..n {
                let Outcome::Delivered { latency_ticks } = ch.decide(&mut links, &bsm(seq, 1.0))
                else {
                    panic!("no loss configured");
                };
                assert!(latency_ticks >= 1, "{table}");
                assert!(
                    latency_ticks <= max_ticks,
                    "{table}: {latency_ticks} > {max_ticks}"
                );
                sum_ms += latency_ticks as f64 * step * 1e3;
            }
            let measured = sum_ms / n as f64;
            eprintln!(
                "latency {}, step {step} s: mean {measured:.3} ms (fixed + jitter mean \
                     {mean_ms} ms), max {max_ticks} ticks",
                table.replace('\n', ", ")
            );
            // Quantising up adds up to one step; never less than one step.
            let expected = mean_ms.max(step * 1e3);
            assert!(
                measured >= expected - 0.5 && measured <= expected + step * 1e3 + 0.5,
                "{table}, step {step}: mean {measured} ms, expected {mean_ms} ms"
            );
        }
    }
}

/// Losses of `n` messages of one link in order, and their reasons.
fn burst_pattern(ch: &Channel, n: u32, d: f64) -> Vec<Outcome> {
    let mut links = LinkStates::new(&[1, 2]);
    (0..n)
        .map(|seq| ch.decide(&mut links, &bsm(seq, d)))
        .collect()
}

#[test]
fn gilbert_elliott_bursts_have_mean_length_one_over_r() {
    let text = "[burst]\np = 0.05\nr = 0.25\nbad_loss = 1.0\ngood_loss = 0.0\n";
    let ch = Channel::new(plan(text), 11, STEP);
    let n = 200_000;
    let lost: Vec<bool> = burst_pattern(&ch, n, 10.0)
        .iter()
        .map(|o| match o {
            Outcome::Delivered { .. } => false,
            Outcome::Dropped(r) => {
                assert_eq!(*r, DropReason::Burst);
                true
            }
        })
        .collect();
    let mut runs = vec![];
    let mut run = 0;
    for &l in &lost {
        if l {
            run += 1;
        } else if run > 0 {
            runs.push(run);
            run = 0;
        }
    }
    let mean_run = runs.iter().sum::<u32>() as f64 / runs.len() as f64;
    let loss_ratio = lost.iter().filter(|l| **l).count() as f64 / n as f64;
    let b = Burst {
        p: 0.05,
        r: 0.25,
        bad_loss: 1.0,
        good_loss: 0.0,
    };
    eprintln!(
        "GE: {} bursts, mean length {mean_run:.3} (1/r = 4), loss ratio {loss_ratio:.4} \
             (p/(p+r) = {:.4})",
        runs.len(),
        b.stationary_loss()
    );
    assert!((mean_run - 4.0).abs() < 0.15 * 4.0, "mean burst {mean_run}");
    assert!(
        (loss_ratio - b.stationary_loss()).abs() < 0.02,
        "{loss_ratio}"
    );
}

#[test]
fn the_chain_advances_whatever_drops_the_message() {
    // Same link, same seeds: once with a cut-off that drops every other message's
    // distance, once without. Where the cut-off lets a message through, the burst
    // decision must be the same, so the chain did not depend on range.
    let burst = "[burst]\np = 0.1\nr = 0.3\n";
    let free = Channel::new(plan(burst), 5, STEP);
    let cut = Channel::new(
        plan(&format!("{burst}[range]\ncutoff_v2v_m = 100\n")),
        5,
        STEP,
    );
    let mut l_free = LinkStates::new(&[1, 2]);
    let mut l_cut = LinkStates::new(&[1, 2]);
    let mut compared = 0;
    for seq in 0..5000 {
        let d = if seq % 2 == 0 { 50.0 } else { 150.0 };
        let a = free.decide(&mut l_free, &bsm(seq, d));
        let b = cut.decide(&mut l_cut, &bsm(seq, d));
        if d > 100.0 {
            assert_eq!(b, Outcome::Dropped(DropReason::OutOfRange));
        } else {
            assert_eq!(a, b, "seq {seq}");
            compared += 1;
        }
        assert_eq!(
            l_free.is_bad(1, MsgClass::Bsm),
            l_cut.is_bad(1, MsgClass::Bsm)
        );
    }
    assert_eq!(compared, 2500);
    // Replaying the link in order from fresh states recomputes every decision.
    let again = {
        let mut l = LinkStates::new(&[1, 2]);
        (0..5000)
            .map(|seq| free.decide(&mut l, &bsm(seq, 50.0)))
            .collect::<Vec<_>>()
    };
    assert_eq!(again, burst_pattern(&free, 5000, 50.0));
}

#[test]
fn links_have_separate_chains() {
    let ch = Channel::new(plan("[burst]\np = 0.5\nr = 0.01\n"), 1, STEP);
    let mut links = LinkStates::new(&[1, 2, 3]);
    // Drive car 1's BSM link into the bad state; car 3's and car 1's SPaT-class
    // links stay untouched.
    let mut seq = 0;
    while !links.is_bad(1, MsgClass::Bsm) {
        ch.decide(&mut links, &bsm(seq, 1.0));
        seq += 1;
    }
    assert!(!links.is_bad(3, MsgClass::Bsm));
    assert!(!links.is_bad(1, MsgClass::Map));
    // An unknown sender gets a chain of its own.
    ch.decide(&mut links, &rx(MsgClass::Bsm, 99, 2, 0, 1.0, 0.0));
    assert!(links.is_bad(1, MsgClass::Bsm));
}

#[test]
fn nakagami_reception_matches_the_closed_form() {
    let r = 300.0;
    let p = |d: f64| nakagami_reception_probability(d, r, 3.0, 2.0);
    // Killat and Hartenstein (2009), by hand: exp(-3x^2)(1 + 3x^2 + 4.5x^4), x = d/R.
    assert_eq!(p(0.0), 1.0);
    assert!((p(150.0) - 0.959_494_560_2).abs() < 1e-9, "{}", p(150.0));
    assert!((p(300.0) - 0.423_190_081_1).abs() < 1e-9, "{}", p(300.0));
    assert!((p(600.0) - 5.222_580_5e-4).abs() < 1e-10, "{}", p(600.0));
    assert!(p(30.0) > 0.999, "near: {}", p(30.0));
    let mut last = 1.0;
    for d in (1..200).map(|i| i as f64 * 5.0) {
        assert!(p(d) < last, "not decreasing at {d} m");
        last = p(d);
    }
    // m = 1 (Rayleigh) is exp(-(d/R)^2).
    let rayleigh = nakagami_reception_probability(150.0, r, 1.0, 2.0);
    assert!((rayleigh - (-0.25f64).exp()).abs() < 1e-12);
}

#[test]
fn incomplete_gamma_for_non_integer_m() {
    // Q(1/2, x) = erfc(sqrt x); Q(3/2, x) = erfc(sqrt x) + 2 sqrt(x/pi) e^-x.
    assert!((gamma_q(0.5, 1.0) - 0.157_299_207_050_285).abs() < 1e-12);
    assert!((gamma_q(1.5, 1.0) - 0.572_406_704_470_88).abs() < 1e-12);
    assert!((gamma_q(0.5, 4.0) - 4.677_734_981_047_266e-3).abs() < 1e-12);
    // Continuous across the exact integer form, both sides of x = a + 1.
    for x in [0.3, 2.0, 3.9, 4.1, 9.0] {
        assert!(
            (gamma_q(2.999_999, x) - gamma_q(3.0, x)).abs() < 1e-5,
            "x = {x}"
        );
        assert!((gamma_q(1.000_001, x) - (-x).exp()).abs() < 1e-5, "x = {x}");
    }
    assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-13);
    assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-13);
}

#[test]
fn fading_drops_as_the_model_says_and_nothing_passes_the_cut_off() {
    let text = "[range]\nv2v_m = 300\nv2i_m = 600\ncutoff_v2v_m = 450\ncutoff_v2i_m = 900\n";
    let ch = Channel::new(plan(text), 9, STEP);
    for (v2i, d) in [(false, 150.0), (false, 300.0), (true, 300.0), (true, 600.0)] {
        let expected = ch.reception_probability(v2i, d);
        let (s, r) = if v2i { (RSU_ID, 2) } else { (1, 2) };
        let mut links = LinkStates::new(&[1, 2, RSU_ID]);
        let n = 20_000;
        let mut delivered = 0;
        for seq in 0..n {
            match ch.decide(
                &mut links,
                &rx(MsgClass::Bsm, s, r, seq, d, seq as f64 * 0.1),
            ) {
                Outcome::Delivered { .. } => delivered += 1,
                Outcome::Dropped(reason) => assert_eq!(reason, DropReason::Fading),
            }
        }
        let ratio = delivered as f64 / n as f64;
        eprintln!("Nakagami v2i {v2i}, {d} m: delivered {ratio:.4}, model {expected:.4}");
        assert!(
            (ratio - expected).abs() < 0.02,
            "v2i {v2i}, {d} m: {ratio} vs {expected}"
        );
    }
    // V2I at R (600 m) equals V2V at its R (300 m).
    assert!((ch.reception_probability(true, 600.0) - 0.423_190_081_1).abs() < 1e-9);
    let mut links = LinkStates::new(&[1, 2, RSU_ID]);
    for seq in 0..1000 {
        assert_eq!(
            ch.decide(&mut links, &bsm(seq, 450.1)),
            Outcome::Dropped(DropReason::OutOfRange)
        );
        assert_eq!(
            ch.decide(&mut links, &rx(MsgClass::Spat, RSU_ID, 2, seq, 900.1, 0.0)),
            Outcome::Dropped(DropReason::OutOfRange)
        );
        assert_ne!(
            ch.decide(&mut links, &rx(MsgClass::Spat, RSU_ID, 2, seq, 450.1, 0.0)),
            Outcome::Dropped(DropReason::OutOfRange)
        );
    }
}

#[test]
fn distance_dependent_m_follows_the_steps() {
    let text = "[range]\nv2v_m = 300\nnakagami_m = 1.5\n\
                    m_steps = [{ from_m = 80.0, m = 0.75 }]\n";
    let ch = Channel::new(plan(text), 1, STEP);
    assert_eq!(ch.plan().range.m_at(79.9), 1.5);
    assert_eq!(ch.plan().range.m_at(80.0), 0.75);
    let p = ch.reception_probability(false, 100.0);
    assert!((p - gamma_q(0.75, 0.75 * (1.0f64 / 9.0))).abs() < 1e-12);
}

#[test]
fn scheduled_faults_drop_exactly_inside_their_window() {
    let window = |fault| Scheduled {
        fault,
        class: None,
        from_s: 2.0,
        to_s: Some(5.0),
    };
    let cases: [(Fault, Reception, Reception); 5] = [
        (
            Fault::RadioSilent { car: 1 },
            rx(MsgClass::Spat, RSU_ID, 1, 0, 1.0, 0.0),
            rx(MsgClass::Spat, RSU_ID, 2, 0, 1.0, 0.0),
        ),
        (
            Fault::LinkDown {
                sender: 1,
                receiver: 2,
                one_way: false,
            },
            rx(MsgClass::Bsm, 2, 1, 0, 1.0, 0.0),
            rx(MsgClass::Bsm, 1, 3, 0, 1.0, 0.0),
        ),
        (
            Fault::RsuDown,
            rx(MsgClass::Bsm, 1, RSU_ID, 0, 1.0, 0.0),
            rx(MsgClass::Bsm, 1, 2, 0, 1.0, 0.0),
        ),
        (
            Fault::V2vDown,
            rx(MsgClass::Bsm, 1, 2, 0, 1.0, 0.0),
            rx(MsgClass::Bsm, 1, RSU_ID, 0, 1.0, 0.0),
        ),
        (
            Fault::LinkDown {
                sender: RSU_ID,
                receiver: 2,
                one_way: true,
            },
            rx(MsgClass::Map, RSU_ID, 2, 0, 1.0, 0.0),
            rx(MsgClass::Bsm, 2, RSU_ID, 0, 1.0, 0.0),
        ),
    ];
    for (fault, hit, miss) in cases {
        let mut p = FaultPlan::ideal();
        p.scheduled.push(window(fault));
        let ch = Channel::new(p, 0, STEP);
        let mut links = LinkStates::new(&[1, 2, 3, RSU_ID]);
        for k in 0..800u32 {
            let t = k as f64 * STEP;
            let inside = (200..500).contains(&k);
            let at = |r: &Reception| Reception {
                sent_t_s: t,
                seq: k,
                ..*r
            };
            let o = ch.decide(&mut links, &at(&hit));
            if inside {
                assert_eq!(
                    o,
                    Outcome::Dropped(DropReason::Scheduled),
                    "{fault:?} at {t}"
                );
            } else {
                assert!(o.is_delivered(), "{fault:?} at {t}");
            }
            assert!(
                ch.decide(&mut links, &at(&miss)).is_delivered(),
                "{fault:?}"
            );
        }
    }
    // A class filter limits the fault to that class.
    let mut p = FaultPlan::ideal();
    p.scheduled.push(Scheduled {
        class: Some(MsgClass::Spat),
        ..window(Fault::RsuDown)
    });
    let ch = Channel::new(p, 0, STEP);
    let mut links = LinkStates::new(&[1, RSU_ID]);
    let spat = rx(MsgClass::Spat, RSU_ID, 1, 0, 1.0, 3.0);
    let map = rx(MsgClass::Map, RSU_ID, 1, 0, 1.0, 3.0);
    assert!(!ch.decide(&mut links, &spat).is_delivered());
    assert!(ch.decide(&mut links, &map).is_delivered());
}

#[test]
fn decisions_are_deterministic_and_depend_on_the_seed() {
    let text = "[loss]\np = 0.3\n[latency]\nfixed_ms = 10\njitter = \"normal\"\njitter_ms = 20\n\
                    [burst]\np = 0.05\nr = 0.3\n[range]\nv2v_m = 200\n";
    let a = Channel::new(plan(text), 1234, STEP);
    let b = Channel::new(plan(text), 1234, STEP);
    let c = Channel::new(plan(text), 1235, STEP);
    let run = |ch: &Channel| {
        let mut links = LinkStates::new(&[1, 2]);
        (0..2000)
            .map(|seq| ch.decide(&mut links, &bsm(seq, 150.0)))
            .collect::<Vec<_>>()
    };
    let (ra, rb, rc) = (run(&a), run(&b), run(&c));
    assert_eq!(ra, rb);
    let differ = ra.iter().zip(&rc).filter(|(x, y)| x != y).count();
    assert!(differ > 500, "only {differ} of 2000 differ");
    // Other inputs of the hash change the pattern too: receiver, send time.
    let mut links = LinkStates::new(&[1, 2]);
    let other_rx: Vec<Outcome> = (0..2000)
        .map(|seq| {
            a.decide(
                &mut links,
                &rx(MsgClass::Bsm, 1, 3, seq, 150.0, seq as f64 * 0.1),
            )
        })
        .collect();
    assert!(ra.iter().zip(&other_rx).filter(|(x, y)| x != y).count() > 500);
}

#[test]
fn drop_reasons_have_stable_codes_and_names() {
    for (i, r) in DropReason::ALL.iter().enumerate() {
        assert_eq!(*r as u8 as usize, i);
        assert_eq!(DropReason::from_u8(i as u8), Some(*r));
        assert_eq!(
            serde_json::to_string(r).expect("json"),
            format!("\"{}\"", r.as_str())
        );
    }
    assert_eq!(DropReason::from_u8(DropReason::ALL.len() as u8), None);
}

#[test]
fn overrides_apply_per_class_and_per_sending_car() {
    let text = "[loss]\np = 0.0\n[class.spat.loss]\np = 1.0\n[class.map.latency]\nfixed_ms = 55\n\
                    [[car]]\nid = 3\nloss = { p = 1.0 }\nlatency = { fixed_ms = 35 }\n";
    let ch = Channel::new(plan(text), 0, STEP);
    let mut links = LinkStates::new(&[1, 2, 3, RSU_ID]);
    let d = |ch: &Channel, links: &mut LinkStates, class, s, r| {
        ch.decide(links, &rx(class, s, r, 0, 1.0, 0.0))
    };
    use MsgClass::*;
    assert_eq!(
        d(&ch, &mut links, Spat, RSU_ID, 1),
        Outcome::Dropped(DropReason::RandomLoss)
    );
    assert_eq!(
        d(&ch, &mut links, Map, RSU_ID, 1),
        Outcome::Delivered { latency_ticks: 6 }
    );
    assert_eq!(
        d(&ch, &mut links, Bsm, 3, 1),
        Outcome::Dropped(DropReason::RandomLoss)
    );
    // Receiving is not sending: car 3 hears car 1.
    assert_eq!(
        d(&ch, &mut links, Bsm, 1, 3),
        Outcome::Delivered { latency_ticks: 1 }
    );
    assert!((ch.plan().max_latency_s() - 0.055).abs() < 1e-12);
}

#[test]
fn the_rsu_range_cuts_v2i_both_ways_and_never_v2v() {
    let ch = Channel::new(FaultPlan::ideal(), 4, STEP).with_rsu_ranges_m([Some(250.0)]);
    let mut links = LinkStates::new(&[1, 2, RSU_ID]);
    for seq in 0..200 {
        // RSU to car and car to RSU, just outside and just inside.
        for (class, s, r) in [(MsgClass::Spat, RSU_ID, 2), (MsgClass::Bsm, 2, RSU_ID)] {
            let far = ch.decide(&mut links, &rx(class, s, r, seq, 250.1, 0.0));
            assert_eq!(far, Outcome::Dropped(DropReason::OutOfRange));
            let near = ch.decide(&mut links, &rx(class, s, r, seq, 249.9, 0.0));
            assert!(matches!(near, Outcome::Delivered { .. }), "{near:?}");
        }
        // Car to car is not the RSU's radio.
        let v2v = ch.decide(&mut links, &bsm(seq, 400.0));
        assert!(matches!(v2v, Outcome::Delivered { .. }), "{v2v:?}");
    }
    // With the fault plan's own V2I cut the shorter one holds.
    let cut = plan("[range]\ncutoff_v2i_m = 100\n");
    let ch = Channel::new(cut, 4, STEP).with_rsu_ranges_m([Some(250.0)]);
    let d = ch.decide(&mut links, &rx(MsgClass::Spat, RSU_ID, 2, 0, 150.0, 0.0));
    assert_eq!(d, Outcome::Dropped(DropReason::OutOfRange));
}
