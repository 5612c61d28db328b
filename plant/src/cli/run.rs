//! `plant run`: one scenario, recorded, and its metrics table.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use plant::launch::{self, NodeFailure, RunOptions, Scenario};
use shared::policy::Policy;

#[derive(Args, Debug)]
pub struct RunArgs {
    /// Fleet file (TOML). Without it, the paper's fleet (fleets/paper.toml) is used.
    pub fleet: Option<PathBuf>,
    /// ego (Ego-EAD) or coop (Coop-EAD).
    #[arg(long, default_value_t = Policy::Coop)]
    pub policy: Policy,
    /// Fault plan (TOML): DSRC range, latency, loss, scheduled faults.
    #[arg(long)]
    pub faults: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Recording to write (default: recordings/<fleet>-<policy>[-<faults>]-seed<N>.mcap).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace the recording (and its manifest) if it exists.
    #[arg(long)]
    pub force: bool,
    /// Plant step in seconds: it must divide the 0.1 s BSM/SPaT period.
    #[arg(long, default_value_t = 0.01)]
    pub step: f64,
    /// Stop after this much sim time even if some trip has not ended.
    #[arg(long)]
    pub duration: Option<f64>,
    #[command(flatten)]
    pub limits: super::LimitArgs,
    /// Print nothing while running (no progress bar).
    #[arg(long)]
    pub quiet: bool,
    /// Print the run's metrics (as `inspect metrics --json`) with the recording's and
    /// the manifest's paths as one JSON object on stdout, and nothing else there.
    #[arg(long)]
    pub json: bool,
    /// When a car or the RSU process dies: stop the run (exit 1, recording
    /// finished), or go on with the dead car braked to a stop and its radio silent.
    #[arg(long, value_enum, default_value_t = OnNodeFailure::Abort)]
    pub on_node_failure: OnNodeFailure,
    /// How the lockstep wakes every process each tick: `socket` (iceoryx2's default
    /// event) or `semaphore` (a process-shared semaphore in shared memory, faster;
    /// experimental: a car entering a running corridor once hung on it). The
    /// recording is the same either way.
    #[arg(long, default_value_t = transport::WakeKind::Socket)]
    pub wake: transport::WakeKind,
    /// Leave out the scene topics (`/scene/*`, `/tf`, `/channel/delivery`: the run
    /// as Foxglove's 3D panel shows it). The other topics are the same either way.
    #[arg(long)]
    pub no_scene: bool,
    /// Serve the run to Foxglove while it runs (Foxglove WebSocket protocol, on
    /// loopback by default; port 0 picks a free port). The address goes to stderr,
    /// also with --quiet. The run never waits for a viewer; the recording is the
    /// same with or without it.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = plant::live::DEFAULT_ADDR)]
    pub live: Option<std::net::SocketAddr>,
    /// Hold sim time to F x wall time (1: real time), so a person can watch
    /// (default: as fast as it goes).
    #[arg(long, value_name = "F")]
    pub realtime: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OnNodeFailure {
    Abort,
    Continue,
}

pub fn run(a: RunArgs) -> Result<()> {
    launch::check_step(a.step)?;
    launch::check_duration(a.duration)?;
    launch::check_realtime(a.realtime)?;
    let limits = a.limits.limits()?;
    let scenario = Scenario::load(a.fleet.as_deref(), a.faults.as_deref())?;
    let out = a.out.unwrap_or_else(|| {
        Path::new("recordings").join(format!("{}.mcap", scenario.output_stem(a.policy, a.seed)))
    });
    launch::check_out_file(&out)?;
    let manifest = plant::recording::writer::manifest_path(&out);
    launch::check_fresh(&[out.clone(), manifest], a.force)?;
    let mut opts = RunOptions::of_scenario(&scenario, a.policy, out);
    opts.seed = a.seed;
    opts.wake = a.wake;
    opts.scene = !a.no_scene;
    opts.live = a.live;
    opts.realtime = a.realtime;
    opts.step_s = a.step;
    opts.duration_s = a.duration;
    limits.apply(&mut opts);
    opts.show_progress = !a.quiet;
    opts.on_node_failure = match a.on_node_failure {
        OnNodeFailure::Abort => NodeFailure::Abort,
        OnNodeFailure::Continue => NodeFailure::Continue,
    };
    let r = launch::run(opts)?;
    if !a.quiet {
        eprintln!(
            "plant: reading the metrics back from {} ...",
            r.recording.display()
        );
    }
    if let Some(l) = &r.live {
        eprintln!(
            "plant: live: {} client(s); {} messages queued for them, {} sent, {} dropped (a client's queue was full)",
            l.clients, l.queued, l.sent, l.dropped
        );
    }
    let m =
        plant::inspect::metrics::from_file(&r.recording).context("computing the run's metrics")?;
    if a.json {
        let out = serde_json::json!({
            "recording": r.recording.display().to_string(),
            "processes": r.manifest.display().to_string(),
            "metrics": m,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        print!("{}", plant::inspect::metrics::table(&m));
        println!("recording: {}", r.recording.display());
        println!("processes: {}", r.manifest.display());
    }
    match r.ending.stopped() {
        None => Ok(()),
        Some(stopped) => Err(stopped.into()),
    }
}
