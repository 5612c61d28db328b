//! `plant inspect`: the offline tools, each on a recording.

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::Subcommand;
use plant::figures::scene::SceneView;
use plant::figures::time_distance::PlotOptions;
use plant::inspect::{compare, dump, export, metrics, summary, trajectory};
use plant::launch::BadArgument;
use plant::recording::reader::ReadError;

#[derive(Subcommand, Debug)]
pub enum Inspect {
    /// What a recording is and holds: run identity, sim time, per-topic counts, rates
    /// and time ranges, channel totals, events. From the MCAP summary section when the
    /// file is complete.
    Summary {
        file: PathBuf,
        /// One JSON object instead of the text.
        #[arg(long)]
        json: bool,
    },
    /// The messages as JSON lines in log-time order (streaming, bounded memory).
    Dump {
        file: PathBuf,
        /// Only topics matching this glob (`*`, `?`); repeatable.
        #[arg(long = "topic")]
        topics: Vec<String>,
        /// Only messages about this car (its topics; plan entries, events and channel
        /// decisions naming it).
        #[arg(long)]
        car: Option<u32>,
        /// From this sim time (s).
        #[arg(long)]
        from: Option<f64>,
        /// Up to this sim time (s).
        #[arg(long)]
        to: Option<f64>,
    },
    /// Two recordings' metrics side by side, with signed changes from A to B.
    Diff {
        a: PathBuf,
        b: PathBuf,
        /// Both metrics and the changes as one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Metrics computed from the recording alone.
    Metrics {
        file: PathBuf,
        /// One JSON object instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Per-car trajectories as CSV (time, lane, distance to the stop line, speed,
    /// acceleration, controller mode), plus our per-trip fuel and CO2 as JSON; all cars
    /// in one long CSV and as SUMO FCD XML; the trips as SUMO tripinfo XML.
    #[command(group(clap::ArgGroup::new("outputs").required(true).multiple(true).args(["csv", "tripinfo", "long_csv", "fcd"])))]
    #[command(group(clap::ArgGroup::new("trajectories").multiple(true).args(["long_csv", "fcd"])))]
    Export {
        file: PathBuf,
        /// Folder to write `car_<id>.csv` and `emissions.json` into.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// File to write the finished trips into as SUMO's tripinfo XML (duration,
        /// routeLength, waitingTime, waitingCount, timeLoss, departDelay).
        #[arg(long)]
        tripinfo: Option<PathBuf>,
        /// File to write one CSV row per car and tick into: time_s, id, kind, x_m (on
        /// the road axis), lane, speed_mps, accel_mps2, mode, and fuel_g, co2_g burnt
        /// until the car's next row.
        #[arg(long)]
        long_csv: Option<PathBuf>,
        /// File to write the trajectories into as SUMO's floating car data (FCD) XML.
        #[arg(long)]
        fcd: Option<PathBuf>,
        /// A row (CSV) or vehicle element (FCD) per car every this many seconds of sim
        /// time, a multiple of the run's step (default: every tick, as SUMO's FCD
        /// writes every step).
        #[arg(long, requires = "trajectories")]
        period_s: Option<f64>,
    },
    /// The time-distance diagram (Fig. 9/10 style) of a recording, as PNG and SVG.
    Plot {
        file: PathBuf,
        /// Output path without extension (default: the recording's, next to it).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace the PNG and SVG if they exist (`compare` draws the same names).
        #[arg(long)]
        force: bool,
        /// Start of the time window, s of sim time.
        #[arg(long, value_name = "S")]
        from: Option<f64>,
        /// End of the time window, s of sim time.
        #[arg(long, value_name = "S")]
        to: Option<f64>,
        /// The lanes to draw, by name, one panel each in this order (default: all).
        #[arg(long, value_name = "NAME,...", value_delimiter = ',')]
        lanes: Option<Vec<String>>,
        /// Lines only: no vehicle ids.
        #[arg(long)]
        no_labels: bool,
        /// Image size in pixels, WIDTHxHEIGHT (default: 1600 wide, 474 a lane high).
        #[arg(long, value_name = "WxH", value_parser = parse_size)]
        size: Option<(u32, u32)>,
    },
    /// The scene topics at one moment drawn from above as a PNG: the road, the
    /// signals and every car as the recording's foxglove.SceneUpdate messages have
    /// them (what Foxglove's 3D panel shows).
    Scene {
        file: PathBuf,
        /// Sim time, s: the newest scene at or before it.
        #[arg(long, value_name = "S")]
        at: f64,
        /// PNG to write (default: the recording's path with `-scene-<S>s.png`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace the PNG if it exists.
        #[arg(long)]
        force: bool,
        /// Start of the road window, m on the road axis (default: the whole road).
        #[arg(long, value_name = "M", allow_negative_numbers = true)]
        from: Option<f64>,
        /// End of the road window, m on the road axis.
        #[arg(long, value_name = "M", allow_negative_numbers = true)]
        to: Option<f64>,
        /// Image size in pixels, WIDTHxHEIGHT (default 1600x400).
        #[arg(long, value_name = "WxH", value_parser = parse_size)]
        size: Option<(u32, u32)>,
    },
}

/// `--size 1600x1000`.
fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let bad =
        || format!("{text:?}: expected WIDTHxHEIGHT in pixels, e.g. 1600x1000, each 200 to 20000");
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    if !(200..=20_000).contains(&w) || !(200..=20_000).contains(&h) {
        return Err(bad());
    }
    Ok((w, h))
}

pub fn inspect(what: Inspect) -> Result<()> {
    match what {
        Inspect::Scene {
            file,
            at,
            out,
            force,
            from,
            to,
            size,
        } => scene(
            existing(&file)?,
            out,
            force,
            &SceneView {
                at_s: at,
                from_m: from,
                to_m: to,
                size,
            },
        ),
        Inspect::Summary { file, json } => summarize(existing(&file)?, json),
        Inspect::Dump {
            file,
            topics,
            car,
            from,
            to,
        } => dump_messages(
            existing(&file)?,
            &dump::Filter {
                topics,
                car,
                from_s: from,
                to_s: to,
            },
        ),
        Inspect::Diff { a, b, json } => diff(existing(&a)?, existing(&b)?, json),
        Inspect::Metrics { file, json } => show_metrics(existing(&file)?, json),
        Inspect::Export {
            file,
            csv,
            tripinfo,
            long_csv,
            fcd,
            period_s,
        } => {
            let file = existing(&file)?;
            // A bad period is found before anything is written.
            let every_ticks = trajectory::ticks_per_row_of(file, period_s)?;
            if let Some(csv) = csv {
                for p in export::export_csv(file, &csv)? {
                    println!("{}", p.display());
                }
            }
            if let Some(out) = tripinfo {
                plant::inspect::tripinfo::write_tripinfo(file, &out)?;
                println!("{}", out.display());
            }
            let long = trajectory::Outputs { long_csv, fcd };
            if long.long_csv.is_some() || long.fcd.is_some() {
                for p in trajectory::export_trajectories(file, &long, every_ticks)? {
                    println!("{}", p.display());
                }
            }
            Ok(())
        }
        Inspect::Plot {
            file,
            out,
            force,
            from,
            to,
            lanes,
            no_labels,
            size,
        } => plot(
            existing(&file)?,
            out,
            force,
            &PlotOptions {
                from_s: from,
                to_s: to,
                lanes,
                no_labels,
                size,
            },
        ),
    }
}

/// The recording the user named, if it is a file.
fn existing(file: &Path) -> Result<&Path, BadArgument> {
    if file.is_file() {
        Ok(file)
    } else {
        Err(BadArgument(format!(
            "{}: no such recording",
            file.display()
        )))
    }
}

fn summarize(file: &Path, json: bool) -> Result<()> {
    let s = summary::summarize(file)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        if let Some(w) = &s.warning {
            eprintln!("{w}");
        }
    } else {
        print!("{}", summary::render(&s));
    }
    Ok(())
}

fn dump_messages(file: &Path, filter: &dump::Filter) -> Result<()> {
    if let (Some(a), Some(b)) = (filter.from_s, filter.to_s)
        && a > b
    {
        return Err(BadArgument(format!("--from {a} is after --to {b}")).into());
    }
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::with_capacity(1 << 16, stdout.lock());
    let stats = dump::dump(file, filter, &mut out)?;
    if let Some(w) = stats.ending.warning(file) {
        eprintln!("{w}");
    }
    if stats.late > 0 {
        eprintln!(
            "warning: {} messages were more than {} ms out of log-time order",
            stats.late,
            dump::REORDER_NS / 1_000_000
        );
    }
    if stats.written == 0 && filter.selects() {
        // A selection that matches nothing is an answer a script must not mistake
        // for an empty success (exit 1, like grep's "no match"). (A whole recording
        // with nothing in it, cut short, has said so in its warning.)
        return Err(anyhow::anyhow!(
            "{}: no message matches {}",
            file.display(),
            filter.describe()
        ));
    }
    Ok(())
}

fn diff(a: &Path, b: &Path, json: bool) -> Result<()> {
    let (ma, mb) = (metrics::from_file(a)?, metrics::from_file(b)?);
    for w in [&ma.recording_warning, &mb.recording_warning]
        .into_iter()
        .flatten()
    {
        eprintln!("{w}");
    }
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&compare::diff_json(&ma, &mb))?
        );
    } else {
        println!("A: {} ({}, seed {})", a.display(), ma.policy, ma.seed);
        println!("B: {} ({}, seed {})\n", b.display(), mb.policy, mb.seed);
        print!("{}", compare::side_by_side(&ma, &mb, "A", "B"));
    }
    Ok(())
}

fn show_metrics(file: &Path, json: bool) -> Result<()> {
    let m = metrics::from_file(file)?;
    if let Some(w) = &m.recording_warning {
        eprintln!("{w}");
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&m)?);
    } else {
        print!("{}", metrics::table(&m));
    }
    Ok(())
}

fn plot(file: &Path, out: Option<PathBuf>, force: bool, options: &PlotOptions) -> Result<()> {
    let stem = out.unwrap_or_else(|| file.with_extension(""));
    let drawn = ["png", "svg"].map(|ext| PathBuf::from(format!("{}.{ext}", stem.display())));
    plant::launch::check_fresh(&drawn, force)?;
    let title = format!("{}", file.display());
    // A reader's error names the file; a drawing error is told which recording.
    let (png, svg) = plant::figures::time_distance::time_distance(file, &stem, &title, options)
        .map_err(|e| {
            if e.chain().any(|c| c.is::<ReadError>()) {
                e
            } else {
                e.context(file.display().to_string())
            }
        })?;
    println!("{}\n{}", png.display(), svg.display());
    Ok(())
}

fn scene(file: &Path, out: Option<PathBuf>, force: bool, view: &SceneView) -> Result<()> {
    if !(view.at_s.is_finite() && view.at_s >= 0.0) {
        return Err(BadArgument(format!("--at {}: must be a sim time >= 0 s", view.at_s)).into());
    }
    match (view.from_m, view.to_m) {
        (Some(a), Some(b)) if !(a.is_finite() && b.is_finite() && a < b) => {
            return Err(BadArgument(format!("--from {a} must be before --to {b}")).into());
        }
        (Some(a), None) | (None, Some(a)) if !a.is_finite() => {
            return Err(BadArgument(format!("{a}: not a position on the road")).into());
        }
        (Some(_), None) | (None, Some(_)) => {
            return Err(BadArgument("--from and --to go together".into()).into());
        }
        _ => {}
    }
    let out = out.unwrap_or_else(|| {
        let stem = file.with_extension("");
        PathBuf::from(format!("{}-scene-{}s.png", stem.display(), view.at_s))
    });
    plant::launch::check_fresh(std::slice::from_ref(&out), force)?;
    let png = plant::figures::scene::draw_scene(file, &out, view)?;
    println!("{}", png.display());
    Ok(())
}
