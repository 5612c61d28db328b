//! Everything that more than one process of the emulator must agree on: the messages
//! that cross process boundaries, the policy, the fleet file and the fault plan with
//! their validation, the signal plan, and the pure maths the roles share (earliest
//! arrival, speed profiles, longitudinal dynamics, the channel's decisions, the
//! deterministic randomness).
//!
//! Architecture invariant: `shared` knows no process, runs no loop and reads no clock.
//! What touches iceoryx2, `/proc`, `/dev/shm` or the allocator is the `transport`
//! crate beside it (`shared/transport/`); the `plant`, `rsu` and `vehicle` binaries
//! are thin shells around both.

pub mod arrival;
pub mod braking;
pub mod channel;
pub mod driver;
pub mod dynamics;
pub mod emissions;
pub mod faults;
pub mod fleet;
pub mod input;
pub mod msg;
pub mod policy;
pub mod profile;
pub mod radio;
pub mod rng;
pub mod signal;
