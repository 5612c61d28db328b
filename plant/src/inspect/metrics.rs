//! Metrics computed from a recording alone (`plant inspect metrics`):
//! crossings and their green windows, stops, collisions, red-light violations, the
//! smallest radar gap, speed/accel/jerk extremes, tractive energy (Eq. 19-21) per
//! trip, and the channel's delivery statistics.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, anyhow};
use serde::Serialize;
use shared::dynamics;
use shared::emissions::{EmissionClass, Emissions};
use shared::fleet::Fleet;
use shared::msg::{PlanEntry, Role};
use shared::signal::PhaseState;

use crate::inspect::corridor::{Corridor, CorridorPass, Crossed, PerCar, Trip};

mod table;
use crate::recording::reader::Item;
use crate::recording::tally::{DecisionOutcomes, RadioTally, find};
use crate::recording::writer::{RUN_METADATA, topic};
use crate::world::{EventKind, PlantEvent};
pub use table::table;

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct VehicleMetrics {
    pub id: u32,
    /// Who drives it: `cav`, `cv` or `hv`.
    pub kind: shared::fleet::VehicleKind,
    /// Lane at the start of the trip.
    pub lane: String,
    /// Lane the car crossed the stop line in (differs after a lane change).
    pub cross_lane: Option<String>,
    /// Window whose [start, end + yellow] holds the crossing; None if it never crossed.
    pub green_index: Option<u32>,
    pub cross_time_s: Option<f64>,
    /// The crossing happened in yellow (counted for its green window).
    pub crossed_in_yellow: bool,
    /// Times the car came to a standstill (speed below 0.1 m/s after moving).
    pub stops: u32,
    /// Time spent standing (below 0.1 m/s) on the road, s: SUMO's tripinfo
    /// `waitingTime`.
    pub waiting_time_s: f64,
    /// Time lost to driving below the ideal speed, s: the sum over steps of
    /// dt (1 - v / v_ideal), v_ideal the speed limit (a human's times its speed
    /// factor): SUMO's tripinfo `timeLoss`.
    pub time_loss_s: f64,
    pub finished: bool,
    /// Fuel energy over the trip (fuel mass x lower heating value), kJ: the paper's
    /// "Energy" (paper-notes, Table V).
    pub energy_kj: f64,
    /// Tractive energy at the wheels over the trip, Eq. 19-21, kJ.
    pub tractive_energy_kj: f64,
    /// Trip emissions from the HBEFA4 model of the car's emission class (g).
    pub fuel_g: f64,
    pub co2_g: f64,
    pub co_g: f64,
    pub hc_g: f64,
    pub nox_g: f64,
    pub pm_g: f64,
    pub max_speed_mps: f64,
    pub max_abs_accel_mps2: f64,
    pub max_abs_jerk_mps3: f64,
    /// Smallest radar gap to the car ahead before the trip ended; None if never led.
    pub min_gap_m: Option<f64>,
    /// Coop-EAD: the car's entry of the last cluster plan before it crossed.
    pub plan: Option<PlannedSlot>,
    /// Its trip along the corridor: entry, exit, delay, every stop line crossed.
    pub trip: Trip,
}

/// What the RSU's plan said for a car.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PlannedSlot {
    pub plan_id: u32,
    /// Green window index of the cluster.
    pub cluster: u32,
    pub role: String,
    pub lane: String,
    pub seq: u32,
    pub arrival_s: f64,
    /// The cluster leaves the line as a queue discharge (its headways shrink).
    pub discharge: bool,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Totals {
    pub crossed_first_green: u32,
    pub crossed_in_yellow: u32,
    pub collisions: u32,
    /// By automated cars (`cav`): what our controllers must never do.
    pub red_light_violations: u32,
    /// By human drivers (`cv`, `hv`), counted apart: a human model may run a red.
    pub human_red_light_violations: u32,
    /// Times a car stood or crawled past the stop line for 10 s (blocking it).
    pub stalled_past_line: u32,
    /// The smallest radar gap of an automated car (`cav`): d_safe is our
    /// controllers' bound.
    pub min_gap_m: Option<f64>,
    /// The smallest gap of a human driver (`cv`, `hv`), apart: its model keeps its
    /// own standstill gap (IDM's s0, SUMO's minGap).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub human_min_gap_m: Option<f64>,
    /// Means per vehicle, over the finished trips (an unfinished trip's energy is a
    /// part of a trip); over every vehicle when none finished.
    pub energy_kj: f64,
    pub tractive_energy_kj: f64,
    pub fuel_g: f64,
    pub co2_g: f64,
    pub co_g: f64,
    pub hc_g: f64,
    pub nox_g: f64,
    pub pm_g: f64,
    pub max_speed_mps: f64,
    pub max_abs_accel_mps2: f64,
    pub max_abs_jerk_mps3: f64,
    pub finished: u32,
    /// Trips not finished when the recording ends.
    pub unfinished: u32,
}

impl Totals {
    /// What makes a run unsafe, counted: collisions, red-light violations and trips
    /// that never finished (a gap below d_safe is the min gap's to tell).
    pub fn safety_violations(&self) -> u32 {
        self.collisions + self.red_light_violations + self.unfinished
    }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Latency {
    pub mean: f64,
    pub p99: f64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ChannelMetrics {
    /// Broadcast messages sent (BSM, SPaT, MAP).
    pub sent: u64,
    /// Receptions decided (one per message per receiver) and how many delivered.
    pub receptions: u64,
    pub delivered: u64,
    /// Dropped receptions by cause (out_of_range, fading, random_loss, burst, scheduled).
    pub dropped: BTreeMap<String, u64>,
    pub delivery_ratio: f64,
    pub latency_ms: Latency,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Metrics {
    pub policy: String,
    pub seed: u64,
    pub step_s: f64,
    pub sim_duration_s: f64,
    /// Emission class of the fleet's default vehicle (cars may override it).
    pub emission_class: String,
    pub vehicles: Vec<VehicleMetrics>,
    pub totals: Totals,
    pub channel: ChannelMetrics,
    /// Per intersection (throughput per green, queues, spillback) and corridor totals.
    pub corridor: Corridor,
    /// Set when the recording was cut short or damaged: what was lost.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording_warning: Option<String>,
}

impl Metrics {
    /// More than the paper's scenario (several signals, or cars entering during the
    /// run): the reports then print the corridor's figures.
    pub fn is_corridor(&self) -> bool {
        crate::inspect::corridor::is_corridor(
            self.corridor.intersections.len(),
            self.vehicles.iter().map(|v| &v.trip),
        )
    }
}

#[derive(Default)]
struct Acc {
    last_speed: f64,
    moving: bool,
    last_accel: Option<f64>,
    stops: u32,
    waiting_s: f64,
    time_loss_s: f64,
    energy_j: f64,
    emissions: Emissions,
    max_speed: f64,
    max_accel: f64,
    max_jerk: f64,
    min_gap: Option<f64>,
    finished: bool,
    trip_finished: bool,
    lane: usize,
    cross_lane: Option<usize>,
    plan: Option<PlannedSlot>,
    cross: Option<(f64, Option<u32>, bool)>,
}

/// A message decoded as the type that was recorded (plan entries and events: few).
fn decode<T: serde::de::DeserializeOwned>(msg: &mcap::Message<'_>) -> Result<T> {
    serde_json::from_slice(&msg.data)
        .with_context(|| format!("decoding a message on {}", msg.channel.topic))
}

/// Metrics of the recording at `path`, in one streaming pass. A recording cut short
/// gives the metrics of what it holds, and says so in `recording_warning`.
pub fn from_file(path: &Path) -> Result<Metrics> {
    let mut pass: Option<Pass> = None;
    let ending = crate::recording::reader::for_each(path, |item| {
        match item {
            Item::Metadata(m) if m.name == RUN_METADATA && pass.is_none() => {
                pass = Some(Pass::new(&m.metadata)?);
            }
            Item::Message(msg) => {
                let Some(p) = pass.as_mut() else {
                    return Err(anyhow!("a message comes before the run metadata"));
                };
                p.message(msg)?;
            }
            Item::Metadata(_) => {}
        }
        Ok(true)
    })?;
    let Some(pass) = pass else {
        return Err(crate::recording::reader::ReadError::Content {
            path: path.to_path_buf(),
            why: format!(
                "the recording has no `{RUN_METADATA}` metadata{}",
                if ending.is_complete() {
                    ""
                } else {
                    " (it is cut short before it)"
                }
            ),
        }
        .into());
    };
    let mut m = pass.finish();
    m.recording_warning = ending.warning(path);
    Ok(m)
}

/// The state of one pass over a recording.
struct Pass {
    fleet: Fleet,
    step_s: f64,
    seed: u64,
    policy: String,
    index: BTreeMap<u32, usize>,
    acc: Vec<Acc>,
    classes: Vec<EmissionClass>,
    collisions: u32,
    red: u32,
    human_red: u32,
    stalled: u32,
    radio: RadioTally,
    /// Delivered receptions by latency in plant ticks (latencies are quantised to
    /// the step, so this is exact and its size bounded by the largest latency).
    latency_ticks: BTreeMap<u64, u64>,
    last_ns: u64,
    corridor: CorridorPass,
}

impl Pass {
    fn new(meta: &BTreeMap<String, String>) -> Result<Self> {
        let get = |k: &str| {
            meta.get(k)
                .cloned()
                .ok_or_else(|| anyhow!("the recording's run metadata lacks `{k}`"))
        };
        let fleet = Fleet::from_toml_str(&get("fleet_toml")?, "<recording metadata>")
            .map_err(|e| anyhow!("{e}"))?;
        let step_s: f64 = get("step_s")?.parse().context("step_s metadata")?;
        let seed: u64 = get("seed")?.parse().context("seed metadata")?;
        let policy = get("policy")?;
        let index: BTreeMap<u32, usize> = fleet
            .cars
            .iter()
            .enumerate()
            .map(|(i, c)| (c.id, i))
            .collect();
        let acc: Vec<Acc> = fleet.cars.iter().map(|_| Acc::default()).collect();
        let classes = fleet
            .cars
            .iter()
            .map(|c| EmissionClass::by_name(&c.params.emission_class))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| anyhow!("{e}"))?;
        Ok(Self {
            corridor: CorridorPass::new(&fleet, step_s),
            fleet,
            step_s,
            seed,
            policy,
            index,
            acc,
            classes,
            collisions: 0,
            red: 0,
            human_red: 0,
            stalled: 0,
            radio: RadioTally::default(),
            latency_ticks: BTreeMap::new(),
            last_ns: 0,
        })
    }

    fn message(&mut self, msg: &mcap::Message<'_>) -> Result<()> {
        self.last_ns = self.last_ns.max(msg.log_time);
        let topic = msg.channel.topic.as_str();
        if let Some(rest) = topic.strip_prefix("/vehicle/") {
            return self.vehicle_message(rest, msg);
        }
        match topic {
            topic::SPAT | topic::MAP => self.radio.broadcast(),
            topic::PLAN => self.plan_entry(&decode(msg)?),
            topic::DECISIONS => self.decisions(&DecisionOutcomes::decode(&msg.data, topic)?),
            topic::EVENTS => self.event(&decode(msg)?),
            _ => {}
        }
        Ok(())
    }

    /// `/vehicle/<id>/<kind>`: a car's sensing (most of a recording) or a BSM sent.
    fn vehicle_message(&mut self, rest: &str, msg: &mcap::Message<'_>) -> Result<()> {
        let Some((id, kind)) = rest.split_once('/') else {
            return Ok(());
        };
        let Some(&i) = id.parse::<u32>().ok().and_then(|id| self.index.get(&id)) else {
            return Ok(());
        };
        match kind {
            "sensed" => {
                if self.acc[i].finished {
                    return Ok(());
                }
                // Most of a recording: read only the fields used, by the fast path
                // when the message is as the recorder writes it.
                let v = match SensedFields::scan(&msg.data) {
                    Some(v) => v,
                    None => serde_json::from_slice(&msg.data)
                        .with_context(|| format!("decoding a message on {}", msg.channel.topic))?,
                };
                let params = &self.fleet.cars[i].params;
                if v.finished == 0 {
                    self.corridor.sensed(
                        msg.log_time,
                        v.lane as usize,
                        v.x_front_m.unwrap_or(f64::NAN),
                        v.speed_mps.unwrap_or(0.0),
                        params.length_m(),
                    );
                }
                let ideal_mps = ideal_speed_mps(&self.fleet, i);
                sensed(
                    &mut self.acc[i],
                    &v,
                    params,
                    &self.classes[i],
                    (self.step_s, ideal_mps),
                )
            }
            "bsm" => self.radio.broadcast(),
            _ => {}
        }
        Ok(())
    }

    /// A plan entry: the slot a car was last planned, until it crosses.
    fn plan_entry(&mut self, e: &PlanEntry) {
        let Some(&i) = self.index.get(&e.id) else {
            return;
        };
        // The first intersection's plan, until the car crosses it.
        if self.acc[i].cross.is_some() || e.intersection_id != self.fleet.first().id {
            return;
        }
        let role = match Role::from_u8(e.role) {
            Some(Role::ClusterLeader) => "cluster_leader",
            Some(Role::StringLeader) => "string_leader",
            _ => "follower",
        };
        self.acc[i].plan = Some(PlannedSlot {
            plan_id: e.plan_id,
            cluster: e.cluster,
            role: role.to_string(),
            lane: self
                .fleet
                .road
                .lanes
                .get(usize::from(e.lane))
                .cloned()
                .unwrap_or_default(),
            seq: u32::from(e.seq),
            arrival_s: e.planned_arrival_s,
            discharge: e.discharge == 1,
        });
    }

    /// One receiver's decisions of a tick: receptions, latencies, drops by reason.
    fn decisions(&mut self, o: &DecisionOutcomes) {
        self.radio.outcomes(o);
        for (&delivered, &latency) in o.delivered.iter().zip(&o.latency_ticks) {
            if delivered == 1 {
                *self.latency_ticks.entry(latency).or_insert(0) += 1;
            }
        }
    }

    /// A plant event (decoded as the type the plant records): collisions, red-light
    /// violations, trips finished, crossings.
    fn event(&mut self, e: &PlantEvent) {
        let slot = self.index.get(&e.car).copied();
        match (&e.kind, slot) {
            (EventKind::Collision { .. }, _) => self.collisions += 1,
            (EventKind::RedLightViolation { .. }, Some(i)) if !self.fleet.cars[i].kind.is_cav() => {
                self.human_red += 1;
            }
            (EventKind::RedLightViolation { .. }, _) => self.red += 1,
            (EventKind::StalledPastLine { .. }, _) => self.stalled += 1,
            (EventKind::TripFinished, Some(i)) => {
                self.acc[i].trip_finished = true;
                self.corridor.finished(i, e.k);
            }
            (EventKind::Entered { delay_s }, Some(i)) => self.corridor.entered(i, e.k, *delay_s),
            (
                EventKind::Crossing {
                    t_s,
                    state,
                    green_index,
                    intersection,
                },
                Some(i),
            ) => {
                let in_yellow = *state == PhaseState::Yellow;
                self.corridor.crossed(
                    i,
                    Crossed {
                        intersection: *intersection,
                        t_s: *t_s,
                        green_index: *green_index,
                        in_yellow,
                    },
                );
                if *intersection == self.fleet.first().id {
                    let a = &mut self.acc[i];
                    a.cross = Some((*t_s, *green_index, in_yellow));
                    a.cross_lane = Some(a.lane);
                }
            }
            _ => {}
        }
    }

    fn finish(self) -> Metrics {
        let Self {
            fleet,
            step_s,
            seed,
            policy,
            acc,
            classes,
            collisions,
            red,
            human_red,
            stalled,
            radio,
            latency_ticks,
            last_ns,
            mut corridor,
            ..
        } = self;
        let fuel_co2_g: Vec<(f64, f64)> = acc
            .iter()
            .map(|a| (a.emissions.fuel_g, a.emissions.co2_g))
            .collect();
        let trips = corridor.trips(&fleet, &fuel_co2_g);
        let vehicles: Vec<VehicleMetrics> = fleet
            .cars
            .iter()
            .zip(&acc)
            .zip(trips)
            .enumerate()
            .map(|(i, ((c, a), trip))| VehicleMetrics {
                id: c.id,
                kind: c.kind,
                lane: fleet.road.lanes[c.lane].clone(),
                cross_lane: a.cross_lane.and_then(|l| fleet.road.lanes.get(l).cloned()),
                green_index: a.cross.and_then(|x| x.1),
                cross_time_s: a.cross.map(|x| x.0),
                crossed_in_yellow: a.cross.is_some_and(|x| x.2),
                stops: a.stops,
                waiting_time_s: a.waiting_s,
                time_loss_s: a.time_loss_s,
                finished: a.trip_finished,
                energy_kj: classes[i].fuel_energy_kj(&a.emissions),
                tractive_energy_kj: a.energy_j / 1e3,
                fuel_g: a.emissions.fuel_g,
                co2_g: a.emissions.co2_g,
                co_g: a.emissions.co_g,
                hc_g: a.emissions.hc_g,
                nox_g: a.emissions.nox_g,
                pm_g: a.emissions.pm_g,
                max_speed_mps: a.max_speed,
                max_abs_accel_mps2: a.max_accel,
                max_abs_jerk_mps3: a.max_jerk,
                min_gap_m: a.min_gap,
                plan: a.plan.clone(),
                trip,
            })
            .collect();
        let mut totals = totals_of(&vehicles, collisions, red, stalled);
        totals.human_red_light_violations = human_red;
        let trips: Vec<Trip> = vehicles.iter().map(|v| v.trip.clone()).collect();
        let per_car: Vec<PerCar> = vehicles
            .iter()
            .map(|v| PerCar {
                stops: v.stops,
                waiting_time_s: v.waiting_time_s,
                time_loss_s: v.time_loss_s,
                fuel_g: v.fuel_g,
                co2_g: v.co2_g,
                energy_kj: v.energy_kj,
            })
            .collect();
        let corridor = corridor.finish(&trips, &per_car);
        let channel = channel_metrics(radio, &latency_ticks, step_s);
        Metrics {
            policy,
            seed,
            step_s,
            sim_duration_s: last_ns as f64 / 1e9,
            emission_class: fleet.defaults.emission_class.clone(),
            vehicles,
            totals,
            channel,
            corridor,
            recording_warning: None,
        }
    }
}

/// The channel's delivery statistics from the tally and the latency histogram.
fn channel_metrics(
    radio: RadioTally,
    latency_ticks: &BTreeMap<u64, u64>,
    step_s: f64,
) -> ChannelMetrics {
    let RadioTally {
        delivered,
        dropped,
        receptions,
        sent,
    } = radio;
    let latency_sum_ms: f64 = latency_ticks
        .iter()
        .map(|(t, n)| *t as f64 * step_s * 1e3 * *n as f64)
        .sum();
    ChannelMetrics {
        sent,
        receptions,
        delivered,
        dropped,
        delivery_ratio: if receptions == 0 {
            0.0
        } else {
            delivered as f64 / receptions as f64
        },
        latency_ms: Latency {
            mean: if delivered == 0 {
                0.0
            } else {
                latency_sum_ms / delivered as f64
            },
            p99: percentile_ticks(latency_ticks, 0.99) as f64 * step_s * 1e3,
        },
    }
}

/// The fields of a `Sensed` message the metrics use (NaN is recorded as null).
#[derive(Debug, PartialEq, serde::Deserialize)]
struct SensedFields {
    lane: u64,
    finished: u64,
    has_lead: u64,
    x_front_m: Option<f64>,
    speed_mps: Option<f64>,
    accel_mps2: Option<f64>,
    gap_m: Option<f64>,
}

impl SensedFields {
    /// The fields straight from the JSON the recorder writes (keys in the order of
    /// `shared::msg::Sensed`, numbers or null): parsing whole objects with serde was
    /// most of the time `inspect metrics` took. `None` for anything else (a file from
    /// elsewhere, other spacing, a damaged value); the caller then parses it fully, so
    /// this only decides how fast, never what is accepted.
    fn scan(data: &[u8]) -> Option<Self> {
        let mut at = 0;
        let mut next = |key: &[u8]| -> Option<&[u8]> {
            let from = at + find(data.get(at..)?, key)? + key.len();
            let len = data
                .get(from..)?
                .iter()
                .position(|&c| c == b',' || c == b'}')?;
            at = from + len;
            data.get(from..at)
        };
        let int = |v: &[u8]| std::str::from_utf8(v).ok()?.parse::<u64>().ok();
        let num = |v: &[u8]| -> Option<Option<f64>> {
            if v == b"null" {
                return Some(None);
            }
            let x = std::str::from_utf8(v).ok()?.parse::<f64>().ok()?;
            x.is_finite().then_some(Some(x))
        };
        let lane = int(next(b"\"lane\":")?)?;
        let finished = int(next(b"\"finished\":")?)?;
        let has_lead = int(next(b"\"has_lead\":")?)?;
        let x_front_m = num(next(b"\"x_front_m\":")?)?;
        let speed_mps = num(next(b"\"speed_mps\":")?)?;
        let accel_mps2 = num(next(b"\"accel_mps2\":")?)?;
        let gap_m = num(next(b"\"gap_m\":")?)?;
        Some(Self {
            lane,
            finished,
            has_lead,
            x_front_m,
            speed_mps,
            accel_mps2,
            gap_m,
        })
    }
}

fn sensed(
    a: &mut Acc,
    v: &SensedFields,
    p: &shared::fleet::VehicleParams,
    class: &EmissionClass,
    (step_s, ideal_mps): (f64, f64),
) {
    if a.finished {
        return;
    }
    if v.finished == 1 {
        a.finished = true;
        return;
    }
    a.lane = v.lane as usize;
    let speed = v.speed_mps.unwrap_or(0.0);
    let accel = v.accel_mps2.unwrap_or(0.0);
    a.energy_j += dynamics::tractive_power_w(p, accel, speed) * step_s;
    a.emissions
        .add(&class.rates_g_per_s(speed, accel).scaled(step_s));
    a.max_speed = a.max_speed.max(speed);
    a.max_accel = a.max_accel.max(accel.abs());
    // Jerk while moving: coming to rest, brakes hold the car and the deceleration
    // drops to zero within a step, which is a standstill, not a control action.
    if let Some(last) = a.last_accel
        && speed > STANDSTILL_MPS
        && a.last_speed > STANDSTILL_MPS
    {
        a.max_jerk = a.max_jerk.max((accel - last).abs() / step_s);
    }
    a.last_accel = Some(accel);
    if speed > 0.5 {
        a.moving = true;
    } else if speed < STANDSTILL_MPS && a.moving && a.last_speed >= STANDSTILL_MPS {
        a.stops += 1;
        a.moving = false;
    }
    a.last_speed = speed;
    if speed < STANDSTILL_MPS {
        a.waiting_s += step_s;
    }
    if ideal_mps > 0.0 {
        a.time_loss_s += step_s * (1.0 - speed / ideal_mps).max(0.0);
    }
    if v.has_lead == 1
        && let Some(g) = v.gap_m
    {
        a.min_gap = Some(a.min_gap.map_or(g, |m: f64| m.min(g)));
    }
}

/// Below this speed a car counts as standing (the queues' halting speed too).
const STANDSTILL_MPS: f64 = crate::inspect::corridor::HALTING_MPS;

/// The speed car `i` would drive on an empty road: the limit, times the driver's
/// speed factor for a human (SUMO's ideal speed for `timeLoss` includes it).
fn ideal_speed_mps(fleet: &Fleet, i: usize) -> f64 {
    let limit = fleet.road.speed_limit_mps;
    match fleet.cars[i].kind {
        shared::fleet::VehicleKind::Cav => limit,
        _ => limit * fleet.human.speed_factor,
    }
}

/// The `q` quantile of a histogram (nearest rank, as `percentile`).
fn percentile_ticks(hist: &BTreeMap<u64, u64>, q: f64) -> u64 {
    let n: u64 = hist.values().sum();
    if n == 0 {
        return 0;
    }
    let rank = ((n as f64 - 1.0) * q).round() as u64;
    let mut seen = 0;
    for (t, c) in hist {
        seen += c;
        if seen > rank {
            return *t;
        }
    }
    0
}

/// The fleet's totals: cars through the first green, safety figures, means per car.
fn totals_of(vehicles: &[VehicleMetrics], collisions: u32, red: u32, stalled: u32) -> Totals {
    let fold_max = |g: fn(&VehicleMetrics) -> f64| vehicles.iter().map(g).fold(0.0, f64::max);
    let any_finished = vehicles.iter().any(|v| v.finished);
    let counted = || vehicles.iter().filter(move |v| v.finished || !any_finished);
    let n = counted().count().max(1) as f64;
    let mean = |g: fn(&VehicleMetrics) -> f64| counted().map(g).sum::<f64>() / n;
    Totals {
        crossed_first_green: vehicles.iter().filter(|v| v.green_index == Some(0)).count() as u32,
        crossed_in_yellow: vehicles.iter().filter(|v| v.crossed_in_yellow).count() as u32,
        collisions,
        red_light_violations: red,
        human_red_light_violations: 0,
        stalled_past_line: stalled,
        min_gap_m: vehicles
            .iter()
            .filter(|v| v.kind.is_cav())
            .filter_map(|v| v.min_gap_m)
            .reduce(f64::min),
        human_min_gap_m: vehicles
            .iter()
            .filter(|v| !v.kind.is_cav())
            .filter_map(|v| v.min_gap_m)
            .reduce(f64::min),
        energy_kj: mean(|v| v.energy_kj),
        tractive_energy_kj: mean(|v| v.tractive_energy_kj),
        fuel_g: mean(|v| v.fuel_g),
        co2_g: mean(|v| v.co2_g),
        co_g: mean(|v| v.co_g),
        hc_g: mean(|v| v.hc_g),
        nox_g: mean(|v| v.nox_g),
        pm_g: mean(|v| v.pm_g),
        max_speed_mps: fold_max(|v| v.max_speed_mps),
        max_abs_accel_mps2: fold_max(|v| v.max_abs_accel_mps2),
        max_abs_jerk_mps3: fold_max(|v| v.max_abs_jerk_mps3),
        finished: vehicles.iter().filter(|v| v.finished).count() as u32,
        unfinished: vehicles.iter().filter(|v| !v.finished).count() as u32,
    }
}

#[cfg(test)]
mod tests;
