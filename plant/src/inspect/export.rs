//! Export of a recording for tools outside the workspace (`plant inspect export FILE
//! --csv DIR`): one trajectory CSV per car and our per-trip emission totals as JSON,
//! the inputs of `tests/sumo/cross_check.py` (SUMO's `emissionsDrivingCycle` on the
//! same trajectories) and of any spreadsheet.
//!
//! The CSV rows are the car's `/vehicle/<id>/sensed` messages up to the end of its trip,
//! exactly the samples `metrics` integrates, with every digit of speed and acceleration
//! (Rust's shortest round-trip formatting), so an outside tool sees what we saw.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use serde_json::json;
use shared::emissions::EmissionClass;
use shared::fleet::Fleet;
use shared::msg::{Command, Mode, Sensed};

use crate::inspect::metrics;

/// Header of every `car_<id>.csv`.
pub const CSV_HEADER: &str = "time_s,lane,distance_to_stop_line_m,speed_mps,accel_mps2,mode";

/// Name of the totals file in the export folder.
pub const EMISSIONS_FILE: &str = "emissions.json";

/// File name of car `id`'s trajectory.
pub fn csv_name(id: u32) -> String {
    format!("car_{id}.csv")
}

/// The controller mode's name in lower case (`shared::msg::Mode`, e.g. `eco_approach`);
/// `unknown_<n>` for a value no `Mode` has.
pub fn mode_name(mode: u8) -> String {
    Mode::from_u8(mode).map_or_else(|| format!("unknown_{mode}"), |m| m.name().to_string())
}

/// Sim time with at most 9 decimals (the recording's nanosecond log time), trailing
/// zeros dropped: `k * step` products such as 0.5700000000000001 print as `0.57`.
pub fn format_time(t_s: f64) -> String {
    let s = format!("{t_s:.9}");
    if !s.contains('.') {
        return s;
    }
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// One sensed sample of a car, before its mode is known.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub k: u64,
    pub t_s: f64,
    pub lane: usize,
    pub x_front_m: f64,
    pub speed_mps: f64,
    pub accel_mps2: f64,
}

/// The CSV fields of `sample` (the `csv` crate quotes them where RFC 4180 needs it).
/// `mode` is the `Command::mode` of the same tick, None (an empty field) if the
/// recording has no command for it.
pub fn row_fields(
    sample: &Sample,
    lane_name: &str,
    stop_line_m: f64,
    mode: Option<u8>,
) -> [String; 6] {
    [
        format_time(sample.t_s),
        lane_name.to_string(),
        (stop_line_m - sample.x_front_m).to_string(),
        sample.speed_mps.to_string(),
        sample.accel_mps2.to_string(),
        mode.map(mode_name).unwrap_or_default(),
    ]
}

/// One CSV line (with its newline) of `sample`, as the export writes it.
#[cfg(test)]
fn format_row(sample: &Sample, lane_name: &str, stop_line_m: f64, mode: Option<u8>) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(row_fields(sample, lane_name, stop_line_m, mode))
        .unwrap();
    String::from_utf8(w.into_inner().unwrap()).unwrap()
}

/// Per-car trajectories of a recording as CSV files in `dir` (created if missing), one
/// `car_<id>.csv` per car of the fleet with the header [`CSV_HEADER`]: time (s, from
/// `Sensed::t_s`), lane name, `road.stop_line_m - x_front_m`, speed, acceleration, and
/// the controller mode of that tick's `/vehicle/<id>/cmd` (see [`mode_name`]). The rows
/// are the car's `/vehicle/<id>/sensed` messages in time order up to the end of its trip
/// (the first message with `finished == 1` and everything after it excluded), i.e. the
/// samples `metrics` integrates.
///
/// Plus [`EMISSIONS_FILE`]: `{"class": .., "step_s": .., "cars": {"<id>": {"fuel_g": ..,
/// "co2_g": .., "co_g": .., "hc_g": .., "nox_g": .., "pm_g": .., "class": ..}}}`, each
/// exactly as `plant inspect metrics` reports it. `class` is the canonical HBEFA4 class name (no `HBEFA4/` prefix); the
/// top-level one is null when the cars do not all share one class.
///
/// Existing files of those names are overwritten; nothing else in `dir` is touched.
/// Returns the paths written: the CSVs in fleet order, then the JSON.
pub fn export_csv(recording: &Path, dir: &Path) -> Result<Vec<PathBuf>> {
    // Every error below names its file already: the recording's (the reader's) or the
    // output's.
    export_streaming(recording, dir).context("exporting the recording")
}

struct CarOut {
    id: u32,
    path: PathBuf,
    out: csv::Writer<BufWriter<File>>,
    /// The last sample, waiting for its tick's command.
    pending: Option<Sample>,
    /// The last command seen, if its sample has not come yet: (k, mode).
    cmd: Option<(u64, u8)>,
    last_k: Option<u64>,
    done: bool,
}

impl CarOut {
    fn write(
        &mut self,
        s: &Sample,
        lanes: &[String],
        stop_line_m: f64,
        mode: Option<u8>,
    ) -> Result<()> {
        let lane = lanes.get(s.lane).ok_or_else(|| {
            anyhow!(
                "car {} at tick {} is in lane {}, but the fleet has {} lane(s)",
                self.id,
                s.k,
                s.lane,
                lanes.len()
            )
        })?;
        self.out
            .write_record(row_fields(s, lane, stop_line_m, mode))
            .with_context(|| format!("writing {}", self.path.display()))
    }

    fn flush_pending(&mut self, lanes: &[String], stop_line_m: f64) -> Result<()> {
        if let Some(s) = self.pending.take() {
            let mode = self.cmd.filter(|(k, _)| *k == s.k).map(|(_, m)| m);
            self.write(&s, lanes, stop_line_m, mode)?;
        }
        Ok(())
    }
}

/// A message decoded as the type that was recorded.
pub(crate) fn decode<T: serde::de::DeserializeOwned>(data: &[u8], topic: &str) -> Result<T> {
    serde_json::from_slice(data).with_context(|| format!("decoding a message on {topic}"))
}

/// [`export_csv`]: the metrics pass, then one streaming pass for the trajectories.
fn export_streaming(recording: &Path, dir: &Path) -> Result<Vec<PathBuf>> {
    // The same numbers `plant inspect metrics` prints.
    let m = metrics::from_file(recording)?;
    if let Some(w) = &m.recording_warning {
        eprintln!("{w}");
    }
    let fleet = crate::recording::reader::run_fleet(recording)?;

    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let lanes = &fleet.road.lanes;
    let stop_line_m = fleet.stop_line_m();
    let (index, mut cars) = open_car_files(&fleet, dir)?;

    crate::recording::reader::for_each(recording, |item| {
        let crate::recording::reader::Item::Message(msg) = item else {
            return Ok(true);
        };
        let topic = msg.channel.topic.as_str();
        let Some((id, kind)) = topic
            .strip_prefix("/vehicle/")
            .and_then(|r| r.split_once('/'))
        else {
            return Ok(true);
        };
        if kind != "sensed" && kind != "cmd" {
            return Ok(true);
        }
        let Some(&i) = id.parse::<u32>().ok().and_then(|id| index.get(&id)) else {
            return Ok(true);
        };
        let car = &mut cars[i];
        if car.done {
            return Ok(true);
        }
        if kind == "cmd" {
            let Command { k, mode, .. } = decode(&msg.data, topic)?;
            match &car.pending {
                Some(s) if s.k == k => {
                    let s = car.pending.take().expect("matched Some");
                    car.write(&s, lanes, stop_line_m, Some(mode))?;
                }
                _ => car.cmd = Some((k, mode)),
            }
            return Ok(true);
        }
        let v: Sensed = decode(&msg.data, topic)?;
        let k = v.k;
        if car.last_k.is_some_and(|last| k <= last) {
            bail!(
                "{topic}: tick {k} after tick {}: the messages are not in time order",
                car.last_k.unwrap_or_default()
            );
        }
        car.last_k = Some(k);
        car.flush_pending(lanes, stop_line_m)?;
        if v.finished == 1 {
            car.done = true;
            return Ok(true);
        }
        let sample = Sample {
            k,
            t_s: v.t_s,
            lane: usize::from(v.lane),
            x_front_m: v.x_front_m,
            speed_mps: v.speed_mps,
            accel_mps2: v.accel_mps2,
        };
        match car.cmd {
            Some((ck, mode)) if ck == k => car.write(&sample, lanes, stop_line_m, Some(mode))?,
            _ => car.pending = Some(sample),
        }
        Ok(true)
    })?;

    let mut written = Vec::with_capacity(cars.len() + 1);
    for mut car in cars {
        car.flush_pending(lanes, stop_line_m)?;
        car.out
            .flush()
            .with_context(|| format!("writing {}", car.path.display()))?;
        written.push(car.path);
    }

    let path = write_emissions(&fleet, &m, dir)?;
    written.push(path);
    Ok(written)
}

/// One CSV per car, its header written; and car id -> index in the fleet.
fn open_car_files(fleet: &Fleet, dir: &Path) -> Result<(BTreeMap<u32, usize>, Vec<CarOut>)> {
    let mut index: BTreeMap<u32, usize> = BTreeMap::new();
    let mut cars: Vec<CarOut> = Vec::with_capacity(fleet.cars.len());
    for (i, c) in fleet.cars.iter().enumerate() {
        let path = dir.join(csv_name(c.id));
        let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        let mut out = csv::Writer::from_writer(BufWriter::new(file));
        out.write_record(CSV_HEADER.split(','))
            .with_context(|| format!("writing {}", path.display()))?;
        index.insert(c.id, i);
        cars.push(CarOut {
            id: c.id,
            path,
            out,
            pending: None,
            cmd: None,
            last_k: None,
            done: false,
        });
    }
    Ok((index, cars))
}

/// `emissions.json`: each car's trip fuel and CO2 with its emission class.
fn write_emissions(fleet: &Fleet, m: &metrics::Metrics, dir: &Path) -> Result<PathBuf> {
    let mut totals = serde_json::Map::new();
    let mut classes = Vec::with_capacity(fleet.cars.len());
    for c in &fleet.cars {
        let class = EmissionClass::by_name(&c.params.emission_class)
            .map_err(|e| anyhow!("car {}: {e}", c.id))?
            .name()
            .to_string();
        let v = m
            .vehicles
            .iter()
            .find(|v| v.id == c.id)
            .ok_or_else(|| anyhow!("the metrics have no car {}", c.id))?;
        totals.insert(
            c.id.to_string(),
            json!({
                "fuel_g": v.fuel_g,
                "co2_g": v.co2_g,
                "co_g": v.co_g,
                "hc_g": v.hc_g,
                "nox_g": v.nox_g,
                "pm_g": v.pm_g,
                "class": class
            }),
        );
        classes.push(class);
    }
    let common = classes
        .first()
        .filter(|first| classes.iter().all(|c| c == *first))
        .cloned();
    let doc = json!({"class": common, "step_s": m.step_s, "cars": totals});
    let path = dir.join(EMISSIONS_FILE);
    let mut text = serde_json::to_string_pretty(&doc)?;
    text.push('\n');
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inspect::test_support::tiny_recording;

    #[test]
    fn mode_names_are_snake_case() {
        assert_eq!(mode_name(Mode::Waiting as u8), "waiting");
        assert_eq!(mode_name(Mode::EcoApproach as u8), "eco_approach");
        assert_eq!(mode_name(Mode::GapControl as u8), "gap_control");
        assert_eq!(mode_name(Mode::LaneChange as u8), "lane_change");
        assert_eq!(mode_name(Mode::Consensus as u8), "consensus");
        assert_eq!(mode_name(Mode::StopAtLine as u8), "stop_at_line");
        assert_eq!(mode_name(200), "unknown_200");
    }

    #[test]
    fn times_and_fields() {
        assert_eq!(format_time(57.0 * 0.01), "0.57");
        assert_eq!(format_time(0.0), "0");
        assert_eq!(format_time(12.0), "12");
        assert_eq!(format_time(1.25), "1.25");
        let s = Sample {
            k: 3,
            t_s: 0.03,
            lane: 0,
            x_front_m: -300.0,
            speed_mps: 0.1 + 0.2,
            accel_mps2: -2.5,
        };
        assert_eq!(
            format_row(&s, "a", 0.0, Some(Mode::EcoApproach as u8)),
            "0.03,a,300,0.30000000000000004,-2.5,eco_approach\n"
        );
        assert_eq!(
            format_row(&s, "b", 10.0, None),
            "0.03,b,310,0.30000000000000004,-2.5,\n"
        );
        // A lane name that needs quoting is quoted (RFC 4180), quotes doubled.
        assert!(format_row(&s, "a,b", 0.0, None).starts_with("0.03,\"a,b\","));
        assert!(format_row(&s, "say \"hi\"", 0.0, None).starts_with("0.03,\"say \"\"hi\"\"\","));
    }

    #[test]
    fn exports_a_tiny_recording() {
        let (bytes, fleet) = tiny_recording();
        let dir = std::env::temp_dir().join(format!("plant-export-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let file = dir.join("tiny.mcap");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(&file, &bytes).unwrap();
        let out = dir.join("csv");
        let paths = export_csv(&file, &out).unwrap();
        assert_eq!(
            paths,
            [
                out.join("car_1.csv"),
                out.join("car_2.csv"),
                out.join("emissions.json")
            ]
        );

        let car1 = std::fs::read_to_string(&paths[0]).unwrap();
        let car2 = std::fs::read_to_string(&paths[1]).unwrap();
        let row = |k: u64, lane: &str, mode: &str, accel: f64| {
            let s = Sample {
                k,
                t_s: k as f64 * 0.01,
                lane: 0,
                x_front_m: -300.0 + k as f64 * 0.1,
                speed_mps: 10.0 + 0.1 * k as f64,
                accel_mps2: accel,
            };
            let line = format_row(&s, lane, fleet.stop_line_m(), None);
            format!("{}{mode}\n", line.trim_end())
        };
        let want1: String = [
            row(0, "a", "waiting", 0.5),
            row(1, "a", "eco_approach", 0.5),
        ]
        .concat()
            + &row(2, "a", "eco_approach", 0.5);
        assert_eq!(car1, format!("{CSV_HEADER}\n{want1}"));
        assert!(
            car1.contains("\n0.01,a,299.9,10.1,0.5,eco_approach\n"),
            "{car1}"
        );
        let want2 = [
            row(0, "b", "waiting", 1.0),
            row(1, "b", "eco_approach", 1.0),
            row(2, "b", "", 1.0),
            row(3, "b", "eco_approach", 1.0),
            row(4, "b", "eco_approach", 1.0),
        ]
        .concat();
        assert_eq!(car2, format!("{CSV_HEADER}\n{want2}"));

        let doc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&paths[2]).unwrap()).unwrap();
        let m = metrics::from_file(&file).unwrap();
        assert_eq!(doc["class"], "PC_petrol_Euro-4");
        assert_eq!(doc["step_s"], 0.01);
        for v in &m.vehicles {
            let c = &doc["cars"][v.id.to_string()];
            // serde_json reads back within an ulp or so (no float_roundtrip feature).
            for (key, want) in [
                ("fuel_g", v.fuel_g),
                ("co2_g", v.co2_g),
                ("co_g", v.co_g),
                ("hc_g", v.hc_g),
                ("nox_g", v.nox_g),
                ("pm_g", v.pm_g),
            ] {
                let got = c[key].as_f64().unwrap();
                assert!(
                    (got - want).abs() <= 1e-15 * want.abs(),
                    "{key}: {got} vs {want}"
                );
            }
            assert_eq!(c["class"], "PC_petrol_Euro-4");
            assert!(v.fuel_g > 0.0);
        }
        // Car 1's three rows at 10 ms each: the totals are rate * step per row.
        let class = EmissionClass::by_name("PC_petrol_Euro-4").unwrap();
        let fuel: f64 = (0..3)
            .map(|k| class.rates_g_per_s(10.0 + 0.1 * k as f64, 0.5).fuel_g * 0.01)
            .sum();
        assert!((doc["cars"]["1"]["fuel_g"].as_f64().unwrap() - fuel).abs() < 1e-12);

        // A missing recording names the file.
        let err = export_csv(&dir.join("nope.mcap"), &out).unwrap_err();
        assert!(format!("{err:#}").contains("nope.mcap"), "{err:#}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
