//! `plant`: the one command users type (DESIGN.md, "The user's commands").

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use plant::launch::{Ending, RunOptions};
use shared::faults::FaultPlan;
use shared::fleet::Fleet;

/// Counts heap allocations per thread, to check the lockstep loop allocates nothing
/// per tick (`shared::alloc_count`).
#[global_allocator]
static ALLOC: shared::alloc_count::CountingAlloc = shared::alloc_count::CountingAlloc;

#[derive(Parser, Debug)]
#[command(
    name = "plant",
    version,
    about = "Zero-copy multi-process V2X emulator: plant, RSU and one process per vehicle over iceoryx2"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Policy {
    /// Ego-EAD baseline: every car plans alone from SPaT.
    Ego,
    /// Coop-EAD: the RSU plans clusters, the cars form them over V2V.
    Coop,
}

impl Policy {
    fn name(self) -> &'static str {
        match self {
            Policy::Ego => "ego",
            Policy::Coop => "coop",
        }
    }
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Run a scenario: the plant, the RSU and one process per vehicle.
    Run {
        /// Fleet file (TOML). Without it, the paper's fleet (fleets/paper.toml) is used.
        fleet: Option<PathBuf>,
        #[arg(long, value_enum, default_value_t = Policy::Coop)]
        policy: Policy,
        /// Fault plan (TOML): DSRC range, latency, loss, scheduled faults.
        #[arg(long)]
        faults: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Recording to write (default: recordings/<fleet>-<policy>-seed<N>.mcap).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Plant step in seconds: it must divide the 0.1 s BSM/SPaT period.
        #[arg(long, default_value_t = 0.01)]
        step: f64,
        /// Stop after this much sim time even if some trip has not ended.
        #[arg(long)]
        duration: Option<f64>,
        /// Print nothing while running (no progress bar).
        #[arg(long)]
        quiet: bool,
        /// When a car or the RSU process dies: stop the run (exit 1, recording
        /// finished), or go on with the dead car braked to a stop and its radio silent.
        #[arg(long, value_enum, default_value_t = OnNodeFailure::Abort)]
        on_node_failure: OnNodeFailure,
    },
    /// Ego-EAD against Coop-EAD on one fleet: two real runs, the paper's tables side
    /// by side, and the time-distance diagrams of both (PNG and SVG next to the
    /// recordings).
    Compare {
        /// Fleet file (TOML). Without it, the paper's fleet.
        fleet: Option<PathBuf>,
        /// Fault plan (TOML), the same for both runs.
        #[arg(long)]
        faults: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Folder for the two recordings and the diagrams.
        #[arg(long, default_value = "recordings")]
        out_dir: PathBuf,
        #[arg(long, default_value_t = 0.01)]
        step: f64,
        /// Also print the comparison as one JSON object.
        #[arg(long)]
        json: bool,
        #[arg(long)]
        quiet: bool,
    },
    /// A grid of channel settings x seeds (x policies), in parallel, every recording
    /// kept, results.csv and plots of safety and efficiency against the settings.
    Sweep {
        /// Fleet file (TOML). Without it, the paper's fleet.
        fleet: Option<PathBuf>,
        /// Fault plan (TOML) the settings are varied on.
        #[arg(long)]
        faults: Option<PathBuf>,
        /// KEY=V1,V2,...: a fault-plan setting and its values (repeatable: a grid).
        #[arg(long, required = true)]
        vary: Vec<String>,
        /// Seeds 0..K for every setting.
        #[arg(long, default_value_t = 1)]
        seeds: u64,
        /// Which policies to run (both: two runs per setting and seed).
        #[arg(long, value_enum, default_value_t = SweepPolicy::Coop)]
        policy: SweepPolicy,
        /// Folder for the recordings, results.csv and the plots.
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 0.01)]
        step: f64,
        /// Runs at once (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        #[arg(long)]
        quiet: bool,
    },
    /// Benchmark: bare lockstep barrier against the full emulator (recording on and
    /// off) for several fleet sizes, side by side (BENCHMARKS.md).
    Bench {
        /// Fleet sizes: 16 is the paper fleet, others are generated on 4 lanes.
        #[arg(long, value_delimiter = ',', default_values_t = vec![16usize, 64, 256])]
        cars: Vec<usize>,
        #[arg(long, default_value_t = 3)]
        reps: usize,
        /// Sim time per run (s).
        #[arg(long, default_value_t = 20.0)]
        sim_s: f64,
        /// Policy of the full runs.
        #[arg(long, value_enum, default_value_t = Policy::Coop)]
        policy: Policy,
    },
    /// Offline tools on a recording.
    Inspect {
        #[command(subcommand)]
        what: Inspect,
    },
    /// Fleet files.
    Fleet {
        #[command(subcommand)]
        what: FleetCmd,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum OnNodeFailure {
    Abort,
    Continue,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum SweepPolicy {
    Ego,
    Coop,
    Both,
}

#[derive(Subcommand, Debug)]
enum FleetCmd {
    /// Write a generated fleet (deterministic in the seed) to a TOML file.
    Gen {
        #[arg(long, default_value_t = 40)]
        cars: usize,
        #[arg(long, default_value_t = 3)]
        lanes: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Signal plan: red, green and yellow durations in seconds.
        #[arg(long, default_value_t = 30.0)]
        red: f64,
        #[arg(long, default_value_t = 15.0)]
        green: f64,
        #[arg(long, default_value_t = 3.0)]
        yellow: f64,
        /// Distance (m, front to front) between consecutive cars of a lane, drawn
        /// uniformly from MIN,MAX. Gaps of kilometres spread arrivals over an hour
        /// (the soak benchmark).
        #[arg(long, value_name = "MIN,MAX", default_value = "20,45", value_parser = parse_gap)]
        gap_m: (f64, f64),
        /// Where to write it (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[derive(Subcommand, Debug)]
enum Inspect {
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
    /// acceleration, controller mode), plus our per-trip fuel and CO2 as JSON.
    Export {
        file: PathBuf,
        /// Folder to write `car_<id>.csv` and `emissions.json` into.
        #[arg(long)]
        csv: PathBuf,
    },
    /// The time-distance diagram (Fig. 9/10 style) of a recording, as PNG and SVG.
    Plot {
        file: PathBuf,
        /// Output path without extension (default: the recording's, next to it).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// Exit 2: the user's input is wrong.
fn bad_input(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(2)
}

fn failure(e: anyhow::Error) -> ExitCode {
    eprintln!("error: {e:#}");
    ExitCode::from(1)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Cmd::Run {
            fleet,
            policy,
            faults,
            seed,
            out,
            step,
            duration,
            quiet,
            on_node_failure,
        } => run(
            fleet,
            policy,
            faults,
            seed,
            out,
            step,
            duration,
            quiet,
            match on_node_failure {
                OnNodeFailure::Abort => plant::launch::NodeFailure::Abort,
                OnNodeFailure::Continue => plant::launch::NodeFailure::Continue,
            },
        ),
        Cmd::Compare {
            fleet,
            faults,
            seed,
            out_dir,
            step,
            json,
            quiet,
        } => compare(fleet, faults, seed, &out_dir, step, json, quiet),
        Cmd::Sweep {
            fleet,
            faults,
            vary,
            seeds,
            policy,
            out,
            step,
            jobs,
            quiet,
        } => sweep(SweepArgs {
            fleet,
            faults,
            vary,
            seeds,
            policy,
            out,
            step,
            jobs,
            quiet,
        }),
        Cmd::Bench {
            cars,
            reps,
            sim_s,
            policy,
        } => {
            if cars.is_empty() || cars.contains(&0) || reps == 0 || sim_s <= 0.0 {
                return bad_input("bench: --cars must list sizes > 0, --reps > 0, --sim-s > 0");
            }
            let opts = plant::experiments::bench::BenchOptions {
                cars,
                reps,
                sim_s,
                policy: policy.name().into(),
            };
            match plant::experiments::bench::bench(&opts, |what| eprintln!("bench: {what}")) {
                Ok(report) => {
                    print!("{report}");
                    ExitCode::SUCCESS
                }
                Err(e) => failure(e),
            }
        }
        Cmd::Inspect { what } => match what {
            Inspect::Metrics { file, json } => inspect_metrics(&file, json),
            Inspect::Summary { file, json } => inspect_summary(&file, json),
            Inspect::Dump {
                file,
                topics,
                car,
                from,
                to,
            } => inspect_dump(
                &file,
                plant::inspect::dump::Filter {
                    topics,
                    car,
                    from_s: from,
                    to_s: to,
                },
            ),
            Inspect::Diff { a, b, json } => inspect_diff(&a, &b, json),
            Inspect::Plot { file, out } => inspect_plot(&file, out),
            Inspect::Export { file, csv } => inspect_export(&file, &csv),
        },
        Cmd::Fleet {
            what:
                FleetCmd::Gen {
                    cars,
                    lanes,
                    seed,
                    red,
                    green,
                    yellow,
                    gap_m,
                    out,
                },
        } => fleet_gen(
            plant::experiments::fleetgen::GenOptions {
                cars,
                lanes,
                seed,
                red_s: red,
                green_s: green,
                yellow_s: yellow,
                gap_m,
            },
            out,
        ),
    }
}

/// The fleet, where it came from, and the stem for output names.
fn load_fleet(path: Option<&Path>) -> Result<(Fleet, String, String), shared::fleet::FleetError> {
    match path {
        Some(p) => Ok((
            Fleet::from_file(p)?,
            p.display().to_string(),
            p.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "fleet".into()),
        )),
        None => Ok((
            Fleet::paper(),
            "built-in paper fleet".into(),
            "paper".into(),
        )),
    }
}

/// The fault plan (ideal without a file) and where it came from, checked against the
/// fleet's cars.
fn load_faults(path: Option<&Path>, fleet: &Fleet) -> Result<(FaultPlan, String), String> {
    let Some(p) = path else {
        return Ok((FaultPlan::ideal(), "ideal channel".into()));
    };
    let plan = FaultPlan::from_file(p).map_err(|e| e.to_string())?;
    let ids: Vec<u32> = fleet.cars.iter().map(|c| c.id).collect();
    plan.check_cars(&ids, &p.display().to_string())
        .map_err(|e| e.to_string())?;
    Ok((plan, p.display().to_string()))
}

fn check_step(step: f64) -> Result<(), String> {
    if !(step.is_finite() && step > 0.0 && step <= 0.1) {
        return Err(format!("--step {step}: must be in (0, 0.1] seconds"));
    }
    let per_period = 0.1 / step;
    if (per_period - per_period.round()).abs() > 1e-6 {
        return Err(format!(
            "--step {step}: must divide the 0.1 s BSM/SPaT period (e.g. 0.01, 0.02, 0.05)"
        ));
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn run(
    fleet_path: Option<PathBuf>,
    policy: Policy,
    faults_path: Option<PathBuf>,
    seed: u64,
    out: Option<PathBuf>,
    step: f64,
    duration: Option<f64>,
    quiet: bool,
    on_node_failure: plant::launch::NodeFailure,
) -> ExitCode {
    if let Err(e) = check_step(step) {
        return bad_input(e);
    }
    if let Some(d) = duration.filter(|d| !(d.is_finite() && *d > 0.0)) {
        return bad_input(format!(
            "--duration {d}: must be a positive number of seconds"
        ));
    }
    let (fleet, source, stem) = match &fleet_path {
        Some(p) => match Fleet::from_file(p) {
            Ok(f) => (
                f,
                p.display().to_string(),
                p.file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "fleet".into()),
            ),
            Err(e) => return bad_input(e),
        },
        None => (
            Fleet::paper(),
            "built-in paper fleet".into(),
            "paper".into(),
        ),
    };
    let (faults, faults_source) = match load_faults(faults_path.as_deref(), &fleet) {
        Ok(f) => f,
        Err(e) => return bad_input(e),
    };
    let out = out.unwrap_or_else(|| {
        Path::new("recordings").join(format!("{stem}-{}-seed{seed}.mcap", policy.name()))
    });
    let result = plant::launch::run(RunOptions {
        fleet,
        fleet_source: source,
        faults,
        faults_source,
        policy: policy.name().into(),
        seed,
        step_s: step,
        duration_s: duration,
        out,
        show_progress: !quiet,
        on_node_failure,
        record: true,
        bare: false,
        time_ticks: false,
    });
    match result {
        Ok(r) => {
            match plant::inspect::metrics::from_file(&r.recording) {
                Ok(m) => print!("{}", plant::inspect::metrics::table(&m)),
                Err(e) => return failure(e.context("computing the run's metrics")),
            }
            println!("recording: {}", r.recording.display());
            println!("processes: {}", r.manifest.display());
            match r.ending {
                Ending::Complete => ExitCode::SUCCESS,
                Ending::Signalled(sig) => {
                    eprintln!(
                        "plant: stopped by signal {sig}; the recording is complete up to there"
                    );
                    ExitCode::from(128 + sig as u8)
                }
                Ending::NodeFailed => {
                    eprintln!(
                        "plant: a process of the run died (see the node_failed event); \
                         stopped, the recording is complete up to there"
                    );
                    ExitCode::from(1)
                }
            }
        }
        Err(e) => failure(e),
    }
}

fn compare(
    fleet_path: Option<PathBuf>,
    faults_path: Option<PathBuf>,
    seed: u64,
    out_dir: &Path,
    step: f64,
    json: bool,
    quiet: bool,
) -> ExitCode {
    if let Err(e) = check_step(step) {
        return bad_input(e);
    }
    let (fleet, source, stem) = match load_fleet(fleet_path.as_deref()) {
        Ok(f) => f,
        Err(e) => return bad_input(e),
    };
    let (faults, faults_source) = match load_faults(faults_path.as_deref(), &fleet) {
        Ok(f) => f,
        Err(e) => return bad_input(e),
    };
    let lanes = fleet.road.lanes.clone();
    let mut metrics = Vec::new();
    for policy in [Policy::Ego, Policy::Coop] {
        let out = out_dir.join(format!("{stem}-{}-seed{seed}.mcap", policy.name()));
        if !quiet {
            eprintln!("plant: running {} ...", policy.name());
        }
        let r = match plant::launch::run(RunOptions {
            fleet: fleet.clone(),
            fleet_source: source.clone(),
            faults: faults.clone(),
            faults_source: faults_source.clone(),
            policy: policy.name().into(),
            seed,
            step_s: step,
            duration_s: None,
            out,
            show_progress: !quiet,
            on_node_failure: Default::default(),
            record: true,
            bare: false,
            time_ticks: false,
        }) {
            Ok(r) => r,
            Err(e) => return failure(e),
        };
        if let Ending::Signalled(sig) = r.ending {
            eprintln!("plant: stopped by signal {sig}");
            return ExitCode::from(128 + sig as u8);
        }
        let m = match plant::inspect::metrics::from_file(&r.recording) {
            Ok(m) => m,
            Err(e) => return failure(e),
        };
        let title = format!(
            "{}: {} ({}), seed {seed}",
            match policy {
                Policy::Ego => "Ego-EAD",
                Policy::Coop => "Coop-EAD",
            },
            stem,
            source
        );
        let plot_stem = r.recording.with_extension("");
        match plant::figures::time_distance::time_distance(&r.recording, &plot_stem, &title) {
            Ok((png, svg)) => println!(
                "{}: {}  diagram: {} {}",
                policy.name(),
                r.recording.display(),
                png.display(),
                svg.display()
            ),
            Err(e) => return failure(e.context("drawing the time-distance diagram")),
        }
        metrics.push(m);
    }
    let coop = metrics.pop().expect("two runs");
    let ego = metrics.pop().expect("two runs");
    let cmp = plant::inspect::compare::Comparison::new(ego, coop);
    println!();
    print!("{}", cmp.report(&lanes));
    if json {
        match serde_json::to_string_pretty(&cmp) {
            Ok(s) => println!("{s}"),
            Err(e) => return failure(e.into()),
        }
    }
    ExitCode::SUCCESS
}

struct SweepArgs {
    fleet: Option<PathBuf>,
    faults: Option<PathBuf>,
    vary: Vec<String>,
    seeds: u64,
    policy: SweepPolicy,
    out: PathBuf,
    step: f64,
    jobs: Option<usize>,
    quiet: bool,
}

fn sweep(a: SweepArgs) -> ExitCode {
    if let Err(e) = check_step(a.step) {
        return bad_input(e);
    }
    if a.seeds == 0 {
        return bad_input("--seeds must be at least 1");
    }
    let (fleet, source, stem) = match load_fleet(a.fleet.as_deref()) {
        Ok(f) => f,
        Err(e) => return bad_input(e),
    };
    let (faults, faults_source) = match load_faults(a.faults.as_deref(), &fleet) {
        Ok(f) => f,
        Err(e) => return bad_input(e),
    };
    let axes = match a
        .vary
        .iter()
        .map(|v| plant::experiments::sweep::Axis::parse(v, &faults))
        .collect::<Result<Vec<_>, String>>()
    {
        Ok(axes) => axes,
        Err(e) => return bad_input(e),
    };
    let policies: Vec<String> = match a.policy {
        SweepPolicy::Ego => vec!["ego".into()],
        SweepPolicy::Coop => vec!["coop".into()],
        SweepPolicy::Both => vec!["ego".into(), "coop".into()],
    };
    let workers = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let opts = plant::experiments::sweep::SweepOptions {
        fleet,
        fleet_source: source,
        stem,
        faults,
        faults_source,
        axes: axes.clone(),
        seeds: a.seeds,
        policies,
        step_s: a.step,
        out_dir: a.out.clone(),
        workers,
        show_progress: !a.quiet,
    };
    let outcomes = match plant::experiments::sweep::sweep(&opts) {
        Ok(o) => o,
        Err(e) => return failure(e),
    };
    let csv = plant::experiments::sweep::results_csv(&axes, &outcomes);
    let csv_path = plant::experiments::sweep::csv_path(&a.out);
    if let Err(e) = std::fs::write(&csv_path, &csv) {
        return failure(anyhow::anyhow!("writing {}: {e}", csv_path.display()));
    }
    println!("{} runs; results: {}", outcomes.len(), csv_path.display());
    match plant::figures::sweep::plot_sweep(&axes, &outcomes, &a.out) {
        Ok(paths) => {
            for p in paths {
                println!("plot: {}", p.display());
            }
        }
        Err(e) => return failure(e.context("plotting the sweep")),
    }
    let collisions: u32 = outcomes.iter().map(|o| o.metrics.totals.collisions).sum();
    let min_gap = outcomes
        .iter()
        .filter_map(|o| o.metrics.totals.min_gap_m)
        .fold(f64::INFINITY, f64::min);
    println!("collisions over all runs: {collisions}, smallest gap: {min_gap:.2} m");
    ExitCode::SUCCESS
}

fn inspect_plot(file: &Path, out: Option<PathBuf>) -> ExitCode {
    if !file.is_file() {
        return bad_input(format!("{}: no such recording", file.display()));
    }
    let stem = out.unwrap_or_else(|| file.with_extension(""));
    let title = format!("{}", file.display());
    match plant::figures::time_distance::time_distance(file, &stem, &title) {
        Ok((png, svg)) => {
            println!("{}\n{}", png.display(), svg.display());
            ExitCode::SUCCESS
        }
        // The reader's errors name the file already, the figure's own ones do not:
        // name it once either way.
        Err(e) => {
            let text = format!("{e:#}");
            let name = file.display().to_string();
            if text.contains(&name) {
                bad_input(text)
            } else {
                bad_input(format!("{name}: {text}"))
            }
        }
    }
}

fn inspect_export(file: &Path, dir: &Path) -> ExitCode {
    if !file.is_file() {
        return bad_input(format!("{}: no such recording", file.display()));
    }
    match plant::inspect::export::export_csv(file, dir) {
        Ok(paths) => {
            for p in paths {
                println!("{}", p.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            // Missing or not MCAP: the user's input. The reader's error alone names the
            // file once, without the "exporting the recording" context naming it again.
            let unreadable = e
                .chain()
                .find_map(|c| c.downcast_ref::<plant::recording::reader::ReadError>())
                .map(ToString::to_string);
            match unreadable {
                Some(why) => bad_input(why),
                None => failure(e),
            }
        }
    }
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

fn fleet_gen(opts: plant::experiments::fleetgen::GenOptions, out: Option<PathBuf>) -> ExitCode {
    let text = match plant::experiments::fleetgen::generate(&opts)
        .and_then(|f| plant::experiments::fleetgen::to_toml(&f, &opts))
    {
        Ok(t) => t,
        Err(e) => return bad_input(format!("fleet gen: {e}")),
    };
    match out {
        Some(p) => match std::fs::write(&p, text) {
            Ok(()) => {
                eprintln!("wrote {}", p.display());
                ExitCode::SUCCESS
            }
            Err(e) => failure(anyhow::anyhow!("writing {}: {e}", p.display())),
        },
        None => {
            print!("{text}");
            ExitCode::SUCCESS
        }
    }
}

/// Exit code for an error reading a recording: 2 when the file is missing or not an
/// MCAP recording (the user's input), 1 otherwise.
fn read_failure(e: anyhow::Error) -> ExitCode {
    if e.chain().any(|c| {
        c.downcast_ref::<plant::recording::reader::ReadError>()
            .is_some()
    }) {
        bad_input(format!("{e:#}"))
    } else {
        failure(e)
    }
}

fn inspect_summary(file: &Path, json: bool) -> ExitCode {
    if !file.is_file() {
        return bad_input(format!("{}: no such recording", file.display()));
    }
    match plant::inspect::summary::summarize(file) {
        Ok(s) if json => match serde_json::to_string_pretty(&s) {
            Ok(t) => {
                println!("{t}");
                if let Some(w) = &s.warning {
                    eprintln!("{w}");
                }
                ExitCode::SUCCESS
            }
            Err(e) => failure(e.into()),
        },
        Ok(s) => {
            print!("{}", plant::inspect::summary::render(&s));
            ExitCode::SUCCESS
        }
        Err(e) => read_failure(e),
    }
}

fn inspect_dump(file: &Path, filter: plant::inspect::dump::Filter) -> ExitCode {
    if !file.is_file() {
        return bad_input(format!("{}: no such recording", file.display()));
    }
    if let (Some(a), Some(b)) = (filter.from_s, filter.to_s)
        && a > b
    {
        return bad_input(format!("--from {a} is after --to {b}"));
    }
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::with_capacity(1 << 16, stdout.lock());
    match plant::inspect::dump::dump(file, &filter, &mut out) {
        Ok(stats) => {
            if let Some(w) = stats.ending.warning(file) {
                eprintln!("{w}");
            }
            if stats.late > 0 {
                eprintln!(
                    "warning: {} messages were more than {} ms out of log-time order",
                    stats.late,
                    plant::inspect::dump::REORDER_NS / 1_000_000
                );
            }
            ExitCode::SUCCESS
        }
        // A closed pipe (`| head`) is not an error of ours.
        Err(e)
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) =>
        {
            ExitCode::SUCCESS
        }
        Err(e) => read_failure(e),
    }
}

fn inspect_diff(a: &Path, b: &Path, json: bool) -> ExitCode {
    for f in [a, b] {
        if !f.is_file() {
            return bad_input(format!("{}: no such recording", f.display()));
        }
    }
    let (ma, mb) = match (
        plant::inspect::metrics::from_file(a),
        plant::inspect::metrics::from_file(b),
    ) {
        (Ok(x), Ok(y)) => (x, y),
        (Err(e), _) | (_, Err(e)) => return read_failure(e),
    };
    for w in [&ma.recording_warning, &mb.recording_warning]
        .into_iter()
        .flatten()
    {
        eprintln!("{w}");
    }
    if json {
        let change = |x: f64, y: f64| plant::inspect::compare::change_pct(x, y);
        let body = serde_json::json!({
            "a": ma,
            "b": mb,
            "energy_change_pct": change(ma.totals.energy_kj, mb.totals.energy_kj),
            "co2_change_pct": change(ma.totals.co2_g, mb.totals.co2_g),
            "throughput_change_pct": change(
                ma.totals.crossed_first_green as f64,
                mb.totals.crossed_first_green as f64
            ),
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&body).unwrap_or_default()
        );
    } else {
        println!("A: {} ({}, seed {})", a.display(), ma.policy, ma.seed);
        println!("B: {} ({}, seed {})\n", b.display(), mb.policy, mb.seed);
        print!(
            "{}",
            plant::inspect::compare::side_by_side(&ma, &mb, "A", "B")
        );
    }
    ExitCode::SUCCESS
}

fn inspect_metrics(file: &Path, json: bool) -> ExitCode {
    if !file.is_file() {
        return bad_input(format!("{}: no such recording", file.display()));
    }
    let m = plant::inspect::metrics::from_file(file);
    if let Ok(Some(w)) = m.as_ref().map(|m| m.recording_warning.as_ref()) {
        eprintln!("{w}");
    }
    match m {
        Ok(m) if json => match serde_json::to_string_pretty(&m) {
            Ok(s) => {
                println!("{s}");
                ExitCode::SUCCESS
            }
            Err(e) => failure(e.into()),
        },
        Ok(m) => {
            print!("{}", plant::inspect::metrics::table(&m));
            ExitCode::SUCCESS
        }
        // Not a recording of ours (no MCAP, no run metadata): the user's input.
        Err(e) => bad_input(format!("{e:#}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_parses_with_defaults() {
        let cli = Cli::try_parse_from(["plant", "run"]).expect("parses");
        match cli.command {
            Cmd::Run {
                fleet,
                policy,
                step,
                ..
            } => {
                assert!(fleet.is_none());
                assert_eq!(policy, Policy::Coop);
                assert_eq!(step, 0.01);
            }
            _ => panic!("not run"),
        }
    }

    #[test]
    fn inspect_metrics_parses() {
        let cli = Cli::try_parse_from(["plant", "inspect", "metrics", "x.mcap", "--json"])
            .expect("parses");
        assert!(matches!(
            cli.command,
            Cmd::Inspect {
                what: Inspect::Metrics { json: true, .. }
            }
        ));
    }

    #[test]
    fn compare_plot_and_fleet_gen_parse() {
        let cli =
            Cli::try_parse_from(["plant", "compare", "f.toml", "--seed", "3"]).expect("parses");
        assert!(matches!(cli.command, Cmd::Compare { seed: 3, .. }));
        let cli = Cli::try_parse_from(["plant", "inspect", "plot", "x.mcap"]).expect("parses");
        assert!(matches!(
            cli.command,
            Cmd::Inspect {
                what: Inspect::Plot { .. }
            }
        ));
        let cli = Cli::try_parse_from([
            "plant", "fleet", "gen", "--cars", "40", "--lanes", "3", "--seed", "7",
        ])
        .expect("parses");
        assert!(matches!(
            cli.command,
            Cmd::Fleet {
                what: FleetCmd::Gen {
                    cars: 40,
                    lanes: 3,
                    seed: 7,
                    ..
                }
            }
        ));
        let cli = Cli::try_parse_from(["plant", "run", "--policy", "coop"]).expect("parses");
        assert!(matches!(
            cli.command,
            Cmd::Run {
                policy: Policy::Coop,
                ..
            }
        ));
    }

    #[test]
    fn step_must_divide_the_bsm_period() {
        assert!(check_step(0.01).is_ok());
        assert!(check_step(0.05).is_ok());
        assert!(check_step(0.03).is_err());
        assert!(check_step(0.0).is_err());
        assert!(check_step(f64::NAN).is_err());
    }
}
