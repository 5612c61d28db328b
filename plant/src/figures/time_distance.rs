//! Figures from a recording alone: the time-distance diagram of the paper's Fig. 9
//! and 10 (distance to the stop line over time, one line per car, one panel per lane,
//! the signal drawn along the stop line).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use shared::msg::Sensed;

use crate::figures::diagram::{self, Diagram, SignalBand, Trajectory};
use crate::recording::reader::{ReadError, run_fleet, run_metadata};

/// One point per this many sim seconds is plenty for a figure (and keeps SVGs small).
const SAMPLE_S: f64 = 0.1;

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
        t.points.push((time_s, fleet.stop_line_m() - x));
        end_s = end_s.max(time_s);
        Ok(true)
    })?;
    if let Some(w) = ending.warning(recording) {
        eprintln!("{w}");
    }
    let signal: Vec<SignalBand> = fleet
        .signal()
        .events_from(0.0, 64)
        .into_iter()
        .take_while(|(_, start, _)| *start < end_s)
        .map(|(state, start, end)| SignalBand {
            start_s: start.max(0.0),
            end_s: end.min(end_s),
            state,
        })
        .collect();
    diagram::time_distance(
        &Diagram {
            title,
            lanes: &fleet.road.lanes,
            trajectories: &trajectories,
            signal: &signal,
        },
        stem,
    )
}
