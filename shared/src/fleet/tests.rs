//! Unit tests of `fleet`.

use super::*;
use crate::input::unit_of;

/// A small valid fleet; tests break it one line at a time.
const BASE: &str = r#"# test fleet
[road]
lanes = ["a", "b"]
speed_limit_mps = 17.88
stop_line_m = 0.0
exit_distance_m = 100.0
lane_width_m = 3.5
lane_change_s = 3.0

[signal]
offset_s = 0.0
phases = [
    { state = "red", duration_s = 27.0 },
    { state = "green", duration_s = 8.0 },
    { state = "yellow", duration_s = 2.0 },
]

[vehicle_defaults]
a_max_mps2 = 3.5
mass_kg = 1500.0

[[car]]
id = 1
lane = "a"
speed_mps = 13.41
distance_m = 300.0

[[car]]
id = 2
lane = "b"
speed_mps = 14.10
distance_m = 321.0

[[car]]
id = 3
lane = "a"
speed_mps = 14.32
distance_m = 344.0
"#;

pub(super) const FILE: &str = "fleets/test.toml";

/// BASE with `from` (which must occur exactly once) replaced by `to`.
pub(super) fn with(from: &str, to: &str) -> String {
    assert_eq!(
        BASE.matches(from).count(),
        1,
        "{from:?} must occur once in BASE"
    );
    BASE.replacen(from, to, 1)
}

/// 1-based line of the first occurrence of `needle` in `text`.
fn line_of(text: &str, needle: &str) -> usize {
    let at = text
        .find(needle)
        .unwrap_or_else(|| panic!("{needle:?} not in the text"));
    text[..at].matches('\n').count() + 1
}

pub(super) fn error_of(text: &str) -> FleetError {
    match Fleet::from_toml_str(text, FILE) {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(e) => e,
    }
}

/// Replaces `from` by `to` in BASE, and checks that the error names `key` and the
/// line of the last line of `to`, and contains `message`.
pub(super) fn assert_error(from: &str, to: &str, key: &str, message: &str) -> FleetError {
    let text = with(from, to);
    let e = error_of(&text);
    let to = to.trim_end_matches('\n');
    let offset = BASE.find(from).unwrap_or(0) + to.rfind('\n').map_or(0, |i| i + 1);
    let line = text[..offset].matches('\n').count() + 1;
    assert_eq!(e.key.as_deref(), Some(key), "{e}");
    assert_eq!(e.line, Some(line), "{e}");
    assert!(e.column.is_some(), "{e}");
    assert!(
        e.message.contains(message),
        "{e:?} should contain {message:?}"
    );
    assert_eq!(e.file, FILE);
    e
}

#[test]
fn base_is_valid() {
    let fleet = Fleet::from_toml_str(BASE, FILE).expect("BASE is valid");
    assert_eq!(fleet.cars.len(), 3);
    assert_eq!(fleet.defaults, VehicleParams::default());
}

#[test]
fn paper_fleet_is_tables_i_and_ii() {
    let fleet = Fleet::paper();
    assert_eq!(fleet.cars.len(), 16);
    let ids: Vec<u32> = fleet.cars.iter().map(|c| c.id).collect();
    assert_eq!(ids, (1..=16).collect::<Vec<_>>());
    assert_eq!(fleet.road.lanes, ["a", "b"]);
    assert_eq!(fleet.road.speed_limit_mps, 17.88);

    let car16 = fleet.car(16).expect("car 16");
    assert_eq!(car16.lane, fleet.lane_index("a").expect("lane a"));
    assert_eq!((car16.distance_m, car16.speed_mps), (700.0, 13.30));
    let car4 = fleet.car(4).expect("car 4");
    assert_eq!(
        (car4.lane, car4.speed_mps, car4.distance_m),
        (1, 14.10, 321.0)
    );

    let b = fleet.lane_index("b").expect("lane b");
    let lane_b: Vec<u32> = fleet
        .cars
        .iter()
        .filter(|c| c.lane == b)
        .map(|c| c.id)
        .collect();
    assert_eq!(lane_b, [4, 5, 7, 10, 11, 12, 14]);
    assert!(fleet.car(17).is_none());
    assert!(fleet.lane_index("c").is_none());

    // Table I.
    let p = &fleet.defaults;
    assert_eq!(p, &VehicleParams::default());
    assert_eq!(p.length_m(), 5.0);
    assert_eq!((p.a_max_mps2, p.d_max_mps2), (3.5, 3.5));
    assert_eq!((p.headway_ego_s, p.headway_coop_s), (2.0, 1.0));
    assert_eq!((p.braking_factor, p.d_safe_m), (1.0, 2.0));
    assert!(fleet.cars.iter().all(|c| c.params == *p));

    let w = fleet.signal().green_windows_from(0.0, 2);
    assert_eq!((w[0].start_s, w[0].end_s), (27.0, 35.0));
    assert_eq!((w[1].start_s, w[1].end_s), (64.0, 72.0));
    assert_eq!(w[0].yellow_s, 2.0);
}

#[test]
fn vehicle_defaults_may_be_omitted_whole_or_per_key() {
    let text = with(
        "[vehicle_defaults]\na_max_mps2 = 3.5\nmass_kg = 1500.0\n",
        "",
    );
    let fleet = Fleet::from_toml_str(&text, FILE).expect("valid");
    assert_eq!(fleet.defaults, VehicleParams::default());

    let text = with("a_max_mps2 = 3.5\n", "a_max_mps2 = 2.5\n");
    let fleet = Fleet::from_toml_str(&text, FILE).expect("valid");
    let expected = VehicleParams {
        a_max_mps2: 2.5,
        ..VehicleParams::default()
    };
    assert_eq!(fleet.defaults, expected);
    assert!(fleet.cars.iter().all(|c| c.params == expected));
}

#[test]
fn overrides_apply_to_one_car_only() {
    let text = with(
        "distance_m = 321.0\n",
        "distance_m = 321.0\noverrides = { a_max_mps2 = 3.0, emission_class = \"PC_diesel_Euro-6ab\" }\n",
    );
    let fleet = Fleet::from_toml_str(&text, FILE).expect("valid");
    let car2 = &fleet.car(2).expect("car 2").params;
    assert_eq!(car2.a_max_mps2, 3.0);
    assert_eq!(car2.emission_class, "PC_diesel_Euro-6ab");
    assert_eq!(car2.mass_kg, 1500.0);
    assert_eq!(fleet.car(1).expect("car 1").params, fleet.defaults);
    assert_eq!(fleet.car(3).expect("car 3").params, fleet.defaults);
    assert_eq!(fleet.defaults.a_max_mps2, 3.5);

    // The table form works too.
    let text = with(
        "distance_m = 344.0\n",
        "distance_m = 344.0\n\n[car.overrides]\nmass_kg = 1800\n",
    );
    let fleet = Fleet::from_toml_str(&text, FILE).expect("valid");
    assert_eq!(fleet.car(3).expect("car 3").params.mass_kg, 1800.0);
    assert_eq!(fleet.car(1).expect("car 1").params.mass_kg, 1500.0);
}

#[test]
fn round_trip_through_toml() {
    let paper = Fleet::paper();
    let text = toml::to_string(&paper).expect("serialises");
    assert!(text.contains("[[car]]"), "{text}");
    assert_eq!(
        Fleet::from_toml_str(&text, "written").expect("parses back"),
        paper
    );

    let mut fleet = paper.clone();
    fleet.defaults.jerk_max_mps3 = 1.5;
    for car in &mut fleet.cars {
        car.params.jerk_max_mps3 = 1.5;
    }
    fleet.cars[4].params.mass_kg = 1234.5;
    fleet.cars[4].params.emission_class = "PC_diesel_Euro-6ab".to_string();
    fleet.intersections[0].signal.offset_s = -3.25;
    let text = toml::to_string(&fleet).expect("serialises");
    assert_eq!(text.matches("[car.overrides]").count(), 1, "{text}");
    assert_eq!(
        Fleet::from_toml_str(&text, "written").expect("parses back"),
        fleet
    );
}

#[test]
fn display_leaves_out_missing_parts() {
    let mut e = FleetError {
        file: "fleets/x.toml".to_string(),
        line: Some(41),
        column: Some(1),
        key: Some("car[3].speed_mps".to_string()),
        message: "20 m/s is above road.speed_limit_mps (17.88 m/s)".to_string(),
    };
    assert_eq!(
        e.to_string(),
        "fleets/x.toml:41:1: car[3].speed_mps: 20 m/s is above road.speed_limit_mps (17.88 m/s)"
    );
    e.key = None;
    assert_eq!(
        e.to_string(),
        "fleets/x.toml:41:1: 20 m/s is above road.speed_limit_mps (17.88 m/s)"
    );
    e.line = None;
    e.column = None;
    e.key = Some("car".to_string());
    assert_eq!(
        e.to_string(),
        "fleets/x.toml: car: 20 m/s is above road.speed_limit_mps (17.88 m/s)"
    );
}

#[test]
fn unreadable_file_is_an_error() {
    let e = Fleet::from_file(Path::new("/nonexistent/fleet.toml")).expect_err("no such file");
    assert_eq!(e.file, "/nonexistent/fleet.toml");
    assert!(e.message.contains("cannot read"), "{e}");
}

#[test]
fn from_file_reads_the_paper_fleet() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fleets/paper.toml");
    assert_eq!(Fleet::from_file(&path).expect("valid"), Fleet::paper());
}

#[test]
fn syntax_error() {
    let text = with("[signal]", "[signal");
    let e = error_of(&text);
    assert_eq!(e.line, Some(line_of(&text, "[signal")));
    assert_eq!(e.key, None);
}

// --- unknown keys, wrong types, missing keys (toml and serde) -------------------

#[test]
fn unknown_top_level_key() {
    let e = assert_error(
        "# test fleet\n",
        "colour = \"red\"\n",
        "colour",
        "unknown field `colour`",
    );
    assert_eq!(e.column, Some(1));
}

#[test]
fn unknown_key_in_road() {
    assert_error(
        "lane_width_m = 3.5\n",
        "lane_width_m = 3.5\nlane_count = 2\n",
        "road.lane_count",
        "unknown field",
    );
}

#[test]
fn unknown_key_in_car() {
    assert_error(
        "speed_mps = 14.10\n",
        "speed_mps = 14.10\ncolour = 3\n",
        "car[1].colour",
        "unknown field",
    );
}

#[test]
fn unknown_key_in_overrides() {
    assert_error(
        "distance_m = 344.0\n",
        "distance_m = 344.0\noverrides = { top_speed = 3 }\n",
        "car[2].overrides.top_speed",
        "unknown field",
    );
}

#[test]
fn unknown_key_in_vehicle_defaults() {
    assert_error(
        "mass_kg = 1500.0\n",
        "mass_kg = 1500.0\nweight = 3\n",
        "vehicle_defaults.weight",
        "unknown field",
    );
}

#[test]
fn wrong_type() {
    assert_error(
        "speed_limit_mps = 17.88",
        "speed_limit_mps = \"fast\"",
        "road.speed_limit_mps",
        "invalid type",
    );
    assert_error("id = 2\n", "id = -2\n", "car[1].id", "expected u32");
}

#[test]
fn missing_key() {
    let text = with("distance_m = 321.0\n", "");
    let e = error_of(&text);
    assert_eq!(e.key.as_deref(), Some("car[1].distance_m"), "{e}");
    assert!(e.message.contains("missing field `distance_m`"), "{e}");
    // serde points at the table that lacks the key: the second [[car]] header.
    let second_car = text.match_indices("[[car]]").nth(1).expect("two cars").0;
    assert_eq!(e.line, Some(text[..second_car].matches('\n').count() + 1));

    let text = with("lane_change_s = 3.0\n", "");
    let e = error_of(&text);
    assert_eq!(e.key.as_deref(), Some("road.lane_change_s"), "{e}");
    assert_eq!(e.line, Some(line_of(&text, "[road]")));
}

#[test]
fn missing_section() {
    let text = with("[road]", "[street]");
    let e = error_of(&text);
    // Whichever serde sees first; both name the key.
    assert!(
        e.key.as_deref() == Some("street") || e.key.as_deref() == Some("road"),
        "{e}"
    );
}

#[test]
fn duplicate_key() {
    let text = with(
        "speed_mps = 14.10\n",
        "speed_mps = 14.10\nspeed_mps = 14.2\n",
    );
    let e = error_of(&text);
    assert_eq!(e.line, Some(line_of(&text, "speed_mps = 14.2")), "{e}");
    assert!(e.message.contains("duplicate key `speed_mps`"), "{e}");
}

#[test]
fn missing_top_level_section() {
    let start = BASE.find("[road]").expect("road");
    let end = BASE.find("[vehicle_defaults]").expect("defaults");
    let (road, _) = BASE[start..end].split_at(BASE[start..end].find("[signal]").expect("signal"));
    let text = format!("{road}{}", &BASE[end..]);
    let e = error_of(&text);
    assert_eq!(e.key.as_deref(), Some("signal"), "{e}");
    assert!(e.message.contains("missing field `signal`"), "{e}");
}

#[test]
fn unknown_phase_state() {
    assert_error(
        "{ state = \"yellow\", duration_s = 2.0 }",
        "{ state = \"amber\", duration_s = 2.0 }",
        "signal.phases[2].state",
        "unknown variant `amber`",
    );
}

// --- road -------------------------------------------------------------------------

#[test]
fn no_lanes() {
    let e = assert_error(
        "lanes = [\"a\", \"b\"]",
        "lanes = []",
        "road.lanes",
        "no lanes",
    );
    assert_eq!(e.column, Some(9));
}

#[test]
fn duplicate_lane() {
    assert_error(
        "lanes = [\"a\", \"b\"]",
        "lanes = [\"a\", \"b\", \"a\"]",
        "road.lanes[2]",
        "listed twice",
    );
}

#[test]
fn speed_limit_must_be_positive() {
    assert_error(
        "speed_limit_mps = 17.88",
        "speed_limit_mps = 0.0",
        "road.speed_limit_mps",
        "greater than 0",
    );
    assert_error(
        "speed_limit_mps = 17.88",
        "speed_limit_mps = -5",
        "road.speed_limit_mps",
        "got -5 m/s",
    );
}

#[test]
fn non_finite_numbers_are_rejected() {
    assert_error(
        "speed_limit_mps = 17.88",
        "speed_limit_mps = nan",
        "road.speed_limit_mps",
        "finite",
    );
    assert_error(
        "stop_line_m = 0.0",
        "stop_line_m = -inf",
        "road.stop_line_m",
        "finite",
    );
    assert_error(
        "speed_mps = 14.10",
        "speed_mps = inf",
        "car[1].speed_mps",
        "finite",
    );
    assert_error(
        "distance_m = 321.0",
        "distance_m = nan",
        "car[1].distance_m",
        "finite",
    );
    assert_error(
        "mass_kg = 1500.0",
        "mass_kg = +inf",
        "vehicle_defaults.mass_kg",
        "finite",
    );
    assert_error(
        "offset_s = 0.0",
        "offset_s = nan",
        "signal.offset_s",
        "finite",
    );
}

#[test]
fn road_lengths_and_durations_must_be_positive() {
    assert_error(
        "exit_distance_m = 100.0",
        "exit_distance_m = 0",
        "road.exit_distance_m",
        "greater than 0",
    );
    assert_error(
        "lane_width_m = 3.5",
        "lane_width_m = -3.5",
        "road.lane_width_m",
        "got -3.5 m",
    );
    assert_error(
        "lane_change_s = 3.0",
        "lane_change_s = 0.0",
        "road.lane_change_s",
        "greater than 0",
    );
}

// --- vehicle parameters -----------------------------------------------------------

/// Puts `key = value` into [vehicle_defaults] and checks the error.
fn assert_param_error(assignment: &str, key: &str, message: &str) {
    let to = format!("mass_kg = 1500.0\n{assignment}\n");
    assert_error("mass_kg = 1500.0\n", &to, key, message);
}

#[test]
fn vehicle_lengths_must_be_positive() {
    assert_param_error(
        "antenna_to_front_m = 0",
        "vehicle_defaults.antenna_to_front_m",
        "greater than 0",
    );
    assert_param_error(
        "antenna_to_rear_m = -2",
        "vehicle_defaults.antenna_to_rear_m",
        "got -2 m",
    );
}

#[test]
fn accelerations_jerk_and_mass_must_be_positive() {
    assert_error(
        "a_max_mps2 = 3.5",
        "a_max_mps2 = 0.0",
        "vehicle_defaults.a_max_mps2",
        "got 0 m/s^2",
    );
    assert_param_error(
        "d_max_mps2 = -3.5",
        "vehicle_defaults.d_max_mps2",
        "greater than 0",
    );
    assert_param_error(
        "jerk_max_mps3 = 0",
        "vehicle_defaults.jerk_max_mps3",
        "got 0 m/s^3",
    );
    assert_error(
        "mass_kg = 1500.0",
        "mass_kg = 0.0",
        "vehicle_defaults.mass_kg",
        "got 0 kg",
    );
    assert_param_error(
        "gear_ratio_per_m = 0",
        "vehicle_defaults.gear_ratio_per_m",
        "got 0 1/m",
    );
    assert_param_error(
        "braking_factor = 0",
        "vehicle_defaults.braking_factor",
        "greater than 0",
    );
}

#[test]
fn headways_must_be_positive() {
    assert_param_error(
        "headway_ego_s = 0",
        "vehicle_defaults.headway_ego_s",
        "greater than 0",
    );
    assert_param_error(
        "headway_coop_s = -1",
        "vehicle_defaults.headway_coop_s",
        "got -1 s",
    );
}

#[test]
fn gap_delay_and_resistances_must_not_be_negative() {
    assert_param_error(
        "d_safe_m = -0.5",
        "vehicle_defaults.d_safe_m",
        "must not be negative",
    );
    assert_param_error(
        "actuator_delay_s = -0.01",
        "vehicle_defaults.actuator_delay_s",
        "got -0.01 s",
    );
    assert_param_error(
        "drag_coeff_n_per_mps2 = -1",
        "vehicle_defaults.drag_coeff_n_per_mps2",
        "N/(m/s)^2",
    );
    assert_param_error(
        "mechanical_drag_n = -1",
        "vehicle_defaults.mechanical_drag_n",
        "got -1 N",
    );
    // Zero is fine for these.
    let text = with(
        "mass_kg = 1500.0\n",
        "mass_kg = 1500.0\nd_safe_m = 0\nactuator_delay_s = 0\n",
    );
    assert!(Fleet::from_toml_str(&text, FILE).is_ok());
}

#[test]
fn unknown_emission_class() {
    assert_param_error(
        "emission_class = \"PC_steam_Euro-0\"",
        "vehicle_defaults.emission_class",
        "PC_petrol_Euro-4",
    );
}

#[test]
fn empty_emission_class() {
    assert_param_error(
        "emission_class = \" \"",
        "vehicle_defaults.emission_class",
        "emission class",
    );
}

#[test]
fn overrides_are_checked_too() {
    assert_error(
        "distance_m = 344.0\n",
        "distance_m = 344.0\noverrides = { d_max_mps2 = 0 }\n",
        "car[2].overrides.d_max_mps2",
        "greater than 0",
    );
}

// --- signal -----------------------------------------------------------------------

#[test]
fn no_phases() {
    let phases = "phases = [\n    { state = \"red\", duration_s = 27.0 },\n    \
                      { state = \"green\", duration_s = 8.0 },\n    \
                      { state = \"yellow\", duration_s = 2.0 },\n]";
    assert_error(phases, "phases = []", "signal.phases", "no phases");
}

#[test]
fn phase_duration_must_be_positive() {
    assert_error(
        "{ state = \"green\", duration_s = 8.0 }",
        "{ state = \"green\", duration_s = 0.0 }",
        "signal.phases[1].duration_s",
        "greater than 0",
    );
}

#[test]
fn no_green_phase() {
    let text = with("{ state = \"green\"", "{ state = \"red\"");
    let e = error_of(&text);
    assert_eq!(e.key.as_deref(), Some("signal.phases"), "{e}");
    assert!(e.message.contains("no green phase"), "{e}");
    // At the `[` of the array.
    assert_eq!(
        (e.line, e.column),
        (Some(line_of(&text, "phases = [")), Some(10))
    );
}

// --- cars -------------------------------------------------------------------------

#[test]
fn duplicate_car_id() {
    let e = assert_error(
        "id = 3\n",
        "id = 1\n",
        "car[2].id",
        "car id 1 is used twice",
    );
    assert!(e.message.contains("car[0] at line 23"), "{e}");
}

#[test]
fn unknown_lane() {
    assert_error(
        "lane = \"b\"",
        "lane = \"c\"",
        "car[1].lane",
        "lane \"c\" is not in road.lanes (\"a\", \"b\")",
    );
}

#[test]
fn negative_speed() {
    assert_error(
        "speed_mps = 14.10",
        "speed_mps = -1.0",
        "car[1].speed_mps",
        "must not be negative",
    );
}

#[test]
fn speed_above_the_limit() {
    let e = assert_error(
        "speed_mps = 14.10",
        "speed_mps = 20",
        "car[1].speed_mps",
        "",
    );
    assert_eq!(
        e.message,
        "20 m/s is above road.speed_limit_mps (17.88 m/s)"
    );
    assert_eq!(
        e.to_string(),
        format!(
            "{FILE}:{}:13: car[1].speed_mps: 20 m/s is above road.speed_limit_mps (17.88 m/s)",
            e.line.unwrap_or(0)
        )
    );
    // At the limit is fine.
    assert!(Fleet::from_toml_str(&with("speed_mps = 14.10", "speed_mps = 17.88"), FILE).is_ok());
}

#[test]
fn distance_must_be_positive() {
    assert_error(
        "distance_m = 321.0",
        "distance_m = 0.0",
        "car[1].distance_m",
        "before the stop line",
    );
    assert_error(
        "distance_m = 321.0",
        "distance_m = -10",
        "car[1].distance_m",
        "got -10 m",
    );
}

#[test]
fn no_cars() {
    let start = BASE.find("[[car]]").expect("cars");
    let text = &BASE[..start];
    let e = error_of(text);
    assert_eq!(e.key.as_deref(), Some("car"));
    assert!(e.message.contains("no cars"), "{e}");
    assert_eq!(e.line, None, "there is no line to point at");

    let text = format!("car = []\n{text}");
    let e = error_of(&text);
    assert_eq!((e.key.as_deref(), e.line), (Some("car"), Some(1)), "{e}");
}

#[test]
fn first_error_in_file_order_is_reported() {
    let text = with("lane_width_m = 3.5", "lane_width_m = -1")
        .replace("speed_mps = 14.10", "speed_mps = -1");
    let e = error_of(&text);
    assert_eq!(e.key.as_deref(), Some("road.lane_width_m"), "{e}");
    // Cars before the road: the car's error comes first.
    let (road, rest) = text.split_at(text.find("[signal]").expect("signal"));
    let e = error_of(&format!("{rest}\n{road}"));
    assert_eq!(e.key.as_deref(), Some("car[1].speed_mps"), "{e}");
}

#[test]
fn an_invalid_limit_does_not_cause_speed_errors() {
    let text = with("speed_limit_mps = 17.88", "speed_limit_mps = -1");
    let (road, rest) = text.split_at(text.find("[signal]").expect("signal"));
    let e = error_of(&format!("{rest}\n{road}"));
    assert_eq!(e.key.as_deref(), Some("road.speed_limit_mps"), "{e}");
}

#[test]
fn units_come_from_key_suffixes() {
    assert_eq!(unit_of("drag_coeff_n_per_mps2"), " N/(m/s)^2");
    assert_eq!(unit_of("linear_coeff_n_per_mps"), " N/(m/s)");
    assert_eq!(unit_of("gear_ratio_per_m"), " 1/m");
    assert_eq!(unit_of("a_max_mps2"), " m/s^2");
    assert_eq!(unit_of("braking_factor"), "");
}

#[test]
fn line_and_column_count_characters() {
    assert_eq!(line_column("ab\ncdé f", 0), (1, 1));
    assert_eq!(line_column("ab\ncdé f", 3), (2, 1));
    assert_eq!(line_column("ab\ncdé f", 8), (2, 5));
    assert_eq!(line_column("ab", 99), (1, 3));
}
