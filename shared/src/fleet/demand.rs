//! Demand: `[[flow]]` tables that release cars over time, and the release schedule of
//! a whole scenario (its `[[car]]` list at t = 0 and every flow's cars) for one seed.
//!
//! A flow releases cars into each of its lanes at `road.entry_distance_m` before the
//! first stop line, `vehicles_per_hour` per lane from `from_s` to `to_s`, as a
//! Poisson process (exponential gaps, SUMO's `period="exp(...)"`) or evenly spaced
//! (SUMO's `vehsPerHour`: the first at `from_s`). A release closer than
//! `min_headway_s` behind the lane's last one waits for it: it is delayed, and says so
//! ([`Release::wanted_s`]). Entry speeds are uniform in `[speed_min_mps,
//! speed_max_mps]`.
//!
//! Every draw comes from [`crate::rng::SplitMix64`] seeded by (run seed, flow, lane),
//! so the schedule is a pure function of the scenario and the seed, and a flow's
//! lanes do not depend on each other or on the order of the file's other flows.

use serde::{Deserialize, Serialize};
use toml::Spanned;

use super::kinds::{KindShares, RawShares, VehicleKind};
use super::{RawParams, Road, VehicleParams};
use crate::input::{Bound, Checker};
use crate::rng::{SplitMix64, counter_hash, unit_f64};

/// Salt of the kind draws' stream (`flow_releases`).
const KIND_STREAM: u64 = 0x6b69_6e64; // "kind"

/// The most vehicles one scenario may release: every process, port and buffer of a
/// run is sized from it, and past this the machine is out of processes long before.
pub const MAX_RELEASES: usize = 100_000;

/// How a flow spaces its cars in time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Arrivals {
    /// Exponentially distributed gaps (a Poisson process).
    Poisson,
    /// Evenly spaced, the first at the flow's start.
    Uniform,
}

/// One flow of demand (validated).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Flow {
    /// Indices into [`Road::lanes`]: cars enter each of these lanes.
    pub lanes: Vec<usize>,
    /// Vehicles per hour, per lane.
    pub vehicles_per_hour: f64,
    pub from_s: f64,
    pub to_s: f64,
    pub arrivals: Arrivals,
    pub speed_min_mps: f64,
    pub speed_max_mps: f64,
    /// No two releases into one lane closer than this, s.
    pub min_headway_s: f64,
    /// The fleet's defaults with the flow's overrides applied.
    pub params: VehicleParams,
    /// Its shares of each kind of vehicle (default: every car a `cav`).
    pub kinds: KindShares,
}

impl Flow {
    /// The default `min_headway_s`: SUMO's default `tau` (1 s) plus a car length at
    /// urban speeds, rounded up.
    pub const DEFAULT_MIN_HEADWAY_S: f64 = 1.5;

    /// Cars this flow releases per lane at most (its rate over its window, rounded up).
    fn expected_per_lane(&self) -> f64 {
        (self.vehicles_per_hour * (self.to_s - self.from_s) / 3600.0).ceil()
    }
}

/// The ids flows may give: up to the RSUs' (`crate::msg::FIRST_RSU_ID`), exclusive.
pub(super) fn ids_fit(first_id: u64, releases: f64) -> bool {
    first_id as f64 + releases < crate::msg::FIRST_RSU_ID as f64
}

/// One car entering the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Release {
    pub id: u32,
    /// When it enters, s (0 for a `[[car]]`).
    pub t_s: f64,
    /// When its flow wanted it to enter (later than `t_s` never; earlier when the
    /// lane's minimum headway held it back).
    pub wanted_s: f64,
    pub lane: usize,
    pub speed_mps: f64,
    /// Front bumper to the first stop line, m.
    pub distance_m: f64,
    pub params: VehicleParams,
    /// Index of its `[[flow]]`, `None` for a `[[car]]`.
    pub flow: Option<usize>,
    pub kind: VehicleKind,
}

impl Release {
    /// How long the lane's minimum headway held it back, s.
    pub fn delay_s(&self) -> f64 {
        self.t_s - self.wanted_s
    }
}

/// The cars of `flows` for `seed`, in order of entry time (ties by lane, then flow),
/// with ids from `first_id` on in that order.
pub fn flow_releases(flows: &[Flow], road: &Road, seed: u64, first_id: u32) -> Vec<Release> {
    let entry_m = road.entry_distance_m.unwrap_or(0.0);
    let mut out = Vec::new();
    for (f, flow) in flows.iter().enumerate() {
        for &lane in &flow.lanes {
            let mut rng = SplitMix64(counter_hash(&[seed, f as u64, lane as u64]));
            let mean_gap_s = 3600.0 / flow.vehicles_per_hour;
            let mut wanted = flow.from_s;
            if flow.arrivals == Arrivals::Poisson {
                wanted += exponential(&mut rng, mean_gap_s);
            }
            let mut last: Option<f64> = None;
            let mut n: u64 = 0;
            while wanted < flow.to_s {
                let t = last.map_or(wanted, |l| wanted.max(l + flow.min_headway_s));
                // Its own counter-based draw: the kinds never move an arrival.
                let u = unit_f64(counter_hash(&[seed, f as u64, lane as u64, n, KIND_STREAM]));
                n += 1;
                out.push(Release {
                    id: 0,
                    t_s: t,
                    wanted_s: wanted,
                    lane,
                    speed_mps: rng.range(flow.speed_min_mps, flow.speed_max_mps),
                    distance_m: entry_m,
                    params: flow.params.clone(),
                    flow: Some(f),
                    kind: flow.kinds.pick(u),
                });
                last = Some(t);
                wanted += match flow.arrivals {
                    Arrivals::Poisson => exponential(&mut rng, mean_gap_s),
                    Arrivals::Uniform => mean_gap_s,
                };
            }
        }
    }
    out.sort_by(|a, b| {
        a.t_s
            .total_cmp(&b.t_s)
            .then(a.lane.cmp(&b.lane))
            .then(a.flow.cmp(&b.flow))
    });
    for (i, r) in out.iter_mut().enumerate() {
        // Validation keeps first_id + the bound on releases below FIRST_RSU_ID.
        r.id = first_id.saturating_add(i as u32);
    }
    out
}

/// An exponential draw of mean `mean` (inverse transform; `1 - u` is in (0, 1]).
fn exponential(rng: &mut SplitMix64, mean: f64) -> f64 {
    -mean * (1.0 - rng.next_f64()).ln()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFlow {
    #[serde(default)]
    lanes: Option<Spanned<Vec<Spanned<String>>>>,
    vehicles_per_hour: Spanned<f64>,
    #[serde(default)]
    from_s: Option<Spanned<f64>>,
    to_s: Spanned<f64>,
    #[serde(default)]
    arrivals: Option<Arrivals>,
    speed_min_mps: Spanned<f64>,
    speed_max_mps: Spanned<f64>,
    #[serde(default)]
    min_headway_s: Option<Spanned<f64>>,
    #[serde(default)]
    kinds: Option<RawShares>,
    #[serde(default)]
    overrides: Option<RawParams>,
}

/// A flow as `[[flow]]` writes it.
#[derive(Serialize)]
pub(super) struct FlowFile {
    lanes: Vec<String>,
    vehicles_per_hour: f64,
    from_s: f64,
    to_s: f64,
    arrivals: Arrivals,
    speed_min_mps: f64,
    speed_max_mps: f64,
    min_headway_s: f64,
    #[serde(skip_serializing_if = "KindShares::all_cav")]
    kinds: KindShares,
    #[serde(skip_serializing_if = "Option::is_none")]
    overrides: Option<RawParams>,
}

impl FlowFile {
    pub(super) fn new(flow: &Flow, road: &Road, defaults: &VehicleParams) -> Self {
        let overrides = RawParams::diff(defaults, &flow.params);
        FlowFile {
            lanes: flow
                .lanes
                .iter()
                .map(|&l| road.lanes.get(l).cloned().unwrap_or_default())
                .collect(),
            vehicles_per_hour: flow.vehicles_per_hour,
            from_s: flow.from_s,
            to_s: flow.to_s,
            arrivals: flow.arrivals,
            speed_min_mps: flow.speed_min_mps,
            speed_max_mps: flow.speed_max_mps,
            min_headway_s: flow.min_headway_s,
            kinds: flow.kinds,
            overrides: (overrides != RawParams::default()).then_some(overrides),
        }
    }
}

impl Checker<'_> {
    /// The flows, checked. `entry` is `road.entry_distance_m` as written.
    pub(super) fn flows(
        &mut self,
        raw: &[Spanned<RawFlow>],
        road: &Road,
        entry: Option<&Spanned<f64>>,
        defaults: &VehicleParams,
        explicit_cars: usize,
        first_id: u64,
    ) -> Vec<Flow> {
        let mut flows = Vec::with_capacity(raw.len());
        let mut total = explicit_cars as f64;
        for (i, spanned) in raw.iter().enumerate() {
            let rf = spanned.get_ref();
            let key = |k: &str| format!("flow[{i}].{k}");
            if i == 0 && entry.is_none() {
                let message = "cars of a flow enter at road.entry_distance_m before the \
                               first stop line: set it in [road]";
                self.fail(
                    Some(rf.vehicles_per_hour.span()),
                    &key("vehicles_per_hour"),
                    message.to_string(),
                );
            }
            let lanes = self.flow_lanes(rf, road, &key("lanes"));
            let from_s = match &rf.from_s {
                Some(v) => self.number(&key("from_s"), v, Bound::NonNegative),
                None => 0.0,
            };
            let to_s = *rf.to_s.get_ref();
            if self.check(&key("to_s"), &rf.to_s, Bound::Positive) && to_s <= from_s {
                let message = format!("{to_s} s must be after from_s ({from_s} s)");
                self.fail(Some(rf.to_s.span()), &key("to_s"), message);
            }
            let min_headway_s = match &rf.min_headway_s {
                Some(v) => self.number(&key("min_headway_s"), v, Bound::Positive),
                None => Flow::DEFAULT_MIN_HEADWAY_S,
            };
            let vph = *rf.vehicles_per_hour.get_ref();
            if self.check(
                &key("vehicles_per_hour"),
                &rf.vehicles_per_hour,
                Bound::Positive,
            ) && min_headway_s > 0.0
                && vph > 3600.0 / min_headway_s
            {
                let message = format!(
                    "{vph} vehicles per hour per lane leave {:.2} s between cars, less than \
                     min_headway_s ({min_headway_s} s): at most {:.0} fit",
                    3600.0 / vph,
                    3600.0 / min_headway_s
                );
                self.fail(
                    Some(rf.vehicles_per_hour.span()),
                    &key("vehicles_per_hour"),
                    message,
                );
            }
            self.flow_speeds(rf, road, &key);
            let params = match &rf.overrides {
                Some(o) => {
                    self.params(&key("overrides"), o);
                    o.apply_to(defaults)
                }
                None => defaults.clone(),
            };
            let flow = Flow {
                lanes,
                vehicles_per_hour: vph,
                from_s,
                to_s,
                arrivals: rf.arrivals.unwrap_or(Arrivals::Poisson),
                speed_min_mps: *rf.speed_min_mps.get_ref(),
                speed_max_mps: *rf.speed_max_mps.get_ref(),
                min_headway_s,
                params,
                kinds: self.kind_shares(rf.kinds.as_ref(), &key("kinds")),
            };
            // A Poisson flow can release more than its mean: bound it at four times.
            // (Valid inputs can still overflow to infinity, `to_s = 1e308`: that is
            // over the bound too, and so is a NaN; the test is never skipped.)
            let inputs_ok = vph.is_finite() && vph > 0.0 && to_s.is_finite() && to_s > from_s;
            let per_lane = flow.expected_per_lane();
            total += 4.0 * per_lane.max(0.0) * flow.lanes.len() as f64;
            if inputs_ok && (total.is_nan() || total > MAX_RELEASES as f64) {
                let message = format!(
                    "the scenario would release up to {total:.0} vehicles, more than the \
                     {MAX_RELEASES} a run can hold: shorten the window or lower the rate"
                );
                self.fail(Some(rf.to_s.span()), &key("to_s"), message);
            } else if inputs_ok && !ids_fit(first_id, total - explicit_cars as f64) {
                let message = format!(
                    "flow cars are numbered after the largest [[car]] id ({}), and up to \
                     {total:.0} of them would reach the ids reserved for the RSUs ({} \
                     and up): give the cars smaller ids",
                    first_id - 1,
                    crate::msg::FIRST_RSU_ID
                );
                self.fail(Some(rf.to_s.span()), &key("to_s"), message);
            }
            flows.push(flow);
        }
        flows
    }

    fn flow_lanes(&mut self, rf: &RawFlow, road: &Road, key: &str) -> Vec<usize> {
        let Some(lanes) = &rf.lanes else {
            return (0..road.lanes.len()).collect();
        };
        if lanes.get_ref().is_empty() {
            let message = "no lanes: name the lanes cars enter, or leave lanes out for all";
            self.fail(Some(lanes.span()), key, message.to_string());
        }
        let mut out = Vec::new();
        for (j, name) in lanes.get_ref().iter().enumerate() {
            let key = format!("{key}[{j}]");
            match road.lanes.iter().position(|l| l == name.get_ref()) {
                None => {
                    let known: Vec<String> =
                        road.lanes.iter().map(|l| format!("\"{l}\"")).collect();
                    let message = format!(
                        "lane \"{}\" is not in road.lanes ({})",
                        name.get_ref(),
                        known.join(", ")
                    );
                    self.fail(Some(name.span()), &key, message);
                }
                Some(l) if out.contains(&l) => {
                    let message = format!("lane \"{}\" is listed twice", name.get_ref());
                    self.fail(Some(name.span()), &key, message);
                }
                Some(l) => out.push(l),
            }
        }
        out
    }

    fn flow_speeds(&mut self, rf: &RawFlow, road: &Road, key: &dyn Fn(&str) -> String) {
        let limit = road.speed_limit_mps;
        let (lo, hi) = (*rf.speed_min_mps.get_ref(), *rf.speed_max_mps.get_ref());
        let lo_ok = self.check(&key("speed_min_mps"), &rf.speed_min_mps, Bound::Positive);
        let hi_ok = self.check(&key("speed_max_mps"), &rf.speed_max_mps, Bound::Positive);
        if hi_ok && limit.is_finite() && limit > 0.0 && hi > limit {
            let message = format!("{hi} m/s is above road.speed_limit_mps ({limit} m/s)");
            self.fail(
                Some(rf.speed_max_mps.span()),
                &key("speed_max_mps"),
                message,
            );
        } else if lo_ok && hi_ok && lo > hi {
            let message = format!("{lo} m/s is above speed_max_mps ({hi} m/s)");
            self.fail(
                Some(rf.speed_min_mps.span()),
                &key("speed_min_mps"),
                message,
            );
        }
    }
}

#[cfg(test)]
mod tests;
