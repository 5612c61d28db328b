//! `vehicle`: one vehicle's process. Started by `plant run`, never by hand.

use std::path::PathBuf;

use anyhow::{Context, Result, anyhow, bail};
use clap::Parser;
use shared::channel::{self, Channel, HoldBuffer};
use shared::faults::FaultPlan;
use shared::fleet::Fleet;
use shared::fleet::VehicleKind;
use shared::fleet::VehicleParams;
use shared::msg::{
    AirBsm, Bsm, Command, Decision, Map, MsgClass, PlanEntry, Sensed, Spat, Tick, TxMeta,
};
use shared::policy::Policy;
use shared::radio::{Heard, RadioReceiver};
use transport::{Domain, Lockstep, Pub, Role, RunServices, RunSize, Sub, TickWait, WakeKind};
use vehicle::{CoopController, EgoController, Envelope, HumanDriver, Inbox, OnboardMap, bsm_of};

/// Counts heap allocations per thread, to check the lockstep loop allocates nothing
/// per tick (`transport::alloc_count`).
#[global_allocator]
static ALLOC: transport::alloc_count::CountingAlloc = transport::alloc_count::CountingAlloc;

/// The controller chosen by `--policy`.
#[allow(clippy::large_enum_variant)] // one per process, never moved on the hot path
enum Controller {
    Ego(EgoController),
    Coop(CoopController),
    /// A `cv` or `hv` car: a human drives, whatever the policy.
    Human(HumanDriver),
}

#[derive(Parser, Debug)]
#[command(
    version,
    about = "One car of a run: radio, controller and safety envelope, started by `plant run`"
)]
struct Args {
    #[arg(long)]
    run_id: String,
    #[arg(long)]
    fleet: PathBuf,
    #[arg(long)]
    id: u32,
    #[arg(long)]
    slot: usize,
    #[arg(long)]
    step: f64,
    #[arg(long, default_value_t = Policy::Ego)]
    policy: Policy,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Fault plan (TOML) the plant validated; without it the channel is ideal.
    #[arg(long)]
    faults: Option<PathBuf>,
    /// Benchmark baseline (`plant bench`): the same ports and wake-up path, and
    /// nothing else: answer every tick at once.
    #[arg(long)]
    bare: bool,
    /// The lockstep barrier's event mechanism, as the plant chose it.
    #[arg(long, default_value_t = WakeKind::Socket)]
    wake: WakeKind,
}

fn main() -> Result<()> {
    let args = Args::parse();
    transport::die_with_the_plant(&args.run_id)?;
    transport::private_files_from_now_on();
    let fleet = Fleet::from_file(&args.fleet).map_err(|e| anyhow!("{e}"))?;
    let domain = Domain::new(&args.run_id)?;
    let nodes = domain.nodes(&format!("vehicle_{}", args.id), args.wake)?;
    let size = RunSize {
        vehicles: fleet.cars.len(),
        rsus: fleet.intersections.len(),
    };
    let services = RunServices::build(&nodes, Role::Opener, size, &[args.id])?;
    // Every port before the `sensed` subscriber: the plant takes that one as the sign
    // that a car entering during the run is ready (`RunServices::vehicle_connected`).
    let mut lockstep = Lockstep::new(&services, args.slot)?;
    let ports = ObuPorts::open(&services, args.id)?;
    if args.bare {
        return Ok(lockstep.answer_every_tick()?);
    }
    let faults = match &args.faults {
        Some(p) => FaultPlan::from_file(p).map_err(|e| anyhow!("{e}"))?,
        None => FaultPlan::ideal(),
    };
    let mut obu = Obu::new(&args, &fleet, faults, ports)?;
    let mut allocs = transport::alloc_count::TickAllocs::from_env(&format!("vehicle_{}", args.id));
    // Stop tick or an orphaned child: leave the loop, drop the ports, exit.
    while let TickWait::Tick(tick) = lockstep.wait_tick()? {
        let trip_over = match obu.tick(&tick)? {
            // Not on the road yet: the plant does not wait for us.
            Answer::NotYet => continue,
            Answer::Done { trip_over } => trip_over,
        };
        lockstep.done()?;
        allocs.tick_done(tick.k, false);
        // The trip is over: the plant no longer waits for this car, which leaves.
        if trip_over {
            break;
        }
    }
    allocs.finish().context("writing the allocation report")?;
    Ok(())
}

/// The car's ports.
struct ObuPorts {
    sensed: Sub<Sensed>,
    sensed_name: String,
    bsm: Pub<Bsm, TxMeta>,
    air: Sub<[AirBsm]>,
    spat: Sub<Spat, TxMeta>,
    map: Sub<Map, TxMeta>,
    cmd: Pub<Command>,
    plan: Sub<PlanEntry, TxMeta>,
    decisions: Pub<[Decision]>,
}

impl ObuPorts {
    fn open(services: &RunServices, id: u32) -> Result<Self> {
        let sensed_name = transport::sensed_service_name(id);
        Ok(Self {
            bsm: transport::publisher(&services.bsm, "bsm")?,
            air: transport::slice_subscriber(&services.air, "air")?,
            spat: transport::subscriber(&services.spat, "spat")?,
            map: transport::subscriber(&services.map, "map")?,
            cmd: transport::publisher(&services.cmd, "cmd")?,
            plan: transport::subscriber_deep(&services.plan, "plan", services.size.plan_depth())?,
            decisions: transport::slice_publisher(
                &services.decisions,
                "decisions",
                services.size.decisions_per_tick(),
            )?,
            // Last: see `main`.
            sensed: transport::subscriber(&services.sensed[0], &sensed_name)?,
            sensed_name,
        })
    }
}

/// What the car did with a tick.
enum Answer {
    /// It is not on the road yet (it enters later): nothing to say.
    NotYet,
    Done {
        trip_over: bool,
    },
}

/// Messages by class, one buffer each, waiting for a tick.
struct ByClass<B, S, M, P> {
    bsm: HoldBuffer<B>,
    spat: HoldBuffer<S>,
    map: HoldBuffer<M>,
    plan: HoldBuffer<P>,
}

/// Messages read from shared memory with their radio header, not yet decided.
type OnAir = ByClass<(TxMeta, Bsm), (TxMeta, Spat), (TxMeta, Map), (TxMeta, PlanEntry)>;

/// One intersection of the car's route.
struct Stop {
    id: u32,
    stop_line_m: f64,
    /// What the car carries on board of it.
    onboard: OnboardMap,
}

/// The car's on-board unit: its radio, the inbox of what it heard, its controller, the
/// safety envelope below it, and its BSM. One [`Obu::tick`] is
/// [`read_air`](Obu::read_air), [`decide`](Obu::decide), [`deliver`](Obu::deliver),
/// the controller's step, the envelope and [`send`](Obu::send).
struct Obu {
    ports: ObuPorts,
    me: u32,
    seed: u64,
    params: VehicleParams,
    /// Its radio and who drives it.
    kind: VehicleKind,
    /// Sorted ids of the fleet's cars: who may send a BSM.
    fleet_ids: Vec<u32>,
    lanes: usize,
    bsm_period: u64,
    radio: RadioReceiver,
    /// What arrived in shared memory but is not yet on the air for us: a message sent
    /// in tick k is decided in tick k + 1, whichever tick we happened to read it in,
    /// so decisions (and the recording) do not depend on scheduling.
    on_air: OnAir,
    /// Delivered, waiting for their delivery tick.
    delivered: ByClass<Bsm, Spat, Map, PlanEntry>,
    inbox: Inbox,
    /// The intersections in the order the car reaches them.
    route: Vec<Stop>,
    controller: Controller,
    /// Below the controller, whatever it is: see `vehicle::envelope`.
    envelope: Envelope,
    msg_cnt: u32,
    /// On the road (its first sensing came).
    entered: bool,
    /// A sensing read ahead of the tick it is for (a car that enters during the run
    /// may still be working through the ticks before its entry).
    early: Option<Sensed>,
}

impl Obu {
    fn new(args: &Args, fleet: &Fleet, faults: FaultPlan, ports: ObuPorts) -> Result<Self> {
        let car = fleet
            .car(args.id)
            .ok_or_else(|| anyhow!("car {} is not in {}", args.id, args.fleet.display()))?;
        let n = fleet.cars.len();
        let rsus = fleet.intersections.len();
        let max_latency_ticks = channel::latency_ticks(faults.max_latency_s(), args.step) as u64;
        let mut fleet_ids: Vec<u32> = fleet.cars.iter().map(|c| c.id).collect();
        fleet_ids.sort_unstable();
        let radio = RadioReceiver::new(
            args.id,
            Channel::new(faults, args.seed, args.step).with_rsu_ranges_m(fleet.rsu_ranges_m()),
            &fleet.node_ids(),
            args.step,
        )
        .with_decisions_per_tick(RunSize { vehicles: n, rsus }.decisions_per_tick());
        let route: Vec<Stop> = (0..rsus)
            .map(|i| {
                let at = &fleet.intersections[i];
                Stop {
                    id: at.id,
                    stop_line_m: at.stop_line_m,
                    onboard: OnboardMap::of_intersection(fleet, i),
                }
            })
            .collect();
        let onboard_maps: Vec<Map> = fleet
            .intersections
            .iter()
            .map(|at| fleet.map_message(at, 0, 0))
            .collect();
        let bsm_period = shared::msg::bsm_period_ticks(args.step);
        let held = (max_latency_ticks / bsm_period + 2) as usize;
        let controller = match (car.kind, args.policy) {
            (VehicleKind::Cv | VehicleKind::Hv, _) => Controller::Human(HumanDriver::new(
                fleet.human,
                car.params.clone(),
                fleet.road.speed_limit_mps,
                args.step,
                args.id,
                args.seed,
                route[0].stop_line_m,
            )),
            (VehicleKind::Cav, Policy::Ego) => {
                Controller::Ego(EgoController::new(car.params.clone(), args.step))
            }
            (VehicleKind::Cav, Policy::Coop) => Controller::Coop(CoopController::new(
                car.params.clone(),
                args.step,
                fleet.road.lane_change_s,
            )),
        };
        Ok(Self {
            ports,
            me: args.id,
            seed: args.seed,
            params: car.params.clone(),
            kind: car.kind,
            fleet_ids,
            lanes: fleet.road.lanes.len(),
            bsm_period,
            radio,
            on_air: ByClass {
                bsm: HoldBuffer::with_capacity(2 * n + 8),
                spat: HoldBuffer::with_capacity(8 * rsus),
                map: HoldBuffer::with_capacity(8 * rsus),
                plan: HoldBuffer::with_capacity(8 * rsus),
            },
            delivered: ByClass {
                bsm: HoldBuffer::with_capacity(n * held + 8),
                spat: HoldBuffer::with_capacity((held + 8) * rsus),
                map: HoldBuffer::with_capacity((held + 8) * rsus),
                plan: HoldBuffer::with_capacity(4 * held * rsus),
            },
            inbox: Inbox::with_route(n, &onboard_maps),
            controller,
            envelope: Envelope::new(route[0].onboard, car.params.clone(), args.step),
            route,
            msg_cnt: 0,
            entered: false,
            early: None,
        })
    }

    /// One tick: `Done` with whether the car's trip is over (it answers, then
    /// leaves), or `NotYet` before it is on the road.
    fn tick(&mut self, tick: &Tick) -> Result<Answer> {
        let k = tick.k;
        let Some(sensed) = self.sensing_for(k)? else {
            if self.entered {
                bail!("tick {k}: no sensed state from the plant");
            }
            self.listen_before_entry(k)?;
            return Ok(Answer::NotYet);
        };
        // On entering, everything shared memory holds is read, due or not: a process
        // that skipped the waiting tick of a BSM relay (it is not awaited before its
        // entry) would otherwise read that relay only with the next one, and decide
        // both in one tick (two BSMs of every car: more decisions than a sample
        // holds, under load only).
        self.read_air(k, !self.entered)?;
        if !self.kind.has_radio() {
            // No radio: what is on the air never reaches this car (nor its record).
            self.drop_due_by(k);
        }
        if !self.entered {
            self.entered = true;
            // What was sent before the tick before our entry is not on the air for
            // us, whichever waiting ticks our process got to read it in.
            if let Some(before) = k.checked_sub(1) {
                self.drop_due_by(before);
            }
        }
        if self.kind.has_radio() {
            self.decide(k, sensed.x_front_m - self.params.antenna_to_front_m)?;
            self.deliver(k);
        }
        self.follow_route(sensed.x_front_m);
        let (mut cmd, planned_arrival_s) = match &mut self.controller {
            Controller::Ego(c) => {
                let cmd = c.step(&sensed, &self.inbox);
                (cmd, c.planned_arrival_s())
            }
            Controller::Coop(c) => {
                let cmd = c.step(&sensed, &self.inbox);
                (cmd, c.planned_arrival_s(&self.inbox))
            }
            Controller::Human(h) => (h.step(&sensed), f64::NAN),
        };
        // The envelope is the automation's: a human drives without one.
        if !matches!(self.controller, Controller::Human(_)) {
            self.envelope.apply(&sensed, &self.inbox, &mut cmd);
        }
        self.send(tick, &sensed, cmd, planned_arrival_s)?;
        Ok(Answer::Done {
            trip_over: sensed.finished == 1,
        })
    }

    /// The plant's sensing for tick `k`: one per tick on the road, published before
    /// the tick. One for a later tick is kept for it.
    fn sensing_for(&mut self, k: u64) -> Result<Option<Sensed>> {
        if self.early.is_none() {
            let (sub, name) = (&self.ports.sensed, &self.ports.sensed_name);
            self.early = transport::receive_first(sub, name, |s| s.k >= k)?;
        }
        Ok(self.early.take_if(|s| s.k == k))
    }

    /// Before its entry the car hears nothing, but keeps its queues drained: what was
    /// sent from the tick before it enters on is on the air for it then, and what was
    /// sent earlier is dropped (here, and again on entering, for a process that
    /// started late and never saw the waiting ticks: it decided BSMs 10 ticks old in
    /// one run and not in another).
    fn listen_before_entry(&mut self, k: u64) -> Result<()> {
        self.read_air(k, true)?;
        self.drop_due_by(k);
        Ok(())
    }

    /// Drop, unheard, every message on the air due by tick `k`.
    fn drop_due_by(&mut self, k: u64) {
        let on_air = &mut self.on_air;
        on_air.bsm.release_due(k, |_| {});
        on_air.spat.release_due(k, |_| {});
        on_air.map.release_due(k, |_| {});
        on_air.plan.release_due(k, |_| {});
    }

    /// On an arterial: once the car's front has passed the stop line ahead, the next
    /// intersection is ahead. Its inbox, the envelope's map and the controller turn
    /// to it (the car departs from one signal into the approach of the next; past
    /// the last one it departs as at a lone intersection).
    fn follow_route(&mut self, x_front_m: f64) {
        let Some(next) = self.route.iter().position(|r| x_front_m < r.stop_line_m) else {
            return;
        };
        if next <= self.inbox.current() {
            return;
        }
        self.inbox.advance_to(next);
        self.envelope.approach(self.route[next].onboard);
        match &mut self.controller {
            Controller::Ego(c) => c.new_approach(),
            Controller::Coop(c) => c.new_approach(),
            Controller::Human(h) => h.new_approach(self.route[next].stop_line_m),
        }
    }

    /// What shared memory holds for us, put on the air: BSMs (relayed by the plant),
    /// SPaT and MAP on the tick after a BSM tick (or on any tick with `all`), and our
    /// own plan entry.
    fn read_air(&mut self, k: u64, all: bool) -> Result<()> {
        let (me, on_air) = (self.me, &mut self.on_air);
        if all || shared::msg::broadcast_arrival_tick(k, self.bsm_period) {
            transport::drain_slices(&self.ports.air, "air", |air| {
                for a in air.iter().filter(|a| a.bsm.id != me) {
                    on_air.bsm.hold(a.bsm.k + 1, (a.meta, a.bsm));
                }
            })?;
            transport::drain_air(&self.ports.spat, "spat", |meta, s| {
                on_air.spat.hold(s.k + 1, (meta, s));
            })?;
            transport::drain_air(&self.ports.map, "map", |meta, m| {
                on_air.map.hold(m.k + 1, (meta, m));
            })?;
        }
        // Of a plan, only the entry addressed to us is decided (the others are for
        // other cars; the application drops them unread).
        transport::drain_air(&self.ports.plan, "plan", |meta, e| {
            if e.id == me {
                on_air.plan.hold(e.k + 1, (meta, e));
            }
        })?;
        Ok(())
    }

    /// Receiver-side channel: every message on the air this tick is checked, then
    /// decided (the decisions go to the plant's recording); a delivered one becomes
    /// visible `latency` after the tick it was sent in, never in the same tick. A
    /// malformed one never reaches the controller.
    fn decide(&mut self, k: u64, my_x_m: f64) -> Result<()> {
        let (me, lanes, ids) = (self.me, self.lanes, &self.fleet_ids);
        let (radio, on_air, delivered) = (&mut self.radio, &mut self.on_air, &mut self.delivered);
        radio.start_tick();
        let heard = |class, sender, seq, sent_k, meta: TxMeta| Heard {
            class,
            sender,
            seq,
            sent_k,
            sender_true_x_m: meta.true_x_m,
            receiver_true_x_m: my_x_m,
        };
        on_air.bsm.release_due(k, |(meta, b)| {
            let ok = shared::radio::check_bsm(&b, ids, me, lanes).is_ok();
            let h = heard(MsgClass::Bsm, b.id, b.msg_cnt, b.k, meta);
            if let Some(due) = radio.hear(ok, &h) {
                delivered.bsm.hold(due, b);
            }
        });
        on_air.spat.release_due(k, |(meta, s)| {
            let ok = shared::radio::check_spat(&s).is_ok();
            let h = heard(MsgClass::Spat, meta.sender, s.msg_cnt, s.k, meta);
            if let Some(due) = radio.hear(ok, &h) {
                delivered.spat.hold(due, s);
            }
        });
        on_air.map.release_due(k, |(meta, m)| {
            let ok = shared::radio::check_map(&m, lanes).is_ok();
            let h = heard(MsgClass::Map, meta.sender, m.msg_cnt, m.k, meta);
            if let Some(due) = radio.hear(ok, &h) {
                delivered.map.hold(due, m);
            }
        });
        on_air.plan.release_due(k, |(meta, e)| {
            let ok = shared::radio::check_plan_entry(&e, ids, lanes).is_ok();
            let h = heard(MsgClass::Plan, meta.sender, e.k as u32, e.k, meta);
            if let Some(due) = radio.hear(ok, &h) {
                delivered.plan.hold(due, e);
            }
        });
        transport::send_slice(&self.ports.decisions, radio.tick_decisions(), "decisions")?;
        Ok(())
    }

    /// Messages whose delivery tick has come go into the inbox.
    fn deliver(&mut self, k: u64) {
        let (me, inbox) = (self.me, &mut self.inbox);
        self.delivered.bsm.release_due(k, |b| inbox.put_bsm(b));
        self.delivered.spat.release_due(k, |s| inbox.put_spat(s));
        self.delivered.map.release_due(k, |m| inbox.put_map(m));
        self.delivered
            .plan
            .release_due(k, |e| inbox.put_plan(me, e));
    }

    /// The BSM every BSM period while the trip lasts, and the command for this tick.
    fn send(&mut self, tick: &Tick, sensed: &Sensed, cmd: Command, planned_s: f64) -> Result<()> {
        if self.kind.has_radio() && tick.k.is_multiple_of(self.bsm_period) && sensed.finished == 0 {
            self.msg_cnt += 1;
            let arrival = (planned_s, self.route[self.inbox.current()].id);
            let mut bsm = bsm_of(sensed, &self.params, self.msg_cnt, arrival);
            let true_x_m = bsm.x_m;
            let plan = self.radio.channel().plan();
            // A GPS fault corrupts what the car reports, not where its radio is.
            bsm.x_m += plan.gps_error_m(self.seed, self.me, self.msg_cnt, tick.t_s);
            if plan.malformed_at(self.me, tick.t_s) {
                shared::radio::corrupt_bsm(&mut bsm, self.msg_cnt);
            }
            let meta = TxMeta {
                true_x_m,
                sender: self.me,
                _pad: 0,
            };
            transport::send_air(&self.ports.bsm, meta, bsm, "bsm")?;
        }
        transport::send(&self.ports.cmd, cmd, "cmd")?;
        Ok(())
    }
}
