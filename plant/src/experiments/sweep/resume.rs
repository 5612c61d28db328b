//! `plant sweep --resume`: a sweep of hours is done in parts. A run an earlier sweep
//! into the same folder finished, with the inputs this job would run, is kept; any
//! other job runs (and overwrites what was there).
//!
//! A run counts as finished when its manifest (`<recording>.run.json`, written after
//! the recording is closed, and removed before a recording is begun at its path)
//! stands beside it and every trip of it ended. The manifest names the build that
//! made it; a run of another build is kept too (a sweep of hours is not run again
//! for a change in its plots), and the sweep says how many were. Its inputs are what its run metadata
//! holds: the fleet with every flow's cars released, the fault plan, the policy, the
//! seed, the step and the plant's version. A run is a pure function of those
//! (recordings are byte-identical for equal inputs), so a kept run is the run this
//! sweep would have made.

use std::collections::BTreeMap;

use super::{Job, Outcome, Provenance, SweepOptions, job_inputs, job_recording};
use crate::inspect::metrics;
use crate::recording::{reader, writer};

/// The earlier run of `job`, if there is one to keep.
pub(super) fn finished_run(opts: &SweepOptions, job: &Job) -> Option<Outcome> {
    let recording = job_recording(opts, job);
    let manifest = std::fs::read_to_string(writer::manifest_path(&recording)).ok()?;
    let recorded = reader::run_metadata(&recording).ok()?;
    if recorded != expected_metadata(opts, job, &recorded)? {
        return None;
    }
    let metrics = metrics::from_file(&recording).ok()?;
    // An unfinished trip may be the limit's doing (`--max-sim-s`), and the limit is
    // not in the recording: such a run is run again.
    if metrics.totals.unfinished > 0 {
        return None;
    }
    let made_by = serde_json::from_str::<serde_json::Value>(&manifest)
        .ok()
        .and_then(|m| m.get("build")?.as_str().map(str::to_string));
    let provenance = match crate::launch::build_id() {
        Ok(this) if made_by.as_deref() == Some(this.as_str()) => Provenance::Kept,
        _ => Provenance::KeptFromAnotherBuild,
    };
    Some(Outcome {
        job: job.clone(),
        recording: Some(std::path::absolute(&recording).unwrap_or(recording)),
        metrics,
        provenance,
    })
}

/// The run metadata `job` would record: the recorded map with its inputs replaced by
/// this job's (its free-text sources are kept as recorded: they name files, which may
/// have moved).
fn expected_metadata(
    opts: &SweepOptions,
    job: &Job,
    recorded: &BTreeMap<String, String>,
) -> Option<BTreeMap<String, String>> {
    let (fleet, faults) = job_inputs(opts, job).ok()?;
    let mut expected = recorded.clone();
    let inputs = [
        (
            "fleet_toml",
            toml::to_string(&fleet.released(job.seed)).ok()?,
        ),
        ("faults_toml", toml::to_string(&faults).ok()?),
        ("policy", job.policy.name().to_string()),
        ("seed", job.seed.to_string()),
        ("step_s", opts.step_s.to_string()),
        ("version", env!("CARGO_PKG_VERSION").to_string()),
    ];
    for (key, value) in inputs {
        expected.insert(key.to_string(), value);
    }
    Some(expected)
}
