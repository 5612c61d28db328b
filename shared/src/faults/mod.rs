//! The fault plan: what the emulated DSRC channel does to messages (range and
//! distance-dependent reception, latency and jitter, independent and bursty loss,
//! scheduled faults, GPS error), parsed from TOML and validated before any process
//! starts. [`crate::channel::Channel::decide`] applies it.
//!
//! Without a plan ([`FaultPlan::ideal`]) the channel delivers everything after one
//! 10 ms plant step. The plant passes the validated plan to its children as TOML again
//! (`toml::to_string(&plan)`), which parses back into an equal [`FaultPlan`].
//!
//! Every invalid input is a [`FaultPlanError`] that names the file, the line and
//! column, the key (`scheduled[2].to_s`, arrays by 0-based position in file order) and
//! what is wrong, exactly like a [`crate::fleet::FleetError`]. The format, the models
//! and their sources are described in `fleets/faults/README.md`.
//!
//! How it works, as for the fleet file: the text is deserialised into private `Raw*`
//! mirrors (`deny_unknown_fields`, values wrapped in [`toml::Spanned`]), then every
//! semantic check runs and the error that comes first in the file is reported. The
//! same mirrors, built back from a plan, are what [`FaultPlan`] serialises to.

use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::input::{Bound, Checker, InputError, toml_error, unit_of};
use crate::msg::{MsgClass, RSU_ID, is_rsu};
use crate::rng::{counter_hash, splitmix_at, standard_normal, unit_f64};

/// Latency of the ideal channel, ms: one 10 ms plant step, which with the 50 ms
/// actuator delay makes Table I's 60 ms.
pub const DEFAULT_LATENCY_MS: f64 = 10.0;

/// The message classes in the order of [`FaultPlan::classes`] (`class as usize`).
pub const CLASSES: [MsgClass; 4] = [MsgClass::Bsm, MsgClass::Spat, MsgClass::Map, MsgClass::Plan];

/// Where `sweep` keys are reported from ([`FaultPlan::set`] has no file).
const SWEEP: &str = "sweep setting";

/// A validated fault plan. Construct it with [`FaultPlan::ideal`],
/// [`FaultPlan::from_toml_str`] or [`FaultPlan::from_file`]; adjust it with
/// [`FaultPlan::set`].
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(into = "RawPlan")]
pub struct FaultPlan {
    /// `[range]`: distance-dependent reception and hard cut-offs.
    pub range: RangeModel,
    /// `[latency]`: of every message unless overridden.
    pub latency: Latency,
    /// `[loss] p`: independent loss probability unless overridden.
    pub loss_p: f64,
    /// `[burst]`: a Gilbert-Elliott chain per link unless overridden.
    pub burst: Option<Burst>,
    /// `[class.bsm]`, `[class.spat]`, `[class.map]`, `[class.plan]`, indexed by
    /// `MsgClass as usize` (see [`CLASSES`]).
    pub classes: [Overrides; 4],
    /// `[[car]]`: overrides for the messages a car *sends*, in file order.
    pub cars: Vec<CarOverrides>,
    /// `[[scheduled]]`, in file order.
    pub scheduled: Vec<Scheduled>,
    /// Where the car ids of the file are, for [`FaultPlan::check_cars`].
    places: Places,
}

/// Distance-dependent reception, separately for V2V and V2I (V2I: sender or receiver
/// is the RSU). `None` ranges mean no distance effect.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeModel {
    /// R of the Nakagami model for car-to-car links: the distance at which the mean
    /// received power equals the receiver's sensitivity, m.
    pub v2v_m: Option<f64>,
    /// R for links to or from the RSU, m.
    pub v2i_m: Option<f64>,
    /// Nothing is received beyond this distance (V2V), m.
    pub cutoff_v2v_m: Option<f64>,
    /// Nothing is received beyond this distance (V2I), m.
    pub cutoff_v2i_m: Option<f64>,
    /// alpha of the log-distance path loss (2 = free space).
    pub path_loss_exponent: f64,
    /// Nakagami m (>= 0.5) up to the first of `m_steps`.
    pub nakagami_m: f64,
    /// From `from_m` on, m is `m` (strictly increasing `from_m`).
    pub m_steps: Vec<MStep>,
}

impl Default for RangeModel {
    fn default() -> Self {
        RangeModel {
            v2v_m: None,
            v2i_m: None,
            cutoff_v2v_m: None,
            cutoff_v2i_m: None,
            path_loss_exponent: 2.0,
            nakagami_m: 3.0,
            m_steps: Vec::new(),
        }
    }
}

impl RangeModel {
    /// Nakagami m at `distance_m`.
    pub fn m_at(&self, distance_m: f64) -> f64 {
        self.m_steps
            .iter()
            .rev()
            .find(|s| distance_m >= s.from_m)
            .map_or(self.nakagami_m, |s| s.m)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MStep {
    pub from_m: f64,
    pub m: f64,
}

/// Latency of one message class: fixed part plus jitter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Latency {
    pub fixed_ms: f64,
    pub jitter: Jitter,
    /// Scale of the jitter, ms: the width (uniform), the standard deviation (normal)
    /// or the mean (exponential).
    pub jitter_ms: f64,
}

impl Default for Latency {
    fn default() -> Self {
        Latency {
            fixed_ms: DEFAULT_LATENCY_MS,
            jitter: Jitter::None,
            jitter_ms: 0.0,
        }
    }
}

/// The distribution of the latency's jitter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Jitter {
    None,
    /// Uniform in [0, jitter_ms).
    Uniform,
    /// Normal, mean 0, standard deviation jitter_ms, truncated at
    /// +-[`Jitter::NORMAL_CAP_SD`] sd; the total latency is clamped at >= 0.
    Normal,
    /// Exponential with mean jitter_ms, truncated at
    /// [`Jitter::EXPONENTIAL_CAP_MEANS`] means.
    Exponential,
}

impl Jitter {
    /// P(|Z| > 4) = 6.3e-5.
    pub const NORMAL_CAP_SD: f64 = 4.0;
    /// P(X > 10 mean) = 4.5e-5.
    pub const EXPONENTIAL_CAP_MEANS: f64 = 10.0;
}

/// A Gilbert-Elliott two-state loss chain, with Linux netem's `loss gemodel p r 1-h
/// 1-k` parameters. Per message: first the transition, then the loss in the new state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Burst {
    /// P(good -> bad) per message.
    pub p: f64,
    /// P(bad -> good) per message.
    pub r: f64,
    /// Loss probability in the bad state (netem's 1-h).
    pub bad_loss: f64,
    /// Loss probability in the good state (netem's 1-k).
    pub good_loss: f64,
}

impl Burst {
    /// What `set` starts from when a plan has no chain: one that never turns bad.
    const NEUTRAL: Burst = Burst {
        p: 0.0,
        r: 1.0,
        bad_loss: 1.0,
        good_loss: 0.0,
    };

    /// Long-run loss ratio: `(p bad_loss + r good_loss) / (p + r)`.
    pub fn stationary_loss(&self) -> f64 {
        if self.p + self.r == 0.0 {
            return self.good_loss;
        }
        (self.p * self.bad_loss + self.r * self.good_loss) / (self.p + self.r)
    }
}

/// Overrides of a message class or of a sending car: each key replaces the plan's.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    pub latency: LatencyOverride,
    pub loss_p: Option<f64>,
    /// Replaces the plan's chain (`p = 0` switches bursts off).
    pub burst: Option<Burst>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LatencyOverride {
    pub fixed_ms: Option<f64>,
    pub jitter: Option<Jitter>,
    pub jitter_ms: Option<f64>,
}

impl LatencyOverride {
    fn is_empty(&self) -> bool {
        *self == LatencyOverride::default()
    }

    fn apply(&self, l: &mut Latency) {
        if let Some(v) = self.fixed_ms {
            l.fixed_ms = v;
        }
        if let Some(v) = self.jitter {
            l.jitter = v;
        }
        if let Some(v) = self.jitter_ms {
            l.jitter_ms = v;
        }
    }
}

impl Overrides {
    fn is_empty(&self) -> bool {
        *self == Overrides::default()
    }

    fn apply(&self, link: &mut LinkParams) {
        self.latency.apply(&mut link.latency);
        if let Some(p) = self.loss_p {
            link.loss_p = p;
        }
        if let Some(b) = self.burst {
            link.burst = Some(b);
        }
    }
}

/// `[[car]]`: overrides for everything car `id` sends (sender side).
#[derive(Debug, Clone, PartialEq)]
pub struct CarOverrides {
    pub id: u32,
    pub overrides: Overrides,
}

/// The latency and loss that apply to one (class, sender): the plan's, then the
/// class's overrides, then the sending car's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkParams {
    pub latency: Latency,
    pub loss_p: f64,
    pub burst: Option<Burst>,
}

/// `[[scheduled]]`: a fault active in the half-open window [`from_s`, `to_s`).
#[derive(Debug, Clone, PartialEq)]
pub struct Scheduled {
    pub fault: Fault,
    /// Only messages of this class (not for `gps_error`, which is about BSMs).
    pub class: Option<MsgClass>,
    /// Default 0.
    pub from_s: f64,
    /// `None`: to the end of the run.
    pub to_s: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// Nothing from the car and nothing to it.
    RadioSilent { car: u32 },
    /// Nothing from `sender` to `receiver`, and unless `one_way` nothing back either
    /// ([`RSU_ID`] for the RSU).
    LinkDown {
        sender: u32,
        receiver: u32,
        one_way: bool,
    },
    /// Nothing from or to the RSU.
    RsuDown,
    /// No car-to-car message.
    V2vDown,
    /// The car's BSMs report its position off by `bias_m` plus normal noise of standard
    /// deviation `noise_m`, along the road.
    GpsError { car: u32, bias_m: f64, noise_m: f64 },
    /// What the node sends goes out malformed (`radio::corrupt_*`): a car's BSMs
    /// alternately with a NaN position and speed and with a sender id not in the
    /// fleet; the RSU's SPaT, MAP and plan entries with NaN times or impossible
    /// fields. Receivers must reject them. Written `car = N` or `sender = "rsu"`.
    Malformed { sender: u32 },
}

impl Fault {
    pub fn kind(&self) -> FaultKind {
        match self {
            Fault::RadioSilent { .. } => FaultKind::RadioSilent,
            Fault::LinkDown { .. } => FaultKind::LinkDown,
            Fault::RsuDown => FaultKind::RsuDown,
            Fault::V2vDown => FaultKind::V2vDown,
            Fault::GpsError { .. } => FaultKind::GpsError,
            Fault::Malformed { .. } => FaultKind::Malformed,
        }
    }
}

/// One reception to decide.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reception {
    pub class: MsgClass,
    pub sender: u32,
    pub receiver: u32,
    /// The message's sequence number (BSM/SPaT/MAP msgCnt, plan revision).
    pub seq: u32,
    /// True distance between the antennas at send time, m.
    pub distance_m: f64,
    /// Sim time of the tick the message was sent in, s.
    pub sent_t_s: f64,
}

impl Reception {
    /// Whether the sender or the receiver is an RSU.
    pub fn is_v2i(&self) -> bool {
        is_rsu(self.sender) || is_rsu(self.receiver)
    }
}

/// Whether node `named` of a fault plan (a car id, or [`RSU_ID`] for `"rsu"`) is node
/// `id` on the air: `"rsu"` names every RSU of an arterial.
fn names_node(named: u32, id: u32) -> bool {
    named == id || (named == RSU_ID && is_rsu(id))
}

/// The kinds of scheduled fault, as the file names them (`kind = "link_down"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    RadioSilent,
    LinkDown,
    RsuDown,
    V2vDown,
    GpsError,
    Malformed,
}

impl FaultKind {
    pub const ALL: [FaultKind; 6] = [
        FaultKind::RadioSilent,
        FaultKind::LinkDown,
        FaultKind::RsuDown,
        FaultKind::V2vDown,
        FaultKind::GpsError,
        FaultKind::Malformed,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FaultKind::RadioSilent => "radio_silent",
            FaultKind::LinkDown => "link_down",
            FaultKind::RsuDown => "rsu_down",
            FaultKind::V2vDown => "v2v_down",
            FaultKind::GpsError => "gps_error",
            FaultKind::Malformed => "malformed",
        }
    }

    pub fn from_name(name: &str) -> Option<FaultKind> {
        FaultKind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The keys a fault of this kind takes, besides `kind`, `from_s` and `to_s`.
    fn keys(self) -> &'static [&'static str] {
        match self {
            FaultKind::RadioSilent => &["car", "class"],
            FaultKind::LinkDown => &["sender", "receiver", "one_way", "class"],
            FaultKind::RsuDown | FaultKind::V2vDown => &["class"],
            FaultKind::Malformed => &["car", "sender"],
            FaultKind::GpsError => &["car", "bias_m", "noise_m"],
        }
    }
}

impl Scheduled {
    /// Whether the window holds `t_s` (compared with a 1 ns tolerance, so that a send
    /// time `k * step` that misses a boundary by rounding counts as on it).
    pub fn active_at(&self, t_s: f64) -> bool {
        const EPS: f64 = 1e-9;
        t_s >= self.from_s - EPS && self.to_s.is_none_or(|to| t_s < to - EPS)
    }

    /// Whether this fault drops `rx` (ignoring the window).
    fn drops(&self, rx: &Reception) -> bool {
        if self.class.is_some_and(|c| c != rx.class) {
            return false;
        }
        let (s, r) = (rx.sender, rx.receiver);
        match self.fault {
            Fault::RadioSilent { car } => s == car || r == car,
            Fault::LinkDown {
                sender,
                receiver,
                one_way,
            } => {
                let (is, ir) = (names_node(sender, s), names_node(receiver, r));
                (is && ir) || (!one_way && names_node(receiver, s) && names_node(sender, r))
            }
            Fault::RsuDown => is_rsu(s) || is_rsu(r),
            Fault::V2vDown => !is_rsu(s) && !is_rsu(r),
            Fault::GpsError { .. } | Fault::Malformed { .. } => false,
        }
    }
}

/// Positions of car ids in the parsed file (key, line, column), for
/// [`FaultPlan::check_cars`]. Not part of the plan's value: always equal.
#[derive(Debug, Clone, Default)]
struct Places(Vec<(String, usize, usize)>);

impl PartialEq for Places {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl Places {
    fn of(&self, key: &str) -> (Option<usize>, Option<usize>) {
        self.0
            .iter()
            .find(|(k, _, _)| k == key)
            .map_or((None, None), |(_, l, c)| (Some(*l), Some(*c)))
    }
}

impl Default for FaultPlan {
    fn default() -> Self {
        FaultPlan::ideal()
    }
}

impl FaultPlan {
    /// No faults, every message delivered after [`DEFAULT_LATENCY_MS`].
    pub fn ideal() -> FaultPlan {
        FaultPlan {
            range: RangeModel::default(),
            latency: Latency::default(),
            loss_p: 0.0,
            burst: None,
            classes: Default::default(),
            cars: Vec::new(),
            scheduled: Vec::new(),
            places: Places::default(),
        }
    }

    /// Parses and validates a fault plan's text. `file` names the file in messages.
    pub fn from_toml_str(text: &str, file: &str) -> Result<FaultPlan, FaultPlanError> {
        let raw: RawPlan = toml::from_str(text).map_err(|e| toml_error(&e, text, file))?;
        let mut checker = Checker::new(text, file);
        let mut plan = checker.plan(raw);
        match checker.first_error() {
            Some(error) => Err(error),
            None => {
                plan.places = Places(checker.places);
                Ok(plan)
            }
        }
    }

    /// Reads, parses and validates a fault plan file.
    pub fn from_file(path: &Path) -> Result<FaultPlan, FaultPlanError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| FaultPlanError {
            file: file.clone(),
            line: None,
            column: None,
            key: None,
            message: format!("cannot read the fault plan: {e}"),
        })?;
        FaultPlan::from_toml_str(&text, &file)
    }

    /// Checks that every car the plan names (`[[car]] id`, a scheduled fault's `car`,
    /// `sender` or `receiver`) is one of `car_ids`, the fleet's. The error names the
    /// first unknown one, with its line when the plan came from a file.
    pub fn check_cars(&self, car_ids: &[u32], file: &str) -> Result<(), FaultPlanError> {
        let mut refs: Vec<(String, u32)> = Vec::new();
        for (i, c) in self.cars.iter().enumerate() {
            refs.push((format!("car[{i}].id"), c.id));
        }
        for (i, s) in self.scheduled.iter().enumerate() {
            match s.fault {
                Fault::RadioSilent { car } | Fault::GpsError { car, .. } => {
                    refs.push((format!("scheduled[{i}].car"), car));
                }
                // The RSU is filtered out below.
                Fault::Malformed { sender } => {
                    refs.push((format!("scheduled[{i}].car"), sender));
                }
                Fault::LinkDown {
                    sender, receiver, ..
                } => {
                    refs.push((format!("scheduled[{i}].sender"), sender));
                    refs.push((format!("scheduled[{i}].receiver"), receiver));
                }
                Fault::RsuDown | Fault::V2vDown => {}
            }
        }
        let mut unknown: Vec<FaultPlanError> = refs
            .into_iter()
            .filter(|(_, id)| *id != RSU_ID && !car_ids.contains(id))
            .map(|(key, id)| {
                let (line, column) = self.places.of(&key);
                let mut known: Vec<u32> = car_ids.to_vec();
                known.sort_unstable();
                let mut list: Vec<String> = known.iter().take(20).map(u32::to_string).collect();
                if known.len() > 20 {
                    list.push("...".to_string());
                }
                FaultPlanError {
                    file: file.to_string(),
                    line,
                    column,
                    key: Some(key),
                    message: format!(
                        "car {id} is not in the fleet (its cars: {})",
                        list.join(", ")
                    ),
                }
            })
            .collect();
        unknown.sort_by_key(|e| (e.line.unwrap_or(usize::MAX), e.column.unwrap_or(0)));
        match unknown.into_iter().next() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Applies one sweep setting `key = value`, with the bounds of the file format.
    /// Keys (see `fleets/faults/README.md`):
    ///
    /// - `loss.p`; `latency.fixed_ms`, `latency.jitter_ms`;
    ///   `burst.p`, `burst.r`, `burst.bad_loss`, `burst.good_loss`;
    /// - `range.v2v_m`, `range.v2i_m`, `range.cutoff_v2v_m`, `range.cutoff_v2i_m`,
    ///   `range.path_loss_exponent`, `range.nakagami_m`;
    /// - `class.<bsm|spat|map|plan>.` and `car.<id>.` followed by `loss.p`,
    ///   `latency.fixed_ms`, `latency.jitter_ms` or `burst.<p|r|bad_loss|good_loss>`.
    ///
    /// A `burst.*` key on a plan (or override) without a chain starts from the plan's
    /// chain, or failing that from p = 0, r = 1, bad_loss = 1, good_loss = 0. A
    /// `car.<id>` key adds the car's overrides if it has none (run
    /// [`FaultPlan::check_cars`] afterwards). The error names the key.
    pub fn set(&mut self, key: &str, value: f64) -> Result<(), FaultPlanError> {
        let fail = |message: String| FaultPlanError {
            file: SWEEP.to_string(),
            line: None,
            column: None,
            key: Some(key.to_string()),
            message,
        };
        let parts: Vec<&str> = key.split('.').collect();
        let mut next = self.clone();
        if !next.set_unchecked(&parts, value) {
            return Err(fail(format!(
                "unknown sweep key (value {value}); the keys are loss.p, latency.fixed_ms, \
                 latency.jitter_ms, burst.p, burst.r, burst.bad_loss, burst.good_loss, \
                 range.v2v_m, range.v2i_m, range.cutoff_v2v_m, range.cutoff_v2i_m, \
                 range.path_loss_exponent, range.nakagami_m, and class.<bsm|spat|map|plan>.<key> \
                 or car.<id>.<key> with <key> one of loss.p, latency.fixed_ms, \
                 latency.jitter_ms, burst.p, burst.r, burst.bad_loss, burst.good_loss"
            )));
        }
        let bound = match parts.last().copied() {
            Some("p" | "r" | "bad_loss" | "good_loss") => Bound::Probability,
            Some("fixed_ms" | "jitter_ms") => Bound::Latency,
            Some("nakagami_m") => Bound::NakagamiM,
            _ => Bound::Positive,
        };
        if let Some(problem) = bound.problem(value, unit_of(key)) {
            return Err(fail(problem));
        }
        // jitter_ms without a distribution would silently do nothing.
        if parts.last() == Some(&"jitter_ms") && value > 0.0 {
            let base = next.latency.jitter;
            let has = |j: Option<Jitter>| j.unwrap_or(base) != Jitter::None;
            let jitter_known = match parts[0] {
                "latency" => base != Jitter::None,
                "class" => has(class_index(parts[1]).and_then(|i| next.classes[i].latency.jitter)),
                _ => {
                    let car = parts[1]
                        .parse::<u32>()
                        .ok()
                        .and_then(|id| next.cars.iter().find(|c| c.id == id));
                    has(car.and_then(|c| c.overrides.latency.jitter))
                        || next.classes.iter().any(|c| has(c.latency.jitter))
                }
            };
            if !jitter_known {
                return Err(fail(
                    "the jitter distribution is \"none\": set latency.jitter to \"uniform\", \
                     \"normal\" or \"exponential\" in the fault plan to sweep jitter_ms"
                        .to_string(),
                ));
            }
        }
        *self = next;
        Ok(())
    }

    /// The setting behind `set`; false for an unknown key.
    fn set_unchecked(&mut self, parts: &[&str], value: f64) -> bool {
        let base_burst = self.burst.unwrap_or(Burst::NEUTRAL);
        match parts {
            ["loss", "p"] => self.loss_p = value,
            ["latency", "fixed_ms"] => self.latency.fixed_ms = value,
            ["latency", "jitter_ms"] => self.latency.jitter_ms = value,
            ["burst", field] => {
                let mut b = base_burst;
                if !set_burst(&mut b, field, value) {
                    return false;
                }
                self.burst = Some(b);
            }
            ["range", field] => {
                let r = &mut self.range;
                match *field {
                    "v2v_m" => r.v2v_m = Some(value),
                    "v2i_m" => r.v2i_m = Some(value),
                    "cutoff_v2v_m" => r.cutoff_v2v_m = Some(value),
                    "cutoff_v2i_m" => r.cutoff_v2i_m = Some(value),
                    "path_loss_exponent" => r.path_loss_exponent = value,
                    "nakagami_m" => r.nakagami_m = value,
                    _ => return false,
                }
            }
            ["class", class, rest @ ..] => {
                let Some(i) = class_index(class) else {
                    return false;
                };
                return set_override(&mut self.classes[i], rest, value, base_burst);
            }
            ["car", id, rest @ ..] => {
                let Ok(id) = id.parse::<u32>() else {
                    return false;
                };
                let mut o = self
                    .cars
                    .iter()
                    .find(|c| c.id == id)
                    .map_or_else(Overrides::default, |c| c.overrides.clone());
                if !set_override(&mut o, rest, value, base_burst) {
                    return false;
                }
                match self.cars.iter_mut().find(|c| c.id == id) {
                    Some(c) => c.overrides = o,
                    None => self.cars.push(CarOverrides { id, overrides: o }),
                }
            }
            _ => return false,
        }
        true
    }

    /// Whether node `sender` (a car, or an RSU) sends malformed messages at `t_s`
    /// (a `malformed` fault; `node = "rsu"`, [`RSU_ID`], is every RSU of an arterial).
    pub fn malformed_at(&self, sender: u32, t_s: f64) -> bool {
        self.scheduled.iter().any(|s| {
            matches!(s.fault, Fault::Malformed { sender: n } if names_node(n, sender))
                && s.active_at(t_s)
        })
    }

    /// GPS error of car `car`'s reported BSM position at `t_s`, m along the road: the
    /// sum over its active `gps_error` faults of `bias_m + noise_m * N(0, 1)`, the
    /// normal draw a pure function of (seed, car, seq, fault). 0 without such a fault.
    pub fn gps_error_m(&self, seed: u64, car: u32, seq: u32, t_s: f64) -> f64 {
        const GPS_STREAM: u64 = 0x6770_735f_6e6f_6973; // "gps_nois"
        let mut error = 0.0;
        for (i, s) in self.scheduled.iter().enumerate() {
            if let Fault::GpsError {
                car: c,
                bias_m,
                noise_m,
            } = s.fault
                && c == car
                && s.active_at(t_s)
            {
                error += bias_m;
                if noise_m > 0.0 {
                    let base = counter_hash(&[seed, car as u64, GPS_STREAM, seq as u64, i as u64]);
                    let z = standard_normal(
                        unit_f64(splitmix_at(base, 1)),
                        unit_f64(splitmix_at(base, 2)),
                    );
                    error += noise_m * z;
                }
            }
        }
        error
    }

    /// Largest latency any message can have, s (before quantising to plant steps;
    /// receivers size their hold buffers from `latency_ticks` of it).
    pub fn max_latency_s(&self) -> f64 {
        let mut max_ms: f64 = 0.0;
        for class in CLASSES {
            let mut l = self.latency;
            self.classes[class as usize].latency.apply(&mut l);
            max_ms = max_ms.max(l.max_ms());
            for car in &self.cars {
                let mut lc = l;
                car.overrides.latency.apply(&mut lc);
                max_ms = max_ms.max(lc.max_ms());
            }
        }
        max_ms / 1000.0
    }

    /// The parameters of messages of `class` sent by `sender`: the plan's, then the
    /// class's overrides, then the sending car's.
    pub fn link_params(&self, class: MsgClass, sender: u32) -> LinkParams {
        let mut link = LinkParams {
            latency: self.latency,
            loss_p: self.loss_p,
            burst: self.burst,
        };
        self.classes[class as usize].apply(&mut link);
        if let Some(c) = self.cars.iter().find(|c| c.id == sender) {
            c.overrides.apply(&mut link);
        }
        link
    }

    /// The overrides of one message class.
    pub fn class_overrides(&self, class: MsgClass) -> &Overrides {
        &self.classes[class as usize]
    }

    /// Whether a scheduled fault active at the send time drops `rx`.
    pub fn scheduled_drop(&self, rx: &Reception) -> bool {
        self.scheduled
            .iter()
            .any(|s| s.active_at(rx.sent_t_s) && s.drops(rx))
    }
}

fn class_index(name: &str) -> Option<usize> {
    CLASSES.iter().position(|c| class_name(*c) == name)
}

fn class_name(c: MsgClass) -> &'static str {
    match c {
        MsgClass::Bsm => "bsm",
        MsgClass::Spat => "spat",
        MsgClass::Map => "map",
        MsgClass::Plan => "plan",
    }
}

fn set_burst(b: &mut Burst, field: &str, value: f64) -> bool {
    match field {
        "p" => b.p = value,
        "r" => b.r = value,
        "bad_loss" => b.bad_loss = value,
        "good_loss" => b.good_loss = value,
        _ => return false,
    }
    true
}

fn set_override(o: &mut Overrides, parts: &[&str], value: f64, base_burst: Burst) -> bool {
    match parts {
        ["loss", "p"] => o.loss_p = Some(value),
        ["latency", "fixed_ms"] => o.latency.fixed_ms = Some(value),
        ["latency", "jitter_ms"] => o.latency.jitter_ms = Some(value),
        ["burst", field] => {
            let mut b = o.burst.unwrap_or(base_burst);
            if !set_burst(&mut b, field, value) {
                return false;
            }
            o.burst = Some(b);
        }
        _ => return false,
    }
    true
}

/// An invalid or unreadable fault plan (see [`InputError`]).
pub type FaultPlanError = InputError;

mod check;
mod raw;

use raw::*;

#[cfg(test)]
mod tests;
