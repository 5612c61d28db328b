//! The services of a run, created by the plant with limits sized from the fleet and
//! opened by the children, and the start-up barrier that waits for every port.

use super::*;

/// How many of each port a run has: sized from the fleet so no default limit applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunSize {
    pub vehicles: usize,
    /// One per intersection: each publishes its SPaT, MAP and plan on the shared
    /// services (`spat`, `map`, `plan` have that many publishers).
    pub rsus: usize,
}

impl RunSize {
    /// Slots of the `done` event: vehicles 0..n-1 by fleet order, then the RSUs in
    /// the fleet's intersection order.
    pub fn rsu_slot(&self, index: usize) -> usize {
        self.vehicles + index
    }
    fn children(&self) -> usize {
        self.vehicles + self.rsus
    }
    fn nodes(&self) -> usize {
        // The children, the plant, and the plant's watch (`DoneWatch`).
        self.children() + 2
    }
    /// The `done` event's id of the plant's own watch, past every child's slot: on
    /// the semaphore barrier it wakes the plant's wait for done every poll period.
    pub fn watch_slot(&self) -> usize {
        self.children()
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
    /// at most one message per sender and class (BSMs of every car; of every RSU its
    /// SPaT, MAP and plan entry), with room for a plan revised twice.
    pub fn decisions_per_tick(&self) -> usize {
        self.vehicles + 3 * QUEUE_DEPTH * self.rsus.max(1)
    }
}

/// Subscriber queue depth per connection. Every sender sends at most one message per
/// tick and every receiver drains every tick; 4 leaves room for a message sent before
/// the receiver drained the previous tick's.
pub(crate) const QUEUE_DEPTH: usize = 4;

/// Whether a role makes the services (the plant) or finds them (everyone else).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Creator,
    Opener,
}

pub(crate) fn pubsub<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static>(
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
    let builder = node
        .service_builder(&service_name(name)?)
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
            .map_err(service_failed("creating", name)),
        Role::Opener => builder.open().map_err(service_failed("opening", name)),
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
    let builder = node
        .service_builder(&service_name(name)?)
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
            .map_err(service_failed("creating", name)),
        Role::Opener => builder.open().map_err(service_failed("opening", name)),
    }
}

/// The iceoryx2 name of service `name`, or the error naming it.
pub(crate) fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(service_failed("naming", name))
}

/// Turns iceoryx2's error of `op` (creating, opening, naming) on service `name` into
/// ours.
pub(crate) fn service_failed<'a, E: Debug>(
    op: &'static str,
    name: &'a str,
) -> impl FnOnce(E) -> TransportError + 'a {
    move |e| TransportError::Service {
        op,
        service: name.into(),
        detail: detail(e),
    }
}

/// Every child and the plant's watch notify `done`; the plant listens.
fn done_limits(size: RunSize) -> EventLimits {
    EventLimits {
        notifiers: size.children() + 1,
        listeners: 1,
        nodes: size.nodes(),
        max_event_id: size.watch_slot(),
    }
}

/// The `done` event alone, opened (the plant's watch).
pub(crate) fn open_done(nodes: &RunNodes, size: RunSize) -> Result<BarrierEvent, TransportError> {
    BarrierEvent::build(nodes, "done", Role::Opener, done_limits(size))
}

fn sensed_name(id: u32) -> String {
    format!("sensed/{id}")
}

/// Every service of a run. The plant builds it with `Role::Creator` before spawning;
/// each child with `Role::Opener`. Holding it keeps the services alive.
pub struct RunServices {
    pub size: RunSize,
    pub tick: PubSubFactory<ipc::Service, Tick, ()>,
    pub tick_event: BarrierEvent,
    pub done_event: BarrierEvent,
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
        nodes: &RunNodes,
        role: Role,
        size: RunSize,
        vehicle_ids: &[u32],
    ) -> Result<Self, TransportError> {
        let node = &nodes.ipc;
        let n = size.vehicles;
        let rsus = size.rsus.max(1);
        let sensed = vehicle_ids
            .iter()
            .map(|&id| pubsub::<Sensed, ()>(node, &sensed_name(id), role, 1, 1, 2))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            size,
            tick: pubsub(node, "tick", role, 1, size.children(), size.nodes())?,
            tick_event: BarrierEvent::build(
                nodes,
                "tick",
                role,
                EventLimits {
                    notifiers: 1,
                    listeners: size.children(),
                    nodes: size.nodes(),
                    max_event_id: 1,
                },
            )?,
            done_event: BarrierEvent::build(nodes, "done", role, done_limits(size))?,
            bsm: pubsub(node, "bsm", role, n.max(1), 1, size.nodes())?,
            air: slice_service(node, "air", role, 1, size.children(), size.nodes())?,
            spat: pubsub(node, "spat", role, rsus, size.children(), size.nodes())?,
            map: pubsub(node, "map", role, rsus, size.children(), size.nodes())?,
            cmd: pubsub(node, "cmd", role, n.max(1), 1, size.nodes())?,
            plan: pubsub_deep(
                node,
                "plan",
                role,
                rsus,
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
    /// exist yet). `alive` is polled with the ports connected so far (and of how
    /// many), so a child that died during start-up ends the wait and a caller can
    /// show progress.
    /// `present[i]`: whether vehicle `vehicle_ids[i]` is on the road from the start
    /// (the others' processes start when they enter: `vehicle_connected`).
    pub fn wait_until_connected(
        &self,
        timeout: Duration,
        present: &[bool],
        mut alive: impl FnMut(usize, usize) -> Result<(), String>,
    ) -> Result<(), TransportError> {
        let started = Instant::now();
        loop {
            let ports = self.ports(present);
            if ports.missing.is_empty() {
                return Ok(());
            }
            let stop = match alive(ports.connected, ports.wanted) {
                Err(why) => Some(format!(" ({why})")),
                Ok(()) if started.elapsed() > timeout => Some(String::new()),
                Ok(()) => None,
            };
            if let Some(why) = stop {
                return Err(TransportError::Barrier {
                    waited_s: started.elapsed().as_secs_f64(),
                    missing: format!("{}{why}", ports.short()),
                });
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Whether the process of vehicle `vehicle_ids[i]`, started during the run, has
    /// every port: it opens its `sensed` subscriber last.
    pub fn vehicle_connected(&self, i: usize) -> bool {
        self.sensed[i].dynamic_config().number_of_subscribers() >= 1
    }

    fn ports(&self, present: &[bool]) -> PortCount {
        let n = present.iter().filter(|p| **p).count();
        let kids = n + self.size.rsus;
        let mut count = PortCount::default();
        let mut need = |what: &str, have: usize, want: usize| {
            count.connected += have.min(want);
            count.wanted += want;
            if have < want {
                count.missing.push(format!("{what} {have}/{want}"));
            }
        };
        need(
            "tick subscribers",
            self.tick.dynamic_config().number_of_subscribers(),
            kids,
        );
        need(
            "tick listeners",
            self.tick_event.number_of_listeners(),
            kids,
        );
        need(
            "done notifiers",
            self.done_event.number_of_notifiers(),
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
        // The RSUs publish SPaT, MAP and plans; every vehicle and the plant read them.
        let rsus = self.size.rsus;
        need(
            "spat publishers",
            self.spat.dynamic_config().number_of_publishers(),
            rsus,
        );
        need(
            "map publishers",
            self.map.dynamic_config().number_of_publishers(),
            rsus,
        );
        need(
            "plan publishers",
            self.plan.dynamic_config().number_of_publishers(),
            rsus,
        );
        need(
            "spat subscribers",
            self.spat.dynamic_config().number_of_subscribers(),
            n + 1,
        );
        need(
            "map subscribers",
            self.map.dynamic_config().number_of_subscribers(),
            n + 1,
        );
        need(
            "plan subscribers",
            self.plan.dynamic_config().number_of_subscribers(),
            n + 1,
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
        let now = self.vehicle_ids.iter().zip(&self.sensed).zip(present);
        for ((id, s), _) in now.filter(|(_, p)| **p) {
            need(
                &format!("sensed/{id} subscribers"),
                s.dynamic_config().number_of_subscribers(),
                1,
            );
        }
        count
    }
}

/// The ports of a run that exist, of how many, and which kinds still lack some.
#[derive(Debug, Default)]
struct PortCount {
    connected: usize,
    wanted: usize,
    missing: Vec<String>,
}

impl PortCount {
    /// Most kinds of port a start-up error names: a 1000-car run lacks a thousand
    /// `sensed` subscribers, and one line must stay readable.
    const NAMED: usize = 4;

    /// One short line: how many ports are missing, and the first few kinds.
    fn short(&self) -> String {
        let more = self.missing.len().saturating_sub(Self::NAMED);
        let named = self.missing[..self.missing.len().min(Self::NAMED)].join(", ");
        let tail = if more > 0 {
            format!(" and {more} more")
        } else {
            String::new()
        };
        format!(
            "{} of {} ports: {named}{tail}",
            self.wanted - self.connected,
            self.wanted
        )
    }
}

pub fn sensed_service_name(id: u32) -> String {
    sensed_name(id)
}
