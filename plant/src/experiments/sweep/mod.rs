//! `plant sweep`: a grid of channel and fleet settings x seeds x policies, run in parallel (up
//! to the cores), every recording kept, one CSV row per run, and plots of the
//! safety and efficiency metrics against the varied settings.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result, anyhow};
use shared::faults::FaultPlan;
use shared::fleet::Fleet;
use shared::policy::Policy;

pub mod plot;
mod resume;

use crate::inspect::metrics::{self, Metrics};
use crate::launch::{BadArgument, RunOptions, Scenario, Stopped};

/// What a `--vary` key sets.
#[derive(Debug, Clone, PartialEq)]
pub enum Knob {
    /// A fault-plan setting (`loss.p`, `class.bsm.latency.fixed_ms`, ...).
    Fault(String),
    /// The share of automated cars in every flow (`cav_share`, the penetration rate).
    CavShare,
    /// A fleet setting (`vehicle.headway_coop_s`, `road.speed_limit_mps`,
    /// `flow.vehicles_per_hour`, `human.sigma`, ...: `Fleet::with_setting`).
    Fleet(String),
}

impl Knob {
    /// The key that names the fleet's penetration rate.
    pub const CAV_SHARE: &'static str = "cav_share";

    fn of_key(key: &str) -> Knob {
        match key {
            Knob::CAV_SHARE => Knob::CavShare,
            _ if Fleet::is_setting_key(key) => Knob::Fleet(key.to_string()),
            _ => Knob::Fault(key.to_string()),
        }
    }

    /// Set `value` on the run's fleet or fault plan.
    pub fn set(&self, value: f64, fleet: &mut Fleet, faults: &mut FaultPlan) -> Result<(), String> {
        match self {
            Knob::Fault(key) => faults.set(key, value).map_err(|e| e.to_string()),
            Knob::CavShare => fleet.set_cav_share(value).map_err(|e| e.to_string()),
            Knob::Fleet(key) => {
                *fleet = fleet.with_setting(key, value).map_err(|e| e.to_string())?;
                Ok(())
            }
        }
    }
}

/// One `--vary KEY=V1,V2,...`.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub key: String,
    pub knob: Knob,
    pub values: Vec<f64>,
}

impl Axis {
    /// Parse `KEY=V1,V2,...`; every value is tried on the scenario's fleet (for
    /// `cav_share` and the fleet settings) or fault plan (every other key).
    pub fn parse(arg: &str, scenario: &Scenario) -> Result<Axis, BadArgument> {
        let bad = |why: String| BadArgument(format!("--vary {arg}: {why}"));
        let (key, values) = arg
            .split_once('=')
            .ok_or_else(|| bad("expected KEY=V1,V2,...".into()))?;
        let values = values
            .split(',')
            .map(|v| {
                v.trim()
                    .parse::<f64>()
                    .map_err(|_| bad(format!("`{v}` is not a number")))
            })
            .collect::<Result<Vec<f64>, BadArgument>>()?;
        if values.is_empty() {
            return Err(bad("no values".into()));
        }
        let key = key.trim();
        let knob = Knob::of_key(key);
        for v in &values {
            knob.set(
                *v,
                &mut scenario.fleet.clone(),
                &mut scenario.faults.clone(),
            )
            .map_err(bad)?;
        }
        Ok(Axis {
            key: key.to_string(),
            knob,
            values,
        })
    }
}

/// One run of the grid.
#[derive(Debug, Clone)]
pub struct Job {
    pub index: usize,
    pub settings: Vec<(String, f64)>,
    pub seed: u64,
    pub policy: Policy,
}

/// Every combination of the axes' values, for every seed and policy, in a fixed order.
pub fn grid(axes: &[Axis], seeds: u64, policies: &[Policy]) -> Vec<Job> {
    let mut combos: Vec<Vec<(String, f64)>> = vec![Vec::new()];
    for axis in axes {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                axis.values.iter().map(move |v| {
                    let mut c = c.clone();
                    c.push((axis.key.clone(), *v));
                    c
                })
            })
            .collect();
    }
    let mut jobs = Vec::new();
    for settings in &combos {
        for policy in policies {
            for seed in 0..seeds {
                jobs.push(Job {
                    index: jobs.len(),
                    settings: settings.clone(),
                    seed,
                    policy: *policy,
                });
            }
        }
    }
    jobs
}

pub struct SweepOptions {
    /// The fleet and the fault plan the settings are varied on.
    pub scenario: Scenario,
    pub axes: Vec<Axis>,
    pub seeds: u64,
    pub policies: Vec<Policy>,
    pub step_s: f64,
    /// The limits of every run.
    pub limits: crate::launch::RunLimits,
    pub out_dir: PathBuf,
    pub workers: usize,
    pub show_progress: bool,
    /// Keep the runs an earlier sweep into `out_dir` finished with the same inputs
    /// (`plant sweep --resume`), and run only the others.
    pub resume: bool,
    /// Which runs' recordings stay once their metrics are read.
    pub keep: Keep,
}

/// Which recordings a sweep keeps (`--keep`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Keep {
    All,
    /// Runs with a collision, a red light run by an automated car, an unfinished trip
    /// or an automated car's gap below its d_safe.
    Failed,
    None,
}

impl Keep {
    fn keeps(self, metrics: &Metrics, d_safe_m: f64) -> bool {
        match self {
            Keep::All => true,
            Keep::None => false,
            Keep::Failed => {
                let t = &metrics.totals;
                t.safety_violations() > 0 || t.min_gap_m.is_some_and(|g| g < d_safe_m)
            }
        }
    }
}

/// The result of one run.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub job: Job,
    /// Where its recording is (absolute), or `None` when `--keep` removed it.
    pub recording: Option<PathBuf>,
    pub metrics: Metrics,
    /// Run by this sweep, or kept from an earlier one (`--resume`).
    pub provenance: Provenance,
}

/// Where an outcome of a sweep comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Provenance {
    /// Run by this sweep.
    Ran,
    /// Kept from an earlier sweep into the same folder, made by this build.
    Kept,
    /// Kept, made by another build of the emulator (its manifest says which): the
    /// same inputs, but the code may have changed since.
    KeptFromAnotherBuild,
}

fn recording_name(stem: &str, job: &Job) -> String {
    let mut name = format!("{stem}-{}", job.policy);
    for (k, v) in &job.settings {
        let _ = write!(name, "-{}={v}", k.replace('.', "_"));
    }
    let _ = write!(name, "-seed{}.mcap", job.seed);
    name
}

/// Run the whole grid. Runs are independent OS-process groups with their own
/// iceoryx2 domains, `workers` at a time.
pub fn sweep(opts: &SweepOptions) -> Result<Vec<Outcome>> {
    std::fs::create_dir_all(&opts.out_dir)
        .with_context(|| format!("creating {}", opts.out_dir.display()))?;
    let jobs = grid(&opts.axes, opts.seeds, &opts.policies);
    let progress = opts.show_progress.then(|| {
        let pb = indicatif::ProgressBar::new(jobs.len() as u64);
        pb.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} runs, ETA {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        pb
    });
    let mut results: Vec<Option<Result<Outcome>>> = (0..jobs.len()).map(|_| None).collect();
    let mut to_run = Vec::new();
    for job in jobs {
        let index = job.index;
        match opts
            .resume
            .then(|| resume::finished_run(opts, &job))
            .flatten()
        {
            Some(kept) => {
                results[index] = Some(Ok(kept));
                if let Some(pb) = &progress {
                    pb.inc(1);
                }
            }
            None => to_run.push(job),
        }
    }
    let queue = Mutex::new(to_run.into_iter());
    let results = Mutex::new(results);
    // One flag for every run, registered before the first: a signal that comes while
    // a run is starting stops it too, and no worker starts another.
    let signal = crate::launch::stop_signal()?;
    std::thread::scope(|scope| {
        for _ in 0..opts.workers.max(1) {
            scope.spawn(|| {
                while let Some(job) = queue.lock().ok().and_then(|mut q| q.next()) {
                    if signal.load(std::sync::atomic::Ordering::Relaxed) != 0 {
                        break;
                    }
                    let index = job.index;
                    let outcome = run_job(opts, job, &signal);
                    let stop = matches!(&outcome, Err(e) if e.is::<Stopped>());
                    if let Ok(mut r) = results.lock() {
                        r[index] = Some(outcome);
                    }
                    if let Some(pb) = &progress {
                        pb.inc(1);
                    }
                    if stop {
                        break;
                    }
                }
            });
        }
    });
    if let Some(pb) = progress {
        pb.finish_and_clear();
    }
    let results = results
        .into_inner()
        .map_err(|_| anyhow!("a sweep worker panicked"))?;
    // A run not started because of a signal is stopped by it, as a run it reached is.
    let sig = signal.load(std::sync::atomic::Ordering::Relaxed) as i32;
    results
        .into_iter()
        .map(|r| {
            r.unwrap_or_else(|| match sig {
                0 => Err(anyhow!("run not done (stopped)")),
                sig => Err(Stopped::Signalled(sig).into()),
            })
        })
        .collect()
}

/// The d_safe a failed run's gap is judged by: the smallest any car of the fleet has.
fn run_fleet_d_safe_m(fleet: &Fleet) -> f64 {
    fleet
        .cars
        .iter()
        .map(|c| &c.params)
        .chain(fleet.flows.iter().map(|f| &f.params))
        .map(|p| p.d_safe_m)
        .fold(fleet.defaults.d_safe_m, f64::min)
}

/// The fleet and fault plan of one job: the scenario's, with the job's settings.
fn job_inputs(opts: &SweepOptions, job: &Job) -> Result<(Fleet, FaultPlan)> {
    let mut faults = opts.scenario.faults.clone();
    let mut fleet = opts.scenario.fleet.clone();
    for (axis, (_, v)) in opts.axes.iter().zip(&job.settings) {
        axis.knob
            .set(*v, &mut fleet, &mut faults)
            .map_err(|e| anyhow!("{}={v}: {e}", axis.key))?;
    }
    Ok((fleet, faults))
}

fn job_recording(opts: &SweepOptions, job: &Job) -> PathBuf {
    opts.out_dir.join(recording_name(&opts.scenario.stem, job))
}

fn run_job(
    opts: &SweepOptions,
    job: Job,
    signal: &std::sync::Arc<std::sync::atomic::AtomicUsize>,
) -> Result<Outcome> {
    let (fleet, faults) = job_inputs(opts, &job)?;
    let d_safe_m = run_fleet_d_safe_m(&fleet);
    let out = job_recording(opts, &job);
    let settings: Vec<String> = job
        .settings
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    let mut run = RunOptions::of_scenario(&opts.scenario, job.policy, out);
    run.faults = faults;
    run.fleet = fleet;
    run.faults_source = format!(
        "{} with {}",
        opts.scenario.faults_source,
        settings.join(" ")
    );
    run.seed = job.seed;
    run.step_s = opts.step_s;
    run.stop_signal = Some(std::sync::Arc::clone(signal));
    opts.limits.apply(&mut run);
    let r = crate::launch::run(run)
        .with_context(|| format!("run {} ({})", job.index, settings.join(" ")))?;
    // A run that could not finish is a result of the grid (its metrics say how many
    // trips ended); one stopped from outside or by a dead process ends the sweep.
    match r.ending.stopped() {
        None | Some(Stopped::Unfinished { .. }) => {}
        Some(stopped) => return Err(stopped.into()),
    }
    let metrics = metrics::from_file(&r.recording)?;
    let recording = if opts.keep.keeps(&metrics, d_safe_m) {
        Some(std::path::absolute(&r.recording).unwrap_or(r.recording))
    } else {
        for file in [&r.recording, &r.manifest] {
            std::fs::remove_file(file).with_context(|| format!("removing {}", file.display()))?;
        }
        None
    };
    Ok(Outcome {
        job,
        recording,
        metrics,
        provenance: Provenance::Ran,
    })
}

/// What a whole sweep left: its runs, `results.csv`, the plots, and the safety
/// figures over all runs.
pub struct SweepReport {
    pub outcomes: Vec<Outcome>,
    pub csv: PathBuf,
    pub plots: Vec<PathBuf>,
    pub collisions: u32,
    pub red_light_violations: u32,
    /// Red lights run by human drivers (`cv`, `hv`), counted apart.
    pub human_red_light_violations: u32,
    pub unfinished_trips: u32,
    /// The smallest gap of any run (m; infinite if no car ever had one ahead).
    pub min_gap_m: f64,
}

/// Run the grid, then write `results.csv` and the plots into the output folder.
pub fn sweep_and_report(opts: &SweepOptions) -> Result<SweepReport> {
    let outcomes = sweep(opts)?;
    let csv = csv_path(&opts.out_dir);
    std::fs::write(&csv, results_csv(&opts.axes, &outcomes))
        .with_context(|| format!("writing {}", csv.display()))?;
    let corridor = opts.scenario.fleet.is_corridor();
    let plots = plot::plot_sweep(&opts.axes, &outcomes, &opts.out_dir, corridor)
        .context("plotting the sweep")?;
    let sum = |f: fn(&crate::inspect::metrics::Totals) -> u32| {
        outcomes.iter().map(|o| f(&o.metrics.totals)).sum::<u32>()
    };
    let collisions = sum(|t| t.collisions);
    let red_light_violations = sum(|t| t.red_light_violations);
    let human_red_light_violations = sum(|t| t.human_red_light_violations);
    let unfinished_trips = sum(|t| t.unfinished);
    let min_gap_m = outcomes
        .iter()
        .filter_map(|o| o.metrics.totals.min_gap_m)
        .fold(f64::INFINITY, f64::min);
    Ok(SweepReport {
        outcomes,
        csv,
        plots,
        collisions,
        red_light_violations,
        human_red_light_violations,
        unfinished_trips,
        min_gap_m,
    })
}

/// `results.csv`: one row per run, its settings, seed, policy and metrics.
pub fn results_csv(axes: &[Axis], outcomes: &[Outcome]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let header = axes.iter().map(|a| a.key.as_str()).chain([
        "policy",
        "seed",
        "crossed_first_green",
        "collisions",
        "red_light_violations",
        "min_gap_m",
        "energy_kj",
        "co2_g",
        "tractive_energy_kj",
        "max_speed_mps",
        "delivery_ratio",
        "latency_mean_ms",
        "latency_p99_ms",
        "finished",
        "human_red_light_violations",
        "human_min_gap_m",
        "travel_time_s",
        "delay_s",
        "stops_per_car",
        "fuel_g_per_km",
        "co2_g_per_km",
        "throughput_veh_per_h",
        "delayed_entries",
        "recording",
    ]);
    // Writing into a Vec cannot fail.
    let _ = w.write_record(header);
    for o in outcomes {
        let t = &o.metrics.totals;
        let c = &o.metrics.channel;
        let k = &o.metrics.corridor.totals;
        let row = o.job.settings.iter().map(|(_, v)| v.to_string()).chain([
            o.job.policy.to_string(),
            o.job.seed.to_string(),
            t.crossed_first_green.to_string(),
            t.collisions.to_string(),
            t.red_light_violations.to_string(),
            t.min_gap_m.map_or(String::new(), |g| format!("{g:.3}")),
            format!("{:.3}", t.energy_kj),
            format!("{:.3}", t.co2_g),
            format!("{:.3}", t.tractive_energy_kj),
            format!("{:.4}", t.max_speed_mps),
            format!("{:.5}", c.delivery_ratio),
            format!("{:.3}", c.latency_ms.mean),
            format!("{:.3}", c.latency_ms.p99),
            t.finished.to_string(),
            t.human_red_light_violations.to_string(),
            t.human_min_gap_m
                .map_or(String::new(), |g| format!("{g:.3}")),
            format!("{:.3}", k.travel_time_s),
            format!("{:.3}", k.delay_s),
            format!("{:.4}", k.stops_per_car),
            format!("{:.3}", k.fuel_g_per_km),
            format!("{:.3}", k.co2_g_per_km),
            format!("{:.2}", k.throughput_veh_per_h),
            k.delayed_entries.to_string(),
            o.recording
                .as_ref()
                .map_or(String::new(), |p| p.display().to_string()),
        ]);
        let _ = w.write_record(row);
    }
    String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
}

/// Where `results.csv` goes.
pub fn csv_path(dir: &Path) -> PathBuf {
    dir.join("results.csv")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_is_the_product_of_axes_seeds_and_policies() {
        let axes = vec![
            Axis {
                key: "loss.p".into(),
                knob: Knob::Fault("loss.p".into()),
                values: vec![0.0, 0.1, 0.3],
            },
            Axis {
                key: "latency.fixed_ms".into(),
                knob: Knob::Fault("latency.fixed_ms".into()),
                values: vec![20.0, 100.0],
            },
        ];
        let jobs = grid(&axes, 5, &[Policy::Coop]);
        assert_eq!(jobs.len(), 3 * 2 * 5);
        assert_eq!(
            jobs[0].settings,
            vec![("loss.p".into(), 0.0), ("latency.fixed_ms".into(), 20.0)]
        );
        assert_eq!(jobs[5].settings[1].1, 100.0);
        assert!(jobs.iter().enumerate().all(|(i, j)| j.index == i));
    }

    #[test]
    fn recording_names_carry_the_settings() {
        let job = Job {
            index: 0,
            settings: vec![("loss.p".into(), 0.3)],
            seed: 2,
            policy: Policy::Coop,
        };
        assert_eq!(
            recording_name("paper", &job),
            "paper-coop-loss_p=0.3-seed2.mcap"
        );
    }
}
