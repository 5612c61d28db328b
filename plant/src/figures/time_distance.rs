//! Figures from a recording alone: the time-distance diagram of the paper's Fig. 9
//! and 10 (distance to the stop line over time, one line per car, one panel per lane,
//! the signal drawn along the stop line), and on a corridor its time-space diagram
//! (position along the arterial upwards, every signal at its stop line).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use shared::msg::Sensed;

use plotters::style::RGBColor;

use crate::BadArgument;
use crate::figures::diagram::{self, Diagram, Lines, SignalBand, SignalStrip, Trajectory};
use crate::recording::reader::{ReadError, run_fleet, run_metadata};

/// One point per this many sim seconds is plenty for a figure (and keeps SVGs small).
const SAMPLE_S: f64 = 0.1;

/// With more cars than this, lines are thin, in the policy's colour, ids thinned.
const LABELLED_UP_TO: usize = 60;

/// What of a recording the diagram shows, and how (`plant inspect plot`'s options).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlotOptions {
    /// The time window, s (None: from the first sample, to the last).
    pub from_s: Option<f64>,
    pub to_s: Option<f64>,
    /// The lanes to draw, by name, in this order (None: all).
    pub lanes: Option<Vec<String>>,
    /// Lines only, no ids.
    pub no_labels: bool,
    /// Image size, px (None: grows with the lanes).
    pub size: Option<(u32, u32)>,
}

impl PlotOptions {
    /// The panels to draw, as indices into the fleet's lanes; a name the fleet does not
    /// have, or a window that ends before it starts, is the user's error.
    fn lanes_of(&self, fleet_lanes: &[String]) -> Result<Vec<usize>, BadArgument> {
        if let (Some(a), Some(b)) = (self.from_s, self.to_s)
            && a >= b
        {
            return Err(BadArgument(format!("--from {a} is not before --to {b}")));
        }
        let Some(names) = &self.lanes else {
            return Ok((0..fleet_lanes.len()).collect());
        };
        names
            .iter()
            .map(|n| {
                fleet_lanes.iter().position(|l| l == n).ok_or_else(|| {
                    BadArgument(format!(
                        "--lanes: the recording has no lane {n:?} (its lanes: {})",
                        fleet_lanes.join(", ")
                    ))
                })
            })
            .collect()
    }
}

/// Draw the diagram of `recording` to `<stem>.png` and `<stem>.svg`.
pub fn time_distance(
    recording: &Path,
    stem: &Path,
    title: &str,
    options: &PlotOptions,
) -> Result<(PathBuf, PathBuf)> {
    let meta = run_metadata(recording)?;
    let fleet = run_fleet(recording)?;
    let shown = options.lanes_of(&fleet.road.lanes)?;
    let in_window =
        |t: f64| options.from_s.is_none_or(|a| t >= a) && options.to_s.is_none_or(|b| t <= b);
    let step_s: f64 = meta
        .get("step_s")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| ReadError::Content {
            path: recording.to_path_buf(),
            why: "the recording has no step_s metadata".into(),
        })?;
    let every = (SAMPLE_S / step_s).round().max(1.0) as u64;
    // A corridor (several signals, or cars entering during the run) is drawn as a
    // time-space diagram: position along the arterial from the first stop line,
    // upwards. The paper's scenario keeps its Fig. 9 axis, distance to the line.
    let first = fleet.stop_line_m();
    let corridor = fleet.intersections.len() > 1 || fleet.cars.iter().any(|c| c.enter_s > 0.0);
    let y_of = |x: f64| if corridor { x - first } else { first - x };

    let mut trajectories: Vec<Trajectory> = fleet
        .cars
        .iter()
        .map(|c| Trajectory {
            id: c.id,
            lane: c.lane,
            points: Vec::new(),
        })
        .collect();
    let mut end_s: f64 = 0.0;
    let ending = crate::recording::reader::for_each(recording, |item| {
        let crate::recording::reader::Item::Message(msg) = item else {
            return Ok(true);
        };
        let topic = msg.channel.topic.as_str();
        if !topic.ends_with("/sensed") {
            return Ok(true);
        }
        let v: Sensed = serde_json::from_slice(&msg.data)
            .with_context(|| format!("decoding a message on {topic}"))?;
        if v.finished == 1 || !v.k.is_multiple_of(every) || !in_window(v.t_s) {
            return Ok(true);
        }
        let Some(t) = trajectories.iter_mut().find(|t| t.id == v.id) else {
            return Ok(true);
        };
        let (time_s, x) = (v.t_s, v.x_front_m);
        // A car that changed lanes is drawn in the lane it crossed in.
        t.lane = usize::from(v.lane);
        t.points.push((time_s, y_of(x)));
        end_s = end_s.max(time_s);
        Ok(true)
    })?;
    if let Some(w) = ending.warning(recording) {
        eprintln!("{w}");
    }
    // The lanes shown, renumbered as their panels.
    let trajectories: Vec<Trajectory> = trajectories
        .into_iter()
        .filter(|t| !t.points.is_empty())
        .filter_map(|t| {
            let panel = shown.iter().position(|&l| l == t.lane)?;
            Some(Trajectory { lane: panel, ..t })
        })
        .collect();
    let lanes: Vec<String> = shown.iter().map(|&l| fleet.road.lanes[l].clone()).collect();
    let start_s = options.from_s.unwrap_or(0.0);
    let end_s = options.to_s.unwrap_or(end_s);
    let signals = signal_strips(&fleet, (start_s, end_s), y_of);
    let lines = if trajectories.len() <= LABELLED_UP_TO {
        Lines::Labelled
    } else {
        Lines::Dense(policy_colour(meta.get("policy").map(String::as_str)))
    };
    let drawn = diagram::time_distance(
        &Diagram {
            title,
            lanes: &lanes,
            trajectories: &trajectories,
            signals: &signals,
            y_desc: if corridor {
                "position along the arterial (m)"
            } else {
                "distance to stop line (m)"
            },
            lines,
            labels: !options.no_labels,
            window: (options.from_s, options.to_s),
            size: options.size,
        },
        stem,
    )?;
    Ok((drawn.png, drawn.svg))
}

/// Every signal's states over `[start_s, end_s)`, each at its stop line on the y axis.
fn signal_strips(
    fleet: &shared::fleet::Fleet,
    (start_s, end_s): (f64, f64),
    y_of: impl Fn(f64) -> f64,
) -> Vec<SignalStrip> {
    fleet
        .intersections
        .iter()
        .map(|i| SignalStrip {
            at_m: y_of(i.stop_line_m),
            bands: i
                .signal
                .events_after(0.0)
                .take_while(|(_, start, _)| *start < end_s)
                .filter(|(_, _, end)| *end > start_s)
                .map(|(state, start, end)| SignalBand {
                    start_s: start.max(start_s),
                    end_s: end.min(end_s),
                    state,
                })
                .collect(),
        })
        .collect()
}

/// Dense lines' colour: one per policy, apart from the signal's red, green, yellow.
fn policy_colour(policy: Option<&str>) -> RGBColor {
    match policy {
        Some("ego") => RGBColor(31, 119, 180),
        Some("coop") => RGBColor(148, 103, 189),
        _ => RGBColor(40, 40, 40),
    }
}
