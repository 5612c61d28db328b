//! The intersections of a scenario: one signalized stop line each, with its fixed-time
//! plan and its RSU, along the road's one axis.
//!
//! Two ways to write them, one meaning:
//! - **one intersection** (the paper's form): `road.stop_line_m` and `[signal]`. It is
//!   intersection [`crate::msg::INTERSECTION_ID`], its RSU at the stop line with no
//!   range of its own;
//! - **an arterial**: `[[intersection]]` tables (`id`, `stop_line_m`, `[intersection.
//!   signal]`, optional `rsu_x_m` and `rsu_range_m`), in the order cars reach them.
//!
//! A fleet of one intersection that the first form can say is written back in it, so
//! that the files and recordings of one intersection read as they always did.

use serde::{Deserialize, Serialize};
use toml::Spanned;

use super::{RawFleet, RawSignal};
use crate::input::{Bound, Checker};
use crate::signal::SignalPlan;

/// The largest J2735 `IntersectionID` (an `INTEGER (0..65535)`).
pub const MAX_INTERSECTION_ID: u32 = 65_535;

/// One signalized intersection of the road.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Intersection {
    /// J2735 `IntersectionReferenceID.id`: in every SPaT and MAP of its RSU (and in
    /// its plan entries once the arterial runs one RSU per intersection).
    pub id: u32,
    /// Position of the stop line on the road axis, m.
    pub stop_line_m: f64,
    pub signal: SignalPlan,
    /// Position of the RSU's antenna on the road axis, m (default: at the stop line).
    pub rsu_x_m: f64,
    /// How far the RSU's radio reaches, m, both ways (V2I): a car further away neither
    /// hears it nor is heard by it. `None`: no limit beyond the fault plan's range
    /// model (the paper's RSU hears every car from t = 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rsu_range_m: Option<f64>,
}

impl Intersection {
    /// Whether this intersection can be written as `road.stop_line_m` and `[signal]`.
    pub(super) fn is_single_form(&self) -> bool {
        self.id == crate::msg::INTERSECTION_ID
            && self.rsu_x_m == self.stop_line_m
            && self.rsu_range_m.is_none()
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawIntersection {
    id: Spanned<i64>,
    stop_line_m: Spanned<f64>,
    signal: RawSignal,
    #[serde(default)]
    rsu_x_m: Option<Spanned<f64>>,
    #[serde(default)]
    rsu_range_m: Option<Spanned<f64>>,
}

/// An intersection as `[[intersection]]` writes it.
#[derive(Serialize)]
pub(super) struct IntersectionFile {
    id: u32,
    stop_line_m: f64,
    rsu_x_m: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    rsu_range_m: Option<f64>,
    signal: SignalPlan,
}

impl From<Intersection> for IntersectionFile {
    fn from(i: Intersection) -> Self {
        IntersectionFile {
            id: i.id,
            stop_line_m: i.stop_line_m,
            rsu_x_m: i.rsu_x_m,
            rsu_range_m: i.rsu_range_m,
            signal: i.signal,
        }
    }
}

impl Checker<'_> {
    /// The intersections of either form, checked; at least one unless the file is
    /// invalid (then an error says why).
    pub(super) fn intersections(&mut self, raw: &RawFleet) -> Vec<Intersection> {
        let tables = raw.intersection.as_ref();
        match (tables, &raw.road.stop_line_m, &raw.signal) {
            (Some(tables), stop_line, signal) => {
                if let Some(s) = stop_line {
                    let message = "an arterial's stop lines are its intersections': remove \
                                   road.stop_line_m, or the [[intersection]] tables";
                    self.fail(Some(s.span()), "road.stop_line_m", message.to_string());
                }
                if let Some(s) = signal {
                    let message = "an arterial's signals are its intersections': move this \
                                   plan into an [intersection.signal] table";
                    self.fail(Some(s.phases.span()), "signal", message.to_string());
                }
                self.intersection_tables(tables)
            }
            (None, Some(stop_line), Some(signal)) => {
                let stop_line_m = self.number("road.stop_line_m", stop_line, Bound::Any);
                vec![Intersection {
                    id: crate::msg::INTERSECTION_ID,
                    stop_line_m,
                    signal: self.signal("signal", signal),
                    rsu_x_m: stop_line_m,
                    rsu_range_m: None,
                }]
            }
            (None, None, _) => {
                let message = "missing: give the stop line's position here (one \
                               intersection), or describe the intersections as \
                               [[intersection]] tables";
                self.fail(None, "road.stop_line_m", message.to_string());
                Vec::new()
            }
            (None, Some(_), None) => {
                let message = "missing field `signal`: one intersection needs its [signal] \
                               plan (or describe the intersections as [[intersection]] tables)";
                self.fail(None, "signal", message.to_string());
                Vec::new()
            }
        }
    }

    fn intersection_tables(
        &mut self,
        tables: &Spanned<Vec<Spanned<RawIntersection>>>,
    ) -> Vec<Intersection> {
        if tables.get_ref().is_empty() {
            let message = "no intersections: give at least one [[intersection]] table";
            self.fail(Some(tables.span()), "intersection", message.to_string());
        } else if tables.get_ref().len() > crate::msg::MAX_RSUS {
            let message = format!(
                "{} intersections: a run has at most {} (one RSU process each)",
                tables.get_ref().len(),
                crate::msg::MAX_RSUS
            );
            self.fail(Some(tables.span()), "intersection", message);
        }
        let mut out: Vec<Intersection> = Vec::with_capacity(tables.get_ref().len());
        for (i, spanned) in tables.get_ref().iter().enumerate() {
            let raw = spanned.get_ref();
            let key = |k: &str| format!("intersection[{i}].{k}");
            let id = *raw.id.get_ref();
            let id_ok = (0..=i64::from(MAX_INTERSECTION_ID)).contains(&id);
            if !id_ok {
                let message = format!(
                    "must be a J2735 intersection id, 0 to {MAX_INTERSECTION_ID}, got {id}"
                );
                self.fail(Some(raw.id.span()), &key("id"), message);
            } else if let Some(first) = out.iter().position(|o| i64::from(o.id) == id) {
                let message =
                    format!("intersection id {id} is used twice (also by intersection[{first}])");
                self.fail(Some(raw.id.span()), &key("id"), message);
            }
            let stop_line_ok = self.check(&key("stop_line_m"), &raw.stop_line_m, Bound::Any);
            let stop_line_m = *raw.stop_line_m.get_ref();
            if let Some(prev) = out.last()
                && stop_line_ok
                && stop_line_m <= prev.stop_line_m
            {
                let message = format!(
                    "{stop_line_m} m is not past the stop line of intersection[{}] ({} m): \
                     list the intersections in the order cars reach them",
                    i - 1,
                    prev.stop_line_m
                );
                self.fail(Some(raw.stop_line_m.span()), &key("stop_line_m"), message);
            }
            let signal = self.signal(&key("signal"), &raw.signal);
            let rsu_x_m = match &raw.rsu_x_m {
                Some(x) => self.number(&key("rsu_x_m"), x, Bound::Any),
                None => stop_line_m,
            };
            let rsu_range_m =
                self.opt_number(&key("rsu_range_m"), &raw.rsu_range_m, Bound::Positive);
            out.push(Intersection {
                id: id.clamp(0, i64::from(MAX_INTERSECTION_ID)) as u32,
                stop_line_m,
                signal,
                rsu_x_m,
                rsu_range_m,
            });
        }
        out
    }
}
