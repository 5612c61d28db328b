//! Figures from a recording alone: the time-distance diagram of the paper's Fig. 9
//! and 10 (distance to the stop line over time, one line per car, one panel per lane,
//! the signal drawn along the stop line), and on a corridor its time-space diagram
//! (position along the arterial upwards, every signal at its stop line).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use shared::msg::Sensed;

use plotters::style::RGBColor;

use crate::figures::diagram::{self, Diagram, Lines, SignalBand, SignalStrip, Trajectory};
use crate::recording::reader::{ReadError, run_fleet, run_metadata};

/// One point per this many sim seconds is plenty for a figure (and keeps SVGs small).
const SAMPLE_S: f64 = 0.1;

/// With more cars than this, lines are thin, in the policy's colour, unlabelled.
const LABELLED_UP_TO: usize = 60;

/// Draw the diagram of `recording` to `<stem>.png` and `<stem>.svg`.
pub fn time_distance(recording: &Path, stem: &Path, title: &str) -> Result<(PathBuf, PathBuf)> {
    let meta = run_metadata(recording)?;
    let fleet = run_fleet(recording)?;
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
        if v.finished == 1 || !v.k.is_multiple_of(every) {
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
    let signals: Vec<SignalStrip> = fleet
        .intersections
        .iter()
        .map(|i| SignalStrip {
            at_m: y_of(i.stop_line_m),
            bands: i
                .signal
                .events_after(0.0)
                .take_while(|(_, start, _)| *start < end_s)
                .map(|(state, start, end)| SignalBand {
                    start_s: start.max(0.0),
                    end_s: end.min(end_s),
                    state,
                })
                .collect(),
        })
        .collect();
    let lines = if trajectories.len() <= LABELLED_UP_TO {
        Lines::Labelled
    } else {
        Lines::Dense(policy_colour(meta.get("policy").map(String::as_str)))
    };
    diagram::time_distance(
        &Diagram {
            title,
            lanes: &fleet.road.lanes,
            trajectories: &trajectories,
            signals: &signals,
            y_desc: if corridor {
                "position along the arterial (m)"
            } else {
                "distance to stop line (m)"
            },
            lines,
        },
        stem,
    )
}

/// Dense lines' colour: one per policy, apart from the signal's red, green, yellow.
fn policy_colour(policy: Option<&str>) -> RGBColor {
    match policy {
        Some("ego") => RGBColor(31, 119, 180),
        Some("coop") => RGBColor(148, 103, 189),
        _ => RGBColor(40, 40, 40),
    }
}
