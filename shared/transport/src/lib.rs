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
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use shared::msg::{AirBsm, Bsm, Command, Decision, Map, PlanEntry, Sensed, Spat, Tick, TxMeta};

pub type Pub<T, H = ()> = Publisher<ipc::Service, T, H>;
pub type Sub<T, H = ()> = Subscriber<ipc::Service, T, H>;
/// A broadcast service: the payload travels with the radio's [`TxMeta`] header.
pub type Air<T> = PubSubFactory<ipc::Service, T, TxMeta>;
pub type IpcNode = Node<ipc::Service>;
/// An event port that wakes (a tick's `tick`, a child's `done`).
pub type Wake = Notifier<ipc::Service>;
/// An event port that waits to be woken.
pub type WakeListener = Listener<ipc::Service>;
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
}

fn detail(e: impl Debug) -> String {
    format!("{e:?}")
}

/// A run's private iceoryx2 domain: every file it makes starts with `prefix()` in
/// `/dev/shm`, and its root directory (static configs, node monitors, event sockets)
/// is `/dev/shm/<prefix>root/`, on tmpfs, so nothing of a run touches a real disk and
/// one `remove_domain_files` takes it all away.
#[derive(Debug, Clone)]
pub struct Domain {
    run_id: String,
    config: Config,
}

impl Domain {
    /// `run_id` must be short ASCII alphanumerics (the launcher uses `p<pid>`).
    pub fn new(run_id: &str) -> Result<Self, TransportError> {
        let cfg_err = |d: String| TransportError::Config {
            run_id: run_id.to_string(),
            detail: d,
        };
        if run_id.is_empty() || !run_id.chars().all(|c| c.is_ascii_alphanumeric()) {
            return Err(cfg_err("run id must be ASCII letters and digits".into()));
        }
        // iceoryx2 warns that no config file was loaded: we configure it in code, on
        // purpose. IOX2_LOG_LEVEL still raises it when debugging.
        set_log_level_from_env_or(LogLevel::Error);
        let mut config = Config::default();
        config.global.prefix =
            FileName::new(Self::prefix_of(run_id).as_bytes()).map_err(|e| cfg_err(detail(e)))?;
        let root = format!("{}/{}root/", SHM_DIR, Self::prefix_of(run_id));
        config
            .global
            .set_root_path(&Path::new(root.as_bytes()).map_err(|e| cfg_err(detail(e)))?);
        Ok(Self {
            run_id: run_id.to_string(),
            config,
        })
    }

    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    pub fn prefix_of(run_id: &str) -> String {
        format!("v2x_{run_id}_")
    }

    pub fn prefix(&self) -> String {
        Self::prefix_of(&self.run_id)
    }

    pub fn root_dir(&self) -> PathBuf {
        PathBuf::from(format!("{}/{}root", SHM_DIR, self.prefix()))
    }

    /// Our process owns signals (the plant's Ctrl-C handling, the children's parent
    /// watch), so iceoryx2 must not install its own handlers.
    pub fn node(&self, name: &str) -> Result<IpcNode, TransportError> {
        let err = |d: String| TransportError::NodeCreation {
            node: name.to_string(),
            detail: d,
        };
        let node_name = NodeName::new(name).map_err(|e| err(detail(e)))?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&self.config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| err(detail(e)))
    }
}

/// Remove every file and directory of the run `run_id` from `/dev/shm`. Call only when
/// none of the run's processes is alive. Returns how many entries it removed.
pub fn remove_domain_files(run_id: &str) -> usize {
    remove_with_prefix(&Domain::prefix_of(run_id))
}

/// Take group and other permissions off every file and folder of the run's domain in
/// `/dev/shm` (iceoryx2 makes its node counter world-writable and its folders
/// group-readable). Returns how many entries were changed.
pub fn restrict_domain_permissions(run_id: &str) -> usize {
    use std::os::unix::fs::PermissionsExt;
    fn tighten(path: &std::path::Path, changed: &mut usize) {
        let Ok(meta) = std::fs::symlink_metadata(path) else {
            return;
        };
        if meta.file_type().is_symlink() {
            return;
        }
        let mode = meta.permissions().mode();
        if mode & 0o077 != 0
            && std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode & 0o700)).is_ok()
        {
            *changed += 1;
        }
        if meta.is_dir()
            && let Ok(entries) = std::fs::read_dir(path)
        {
            for e in entries.flatten() {
                tighten(&e.path(), changed);
            }
        }
    }
    let prefix = Domain::prefix_of(run_id);
    let mut changed = 0;
    if let Ok(entries) = std::fs::read_dir(SHM_DIR) {
        for e in entries.flatten() {
            if e.file_name()
                .to_str()
                .is_some_and(|n| n.starts_with(&prefix))
            {
                tighten(&e.path(), &mut changed);
            }
        }
    }
    changed
}

/// Files a process creates from now on are its owner's alone (umask 077): what the
/// RSU and vehicle processes create is shared memory and nothing a user reads.
pub fn private_files_from_now_on() {
    // SAFETY: umask only sets the process's file-creation mask; it cannot fail.
    unsafe {
        libc::umask(0o077);
    }
}

fn remove_with_prefix(prefix: &str) -> usize {
    let Ok(entries) = std::fs::read_dir(SHM_DIR) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        if !name.starts_with(prefix) {
            continue;
        }
        let path = entry.path();
        let ok = if path.is_dir() {
            std::fs::remove_dir_all(&path).is_ok()
        } else {
            std::fs::remove_file(&path).is_ok()
        };
        removed += ok as usize;
    }
    removed
}

/// Run ids in `/dev/shm` whose launcher (`p<pid>...`) is no longer a live `plant`.
pub fn stale_run_ids() -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(SHM_DIR) else {
        return Vec::new();
    };
    let mut ids: Vec<String> = entries
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let rest = name.strip_prefix("v2x_")?;
            let run_id = rest.split('_').next()?.to_string();
            // `p<pid>` or `p<pid>r<n>` (several runs of one launcher, as in a sweep).
            let digits: String = run_id
                .strip_prefix('p')?
                .chars()
                .take_while(char::is_ascii_digit)
                .collect();
            let pid: u32 = digits.parse().ok()?;
            (!launcher_alive(pid)).then_some(run_id)
        })
        .collect();
    ids.sort();
    ids.dedup();
    ids
}

fn launcher_alive(pid: u32) -> bool {
    let comm = StdPath::new("/proc").join(pid.to_string()).join("comm");
    match std::fs::read_to_string(comm) {
        Ok(name) => name.trim() == "plant",
        Err(_) => false,
    }
}

/// How many of each port a run has: sized from the fleet so no default limit applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunSize {
    pub vehicles: usize,
}

impl RunSize {
    /// Slots of the `done` event: vehicles 0..n-1 by fleet order, the RSU last.
    pub fn rsu_slot(&self) -> usize {
        self.vehicles
    }
    fn children(&self) -> usize {
        self.vehicles + 1
    }
    fn nodes(&self) -> usize {
        self.vehicles + 2
    }
    /// Queue depth of the plan service: a whole revision (one entry per car) may be
    /// sent in one tick, and a second before the first is drained.
    pub fn plan_depth(&self) -> usize {
        2 * self.vehicles + QUEUE_DEPTH
    }
    /// Most BSMs in one `air` sample: one per car (a sender may be relayed twice if
    /// the plant ever drained two BSM ticks at once), with room for corrupt ones.
    pub fn air_len(&self) -> usize {
        2 * self.vehicles + QUEUE_DEPTH
    }
    /// Most decisions a receiver makes in a tick, the length of a `decisions` sample:
    /// at most one message per sender and class (BSMs of every car, SPaT, MAP, its
    /// plan entry), with room for a plan revised twice.
    pub fn decisions_per_tick(&self) -> usize {
        self.vehicles + 3 * QUEUE_DEPTH
    }
}

/// Subscriber queue depth per connection. Every sender sends at most one message per
/// tick and every receiver drains every tick; 4 leaves room for a message sent before
/// the receiver drained the previous tick's.
const QUEUE_DEPTH: usize = 4;

/// Whether a role makes the services (the plant) or finds them (everyone else).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Creator,
    Opener,
}

fn pubsub<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static>(
    node: &IpcNode,
    name: &str,
    role: Role,
    publishers: usize,
    subscribers: usize,
    nodes: usize,
) -> Result<PubSubFactory<ipc::Service, T, H>, TransportError> {
    pubsub_deep(
        node,
        name,
        role,
        publishers,
        subscribers,
        nodes,
        QUEUE_DEPTH,
    )
}

/// A service of slices of `T`, one sample per publisher per tick (`decisions`, `air`).
fn slice_service<T: Debug + ZeroCopySend + 'static>(
    node: &IpcNode,
    name: &str,
    role: Role,
    publishers: usize,
    subscribers: usize,
    nodes: usize,
) -> Result<PubSubFactory<ipc::Service, [T], ()>, TransportError> {
    let err = |op: &'static str, e: String| TransportError::Service {
        op,
        service: name.into(),
        detail: e,
    };
    let service_name = ServiceName::new(name).map_err(|e| err("naming", detail(e)))?;
    let builder = node
        .service_builder(&service_name)
        .publish_subscribe::<[T]>();
    match role {
        Role::Creator => builder
            .max_publishers(publishers)
            .max_subscribers(subscribers)
            .max_nodes(nodes)
            .subscriber_max_buffer_size(QUEUE_DEPTH)
            .subscriber_max_borrowed_samples(2)
            .history_size(0)
            .enable_safe_overflow(true)
            .create()
            .map_err(|e| err("creating", detail(e))),
        Role::Opener => builder.open().map_err(|e| err("opening", detail(e))),
    }
}

/// A subscriber of a slice service.
pub fn slice_subscriber<T: Debug + ZeroCopySend + 'static>(
    factory: &PubSubFactory<ipc::Service, [T], ()>,
    service: &str,
) -> Result<Sub<[T]>, TransportError> {
    factory
        .subscriber_builder()
        .buffer_size(QUEUE_DEPTH)
        .create()
        .map_err(|e| TransportError::PortCreation {
            port: "subscriber",
            service: service.into(),
            detail: detail(e),
        })
}

/// A service whose subscribers may need to hold `depth` samples of one publisher
/// between two drains (the plan: one entry per car, all sent in one tick).
fn pubsub_deep<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static>(
    node: &IpcNode,
    name: &str,
    role: Role,
    publishers: usize,
    subscribers: usize,
    nodes: usize,
    depth: usize,
) -> Result<PubSubFactory<ipc::Service, T, H>, TransportError> {
    let service_name = ServiceName::new(name).map_err(|e| TransportError::Service {
        op: "naming",
        service: name.into(),
        detail: detail(e),
    })?;
    let builder = node
        .service_builder(&service_name)
        .publish_subscribe::<T>()
        .user_header::<H>();
    match role {
        Role::Creator => builder
            .max_publishers(publishers)
            .max_subscribers(subscribers)
            .max_nodes(nodes)
            .subscriber_max_buffer_size(depth)
            .subscriber_max_borrowed_samples(2)
            .history_size(0)
            .enable_safe_overflow(true)
            .create()
            .map_err(|e| TransportError::Service {
                op: "creating",
                service: name.into(),
                detail: detail(e),
            }),
        Role::Opener => builder.open().map_err(|e| TransportError::Service {
            op: "opening",
            service: name.into(),
            detail: detail(e),
        }),
    }
}

fn event(
    node: &IpcNode,
    name: &str,
    role: Role,
    notifiers: usize,
    listeners: usize,
    nodes: usize,
    max_event_id: usize,
) -> Result<EventFactory<ipc::Service>, TransportError> {
    let service_name = ServiceName::new(name).map_err(|e| TransportError::Service {
        op: "naming",
        service: name.into(),
        detail: detail(e),
    })?;
    let builder = node.service_builder(&service_name).event();
    match role {
        Role::Creator => builder
            .max_notifiers(notifiers)
            .max_listeners(listeners)
            .max_nodes(nodes)
            .event_id_max_value(max_event_id.max(1))
            .create()
            .map_err(|e| TransportError::Service {
                op: "creating",
                service: name.into(),
                detail: detail(e),
            }),
        Role::Opener => builder.open().map_err(|e| TransportError::Service {
            op: "opening",
            service: name.into(),
            detail: detail(e),
        }),
    }
}

fn sensed_name(id: u32) -> String {
    format!("sensed/{id}")
}

/// Every service of a run. The plant builds it with `Role::Creator` before spawning;
/// each child with `Role::Opener`. Holding it keeps the services alive.
pub struct RunServices {
    pub size: RunSize,
    pub tick: PubSubFactory<ipc::Service, Tick, ()>,
    pub tick_event: EventFactory<ipc::Service>,
    pub done_event: EventFactory<ipc::Service>,
    pub bsm: Air<Bsm>,
    /// The BSMs of a tick relayed by the plant, one sample.
    pub air: PubSubFactory<ipc::Service, [AirBsm], ()>,
    pub spat: Air<Spat>,
    pub map: Air<Map>,
    pub cmd: PubSubFactory<ipc::Service, Command, ()>,
    pub plan: Air<PlanEntry>,
    /// One sample per receiver per tick: all the decisions it made in that tick.
    pub decisions: PubSubFactory<ipc::Service, [Decision], ()>,
    /// Indexed like `vehicle_ids`.
    pub sensed: Vec<PubSubFactory<ipc::Service, Sensed, ()>>,
    pub vehicle_ids: Vec<u32>,
}

impl RunServices {
    /// Creator: all services. Opener: pass only the ids whose `sensed/<id>` the
    /// caller needs (a vehicle passes its own; the RSU none).
    pub fn build(
        node: &IpcNode,
        role: Role,
        size: RunSize,
        vehicle_ids: &[u32],
    ) -> Result<Self, TransportError> {
        let n = size.vehicles;
        let sensed = vehicle_ids
            .iter()
            .map(|&id| pubsub::<Sensed, ()>(node, &sensed_name(id), role, 1, 1, 2))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            size,
            tick: pubsub(node, "tick", role, 1, size.children(), size.nodes())?,
            tick_event: event(node, "tick", role, 1, size.children(), size.nodes(), 1)?,
            done_event: event(
                node,
                "done",
                role,
                size.children(),
                1,
                size.nodes(),
                size.rsu_slot(),
            )?,
            bsm: pubsub(node, "bsm", role, n.max(1), 1, size.nodes())?,
            air: slice_service(node, "air", role, 1, size.children(), size.nodes())?,
            spat: pubsub(node, "spat", role, 1, size.children(), size.nodes())?,
            map: pubsub(node, "map", role, 1, size.children(), size.nodes())?,
            cmd: pubsub(node, "cmd", role, n.max(1), 1, size.nodes())?,
            plan: pubsub_deep(
                node,
                "plan",
                role,
                1,
                size.children(),
                size.nodes(),
                size.plan_depth(),
            )?,
            decisions: slice_service(node, "decisions", role, size.children(), 1, size.nodes())?,
            sensed,
            vehicle_ids: vehicle_ids.to_vec(),
        })
    }

    /// Block until every port of a full run exists, so the first tick reaches
    /// everyone (iceoryx2 stores nothing for a listener or subscriber that does not
    /// exist yet). `alive` is polled so a child that died during start-up ends the wait.
    pub fn wait_until_connected(
        &self,
        timeout: Duration,
        mut alive: impl FnMut() -> Result<(), String>,
    ) -> Result<(), TransportError> {
        let started = Instant::now();
        loop {
            let missing = self.missing_ports();
            if missing.is_empty() {
                return Ok(());
            }
            if let Err(why) = alive() {
                return Err(TransportError::Barrier {
                    waited_s: started.elapsed().as_secs_f64(),
                    missing: format!("{} ({why})", missing.join(", ")),
                });
            }
            if started.elapsed() > timeout {
                return Err(TransportError::Barrier {
                    waited_s: started.elapsed().as_secs_f64(),
                    missing: missing.join(", "),
                });
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn missing_ports(&self) -> Vec<String> {
        let n = self.size.vehicles;
        let kids = self.size.children();
        let mut missing = Vec::new();
        let mut need = |what: &str, have: usize, want: usize| {
            if have < want {
                missing.push(format!("{what} {have}/{want}"));
            }
        };
        need(
            "tick subscribers",
            self.tick.dynamic_config().number_of_subscribers(),
            kids,
        );
        need(
            "tick listeners",
            self.tick_event.dynamic_config().number_of_listeners(),
            kids,
        );
        need(
            "done notifiers",
            self.done_event.dynamic_config().number_of_notifiers(),
            kids,
        );
        need(
            "bsm publishers",
            self.bsm.dynamic_config().number_of_publishers(),
            n,
        );
        need(
            "bsm subscribers",
            self.bsm.dynamic_config().number_of_subscribers(),
            1,
        );
        need(
            "air subscribers",
            self.air.dynamic_config().number_of_subscribers(),
            kids,
        );
        need(
            "spat publishers",
            self.spat.dynamic_config().number_of_publishers(),
            1,
        );
        need(
            "spat subscribers",
            self.spat.dynamic_config().number_of_subscribers(),
            kids,
        );
        need(
            "map subscribers",
            self.map.dynamic_config().number_of_subscribers(),
            kids,
        );
        need(
            "plan subscribers",
            self.plan.dynamic_config().number_of_subscribers(),
            kids,
        );
        need(
            "decisions publishers",
            self.decisions.dynamic_config().number_of_publishers(),
            kids,
        );
        need(
            "cmd publishers",
            self.cmd.dynamic_config().number_of_publishers(),
            n,
        );
        for (id, s) in self.vehicle_ids.iter().zip(&self.sensed) {
            need(
                &format!("sensed/{id} subscribers"),
                s.dynamic_config().number_of_subscribers(),
                1,
            );
        }
        missing
    }
}

/// Publisher and subscriber builders with our queue depth, with errors that name the
/// service.
pub fn publisher<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static>(
    factory: &PubSubFactory<ipc::Service, T, H>,
    service: &str,
) -> Result<Pub<T, H>, TransportError> {
    factory
        .publisher_builder()
        .max_loaned_samples(2)
        .create()
        .map_err(|e| TransportError::PortCreation {
            port: "publisher",
            service: service.into(),
            detail: detail(e),
        })
}

pub fn subscriber<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static>(
    factory: &PubSubFactory<ipc::Service, T, H>,
    service: &str,
) -> Result<Sub<T, H>, TransportError> {
    subscriber_deep(factory, service, QUEUE_DEPTH)
}

/// A subscriber with its own queue depth (at most the service's).
pub fn subscriber_deep<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static>(
    factory: &PubSubFactory<ipc::Service, T, H>,
    service: &str,
    depth: usize,
) -> Result<Sub<T, H>, TransportError> {
    factory
        .subscriber_builder()
        .buffer_size(depth)
        .create()
        .map_err(|e| TransportError::PortCreation {
            port: "subscriber",
            service: service.into(),
            detail: detail(e),
        })
}

pub fn notifier(
    factory: &EventFactory<ipc::Service>,
    service: &str,
    id: usize,
) -> Result<Notifier<ipc::Service>, TransportError> {
    factory
        .notifier_builder()
        .default_event_id(EventId::new(id))
        .create()
        .map_err(|e| TransportError::PortCreation {
            port: "notifier",
            service: service.into(),
            detail: detail(e),
        })
}

pub fn listener(
    factory: &EventFactory<ipc::Service>,
    service: &str,
) -> Result<Listener<ipc::Service>, TransportError> {
    factory
        .listener_builder()
        .create()
        .map_err(|e| TransportError::PortCreation {
            port: "listener",
            service: service.into(),
            detail: detail(e),
        })
}

/// Write `value` into loaned shared memory and publish it: no copy through the heap.
pub fn send<T: Debug + ZeroCopySend + Copy + 'static>(
    publisher: &Pub<T>,
    value: T,
    service: &str,
) -> Result<(), TransportError> {
    let err = |d: String| TransportError::Send {
        service: service.into(),
        detail: d,
    };
    crate::alloc_count::in_iceoryx2_publish(|| {
        let sample = publisher.loan_uninit().map_err(|e| err(detail(e)))?;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| err(detail(e)))
    })?;
    Ok(())
}

/// Publish `value` with the radio header `meta` (broadcast services).
pub fn send_air<T: Debug + ZeroCopySend + Copy + 'static>(
    publisher: &Pub<T, TxMeta>,
    meta: TxMeta,
    value: T,
    service: &str,
) -> Result<(), TransportError> {
    let err = |d: String| TransportError::Send {
        service: service.into(),
        detail: d,
    };
    crate::alloc_count::in_iceoryx2_publish(|| {
        let mut sample = publisher.loan_uninit().map_err(|e| err(detail(e)))?;
        *sample.user_header_mut() = meta;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| err(detail(e)))
    })?;
    Ok(())
}

/// Drain a broadcast subscriber, handing each (header, payload) to `f`.
pub fn drain_air<T: Debug + ZeroCopySend + Copy + 'static>(
    subscriber: &Sub<T, TxMeta>,
    service: &str,
    mut f: impl FnMut(TxMeta, T),
) -> Result<(), TransportError> {
    loop {
        match subscriber.receive() {
            Ok(Some(sample)) => f(*sample.user_header(), *sample.payload()),
            Ok(None) => return Ok(()),
            Err(e) => {
                return Err(TransportError::Receive {
                    service: service.into(),
                    detail: detail(e),
                });
            }
        }
    }
}

/// The publisher of a slice service: one sample a tick of up to `max_len` elements.
pub fn slice_publisher<T: Debug + ZeroCopySend + 'static>(
    factory: &PubSubFactory<ipc::Service, [T], ()>,
    service: &str,
    max_len: usize,
) -> Result<Pub<[T]>, TransportError> {
    factory
        .publisher_builder()
        .initial_max_slice_len(max_len.max(1))
        .max_loaned_samples(2)
        .create()
        .map_err(|e| TransportError::PortCreation {
            port: "publisher",
            service: service.into(),
            detail: detail(e),
        })
}

/// Publish `items` as one sample (nothing when there are none). A tick's decisions
/// go out this way: a sample per decision costs a publish each in the receiver and a
/// receive each in the plant, which at 256 cars is 65 000 of each on a BSM tick.
pub fn send_slice<T: Debug + ZeroCopySend + Copy + 'static>(
    publisher: &Pub<[T]>,
    items: &[T],
    service: &str,
) -> Result<(), TransportError> {
    if items.is_empty() {
        return Ok(());
    }
    let err = |x: String| TransportError::Send {
        service: service.into(),
        detail: x,
    };
    crate::alloc_count::in_iceoryx2_publish(|| {
        let sample = publisher
            .loan_slice_uninit(items.len())
            .map_err(|e| err(detail(e)))?;
        sample
            .write_from_slice(items)
            .send()
            .map_err(|e| err(detail(e)))
    })?;
    Ok(())
}

/// Drain a slice subscriber, handing each sample's elements to `f`.
pub fn drain_slices<T: Debug + ZeroCopySend + 'static>(
    subscriber: &Sub<[T]>,
    service: &str,
    mut f: impl FnMut(&[T]),
) -> Result<(), TransportError> {
    loop {
        match subscriber.receive() {
            Ok(Some(sample)) => f(sample.payload()),
            Ok(None) => return Ok(()),
            Err(e) => {
                return Err(TransportError::Receive {
                    service: service.into(),
                    detail: detail(e),
                });
            }
        }
    }
}

/// Receive until a sample satisfies `wanted` and return it (copied out of shared
/// memory), dropping the ones before it; `None` when the queue ran empty first. What
/// follows the sample stays queued.
pub fn receive_first<
    T: Debug + ZeroCopySend + Copy + 'static,
    H: Debug + ZeroCopySend + 'static,
>(
    subscriber: &Sub<T, H>,
    service: &str,
    wanted: impl Fn(&T) -> bool,
) -> Result<Option<T>, TransportError> {
    loop {
        match subscriber.receive() {
            Ok(Some(sample)) if wanted(sample.payload()) => return Ok(Some(*sample.payload())),
            Ok(Some(_)) => {}
            Ok(None) => return Ok(None),
            Err(e) => {
                return Err(TransportError::Receive {
                    service: service.into(),
                    detail: detail(e),
                });
            }
        }
    }
}

/// Drain a subscriber, handing each payload (copied out of shared memory) to `f`.
pub fn drain<T: Debug + ZeroCopySend + Copy + 'static, H: Debug + ZeroCopySend + 'static>(
    subscriber: &Sub<T, H>,
    service: &str,
    mut f: impl FnMut(T),
) -> Result<(), TransportError> {
    loop {
        match subscriber.receive() {
            Ok(Some(sample)) => f(*sample.payload()),
            Ok(None) => return Ok(()),
            Err(e) => {
                return Err(TransportError::Receive {
                    service: service.into(),
                    detail: detail(e),
                });
            }
        }
    }
}

pub fn notify(n: &Notifier<ipc::Service>, service: &str) -> Result<(), TransportError> {
    n.notify().map(|_| ()).map_err(|e| TransportError::Event {
        service: service.into(),
        detail: detail(e),
    })
}

/// Wait up to `timeout` for notifications; calls `f` with each fired event id and
/// returns how many ids fired. A signal that interrupts the wait ends it early with
/// nothing fired: the caller's loop looks at its signal flag and waits again.
pub fn wait(
    l: &Listener<ipc::Service>,
    service: &str,
    timeout: Duration,
    mut f: impl FnMut(usize),
) -> Result<u64, TransportError> {
    match l.timed_wait(|a| f(a.id.as_value()), timeout) {
        Ok(n) => Ok(n),
        Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(0),
        Err(e) => Err(TransportError::Event {
            service: service.into(),
            detail: detail(e),
        }),
    }
}

/// Raise the soft open-file limit to the hard limit: iceoryx2 uses several descriptors
/// per port, and a fleet outgrows the usual 1024 (it then stalls silently).
pub fn raise_nofile_limit() -> u64 {
    // SAFETY: getrlimit/setrlimit only read and write the struct we pass.
    unsafe {
        let mut lim = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) != 0 {
            return 0;
        }
        if lim.rlim_cur < lim.rlim_max {
            lim.rlim_cur = lim.rlim_max;
            libc::setrlimit(libc::RLIMIT_NOFILE, &lim);
        }
        lim.rlim_cur
    }
}

pub fn sensed_service_name(id: u32) -> String {
    sensed_name(id)
}

/// What ended a child's wait for the next tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TickWait {
    Tick(Tick),
    /// The plant sent the stop tick.
    Stop,
    /// The plant is gone (its process no longer our parent): exit by ourselves.
    Orphaned,
}

/// A child's side of the lockstep barrier: wait for tick k, and say done with it.
pub struct Lockstep {
    tick: Sub<Tick>,
    tick_listener: Listener<ipc::Service>,
    done: Notifier<ipc::Service>,
    parent_pid: u32,
    last_k: Option<u64>,
}

/// How often a waiting child checks that its plant is still alive: a child of a
/// killed plant exits within this (plus its current tick's work).
pub const PARENT_POLL: Duration = Duration::from_millis(100);

impl Lockstep {
    pub fn new(services: &RunServices, slot: usize) -> Result<Self, TransportError> {
        Ok(Self {
            tick: subscriber(&services.tick, "tick")?,
            tick_listener: listener(&services.tick_event, "tick")?,
            done: notifier(&services.done_event, "done", slot)?,
            parent_pid: std::os::unix::process::parent_id(),
            last_k: None,
        })
    }

    /// Block until the next tick (event-driven; no spinning).
    pub fn wait_tick(&mut self) -> Result<TickWait, TransportError> {
        loop {
            // The plant publishes one tick per round, so the first new one is the
            // tick: reading on to find the queue empty would cost a receive per tick.
            let last_k = self.last_k;
            let next = receive_first(&self.tick, "tick", |t| {
                last_k.is_none_or(|k| t.k > k) || t.stop == 1
            })?;
            if let Some(t) = next {
                if t.stop == 1 {
                    return Ok(TickWait::Stop);
                }
                self.last_k = Some(t.k);
                return Ok(TickWait::Tick(t));
            }
            if std::os::unix::process::parent_id() != self.parent_pid {
                return Ok(TickWait::Orphaned);
            }
            wait(&self.tick_listener, "tick", PARENT_POLL, |_| {})?;
        }
    }

    pub fn done(&self) -> Result<(), TransportError> {
        notify(&self.done, "done")
    }

    /// The benchmark baseline (`--bare`): answer every tick at once until the stop
    /// tick, doing nothing else.
    pub fn answer_every_tick(&mut self) -> Result<(), TransportError> {
        while let TickWait::Tick(_) = self.wait_tick()? {
            self.done()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::msg::{Bsm, Spat, TxMeta};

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
