//! `plant fleet`: fleet files.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use plant::experiments::fleetgen::{self, CorridorOptions, GenOptions};
use plant::launch::BadArgument;
use shared::fleet::Arrivals;

#[derive(Subcommand, Debug)]
pub enum FleetCmd {
    /// Write a generated fleet (deterministic in the seed) to a TOML file; with
    /// `--intersections`, a corridor with a green wave and a flow of demand.
    Gen(GenArgs),
}

#[derive(Args, Debug)]
pub struct GenArgs {
    #[arg(long, default_value_t = 40)]
    pub cars: usize,
    /// Lanes of the road (default: 3, or 2 for a corridor).
    #[arg(long)]
    pub lanes: Option<usize>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Signal plan: red, green and yellow durations in seconds (default: 30, 15, 3;
    /// for a corridor 30, 27, 3).
    #[arg(long)]
    pub red: Option<f64>,
    #[arg(long)]
    pub green: Option<f64>,
    #[arg(long)]
    pub yellow: Option<f64>,
    /// Distance (m, front to front) between consecutive cars of a lane, drawn
    /// uniformly from MIN,MAX. Gaps of kilometres spread arrivals over an hour
    /// (the soak benchmark).
    #[arg(long, value_name = "MIN,MAX", default_value = "20,45", value_parser = parse_gap)]
    pub gap_m: (f64, f64),
    /// A corridor of this many signals (one RSU each) instead of cars at one signal.
    #[arg(long, value_name = "K", conflicts_with_all = ["cars", "gap_m", "seed"])]
    pub intersections: Option<usize>,
    /// Corridor: distance between consecutive stop lines, m.
    #[arg(
        long,
        value_name = "M",
        default_value_t = 250.0,
        requires = "intersections"
    )]
    pub block_m: f64,
    /// Corridor: demand, vehicles per hour per lane (every lane).
    #[arg(
        long,
        value_name = "VPH",
        default_value_t = 700.0,
        requires = "intersections"
    )]
    pub flow: f64,
    /// Corridor: how long the demand lasts, s.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 600.0,
        requires = "intersections"
    )]
    pub duration: f64,
    /// Corridor: the arrival process (seeded by the run's seed).
    #[arg(long, value_enum, default_value_t = ArrivalsArg::Poisson, requires = "intersections")]
    pub arrivals: ArrivalsArg,
    /// Where to write it (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum ArrivalsArg {
    Poisson,
    Uniform,
}

pub fn fleet(what: FleetCmd) -> Result<()> {
    match what {
        FleetCmd::Gen(a) => generate(a),
    }
}

fn generate(a: GenArgs) -> Result<()> {
    let text = match a.intersections {
        Some(intersections) => {
            let d = CorridorOptions::default();
            let opts = CorridorOptions {
                intersections,
                block_m: a.block_m,
                lanes: a.lanes.unwrap_or(d.lanes),
                vehicles_per_hour: a.flow,
                duration_s: a.duration,
                arrivals: match a.arrivals {
                    ArrivalsArg::Poisson => Arrivals::Poisson,
                    ArrivalsArg::Uniform => Arrivals::Uniform,
                },
                red_s: a.red.unwrap_or(d.red_s),
                green_s: a.green.unwrap_or(d.green_s),
                yellow_s: a.yellow.unwrap_or(d.yellow_s),
            };
            fleetgen::corridor(&opts).and_then(|f| fleetgen::corridor_toml(&f, &opts))
        }
        None => {
            let d = GenOptions::default();
            let opts = GenOptions {
                cars: a.cars,
                lanes: a.lanes.unwrap_or(d.lanes),
                seed: a.seed,
                red_s: a.red.unwrap_or(d.red_s),
                green_s: a.green.unwrap_or(d.green_s),
                yellow_s: a.yellow.unwrap_or(d.yellow_s),
                gap_m: a.gap_m,
            };
            fleetgen::generate(&opts).and_then(|f| fleetgen::to_toml(&f, &opts))
        }
    }
    .map_err(|e| BadArgument(format!("fleet gen: {e}")))?;
    match a.out {
        Some(p) => {
            std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))?;
            eprintln!("wrote {}", p.display());
        }
        None => print!("{text}"),
    }
    Ok(())
}

/// `MIN,MAX` gap in metres: finite, 0 < MIN <= MAX.
fn parse_gap(text: &str) -> Result<(f64, f64), String> {
    let (lo, hi) = text
        .split_once(',')
        .ok_or_else(|| format!("`{text}`: expected MIN,MAX in metres, e.g. 20,45"))?;
    let num = |t: &str| {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v > 0.0)
            .ok_or_else(|| format!("`{t}` is not a positive number of metres"))
    };
    let (lo, hi) = (num(lo)?, num(hi)?);
    if lo > hi {
        return Err(format!("MIN {lo} is larger than MAX {hi}"));
    }
    Ok((lo, hi))
}
