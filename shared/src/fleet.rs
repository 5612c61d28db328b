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

mod demand;
mod intersection;
mod kinds;
mod params;
mod setting;

pub use demand::{Arrivals, Flow, MAX_RELEASES, Release, flow_releases};
use demand::{FlowFile, RawFlow};
pub use intersection::{Intersection, MAX_INTERSECTION_ID};
use intersection::{IntersectionFile, RawIntersection};
use kinds::RawHuman;
pub use kinds::{KindShares, VehicleKind};
use params::RawParams;
pub use params::VehicleParams;
pub use setting::SettingError;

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
    /// At least one, in the order cars reach them (stop lines increasing).
    pub intersections: Vec<Intersection>,
    /// `[vehicle_defaults]` of the file on top of [`VehicleParams::default`].
    pub defaults: VehicleParams,
    /// The cars present at t = 0, in file order.
    pub cars: Vec<Car>,
    /// Demand that releases cars during the run, in file order.
    pub flows: Vec<Flow>,
    /// How the human drivers of `cv` and `hv` cars drive (`[human]`).
    pub human: crate::driver::HumanParams,
}

/// The road: one axis through every intersection, the same lanes all along it. A
/// car's position is given as its distance to the first stop line (positive before
/// it), as in the paper's Fig. 9 and 10.
#[derive(Debug, Clone, PartialEq)]
pub struct Road {
    /// Lane names, parallel lanes of one approach (the paper's lanes `a` and `b`).
    pub lanes: Vec<String>,
    /// `v_lim` (Table I), m/s.
    pub speed_limit_mps: f64,
    /// A trip ends when the front bumper is this far past the last stop line, m.
    pub exit_distance_m: f64,
    /// Lateral distance between lane centres, m.
    pub lane_width_m: f64,
    /// Duration of one lane change, s.
    pub lane_change_s: f64,
    /// Where the cars of flows enter: this far before the first stop line, m.
    pub entry_distance_m: Option<f64>,
}

/// One car at t = 0 (a row of Table II).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Car {
    pub id: u32,
    /// Index into [`Road::lanes`].
    pub lane: usize,
    /// Initial speed, m/s.
    pub speed_mps: f64,
    /// Initial distance from the front bumper to the (first) stop line, m (> 0).
    pub distance_m: f64,
    /// When the car enters the road, s (0: present from the start). A car entering
    /// where another one still is waits until the spot is clear.
    pub enter_s: f64,
    /// The fleet's defaults with this car's overrides applied.
    pub params: VehicleParams,
    /// What drives it (default: the run's policy, `cav`).
    pub kind: VehicleKind,
}

impl Fleet {
    /// The first intersection cars reach (the only one of the paper's scenario).
    pub fn first(&self) -> &Intersection {
        &self.intersections[0]
    }

    /// The first intersection's signal plan.
    pub fn signal(&self) -> &SignalPlan {
        &self.first().signal
    }

    /// The first intersection's stop line on the road axis, m.
    pub fn stop_line_m(&self) -> f64 {
        self.first().stop_line_m
    }

    /// Index of the first intersection whose stop line is still ahead of a front
    /// bumper at `x_front_m` (the referee counts a crossing once the front reaches
    /// the line); `None` past the last.
    pub fn intersection_ahead(&self, x_front_m: f64) -> Option<usize> {
        self.intersections
            .iter()
            .position(|i| x_front_m < i.stop_line_m)
    }

    /// More than the paper's scenario: several signals, or cars entering during the
    /// run (flows, or `[[car]]`s with an `enter_s`).
    pub fn is_corridor(&self) -> bool {
        self.intersections.len() > 1
            || !self.flows.is_empty()
            || self.cars.iter().any(|c| c.enter_s > 0.0)
    }

    /// Every flow releases `share` of its cars as `cav`s (in [0, 1];
    /// [`KindShares::with_cav_share`] says what the rest are): the penetration rate a
    /// sweep varies. A fleet without flows has no share to set.
    pub fn set_cav_share(&mut self, share: f64) -> Result<(), CavShareError> {
        if !(0.0..=1.0).contains(&share) {
            return Err(CavShareError::NotAShare(share));
        }
        if self.flows.is_empty() {
            return Err(CavShareError::NoFlow);
        }
        for flow in &mut self.flows {
            flow.kinds = flow.kinds.with_cav_share(share);
        }
        Ok(())
    }

    /// The scenario with every flow's releases for `seed` as `[[car]]`s entering at
    /// their release times (`Fleet::releases`), and no flow: what a run runs, and
    /// what its recording keeps. A fleet without flows is returned as it is.
    pub fn released(mut self, seed: u64) -> Fleet {
        if self.flows.is_empty() {
            return self;
        }
        self.cars = self
            .releases(seed)
            .into_iter()
            .map(|r| Car {
                id: r.id,
                lane: r.lane,
                speed_mps: r.speed_mps,
                distance_m: r.distance_m,
                enter_s: r.t_s,
                params: r.params,
                kind: r.kind,
            })
            .collect();
        self.flows.clear();
        self
    }

    /// Every node that may transmit: the cars by id, then each intersection's RSU
    /// (`crate::msg::rsu_id`).
    pub fn node_ids(&self) -> Vec<u32> {
        let rsus = (0..self.intersections.len()).map(crate::msg::rsu_id);
        self.cars.iter().map(|c| c.id).chain(rsus).collect()
    }

    /// Each intersection's RSU range, in fleet order (`Channel::with_rsu_ranges_m`).
    pub fn rsu_ranges_m(&self) -> impl Iterator<Item = Option<f64>> + '_ {
        self.intersections.iter().map(|i| i.rsu_range_m)
    }

    /// The MAP message of one intersection (its RSU broadcasts it; a car carries the
    /// same on board).
    pub fn map_message(&self, at: &Intersection, k: u64, msg_cnt: u32) -> crate::msg::Map {
        crate::msg::Map {
            k,
            msg_cnt,
            intersection_id: at.id,
            stop_line_m: at.stop_line_m,
            lane_count: self.road.lanes.len() as u32,
            _pad: 0,
            lane_width_m: self.road.lane_width_m,
            speed_limit_mps: self.road.speed_limit_mps,
            rsu_x_m: at.rsu_x_m,
        }
    }

    /// Every car of the scenario for the run's `seed`: the `[[car]]` list at t = 0,
    /// then every flow's cars ([`flow_releases`], ids after the largest car id), in
    /// order of entry.
    pub fn releases(&self, seed: u64) -> Vec<Release> {
        let mut out: Vec<Release> = self
            .cars
            .iter()
            .map(|c| Release {
                id: c.id,
                t_s: 0.0,
                wanted_s: 0.0,
                lane: c.lane,
                speed_mps: c.speed_mps,
                distance_m: c.distance_m,
                params: c.params.clone(),
                flow: None,
                kind: c.kind,
            })
            .collect();
        // Validation keeps every id below FIRST_RSU_ID, so this cannot overflow.
        let first_id = self
            .cars
            .iter()
            .map(|c| c.id.saturating_add(1))
            .max()
            .unwrap_or(1);
        out.extend(flow_releases(&self.flows, &self.road, seed, first_id));
        out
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

/// Why [`Fleet::set_cav_share`] cannot set a share.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CavShareError {
    #[error("{0} is not a share: it must be in [0, 1]")]
    NotAShare(f64),
    #[error(
        "the fleet has no [[flow]]: cav_share sets the flows' kinds (give each [[car]] its \
         kind instead)"
    )]
    NoFlow,
}

// ---------------------------------------------------------------------------------
// The file as written: private mirrors of the public types, with spans.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFleet {
    road: RawRoad,
    #[serde(default)]
    signal: Option<RawSignal>,
    #[serde(default)]
    intersection: Option<Spanned<Vec<Spanned<RawIntersection>>>>,
    #[serde(default)]
    vehicle_defaults: Option<RawParams>,
    #[serde(default)]
    car: Option<Spanned<Vec<Spanned<RawCar>>>>,
    #[serde(default)]
    flow: Option<Vec<Spanned<RawFlow>>>,
    #[serde(default)]
    human: Option<RawHuman>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRoad {
    lanes: Spanned<Vec<Spanned<String>>>,
    speed_limit_mps: Spanned<f64>,
    #[serde(default)]
    stop_line_m: Option<Spanned<f64>>,
    exit_distance_m: Spanned<f64>,
    lane_width_m: Spanned<f64>,
    lane_change_s: Spanned<f64>,
    #[serde(default)]
    entry_distance_m: Option<Spanned<f64>>,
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
    enter_s: Option<Spanned<f64>>,
    #[serde(default)]
    kind: Option<VehicleKind>,
    #[serde(default)]
    overrides: Option<RawParams>,
}

// ---------------------------------------------------------------------------------
// Writing a fleet back: the same schema as the input.

/// Field order is the file's: a fleet of one intersection writes exactly what it did
/// before arterials (the recordings' `fleet_toml` and their golden hashes).
#[derive(Serialize)]
struct FleetFile {
    road: RoadFile,
    #[serde(skip_serializing_if = "Option::is_none")]
    signal: Option<SignalPlan>,
    vehicle_defaults: VehicleParams,
    #[serde(skip_serializing_if = "Option::is_none")]
    human: Option<crate::driver::HumanParams>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    intersection: Vec<IntersectionFile>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    car: Vec<CarFile>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    flow: Vec<FlowFile>,
}

#[derive(Serialize)]
struct RoadFile {
    lanes: Vec<String>,
    speed_limit_mps: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    stop_line_m: Option<f64>,
    exit_distance_m: f64,
    lane_width_m: f64,
    lane_change_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    entry_distance_m: Option<f64>,
}

#[derive(Serialize)]
struct CarFile {
    id: u32,
    lane: String,
    speed_mps: f64,
    distance_m: f64,
    #[serde(skip_serializing_if = "is_zero")]
    enter_s: f64,
    #[serde(skip_serializing_if = "VehicleKind::is_cav")]
    kind: VehicleKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    overrides: Option<RawParams>,
}

/// A car present from the start writes no `enter_s` (the files before it).
fn is_zero(t: &f64) -> bool {
    *t == 0.0
}

impl From<Fleet> for FleetFile {
    fn from(fleet: Fleet) -> Self {
        let flow = fleet
            .flows
            .iter()
            .map(|f| FlowFile::new(f, &fleet.road, &fleet.defaults))
            .collect();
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
                    enter_s: c.enter_s,
                    kind: c.kind,
                    overrides: (overrides != RawParams::default()).then_some(overrides),
                }
            })
            .collect();
        let single = fleet.intersections.len() == 1 && fleet.intersections[0].is_single_form();
        let (stop_line_m, signal, intersection) = if single {
            let i = fleet.intersections.into_iter().next().expect("one");
            (Some(i.stop_line_m), Some(i.signal), Vec::new())
        } else {
            let all = fleet.intersections.into_iter().map(Into::into).collect();
            (None, None, all)
        };
        let r = fleet.road;
        FleetFile {
            road: RoadFile {
                lanes: r.lanes,
                speed_limit_mps: r.speed_limit_mps,
                stop_line_m,
                exit_distance_m: r.exit_distance_m,
                lane_width_m: r.lane_width_m,
                lane_change_s: r.lane_change_s,
                entry_distance_m: r.entry_distance_m,
            },
            signal,
            vehicle_defaults: fleet.defaults,
            human: (fleet.human != crate::driver::HumanParams::default()).then_some(fleet.human),
            intersection,
            car,
            flow,
        }
    }
}

// ---------------------------------------------------------------------------------
// Semantic checks.

impl Checker<'_> {
    fn fleet(&mut self, raw: RawFleet) -> Fleet {
        let road = self.road(&raw.road);
        let intersections = self.intersections(&raw);
        let base = VehicleParams::default();
        let (defaults, defaults_ok) = match &raw.vehicle_defaults {
            Some(d) => (d.apply_to(&base), self.params("vehicle_defaults", d)),
            None => (base, true),
        };
        let raw_flows = raw.flow.as_deref().unwrap_or(&[]);
        let cars = self.cars(&raw, &road, &defaults, defaults_ok, !raw_flows.is_empty());
        let entry = raw.road.entry_distance_m.as_ref();
        let first_id = cars.iter().map(|c| u64::from(c.id) + 1).max().unwrap_or(1);
        let flows = self.flows(raw_flows, &road, entry, &defaults, cars.len(), first_id);
        let human = self.human(raw.human.as_ref());
        Fleet {
            road,
            intersections,
            defaults,
            cars,
            flows,
            human,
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
        self.check(
            "road.exit_distance_m",
            &raw.exit_distance_m,
            Bound::Positive,
        );
        self.check("road.lane_width_m", &raw.lane_width_m, Bound::Positive);
        self.check("road.lane_change_s", &raw.lane_change_s, Bound::Positive);
        let entry_distance_m = self.opt_number(
            "road.entry_distance_m",
            &raw.entry_distance_m,
            Bound::Positive,
        );
        Road {
            lanes: lanes.iter().map(|l| l.get_ref().clone()).collect(),
            speed_limit_mps: *raw.speed_limit_mps.get_ref(),
            exit_distance_m: *raw.exit_distance_m.get_ref(),
            lane_width_m: *raw.lane_width_m.get_ref(),
            lane_change_s: *raw.lane_change_s.get_ref(),
            entry_distance_m,
        }
    }

    /// A signal plan; `prefix` is its key (`signal`, `intersection[1].signal`).
    fn signal(&mut self, prefix: &str, raw: &RawSignal) -> SignalPlan {
        let offset_s = match &raw.offset_s {
            Some(offset) => {
                self.check(&format!("{prefix}.offset_s"), offset, Bound::Any);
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
                &format!("{prefix}.phases"),
                message.to_string(),
            );
        } else if !phases.iter().any(|p| p.state == PhaseState::Green) {
            let message = "no green phase: no vehicle could ever pass the stop line";
            self.fail(
                Some(raw.phases.span()),
                &format!("{prefix}.phases"),
                message.to_string(),
            );
        }
        for (i, phase) in phases.iter().enumerate() {
            let key = format!("{prefix}.phases[{i}].duration_s");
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
        has_flows: bool,
    ) -> Vec<Car> {
        let raw_cars = raw.car.as_ref().map_or(&[][..], |c| c.get_ref().as_slice());
        if raw_cars.is_empty() && !has_flows {
            let message = "no cars: add at least one [[car]] table with id, lane, speed_mps \
                           and distance_m, or a [[flow]]";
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
            } else if crate::msg::is_rsu(id) {
                let message = format!(
                    "car id {id} is reserved for the RSUs on the air ({} and up): give a \
                     smaller one",
                    crate::msg::FIRST_RSU_ID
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
            let enter_s = self.opt_number(
                &format!("car[{i}].enter_s"),
                &rc.enter_s,
                Bound::NonNegative,
            );
            let params = match &rc.overrides {
                Some(o) => {
                    self.params(&format!("car[{i}].overrides"), o);
                    o.apply_to(defaults)
                }
                None => defaults.clone(),
            };
            // Cars entering later may enter where one stood at the start.
            if self.errors.len() == errors_before && defaults_ok && enter_s.is_none_or(|t| t == 0.0)
            {
                placed.push(i);
            }
            cars.push(Car {
                id,
                lane: lane.unwrap_or(0),
                speed_mps: speed,
                distance_m: distance,
                enter_s: enter_s.unwrap_or(0.0),
                params,
                kind: rc.kind.unwrap_or_default(),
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
                } else if let Some(message) = unsafe_start(front, rear, gap_m - length_m) {
                    let span = raw_cars[pair[1]].get_ref().speed_mps.span();
                    let key = format!("car[{}].speed_mps", pair[1]);
                    self.fail(Some(span), &key, format!("in lane {lane_name}, {message}"));
                }
            }
        }
    }
}

/// Why `rear`, starting `gap_m` bumper to bumper behind `front`, could not keep
/// d_safe however it braked (`crate::braking`, both cruising at the start, the
/// reaction time its actuator delay and the longest plant step, 0.1 s), if so.
pub fn unsafe_start(front: &Car, rear: &Car, gap_m: f64) -> Option<String> {
    let p = &rear.params;
    let now = crate::braking::Following {
        gap_m,
        v_mps: rear.speed_mps,
        v_lead_mps: front.speed_mps,
        a_mps2: 0.0,
        a_lead_mps2: 0.0,
    };
    let bounds = crate::braking::BrakingBounds {
        d_max_mps2: p.d_max_mps2,
        jerk_mps3: p.jerk_max_mps3,
        react_s: p.actuator_delay_s + 0.1,
    };
    let closest = crate::braking::closest_gap_m(&now, &bounds, f64::NEG_INFINITY);
    (closest < p.d_safe_m).then(|| {
        format!(
            "car {} starts {gap_m:.1} m behind car {} at {} m/s to its {} m/s: braking at \
             once (d_max {} m/s^2, jerk {} m/s^3) it would still close to {closest:.2} m, \
             below d_safe {} m if car {} brakes; start it farther back or slower",
            rear.id,
            front.id,
            rear.speed_mps,
            front.speed_mps,
            p.d_max_mps2,
            p.jerk_max_mps3,
            p.d_safe_m,
            front.id
        )
    })
}

#[cfg(test)]
mod start_tests;
#[cfg(test)]
mod tests;
