//! The plant: the lockstep clock and the world's physics, the launcher of a run, the
//! recording, and the user's offline tools. The binary's command line (`main.rs`,
//! `cli/`) only turns arguments into calls of what is here.
//!
//! Rooms, each a folder:
//! - [`launch`]: a live run: the child processes, the lockstep loop, the manifest.
//! - [`world`]: the plant's physics and its referee (crossings, red lights, collisions).
//! - [`recording`]: the MCAP format (topics, metadata, schemas), its writer and reader.
//! - [`live`]: `plant run --live`: the recording's topics served to Foxglove as written.
//! - [`inspect`]: offline tools on a recording (summary, dump, metrics, export, diff).
//! - [`figures`]: the time-distance diagram and the sweep plots, one drawing style.
//! - [`experiments`]: many runs: `compare`, `sweep`, `bench`, generated fleets.
//!
//! Architecture invariant: the rooms import each other in one direction only:
//! `world` <- `recording` <- `live` <- `launch`, `recording` <- {`inspect`,
//! `figures`}, and {`launch`, `inspect`, `figures`} <- `experiments`. An
//! offline tool (`inspect`, `figures`) reads a recording and nothing else; it never
//! reaches into a live run.

/// A command-line value that is wrong (`--step 0.03`, `--seeds 0`, `--topic 'a[b'`):
/// the user's input, like an invalid fleet file. Every room may return it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct BadArgument(pub String);

pub mod experiments;
pub mod figures;
pub mod inspect;
pub mod launch;
pub mod live;
pub mod recording;
pub mod world;
