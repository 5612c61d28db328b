//! The one crate that touches iceoryx2: the run's domain (prefix and root path), the
//! services of a run with limits sized from the fleet, and the clean-up of what a run
//! leaves in `/dev/shm`.
//!
//! The plant *creates* every service before it spawns anyone; the children only
//! *open* (iceoryx2 fixes a service's limits at creation, and its defaults of 2
//! publishers, 8 subscribers and 20 nodes break a fleet).
//!
//! Lockstep services of a run (names inside the run's domain):
//!
//! | service            | pattern | publishers / notifiers | subscribers / listeners |
//! |--------------------|---------|------------------------|-------------------------|
//! | `tick`             | pub-sub + event | plant          | RSU, every vehicle      |
//! | `done`             | event   | RSU, every vehicle (event id = slot) | plant     |
//! | `sensed/<id>`      | pub-sub | plant                  | vehicle `<id>`          |
//! | `bsm`              | pub-sub | every vehicle          | plant                   |
//! | `air`              | pub-sub, a slice a tick | plant (the BSMs of a tick, relayed) | RSU, every vehicle |
//! | `spat`, `map`      | pub-sub | RSU                    | every vehicle, plant    |
//! | `cmd`              | pub-sub | every vehicle          | plant                   |
//! | `plan`             | pub-sub | RSU (one entry per car) | every vehicle, plant   |
//! | `decisions`        | pub-sub | RSU, every vehicle (their channel's decisions) | plant |
//!
//! The broadcast services (`bsm`, `spat`, `map`, `plan`) carry a [`TxMeta`] user
//! header: the sender's true antenna position, for the receivers' channel.
//!
//! BSMs reach the other cars through the plant, which stands for the radio medium:
//! every car publishes its BSM to the plant alone, and the plant, which reads them all
//! for the recording anyway, publishes the tick's BSMs as one `air` sample that every
//! receiver reads. Each receiver's channel still decides each BSM in it. Direct
//! broadcast would cost N publishes into N queues and N receives per car, N^2 in all,
//! on every BSM tick; the relay costs 2N, and a BSM sent in tick k still reaches
//! everyone at k + 1.

pub mod alloc_count;

use std::fmt::Debug;
use std::path::{Path as StdPath, PathBuf};
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use shared::msg::{AirBsm, Bsm, Command, Decision, Map, PlanEntry, Sensed, Spat, Tick, TxMeta};

pub type Pub<T, H = ()> = Publisher<ipc::Service, T, H>;
pub type Sub<T, H = ()> = Subscriber<ipc::Service, T, H>;
/// A broadcast service: the payload travels with the radio's [`TxMeta`] header.
pub type Air<T> = PubSubFactory<ipc::Service, T, TxMeta>;
pub type IpcNode = Node<ipc::Service>;
pub use iceoryx2::prelude::EventId;

/// Where the shared-memory files of every run live.
pub const SHM_DIR: &str = "/dev/shm";

/// Transport failures, one variant per operation, each naming what it worked on.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("iceoryx2 configuration for run {run_id}: {detail}")]
    Config { run_id: String, detail: String },
    #[error("creating iceoryx2 node {node}: {detail}")]
    NodeCreation { node: String, detail: String },
    #[error("{op} service {service}: {detail}")]
    Service {
        op: &'static str,
        service: String,
        detail: String,
    },
    #[error("creating a {port} port on {service}: {detail}")]
    PortCreation {
        port: &'static str,
        service: String,
        detail: String,
    },
    #[error("sending on {service}: {detail}")]
    Send { service: String, detail: String },
    #[error("receiving on {service}: {detail}")]
    Receive { service: String, detail: String },
    #[error("event on {service}: {detail}")]
    Event { service: String, detail: String },
    #[error("start-up barrier: after {waited_s:.1} s still waiting for {missing}")]
    Barrier { waited_s: f64, missing: String },
    #[error("the plant (pid {plant_pid}) is gone before this process started")]
    Orphaned { plant_pid: u32 },
    #[error("setting the parent-death signal: {0}")]
    DeathSignal(#[source] std::io::Error),
}

fn detail(e: impl Debug) -> String {
    format!("{e:?}")
}

mod barrier;
mod domain;
mod lockstep;
mod ports;
mod services;

pub use barrier::*;
pub use domain::*;
pub use lockstep::*;
pub use ports::*;
pub use services::*;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::services::pubsub;
    use shared::msg::{Bsm, Spat, TxMeta};

    /// The plant's pid is read back from the run ids it makes (`p<pid>`, and
    /// `p<pid>r<n>` in a sweep), and nothing else passes for one.
    #[test]
    fn a_run_id_names_its_launcher() {
        assert_eq!(launcher_pid("p4242"), Some(4242));
        assert_eq!(launcher_pid("p4242r17"), Some(4242));
        for bad in ["", "p", "pr3", "x4242", "t4242wrongsize"] {
            assert_eq!(launcher_pid(bad), None, "{bad}");
        }
        // A child whose run id names another process as its plant does not start.
        assert!(matches!(
            die_with_the_plant("p1"),
            Err(TransportError::Orphaned { plant_pid: 1 })
        ));
    }

    /// A message of the wrong size (or type) never reaches a receiver: iceoryx2 checks
    /// the payload's type name, size and alignment when a port opens a service, so a
    /// process that would publish something else than the service's type cannot even
    /// open it. Real iceoryx2 shared memory, one process.
    #[test]
    fn a_service_refuses_a_port_of_another_payload_type() {
        let run_id = format!("t{}wrongsize", std::process::id());
        let domain = Domain::new(&run_id).unwrap();
        let node = domain.node("wrongsize").unwrap();
        let made = pubsub::<Bsm, TxMeta>(&node, "bsm", Role::Creator, 2, 2, 4);
        assert!(made.is_ok(), "{:?}", made.err());
        let same = pubsub::<Bsm, TxMeta>(&node, "bsm", Role::Opener, 2, 2, 4);
        assert!(same.is_ok(), "{:?}", same.err());
        let other = pubsub::<Spat, TxMeta>(&node, "bsm", Role::Opener, 2, 2, 4);
        assert!(
            matches!(other, Err(TransportError::Service { op: "opening", .. })),
            "{other:?}"
        );
        let smaller = pubsub::<[u8; 8], TxMeta>(&node, "bsm", Role::Opener, 2, 2, 4);
        assert!(smaller.is_err());
        drop((made, same, node));
        remove_domain_files(&run_id);
    }
}
