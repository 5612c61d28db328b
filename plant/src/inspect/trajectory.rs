//! A recording's trajectories in the two long formats researchers load: one CSV row
//! per car and sample (`plant inspect export FILE --long-csv F`: pandas, R, a
//! spreadsheet) and SUMO's floating car data (`--fcd F`, what `sumo --fcd-output`
//! writes: sumolib, `traceExporter.py` and every SUMO user's scripts read it).
//!
//! The samples are the cars' `/vehicle/<id>/sensed` messages up to the end of their
//! trips (the first with `finished == 1` and everything after it left out), as in the
//! per-car CSVs and the metrics. With `--period-s P` a car has a row at every tick
//! that is a multiple of P (and at its first sample, on entry); without, at every
//! tick. Each row's `fuel_g` and `co2_g` are what the car burnt and emitted from its
//! row to its next (one step at the run's step): a car's column sums to its trip
//! totals in `plant inspect metrics`, at any period.
//!
//! Rows are in time order, and by car id within a tick, whatever order the recording
//! holds them in: the same recording gives the same bytes.
//!
//! Written by hand: both are flat files of numbers and the fleet's lane names (quoted
//! by the `csv` crate, escaped for XML), streamed in one pass in bounded memory.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use shared::emissions::EmissionClass;
use shared::fleet::{Fleet, VehicleKind};
use shared::msg::{Command, Sensed};

use crate::BadArgument;
use crate::inspect::export::{decode, format_time, mode_name};
use crate::inspect::tripinfo::escaped;
use crate::recording::reader::{self, Item};

/// Header of the long CSV.
pub const LONG_CSV_HEADER: &str = "time_s,id,kind,x_m,lane,speed_mps,accel_mps2,mode,fuel_g,co2_g";

/// Where to write which format; at least one is set.
#[derive(Debug, Clone, Default)]
pub struct Outputs {
    pub long_csv: Option<PathBuf>,
    pub fcd: Option<PathBuf>,
}

/// One car at one sampled tick, with what it burnt until its next row.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub k: u64,
    pub t_s: f64,
    pub id: u32,
    pub kind: VehicleKind,
    /// Front bumper on the road axis, m (the fleet file's coordinates: the first stop
    /// line at its `stop_line_m`).
    pub x_front_m: f64,
    pub lane: usize,
    pub speed_mps: f64,
    pub accel_mps2: f64,
    /// The controller mode of the row's tick (`Command::mode`), if recorded.
    pub mode: Option<u8>,
    pub fuel_g: f64,
    pub co2_g: f64,
}

/// The road as SUMO's FCD places it: one straight edge along +x (heading 90 degrees,
/// east), lane `i`'s centre at `y = -i * lane_width_m`, `pos` measured from the
/// farthest-back start of any car.
#[derive(Debug, Clone)]
pub struct RoadFrame {
    pub lanes: Vec<String>,
    pub lane_width_m: f64,
    pub start_m: f64,
}

impl RoadFrame {
    pub fn of(fleet: &Fleet) -> RoadFrame {
        let first = fleet.stop_line_m();
        let back = fleet
            .cars
            .iter()
            .map(|c| first - c.distance_m)
            .fold(first, f64::min);
        RoadFrame {
            lanes: fleet.road.lanes.clone(),
            lane_width_m: fleet.road.lane_width_m,
            start_m: back,
        }
    }

    fn lane_name(&self, row: &Row) -> Result<&str> {
        self.lanes.get(row.lane).map(String::as_str).ok_or_else(|| {
            anyhow!(
                "car {} at tick {} is in lane {}, but the fleet has {} lane(s)",
                row.id,
                row.k,
                row.lane,
                self.lanes.len()
            )
        })
    }
}

/// The long CSV's fields of `row`.
pub fn csv_fields(row: &Row, lane_name: &str) -> [String; 10] {
    [
        format_time(row.t_s),
        row.id.to_string(),
        row.kind.name().to_string(),
        row.x_front_m.to_string(),
        lane_name.to_string(),
        row.speed_mps.to_string(),
        row.accel_mps2.to_string(),
        row.mode.map(mode_name).unwrap_or_default(),
        row.fuel_g.to_string(),
        row.co2_g.to_string(),
    ]
}

/// The FCD `<vehicle/>` element of `row` (SUMO's attribute names and units; `x`, `y`
/// the front bumper's centre as SUMO writes them; `acceleration` as with
/// `--fcd-output.acceleration`).
pub fn fcd_vehicle(row: &Row, frame: &RoadFrame, lane_name: &str) -> String {
    format!(
        "        <vehicle id=\"{}\" x=\"{}\" y=\"{}\" angle=\"90.00\" type=\"{}\" speed=\"{}\" \
         pos=\"{}\" lane=\"{}\" slope=\"0.00\" acceleration=\"{}\"/>",
        row.id,
        row.x_front_m,
        0.0 - row.lane as f64 * frame.lane_width_m,
        row.kind.name(),
        row.speed_mps,
        row.x_front_m - frame.start_m,
        escaped(lane_name),
        row.accel_mps2,
    )
}

/// The file's start. (A comment may not hold two hyphens in a row: no option names.)
const FCD_HEADER: &str = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
    <!-- written by the v2x-emulator (plant inspect export, fcd) in SUMO's FCD format: \
    https://sumo.dlr.de/docs/Simulation/Output/FCDOutput.html -->\n\
    <fcd-export>\n";

/// The two writers, fed rows in order.
struct Sinks {
    frame: RoadFrame,
    csv: Option<(PathBuf, csv::Writer<BufWriter<File>>)>,
    fcd: Option<(PathBuf, BufWriter<File>)>,
    /// The FCD's open `<timestep>`.
    fcd_k: Option<u64>,
}

impl Sinks {
    fn create(outputs: &Outputs, frame: RoadFrame) -> Result<Sinks> {
        let open = |path: &Path| -> Result<BufWriter<File>> {
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            let f = File::create(path).with_context(|| format!("creating {}", path.display()))?;
            Ok(BufWriter::new(f))
        };
        let csv = match &outputs.long_csv {
            Some(p) => {
                let mut w = csv::Writer::from_writer(open(p)?);
                w.write_record(LONG_CSV_HEADER.split(','))
                    .with_context(|| format!("writing {}", p.display()))?;
                Some((p.clone(), w))
            }
            None => None,
        };
        let fcd = match &outputs.fcd {
            Some(p) => {
                let mut w = open(p)?;
                w.write_all(FCD_HEADER.as_bytes())
                    .with_context(|| format!("writing {}", p.display()))?;
                Some((p.clone(), w))
            }
            None => None,
        };
        Ok(Sinks {
            frame,
            csv,
            fcd,
            fcd_k: None,
        })
    }

    fn write(&mut self, row: &Row) -> Result<()> {
        let lane = self.frame.lane_name(row)?.to_string();
        if let Some((path, w)) = &mut self.csv {
            w.write_record(csv_fields(row, &lane))
                .with_context(|| format!("writing {}", path.display()))?;
        }
        if let Some((path, w)) = &mut self.fcd {
            let mut text = String::new();
            if self.fcd_k != Some(row.k) {
                if self.fcd_k.is_some() {
                    text.push_str("    </timestep>\n");
                }
                text.push_str(&format!(
                    "    <timestep time=\"{}\">\n",
                    format_time(row.t_s)
                ));
                self.fcd_k = Some(row.k);
            }
            text.push_str(&fcd_vehicle(row, &self.frame, &lane));
            text.push('\n');
            w.write_all(text.as_bytes())
                .with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(())
    }

    fn finish(mut self) -> Result<Vec<PathBuf>> {
        let mut written = Vec::new();
        if let Some((path, mut w)) = self.csv.take() {
            w.flush()
                .with_context(|| format!("writing {}", path.display()))?;
            written.push(path);
        }
        if let Some((path, mut w)) = self.fcd.take() {
            let end = if self.fcd_k.is_some() {
                "    </timestep>\n</fcd-export>\n"
            } else {
                "</fcd-export>\n"
            };
            w.write_all(end.as_bytes())
                .and_then(|()| w.flush())
                .with_context(|| format!("writing {}", path.display()))?;
            written.push(path);
        }
        Ok(written)
    }
}

/// What one car is doing in the pass.
struct Car {
    id: u32,
    kind: VehicleKind,
    class: EmissionClass,
    /// The row still gathering fuel (it ends at the car's next row).
    open: Option<Row>,
    /// The last command seen: (tick, mode).
    cmd: Option<(u64, u8)>,
    last_k: Option<u64>,
    done: bool,
}

/// The pass: cars by id, finished rows waiting for the time order.
struct Pass {
    step_s: f64,
    every_ticks: u64,
    index: BTreeMap<u32, usize>,
    cars: Vec<Car>,
    ready: BTreeMap<(u64, u32), Row>,
    /// The last tick written: a row before it means the recording is out of order.
    written_k: Option<u64>,
}

impl Pass {
    fn new(fleet: &Fleet, step_s: f64, every_ticks: u64) -> Result<Pass> {
        let mut index = BTreeMap::new();
        let mut cars = Vec::with_capacity(fleet.cars.len());
        for (i, c) in fleet.cars.iter().enumerate() {
            let class = EmissionClass::by_name(&c.params.emission_class)
                .map_err(|e| anyhow!("car {}: {e}", c.id))?;
            index.insert(c.id, i);
            cars.push(Car {
                id: c.id,
                kind: c.kind,
                class,
                open: None,
                cmd: None,
                last_k: None,
                done: false,
            });
        }
        Ok(Pass {
            step_s,
            every_ticks,
            index,
            cars,
            ready: BTreeMap::new(),
            written_k: None,
        })
    }

    fn command(&mut self, i: usize, c: &Command) {
        let car = &mut self.cars[i];
        car.cmd = Some((c.k, c.mode));
        match &mut car.open {
            Some(row) if row.k == c.k => row.mode = Some(c.mode),
            _ => {
                if let Some(row) = self.ready.get_mut(&(c.k, car.id)) {
                    row.mode = Some(c.mode);
                }
            }
        }
    }

    fn sensed(&mut self, i: usize, v: &Sensed, topic: &str) -> Result<()> {
        let step_s = self.step_s;
        let every = self.every_ticks;
        let car = &mut self.cars[i];
        if car.done {
            return Ok(());
        }
        if let Some(last) = car.last_k.filter(|&last| v.k <= last) {
            bail!(
                "{topic}: tick {} after tick {last}: the messages are not in time order",
                v.k
            );
        }
        car.last_k = Some(v.k);
        if v.finished == 1 {
            car.done = true;
            if let Some(row) = car.open.take() {
                self.ready.insert((row.k, row.id), row);
            }
            return Ok(());
        }
        if car.open.is_none() || v.k.is_multiple_of(every) {
            if let Some(row) = car.open.take() {
                self.ready.insert((row.k, row.id), row);
            }
            car.open = Some(Row {
                k: v.k,
                t_s: v.t_s,
                id: car.id,
                kind: car.kind,
                x_front_m: v.x_front_m,
                lane: usize::from(v.lane),
                speed_mps: v.speed_mps,
                accel_mps2: v.accel_mps2,
                mode: car.cmd.filter(|(k, _)| *k == v.k).map(|(_, m)| m),
                fuel_g: 0.0,
                co2_g: 0.0,
            });
        }
        // The same integral as the metrics: each sample's rate times one step.
        let e = car
            .class
            .rates_g_per_s(v.speed_mps, v.accel_mps2)
            .scaled(step_s);
        let row = car.open.as_mut().expect("opened above");
        row.fuel_g += e.fuel_g;
        row.co2_g += e.co2_g;
        Ok(())
    }

    /// Write every row no car can still add to or precede: those before the earliest
    /// open row (all of them at the end).
    fn drain(&mut self, sinks: &mut Sinks, all: bool) -> Result<()> {
        let open_min = self
            .cars
            .iter()
            .filter_map(|c| c.open.as_ref().map(|r| r.k))
            .min();
        while let Some(entry) = self.ready.first_entry() {
            let (k, _) = *entry.key();
            if !all && open_min.is_some_and(|m| k >= m) {
                break;
            }
            let row = entry.remove();
            if self.written_k.is_some_and(|w| k < w) {
                bail!(
                    "car {} has a sample at tick {k} after tick {} was written: the \
                     messages are not in time order",
                    row.id,
                    self.written_k.unwrap_or_default()
                );
            }
            self.written_k = Some(k);
            sinks.write(&row)?;
        }
        Ok(())
    }

    fn close(&mut self) {
        for car in &mut self.cars {
            if let Some(row) = car.open.take() {
                self.ready.insert((row.k, row.id), row);
            }
        }
    }
}

/// Ticks between rows for `period_s` at `step_s` (None: every tick); a period that is
/// not a positive multiple of the step is the user's error.
pub fn ticks_per_row(period_s: Option<f64>, step_s: f64) -> Result<u64, BadArgument> {
    let Some(p) = period_s else {
        return Ok(1);
    };
    let n = (p / step_s).round();
    if !(p.is_finite() && n >= 1.0 && (n * step_s - p).abs() <= 1e-9 * p.max(1.0)) {
        return Err(BadArgument(format!(
            "--period-s {p}: must be a positive multiple of the run's step ({step_s} s)"
        )));
    }
    Ok(n as u64)
}

/// The run's step, s, from the recording's metadata.
fn step_s(recording: &Path) -> Result<f64> {
    let meta = reader::run_metadata(recording)?;
    meta.get("step_s")
        .ok_or_else(|| anyhow!("{}: no step_s in the run metadata", recording.display()))?
        .parse()
        .with_context(|| format!("{}: step_s metadata", recording.display()))
}

/// [`ticks_per_row`] at the step of the recording at `recording`: check it before
/// writing anything.
pub fn ticks_per_row_of(recording: &Path, period_s: Option<f64>) -> Result<u64> {
    Ok(ticks_per_row(period_s, step_s(recording)?)?)
}

/// Write the trajectories of the recording at `recording` to `outputs`, a row per
/// car every `every_ticks` ticks ([`ticks_per_row_of`]). Returns the paths written.
pub fn export_trajectories(
    recording: &Path,
    outputs: &Outputs,
    every_ticks: u64,
) -> Result<Vec<PathBuf>> {
    let step_s = step_s(recording)?;
    let every = every_ticks.max(1);
    let fleet = reader::run_fleet(recording)?;
    let mut pass = Pass::new(&fleet, step_s, every)?;
    let mut sinks = Sinks::create(outputs, RoadFrame::of(&fleet))?;

    reader::for_each(recording, |item| {
        let Item::Message(msg) = item else {
            return Ok(true);
        };
        let topic = msg.channel.topic.as_str();
        let Some((id, kind)) = topic
            .strip_prefix("/vehicle/")
            .and_then(|r| r.split_once('/'))
        else {
            return Ok(true);
        };
        let Some(&i) = id.parse::<u32>().ok().and_then(|id| pass.index.get(&id)) else {
            return Ok(true);
        };
        match kind {
            "cmd" => pass.command(i, &decode(&msg.data, topic)?),
            "sensed" => {
                pass.sensed(i, &decode(&msg.data, topic)?, topic)?;
                pass.drain(&mut sinks, false)?;
            }
            _ => {}
        }
        Ok(true)
    })?;
    pass.close();
    pass.drain(&mut sinks, true)?;
    sinks.finish()
}

#[cfg(test)]
mod tests;
