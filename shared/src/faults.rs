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
use std::ops::Range;
use std::path::Path;

use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::input::{Bound, Checker, InputError, toml_error, unit_of};
use crate::msg::{MsgClass, RSU_ID};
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
    /// Whether the sender or the receiver is the RSU.
    pub fn is_v2i(&self) -> bool {
        self.sender == RSU_ID || self.receiver == RSU_ID
    }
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
            } => (s == sender && r == receiver) || (!one_way && s == receiver && r == sender),
            Fault::RsuDown => s == RSU_ID || r == RSU_ID,
            Fault::V2vDown => s != RSU_ID && r != RSU_ID,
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
            Some("fixed_ms" | "jitter_ms") => Bound::NonNegative,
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

    /// Whether node `sender` (a car, or `RSU_ID`) sends malformed messages at `t_s`
    /// (a `malformed` fault).
    pub fn malformed_at(&self, sender: u32, t_s: f64) -> bool {
        self.scheduled.iter().any(|s| {
            matches!(s.fault, Fault::Malformed { sender: n } if n == sender) && s.active_at(t_s)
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

// ---------------------------------------------------------------------------------
// The file as written: private mirrors with spans, read and written.

fn sp<T>(value: T) -> Spanned<T> {
    Spanned::new(0..0, value)
}

#[derive(Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawPlan {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    range: Option<RawRange>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    latency: Option<RawLatency>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    loss: Option<RawLoss>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    burst: Option<RawBurst>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    class: Option<RawClasses>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    car: Option<Vec<Spanned<RawCar>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    scheduled: Option<Vec<Spanned<RawScheduled>>>,
}

#[derive(Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawRange {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    v2v_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    v2i_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cutoff_v2v_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cutoff_v2i_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    path_loss_exponent: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    nakagami_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    m_steps: Option<Spanned<Vec<Spanned<RawMStep>>>>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawMStep {
    from_m: Spanned<f64>,
    m: Spanned<f64>,
}

#[derive(Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawLatency {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    fixed_ms: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    jitter: Option<Spanned<Jitter>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    jitter_ms: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawLoss {
    p: Spanned<f64>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawBurst {
    p: Spanned<f64>,
    r: Spanned<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    bad_loss: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    good_loss: Option<Spanned<f64>>,
}

#[derive(Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawClasses {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    bsm: Option<RawOverrides>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    spat: Option<RawOverrides>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    map: Option<RawOverrides>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    plan: Option<RawOverrides>,
}

#[derive(Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawOverrides {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    latency: Option<RawLatency>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    loss: Option<RawLoss>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    burst: Option<RawBurst>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawCar {
    id: Spanned<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    latency: Option<RawLatency>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    loss: Option<RawLoss>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    burst: Option<RawBurst>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawScheduled {
    kind: Spanned<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    car: Option<Spanned<u32>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sender: Option<Spanned<RawNode>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    receiver: Option<Spanned<RawNode>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    one_way: Option<Spanned<bool>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    class: Option<Spanned<MsgClass>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    bias_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    noise_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    from_s: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    to_s: Option<Spanned<f64>>,
}

/// An end of a link: a car id, or `"rsu"`.
#[derive(Debug, Clone, Copy, PartialEq)]
enum RawNode {
    Car(u32),
    Rsu,
}

impl RawNode {
    fn id(self) -> u32 {
        match self {
            RawNode::Car(id) => id,
            RawNode::Rsu => RSU_ID,
        }
    }

    fn of(id: u32) -> RawNode {
        if id == RSU_ID {
            RawNode::Rsu
        } else {
            RawNode::Car(id)
        }
    }
}

impl Serialize for RawNode {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            RawNode::Car(id) => s.serialize_u32(*id),
            RawNode::Rsu => s.serialize_str("rsu"),
        }
    }
}

impl<'de> Deserialize<'de> for RawNode {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = RawNode;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a car id or \"rsu\"")
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<RawNode, E> {
                u32::try_from(v)
                    .ok()
                    .filter(|id| *id != RSU_ID)
                    .map(RawNode::Car)
                    .ok_or_else(|| E::custom(format!("expected a car id or \"rsu\", got {v}")))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<RawNode, E> {
                self.visit_i64(i64::try_from(v).unwrap_or(-1))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<RawNode, E> {
                if v == "rsu" {
                    Ok(RawNode::Rsu)
                } else {
                    Err(E::custom(format!(
                        "expected a car id or \"rsu\", got \"{v}\""
                    )))
                }
            }
        }
        d.deserialize_any(Visitor)
    }
}

// ---------------------------------------------------------------------------------
// Writing a plan back: the same schema as the input.

impl From<&Latency> for RawLatency {
    fn from(l: &Latency) -> Self {
        RawLatency {
            fixed_ms: Some(sp(l.fixed_ms)),
            jitter: (l.jitter != Jitter::None).then(|| sp(l.jitter)),
            jitter_ms: (l.jitter_ms != 0.0).then(|| sp(l.jitter_ms)),
        }
    }
}

impl From<&Burst> for RawBurst {
    fn from(b: &Burst) -> Self {
        RawBurst {
            p: sp(b.p),
            r: sp(b.r),
            bad_loss: Some(sp(b.bad_loss)),
            good_loss: Some(sp(b.good_loss)),
        }
    }
}

impl From<&Overrides> for RawOverrides {
    fn from(o: &Overrides) -> Self {
        let l = &o.latency;
        RawOverrides {
            latency: (!l.is_empty()).then(|| RawLatency {
                fixed_ms: l.fixed_ms.map(sp),
                jitter: l.jitter.map(sp),
                jitter_ms: l.jitter_ms.map(sp),
            }),
            loss: o.loss_p.map(|p| RawLoss { p: sp(p) }),
            burst: o.burst.as_ref().map(RawBurst::from),
        }
    }
}

impl From<FaultPlan> for RawPlan {
    fn from(plan: FaultPlan) -> Self {
        let r = &plan.range;
        let range = (*r != RangeModel::default()).then(|| RawRange {
            v2v_m: r.v2v_m.map(sp),
            v2i_m: r.v2i_m.map(sp),
            cutoff_v2v_m: r.cutoff_v2v_m.map(sp),
            cutoff_v2i_m: r.cutoff_v2i_m.map(sp),
            path_loss_exponent: Some(sp(r.path_loss_exponent)),
            nakagami_m: Some(sp(r.nakagami_m)),
            m_steps: (!r.m_steps.is_empty()).then(|| {
                sp(r.m_steps
                    .iter()
                    .map(|s| {
                        sp(RawMStep {
                            from_m: sp(s.from_m),
                            m: sp(s.m),
                        })
                    })
                    .collect())
            }),
        });
        let class_of = |c: MsgClass| {
            let o = &plan.classes[c as usize];
            (!o.is_empty()).then(|| RawOverrides::from(o))
        };
        let classes = RawClasses {
            bsm: class_of(MsgClass::Bsm),
            spat: class_of(MsgClass::Spat),
            map: class_of(MsgClass::Map),
            plan: class_of(MsgClass::Plan),
        };
        let any_class = plan.classes.iter().any(|o| !o.is_empty());
        let car: Vec<Spanned<RawCar>> = plan
            .cars
            .iter()
            .map(|c| {
                let o = RawOverrides::from(&c.overrides);
                sp(RawCar {
                    id: sp(c.id),
                    latency: o.latency,
                    loss: o.loss,
                    burst: o.burst,
                })
            })
            .collect();
        let scheduled: Vec<Spanned<RawScheduled>> = plan
            .scheduled
            .iter()
            .map(|s| {
                let mut raw = RawScheduled {
                    kind: sp(s.fault.kind().name().to_string()),
                    car: None,
                    sender: None,
                    receiver: None,
                    one_way: None,
                    class: s.class.map(sp),
                    bias_m: None,
                    noise_m: None,
                    from_s: Some(sp(s.from_s)),
                    to_s: s.to_s.map(sp),
                };
                match s.fault {
                    Fault::RadioSilent { car } => raw.car = Some(sp(car)),
                    Fault::Malformed { sender } if sender == RSU_ID => {
                        raw.sender = Some(sp(RawNode::Rsu))
                    }
                    Fault::Malformed { sender } => raw.car = Some(sp(sender)),
                    Fault::LinkDown {
                        sender,
                        receiver,
                        one_way,
                    } => {
                        raw.sender = Some(sp(RawNode::of(sender)));
                        raw.receiver = Some(sp(RawNode::of(receiver)));
                        raw.one_way = one_way.then(|| sp(true));
                    }
                    Fault::RsuDown | Fault::V2vDown => {}
                    Fault::GpsError {
                        car,
                        bias_m,
                        noise_m,
                    } => {
                        raw.car = Some(sp(car));
                        raw.bias_m = Some(sp(bias_m));
                        raw.noise_m = Some(sp(noise_m));
                    }
                }
                sp(raw)
            })
            .collect();
        RawPlan {
            range,
            latency: Some(RawLatency::from(&plan.latency)),
            loss: Some(RawLoss { p: sp(plan.loss_p) }),
            burst: plan.burst.as_ref().map(RawBurst::from),
            class: any_class.then_some(classes),
            car: (!car.is_empty()).then_some(car),
            scheduled: (!scheduled.is_empty()).then_some(scheduled),
        }
    }
}

// ---------------------------------------------------------------------------------
// Semantic checks.

impl Checker<'_> {
    fn plan(&mut self, raw: RawPlan) -> FaultPlan {
        let mut plan = FaultPlan::ideal();
        if let Some(r) = &raw.range {
            plan.range = self.range(r);
        }
        if let Some(l) = &raw.latency {
            let o = self.latency("latency", l);
            o.apply(&mut plan.latency);
        }
        if let Some(l) = &raw.loss {
            plan.loss_p = self.number("loss.p", &l.p, Bound::Probability);
        }
        if let Some(b) = &raw.burst {
            plan.burst = Some(self.burst("burst", b));
        }
        if let Some(classes) = &raw.class {
            let all = [&classes.bsm, &classes.spat, &classes.map, &classes.plan];
            for (c, o) in CLASSES.iter().zip(all) {
                if let Some(o) = o {
                    let prefix = format!("class.{}", class_name(*c));
                    plan.classes[*c as usize] =
                        self.overrides(&prefix, &o.latency, &o.loss, &o.burst);
                }
            }
        }
        for (i, car) in raw.car.iter().flatten().enumerate() {
            let rc = car.get_ref();
            let id = *rc.id.get_ref();
            if let Some(first) = plan.cars.iter().position(|c| c.id == id) {
                let message = format!(
                    "car {id} has overrides twice (also car[{first}]): each car may appear once"
                );
                self.fail(Some(rc.id.span()), &format!("car[{i}].id"), message);
            }
            self.place(format!("car[{i}].id"), rc.id.span());
            let overrides = self.overrides(&format!("car[{i}]"), &rc.latency, &rc.loss, &rc.burst);
            plan.cars.push(CarOverrides { id, overrides });
        }
        for (i, s) in raw.scheduled.iter().flatten().enumerate() {
            if let Some(s) = self.scheduled(i, s) {
                plan.scheduled.push(s);
            }
        }
        self.jitter_without_distribution(&raw, &plan);
        plan
    }

    /// `jitter_ms` in a table whose effective distribution is "none" would silently do
    /// nothing: reject it.
    fn jitter_without_distribution(&mut self, raw: &RawPlan, plan: &FaultPlan) {
        let base = plan.latency.jitter;
        let class_has = plan
            .classes
            .iter()
            .any(|c| c.latency.jitter.is_some_and(|j| j != Jitter::None));
        let mut tables: Vec<(String, &RawLatency, bool)> = Vec::new();
        if let Some(l) = &raw.latency {
            tables.push(("latency".to_string(), l, base != Jitter::None));
        }
        if let Some(classes) = &raw.class {
            let all = [&classes.bsm, &classes.spat, &classes.map, &classes.plan];
            for (c, o) in CLASSES.iter().zip(all) {
                if let Some(l) = o.as_ref().and_then(|o| o.latency.as_ref()) {
                    let j = plan.classes[*c as usize].latency.jitter.unwrap_or(base);
                    let prefix = format!("class.{}.latency", class_name(*c));
                    tables.push((prefix, l, j != Jitter::None));
                }
            }
        }
        for (i, car) in raw.car.iter().flatten().enumerate() {
            if let Some(l) = &car.get_ref().latency {
                let j = plan.cars[i].overrides.latency.jitter.unwrap_or(base);
                tables.push((
                    format!("car[{i}].latency"),
                    l,
                    j != Jitter::None || class_has,
                ));
            }
        }
        for (prefix, l, has_distribution) in tables {
            if let Some(jm) = &l.jitter_ms
                && *jm.get_ref() > 0.0
                && !has_distribution
            {
                self.fail(
                    Some(jm.span()),
                    &format!("{prefix}.jitter_ms"),
                    "jitter_ms is set but the jitter distribution is \"none\": add jitter = \
                     \"uniform\", \"normal\" or \"exponential\""
                        .to_string(),
                );
            }
        }
    }

    fn range(&mut self, r: &RawRange) -> RangeModel {
        let mut m = RangeModel {
            v2v_m: self.opt_number("range.v2v_m", &r.v2v_m, Bound::Positive),
            v2i_m: self.opt_number("range.v2i_m", &r.v2i_m, Bound::Positive),
            cutoff_v2v_m: self.opt_number("range.cutoff_v2v_m", &r.cutoff_v2v_m, Bound::Positive),
            cutoff_v2i_m: self.opt_number("range.cutoff_v2i_m", &r.cutoff_v2i_m, Bound::Positive),
            ..RangeModel::default()
        };
        if let Some(v) = self.opt_number(
            "range.path_loss_exponent",
            &r.path_loss_exponent,
            Bound::Positive,
        ) {
            m.path_loss_exponent = v;
        }
        if let Some(v) = self.opt_number("range.nakagami_m", &r.nakagami_m, Bound::NakagamiM) {
            m.nakagami_m = v;
        }
        if let Some(steps) = &r.m_steps {
            for (i, s) in steps.get_ref().iter().enumerate() {
                let s = s.get_ref();
                let key = format!("range.m_steps[{i}].from_m");
                let from_m = self.number(&key, &s.from_m, Bound::Positive);
                if let Some(prev) = m.m_steps.last()
                    && from_m.is_finite()
                    && from_m <= prev.from_m
                {
                    let message = format!(
                        "must be greater than the previous step's from_m ({} m), got {from_m} m",
                        prev.from_m
                    );
                    self.fail(Some(s.from_m.span()), &key, message);
                }
                let mv = self.number(&format!("range.m_steps[{i}].m"), &s.m, Bound::NakagamiM);
                m.m_steps.push(MStep { from_m, m: mv });
            }
        }
        m
    }

    fn latency(&mut self, prefix: &str, l: &RawLatency) -> LatencyOverride {
        LatencyOverride {
            fixed_ms: self.opt_number(
                &format!("{prefix}.fixed_ms"),
                &l.fixed_ms,
                Bound::NonNegative,
            ),
            jitter: l.jitter.as_ref().map(|j| *j.get_ref()),
            jitter_ms: self.opt_number(
                &format!("{prefix}.jitter_ms"),
                &l.jitter_ms,
                Bound::NonNegative,
            ),
        }
    }

    fn burst(&mut self, prefix: &str, b: &RawBurst) -> Burst {
        let key = |k: &str| format!("{prefix}.{k}");
        Burst {
            p: self.number(&key("p"), &b.p, Bound::Probability),
            r: self.number(&key("r"), &b.r, Bound::Probability),
            bad_loss: self
                .opt_number(&key("bad_loss"), &b.bad_loss, Bound::Probability)
                .unwrap_or(1.0),
            good_loss: self
                .opt_number(&key("good_loss"), &b.good_loss, Bound::Probability)
                .unwrap_or(0.0),
        }
    }

    fn overrides(
        &mut self,
        prefix: &str,
        latency: &Option<RawLatency>,
        loss: &Option<RawLoss>,
        burst: &Option<RawBurst>,
    ) -> Overrides {
        Overrides {
            latency: latency
                .as_ref()
                .map(|l| self.latency(&format!("{prefix}.latency"), l))
                .unwrap_or_default(),
            loss_p: loss
                .as_ref()
                .map(|l| self.number(&format!("{prefix}.loss.p"), &l.p, Bound::Probability)),
            burst: burst
                .as_ref()
                .map(|b| self.burst(&format!("{prefix}.burst"), b)),
        }
    }

    fn scheduled(&mut self, i: usize, spanned: &Spanned<RawScheduled>) -> Option<Scheduled> {
        let s = spanned.get_ref();
        let key = |k: &str| format!("scheduled[{i}].{k}");
        let name = s.kind.get_ref().as_str();
        let Some(kind) = FaultKind::from_name(name) else {
            let known: Vec<String> = FaultKind::ALL
                .iter()
                .map(|k| format!("\"{}\"", k.name()))
                .collect();
            let message = format!(
                "unknown kind \"{name}\": expected one of {}",
                known.join(", ")
            );
            self.fail(Some(s.kind.span()), &key("kind"), message);
            return None;
        };
        let mut ok = self.only_keys_of(kind, s, &key);
        let from_s = self
            .opt_number(&key("from_s"), &s.from_s, Bound::NonNegative)
            .unwrap_or(0.0);
        let to_s = self.opt_number(&key("to_s"), &s.to_s, Bound::Positive);
        if let (Some(to), Some(span)) = (to_s, s.to_s.as_ref().map(Spanned::span))
            && from_s.is_finite()
            && to.is_finite()
            && to <= from_s
        {
            let message = format!("must be after from_s ({from_s} s), got {to} s");
            self.fail(Some(span), &key("to_s"), message);
        }
        let table = ScheduledTable {
            raw: s,
            span: spanned.span(),
            kind,
            key: &key,
        };
        let fault = match kind {
            FaultKind::RadioSilent => Fault::RadioSilent {
                car: self.scheduled_car(&table, &mut ok),
            },
            FaultKind::LinkDown => self.scheduled_link(&table, &mut ok),
            FaultKind::RsuDown => Fault::RsuDown,
            FaultKind::V2vDown => Fault::V2vDown,
            FaultKind::Malformed => Fault::Malformed {
                sender: self.malformed_sender(&table, &mut ok),
            },
            FaultKind::GpsError => Fault::GpsError {
                car: self.scheduled_car(&table, &mut ok),
                bias_m: self
                    .opt_number(&key("bias_m"), &s.bias_m, Bound::Any)
                    .unwrap_or(0.0),
                noise_m: self
                    .opt_number(&key("noise_m"), &s.noise_m, Bound::NonNegative)
                    .unwrap_or(0.0),
            },
        };
        ok.then_some(Scheduled {
            fault,
            class: s.class.as_ref().map(|c| *c.get_ref()),
            from_s,
            to_s,
        })
    }

    /// Every key present is one `kind` takes.
    fn only_keys_of(
        &mut self,
        kind: FaultKind,
        s: &RawScheduled,
        key: &dyn Fn(&str) -> String,
    ) -> bool {
        let allowed = kind.keys();
        let present: [(&str, Option<Range<usize>>); 7] = [
            ("car", s.car.as_ref().map(Spanned::span)),
            ("sender", s.sender.as_ref().map(Spanned::span)),
            ("receiver", s.receiver.as_ref().map(Spanned::span)),
            ("one_way", s.one_way.as_ref().map(Spanned::span)),
            ("class", s.class.as_ref().map(Spanned::span)),
            ("bias_m", s.bias_m.as_ref().map(Spanned::span)),
            ("noise_m", s.noise_m.as_ref().map(Spanned::span)),
        ];
        let mut ok = true;
        for (name, span) in present {
            if let Some(span) = span
                && !allowed.contains(&name)
            {
                let message = format!(
                    "`{name}` does not apply to kind \"{}\" (its keys: kind, {}, from_s, to_s)",
                    kind.name(),
                    allowed.join(", ")
                );
                self.fail(Some(span), &key(name), message);
                ok = false;
            }
        }
        ok
    }

    /// A key the kind needs is there; if not, says so at the table.
    fn require(&mut self, t: &ScheduledTable<'_>, name: &str, present: bool) -> bool {
        if !present {
            let message = format!("missing key `{name}`: kind \"{}\" needs it", t.kind.name());
            self.fail(Some(t.span.clone()), &(t.key)(name), message);
        }
        present
    }

    /// The `car` of a fault on one car's radio.
    fn scheduled_car(&mut self, t: &ScheduledTable<'_>, ok: &mut bool) -> u32 {
        *ok &= self.require(t, "car", t.raw.car.is_some());
        t.raw.car.as_ref().map_or(0, |c| {
            self.place((t.key)("car"), c.span());
            *c.get_ref()
        })
    }

    fn scheduled_link(&mut self, t: &ScheduledTable<'_>, ok: &mut bool) -> Fault {
        let s = t.raw;
        *ok &= self.require(t, "sender", s.sender.is_some());
        *ok &= self.require(t, "receiver", s.receiver.is_some());
        let mut end = |name: &str, n: &Option<Spanned<RawNode>>| {
            n.as_ref().map_or(0, |n| {
                self.place((t.key)(name), n.span());
                n.get_ref().id()
            })
        };
        let sender = end("sender", &s.sender);
        let receiver = end("receiver", &s.receiver);
        if let (Some(_), Some(r)) = (&s.sender, &s.receiver)
            && sender == receiver
        {
            let message = "a link needs two different ends: sender and receiver are \
                           the same"
                .to_string();
            self.fail(Some(r.span()), &(t.key)("receiver"), message);
        }
        Fault::LinkDown {
            sender,
            receiver,
            one_way: s.one_way.as_ref().is_some_and(|o| *o.get_ref()),
        }
    }

    /// A malformed sender: `car = N` or `sender = "rsu"`, once.
    fn malformed_sender(&mut self, t: &ScheduledTable<'_>, ok: &mut bool) -> u32 {
        let key = t.key;
        match (&t.raw.car, &t.raw.sender) {
            (Some(c), None) => {
                self.place(key("car"), c.span());
                *c.get_ref()
            }
            (None, Some(n)) if *n.get_ref() == RawNode::Rsu => RSU_ID,
            (None, Some(n)) => {
                let message = format!(
                    "`sender` names the RSU here (`sender = \"rsu\"`); for a car \
                     write `car = {}`",
                    n.get_ref().id()
                );
                self.fail(Some(n.span()), &key("sender"), message);
                *ok = false;
                0
            }
            (Some(_), Some(n)) => {
                let message = "give the malformed sender once: `car = N` or \
                               `sender = \"rsu\"`, not both"
                    .to_string();
                self.fail(Some(n.span()), &key("sender"), message);
                *ok = false;
                0
            }
            (None, None) => {
                let message = "missing key `car` (or `sender = \"rsu\"`): kind \
                               \"malformed\" needs a sender"
                    .to_string();
                self.fail(Some(t.span.clone()), &key("car"), message);
                *ok = false;
                0
            }
        }
    }
}

/// One `[[scheduled]]` table being checked.
struct ScheduledTable<'a> {
    raw: &'a RawScheduled,
    /// The whole table, where a missing key is reported.
    span: Range<usize>,
    kind: FaultKind,
    key: &'a dyn Fn(&str) -> String,
}

#[cfg(test)]
mod tests {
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
        let back = FaultPlan::from_toml_str(&text, "written.toml")
            .unwrap_or_else(|e| panic!("{e}\n{text}"));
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
        ("lossy.toml", include_str!("../../fleets/faults/lossy.toml")),
        (
            "bursty.toml",
            include_str!("../../fleets/faults/bursty.toml"),
        ),
        ("range.toml", include_str!("../../fleets/faults/range.toml")),
        (
            "outages.toml",
            include_str!("../../fleets/faults/outages.toml"),
        ),
        ("urban.toml", include_str!("../../fleets/faults/urban.toml")),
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
}
