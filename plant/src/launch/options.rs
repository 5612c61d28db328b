//! What a run is asked to do: the scenario (fleet and fault plan, with where each came
//! from), the policy, the seed, the step and the run's switches, each checked before
//! any process starts.

use std::path::{Path, PathBuf};

use shared::faults::FaultPlan;
use shared::fleet::Fleet;
use shared::input::InputError;
use shared::policy::Policy;

use crate::BadArgument;

/// What the plant does when a child process dies during the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NodeFailure {
    /// Record it, stop the run cleanly, finish the recording; exit code 1.
    #[default]
    Abort,
    /// Record it and go on: a dead car's brakes are held until it stands (the plant
    /// drives it), the others hear its radio fall silent; a dead RSU's SPaT and plans
    /// stop, and the cars degrade as they do when the RSU is down.
    Continue,
}

impl NodeFailure {
    /// Its name in the `node_failed` event.
    pub fn name(self) -> &'static str {
        match self {
            NodeFailure::Abort => "abort",
            NodeFailure::Continue => "continue",
        }
    }
}

/// The fleet and the fault plan of a run, validated, with where each came from and
/// the stem for output names.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub fleet: Fleet,
    /// The fleet file as the user named it, or "built-in paper fleet".
    pub fleet_source: String,
    /// Output names start with it: the fleet file's stem, or `paper`.
    pub stem: String,
    /// The channel's fault plan (ideal without a file).
    pub faults: FaultPlan,
    pub faults_source: String,
    /// The fault plan file's stem, in output names (`None`: the ideal channel).
    pub faults_stem: Option<String>,
}

impl Scenario {
    /// The paper's fleet on the ideal channel.
    pub fn paper() -> Self {
        Self::of_fleet(Fleet::paper(), "built-in paper fleet", "paper")
    }

    /// `fleet` on the ideal channel.
    pub fn of_fleet(fleet: Fleet, source: &str, stem: &str) -> Self {
        Self {
            fleet,
            fleet_source: source.into(),
            stem: stem.into(),
            faults: FaultPlan::ideal(),
            faults_source: "ideal channel".into(),
            faults_stem: None,
        }
    }

    /// Read and check the fleet file (the paper's fleet without one) and the fault
    /// plan (the ideal channel without one), the plan against the fleet's cars.
    pub fn load(fleet: Option<&Path>, faults: Option<&Path>) -> Result<Self, InputError> {
        let mut s = match fleet {
            Some(p) => Self::of_fleet(
                Fleet::from_file(p)?,
                &p.display().to_string(),
                &p.file_stem()
                    .map_or_else(|| "fleet".into(), |s| s.to_string_lossy()),
            ),
            None => Self::paper(),
        };
        if let Some(p) = faults {
            let plan = FaultPlan::from_file(p)?;
            let ids: Vec<u32> = s.fleet.cars.iter().map(|c| c.id).collect();
            plan.check_cars(&ids, &p.display().to_string())?;
            s.faults = plan;
            s.faults_source = p.display().to_string();
            s.faults_stem = p.file_stem().map(|s| s.to_string_lossy().into_owned());
        }
        Ok(s)
    }

    /// The name outputs of one run start with: fleet, policy, fault plan (if any),
    /// seed (`paper-coop-urban-seed0`), so that runs of one fleet under different
    /// faults never share a file.
    pub fn output_stem(&self, policy: Policy, seed: u64) -> String {
        match &self.faults_stem {
            Some(f) => format!("{}-{policy}-{f}-seed{seed}", self.stem),
            None => format!("{}-{policy}-seed{seed}", self.stem),
        }
    }
}

/// Outputs a command is about to write must not exist unless `--force` says to
/// replace them: a result is never replaced silently. Checked before anything starts
/// (exit 2), naming the first that exists.
pub fn check_fresh(paths: &[PathBuf], force: bool) -> Result<(), BadArgument> {
    match paths.iter().find(|p| p.exists()) {
        Some(p) if !force => Err(BadArgument(format!(
            "{} exists: pass --force to replace it, or choose another name",
            p.display()
        ))),
        _ => Ok(()),
    }
}

/// Whether a recording can be written at `out`, checked before anything starts: not a
/// folder, and its folder a folder or creatable (the nearest part of the path that
/// exists is a folder). A run that would fail at its first write fails here, exit 2.
pub fn check_out_file(out: &Path) -> Result<(), BadArgument> {
    if out.is_dir() {
        return Err(BadArgument(format!(
            "--out {}: is a folder; give the recording's file name",
            out.display()
        )));
    }
    check_folder_path(out.parent(), &format!("--out {}", out.display()))
}

/// Whether a folder of outputs (`compare --out-dir`, `sweep --out`) can be made at
/// `dir`: it is one, or the nearest part of the path that exists is one.
pub fn check_out_dir(dir: &Path, flag: &str) -> Result<(), BadArgument> {
    check_folder_path(Some(dir), &format!("{flag} {}", dir.display()))
}

fn check_folder_path(dir: Option<&Path>, what: &str) -> Result<(), BadArgument> {
    let mut at = dir.filter(|d| !d.as_os_str().is_empty());
    while let Some(d) = at {
        if d.exists() {
            return if d.is_dir() {
                Ok(())
            } else {
                Err(BadArgument(format!(
                    "{what}: {} is a file, not a folder",
                    d.display()
                )))
            };
        }
        at = d.parent().filter(|p| !p.as_os_str().is_empty());
    }
    Ok(())
}

/// The plant step must divide the 0.1 s BSM/SPaT period (everyone sends on the same
/// ticks) and be no longer.
pub fn check_step(step_s: f64) -> Result<(), BadArgument> {
    if !(step_s.is_finite() && step_s > 0.0 && step_s <= 0.1) {
        return Err(BadArgument(format!(
            "--step {step_s}: must be in (0, 0.1] seconds"
        )));
    }
    let per_period = 0.1 / step_s;
    if (per_period - per_period.round()).abs() > 1e-6 {
        return Err(BadArgument(format!(
            "--step {step_s}: must divide the 0.1 s BSM/SPaT period (e.g. 0.01, 0.02, 0.05)"
        )));
    }
    Ok(())
}

/// A run's duration, if given, is a positive number of seconds.
pub fn check_duration(duration_s: Option<f64>) -> Result<(), BadArgument> {
    match duration_s {
        Some(d) if !(d.is_finite() && d > 0.0) => Err(BadArgument(format!(
            "--duration {d}: must be a positive number of seconds"
        ))),
        _ => Ok(()),
    }
}

/// Longest sim time a run may take by default when no `--duration` is given and some
/// car never finishes its trip (`--max-sim-s` sets it).
pub const DEFAULT_MAX_SIM_S: f64 = 600.0;

/// Default `--startup-timeout-s`: the paper fleet starts in well under a second;
/// a 256-car fleet took about 75 s on this machine's 2 cores and needs it raised.
pub const DEFAULT_STARTUP_TIMEOUT_S: f64 = 30.0;
/// Default `--answer-timeout-s`.
pub const DEFAULT_ANSWER_TIMEOUT_S: f64 = 10.0;

/// The sim-time limit is a positive number of seconds.
pub fn check_max_sim_s(max_sim_s: f64) -> Result<(), BadArgument> {
    check_seconds("--max-sim-s", max_sim_s)
}

/// A limit given in seconds (`flag` names it) is a positive, finite number, at most
/// a day (a `Duration` of it must exist).
pub fn check_seconds(flag: &str, s: f64) -> Result<(), BadArgument> {
    if s.is_finite() && s > 0.0 && s <= 86_400.0 {
        Ok(())
    } else {
        Err(BadArgument(format!(
            "{flag} {s}: must be a positive number of seconds, at most 86400"
        )))
    }
}

/// `--realtime F`: a positive, finite factor of sim time over wall time.
pub fn check_realtime(f: Option<f64>) -> Result<(), BadArgument> {
    match f {
        Some(f) if !(f.is_finite() && f > 0.0) => Err(BadArgument(format!(
            "--realtime {f}: must be a positive factor of sim time over wall time (1: real time)"
        ))),
        _ => Ok(()),
    }
}

/// The limits a user sets on a run (`--max-sim-s`, `--startup-timeout-s`,
/// `--answer-timeout-s`), the same for `run`, `compare` and `sweep`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunLimits {
    pub max_sim_s: f64,
    pub startup_timeout_s: f64,
    pub answer_timeout_s: f64,
}

impl Default for RunLimits {
    fn default() -> Self {
        Self {
            max_sim_s: DEFAULT_MAX_SIM_S,
            startup_timeout_s: DEFAULT_STARTUP_TIMEOUT_S,
            answer_timeout_s: DEFAULT_ANSWER_TIMEOUT_S,
        }
    }
}

impl RunLimits {
    /// Each limit a positive number of seconds, at most a day.
    pub fn check(&self) -> Result<(), BadArgument> {
        check_max_sim_s(self.max_sim_s)?;
        check_seconds("--startup-timeout-s", self.startup_timeout_s)?;
        check_seconds("--answer-timeout-s", self.answer_timeout_s)
    }

    pub fn apply(&self, run: &mut RunOptions) {
        run.max_sim_s = self.max_sim_s;
        run.startup_timeout_s = self.startup_timeout_s;
        run.answer_timeout_s = self.answer_timeout_s;
    }
}

/// Deceleration the plant holds on a car whose process died (m/s^2; the plant's
/// bounds on deceleration and jerk apply).
pub const HALT_DECEL_MPS2: f64 = 3.0;

/// Everything `launch::run` needs.
pub struct RunOptions {
    pub fleet: Fleet,
    pub fleet_source: String,
    /// The channel's fault plan (ideal without `--faults`).
    pub faults: FaultPlan,
    pub faults_source: String,
    pub policy: Policy,
    pub seed: u64,
    pub step_s: f64,
    pub duration_s: Option<f64>,
    /// Without `duration_s`, the run stops here, and an unfinished trip then makes
    /// it [`super::Ending::Unfinished`].
    pub max_sim_s: f64,
    pub out: PathBuf,
    pub show_progress: bool,
    pub on_node_failure: NodeFailure,
    /// How long start-up may take until every process has its ports (`--startup-timeout-s`).
    pub startup_timeout_s: f64,
    /// How long a live child may leave a tick unanswered before it counts as hung
    /// (`--answer-timeout-s`).
    pub answer_timeout_s: f64,
    /// Benchmarks: `record` false runs without a recording; `bare` runs the lockstep
    /// barrier alone (children answer every tick at once, no physics, no channel).
    pub record: bool,
    pub bare: bool,
    /// Write the scene topics (`recording::scene`: Foxglove's 3D view of the run).
    pub scene: bool,
    /// The lockstep barrier's event mechanism (`plant bench` measures both).
    pub wake: transport::WakeKind,
    /// Where SIGINT and SIGTERM are seen (the signal's number once one came). None:
    /// the run registers its own; a sweep gives all its runs one, registered before
    /// the first, so that a signal during a run's start-up is not missed.
    pub stop_signal: Option<std::sync::Arc<std::sync::atomic::AtomicUsize>>,
    /// Keep the wall time of every tick in `RunResult::tick_wall_s` (benchmarks; 8
    /// bytes a tick, so off for ordinary runs, whose memory must stay flat).
    pub time_ticks: bool,
    /// `--live ADDR`: serve the recording's topics over the Foxglove WebSocket
    /// protocol while the run records them (`crate::live`).
    pub live: Option<std::net::SocketAddr>,
    /// `--realtime F`: hold sim time to F x wall time (None: as fast as it goes).
    pub realtime: Option<f64>,
}

impl RunOptions {
    /// A normal run of `fleet` on the ideal channel, recorded to `out`.
    pub fn new(fleet: Fleet, policy: Policy, out: PathBuf) -> Self {
        Self::of_scenario(&Scenario::of_fleet(fleet, "", ""), policy, out)
    }

    /// A normal run of `scenario` recorded to `out` (seed 0, the 10 ms step, no
    /// duration limit, no progress bar; set the fields to change them).
    pub fn of_scenario(scenario: &Scenario, policy: Policy, out: PathBuf) -> Self {
        Self {
            fleet: scenario.fleet.clone(),
            fleet_source: scenario.fleet_source.clone(),
            faults: scenario.faults.clone(),
            faults_source: scenario.faults_source.clone(),
            policy,
            seed: 0,
            step_s: 0.01,
            duration_s: None,
            max_sim_s: DEFAULT_MAX_SIM_S,
            out,
            show_progress: false,
            on_node_failure: NodeFailure::Abort,
            startup_timeout_s: DEFAULT_STARTUP_TIMEOUT_S,
            answer_timeout_s: DEFAULT_ANSWER_TIMEOUT_S,
            record: true,
            bare: false,
            scene: true,
            wake: transport::WakeKind::default(),
            stop_signal: None,
            time_ticks: false,
            live: None,
            realtime: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_must_divide_the_bsm_period() {
        assert!(check_step(0.01).is_ok());
        assert!(check_step(0.05).is_ok());
        assert!(check_step(0.03).is_err());
        assert!(check_step(0.0).is_err());
        assert!(check_step(f64::NAN).is_err());
    }
}
