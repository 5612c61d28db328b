//! `plant compare`: Ego-EAD against Coop-EAD on one scenario, as two real runs, each
//! with its time-distance diagram, and the paper's tables side by side
//! ([`crate::inspect::compare`]).

use std::path::PathBuf;

use anyhow::{Context, Result};
use shared::policy::Policy;

use crate::inspect::compare::Comparison;
use crate::inspect::metrics;
use crate::launch::{RunOptions, Scenario};

pub struct CompareOptions {
    pub scenario: Scenario,
    pub seed: u64,
    pub step_s: f64,
    /// The limits of each run.
    pub limits: crate::launch::RunLimits,
    /// Folder for the two recordings and their diagrams.
    pub out_dir: PathBuf,
    pub show_progress: bool,
}

/// One policy's run: its recording and its diagram.
#[derive(Debug, Clone)]
pub struct PolicyRun {
    pub policy: Policy,
    pub recording: PathBuf,
    pub png: PathBuf,
    pub svg: PathBuf,
}

/// Every file [`compare`] writes: per policy its recording, the recording's
/// manifest and the diagram's PNG and SVG.
pub fn outputs(opts: &CompareOptions) -> Vec<PathBuf> {
    Policy::ALL
        .iter()
        .flat_map(|&policy| {
            let stem = opts
                .out_dir
                .join(opts.scenario.output_stem(policy, opts.seed));
            let [recording, png, svg] = ["mcap", "png", "svg"]
                .map(|ext| PathBuf::from(format!("{}.{ext}", stem.display())));
            let manifest = crate::recording::writer::manifest_path(&recording);
            [recording, manifest, png, svg]
        })
        .collect()
}

/// Run Ego-EAD, then Coop-EAD; `started` is told before each run, `finished` after
/// it with its recording and diagram. A run stopped by a signal or a dead process is
/// a [`crate::launch::Stopped`] error.
pub fn compare(
    opts: &CompareOptions,
    mut started: impl FnMut(Policy),
    mut finished: impl FnMut(&PolicyRun),
) -> Result<Comparison> {
    let s = &opts.scenario;
    let mut metrics = Vec::with_capacity(2);
    for policy in Policy::ALL {
        let out = opts
            .out_dir
            .join(format!("{}.mcap", s.output_stem(policy, opts.seed)));
        started(policy);
        let mut run = RunOptions::of_scenario(s, policy, out);
        run.seed = opts.seed;
        run.step_s = opts.step_s;
        opts.limits.apply(&mut run);
        run.show_progress = opts.show_progress;
        let r = crate::launch::run(run)?;
        if let Some(stopped) = r.ending.stopped() {
            return Err(stopped.into());
        }
        let m = metrics::from_file(&r.recording)?;
        let title = format!(
            "{}: {} ({}), seed {}",
            policy.title(),
            s.stem,
            s.fleet_source,
            opts.seed
        );
        let (png, svg) = crate::figures::time_distance::time_distance(
            &r.recording,
            &r.recording.with_extension(""),
            &title,
            &Default::default(),
        )
        .context("drawing the time-distance diagram")?;
        finished(&PolicyRun {
            policy,
            recording: r.recording,
            png,
            svg,
        });
        metrics.push(m);
    }
    let coop = metrics.pop().context("two runs")?;
    let ego = metrics.pop().context("two runs")?;
    Ok(Comparison::new(ego, coop))
}
