//! The plant: the lockstep clock and the world's physics, the launcher of a run, the
//! recording, and the user's offline tools. The binary's command line (`main.rs`,
//! `cli/`) only turns arguments into calls of what is here.
//!
//! Rooms, each a folder:
//! - [`launch`]: a live run: the child processes, the lockstep loop, the manifest.
//! - [`world`]: the plant's physics and its referee (crossings, red lights, collisions).
//! - [`recording`]: the MCAP format (topics, metadata, schemas), its writer and reader.
//! - [`inspect`]: offline tools on a recording (summary, dump, metrics, export, diff).
//! - [`figures`]: the time-distance diagram and the sweep plots, one drawing style.
//! - [`experiments`]: many runs: `compare`, `sweep`, `bench`, generated fleets.
//!
//! Architecture invariant: `recording`, `inspect` and `figures` never use `launch`;
//! an offline tool reads a recording and nothing else.

pub mod experiments;
pub mod figures;
pub mod inspect;
pub mod launch;
pub mod recording;
pub mod world;
