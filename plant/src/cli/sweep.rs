//! `plant sweep`: a grid of fault-plan settings x seeds x policies.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};
use plant::experiments::sweep::{Axis, Keep, Provenance, SweepOptions, sweep_and_report};
use plant::launch::{self, BadArgument, Scenario};
use shared::policy::Policy;

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// Fleet file (TOML). Without it, the paper's fleet.
    pub fleet: Option<PathBuf>,
    /// Fault plan (TOML) the settings are varied on.
    #[arg(long)]
    pub faults: Option<PathBuf>,
    /// KEY=V1,V2,...: a fault-plan setting (`loss.p`), a fleet setting
    /// (`vehicle.headway_coop_s`, `road.speed_limit_mps`, `flow.vehicles_per_hour`,
    /// `human.sigma`: every car's, flow's), or `cav_share` (every flow's share of
    /// automated cars), and its values (repeatable: a grid).
    #[arg(long, required = true)]
    pub vary: Vec<String>,
    /// Seeds 0..K for every setting.
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// Which policies to run (both: two runs per setting and seed).
    #[arg(long, value_enum, default_value_t = SweepPolicy::Coop)]
    pub policy: SweepPolicy,
    /// Folder for the recordings, results.csv and the plots.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 0.01)]
    pub step: f64,
    #[command(flatten)]
    pub limits: super::LimitArgs,
    /// Runs at once (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Which recordings to keep: all, those of failed runs (a collision, a red light
    /// run by an automated car, an unfinished trip, or a gap below d_safe), or none
    /// (results.csv and the plots still hold every run's metrics).
    #[arg(long, value_enum, default_value_t = Keep::All)]
    pub keep: Keep,
    /// Keep no recording, only the metrics (the same as `--keep none`).
    #[arg(long, conflicts_with = "keep")]
    pub no_record: bool,
    /// Keep the runs an earlier sweep into --out finished with the same inputs (fleet,
    /// fault plan, seed, policy, step, version) and run only the rest: a long sweep
    /// in parts, or again after it was stopped.
    #[arg(long)]
    pub resume: bool,
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SweepPolicy {
    Ego,
    Coop,
    Both,
}

pub fn sweep(a: SweepArgs) -> Result<()> {
    launch::check_step(a.step)?;
    launch::check_out_dir(&a.out, "--out")?;
    let limits = a.limits.limits()?;
    if a.seeds == 0 {
        return Err(BadArgument("--seeds must be at least 1".into()).into());
    }
    let scenario = Scenario::load(a.fleet.as_deref(), a.faults.as_deref())?;
    let axes = a
        .vary
        .iter()
        .map(|v| Axis::parse(v, &scenario))
        .collect::<Result<Vec<_>, _>>()?;
    let policies = match a.policy {
        SweepPolicy::Ego => vec![Policy::Ego],
        SweepPolicy::Coop => vec![Policy::Coop],
        SweepPolicy::Both => Policy::ALL.to_vec(),
    };
    let workers = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let report = sweep_and_report(&SweepOptions {
        scenario,
        axes,
        seeds: a.seeds,
        policies,
        step_s: a.step,
        limits,
        out_dir: a.out,
        workers,
        show_progress: !a.quiet,
        resume: a.resume,
        keep: if a.no_record { Keep::None } else { a.keep },
    })?;
    let count = |p: Provenance| report.outcomes.iter().filter(|o| o.provenance == p).count();
    let (kept, other) = (
        count(Provenance::Kept),
        count(Provenance::KeptFromAnotherBuild),
    );
    let kept_note = if a.resume {
        format!(" ({} kept from the earlier sweep)", kept + other)
    } else {
        String::new()
    };
    if other > 0 {
        eprintln!(
            "warning: {other} of the kept runs were made by another build of the emulator \
             (their manifests say which): same inputs, but if the controllers, the channel or \
             the physics changed since, sweep into a fresh --out to run them again"
        );
    }
    println!(
        "{} runs{kept_note}; results: {}",
        report.outcomes.len(),
        report.csv.display()
    );
    for p in &report.plots {
        println!("plot: {}", p.display());
    }
    println!(
        "over all runs: {} collisions, {} red-light violations (and {} by human drivers), {} \
         unfinished trips, smallest gap {:.2} m",
        report.collisions,
        report.red_light_violations,
        report.human_red_light_violations,
        report.unfinished_trips,
        report.min_gap_m
    );
    Ok(())
}
