//! `plant fleet`: fleet files.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use plant::experiments::fleetgen::{self, GenOptions};
use plant::launch::BadArgument;

#[derive(Subcommand, Debug)]
pub enum FleetCmd {
    /// Write a generated fleet (deterministic in the seed) to a TOML file.
    Gen(GenArgs),
}

#[derive(Args, Debug)]
pub struct GenArgs {
    #[arg(long, default_value_t = 40)]
    pub cars: usize,
    #[arg(long, default_value_t = 3)]
    pub lanes: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Signal plan: red, green and yellow durations in seconds.
    #[arg(long, default_value_t = 30.0)]
    pub red: f64,
    #[arg(long, default_value_t = 15.0)]
    pub green: f64,
    #[arg(long, default_value_t = 3.0)]
    pub yellow: f64,
    /// Distance (m, front to front) between consecutive cars of a lane, drawn
    /// uniformly from MIN,MAX. Gaps of kilometres spread arrivals over an hour
    /// (the soak benchmark).
    #[arg(long, value_name = "MIN,MAX", default_value = "20,45", value_parser = parse_gap)]
    pub gap_m: (f64, f64),
    /// Where to write it (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn fleet(what: FleetCmd) -> Result<()> {
    match what {
        FleetCmd::Gen(a) => generate(a),
    }
}

fn generate(a: GenArgs) -> Result<()> {
    let opts = GenOptions {
        cars: a.cars,
        lanes: a.lanes,
        seed: a.seed,
        red_s: a.red,
        green_s: a.green,
        yellow_s: a.yellow,
        gap_m: a.gap_m,
    };
    let text = fleetgen::generate(&opts)
        .and_then(|f| fleetgen::to_toml(&f, &opts))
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
