//! `plant bench`: the bare barrier against the full emulator (BENCHMARKS.md).

use anyhow::Result;
use clap::Args;
use plant::experiments::bench::{BenchOptions, bench as run_bench};
use plant::experiments::{arterial_bench, startup_bench};
use plant::launch::BadArgument;
use shared::policy::Policy;

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Fleet sizes: 16 is the paper fleet, others are generated on 4 lanes [default:
    /// 16,64,256; with --startup 16,64,256,1000].
    #[arg(long, value_delimiter = ',')]
    pub cars: Option<Vec<usize>>,
    #[arg(long, default_value_t = 3)]
    pub reps: usize,
    /// Sim time per run (s).
    #[arg(long, default_value_t = 20.0)]
    pub sim_s: f64,
    /// Policy of the full runs: ego or coop.
    #[arg(long, default_value_t = Policy::Coop)]
    pub policy: Policy,
    /// Instead: the example arterial (fleets/arterial.toml) to its end under both
    /// policies, with its demand lasting `--demand-s`: speed, processes, memory.
    #[arg(long, conflicts_with_all = ["cars", "reps", "sim_s", "policy"])]
    pub arterial: bool,
    /// Instead: time from `plant run` to the first tick, and the teardown, for the
    /// fleet sizes of `--cars` (default 16, 64, 256, 1000), recording off.
    #[arg(long, conflicts_with_all = ["arterial", "sim_s", "policy"])]
    pub startup: bool,
    /// With `--arterial`: how long the demand lasts (s).
    #[arg(long, default_value_t = 1800.0, requires = "arterial")]
    pub demand_s: f64,
}

pub fn bench(a: BenchArgs) -> Result<()> {
    if a.arterial {
        if !(a.demand_s.is_finite() && a.demand_s > 0.0) {
            return Err(BadArgument("bench: --demand-s must be > 0".into()).into());
        }
        let report =
            arterial_bench::bench(a.demand_s, &Policy::ALL, |what| eprintln!("bench: {what}"))?;
        print!("{report}");
        return Ok(());
    }
    if a.startup {
        // Without --cars: up to the thousand processes a corridor reaches.
        let cars = a.cars.unwrap_or_else(|| vec![16, 64, 256, 1000]);
        if cars.is_empty() || cars.contains(&0) || a.reps == 0 {
            return Err(BadArgument("bench: --cars must list sizes > 0, --reps > 0".into()).into());
        }
        let report = startup_bench::bench(&cars, a.reps, |what| eprintln!("bench: {what}"))?;
        print!("{report}");
        return Ok(());
    }
    let cars = a.cars.unwrap_or_else(|| vec![16, 64, 256]);
    if cars.is_empty() || cars.contains(&0) || a.reps == 0 || a.sim_s <= 0.0 {
        return Err(BadArgument(
            "bench: --cars must list sizes > 0, --reps > 0, --sim-s > 0".into(),
        )
        .into());
    }
    let opts = BenchOptions {
        cars,
        reps: a.reps,
        sim_s: a.sim_s,
        policy: a.policy,
    };
    let report = run_bench(&opts, |what| eprintln!("bench: {what}"))?;
    print!("{report}");
    Ok(())
}
