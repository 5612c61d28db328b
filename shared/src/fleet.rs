//! The fleet file: the road, the signal plan, the vehicle parameters and the cars of a
//! scenario, parsed from TOML and validated before any process starts.
//!
//! The plant reads a fleet file (or the built-in [`PAPER_FLEET_TOML`]), validates it
//! with [`Fleet::from_toml_str`] and hands the validated fleet to its children as TOML
//! again (`toml::to_string(&fleet)`), which parses back into an equal [`Fleet`].
//!
//! Every invalid input is a [`FleetError`] that names the file, the line and column,
//! the key (`car[3].speed_mps`, 0-based position in file order) and what is wrong, so a
//! user can fix the file without reading this code. The format itself is described in
//! `fleets/README.md`; `fleets/paper.toml` is the paper's scenario (Tables I and II).
//!
//! How it works: the file is deserialised into private `Raw*` mirrors of the public
//! types (`deny_unknown_fields`, values wrapped in [`toml::Spanned`] so that checks can
//! point at them), then every semantic check runs and the error that comes first in the
//! file is reported. Syntax, unknown keys, wrong types and missing keys are caught by
//! toml and serde; their byte span is mapped back to a key path here.

use std::path::Path;

use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::input::{Bound, Checker, InputError, line_column, toml_error};
use crate::signal::{Phase, PhaseState, SignalPlan};

/// The paper's fleet (Tables I and II), embedded so that a first run needs no file.
pub const PAPER_FLEET_TOML: &str = include_str!("../../fleets/paper.toml");

/// A validated scenario. Construct it with [`Fleet::from_toml_str`], [`Fleet::from_file`]
/// or [`Fleet::paper`]; everything in it has passed the checks listed in
/// `fleets/README.md`.
///
/// Serialises to the fleet-file format (lanes by name, a `[[car]]` array, per-car
/// `overrides` holding only what differs from `defaults`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(into = "FleetFile")]
pub struct Fleet {
    pub road: Road,
    pub signal: SignalPlan,
    /// `[vehicle_defaults]` of the file on top of [`VehicleParams::default`].
    pub defaults: VehicleParams,
    /// In file order.
    pub cars: Vec<Car>,
}

/// The approach to the intersection. Positions along a lane are measured as distance
/// to the stop line (positive before it), as in the paper's Fig. 9 and 10.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Road {
    /// Lane names, parallel lanes of one approach (the paper's lanes `a` and `b`).
    pub lanes: Vec<String>,
    /// `v_lim` (Table I), m/s.
    pub speed_limit_mps: f64,
    /// Position of the stop line on the road axis, m.
    pub stop_line_m: f64,
    /// A trip ends when the front bumper is this far past the stop line, m.
    pub exit_distance_m: f64,
    /// Lateral distance between lane centres, m.
    pub lane_width_m: f64,
    /// Duration of one lane change, s.
    pub lane_change_s: f64,
}

/// Parameters of one vehicle. All cars of the paper are identical (Section IV), so a
/// fleet has one set of defaults and cars override single keys where they differ.
///
/// [`Default`] gives the paper's values (Table I) and, where the paper gives none, ours,
/// as documented per field.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VehicleParams {
    /// `l_f`, GPS antenna to front bumper, m (Table I: 3).
    pub antenna_to_front_m: f64,
    /// `l_r`, GPS antenna to rear bumper, m (Table I: 2).
    pub antenna_to_rear_m: f64,
    /// `a_max`, maximum acceleration, m/s^2 (Table I: 3.5).
    pub a_max_mps2: f64,
    /// `d_max`, maximum deceleration as a positive magnitude, m/s^2 (Table I: -3.5).
    pub d_max_mps2: f64,
    /// Maximum jerk, m/s^3. Not in the paper; 2.0 is our choice for comfortable
    /// profiles.
    pub jerk_max_mps3: f64,
    /// Desired time headway `t_h` for Ego-EAD, s (Table I: 2).
    pub headway_ego_s: f64,
    /// Desired time headway `t_h` for Coop-EAD, s (Table I: 1).
    pub headway_coop_s: f64,
    /// `b_i`, braking factor, dimensionless (Table I: 1).
    pub braking_factor: f64,
    /// `d_safe`, minimum inter-vehicle gap, m (Table I: 2).
    pub d_safe_m: f64,
    /// Actuator delay, s. Table I's `tau` = 60 ms is actuator plus communication delay;
    /// the default channel latency is one 10 ms plant step, so the actuator gets 50 ms.
    pub actuator_delay_s: f64,
    /// `m`, vehicle mass, kg (ours: 1500, a mid-size passenger car).
    pub mass_kg: f64,
    /// `c_v` of Eq. 19, aerodynamic drag coefficient, N/(m/s)^2
    /// (ours: 0.5 * 1.2 kg/m^3 * Cd 0.30 * 2.2 m^2 = 0.396).
    pub drag_coeff_n_per_mps2: f64,
    /// `c_p` of Eq. 19, force linear in speed, N/(m/s) (ours: 0).
    pub linear_coeff_n_per_mps: f64,
    /// `d_m` of Eq. 19, mechanical drag, N (ours: rolling resistance
    /// 1500 kg * 9.81 m/s^2 * 0.010 = 147.15).
    pub mechanical_drag_n: f64,
    /// `R` of Eq. 19-21, effective ratio from brake torque to wheel force, 1/m
    /// (ours: 1 / 0.30 m wheel radius, 3.33).
    pub gear_ratio_per_m: f64,
    /// Emission model class for the emissions estimate (ours: `PC_petrol_Euro-4`; the
    /// paper uses MOVES, which we do not have).
    pub emission_class: String,
}

impl Default for VehicleParams {
    fn default() -> Self {
        VehicleParams {
            antenna_to_front_m: 3.0,
            antenna_to_rear_m: 2.0,
            a_max_mps2: 3.5,
            d_max_mps2: 3.5,
            jerk_max_mps3: 2.0,
            headway_ego_s: 2.0,
            headway_coop_s: 1.0,
            braking_factor: 1.0,
            d_safe_m: 2.0,
            actuator_delay_s: 0.05,
            mass_kg: 1500.0,
            drag_coeff_n_per_mps2: 0.396,
            linear_coeff_n_per_mps: 0.0,
            mechanical_drag_n: 147.15,
            gear_ratio_per_m: 3.33,
            emission_class: "PC_petrol_Euro-4".to_string(),
        }
    }
}

impl VehicleParams {
    /// Bumper to bumper, m: `l_f + l_r`.
    pub fn length_m(&self) -> f64 {
        self.antenna_to_front_m + self.antenna_to_rear_m
    }
}

/// One car at t = 0 (a row of Table II).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Car {
    pub id: u32,
    /// Index into [`Road::lanes`].
    pub lane: usize,
    /// Initial speed, m/s.
    pub speed_mps: f64,
    /// Initial distance from the front bumper to the stop line, m (> 0).
    pub distance_m: f64,
    /// The fleet's defaults with this car's overrides applied.
    pub params: VehicleParams,
}

impl Fleet {
    /// The MAP message of the fleet's intersection (the RSU broadcasts it; a car
    /// carries the same on board).
    pub fn map_message(&self, k: u64, msg_cnt: u32) -> crate::msg::Map {
        crate::msg::Map {
            k,
            msg_cnt,
            intersection_id: crate::msg::INTERSECTION_ID,
            stop_line_m: self.road.stop_line_m,
            lane_count: self.road.lanes.len() as u32,
            _pad: 0,
            lane_width_m: self.road.lane_width_m,
            speed_limit_mps: self.road.speed_limit_mps,
            rsu_x_m: self.road.stop_line_m,
        }
    }

    /// Parses and validates a fleet file's text. `file` names the file in messages.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Fleet, FleetError> {
        let raw: RawFleet = toml::from_str(text).map_err(|e| toml_error(&e, text, file))?;
        let mut checker = Checker::new(text, file);
        let fleet = checker.fleet(raw);
        match checker.first_error() {
            Some(error) => Err(error),
            None => Ok(fleet),
        }
    }

    /// Reads, parses and validates a fleet file.
    pub fn from_file(path: &Path) -> Result<Fleet, FleetError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| FleetError {
            file: file.clone(),
            line: None,
            column: None,
            key: None,
            message: format!("cannot read the fleet file: {e}"),
        })?;
        Fleet::from_toml_str(&text, &file)
    }

    /// The paper's fleet ([`PAPER_FLEET_TOML`]).
    pub fn paper() -> Fleet {
        Fleet::from_toml_str(PAPER_FLEET_TOML, "fleets/paper.toml")
            .expect("the built-in paper fleet is valid (tested)")
    }

    pub fn car(&self, id: u32) -> Option<&Car> {
        self.cars.iter().find(|c| c.id == id)
    }

    pub fn lane_index(&self, name: &str) -> Option<usize> {
        self.road.lanes.iter().position(|l| l == name)
    }
}

/// An invalid or unreadable fleet file (see [`InputError`]).
pub type FleetError = InputError;

// ---------------------------------------------------------------------------------
// The file as written: private mirrors of the public types, with spans.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFleet {
    road: RawRoad,
    signal: RawSignal,
    #[serde(default)]
    vehicle_defaults: Option<RawParams>,
    #[serde(default)]
    car: Option<Spanned<Vec<Spanned<RawCar>>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRoad {
    lanes: Spanned<Vec<Spanned<String>>>,
    speed_limit_mps: Spanned<f64>,
    stop_line_m: Spanned<f64>,
    exit_distance_m: Spanned<f64>,
    lane_width_m: Spanned<f64>,
    lane_change_s: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSignal {
    #[serde(default)]
    offset_s: Option<Spanned<f64>>,
    phases: Spanned<Vec<RawPhase>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPhase {
    state: PhaseState,
    duration_s: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCar {
    id: Spanned<u32>,
    lane: Spanned<String>,
    speed_mps: Spanned<f64>,
    distance_m: Spanned<f64>,
    #[serde(default)]
    overrides: Option<RawParams>,
}

/// `[vehicle_defaults]` and a car's `overrides`: any subset of [`VehicleParams`]. Also
/// written out as a car's `overrides` (spans are then empty and unused).
#[derive(Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawParams {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    antenna_to_front_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    antenna_to_rear_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    a_max_mps2: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    d_max_mps2: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    jerk_max_mps3: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    headway_ego_s: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    headway_coop_s: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    braking_factor: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    d_safe_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    actuator_delay_s: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mass_kg: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    drag_coeff_n_per_mps2: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    linear_coeff_n_per_mps: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mechanical_drag_n: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    gear_ratio_per_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    emission_class: Option<Spanned<String>>,
}

impl RawParams {
    /// The numeric keys present, each with the bound it must respect.
    fn numbers(&self) -> Vec<(&'static str, &Spanned<f64>, Bound)> {
        use Bound::{NonNegative, Positive};
        let all = [
            ("antenna_to_front_m", &self.antenna_to_front_m, Positive),
            ("antenna_to_rear_m", &self.antenna_to_rear_m, Positive),
            ("a_max_mps2", &self.a_max_mps2, Positive),
            ("d_max_mps2", &self.d_max_mps2, Positive),
            ("jerk_max_mps3", &self.jerk_max_mps3, Positive),
            ("headway_ego_s", &self.headway_ego_s, Positive),
            ("headway_coop_s", &self.headway_coop_s, Positive),
            ("braking_factor", &self.braking_factor, Positive),
            ("d_safe_m", &self.d_safe_m, NonNegative),
            ("actuator_delay_s", &self.actuator_delay_s, NonNegative),
            ("mass_kg", &self.mass_kg, Positive),
            (
                "drag_coeff_n_per_mps2",
                &self.drag_coeff_n_per_mps2,
                NonNegative,
            ),
            (
                "linear_coeff_n_per_mps",
                &self.linear_coeff_n_per_mps,
                NonNegative,
            ),
            ("mechanical_drag_n", &self.mechanical_drag_n, NonNegative),
            ("gear_ratio_per_m", &self.gear_ratio_per_m, Positive),
        ];
        all.into_iter()
            .filter_map(|(name, value, bound)| value.as_ref().map(|v| (name, v, bound)))
            .collect()
    }

    /// `base` with every key present here replaced.
    fn apply_to(&self, base: &VehicleParams) -> VehicleParams {
        fn set<T: Clone>(target: &mut T, value: &Option<Spanned<T>>) {
            if let Some(value) = value {
                *target = value.get_ref().clone();
            }
        }
        let mut p = base.clone();
        set(&mut p.antenna_to_front_m, &self.antenna_to_front_m);
        set(&mut p.antenna_to_rear_m, &self.antenna_to_rear_m);
        set(&mut p.a_max_mps2, &self.a_max_mps2);
        set(&mut p.d_max_mps2, &self.d_max_mps2);
        set(&mut p.jerk_max_mps3, &self.jerk_max_mps3);
        set(&mut p.headway_ego_s, &self.headway_ego_s);
        set(&mut p.headway_coop_s, &self.headway_coop_s);
        set(&mut p.braking_factor, &self.braking_factor);
        set(&mut p.d_safe_m, &self.d_safe_m);
        set(&mut p.actuator_delay_s, &self.actuator_delay_s);
        set(&mut p.mass_kg, &self.mass_kg);
        set(&mut p.drag_coeff_n_per_mps2, &self.drag_coeff_n_per_mps2);
        set(&mut p.linear_coeff_n_per_mps, &self.linear_coeff_n_per_mps);
        set(&mut p.mechanical_drag_n, &self.mechanical_drag_n);
        set(&mut p.gear_ratio_per_m, &self.gear_ratio_per_m);
        set(&mut p.emission_class, &self.emission_class);
        p
    }

    /// The keys in which `params` differs from `base`: what a car's `overrides` must
    /// hold so that `diff(base, p).apply_to(base) == p`.
    fn diff(base: &VehicleParams, params: &VehicleParams) -> RawParams {
        fn changed<T: PartialEq + Clone>(base: &T, value: &T) -> Option<Spanned<T>> {
            (base != value).then(|| Spanned::new(0..0, value.clone()))
        }
        let (b, p) = (base, params);
        RawParams {
            antenna_to_front_m: changed(&b.antenna_to_front_m, &p.antenna_to_front_m),
            antenna_to_rear_m: changed(&b.antenna_to_rear_m, &p.antenna_to_rear_m),
            a_max_mps2: changed(&b.a_max_mps2, &p.a_max_mps2),
            d_max_mps2: changed(&b.d_max_mps2, &p.d_max_mps2),
            jerk_max_mps3: changed(&b.jerk_max_mps3, &p.jerk_max_mps3),
            headway_ego_s: changed(&b.headway_ego_s, &p.headway_ego_s),
            headway_coop_s: changed(&b.headway_coop_s, &p.headway_coop_s),
            braking_factor: changed(&b.braking_factor, &p.braking_factor),
            d_safe_m: changed(&b.d_safe_m, &p.d_safe_m),
            actuator_delay_s: changed(&b.actuator_delay_s, &p.actuator_delay_s),
            mass_kg: changed(&b.mass_kg, &p.mass_kg),
            drag_coeff_n_per_mps2: changed(&b.drag_coeff_n_per_mps2, &p.drag_coeff_n_per_mps2),
            linear_coeff_n_per_mps: changed(&b.linear_coeff_n_per_mps, &p.linear_coeff_n_per_mps),
            mechanical_drag_n: changed(&b.mechanical_drag_n, &p.mechanical_drag_n),
            gear_ratio_per_m: changed(&b.gear_ratio_per_m, &p.gear_ratio_per_m),
            emission_class: changed(&b.emission_class, &p.emission_class),
        }
    }
}

// ---------------------------------------------------------------------------------
// Writing a fleet back: the same schema as the input.

#[derive(Serialize)]
struct FleetFile {
    road: Road,
    signal: SignalPlan,
    vehicle_defaults: VehicleParams,
    car: Vec<CarFile>,
}

#[derive(Serialize)]
struct CarFile {
    id: u32,
    lane: String,
    speed_mps: f64,
    distance_m: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    overrides: Option<RawParams>,
}

impl From<Fleet> for FleetFile {
    fn from(fleet: Fleet) -> Self {
        let car = fleet
            .cars
            .into_iter()
            .map(|c| {
                let overrides = RawParams::diff(&fleet.defaults, &c.params);
                CarFile {
                    id: c.id,
                    // A hand-built fleet with a bad index writes a name that fails to
                    // validate when read back, rather than panicking here.
                    lane: fleet
                        .road
                        .lanes
                        .get(c.lane)
                        .cloned()
                        .unwrap_or_else(|| format!("<lane index {}>", c.lane)),
                    speed_mps: c.speed_mps,
                    distance_m: c.distance_m,
                    overrides: (overrides != RawParams::default()).then_some(overrides),
                }
            })
            .collect();
        FleetFile {
            road: fleet.road,
            signal: fleet.signal,
            vehicle_defaults: fleet.defaults,
            car,
        }
    }
}

// ---------------------------------------------------------------------------------
// Semantic checks.

impl Checker<'_> {
    fn params(&mut self, prefix: &str, raw: &RawParams) -> bool {
        let mut ok = true;
        for (name, value, bound) in raw.numbers() {
            ok &= self.check(&format!("{prefix}.{name}"), value, bound);
        }
        if let Some(class) = &raw.emission_class
            && let Err(e) = crate::emissions::EmissionClass::by_name(class.get_ref().trim())
        {
            let key = format!("{prefix}.emission_class");
            let message = if class.get_ref().trim().is_empty() {
                "must name an emission class, e.g. \"PC_petrol_Euro-4\"".to_string()
            } else {
                e.to_string()
            };
            self.fail(Some(class.span()), &key, message);
            ok = false;
        }
        ok
    }

    fn fleet(&mut self, raw: RawFleet) -> Fleet {
        let road = self.road(&raw.road);
        let signal = self.signal(&raw.signal);
        let base = VehicleParams::default();
        let (defaults, defaults_ok) = match &raw.vehicle_defaults {
            Some(d) => (d.apply_to(&base), self.params("vehicle_defaults", d)),
            None => (base, true),
        };
        let cars = self.cars(&raw, &road, &defaults, defaults_ok);
        Fleet {
            road,
            signal,
            defaults,
            cars,
        }
    }

    fn road(&mut self, raw: &RawRoad) -> Road {
        let lanes = raw.lanes.get_ref();
        if lanes.is_empty() {
            let message = "no lanes: list at least one lane name, e.g. lanes = [\"a\", \"b\"]";
            self.fail(Some(raw.lanes.span()), "road.lanes", message.to_string());
        }
        for (i, lane) in lanes.iter().enumerate() {
            let key = format!("road.lanes[{i}]");
            if lane.get_ref().trim().is_empty() {
                self.fail(
                    Some(lane.span()),
                    &key,
                    "a lane name must not be empty".to_string(),
                );
            } else if lanes[..i].iter().any(|l| l.get_ref() == lane.get_ref()) {
                let message = format!(
                    "lane \"{}\" is listed twice: lane names must be unique",
                    lane.get_ref()
                );
                self.fail(Some(lane.span()), &key, message);
            }
        }
        self.check(
            "road.speed_limit_mps",
            &raw.speed_limit_mps,
            Bound::Positive,
        );
        self.check("road.stop_line_m", &raw.stop_line_m, Bound::Any);
        self.check(
            "road.exit_distance_m",
            &raw.exit_distance_m,
            Bound::Positive,
        );
        self.check("road.lane_width_m", &raw.lane_width_m, Bound::Positive);
        self.check("road.lane_change_s", &raw.lane_change_s, Bound::Positive);
        Road {
            lanes: lanes.iter().map(|l| l.get_ref().clone()).collect(),
            speed_limit_mps: *raw.speed_limit_mps.get_ref(),
            stop_line_m: *raw.stop_line_m.get_ref(),
            exit_distance_m: *raw.exit_distance_m.get_ref(),
            lane_width_m: *raw.lane_width_m.get_ref(),
            lane_change_s: *raw.lane_change_s.get_ref(),
        }
    }

    fn signal(&mut self, raw: &RawSignal) -> SignalPlan {
        let offset_s = match &raw.offset_s {
            Some(offset) => {
                self.check("signal.offset_s", offset, Bound::Any);
                *offset.get_ref()
            }
            None => 0.0,
        };
        let phases = raw.phases.get_ref();
        if phases.is_empty() {
            let message = "no phases: a fixed-time plan needs at least one green phase, \
                           e.g. phases = [{ state = \"red\", duration_s = 27.0 }, \
                           { state = \"green\", duration_s = 8.0 }]";
            self.fail(
                Some(raw.phases.span()),
                "signal.phases",
                message.to_string(),
            );
        } else if !phases.iter().any(|p| p.state == PhaseState::Green) {
            let message = "no green phase: no vehicle could ever pass the stop line";
            self.fail(
                Some(raw.phases.span()),
                "signal.phases",
                message.to_string(),
            );
        }
        for (i, phase) in phases.iter().enumerate() {
            let key = format!("signal.phases[{i}].duration_s");
            self.check(&key, &phase.duration_s, Bound::Positive);
        }
        SignalPlan {
            offset_s,
            phases: phases
                .iter()
                .map(|p| Phase {
                    state: p.state,
                    duration_s: *p.duration_s.get_ref(),
                })
                .collect(),
        }
    }

    fn cars(
        &mut self,
        raw: &RawFleet,
        road: &Road,
        defaults: &VehicleParams,
        defaults_ok: bool,
    ) -> Vec<Car> {
        let raw_cars = raw.car.as_ref().map_or(&[][..], |c| c.get_ref().as_slice());
        if raw_cars.is_empty() {
            let message =
                "no cars: add at least one [[car]] table with id, lane, speed_mps and distance_m";
            self.fail(
                raw.car.as_ref().map(|c| c.span()),
                "car",
                message.to_string(),
            );
        }
        let limit = *raw.road.speed_limit_mps.get_ref();
        let limit_ok = limit.is_finite() && limit > 0.0;

        let mut cars = Vec::with_capacity(raw_cars.len());
        // Indices of the cars that are valid on their own, for the overlap check.
        let mut placed: Vec<usize> = Vec::new();
        for (i, spanned) in raw_cars.iter().enumerate() {
            let rc = spanned.get_ref();
            let errors_before = self.errors.len();
            let id = *rc.id.get_ref();
            if let Some(first) = raw_cars[..i]
                .iter()
                .position(|c| *c.get_ref().id.get_ref() == id)
            {
                let (line, _) = line_column(self.text, raw_cars[first].get_ref().id.span().start);
                let message = format!(
                    "car id {id} is used twice (also by car[{first}] at line {line}): ids must be unique"
                );
                self.fail(Some(rc.id.span()), &format!("car[{i}].id"), message);
            }
            let lane_name = rc.lane.get_ref();
            let lane = road.lanes.iter().position(|l| l == lane_name);
            if lane.is_none() && !road.lanes.is_empty() {
                let known: Vec<String> = road.lanes.iter().map(|l| format!("\"{l}\"")).collect();
                let message = format!(
                    "lane \"{lane_name}\" is not in road.lanes ({})",
                    known.join(", ")
                );
                self.fail(Some(rc.lane.span()), &format!("car[{i}].lane"), message);
            }
            let speed_key = format!("car[{i}].speed_mps");
            let speed = *rc.speed_mps.get_ref();
            if self.check(&speed_key, &rc.speed_mps, Bound::NonNegative)
                && limit_ok
                && speed > limit
            {
                let message = format!("{speed} m/s is above road.speed_limit_mps ({limit} m/s)");
                self.fail(Some(rc.speed_mps.span()), &speed_key, message);
            }
            let distance = *rc.distance_m.get_ref();
            if !distance.is_finite() {
                self.check(&format!("car[{i}].distance_m"), &rc.distance_m, Bound::Any);
            } else if distance <= 0.0 {
                let message = format!(
                    "must be greater than 0, got {distance} m: distance_m is from the front \
                     bumper to the stop line, and every car must start before the stop line"
                );
                self.fail(
                    Some(rc.distance_m.span()),
                    &format!("car[{i}].distance_m"),
                    message,
                );
            }
            let params = match &rc.overrides {
                Some(o) => {
                    self.params(&format!("car[{i}].overrides"), o);
                    o.apply_to(defaults)
                }
                None => defaults.clone(),
            };
            if self.errors.len() == errors_before && defaults_ok {
                placed.push(i);
            }
            cars.push(Car {
                id,
                lane: lane.unwrap_or(0),
                speed_mps: speed,
                distance_m: distance,
                params,
            });
        }
        self.overlaps(raw_cars, &cars, &placed, road);
        cars
    }

    /// Two cars of one lane overlap when the front bumper of the rear one is inside
    /// the body of the one in front: their fronts are less than a car length apart.
    fn overlaps(
        &mut self,
        raw_cars: &[Spanned<RawCar>],
        cars: &[Car],
        placed: &[usize],
        road: &Road,
    ) {
        for (lane_index, lane_name) in road.lanes.iter().enumerate() {
            let mut in_lane: Vec<usize> = placed
                .iter()
                .copied()
                .filter(|&i| cars[i].lane == lane_index)
                .collect();
            in_lane.sort_by(|&a, &b| cars[a].distance_m.total_cmp(&cars[b].distance_m));
            for pair in in_lane.windows(2) {
                let (front, rear) = (&cars[pair[0]], &cars[pair[1]]);
                let gap_m = rear.distance_m - front.distance_m;
                let length_m = front.params.length_m();
                if gap_m < length_m {
                    // Point at the later of the two in the file: that is where the
                    // conflict becomes visible to a reader going down the file.
                    let later = pair[0].max(pair[1]);
                    let message = format!(
                        "cars {} and {} overlap in lane {lane_name}: fronts {gap_m:.1} m apart, \
                         but car {}, in front, is {length_m:.1} m long",
                        front.id, rear.id, front.id
                    );
                    let span = raw_cars[later].get_ref().distance_m.span();
                    self.fail(Some(span), &format!("car[{later}].distance_m"), message);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests;
