//! Unit tests of `faults`.

use super::*;

/// A valid plan using every table; tests break it one line at a time.
const BASE: &str = r#"# test plan
[range]
v2v_m = 300.0
v2i_m = 500.0
cutoff_v2v_m = 600.0
cutoff_v2i_m = 900.0
nakagami_m = 1.5
m_steps = [{ from_m = 80.0, m = 0.75 }]

[latency]
fixed_ms = 20.0
jitter = "uniform"
jitter_ms = 10.0

[loss]
p = 0.1

[burst]
p = 0.05
r = 0.25

[class.spat.latency]
fixed_ms = 15.0

[class.plan.loss]
p = 0.0

[[car]]
id = 3
loss = { p = 0.5 }

[[scheduled]]
kind = "rsu_down"
from_s = 30.0
to_s = 32.0

[[scheduled]]
kind = "radio_silent"
car = 2
from_s = 10.0
to_s = 20.0

[[scheduled]]
kind = "link_down"
sender = 1
receiver = "rsu"

[[scheduled]]
kind = "gps_error"
car = 1
bias_m = 5.0
noise_m = 1.0
"#;

const FILE: &str = "fleets/faults/test.toml";

fn with(from: &str, to: &str) -> String {
    assert_eq!(
        BASE.matches(from).count(),
        1,
        "{from:?} must occur once in BASE"
    );
    BASE.replacen(from, to, 1)
}

fn error_of(text: &str) -> FaultPlanError {
    match FaultPlan::from_toml_str(text, FILE) {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(e) => e,
    }
}

/// 1-based line of the first occurrence of `needle` in `text`.
fn line_of(text: &str, needle: &str) -> usize {
    let at = text
        .find(needle)
        .unwrap_or_else(|| panic!("{needle:?} not in the text"));
    text[..at].matches('\n').count() + 1
}

/// Replaces `from` by `to` in BASE and checks that the error names `key`, the line
/// of `at` in the new text (the last line of `to` if `at` is empty), and contains
/// `message`.
fn assert_error(from: &str, to: &str, at: &str, key: &str, message: &str) -> FaultPlanError {
    let text = with(from, to);
    let e = error_of(&text);
    let line = if at.is_empty() {
        let to = to.trim_end_matches('\n');
        let offset = BASE.find(from).unwrap_or(0) + to.rfind('\n').map_or(0, |i| i + 1);
        text[..offset].matches('\n').count() + 1
    } else {
        line_of(&text, at)
    };
    assert_eq!(e.key.as_deref(), Some(key), "{e}");
    assert_eq!(e.line, Some(line), "{e}");
    assert!(e.column.is_some(), "{e}");
    assert!(e.message.contains(message), "{e}");
    assert!(e.to_string().starts_with(&format!("{FILE}:{line}:")), "{e}");
    e
}

fn base() -> FaultPlan {
    FaultPlan::from_toml_str(BASE, FILE).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn the_base_plan_parses_into_what_it_says() {
    let p = base();
    assert_eq!(p.range.v2v_m, Some(300.0));
    assert_eq!(p.range.cutoff_v2i_m, Some(900.0));
    assert_eq!(
        p.range.m_steps,
        vec![MStep {
            from_m: 80.0,
            m: 0.75
        }]
    );
    assert_eq!(
        p.latency,
        Latency {
            fixed_ms: 20.0,
            jitter: Jitter::Uniform,
            jitter_ms: 10.0
        }
    );
    assert_eq!(p.loss_p, 0.1);
    assert_eq!(
        p.burst,
        Some(Burst {
            p: 0.05,
            r: 0.25,
            bad_loss: 1.0,
            good_loss: 0.0
        })
    );
    assert_eq!(
        p.class_overrides(MsgClass::Spat).latency.fixed_ms,
        Some(15.0)
    );
    assert_eq!(p.class_overrides(MsgClass::Plan).loss_p, Some(0.0));
    assert_eq!(p.cars[0].id, 3);
    assert_eq!(p.scheduled.len(), 4);
    assert_eq!(
        p.scheduled[2].fault,
        Fault::LinkDown {
            sender: 1,
            receiver: RSU_ID,
            one_way: false
        }
    );
    assert_eq!(p.scheduled[2].to_s, None);
    // Effective parameters: plan, then class, then sending car.
    let spat = p.link_params(MsgClass::Spat, RSU_ID);
    assert_eq!(spat.latency.fixed_ms, 15.0);
    assert_eq!(spat.latency.jitter, Jitter::Uniform);
    assert_eq!(p.link_params(MsgClass::Bsm, 3).loss_p, 0.5);
    assert_eq!(p.link_params(MsgClass::Bsm, 1).loss_p, 0.1);
    assert_eq!(p.link_params(MsgClass::Plan, RSU_ID).loss_p, 0.0);
    assert!((p.max_latency_s() - 0.030).abs() < 1e-12);
}

#[test]
fn an_empty_plan_is_the_ideal_channel() {
    assert_eq!(
        FaultPlan::from_toml_str("# nothing\n", FILE),
        Ok(FaultPlan::ideal())
    );
    assert_eq!(FaultPlan::default(), FaultPlan::ideal());
    assert_eq!(FaultPlan::ideal().latency.fixed_ms, 10.0);
}

fn round_trip(p: &FaultPlan) {
    let text = toml::to_string(p).expect("serialises");
    let back =
        FaultPlan::from_toml_str(&text, "written.toml").unwrap_or_else(|e| panic!("{e}\n{text}"));
    assert_eq!(&back, p, "{text}");
}

#[test]
fn a_plan_written_as_toml_reads_back_equal() {
    round_trip(&FaultPlan::ideal());
    round_trip(&base());
    let mut p = base();
    p.set("car.7.latency.fixed_ms", 12.5).expect("set");
    p.set("class.map.burst.r", 0.125).expect("set");
    p.scheduled.push(Scheduled {
        fault: Fault::LinkDown {
            sender: RSU_ID,
            receiver: 4,
            one_way: true,
        },
        class: Some(MsgClass::Spat),
        from_s: 0.1,
        to_s: Some(1.0 / 3.0),
    });
    p.scheduled.push(Scheduled {
        fault: Fault::V2vDown,
        class: None,
        from_s: 0.0,
        to_s: None,
    });
    round_trip(&p);
    for (name, text) in EXAMPLES {
        round_trip(&FaultPlan::from_toml_str(text, name).expect("example"));
    }
}

#[test]
fn a_malformed_sender_is_a_car_or_the_rsu_and_named_once() {
    let plan = |body: &str| {
        FaultPlan::from_toml_str(
            &format!("[[scheduled]]\nkind = \"malformed\"\n{body}"),
            FILE,
        )
    };
    let rsu = plan("sender = \"rsu\"\nfrom_s = 5.0\n").expect("rsu");
    assert_eq!(rsu.scheduled[0].fault, Fault::Malformed { sender: RSU_ID });
    assert!(rsu.malformed_at(RSU_ID, 5.0) && !rsu.malformed_at(RSU_ID, 4.9));
    assert!(!rsu.malformed_at(3, 6.0));
    round_trip(&rsu);
    let car = plan("car = 3\n").expect("car");
    assert!(car.malformed_at(3, 0.0) && !car.malformed_at(RSU_ID, 0.0));
    round_trip(&car);
    let e = plan("car = 3\nsender = \"rsu\"\n").unwrap_err();
    assert_eq!(e.key.as_deref(), Some("scheduled[0].sender"), "{e}");
    assert!(e.message.contains("not both"), "{e}");
    let e = plan("sender = 4\n").unwrap_err();
    assert!(e.message.contains("write `car = 4`"), "{e}");
    let e = plan("from_s = 1.0\n").unwrap_err();
    assert_eq!(e.key.as_deref(), Some("scheduled[0].car"), "{e}");
    assert!(e.message.contains("sender = \"rsu\""), "{e}");
    let e = plan("car = 3\nbias_m = 1.0\n").unwrap_err();
    assert!(e.message.contains("does not apply"), "{e}");
}

const EXAMPLES: [(&str, &str); 5] = [
    (
        "lossy.toml",
        include_str!("../../../fleets/faults/lossy.toml"),
    ),
    (
        "bursty.toml",
        include_str!("../../../fleets/faults/bursty.toml"),
    ),
    (
        "range.toml",
        include_str!("../../../fleets/faults/range.toml"),
    ),
    (
        "outages.toml",
        include_str!("../../../fleets/faults/outages.toml"),
    ),
    (
        "urban.toml",
        include_str!("../../../fleets/faults/urban.toml"),
    ),
];

#[test]
fn the_example_plans_parse_and_name_only_paper_cars() {
    let ids: Vec<u32> = crate::fleet::Fleet::paper()
        .cars
        .iter()
        .map(|c| c.id)
        .collect();
    for (name, text) in EXAMPLES {
        let p = FaultPlan::from_toml_str(text, name).unwrap_or_else(|e| panic!("{e}"));
        p.check_cars(&ids, name).unwrap_or_else(|e| panic!("{e}"));
        assert!(p != FaultPlan::ideal(), "{name} does something");
    }
}

// --- errors from toml and serde ---------------------------------------------------

#[test]
fn unknown_key() {
    let e = assert_error(
        "p = 0.1\n",
        "p = 0.1\nq = 0.2\n",
        "",
        "loss.q",
        "unknown field `q`",
    );
    assert!(e.message.contains("expected `p`"), "{e}");
    assert_error(
        "[class.plan.loss]",
        "[class.bike.loss]",
        "",
        "class.bike",
        "unknown field `bike`",
    );
}

#[test]
fn wrong_type() {
    assert_error(
        "fixed_ms = 20.0",
        "fixed_ms = \"fast\"",
        "",
        "latency.fixed_ms",
        "invalid type",
    );
    assert_error(
        "car = 2\n",
        "car = \"two\"\n",
        "",
        "scheduled[1].car",
        "invalid type",
    );
}

#[test]
fn unknown_jitter_distribution() {
    assert_error(
        "jitter = \"uniform\"",
        "jitter = \"gamma\"",
        "",
        "latency.jitter",
        "unknown variant `gamma`, expected one of `none`, `uniform`, `normal`, `exponential`",
    );
}

#[test]
fn missing_burst_rate() {
    let e = error_of(&with("r = 0.25\n", ""));
    assert_eq!(e.key.as_deref(), Some("burst.r"), "{e}");
    assert!(e.message.contains("missing field `r`"), "{e}");
}

#[test]
fn a_link_end_is_a_car_or_the_rsu() {
    assert_error(
        "receiver = \"rsu\"",
        "receiver = \"obu\"",
        "",
        "scheduled[2].receiver",
        "expected a car id or \"rsu\", got \"obu\"",
    );
}

// --- semantic checks --------------------------------------------------------------

#[test]
fn probabilities_must_be_in_0_1() {
    assert_error(
        "p = 0.1",
        "p = 1.5",
        "",
        "loss.p",
        "must be a probability between 0 and 1, got 1.5",
    );
    assert_error("p = 0.05", "p = -0.05", "", "burst.p", "got -0.05");
    assert_error(
        "loss = { p = 0.5 }",
        "loss = { p = 2 }",
        "",
        "car[0].loss.p",
        "between 0 and 1",
    );
    assert_error(
        "r = 0.25",
        "r = 0.25\nbad_loss = 1.1",
        "",
        "burst.bad_loss",
        "between 0 and 1",
    );
    assert_error(
        "[class.plan.loss]\np = 0.0",
        "[class.plan.loss]\np = nan",
        "",
        "class.plan.loss.p",
        "finite",
    );
}

#[test]
fn negative_latency() {
    assert_error(
        "fixed_ms = 20.0",
        "fixed_ms = -5",
        "",
        "latency.fixed_ms",
        "must not be negative, got -5 ms",
    );
    assert_error(
        "fixed_ms = 15.0",
        "fixed_ms = -1.0",
        "",
        "class.spat.latency.fixed_ms",
        "got -1 ms",
    );
    assert_error(
        "jitter_ms = 10.0",
        "jitter_ms = -10.0",
        "",
        "latency.jitter_ms",
        "must not be negative",
    );
}

#[test]
fn jitter_needs_a_distribution() {
    assert_error(
        "jitter = \"uniform\"\n",
        "",
        "jitter_ms = 10.0",
        "latency.jitter_ms",
        "distribution is \"none\"",
    );
    // Zero is fine.
    let text = with("jitter = \"uniform\"\njitter_ms = 10.0", "jitter_ms = 0");
    assert!(FaultPlan::from_toml_str(&text, FILE).is_ok());
}

#[test]
fn negative_range() {
    assert_error(
        "v2v_m = 300.0",
        "v2v_m = -300.0",
        "",
        "range.v2v_m",
        "must be greater than 0, got -300 m",
    );
    assert_error(
        "cutoff_v2i_m = 900.0",
        "cutoff_v2i_m = 0",
        "",
        "range.cutoff_v2i_m",
        "greater than 0",
    );
    assert_error(
        "nakagami_m = 1.5",
        "nakagami_m = 0.4",
        "",
        "range.nakagami_m",
        "at least 0.5",
    );
    assert_error(
        "m_steps = [{ from_m = 80.0, m = 0.75 }]",
        "m_steps = [{ from_m = 80.0, m = 0.75 }, { from_m = 50.0, m = 1 }]",
        "",
        "range.m_steps[1].from_m",
        "greater than the previous step's from_m (80 m)",
    );
}

#[test]
fn from_after_to() {
    assert_error(
        "to_s = 20.0",
        "to_s = 5.0",
        "",
        "scheduled[1].to_s",
        "must be after from_s (10 s), got 5 s",
    );
    assert_error(
        "to_s = 32.0",
        "to_s = 30.0",
        "",
        "scheduled[0].to_s",
        "after from_s",
    );
    assert_error(
        "from_s = 30.0",
        "from_s = -1.0",
        "",
        "scheduled[0].from_s",
        "must not be negative",
    );
}

#[test]
fn unknown_scheduled_kind() {
    assert_error(
        "kind = \"rsu_down\"",
        "kind = \"rsu_off\"",
        "",
        "scheduled[0].kind",
        "unknown kind \"rsu_off\": expected one of \"radio_silent\", \"link_down\"",
    );
}

#[test]
fn keys_that_do_not_fit_the_kind() {
    assert_error(
        "kind = \"rsu_down\"\n",
        "kind = \"rsu_down\"\ncar = 3\n",
        "",
        "scheduled[0].car",
        "`car` does not apply to kind \"rsu_down\"",
    );
    // A missing key is reported at the table's header.
    let e = assert_error(
        "kind = \"radio_silent\"\ncar = 2\n",
        "kind = \"radio_silent\"\n",
        "[[scheduled]]\nkind = \"radio_silent\"",
        "scheduled[1].car",
        "missing key `car`",
    );
    assert!(e.message.contains("radio_silent"), "{e}");
    assert_error(
        "receiver = \"rsu\"",
        "receiver = 1",
        "",
        "scheduled[2].receiver",
        "two different ends",
    );
    assert_error(
        "noise_m = 1.0",
        "noise_m = -1.0",
        "",
        "scheduled[3].noise_m",
        "must not be negative",
    );
}

#[test]
fn a_car_has_one_overrides_table() {
    assert_error(
        "loss = { p = 0.5 }\n",
        "loss = { p = 0.5 }\n\n[[car]]\nid = 3\n",
        "",
        "car[1].id",
        "car 3 has overrides twice",
    );
}

#[test]
fn the_first_error_in_the_file_is_reported() {
    let text = with("to_s = 20.0", "to_s = 5.0").replace("v2i_m = 500.0", "v2i_m = -1");
    let e = error_of(&text);
    assert_eq!(e.key.as_deref(), Some("range.v2i_m"), "{e}");
}

#[test]
fn unknown_car_in_check_cars() {
    let p = base();
    assert_eq!(p.check_cars(&[1, 2, 3], FILE), Ok(()));
    let e = p
        .check_cars(&[1, 3, 4], FILE)
        .expect_err("car 2 is not there");
    assert_eq!(e.key.as_deref(), Some("scheduled[1].car"), "{e}");
    assert_eq!(e.line, Some(line_of(BASE, "car = 2")), "{e}");
    assert_eq!(e.message, "car 2 is not in the fleet (its cars: 1, 3, 4)");
    assert_eq!(
        e.to_string(),
        format!(
            "{FILE}:{}:7: scheduled[1].car: car 2 is not in the fleet (its cars: 1, 3, 4)",
            line_of(BASE, "car = 2")
        )
    );
    // The first in the file: [[car]] id = 3 comes before the scheduled faults.
    let e = p.check_cars(&[4], FILE).expect_err("none there");
    assert_eq!(e.key.as_deref(), Some("car[0].id"), "{e}");
    assert_eq!(e.line, Some(line_of(BASE, "id = 3")), "{e}");
    // The RSU is always there.
    let rsu = with("sender = 1", "sender = 2");
    let p = FaultPlan::from_toml_str(&rsu, FILE).expect("valid");
    assert_eq!(p.check_cars(&[1, 2, 3], FILE), Ok(()));
    // A plan written back and read again still points at lines.
    let e = base().check_cars(&[1, 2], "x.toml").expect_err("car 3");
    assert_eq!(e.key.as_deref(), Some("car[0].id"));
}

// --- sweep settings ---------------------------------------------------------------

#[test]
fn set_changes_one_key() {
    let mut p = FaultPlan::ideal();
    p.set("loss.p", 0.25).expect("loss.p");
    assert_eq!(p.loss_p, 0.25);
    p.set("latency.fixed_ms", 40.0).expect("fixed");
    assert_eq!(p.latency.fixed_ms, 40.0);
    p.set("range.v2v_m", 250.0).expect("range");
    p.set("range.cutoff_v2i_m", 800.0).expect("cutoff");
    p.set("range.nakagami_m", 1.0).expect("m");
    p.set("range.path_loss_exponent", 2.5).expect("alpha");
    assert_eq!(p.range.v2v_m, Some(250.0));
    assert_eq!(p.range.cutoff_v2i_m, Some(800.0));
    assert_eq!((p.range.nakagami_m, p.range.path_loss_exponent), (1.0, 2.5));
    p.set("burst.p", 0.1).expect("burst.p");
    assert_eq!(
        p.burst,
        Some(Burst {
            p: 0.1,
            ..Burst::NEUTRAL
        })
    );
    p.set("burst.r", 0.5).expect("burst.r");
    p.set("burst.bad_loss", 0.9).expect("bad");
    p.set("burst.good_loss", 0.01).expect("good");
    assert_eq!(
        p.burst,
        Some(Burst {
            p: 0.1,
            r: 0.5,
            bad_loss: 0.9,
            good_loss: 0.01
        })
    );
    p.set("class.spat.loss.p", 0.5).expect("class");
    p.set("class.spat.latency.fixed_ms", 5.0)
        .expect("class latency");
    p.set("class.bsm.burst.p", 0.2).expect("class burst");
    assert_eq!(p.class_overrides(MsgClass::Spat).loss_p, Some(0.5));
    assert_eq!(
        p.class_overrides(MsgClass::Bsm).burst.map(|b| b.r),
        Some(0.5)
    );
    p.set("car.4.loss.p", 1.0).expect("car");
    p.set("car.4.latency.fixed_ms", 100.0).expect("car latency");
    assert_eq!(p.cars.len(), 1);
    assert_eq!(p.link_params(MsgClass::Bsm, 4).loss_p, 1.0);
    assert!((p.max_latency_s() - 0.1).abs() < 1e-12);
    // jitter_ms needs a distribution.
    let e = p
        .set("latency.jitter_ms", 5.0)
        .expect_err("no distribution");
    assert_eq!(e.key.as_deref(), Some("latency.jitter_ms"));
    let mut b = base();
    b.set("latency.jitter_ms", 5.0)
        .expect("uniform in the base");
    assert_eq!(b.latency.jitter_ms, 5.0);
    b.set("car.3.latency.jitter_ms", 1.0).expect("car jitter");
}

#[test]
fn bad_set_key() {
    let mut p = base();
    let before = p.clone();
    for key in [
        "loss.q",
        "losses.p",
        "burst",
        "range.v2x_m",
        "class.bike.loss.p",
        "car.x.loss.p",
        "car.3.range.v2v_m",
        "",
    ] {
        let e = p.set(key, 0.5).expect_err(key);
        assert_eq!(e.key.as_deref(), Some(key), "{e}");
        assert!(e.message.contains("unknown sweep key"), "{e}");
        assert_eq!(
            e.to_string(),
            format!("sweep setting: {key}: {}", e.message)
        );
    }
    for (key, value, message) in [
        ("loss.p", 1.5, "between 0 and 1"),
        ("burst.r", -0.1, "between 0 and 1"),
        ("latency.fixed_ms", -1.0, "must not be negative, got -1 ms"),
        ("range.v2v_m", 0.0, "greater than 0, got 0 m"),
        ("range.nakagami_m", 0.25, "at least 0.5"),
        ("class.map.loss.p", f64::NAN, "finite"),
    ] {
        let e = p.set(key, value).expect_err(key);
        assert_eq!(e.key.as_deref(), Some(key), "{e}");
        assert!(e.message.contains(message), "{e}");
    }
    assert_eq!(p, before, "a failed set changes nothing");
}

// --- GPS error --------------------------------------------------------------------

#[test]
fn gps_error_is_bias_plus_normal_noise_per_seq() {
    let p = base();
    let n = 20_000;
    let errors: Vec<f64> = (0..n).map(|seq| p.gps_error_m(9, 1, seq, 1.0)).collect();
    let mean = errors.iter().sum::<f64>() / n as f64;
    let sd = (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    eprintln!("GPS error: mean {mean:.4} m (bias 5), sd {sd:.4} m (noise 1)");
    assert!((mean - 5.0).abs() < 0.05, "{mean}");
    assert!((sd - 1.0).abs() < 0.05, "{sd}");
    // Pure: same inputs, same error; other car, no error.
    assert_eq!(p.gps_error_m(9, 1, 17, 1.0), p.gps_error_m(9, 1, 17, 50.0));
    assert_ne!(p.gps_error_m(9, 1, 17, 1.0), p.gps_error_m(10, 1, 17, 1.0));
    assert_eq!(p.gps_error_m(9, 2, 17, 1.0), 0.0);
    assert_eq!(FaultPlan::ideal().gps_error_m(9, 1, 17, 1.0), 0.0);
    // With a window: nothing outside it.
    let text = with("noise_m = 1.0", "noise_m = 0.0\nfrom_s = 5.0\nto_s = 6.0");
    let p = FaultPlan::from_toml_str(&text, FILE).expect("valid");
    assert_eq!(p.gps_error_m(9, 1, 0, 4.99), 0.0);
    assert_eq!(p.gps_error_m(9, 1, 0, 5.0), 5.0);
    assert_eq!(p.gps_error_m(9, 1, 0, 6.0), 0.0);
}

#[test]
fn units_come_from_key_suffixes() {
    assert_eq!(unit_of("latency.fixed_ms"), " ms");
    assert_eq!(unit_of("range.v2v_m"), " m");
    assert_eq!(unit_of("scheduled[0].to_s"), " s");
    assert_eq!(unit_of("loss.p"), "");
}

/// A latency whose hold buffers no machine has is bad input, not a crash of every
/// child allocating 604 GB (issue 14).
#[test]
fn a_latency_beyond_ten_seconds_is_refused() {
    assert_error(
        "fixed_ms = 20.0",
        "fixed_ms = 1e12",
        "",
        "latency.fixed_ms",
        "must be between 0 and 10000 ms",
    );
    assert_error(
        "jitter_ms = 10.0",
        "jitter_ms = 10001.0",
        "",
        "latency.jitter_ms",
        "got 10001 ms",
    );
    assert_error(
        "[class.spat.latency]\nfixed_ms = 15.0",
        "[class.spat.latency]\nfixed_ms = 2e4",
        "",
        "class.spat.latency.fixed_ms",
        "lost, not late",
    );
}

/// On an arterial every intersection has its RSU on the air; `"rsu"` in a fault
/// plan names all of them, in every kind that names a node.
#[test]
fn rsu_names_every_rsu_of_an_arterial() {
    let second = crate::msg::rsu_id(1);
    let rx = |sender: u32, receiver: u32| Reception {
        class: MsgClass::Spat,
        sender,
        receiver,
        seq: 1,
        distance_m: 10.0,
        sent_t_s: 6.0,
    };
    let plan = |body: &str| FaultPlan::from_toml_str(&format!("[[scheduled]]\n{body}"), FILE);
    let link = plan("kind = \"link_down\"\nsender = \"rsu\"\nreceiver = 2\none_way = true\n")
        .expect("link");
    assert!(link.scheduled_drop(&rx(RSU_ID, 2)) && link.scheduled_drop(&rx(second, 2)));
    assert!(!link.scheduled_drop(&rx(second, 3)) && !link.scheduled_drop(&rx(2, second)));
    let down = plan("kind = \"rsu_down\"\n").expect("down");
    assert!(down.scheduled_drop(&rx(second, 2)) && down.scheduled_drop(&rx(2, second)));
    assert!(!down.scheduled_drop(&rx(1, 2)));
    let bad = plan("kind = \"malformed\"\nsender = \"rsu\"\n").expect("malformed");
    assert!(bad.malformed_at(second, 0.0) && !bad.malformed_at(2, 0.0));
    assert!(Reception { ..rx(second, 2) }.is_v2i() && !rx(1, 2).is_v2i());
}
