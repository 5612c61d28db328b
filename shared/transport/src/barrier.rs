//! The lockstep barrier's wake-ups: the `tick` event (plant -> every child) and the
//! `done` event (every child -> plant), on one of two event mechanisms ([`WakeKind`]).
//!
//! iceoryx2's default event (`ipc::Service`) wakes a listener through a Unix datagram
//! socket: about ten system calls a wake-up. [`Semaphore`] is `ipc::Service` with one
//! part changed, the event: a process-shared semaphore in shared memory (a futex in
//! glibc), which halves the barrier's tick (BENCHMARKS.md). Written by hand because
//! iceoryx2 0.10 ships no such service variant, only the parts to make one.
//!
//! iceoryx2 0.10 waits on its semaphore with a timeout by polling (its monotonic
//! clock has no `sem_timedwait`: an adaptive loop of yields and sleeps), which burns
//! the cores the other processes need and wakes late; only a wait without a timeout
//! blocks in the kernel. So nothing waits on a semaphore with a timeout: a child waits
//! for its tick without one (`WakeListener::wait_woken`: it dies with the plant by
//! `PR_SET_PDEATHSIG`, so it need not poll for it), and the plant's wait for `done`,
//! which must look for dead children and signals every poll period, is woken by a
//! watch of its own ([`DoneWatch`], a thread that notifies `done` with an id past
//! every child's each period).
//!
//! Limits, and how they are kept:
//! - a semaphore listener cannot join a WaitSet: the barrier waits on its listener
//!   alone;
//! - a process that opens an event of the other mechanism is never woken, silently.
//!   So the barrier's events live in a domain of their own (`Domain::barrier_config`:
//!   its own prefix and root path), which a process on the run's ordinary domain
//!   cannot even see: opening `tick` or `done` there fails with "does not exist"
//!   (tested below). Every service a foreign process may open (the pub-sub services)
//!   stays on `ipc::Service`.

use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::*;

use super::*;
use crate::services::{service_failed, service_name};

/// `ipc::Service` with a process-shared semaphore as its event mechanism.
#[derive(Debug, Clone)]
pub struct Semaphore {}

impl iceoryx2::service::Service for Semaphore {
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    // The one difference from `ipc::Service`.
    type Event = event::SemaphoreShmCountingBitSet;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> =
        arc_sync_policy::single_threaded::SingleThreaded<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<Semaphore> for Semaphore {}

/// Which event mechanism wakes the lockstep barrier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WakeKind {
    /// iceoryx2's default: a Unix datagram socket per listener. The run's default
    /// too: on the semaphore a car entering a running corridor once never heard its
    /// tick (a 10 s hang, then `node_failed`, in 1 of 21 arterial runs), which is not
    /// understood yet.
    #[default]
    Socket,
    /// A process-shared semaphore per listener, in shared memory ([`Semaphore`]).
    Semaphore,
}

impl WakeKind {
    pub const ALL: [WakeKind; 2] = [WakeKind::Socket, WakeKind::Semaphore];

    pub fn name(self) -> &'static str {
        match self {
            WakeKind::Socket => "socket",
            WakeKind::Semaphore => "semaphore",
        }
    }
}

impl std::fmt::Display for WakeKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for WakeKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        WakeKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown wake-up `{s}`: socket or semaphore"))
    }
}

/// A process's nodes: the run's ordinary one, and for the semaphore barrier one of
/// that service variant on the barrier's own domain.
pub struct RunNodes {
    pub ipc: IpcNode,
    barrier: Option<Node<Semaphore>>,
}

impl Domain {
    /// The nodes of process `name` for a barrier woken by `wake`.
    pub fn nodes(&self, name: &str, wake: WakeKind) -> Result<RunNodes, TransportError> {
        let ipc = self.node(name)?;
        let barrier = match wake {
            WakeKind::Socket => None,
            WakeKind::Semaphore => Some(node_on::<Semaphore>(&self.barrier_config()?, name)?),
        };
        Ok(RunNodes { ipc, barrier })
    }
}

/// One of the barrier's events, on the mechanism the run chose.
pub enum BarrierEvent {
    Socket(EventFactory<ipc::Service>),
    Semaphore(EventFactory<Semaphore>),
}

/// The limits of one barrier event.
pub(crate) struct EventLimits {
    pub notifiers: usize,
    pub listeners: usize,
    pub nodes: usize,
    pub max_event_id: usize,
}

impl BarrierEvent {
    /// The event on the run's mechanism (the `tick` event).
    pub(crate) fn build(
        nodes: &RunNodes,
        name: &str,
        role: Role,
        limits: EventLimits,
    ) -> Result<Self, TransportError> {
        Ok(match &nodes.barrier {
            None => BarrierEvent::Socket(event(&nodes.ipc, name, role, &limits)?),
            Some(node) => BarrierEvent::Semaphore(event(node, name, role, &limits)?),
        })
    }

    pub fn kind(&self) -> WakeKind {
        match self {
            BarrierEvent::Socket(_) => WakeKind::Socket,
            BarrierEvent::Semaphore(_) => WakeKind::Semaphore,
        }
    }

    pub fn number_of_listeners(&self) -> usize {
        match self {
            BarrierEvent::Socket(f) => f.dynamic_config().number_of_listeners(),
            BarrierEvent::Semaphore(f) => f.dynamic_config().number_of_listeners(),
        }
    }

    pub fn number_of_notifiers(&self) -> usize {
        match self {
            BarrierEvent::Socket(f) => f.dynamic_config().number_of_notifiers(),
            BarrierEvent::Semaphore(f) => f.dynamic_config().number_of_notifiers(),
        }
    }

    /// A port that wakes this event's listeners with event id `id`.
    pub fn notifier(&self, service: &str, id: usize) -> Result<Wake, TransportError> {
        let err = |e: String| TransportError::PortCreation {
            port: "notifier",
            service: service.into(),
            detail: e,
        };
        let id = EventId::new(id);
        Ok(match self {
            BarrierEvent::Socket(f) => Wake::Socket(
                f.notifier_builder()
                    .default_event_id(id)
                    .create()
                    .map_err(|e| err(detail(e)))?,
            ),
            BarrierEvent::Semaphore(f) => Wake::Semaphore(
                f.notifier_builder()
                    .default_event_id(id)
                    .create()
                    .map_err(|e| err(detail(e)))?,
            ),
        })
    }

    /// A port that waits to be woken by this event.
    pub fn listener(&self, service: &str) -> Result<WakeListener, TransportError> {
        let err = |e: String| TransportError::PortCreation {
            port: "listener",
            service: service.into(),
            detail: e,
        };
        Ok(match self {
            BarrierEvent::Socket(f) => {
                WakeListener::Socket(f.listener_builder().create().map_err(|e| err(detail(e)))?)
            }
            BarrierEvent::Semaphore(f) => {
                WakeListener::Semaphore(f.listener_builder().create().map_err(|e| err(detail(e)))?)
            }
        })
    }
}

/// An event port that wakes (a tick's `tick`, a child's `done`).
pub enum Wake {
    Socket(Notifier<ipc::Service>),
    Semaphore(Notifier<Semaphore>),
}

impl Wake {
    pub fn notify(&self, service: &str) -> Result<(), TransportError> {
        let fired = match self {
            Wake::Socket(n) => n.notify(),
            Wake::Semaphore(n) => n.notify(),
        };
        fired.map(|_| ()).map_err(|e| TransportError::Event {
            service: service.into(),
            detail: detail(e),
        })
    }
}

/// An event port that waits to be woken.
pub enum WakeListener {
    Socket(Listener<ipc::Service>),
    Semaphore(Listener<Semaphore>),
}

impl WakeListener {
    /// The lockstep's wait to be woken: on a semaphore without a timeout (blocking in
    /// the kernel, see the module doc), on a socket up to `poll`. A child waits so for
    /// its tick (then looks whether its plant is still alive); the plant for `done`
    /// (on a semaphore woken at least every poll period by its [`DoneWatch`], whose
    /// id `f` sees too). Calls `f` with each fired event id.
    pub fn wait_woken(
        &self,
        service: &str,
        poll: Duration,
        mut f: impl FnMut(usize),
    ) -> Result<u64, TransportError> {
        match self {
            WakeListener::Socket(_) => self.wait(service, poll, f),
            WakeListener::Semaphore(l) => {
                wait_result(l.blocking_wait(|a| f(a.id.as_value())), service)
            }
        }
    }

    /// Wait up to `timeout` for notifications; calls `f` with each fired event id and
    /// returns how many ids fired. A signal that interrupts the wait ends it early
    /// with nothing fired: the caller's loop looks at its signal flag and waits again.
    /// On a semaphore iceoryx2 polls for this (the module doc): the lockstep calls it
    /// on sockets only.
    pub fn wait(
        &self,
        service: &str,
        timeout: Duration,
        mut f: impl FnMut(usize),
    ) -> Result<u64, TransportError> {
        let waited = match self {
            WakeListener::Socket(l) => l.timed_wait(|a| f(a.id.as_value()), timeout),
            WakeListener::Semaphore(l) => l.timed_wait(|a| f(a.id.as_value()), timeout),
        };
        wait_result(waited, service)
    }
}

/// On the semaphore barrier, the plant's watch: a thread with a node of its own that
/// notifies `done` with `RunSize::watch_slot` every `period`, so that the plant's
/// wait for done (blocking, see the module doc) ends at least that often and the
/// plant looks for dead children and signals. Stopped and joined when dropped.
pub struct DoneWatch {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl DoneWatch {
    /// Start the watch of a run on `wake` (none on a socket barrier, whose wait has
    /// its timeout). Call after the plant made the run's services.
    pub fn start(
        domain: &Domain,
        size: RunSize,
        wake: WakeKind,
        period: Duration,
    ) -> Result<Option<DoneWatch>, TransportError> {
        if wake == WakeKind::Socket {
            return Ok(None);
        }
        // Opened here, so that a failure is the caller's; the thread makes its own
        // ports (iceoryx2's ports stay on the thread that made them).
        let nodes = domain.nodes("plant_watch", wake)?;
        let done = crate::services::open_done(&nodes, size)?;
        drop(done.notifier("done", size.watch_slot())?);
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let stopped = std::sync::Arc::clone(&stop);
        let slot = size.watch_slot();
        let thread = std::thread::Builder::new()
            .name("done-watch".into())
            .spawn(move || {
                let notifier = match done.notifier("done", slot) {
                    Ok(n) => n,
                    Err(_) => return,
                };
                // Parked rather than asleep: a drop unparks it, so a run's end does
                // not wait out a period.
                let until_stopped = || !stopped.load(std::sync::atomic::Ordering::Relaxed);
                while until_stopped() {
                    let parked = Instant::now();
                    while until_stopped() && parked.elapsed() < period {
                        std::thread::park_timeout(period.saturating_sub(parked.elapsed()));
                    }
                    let _ = notifier.notify("done");
                }
                drop((notifier, done, nodes));
            })
            .map_err(|e| TransportError::Event {
                service: "done".into(),
                detail: format!("starting the plant's watch: {e}"),
            })?;
        Ok(Some(DoneWatch {
            stop,
            thread: Some(thread),
        }))
    }
}

impl Drop for DoneWatch {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

fn wait_result(
    waited: Result<u64, iceoryx2::port::listener::ListenerWaitError>,
    service: &str,
) -> Result<u64, TransportError> {
    match waited {
        Ok(n) => Ok(n),
        Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(0),
        Err(e) => Err(TransportError::Event {
            service: service.into(),
            detail: detail(e),
        }),
    }
}

fn event<S: iceoryx2::service::Service>(
    node: &Node<S>,
    name: &str,
    role: Role,
    l: &EventLimits,
) -> Result<EventFactory<S>, TransportError> {
    let builder = node.service_builder(&service_name(name)?).event();
    match role {
        Role::Creator => builder
            .max_notifiers(l.notifiers)
            .max_listeners(l.listeners)
            .max_nodes(l.nodes)
            .event_id_max_value(l.max_event_id.max(1))
            .create()
            .map_err(service_failed("creating", name)),
        Role::Opener => builder.open().map_err(service_failed("opening", name)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Removes the test's shared-memory files however the test ends.
    struct Cleanup(String);

    impl Drop for Cleanup {
        fn drop(&mut self) {
            remove_domain_files(&self.0);
        }
    }

    /// On the semaphore barrier, a process on the run's ordinary domain (as a foreign
    /// controller on `ipc::Service` would be) cannot open the barrier's events by
    /// mistake: they do not exist there. It still opens the pub-sub `tick`. The
    /// barrier's own opener wakes and is woken, with the slot as the event id.
    #[test]
    fn the_semaphore_barrier_wakes_its_own_and_is_invisible_to_the_ordinary_domain() {
        let run_id = format!("t{}mix", std::process::id());
        let _cleanup = Cleanup(run_id.clone());
        let domain = Domain::new(&run_id).unwrap();
        let size = RunSize {
            vehicles: 2,
            rsus: 1,
        };
        let plant = domain.nodes("plant", WakeKind::Semaphore).unwrap();
        let made = RunServices::build(&plant, Role::Creator, size, &[1, 2]).unwrap();
        assert_eq!(made.tick_event.kind(), WakeKind::Semaphore);
        assert_eq!(made.done_event.kind(), WakeKind::Semaphore);

        let foreign = domain.node("foreign").unwrap();
        for name in ["tick", "done"] {
            let opened = foreign
                .service_builder(&ServiceName::new(name).unwrap())
                .event()
                .open();
            let err = opened.err().map(|e| format!("{e:?}"));
            assert!(
                err.as_deref().is_some_and(|e| e.contains("DoesNotExist")),
                "{name}: {err:?}"
            );
        }
        assert!(subscriber(&made.tick, "tick").is_ok());

        let child = domain.nodes("child", WakeKind::Semaphore).unwrap();
        let opened = RunServices::build(&child, Role::Opener, size, &[1]).unwrap();
        let done = opened.done_event.notifier("done", 2).unwrap();
        let done_listener = made.done_event.listener("done").unwrap();
        let tick_listener = opened.tick_event.listener("tick").unwrap();
        let tick = made.tick_event.notifier("tick", 0).unwrap();
        tick.notify("tick").unwrap();
        let mut woken = Vec::new();
        tick_listener
            .wait_woken("tick", Duration::from_secs(5), |id| woken.push(id))
            .unwrap();
        done.notify("done").unwrap();
        let mut answered = Vec::new();
        done_listener
            .wait("done", Duration::from_secs(5), |id| answered.push(id))
            .unwrap();
        assert_eq!((woken, answered), (vec![0], vec![2]));
        // Nothing more fired: a wait times out empty.
        let fired = done_listener
            .wait("done", Duration::from_millis(5), |_| {})
            .unwrap();
        assert_eq!(fired, 0);
        // The plant's blocking wait for done is woken by its watch, with the id past
        // every slot, until the watch is dropped.
        let watch = DoneWatch::start(&domain, size, WakeKind::Semaphore, Duration::from_millis(5))
            .unwrap()
            .expect("a watch on the semaphore barrier");
        let mut ids = Vec::new();
        while ids.len() < 3 {
            done_listener
                .wait_woken("done", Duration::from_millis(5), |id| ids.push(id))
                .unwrap();
        }
        assert!(ids.iter().all(|&id| id == size.watch_slot()), "{ids:?}");
        drop(watch);
        let none = DoneWatch::start(&domain, size, WakeKind::Socket, Duration::from_millis(5));
        assert!(matches!(none, Ok(None)));
    }
}
