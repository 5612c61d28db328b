//! The command line: one file per subcommand, each turning its arguments into a call of
//! the library and the result into output. Nothing here decides anything about a run;
//! [`exit`] is the one place where an error becomes an exit code.

mod bench;
mod compare;
pub mod exit;
mod fleet;
mod inspect;
mod run;
mod sweep;

use clap::{Args, Parser, Subcommand};

/// The limits of a run, the same flags on `run`, `compare` and `sweep`.
#[derive(Args, Debug, Clone, Copy)]
pub struct LimitArgs {
    /// Without --duration, the longest sim time a run may take after its last car
    /// entered: a trip unfinished then is an error (exit 3, a trip_unfinished event
    /// per car).
    #[arg(long, default_value_t = plant::launch::DEFAULT_MAX_SIM_S)]
    pub max_sim_s: f64,
    /// How long start-up may take until every process has its ports (s).
    #[arg(long, default_value_t = plant::launch::DEFAULT_STARTUP_TIMEOUT_S)]
    pub startup_timeout_s: f64,
    /// How long a live process may leave a tick unanswered before it counts as hung (s).
    #[arg(long, default_value_t = plant::launch::DEFAULT_ANSWER_TIMEOUT_S)]
    pub answer_timeout_s: f64,
}

impl LimitArgs {
    /// The limits, checked (exit 2 for a bad one).
    pub fn limits(&self) -> Result<plant::launch::RunLimits, plant::BadArgument> {
        let l = plant::launch::RunLimits {
            max_sim_s: self.max_sim_s,
            startup_timeout_s: self.startup_timeout_s,
            answer_timeout_s: self.answer_timeout_s,
        };
        l.check()?;
        Ok(l)
    }
}

#[derive(Parser, Debug)]
#[command(
    name = "plant",
    version,
    about = "Zero-copy multi-process V2X emulator: plant, RSU and one process per vehicle over iceoryx2"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Run a scenario: the plant, the RSU and one process per vehicle.
    Run(run::RunArgs),
    /// Ego-EAD against Coop-EAD on one fleet: two real runs, the paper's tables side
    /// by side, and the time-distance diagrams of both (PNG and SVG next to the
    /// recordings).
    Compare(compare::CompareArgs),
    /// A grid of channel settings x seeds (x policies), in parallel, every recording
    /// kept, results.csv and plots of safety and efficiency against the settings.
    Sweep(sweep::SweepArgs),
    /// Benchmark: bare lockstep barrier against the full emulator (recording on and
    /// off) for several fleet sizes, side by side (BENCHMARKS.md).
    Bench(bench::BenchArgs),
    /// Offline tools on a recording.
    Inspect {
        #[command(subcommand)]
        what: inspect::Inspect,
    },
    /// Fleet files.
    Fleet {
        #[command(subcommand)]
        what: fleet::FleetCmd,
    },
}

/// Parse the command line (clap prints help and usage errors itself, exit 2).
pub fn parse() -> Cli {
    Cli::parse()
}

/// Carry out the command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Cmd::Run(a) => run::run(a),
        Cmd::Compare(a) => compare::compare(a),
        Cmd::Sweep(a) => sweep::sweep(a),
        Cmd::Bench(a) => bench::bench(a),
        Cmd::Inspect { what } => inspect::inspect(what),
        Cmd::Fleet { what } => fleet::fleet(what),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::policy::Policy;

    #[test]
    fn run_parses_with_defaults() {
        let cli = Cli::try_parse_from(["plant", "run"]).expect("parses");
        match cli.command {
            Cmd::Run(a) => {
                assert!(a.fleet.is_none());
                assert_eq!(a.policy, Policy::Coop);
                assert_eq!(a.step, 0.01);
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
                what: inspect::Inspect::Metrics { json: true, .. }
            }
        ));
    }

    #[test]
    fn compare_plot_and_fleet_gen_parse() {
        let cli =
            Cli::try_parse_from(["plant", "compare", "f.toml", "--seed", "3"]).expect("parses");
        assert!(matches!(
            cli.command,
            Cmd::Compare(compare::CompareArgs { seed: 3, .. })
        ));
        let cli = Cli::try_parse_from(["plant", "inspect", "plot", "x.mcap"]).expect("parses");
        assert!(matches!(
            cli.command,
            Cmd::Inspect {
                what: inspect::Inspect::Plot { .. }
            }
        ));
        let cli = Cli::try_parse_from([
            "plant", "fleet", "gen", "--cars", "40", "--lanes", "3", "--seed", "7",
        ])
        .expect("parses");
        assert!(matches!(
            cli.command,
            Cmd::Fleet {
                what: fleet::FleetCmd::Gen(fleet::GenArgs {
                    cars: 40,
                    lanes: Some(3),
                    seed: 7,
                    ..
                })
            }
        ));
        let cli = Cli::try_parse_from(["plant", "run", "--policy", "coop"]).expect("parses");
        assert!(matches!(
            cli.command,
            Cmd::Run(run::RunArgs {
                policy: Policy::Coop,
                ..
            })
        ));
    }

    #[test]
    fn an_unknown_policy_is_refused_by_the_parser() {
        let e = Cli::try_parse_from(["plant", "run", "--policy", "greedy"]).unwrap_err();
        assert!(e.to_string().contains("unknown policy `greedy`"), "{e}");
    }
}
