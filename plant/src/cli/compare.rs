//! `plant compare`: Ego-EAD against Coop-EAD, the paper's tables side by side.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use plant::experiments::compare::{CompareOptions, compare as run_both};
use plant::launch::{self, Scenario};

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Fleet file (TOML). Without it, the paper's fleet.
    pub fleet: Option<PathBuf>,
    /// Fault plan (TOML), the same for both runs.
    #[arg(long)]
    pub faults: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Folder for the two recordings and the diagrams.
    #[arg(long, default_value = "recordings")]
    pub out_dir: PathBuf,
    #[arg(long, default_value_t = 0.01)]
    pub step: f64,
    #[command(flatten)]
    pub limits: super::LimitArgs,
    /// Replace the recordings and diagrams of an earlier comparison.
    #[arg(long)]
    pub force: bool,
    /// Print the comparison as one JSON object on stdout, and nothing else there
    /// (the recordings written go to stderr).
    #[arg(long)]
    pub json: bool,
    #[arg(long)]
    pub quiet: bool,
}

pub fn compare(a: CompareArgs) -> Result<()> {
    launch::check_step(a.step)?;
    launch::check_out_dir(&a.out_dir, "--out-dir")?;
    let limits = a.limits.limits()?;
    let scenario = Scenario::load(a.fleet.as_deref(), a.faults.as_deref())?;
    let lanes = scenario.fleet.road.lanes.clone();
    let opts = CompareOptions {
        scenario,
        seed: a.seed,
        step_s: a.step,
        limits,
        out_dir: a.out_dir,
        show_progress: !a.quiet,
    };
    launch::check_fresh(&plant::experiments::compare::outputs(&opts), a.force)?;
    let cmp = run_both(
        &opts,
        |policy| {
            if !a.quiet {
                eprintln!("plant: running {policy} ...");
            }
        },
        |run| {
            let line = format!(
                "{}: {}  diagram: {} {}",
                run.policy,
                run.recording.display(),
                run.png.display(),
                run.svg.display()
            );
            if a.json {
                eprintln!("{line}");
            } else {
                println!("{line}");
            }
        },
    )?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&cmp)?);
    } else {
        println!();
        print!("{}", cmp.report(&lanes));
    }
    Ok(())
}
