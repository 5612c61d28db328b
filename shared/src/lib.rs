//! Everything that more than one process of the emulator must agree on: the messages
//! that cross process boundaries, the fleet file and its validation, the signal plan,
//! the transport layer over iceoryx2, and the pure maths the roles share (earliest
//! arrival, speed profiles, longitudinal dynamics, channel decisions).
//!
//! `shared` knows no process and runs no loop: the `plant`, `rsu` and `vehicle`
//! binaries are thin shells around what is here.

pub mod alloc_count;
pub mod arrival;
pub mod channel;
pub mod dynamics;
pub mod emissions;
pub mod faults;
pub mod fleet;
pub mod input;
pub mod msg;
pub mod policy;
pub mod profile;
pub mod radio;
pub mod signal;
pub mod transport;
pub mod xorshift;
