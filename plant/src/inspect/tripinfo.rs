//! A recording's trips as SUMO's tripinfo output (`--tripinfo-output`), so that the
//! tools SUMO users already have (sumolib's parsers, `tripStatistics.py`,
//! spreadsheets fed by `xml2csv.py`) read our runs as they read SUMO's.
//!
//! One `<tripinfo>` per finished trip, in the order the trips ended (as SUMO writes
//! them, on arrival), with SUMO's attribute names and units: `depart` and
//! `arrival` in s of sim time, `duration` (`arrival - depart`), `departDelay` (how long
//! a car's entry waited for room), `routeLength` (m, entry to the end of the trip),
//! `waitingTime` and `waitingCount` (standing below 0.1 m/s, and the times it came
//! to stand), `timeLoss` (time lost below the ideal speed), `vType` (our kind:
//! `cav`, `cv`, `hv`) and `speedFactor`. Lanes are named as in the fleet file.
//! `arrivalLane`, `departSpeed`, `arrivalSpeed` and positions are not written (the
//! metrics do not keep them); `stopTime` and `rerouteNo` are 0 (no scheduled stops,
//! no routing). Unfinished trips are left out, as SUMO leaves out vehicles that have
//! not arrived.
//!
//! Written by hand: a flat file of one element type, with numbers and the lane names
//! (escaped) as its only values.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use shared::fleet::{Fleet, VehicleKind};

use crate::inspect::metrics::Metrics;

/// The file's start. (A comment may not hold two hyphens in a row: no option names.)
const HEADER: &str = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
    <!-- written by the v2x-emulator (plant inspect export, tripinfo) in SUMO's tripinfo \
    format: https://sumo.dlr.de/docs/Simulation/Output/TripInfo.html -->\n\
    <tripinfos>\n";

/// `<tripinfos>` of the recording's metrics and fleet.
pub fn tripinfo_xml(m: &Metrics, fleet: &Fleet) -> String {
    let mut done: Vec<usize> = (0..m.vehicles.len())
        .filter(|&i| m.vehicles[i].trip.exit_s.is_some())
        .collect();
    done.sort_by(|&a, &b| {
        let end = |i: usize| m.vehicles[i].trip.exit_s.unwrap_or(f64::INFINITY);
        end(a).total_cmp(&end(b)).then(a.cmp(&b))
    });
    let mut xml = String::from(HEADER);
    for i in done {
        let v = &m.vehicles[i];
        let t = &v.trip;
        let arrival = t.exit_s.unwrap_or_default();
        let release_s = fleet.cars.get(i).map_or(t.entered_s, |c| c.enter_s);
        let speed_factor = match v.kind {
            VehicleKind::Cav => 1.0,
            _ => fleet.human.speed_factor,
        };
        let _ = writeln!(
            xml,
            "    <tripinfo id=\"{}\" depart=\"{:.2}\" departLane=\"{}\" departDelay=\"{:.2}\" \
             arrival=\"{arrival:.2}\" duration=\"{:.2}\" routeLength=\"{:.2}\" \
             waitingTime=\"{:.2}\" waitingCount=\"{}\" stopTime=\"0.00\" timeLoss=\"{:.2}\" \
             rerouteNo=\"0\" devices=\"tripinfo_{}\" vType=\"{}\" speedFactor=\"{:.2}\" \
             vaporized=\"\"/>",
            v.id,
            t.entered_s,
            escaped(&v.lane),
            (t.entered_s - release_s).max(0.0),
            arrival - t.entered_s,
            t.trip_m,
            v.waiting_time_s,
            v.stops,
            v.time_loss_s,
            v.id,
            v.kind.name(),
            speed_factor,
        );
    }
    xml.push_str("</tripinfos>\n");
    xml
}

/// Write [`tripinfo_xml`] of the recording at `recording` to `out`.
pub fn write_tripinfo(recording: &Path, out: &Path) -> Result<()> {
    let m = crate::inspect::metrics::from_file(recording)?;
    if let Some(w) = &m.recording_warning {
        eprintln!("{w}");
    }
    let fleet = crate::recording::reader::run_fleet(recording)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(out, tripinfo_xml(&m, &fleet))
        .with_context(|| format!("writing {}", out.display()))
}

/// `text` as an XML attribute value.
pub(crate) fn escaped(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&apos;"),
            c => s.push(c),
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_header_is_well_formed() {
        let (start, rest) = HEADER.split_once("<!--").unwrap();
        let (comment, end) = rest.split_once("-->").unwrap();
        assert!(start.starts_with("<?xml") && end.trim() == "<tripinfos>");
        assert!(!comment.contains("--"), "{comment}");
    }

    #[test]
    fn attribute_values_are_escaped() {
        assert_eq!(escaped("a\"<&>'b"), "a&quot;&lt;&amp;&gt;&apos;b");
        assert_eq!(escaped("lane b"), "lane b");
    }
}
