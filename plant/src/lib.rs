//! The plant: the lockstep clock and vehicle physics, the launcher of a run, the
//! recorder, and the user's offline tools. `main.rs` is only the command line.

pub mod bench;
pub mod compare;
pub mod dump;
pub mod export;
pub mod figures;
pub mod fleetgen;
pub mod metrics;
pub mod physics;
pub mod plot;
pub mod reader;
pub mod record;
pub mod run;
pub mod summary;
pub mod sweep;
pub mod sweep_plot;
