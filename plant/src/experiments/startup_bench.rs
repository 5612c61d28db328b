//! `plant bench --startup`: how long a run takes from `plant run` to its first tick,
//! and from its stop tick until every process is reaped, for growing fleets
//! (BENCHMARKS.md, "Start-up and teardown"). Each run is the full emulator with the
//! recording off, stopped after a few ticks: what is measured is the launcher's
//! phases (`launch::Phases`), not the loop.

use std::fmt::Write as _;

use anyhow::{Context, Result};
use shared::fleet::Fleet;
use shared::policy::Policy;

use crate::experiments::bench::fleet_of;
use crate::launch::{Phases, RunOptions, run};

/// Sim time of each run: enough ticks for every process to answer a few.
const SIM_S: f64 = 0.1;

/// One run of `fleet`: its phases.
fn one(fleet: &Fleet, dir: &std::path::Path) -> Result<Phases> {
    let cars = fleet.cars.len();
    let mut o = RunOptions::new(fleet.clone(), Policy::Coop, dir.join("startup.mcap"));
    o.fleet_source = format!("bench: {cars} cars");
    o.duration_s = Some(SIM_S);
    o.record = false;
    // A thousand processes on two cores start in tens of seconds: give them room.
    o.startup_timeout_s = o.startup_timeout_s.max(cars as f64 * 0.3);
    Ok(run(o)?.phases)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Run the benchmark for every size in `cars`, `reps` times each (sizes
/// interleaved); the report as a Markdown table of medians.
pub fn bench(cars: &[usize], reps: usize, mut progress: impl FnMut(&str)) -> Result<String> {
    let dir = tempfile::tempdir().context("making a temporary folder")?;
    let fleets = cars
        .iter()
        .map(|&n| fleet_of(n))
        .collect::<Result<Vec<_>>>()?;
    let mut runs: Vec<Vec<Phases>> = vec![Vec::new(); cars.len()];
    for rep in 0..reps {
        for (i, (&n, fleet)) in cars.iter().zip(&fleets).enumerate() {
            progress(&format!("start-up, {n} cars ({}/{reps})", rep + 1));
            runs[i].push(one(fleet, dir.path()).with_context(|| format!("{n} cars"))?);
        }
    }
    let mut report = String::new();
    let _ = writeln!(
        report,
        "Start-up and teardown, full emulator, recording off, {reps} repetitions \
         (sizes interleaved), medians; wall seconds from `plant run`'s start:\n"
    );
    let _ = writeln!(
        report,
        "| cars | processes | services made (s) | processes started (s) | first tick (s) | per process to first tick (ms) | teardown (s) |"
    );
    let _ = writeln!(report, "|---|---|---|---|---|---|---|");
    for ((&n, r), fleet) in cars.iter().zip(&runs).zip(&fleets) {
        let col = |f: fn(&Phases) -> f64| median(r.iter().map(f).collect());
        let first = col(|p| p.first_tick_s);
        let processes = n + 1 + fleet.intersections.len();
        let _ = writeln!(
            report,
            "| {n} | {processes} | {:.2} | {:.2} | {first:.2} | {:.2} | {:.2} |",
            col(|p| p.services_s),
            col(|p| p.spawn_s),
            first * 1e3 / processes as f64,
            col(|p| p.teardown_s),
        );
    }
    Ok(report)
}
