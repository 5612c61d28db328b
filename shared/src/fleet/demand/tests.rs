//! Unit tests of `demand` and of the arterial form of a fleet (`intersection`).

use crate::fleet::*;

const FILE: &str = "fleets/arterial-test.toml";

/// Two intersections 250 m apart and one flow on both lanes.
const ARTERIAL: &str = r#"[road]
lanes = ["a", "b"]
speed_limit_mps = 13.89
exit_distance_m = 100.0
lane_width_m = 3.5
lane_change_s = 3.0
entry_distance_m = 300.0

[[intersection]]
id = 11
stop_line_m = 0.0
rsu_range_m = 300.0
[intersection.signal]
offset_s = 0.0
phases = [
    { state = "red", duration_s = 30.0 },
    { state = "green", duration_s = 27.0 },
    { state = "yellow", duration_s = 3.0 },
]

[[intersection]]
id = 12
stop_line_m = 250.0
[intersection.signal]
offset_s = 18.0
phases = [
    { state = "red", duration_s = 30.0 },
    { state = "green", duration_s = 27.0 },
    { state = "yellow", duration_s = 3.0 },
]

[[flow]]
vehicles_per_hour = 700.0
to_s = 600.0
speed_min_mps = 11.0
speed_max_mps = 13.89
"#;

fn arterial() -> Fleet {
    Fleet::from_toml_str(ARTERIAL, FILE).unwrap_or_else(|e| panic!("{e}"))
}

fn error_of(text: &str) -> InputError {
    match Fleet::from_toml_str(text, FILE) {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(e) => e,
    }
}

/// ARTERIAL with `from` (once in it) replaced by `to`: the error names `key`, the
/// line where `to` ends and contains `message`.
fn assert_error(from: &str, to: &str, key: &str, message: &str) {
    assert_eq!(
        ARTERIAL.matches(from).count(),
        1,
        "{from:?} must occur once"
    );
    let text = ARTERIAL.replacen(from, to, 1);
    let e = error_of(&text);
    let at = ARTERIAL.find(from).unwrap() + to.trim_end().rfind('\n').map_or(0, |i| i + 1);
    let line = text[..at].matches('\n').count() + 1;
    assert_eq!(e.key.as_deref(), Some(key), "{e}");
    assert_eq!(e.line, Some(line), "{e}");
    assert!(
        e.message.contains(message),
        "{e} should contain {message:?}"
    );
    assert_eq!(e.file, FILE);
}

#[test]
fn an_arterial_parses_with_its_intersections_in_order() {
    let f = arterial();
    assert_eq!(f.intersections.len(), 2);
    let (a, b) = (&f.intersections[0], &f.intersections[1]);
    assert_eq!(
        (a.id, a.stop_line_m, a.rsu_x_m, a.rsu_range_m),
        (11, 0.0, 0.0, Some(300.0))
    );
    assert_eq!(
        (b.id, b.stop_line_m, b.rsu_x_m, b.rsu_range_m),
        (12, 250.0, 250.0, None)
    );
    assert_eq!(b.signal.offset_s, 18.0);
    assert!(f.cars.is_empty());
    let flow = &f.flows[0];
    assert_eq!(flow.lanes, vec![0, 1]);
    assert_eq!((flow.from_s, flow.to_s), (0.0, 600.0));
    assert_eq!(flow.arrivals, Arrivals::Poisson);
    assert_eq!(flow.min_headway_s, Flow::DEFAULT_MIN_HEADWAY_S);
    assert_eq!(f.road.entry_distance_m, Some(300.0));
}

#[test]
fn an_arterial_round_trips_through_toml() {
    let f = arterial();
    let text = toml::to_string(&f).expect("serialises");
    assert!(text.contains("[[intersection]]"), "{text}");
    let back = Fleet::from_toml_str(&text, "round trip").unwrap_or_else(|e| panic!("{e}\n{text}"));
    assert_eq!(back, f);
}

#[test]
fn the_paper_fleet_keeps_the_one_intersection_form() {
    let paper = Fleet::paper();
    assert_eq!(paper.intersections.len(), 1);
    assert_eq!(paper.first().id, crate::msg::INTERSECTION_ID);
    let text = toml::to_string(&paper).expect("serialises");
    assert!(!text.contains("intersection"), "{text}");
    assert!(
        text.contains("stop_line_m = 0.0") && text.contains("[signal]"),
        "{text}"
    );
}

#[test]
fn releases_are_a_pure_function_of_the_seed() {
    let f = arterial();
    let a = f.releases(7);
    assert_eq!(a, f.releases(7));
    assert_ne!(a, f.releases(8));
    // Ids in order of entry, entry times sorted, inside the window.
    for (i, r) in a.iter().enumerate() {
        assert_eq!(r.id, 1 + i as u32);
        assert!(r.t_s >= 0.0 && r.wanted_s < 600.0, "{r:?}");
        assert!((11.0..=13.89).contains(&r.speed_mps), "{r:?}");
        assert_eq!(r.distance_m, 300.0);
    }
    assert!(a.windows(2).all(|w| w[0].t_s <= w[1].t_s));
}

#[test]
fn a_poisson_flow_has_its_rate_and_its_headway() {
    let mut f = arterial();
    f.flows[0].to_s = 36_000.0; // ten hours: 7000 a lane expected
    let r = f.releases(3);
    for lane in 0..2 {
        let times: Vec<f64> = r.iter().filter(|r| r.lane == lane).map(|r| r.t_s).collect();
        let n = times.len() as f64;
        // Poisson: the count's standard deviation is sqrt(7000) = 84; 4 sigma.
        assert!(
            (n - 7000.0).abs() < 4.0 * 7000f64.sqrt(),
            "lane {lane}: {n}"
        );
        assert!(times.windows(2).all(|w| w[1] - w[0] >= 1.5 - 1e-9));
        // Exponential gaps have a coefficient of variation near 1 (the minimum
        // headway trims it a little).
        let gaps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
        let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
        let var = gaps.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / gaps.len() as f64;
        let cv = var.sqrt() / mean;
        assert!(cv > 0.8 && cv < 1.05, "lane {lane}: cv {cv}");
    }
    // Some releases waited for the headway, and say so.
    assert!(r.iter().any(|r| r.delay_s() > 0.0));
    assert!(r.iter().all(|r| r.delay_s() >= 0.0));
}

#[test]
fn a_uniform_flow_is_evenly_spaced_from_its_start() {
    let text = ARTERIAL.replace(
        "to_s = 600.0",
        "from_s = 10.0\nto_s = 60.0\narrivals = \"uniform\"",
    );
    let f = Fleet::from_toml_str(&text, FILE).unwrap_or_else(|e| panic!("{e}"));
    let lane_a: Vec<f64> = f
        .releases(0)
        .iter()
        .filter(|r| r.lane == 0)
        .map(|r| r.t_s)
        .collect();
    let period: f64 = 3600.0 / 700.0;
    assert_eq!(lane_a.len(), (50.0 / period).ceil() as usize);
    for (i, t) in lane_a.iter().enumerate() {
        assert!((t - (10.0 + i as f64 * period)).abs() < 1e-9, "{lane_a:?}");
    }
}

#[test]
fn flow_cars_are_numbered_after_the_listed_cars() {
    let text = format!(
        "{ARTERIAL}\n[[car]]\nid = 40\nlane = \"a\"\nspeed_mps = 10.0\ndistance_m = 200.0\n"
    );
    let f = Fleet::from_toml_str(&text, FILE).unwrap_or_else(|e| panic!("{e}"));
    let r = f.releases(0);
    assert_eq!((r[0].id, r[0].t_s, r[0].flow), (40, 0.0, None));
    assert_eq!((r[1].id, r[1].flow), (41, Some(0)));
}

#[test]
fn both_forms_of_one_intersection_are_refused_together() {
    let text = ARTERIAL.replace(
        "lane_change_s = 3.0",
        "lane_change_s = 3.0\nstop_line_m = 0.0",
    );
    let e = error_of(&text);
    assert_eq!(e.key.as_deref(), Some("road.stop_line_m"), "{e}");
    assert!(e.message.contains("[[intersection]]"), "{e}");
}

#[test]
fn intersections_must_come_in_road_order() {
    assert_error(
        "stop_line_m = 250.0",
        "stop_line_m = -50.0",
        "intersection[1].stop_line_m",
        "not past the stop line of intersection[0] (0 m)",
    );
}

#[test]
fn intersection_ids_are_j2735_ids_and_unique() {
    assert_error("id = 12", "id = 11", "intersection[1].id", "used twice");
    assert_error("id = 12", "id = 70000", "intersection[1].id", "0 to 65535");
}

#[test]
fn an_intersection_signal_is_checked_like_any_signal() {
    assert_error(
        "offset_s = 18.0\nphases = [\n    { state = \"red\", duration_s = 30.0 },",
        "offset_s = 18.0\nphases = [\n    { state = \"red\", duration_s = -30.0 },",
        "intersection[1].signal.phases[0].duration_s",
        "greater than 0",
    );
}

#[test]
fn rsu_range_must_be_positive() {
    assert_error(
        "rsu_range_m = 300.0",
        "rsu_range_m = 0.0",
        "intersection[0].rsu_range_m",
        "greater than 0",
    );
}

#[test]
fn a_flow_needs_an_entry() {
    let text = ARTERIAL.replace("entry_distance_m = 300.0\n", "");
    let e = error_of(&text);
    assert_eq!(e.key.as_deref(), Some("flow[0].vehicles_per_hour"), "{e}");
    assert!(e.message.contains("road.entry_distance_m"), "{e}");
}

#[test]
fn a_flow_is_checked_key_by_key() {
    let cases = [
        (
            "to_s = 600.0",
            "from_s = 700.0\nto_s = 600.0",
            "flow[0].to_s",
            "after from_s",
        ),
        (
            "vehicles_per_hour = 700.0",
            "vehicles_per_hour = 3000.0",
            "flow[0].vehicles_per_hour",
            "less than min_headway_s",
        ),
        (
            "vehicles_per_hour = 700.0",
            "vehicles_per_hour = 0.0",
            "flow[0].vehicles_per_hour",
            "greater than 0",
        ),
        (
            "speed_max_mps = 13.89",
            "speed_max_mps = 20.0",
            "flow[0].speed_max_mps",
            "above road.speed_limit_mps",
        ),
        (
            "speed_min_mps = 11.0",
            "speed_min_mps = 13.0\nlanes = [\"a\", \"c\"]",
            "flow[0].lanes[1]",
            "not in road.lanes",
        ),
        (
            "to_s = 600.0",
            "to_s = 600.0\narrivals = \"bunched\"",
            "flow[0].arrivals",
            "unknown variant",
        ),
        (
            "to_s = 600.0",
            "to_s = 3.6e7",
            "flow[0].to_s",
            "more than the 100000 a run can hold",
        ),
    ];
    for (from, to, key, message) in cases {
        assert_error(from, to, key, message);
    }
}

#[test]
fn min_speed_above_max_speed_is_refused() {
    assert_error(
        "speed_min_mps = 11.0",
        "speed_min_mps = 13.0\nspeed_max_mps_x = 1",
        "flow[0].speed_max_mps_x",
        "unknown field",
    );
    let text = ARTERIAL
        .replace("speed_min_mps = 11.0", "speed_min_mps = 13.5")
        .replace("speed_max_mps = 13.89", "speed_max_mps = 12.0");
    let e = error_of(&text);
    assert_eq!(e.key.as_deref(), Some("flow[0].speed_min_mps"), "{e}");
    assert!(e.message.contains("above speed_max_mps"), "{e}");
}

#[test]
fn a_window_that_overflows_is_over_the_bound() {
    assert_error(
        "to_s = 600.0",
        "to_s = 1e308",
        "flow[0].to_s",
        "a run can hold",
    );
}

#[test]
fn flow_ids_stay_below_the_rsu_id() {
    let text = format!(
        "{ARTERIAL}\n[[car]]\nid = 4294967000\nlane = \"a\"\nspeed_mps = 10.0\ndistance_m = 200.0\n"
    );
    let e = error_of(&text);
    assert_eq!(e.key.as_deref(), Some("flow[0].to_s"), "{e}");
    assert!(e.message.contains("reserved for the RSU"), "{e}");
    let no_flow = &ARTERIAL[..ARTERIAL.find("[[flow]]").unwrap()];
    // Every RSU of an arterial has its id on the air: the 64 ids from FIRST_RSU_ID up.
    for id in [crate::msg::RSU_ID, crate::msg::FIRST_RSU_ID] {
        let text = format!(
            "{no_flow}[[car]]\nid = {id}\nlane = \"a\"\nspeed_mps = 10.0\ndistance_m = 200.0\n"
        );
        let e = error_of(&text);
        assert_eq!(e.key.as_deref(), Some("car[0].id"), "{e}");
    }
}

#[test]
fn a_release_held_back_may_enter_after_the_window() {
    // Every release is wanted inside the window; one the minimum headway held back
    // enters after it was wanted, and may enter after the window's end.
    let mut f = arterial();
    f.flows[0].to_s = 60.0;
    for r in f.releases(1) {
        assert!(r.wanted_s < 60.0, "{r:?}");
        assert!(r.t_s >= r.wanted_s, "{r:?}");
    }
}

/// A run runs its flows as cars entering at their release times: the same cars,
/// written back and read again as `[[car]]`s with `enter_s`, and no flow.
#[test]
fn a_released_fleet_is_its_flows_as_cars_entering_later() {
    let fleet = arterial();
    let releases = fleet.releases(7);
    let released = fleet.clone().released(7);
    assert!(released.flows.is_empty());
    assert_eq!(released.cars.len(), releases.len());
    for (c, r) in released.cars.iter().zip(&releases) {
        assert_eq!((c.id, c.lane, c.enter_s), (r.id, r.lane, r.t_s));
        assert_eq!((c.speed_mps, c.distance_m), (r.speed_mps, r.distance_m));
    }
    assert!(released.cars.iter().any(|c| c.enter_s > 0.0));
    let text = toml::to_string(&released).unwrap();
    let back = Fleet::from_toml_str(&text, "released.toml").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back.cars, released.cars);
    // A fleet without flows is run as it is.
    assert_eq!(Fleet::paper().released(7), Fleet::paper());
}

#[test]
fn enter_s_is_a_time_at_or_after_the_start() {
    let no_flow = &ARTERIAL[..ARTERIAL.find("[[flow]]").unwrap()];
    let car = |enter: &str| {
        format!(
            "{no_flow}[[car]]\nid = 1\nlane = \"a\"\nspeed_mps = 10.0\ndistance_m = 200.0\n\
             {enter}\n[[car]]\nid = 2\nlane = \"a\"\nspeed_mps = 10.0\ndistance_m = 200.0\n"
        )
    };
    let e = error_of(&car("enter_s = -1.0"));
    assert_eq!(e.key.as_deref(), Some("car[0].enter_s"), "{e}");
    // Two cars at one spot overlap at the start, not when one enters later.
    let e = error_of(&car(""));
    assert_eq!(e.key.as_deref(), Some("car[1].distance_m"), "{e}");
    let f = Fleet::from_toml_str(&car("enter_s = 30.0"), FILE).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(f.cars[0].enter_s, 30.0);
}

/// A flow's kinds (issue 16): shares that add up to 1, drawn per car from their own
/// stream, so that the arrivals are those of the same flow without kinds; they and
/// the `[human]` driver survive writing the fleet back.
#[test]
fn a_flow_mixes_kinds_by_its_shares_without_moving_an_arrival() {
    let mixed_text = ARTERIAL.replacen(
        "speed_max_mps = 13.89\n",
        "speed_max_mps = 13.89\nkinds = { cav = 0.4, cv = 0.2, hv = 0.4 }\n",
        1,
    ) + "\n[human]\nmodel = \"krauss\"\nsigma = 0.3\n";
    let mixed = Fleet::from_toml_str(&mixed_text, FILE).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(mixed.human.model, crate::driver::Model::Krauss);
    assert_eq!(mixed.human.sigma, 0.3);
    assert_eq!(
        mixed.human.accel_mps2, 2.6,
        "Krauss's SUMO defaults under it"
    );
    let back = Fleet::from_toml_str(&toml::to_string(&mixed).unwrap(), FILE).unwrap();
    assert_eq!(back, mixed);
    let (plain, mixed) = (arterial().released(5), mixed.released(5));
    assert_eq!(plain.cars.len(), mixed.cars.len());
    for (p, m) in plain.cars.iter().zip(&mixed.cars) {
        assert_eq!(
            (p.id, p.enter_s, p.lane, p.speed_mps),
            (m.id, m.enter_s, m.lane, m.speed_mps)
        );
        assert_eq!(p.kind, VehicleKind::Cav);
    }
    let n = mixed.cars.len() as f64;
    for (kind, share) in [
        (VehicleKind::Cav, 0.4),
        (VehicleKind::Cv, 0.2),
        (VehicleKind::Hv, 0.4),
    ] {
        let got = mixed.cars.iter().filter(|c| c.kind == kind).count() as f64;
        let sigma = (n * share * (1.0 - share)).sqrt();
        assert!(
            (got - n * share).abs() < 4.0 * sigma,
            "{kind:?}: {got} of {n}"
        );
    }
    // The same seed, the same kinds.
    let again = Fleet::from_toml_str(&mixed_text, FILE).unwrap();
    assert_eq!(again.released(5), mixed);
}

#[test]
fn kinds_and_drivers_that_cannot_be_are_refused_with_their_key() {
    let flow_end = "speed_max_mps = 13.89\n";
    assert_error(
        flow_end,
        "speed_max_mps = 13.89\nkinds = { cav = 0.5, hv = 0.4 }\n",
        "flow[0].kinds",
        "must add up to 1",
    );
    assert_error(
        flow_end,
        "speed_max_mps = 13.89\nkinds = { cav = 1.5, hv = -0.5 }\n",
        "flow[0].kinds.cav",
        "at most 1",
    );
    let with = |extra: &str| format!("{ARTERIAL}{extra}");
    let e = error_of(&with("\n[human]\nsigma = 1.5\n"));
    assert_eq!(e.key.as_deref(), Some("human.sigma"), "{e}");
    let e = error_of(&with("\n[human]\nreaction_s = -1.0\n"));
    assert_eq!(e.key.as_deref(), Some("human.reaction_s"), "{e}");
    let e = error_of(&with("\n[human]\nmodel = \"gipps\"\n"));
    assert!(
        e.key.as_deref().is_some_and(|k| k.starts_with("human")),
        "{e}"
    );
    let car =
        "\n[[car]]\nid = 1\nlane = \"a\"\nspeed_mps = 10.0\ndistance_m = 100.0\nkind = \"robot\"\n";
    let e = error_of(&with(car));
    assert!(e.key.as_deref().is_some_and(|k| k.contains("kind")), "{e}");
}
