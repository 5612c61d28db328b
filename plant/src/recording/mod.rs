//! The recording: one MCAP file per run. The writer (fed by the lockstep loop) and the
//! reader (used by every offline tool) are the two sides of one format.

pub mod reader;
pub mod tally;
pub mod writer;
