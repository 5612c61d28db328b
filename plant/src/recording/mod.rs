//! The recording: one MCAP file per run. The writer (fed by the lockstep loop) and the
//! reader (used by every offline tool) are the two sides of one format; the scene
//! topics (`scene`, in Foxglove's schemas, `foxglove`) are made in the writer's thread.

pub mod foxglove;
pub mod reader;
pub mod scene;
pub mod tally;
pub mod tap;
mod totals;
pub mod writer;
