//! `vehicle`: one vehicle's process. Started by `plant run`, never by hand.

use std::path::PathBuf;

use anyhow::{Context, Result, anyhow};
use clap::Parser;
use shared::channel::{self, Channel, HoldBuffer};
use shared::faults::FaultPlan;
use shared::fleet::Fleet;
use shared::msg::{Bsm, Decision, Map, MsgClass, PlanEntry, RSU_ID, Spat, TxMeta};
use shared::policy::Policy;
use shared::radio::{Heard, RadioReceiver};
use shared::transport::{self, Domain, Lockstep, Role, RunServices, RunSize, TickWait};
use vehicle::{CoopController, EgoController, Inbox, bsm_of};

/// Counts heap allocations per thread, to check the lockstep loop allocates nothing
/// per tick (`shared::alloc_count`).
#[global_allocator]
static ALLOC: shared::alloc_count::CountingAlloc = shared::alloc_count::CountingAlloc;

/// The controller chosen by `--policy`.
#[allow(clippy::large_enum_variant)] // one per process, never moved on the hot path
enum Controller {
    Ego(EgoController),
    Coop(CoopController),
}

#[derive(Parser, Debug)]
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
}

fn main() -> Result<()> {
    shared::transport::private_files_from_now_on();
    let args = Args::parse();
    let fleet = Fleet::from_file(&args.fleet).map_err(|e| anyhow!("{e}"))?;
    let car = fleet
        .car(args.id)
        .ok_or_else(|| anyhow!("car {} is not in {}", args.id, args.fleet.display()))?
        .clone();
    let domain = Domain::new(&args.run_id)?;
    let node = domain.node(&format!("vehicle_{}", args.id))?;
    let size = RunSize {
        vehicles: fleet.cars.len(),
    };
    let services = RunServices::build(&node, Role::Opener, size, &[args.id])?;
    let sensed_name = transport::sensed_service_name(args.id);
    let sensed_sub = transport::subscriber(&services.sensed[0], &sensed_name)?;
    let bsm_pub = transport::publisher(&services.bsm, "bsm")?;
    let air_sub = transport::slice_subscriber(&services.air, "air")?;
    let spat_sub = transport::subscriber(&services.spat, "spat")?;
    let map_sub = transport::subscriber(&services.map, "map")?;
    let cmd_pub = transport::publisher(&services.cmd, "cmd")?;
    let plan_sub = transport::subscriber_deep(&services.plan, "plan", size.plan_depth())?;
    let decision_pub =
        transport::slice_publisher(&services.decisions, "decisions", size.decisions_per_tick())?;
    let mut lockstep = Lockstep::new(&services, args.slot)?;
    if args.bare {
        return Ok(lockstep.answer_every_tick()?);
    }

    let faults = match &args.faults {
        Some(p) => FaultPlan::from_file(p).map_err(|e| anyhow!("{e}"))?,
        None => FaultPlan::ideal(),
    };
    let max_latency_ticks = channel::latency_ticks(faults.max_latency_s(), args.step) as u64;
    let senders: Vec<u32> = fleet.cars.iter().map(|c| c.id).chain([RSU_ID]).collect();
    let mut fleet_ids: Vec<u32> = fleet.cars.iter().map(|c| c.id).collect();
    fleet_ids.sort_unstable();
    let lanes = fleet.road.lanes.len();
    let mut radio = RadioReceiver::new(
        args.id,
        Channel::new(faults, args.seed, args.step),
        &senders,
        args.step,
    );
    let bsm_period = shared::msg::bsm_period_ticks(args.step);
    let held = (max_latency_ticks / bsm_period + 2) as usize;
    let mut bsm_hold: HoldBuffer<Bsm> = HoldBuffer::with_capacity(size.vehicles * held + 8);
    let mut spat_hold: HoldBuffer<Spat> = HoldBuffer::with_capacity(held + 8);
    let mut map_hold: HoldBuffer<Map> = HoldBuffer::with_capacity(held + 8);
    let mut inbox = Inbox::with_capacity(size.vehicles);
    let mut plan_hold: HoldBuffer<PlanEntry> = HoldBuffer::with_capacity(4 * held);
    let mut controller = match args.policy {
        Policy::Ego => Controller::Ego(EgoController::new(car.params.clone(), args.step)),
        Policy::Coop => Controller::Coop(CoopController::new(
            car.params.clone(),
            args.step,
            fleet.road.lane_change_s,
        )),
    };
    let mut msg_cnt = 0u32;
    // What arrived in shared memory but is not yet on the air for us: a message sent
    // in tick k is decided in tick k + 1, whichever tick we happened to read it in,
    // so decisions (and the recording) do not depend on scheduling.
    let mut air_bsm: HoldBuffer<(TxMeta, Bsm)> = HoldBuffer::with_capacity(2 * size.vehicles + 8);
    // This tick's decisions, sent to the plant's recording as one sample.
    let mut decided: Vec<Decision> = Vec::with_capacity(size.decisions_per_tick());
    let mut air_spat: HoldBuffer<(TxMeta, Spat)> = HoldBuffer::with_capacity(8);
    let mut air_map: HoldBuffer<(TxMeta, Map)> = HoldBuffer::with_capacity(8);
    let mut air_plan: HoldBuffer<(TxMeta, PlanEntry)> = HoldBuffer::with_capacity(8);

    let mut allocs = shared::alloc_count::TickAllocs::from_env(&format!("vehicle_{}", args.id));
    // Stop tick or an orphaned child: leave the loop, drop the ports, exit.
    while let TickWait::Tick(tick) = lockstep.wait_tick()? {
        let k = tick.k;
        // One sensing per tick, published before the tick: the first of tick k is it.
        let sensed = transport::receive_first(&sensed_sub, &sensed_name, |s| s.k == k)?
            .with_context(|| format!("tick {k}: no sensed state from the plant"))?;

        // Receiver-side channel: every message is decided (and the decision sent to
        // the plant's recording); a delivered one becomes visible `latency` after the
        // tick it was sent in, never in the same tick (DESIGN.md, "Time").
        let me = args.id;
        let my_x_m = sensed.x_front_m - car.params.antenna_to_front_m;
        let heard = |class, sender, seq, sent_k, meta: TxMeta| Heard {
            class,
            sender,
            seq,
            sent_k,
            sender_true_x_m: meta.true_x_m,
            receiver_true_x_m: my_x_m,
        };
        // A malformed message (`ok` false) is rejected before the channel decides
        // anything (its per-link state exists only for real senders), and never
        // reaches the controller.
        decided.clear();
        let mut decide = |ok: bool, class, sender, seq, sent_k, meta: TxMeta| -> Option<u64> {
            let h = heard(class, sender, seq, sent_k, meta);
            if !ok {
                decided.push(shared::radio::malformed(&h, me));
                return None;
            }
            let (d, due) = radio.receive(&h);
            decided.push(d);
            due
        };
        if shared::msg::broadcast_arrival_tick(k, bsm_period) {
            transport::drain_slices(&air_sub, "air", |on_air| {
                for a in on_air.iter().filter(|a| a.bsm.id != me) {
                    air_bsm.hold(a.bsm.k + 1, (a.meta, a.bsm));
                }
            })?;
        }
        if shared::msg::broadcast_arrival_tick(k, bsm_period) {
            transport::drain_air(&spat_sub, "spat", |meta, s| {
                air_spat.hold(s.k + 1, (meta, s));
            })?;
            transport::drain_air(&map_sub, "map", |meta, m| {
                air_map.hold(m.k + 1, (meta, m));
            })?;
        }
        // Of a plan, only the entry addressed to us is decided (the others are for
        // other cars; the application drops them unread).
        transport::drain_air(&plan_sub, "plan", |meta, e| {
            if e.id == me {
                air_plan.hold(e.k + 1, (meta, e));
            }
        })?;
        air_bsm.release_due(k, |(meta, b)| {
            let ok = shared::radio::check_bsm(&b, &fleet_ids, me, lanes).is_ok();
            if let Some(due) = decide(ok, MsgClass::Bsm, b.id, b.msg_cnt, b.k, meta) {
                bsm_hold.hold(due, b);
            }
        });
        air_spat.release_due(k, |(meta, s)| {
            let ok = shared::radio::check_spat(&s).is_ok();
            if let Some(due) = decide(ok, MsgClass::Spat, RSU_ID, s.msg_cnt, s.k, meta) {
                spat_hold.hold(due, s);
            }
        });
        air_map.release_due(k, |(meta, m)| {
            let ok = shared::radio::check_map(&m, lanes).is_ok();
            if let Some(due) = decide(ok, MsgClass::Map, RSU_ID, m.msg_cnt, m.k, meta) {
                map_hold.hold(due, m);
            }
        });
        air_plan.release_due(k, |(meta, e)| {
            let ok = shared::radio::check_plan_entry(&e, &fleet_ids, lanes).is_ok();
            if let Some(due) = decide(ok, MsgClass::Plan, RSU_ID, e.k as u32, e.k, meta) {
                plan_hold.hold(due, e);
            }
        });
        shared::radio::sort_decisions(&mut decided);
        transport::send_slice(&decision_pub, &decided, "decisions")?;
        bsm_hold.release_due(k, |b| inbox.put_bsm(b));
        spat_hold.release_due(k, |s| inbox.put_spat(s));
        map_hold.release_due(k, |m| inbox.put_map(m));
        plan_hold.release_due(k, |e| inbox.put_plan(me, e));

        let (cmd, planned_arrival_s) = match &mut controller {
            Controller::Ego(c) => {
                let cmd = c.step(&sensed, &inbox);
                (cmd, c.planned_arrival_s())
            }
            Controller::Coop(c) => {
                let cmd = c.step(&sensed, &inbox);
                (cmd, c.planned_arrival_s(&inbox))
            }
        };
        if k % bsm_period == 0 && sensed.finished == 0 {
            msg_cnt += 1;
            let mut bsm = bsm_of(&sensed, &car.params, msg_cnt, planned_arrival_s);
            let true_x_m = bsm.x_m;
            // A GPS fault corrupts what the car reports, not where its radio is.
            bsm.x_m += radio
                .channel()
                .plan()
                .gps_error_m(args.seed, me, msg_cnt, tick.t_s);
            if radio.channel().plan().malformed_at(me, tick.t_s) {
                shared::radio::corrupt_bsm(&mut bsm, msg_cnt);
            }
            transport::send_air(&bsm_pub, TxMeta { true_x_m }, bsm, "bsm")?;
        }
        transport::send(&cmd_pub, cmd, "cmd")?;
        lockstep.done()?;
        allocs.tick_done(k, false);
        // The trip is over: the plant no longer waits for this car, which leaves.
        if sensed.finished == 1 {
            break;
        }
    }
    allocs.finish().context("writing the allocation report")?;
    Ok(())
}
