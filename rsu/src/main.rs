//! `rsu`: the roadside unit process. Started by `plant run`, never by hand.

use std::path::PathBuf;

use anyhow::{Context, Result, anyhow};
use clap::Parser;
use shared::channel::{self, Channel, HoldBuffer};
use shared::faults::FaultPlan;
use shared::fleet::Fleet;
use shared::fleet::Intersection;
use shared::msg::{AirBsm, Bsm, Decision, Map, MsgClass, PlanEntry, Spat, Tick, TxMeta};
use shared::policy::Policy;
use shared::radio::{Heard, RadioReceiver};
use shared::signal::GreenWindow;
use transport::{Domain, Lockstep, Pub, Role, RunServices, RunSize, Sub, TickWait, WakeKind};

/// Counts heap allocations per thread, to check the lockstep loop allocates nothing
/// per tick (`transport::alloc_count`).
#[global_allocator]
static ALLOC: transport::alloc_count::CountingAlloc = transport::alloc_count::CountingAlloc;

#[derive(Parser, Debug)]
#[command(
    version,
    about = "The roadside unit of one run: SPaT, MAP and Coop-EAD plans, started by `plant run`"
)]
struct Args {
    #[arg(long)]
    run_id: String,
    #[arg(long)]
    fleet: PathBuf,
    #[arg(long)]
    step: f64,
    #[arg(long)]
    slot: usize,
    /// Which of the fleet's intersections this RSU serves (0-based, in the order
    /// cars reach them).
    #[arg(long, default_value_t = 0)]
    intersection: usize,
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
    /// `coop`: plan clusters from the BSMs heard; `ego`: signal only.
    #[arg(long, default_value_t = Policy::Ego)]
    policy: Policy,
}

/// Green windows the planner looks at: enough to place a fleet that needs several
/// cycles.
const WINDOWS_AHEAD: usize = 8;

fn main() -> Result<()> {
    let args = Args::parse();
    transport::die_with_the_plant(&args.run_id)?;
    transport::private_files_from_now_on();
    let fleet = Fleet::from_file(&args.fleet).map_err(|e| anyhow!("{e}"))?;
    if args.intersection >= fleet.intersections.len() {
        return Err(anyhow!(
            "--intersection {}: {} has {} intersection(s)",
            args.intersection,
            args.fleet.display(),
            fleet.intersections.len()
        ));
    }
    let domain = Domain::new(&args.run_id)?;
    let nodes = domain.nodes(&format!("rsu_{}", args.intersection), args.wake)?;
    let size = RunSize {
        vehicles: fleet.cars.len(),
        rsus: fleet.intersections.len(),
    };
    let services = RunServices::build(&nodes, Role::Opener, size, &[])?;
    let ports = RsuPorts::open(&services)?;
    let mut lockstep = Lockstep::new(&services, args.slot)?;
    if args.bare {
        return Ok(lockstep.answer_every_tick()?);
    }
    let faults = match &args.faults {
        Some(p) => FaultPlan::from_file(p).map_err(|e| anyhow!("{e}"))?,
        None => FaultPlan::ideal(),
    };
    let report_name = match fleet.intersections.len() {
        1 => "rsu".to_string(),
        _ => format!("rsu_{}", args.intersection),
    };
    let mut rsu = Rsu::new(&args, fleet, faults, ports);
    let mut allocs = transport::alloc_count::TickAllocs::from_env(&report_name);
    // Stop tick or an orphaned child: leave the loop, drop the ports, exit.
    while let TickWait::Tick(tick) = lockstep.wait_tick()? {
        let replanned = rsu.tick(&tick)?;
        lockstep.done().context("signalling done")?;
        // Planning anew (a car entered range, or lost its slot) is work per event,
        // not per tick: counted apart.
        allocs.tick_done(tick.k, replanned);
    }
    allocs.finish().context("writing the allocation report")?;
    Ok(())
}

/// The RSU's ports.
struct RsuPorts {
    spat: Pub<Spat, TxMeta>,
    map: Pub<Map, TxMeta>,
    plan: Pub<PlanEntry, TxMeta>,
    air: Sub<[AirBsm]>,
    decisions: Pub<[Decision]>,
}

impl RsuPorts {
    fn open(services: &RunServices) -> Result<Self> {
        Ok(Self {
            spat: transport::publisher(&services.spat, "spat")?,
            map: transport::publisher(&services.map, "map")?,
            plan: transport::publisher(&services.plan, "plan")?,
            air: transport::slice_subscriber(&services.air, "air")?,
            decisions: transport::slice_publisher(
                &services.decisions,
                "decisions",
                services.size.decisions_per_tick(),
            )?,
        })
    }
}

/// The RSU process: its radio, the signal's broadcasts and, under Coop-EAD, the
/// planner. One [`Rsu::tick`] is [`hear_bsms`](Rsu::hear_bsms),
/// [`broadcast_signal`](Rsu::broadcast_signal) and [`plan`](Rsu::plan).
struct Rsu {
    ports: RsuPorts,
    fleet: Fleet,
    /// The intersection it serves.
    at: Intersection,
    /// Its node id on the air (`shared::msg::rsu_id`).
    id: u32,
    radio: RadioReceiver,
    /// Sorted car ids: who may send a BSM.
    senders: Vec<u32>,
    lanes: usize,
    /// Where the RSU's antenna stands (the fleet's `rsu_x_m`), and its id.
    air: TxMeta,
    planner: Option<rsu::coop::CoopPlanner>,
    bsm_period: u64,
    spat_period: u64,
    map_period: u64,
    /// What arrived in shared memory but is not yet on the air for us.
    air_bsm: HoldBuffer<(TxMeta, Bsm)>,
    /// Delivered BSMs waiting for their delivery tick.
    bsm_hold: HoldBuffer<Bsm>,
    /// The latest BSM heard of each car.
    heard: Vec<Bsm>,
    windows: Vec<GreenWindow>,
    plan_out: Vec<PlanEntry>,
    spat_cnt: u32,
    map_cnt: u32,
}

impl Rsu {
    fn new(args: &Args, fleet: Fleet, faults: FaultPlan, ports: RsuPorts) -> Self {
        let n = fleet.cars.len();
        let at = fleet.intersections[args.intersection].clone();
        let id = shared::msg::rsu_id(args.intersection);
        let max_latency_ticks = channel::latency_ticks(faults.max_latency_s(), args.step) as u64;
        let mut senders: Vec<u32> = fleet.cars.iter().map(|c| c.id).collect();
        senders.sort_unstable();
        let size = RunSize {
            vehicles: n,
            rsus: fleet.intersections.len(),
        };
        let radio = RadioReceiver::new(
            id,
            Channel::new(faults, args.seed, args.step).with_rsu_ranges_m(fleet.rsu_ranges_m()),
            &senders,
            args.step,
        )
        .with_decisions_per_tick(size.decisions_per_tick());
        // SPaT goes out with the BSMs (receivers read both on the tick after).
        let bsm_period = shared::msg::bsm_period_ticks(args.step);
        let spat_period = bsm_period;
        let planner = (args.policy == Policy::Coop)
            .then(|| rsu::coop::CoopPlanner::new(&fleet, args.intersection, args.step));
        Self {
            ports,
            lanes: fleet.road.lanes.len(),
            air: TxMeta {
                true_x_m: at.rsu_x_m,
                sender: id,
                _pad: 0,
            },
            fleet,
            at,
            id,
            radio,
            senders,
            planner,
            bsm_period,
            spat_period,
            map_period: (1.0 / args.step).round().max(1.0) as u64,
            air_bsm: HoldBuffer::with_capacity(2 * n + 8),
            bsm_hold: HoldBuffer::with_capacity(
                n * (max_latency_ticks / spat_period + 2) as usize + 8,
            ),
            heard: Vec::with_capacity(n),
            windows: Vec::with_capacity(WINDOWS_AHEAD),
            plan_out: Vec::with_capacity(n),
            spat_cnt: 0,
            map_cnt: 0,
        }
    }

    /// One tick; true when the planner planned anew.
    fn tick(&mut self, tick: &Tick) -> Result<bool> {
        self.hear_bsms(tick.k)?;
        // A `malformed` fault on the RSU corrupts what it sends (fault injection).
        let malformed = self.radio.channel().plan().malformed_at(self.id, tick.t_s);
        self.broadcast_signal(tick, malformed)?;
        self.plan(tick, malformed)
    }

    /// The BSMs on the air: each decided by the RSU's channel (the decisions go to the
    /// plant), a delivered one kept from its delivery tick as the car's latest.
    fn hear_bsms(&mut self, k: u64) -> Result<()> {
        // A BSM sent in tick k is decided in tick k + 1, whichever tick it was read in.
        if shared::msg::broadcast_arrival_tick(k, self.bsm_period) {
            let air_bsm = &mut self.air_bsm;
            transport::drain_slices(&self.ports.air, "air", |on_air| {
                for a in on_air {
                    air_bsm.hold(a.bsm.k + 1, (a.meta, a.bsm));
                }
            })?;
        }
        let (radio, bsm_hold, senders) = (&mut self.radio, &mut self.bsm_hold, &self.senders);
        let (rsu_x_m, lanes, me) = (self.air.true_x_m, self.lanes, self.id);
        self.air_bsm.release_due(k, |(meta, b)| {
            let h = Heard {
                class: MsgClass::Bsm,
                sender: b.id,
                seq: b.msg_cnt,
                sent_k: b.k,
                sender_true_x_m: meta.true_x_m,
                receiver_true_x_m: rsu_x_m,
            };
            // Malformed: rejected before the channel, never planned from.
            let valid = shared::radio::check_bsm(&b, senders, me, lanes).is_ok();
            if let Some(due) = radio.hear(valid, &h) {
                bsm_hold.hold(due, b);
            }
        });
        transport::send_slice(
            &self.ports.decisions,
            self.radio.tick_decisions(),
            "decisions",
        )?;
        self.radio.start_tick();
        let heard = &mut self.heard;
        self.bsm_hold
            .release_due(k, |b| match heard.iter_mut().find(|h| h.id == b.id) {
                Some(h) if b.msg_cnt > h.msg_cnt => *h = b,
                Some(_) => {}
                None => heard.push(b),
            });
        Ok(())
    }

    /// SPaT every SPaT period, MAP every second.
    fn broadcast_signal(&mut self, tick: &Tick, malformed: bool) -> Result<()> {
        let k = tick.k;
        if k.is_multiple_of(self.spat_period) {
            self.spat_cnt += 1;
            let mut spat = rsu::spat_at(&self.at, k, tick.t_s, self.spat_cnt);
            if malformed {
                shared::radio::corrupt_spat(&mut spat, self.spat_cnt);
            }
            transport::send_air(&self.ports.spat, self.air, spat, "spat")?;
        }
        if k.is_multiple_of(self.map_period) {
            self.map_cnt += 1;
            let mut map = self.fleet.map_message(&self.at, k, self.map_cnt);
            if malformed {
                shared::radio::corrupt_map(&mut map, self.map_cnt);
            }
            transport::send_air(&self.ports.map, self.air, map, "map")?;
        }
        Ok(())
    }

    /// Coop-EAD: plan clusters from the BSMs heard and send one entry per car; true
    /// when the plan is new.
    fn plan(&mut self, tick: &Tick, malformed: bool) -> Result<bool> {
        let Some(p) = self.planner.as_mut() else {
            return Ok(false);
        };
        self.windows.clear();
        self.windows.extend(
            self.at
                .signal
                .green_windows_after(tick.t_s)
                .take(WINDOWS_AHEAD),
        );
        // Cars are heard in arrival order; plan in id order so the plan does not
        // depend on it.
        self.heard.sort_unstable_by_key(|b| b.id);
        self.plan_out.clear();
        let plan_before = p.plan_id();
        p.step(
            tick.k,
            tick.t_s,
            &self.heard,
            &self.windows,
            &mut self.plan_out,
        );
        let replanned = p.plan_id() != plan_before;
        for (n, e) in self.plan_out.iter_mut().enumerate() {
            if malformed {
                shared::radio::corrupt_plan_entry(e, n as u32 + 1);
            }
            transport::send_air(&self.ports.plan, self.air, *e, "plan")?;
        }
        Ok(replanned)
    }
}
