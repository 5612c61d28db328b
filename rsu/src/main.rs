//! `rsu`: the roadside unit process. Started by `plant run`, never by hand.

use std::path::PathBuf;

use anyhow::{Context, Result, anyhow};
use clap::Parser;
use shared::channel::{self, Channel, HoldBuffer};
use shared::faults::FaultPlan;
use shared::fleet::Fleet;
use shared::msg::{Bsm, Decision, MsgClass, PlanEntry, RSU_ID, TxMeta};
use shared::policy::Policy;
use shared::radio::{Heard, RadioReceiver};
use shared::signal::GreenWindow;
use shared::transport::{self, Domain, Lockstep, Role, RunServices, RunSize, TickWait};

/// Counts heap allocations per thread, to check the lockstep loop allocates nothing
/// per tick (`shared::alloc_count`).
#[global_allocator]
static ALLOC: shared::alloc_count::CountingAlloc = shared::alloc_count::CountingAlloc;

#[derive(Parser, Debug)]
struct Args {
    #[arg(long)]
    run_id: String,
    #[arg(long)]
    fleet: PathBuf,
    #[arg(long)]
    step: f64,
    #[arg(long)]
    slot: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Fault plan (TOML) the plant validated; without it the channel is ideal.
    #[arg(long)]
    faults: Option<PathBuf>,
    /// Benchmark baseline (`plant bench`): the same ports and wake-up path, and
    /// nothing else: answer every tick at once.
    #[arg(long)]
    bare: bool,
    /// `coop`: plan clusters from the BSMs heard; `ego`: signal only.
    #[arg(long, default_value_t = Policy::Ego)]
    policy: Policy,
}

/// Green windows the planner looks at: enough to place a fleet that needs several
/// cycles.
const WINDOWS_AHEAD: usize = 8;

fn main() -> Result<()> {
    shared::transport::private_files_from_now_on();
    let args = Args::parse();
    let fleet = Fleet::from_file(&args.fleet).map_err(|e| anyhow!("{e}"))?;
    let domain = Domain::new(&args.run_id)?;
    let node = domain.node("rsu")?;
    let size = RunSize {
        vehicles: fleet.cars.len(),
    };
    let services = RunServices::build(&node, Role::Opener, size, &[])?;
    let spat_pub = transport::publisher(&services.spat, "spat")?;
    let map_pub = transport::publisher(&services.map, "map")?;
    let plan_pub = transport::publisher(&services.plan, "plan")?;
    let air_sub = transport::slice_subscriber(&services.air, "air")?;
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
    let mut senders: Vec<u32> = fleet.cars.iter().map(|c| c.id).collect();
    senders.sort_unstable();
    let lanes = fleet.road.lanes.len();
    let mut radio = RadioReceiver::new(
        RSU_ID,
        Channel::new(faults, args.seed, args.step),
        &senders,
        args.step,
    );
    // The RSU's antenna stands at the stop line.
    let rsu_x_m = fleet.road.stop_line_m;
    let air = TxMeta { true_x_m: rsu_x_m };

    let coop = args.policy == Policy::Coop;
    let mut planner = coop.then(|| rsu::coop::CoopPlanner::new(&fleet, args.step));
    // SPaT goes out with the BSMs (receivers read both on the tick after).
    let bsm_period = shared::msg::bsm_period_ticks(args.step);
    let spat_period = bsm_period;
    let map_period = (1.0 / args.step).round().max(1.0) as u64;
    let mut bsm_hold: HoldBuffer<Bsm> = HoldBuffer::with_capacity(
        size.vehicles * (max_latency_ticks / spat_period + 2) as usize + 8,
    );
    let mut heard: Vec<Bsm> = Vec::with_capacity(size.vehicles);
    let mut windows: Vec<GreenWindow> = Vec::with_capacity(WINDOWS_AHEAD);
    let mut plan_out: Vec<PlanEntry> = Vec::with_capacity(size.vehicles);
    let (mut spat_cnt, mut map_cnt) = (0u32, 0u32);
    let mut air_bsm: HoldBuffer<(TxMeta, Bsm)> = HoldBuffer::with_capacity(2 * size.vehicles + 8);
    // This tick's decisions, sent to the plant's recording as one sample.
    let mut decided: Vec<Decision> = Vec::with_capacity(size.decisions_per_tick());

    let mut allocs = shared::alloc_count::TickAllocs::from_env("rsu");
    // Stop tick or an orphaned child: leave the loop, drop the ports, exit.
    while let TickWait::Tick(tick) = lockstep.wait_tick()? {
        let k = tick.k;
        let mut replanned = false;
        // A BSM sent in tick k is decided in tick k + 1, whichever tick it was read in.
        if shared::msg::broadcast_arrival_tick(k, bsm_period) {
            transport::drain_slices(&air_sub, "air", |on_air| {
                for a in on_air {
                    air_bsm.hold(a.bsm.k + 1, (a.meta, a.bsm));
                }
            })?;
        }
        air_bsm.release_due(k, |(meta, b)| {
            let h = Heard {
                class: MsgClass::Bsm,
                sender: b.id,
                seq: b.msg_cnt,
                sent_k: b.k,
                sender_true_x_m: meta.true_x_m,
                receiver_true_x_m: rsu_x_m,
            };
            // Malformed: rejected before the channel, never planned from.
            if shared::radio::check_bsm(&b, &senders, RSU_ID, lanes).is_err() {
                decided.push(shared::radio::malformed(&h, RSU_ID));
                return;
            }
            let (d, due) = radio.receive(&h);
            decided.push(d);
            if let Some(due) = due {
                bsm_hold.hold(due, b);
            }
        });
        shared::radio::sort_decisions(&mut decided);
        transport::send_slice(&decision_pub, &decided, "decisions")?;
        decided.clear();
        bsm_hold.release_due(k, |b| match heard.iter_mut().find(|h| h.id == b.id) {
            Some(h) if b.msg_cnt > h.msg_cnt => *h = b,
            Some(_) => {}
            None => heard.push(b),
        });
        // A `malformed` fault on the RSU corrupts what it sends (fault injection).
        let malformed = radio.channel().plan().malformed_at(RSU_ID, tick.t_s);
        if k % spat_period == 0 {
            spat_cnt += 1;
            let mut spat = rsu::spat_at(&fleet.signal, k, tick.t_s, spat_cnt);
            if malformed {
                shared::radio::corrupt_spat(&mut spat, spat_cnt);
            }
            transport::send_air(&spat_pub, air, spat, "spat")?;
        }
        if k % map_period == 0 {
            map_cnt += 1;
            let mut map = rsu::map_of(&fleet, k, map_cnt);
            if malformed {
                shared::radio::corrupt_map(&mut map, map_cnt);
            }
            transport::send_air(&map_pub, air, map, "map")?;
        }
        if let Some(p) = planner.as_mut() {
            windows.clear();
            windows.extend(
                fleet
                    .signal
                    .green_windows_after(tick.t_s)
                    .take(WINDOWS_AHEAD),
            );
            // Cars are heard in arrival order; plan in id order so the plan does not
            // depend on it.
            heard.sort_unstable_by_key(|b| b.id);
            plan_out.clear();
            let plan_before = p.plan_id();
            p.step(k, tick.t_s, &heard, &windows, &mut plan_out);
            replanned = p.plan_id() != plan_before;
            for (n, e) in plan_out.iter_mut().enumerate() {
                if malformed {
                    shared::radio::corrupt_plan_entry(e, n as u32 + 1);
                }
                transport::send_air(&plan_pub, air, *e, "plan")?;
            }
        }
        lockstep.done().context("signalling done")?;
        // Planning anew (a car entered range, or lost its slot) is work per event,
        // not per tick: counted apart.
        allocs.tick_done(k, replanned);
    }
    allocs.finish().context("writing the allocation report")?;
    Ok(())
}
