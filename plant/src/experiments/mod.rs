//! Experiments: many runs of the emulator and what they add up to.

pub mod arterial_bench;
pub mod bench;
pub mod compare;
pub mod fleetgen;
pub mod startup_bench;
pub mod sweep;
