//! Corridor metrics (`plant inspect metrics`, `plant compare`): what a traffic engineer
//! reads of an arterial. Per car its travel time, its delay against free flow and its
//! fuel per km; per intersection the cars through each green, the queue of every lane
//! of its approach over time and its maximum, and spillback (a queue reaching back into
//! the upstream intersection's box); corridor totals.
//!
//! A queue is measured as SUMO's queue output measures `queueing_length`: from the stop
//! line to the rear bumper of the last standing car (speed below 0.1 m/s, SUMO's halting
//! speed) whose next stop line it is, in its lane.

use std::fmt::Write as _;

use serde::Serialize;
use shared::fleet::Fleet;

use crate::world::INTERSECTION_BOX_M;

/// Below this speed a car stands (SUMO's `SUMO_const_haltingSpeed`).
pub const HALTING_MPS: f64 = 0.1;

/// One stop line crossed by a car.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Crossed {
    /// J2735 id of the intersection.
    pub intersection: u32,
    pub t_s: f64,
    /// Window whose [start, end + yellow] holds the crossing.
    pub green_index: Option<u32>,
    pub in_yellow: bool,
}

/// A car's trip along the corridor.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Trip {
    /// When the car came onto the road (its `Entered` event: after a delayed entry,
    /// later than its flow released it; else its `enter_s`), s.
    pub entered_s: f64,
    /// When its trip ended past the last stop line; None if it did not.
    pub exit_s: Option<f64>,
    /// From where it entered to `exit_distance_m` past the last stop line, m.
    pub trip_m: f64,
    pub travel_time_s: Option<f64>,
    /// Travel time minus the trip's length at the speed limit (free flow), s.
    pub delay_s: Option<f64>,
    pub fuel_g_per_km: Option<f64>,
    pub co2_g_per_km: Option<f64>,
    /// Every stop line it crossed, in order.
    pub crossings: Vec<Crossed>,
}

/// Cars through one green window of an intersection.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct GreenCount {
    /// 0 for the first green of the plan.
    pub green_index: u32,
    pub cars: u32,
}

/// The queue of one lane of an intersection's approach.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LaneQueue {
    pub lane: String,
    pub max_queue_m: f64,
    /// Standing cars at the moment of the longest queue.
    pub max_queue_vehicles: u32,
    pub max_queue_at_s: f64,
    /// Time the queue reached back into the upstream intersection's box, s (always 0
    /// at the first intersection, which has none upstream).
    pub spillback_s: f64,
    /// Times it started to.
    pub spillback_episodes: u32,
    /// The longest queue within each second of the run (index: whole seconds), m.
    pub queue_m_per_s: Vec<f64>,
}

/// One intersection of the corridor.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct IntersectionMetrics {
    pub id: u32,
    pub stop_line_m: f64,
    /// Cars that crossed its stop line, and of them in yellow.
    pub crossed: u32,
    pub crossed_in_yellow: u32,
    /// Cars through each green from the first one any car crossed in to the last
    /// (greens between them that no car used count 0).
    pub per_green: Vec<GreenCount>,
    pub mean_per_green: f64,
    pub max_per_green: u32,
    /// Its approach, lane by lane.
    pub approach: Vec<LaneQueue>,
}

/// The corridor as a whole.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct CorridorTotals {
    pub cars: u32,
    pub finished: u32,
    /// Entries that waited for their spot to clear, and the longest wait, s.
    pub delayed_entries: u32,
    pub max_entry_delay_s: f64,
    /// Means over the finished trips.
    pub travel_time_s: f64,
    pub delay_s: f64,
    pub stops_per_car: f64,
    /// Standing (below 0.1 m/s) and time lost below the ideal speed, s (SUMO's
    /// tripinfo `waitingTime`, `timeLoss`).
    pub waiting_time_s: f64,
    pub time_loss_s: f64,
    /// Finished trips per hour, from the first of them entering to the last leaving:
    /// what the corridor carried (a run that queues takes longer to carry its demand).
    pub throughput_veh_per_h: f64,
    /// Fuel, CO2 and fuel energy of the finished trips over their length.
    pub trip_km: f64,
    pub fuel_g_per_km: f64,
    pub co2_g_per_km: f64,
    pub energy_kj_per_km: f64,
    /// The longest queue of any lane of any approach, m, and where.
    pub max_queue_m: f64,
    pub max_queue_intersection: Option<u32>,
    /// Time any lane of any approach spilled back, summed over lanes, s.
    pub spillback_s: f64,
    pub spillback_episodes: u32,
}

#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Corridor {
    pub intersections: Vec<IntersectionMetrics>,
    pub totals: CorridorTotals,
}

/// A lane's queue as it is read, tick by tick.
#[derive(Debug, Clone, Default)]
struct QueueAcc {
    /// This tick: the longest queue so far and the cars standing in it.
    now_m: f64,
    now_vehicles: u32,
    max_m: f64,
    max_vehicles: u32,
    max_at_s: f64,
    per_s: Vec<f64>,
    spill_ticks: u64,
    spilling: bool,
    episodes: u32,
}

impl QueueAcc {
    /// The tick at `t_s` is read: keep its queue, `spill` when it reaches back into
    /// the upstream box.
    fn close_tick(&mut self, t_s: f64, spill_at_m: Option<f64>) {
        let q = self.now_m;
        if q > self.max_m {
            self.max_m = q;
            self.max_vehicles = self.now_vehicles;
            self.max_at_s = t_s;
        }
        // Whole seconds; a tick's time is k * step, so nudge before flooring.
        let sec = (t_s + 1e-9).floor().max(0.0) as usize;
        if self.per_s.len() <= sec {
            self.per_s.resize(sec + 1, 0.0);
        }
        self.per_s[sec] = self.per_s[sec].max(q);
        let spill = spill_at_m.is_some_and(|at| q > 0.0 && q >= at);
        if spill {
            self.spill_ticks += 1;
            if !self.spilling {
                self.episodes += 1;
            }
        }
        self.spilling = spill;
        self.now_m = 0.0;
        self.now_vehicles = 0;
    }
}

/// Per car, what the corridor metrics keep.
#[derive(Debug, Clone, Default)]
struct CarAcc {
    entered_s: Option<f64>,
    exit_s: Option<f64>,
    crossings: Vec<Crossed>,
}

/// The corridor metrics of one pass over a recording: fed the cars' sensing and the
/// plant's events in recording order.
pub struct CorridorPass {
    /// Stop lines in road order, with their ids.
    lines: Vec<(u32, f64)>,
    lanes: Vec<String>,
    /// Queue length beyond which an approach spills back, per intersection (None at
    /// the first).
    spill_at_m: Vec<Option<f64>>,
    /// `[intersection][lane]`.
    queues: Vec<Vec<QueueAcc>>,
    /// Log time of the tick being read, ns.
    tick_ns: Option<u64>,
    step_s: f64,
    cars: Vec<CarAcc>,
    delayed_entries: u32,
    max_entry_delay_s: f64,
}

impl CorridorPass {
    pub fn new(fleet: &Fleet, step_s: f64) -> Self {
        let lines: Vec<(u32, f64)> = fleet
            .intersections
            .iter()
            .map(|i| (i.id, i.stop_line_m))
            .collect();
        let spill_at_m = lines
            .iter()
            .enumerate()
            .map(|(i, &(_, x))| {
                i.checked_sub(1)
                    .map(|u| x - lines[u].1 - INTERSECTION_BOX_M)
            })
            .collect();
        let lanes = fleet.road.lanes.clone();
        Self {
            queues: lines
                .iter()
                .map(|_| vec![QueueAcc::default(); lanes.len()])
                .collect(),
            lines,
            lanes,
            spill_at_m,
            tick_ns: None,
            step_s,
            cars: vec![CarAcc::default(); fleet.cars.len()],
            delayed_entries: 0,
            max_entry_delay_s: 0.0,
        }
    }

    /// A car on the road at log time `t_ns`, sensed in `lane` with its front at
    /// `x_front_m`, `speed_mps`, `length_m` long.
    pub fn sensed(
        &mut self,
        t_ns: u64,
        lane: usize,
        x_front_m: f64,
        speed_mps: f64,
        length_m: f64,
    ) {
        if self.tick_ns != Some(t_ns) {
            self.close_tick();
            self.tick_ns = Some(t_ns);
        }
        if speed_mps >= HALTING_MPS {
            return;
        }
        let Some(i) = self.lines.iter().position(|&(_, x)| x_front_m < x) else {
            return;
        };
        let Some(q) = self.queues[i].get_mut(lane) else {
            return;
        };
        q.now_m = q.now_m.max(self.lines[i].1 - (x_front_m - length_m));
        q.now_vehicles += 1;
    }

    fn close_tick(&mut self) {
        let Some(ns) = self.tick_ns.take() else {
            return;
        };
        let t_s = ns as f64 / 1e9;
        for (lanes, spill_at) in self.queues.iter_mut().zip(&self.spill_at_m) {
            for q in lanes {
                q.close_tick(t_s, *spill_at);
            }
        }
    }

    /// Car `car` entered at tick `k`, `delay_s` after its release.
    pub fn entered(&mut self, car: usize, k: u64, delay_s: f64) {
        if let Some(c) = self.cars.get_mut(car) {
            c.entered_s = Some(k as f64 * self.step_s);
        }
        if delay_s > 0.0 {
            self.delayed_entries += 1;
            self.max_entry_delay_s = self.max_entry_delay_s.max(delay_s);
        }
    }

    pub fn crossed(&mut self, car: usize, crossed: Crossed) {
        if let Some(c) = self.cars.get_mut(car) {
            c.crossings.push(crossed);
        }
    }

    pub fn finished(&mut self, car: usize, k: u64) {
        if let Some(c) = self.cars.get_mut(car) {
            c.exit_s = Some(k as f64 * self.step_s);
        }
    }

    /// Each car's trip, in fleet order, given its fuel and CO2 over the trip (g).
    pub fn trips(&mut self, fleet: &Fleet, fuel_co2_g: &[(f64, f64)]) -> Vec<Trip> {
        let first = fleet.stop_line_m();
        let last = fleet.intersections.last().map_or(first, |i| i.stop_line_m);
        let cars = std::mem::take(&mut self.cars);
        fleet
            .cars
            .iter()
            .zip(cars)
            .zip(fuel_co2_g)
            .map(|((car, acc), &(fuel_g, co2_g))| {
                let trip_m = car.distance_m + (last - first) + fleet.road.exit_distance_m;
                let entered_s = acc.entered_s.unwrap_or(car.enter_s);
                let travel_time_s = acc.exit_s.map(|x| x - entered_s);
                let per_km = |g: f64| acc.exit_s.map(|_| g / (trip_m / 1e3));
                Trip {
                    entered_s,
                    exit_s: acc.exit_s,
                    trip_m,
                    travel_time_s,
                    delay_s: travel_time_s.map(|t| t - trip_m / fleet.road.speed_limit_mps),
                    fuel_g_per_km: per_km(fuel_g),
                    co2_g_per_km: per_km(co2_g),
                    crossings: acc.crossings,
                }
            })
            .collect()
    }

    /// The corridor's intersections and totals, once every car's trip is known.
    pub fn finish(mut self, trips: &[Trip], per_car: &[PerCar]) -> Corridor {
        self.close_tick();
        let step_s = self.step_s;
        let intersections: Vec<IntersectionMetrics> = self
            .lines
            .iter()
            .zip(self.queues)
            .map(|(&(id, stop_line_m), lanes)| {
                let approach = lanes
                    .into_iter()
                    .zip(&self.lanes)
                    .map(|(q, lane)| LaneQueue {
                        lane: lane.clone(),
                        max_queue_m: q.max_m,
                        max_queue_vehicles: q.max_vehicles,
                        max_queue_at_s: q.max_at_s,
                        spillback_s: q.spill_ticks as f64 * step_s,
                        spillback_episodes: q.episodes,
                        queue_m_per_s: q.per_s,
                    })
                    .collect();
                intersection(id, stop_line_m, trips, approach)
            })
            .collect();
        let totals = totals(
            &intersections,
            trips,
            per_car,
            self.delayed_entries,
            self.max_entry_delay_s,
        );
        Corridor {
            intersections,
            totals,
        }
    }
}

/// What the corridor totals need of a car's other metrics.
#[derive(Debug, Clone, Copy)]
pub struct PerCar {
    pub stops: u32,
    pub waiting_time_s: f64,
    pub time_loss_s: f64,
    pub fuel_g: f64,
    pub co2_g: f64,
    pub energy_kj: f64,
}

fn intersection(
    id: u32,
    stop_line_m: f64,
    trips: &[Trip],
    approach: Vec<LaneQueue>,
) -> IntersectionMetrics {
    let here = || {
        trips
            .iter()
            .flat_map(|t| &t.crossings)
            .filter(move |c| c.intersection == id)
    };
    let greens: Vec<u32> = here().filter_map(|c| c.green_index).collect();
    let per_green: Vec<GreenCount> = match (greens.iter().min(), greens.iter().max()) {
        (Some(&lo), Some(&hi)) => (lo..=hi)
            .map(|g| GreenCount {
                green_index: g,
                cars: greens.iter().filter(|&&x| x == g).count() as u32,
            })
            .collect(),
        _ => Vec::new(),
    };
    IntersectionMetrics {
        id,
        stop_line_m,
        crossed: here().count() as u32,
        crossed_in_yellow: here().filter(|c| c.in_yellow).count() as u32,
        mean_per_green: if per_green.is_empty() {
            0.0
        } else {
            greens.len() as f64 / per_green.len() as f64
        },
        max_per_green: per_green.iter().map(|g| g.cars).max().unwrap_or(0),
        per_green,
        approach,
    }
}

fn totals(
    intersections: &[IntersectionMetrics],
    trips: &[Trip],
    per_car: &[PerCar],
    delayed_entries: u32,
    max_entry_delay_s: f64,
) -> CorridorTotals {
    let done: Vec<(&Trip, &PerCar)> = trips
        .iter()
        .zip(per_car)
        .filter(|(t, _)| t.exit_s.is_some())
        .collect();
    let n = done.len().max(1) as f64;
    let mean =
        |f: &dyn Fn(&Trip, &PerCar) -> f64| done.iter().map(|(t, c)| f(t, c)).sum::<f64>() / n;
    let trip_km = done.iter().map(|(t, _)| t.trip_m).sum::<f64>() / 1e3;
    let per_km = |f: &dyn Fn(&PerCar) -> f64| {
        if trip_km > 0.0 {
            done.iter().map(|(_, c)| f(c)).sum::<f64>() / trip_km
        } else {
            0.0
        }
    };
    let lanes = || {
        intersections
            .iter()
            .flat_map(|i| i.approach.iter().map(move |l| (i.id, l)))
    };
    let longest = lanes()
        .filter(|(_, l)| l.max_queue_m > 0.0)
        .max_by(|a, b| a.1.max_queue_m.total_cmp(&b.1.max_queue_m));
    CorridorTotals {
        cars: trips.len() as u32,
        finished: done.len() as u32,
        delayed_entries,
        max_entry_delay_s,
        travel_time_s: mean(&|t, _| t.travel_time_s.unwrap_or(0.0)),
        delay_s: mean(&|t, _| t.delay_s.unwrap_or(0.0)),
        stops_per_car: mean(&|_, c| f64::from(c.stops)),
        waiting_time_s: mean(&|_, c| c.waiting_time_s),
        time_loss_s: mean(&|_, c| c.time_loss_s),
        throughput_veh_per_h: throughput_veh_per_h(&done),
        trip_km,
        fuel_g_per_km: per_km(&|c| c.fuel_g),
        co2_g_per_km: per_km(&|c| c.co2_g),
        energy_kj_per_km: per_km(&|c| c.energy_kj),
        max_queue_m: longest.map_or(0.0, |(_, l)| l.max_queue_m),
        max_queue_intersection: longest.map(|(id, _)| id),
        spillback_s: lanes().map(|(_, l)| l.spillback_s).sum(),
        spillback_episodes: lanes().map(|(_, l)| l.spillback_episodes).sum(),
    }
}

/// Finished trips per hour over the time from the first of them entering to the last
/// leaving (0 without finished trips or time).
fn throughput_veh_per_h(done: &[(&Trip, &PerCar)]) -> f64 {
    let first_in = done
        .iter()
        .map(|(t, _)| t.entered_s)
        .fold(f64::INFINITY, f64::min);
    let last_out = done
        .iter()
        .filter_map(|(t, _)| t.exit_s)
        .fold(f64::NEG_INFINITY, f64::max);
    let span_s = last_out - first_in;
    if span_s.is_finite() && span_s > 0.0 {
        done.len() as f64 * 3600.0 / span_s
    } else {
        0.0
    }
}

/// Whether a scenario is more than the paper's (several signals, or cars entering
/// during the run): then the reports print the corridor's figures.
pub fn is_corridor<'a>(
    fleet_intersections: usize,
    mut trips: impl Iterator<Item = &'a Trip>,
) -> bool {
    fleet_intersections > 1 || trips.any(|t| t.entered_s > 0.0)
}

/// The corridor section of `plant inspect metrics`: totals, then every intersection's
/// throughput per green and each lane's longest queue and spillback.
pub fn table(c: &Corridor) -> String {
    let t = &c.totals;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "corridor: {} cars, {} finished, {} entries delayed (longest wait {:.1} s)",
        t.cars, t.finished, t.delayed_entries, t.max_entry_delay_s
    );
    let _ = writeln!(
        s,
        "  per finished trip: travel time {:.1} s, delay {:.1} s, time loss {:.1} s, \
         waiting {:.1} s, stops {:.2}; fuel {:.1} g/km, CO2 {:.1} g/km, fuel energy \
         {:.1} kJ/km over {:.2} km",
        t.travel_time_s,
        t.delay_s,
        t.time_loss_s,
        t.waiting_time_s,
        t.stops_per_car,
        t.fuel_g_per_km,
        t.co2_g_per_km,
        t.energy_kj_per_km,
        t.trip_km
    );
    let _ = writeln!(
        s,
        "  intersection  crossed  greens  cars/green mean max  lane  max queue (cars, at)   spillback"
    );
    for i in &c.intersections {
        for (n, l) in i.approach.iter().enumerate() {
            let head = if n == 0 {
                format!(
                    "  {:>12}  {:>7}  {:>6}  {:>15.1} {:>3}",
                    i.id,
                    i.crossed,
                    i.per_green.len(),
                    i.mean_per_green,
                    i.max_per_green
                )
            } else {
                format!("  {:>12}  {:>7}  {:>6}  {:>15} {:>3}", "", "", "", "", "")
            };
            let _ = writeln!(
                s,
                "{head}  {:>4}  {:>6.1} m ({:>3}, {:>7.1} s)  {:>6.1} s ({})",
                l.lane,
                l.max_queue_m,
                l.max_queue_vehicles,
                l.max_queue_at_s,
                l.spillback_s,
                l.spillback_episodes
            );
        }
    }
    s
}

/// Two corridors side by side with signed changes from `a` to `b`: what `plant
/// compare` adds on an arterial.
pub fn side_by_side(a: &Corridor, b: &Corridor, name_a: &str, name_b: &str) -> String {
    use crate::inspect::compare::fmt_change_from;
    let (x, y) = (&a.totals, &b.totals);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<34} {name_a:>10}  {name_b:>10}    change",
        "corridor (per finished trip)"
    );
    let rows: [(&str, f64, f64, usize); 9] = [
        ("travel time (s)", x.travel_time_s, y.travel_time_s, 1),
        ("delay against free flow (s)", x.delay_s, y.delay_s, 1),
        ("time loss (s)", x.time_loss_s, y.time_loss_s, 1),
        ("waiting time (s)", x.waiting_time_s, y.waiting_time_s, 1),
        ("stops", x.stops_per_car, y.stops_per_car, 2),
        ("fuel (g/km)", x.fuel_g_per_km, y.fuel_g_per_km, 1),
        ("CO2 (g/km)", x.co2_g_per_km, y.co2_g_per_km, 1),
        (
            "fuel energy (kJ/km)",
            x.energy_kj_per_km,
            y.energy_kj_per_km,
            1,
        ),
        ("spillback, all lanes (s)", x.spillback_s, y.spillback_s, 1),
    ];
    let _ = writeln!(
        s,
        "  {:<32} {:>10}  {:>10}",
        "trips finished", x.finished, y.finished
    );
    for (name, p, q, prec) in rows {
        let _ = writeln!(
            s,
            "  {name:<32} {p:>10.prec$}  {q:>10.prec$}  {:>8}",
            fmt_change_from(p, q)
        );
    }
    let _ = writeln!(
        s,
        "  {:<32} {:>10}  {:>10}",
        "entries delayed", x.delayed_entries, y.delayed_entries
    );
    let _ = writeln!(
        s,
        "{:<34} {name_a:>10}  {name_b:>10}",
        "max queue per approach (m)"
    );
    for (i, j) in a.intersections.iter().zip(&b.intersections) {
        for (l, m) in i.approach.iter().zip(&j.approach) {
            let _ = writeln!(
                s,
                "  {:<32} {:>10.1}  {:>10.1}",
                format!("intersection {} lane {}", i.id, l.lane),
                l.max_queue_m,
                m.max_queue_m
            );
        }
    }
    let _ = writeln!(
        s,
        "{:<34} {name_a:>10}  {name_b:>10}",
        "cars per green (mean / max)"
    );
    for (i, j) in a.intersections.iter().zip(&b.intersections) {
        let cell =
            |m: &IntersectionMetrics| format!("{:.1} / {}", m.mean_per_green, m.max_per_green);
        let _ = writeln!(
            s,
            "  {:<32} {:>10}  {:>10}",
            format!("intersection {}", i.id),
            cell(i),
            cell(j)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_signals() -> Fleet {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../fleets/corridor2.toml"
        ))
        .unwrap();
        Fleet::from_toml_str(&text, "corridor2.toml").unwrap()
    }

    /// Queues are measured from the stop line to the rear of the last standing car
    /// of the lane whose next line it is; a moving car is no queue.
    #[test]
    fn a_queue_runs_from_the_line_to_the_last_standing_rear() {
        let fleet = two_signals();
        let line2 = fleet.intersections[1].stop_line_m;
        let mut p = CorridorPass::new(&fleet, 0.1);
        // Tick 0: two standing cars before line 2 in lane 0, one moving behind them,
        // one standing in lane 1.
        p.sensed(0, 0, line2 - 1.0, 0.0, 5.0);
        p.sensed(0, 0, line2 - 8.0, 0.05, 5.0);
        p.sensed(0, 0, line2 - 20.0, 3.0, 5.0);
        p.sensed(0, 1, line2 - 2.0, 0.0, 4.0);
        // Tick 1 (0.1 s): the queue is gone.
        p.sensed(100_000_000, 0, line2 - 1.0, 2.0, 5.0);
        p.close_tick();
        let q = &p.queues[1][0];
        assert_eq!(q.max_m, 13.0);
        assert_eq!(q.max_vehicles, 2);
        assert_eq!(q.max_at_s, 0.0);
        assert_eq!(q.per_s, vec![13.0]);
        assert_eq!(p.queues[1][1].max_m, 6.0);
        assert_eq!(p.queues[0][0].max_m, 0.0);
        assert_eq!(q.episodes, 0);
    }

    /// A queue reaching back into the upstream box spills back: counted in ticks and
    /// episodes, and never at the first intersection.
    #[test]
    fn spillback_is_a_queue_into_the_upstream_box() {
        let fleet = two_signals();
        let (line1, line2) = (
            fleet.intersections[0].stop_line_m,
            fleet.intersections[1].stop_line_m,
        );
        let mut p = CorridorPass::new(&fleet, 0.5);
        let ns = |k: u64| k * 500_000_000;
        // Ticks 0-1: the last standing car's rear is inside the box past line 1;
        // tick 2: out of it; tick 3: in again.
        for (k, rear_past_line1) in [(0, 5.0), (1, 19.0), (2, 21.0), (3, 1.0)] {
            p.sensed(ns(k), 0, line1 + rear_past_line1 + 5.0, 0.0, 5.0);
            p.sensed(ns(k), 0, line1 - 30.0, 0.0, 5.0);
        }
        p.close_tick();
        let q = &p.queues[1][0];
        assert_eq!(q.spill_ticks, 3);
        assert_eq!(q.episodes, 2);
        assert!((q.max_m - (line2 - line1 - 1.0)).abs() < 1e-9);
        // Line 1's queue is 35 m long, but nothing is upstream of it.
        assert_eq!(p.queues[0][0].max_m, 35.0);
        assert_eq!(p.queues[0][0].spill_ticks, 0);
    }

    /// Travel time, delay against free flow and throughput per green, from a car's
    /// entry, crossings and exit.
    #[test]
    fn trips_and_greens_follow_the_events() {
        let fleet = two_signals();
        let mut p = CorridorPass::new(&fleet, 0.5);
        let ids: Vec<u32> = fleet.intersections.iter().map(|i| i.id).collect();
        p.entered(0, 10, 2.0);
        for (car, g) in [(0, 0), (1, 2), (2, 2)] {
            p.crossed(
                car,
                Crossed {
                    intersection: ids[0],
                    t_s: 1.0,
                    green_index: Some(g),
                    in_yellow: car == 2,
                },
            );
        }
        p.finished(0, 110);
        let n = fleet.cars.len();
        let trips = p.trips(&fleet, &vec![(100.0, 300.0); n]);
        let t = &trips[0];
        assert_eq!(t.entered_s, 5.0);
        assert_eq!(t.exit_s, Some(55.0));
        assert_eq!(t.travel_time_s, Some(50.0));
        let c = &fleet.cars[0];
        let trip_m = c.distance_m
            + (fleet.intersections[1].stop_line_m - fleet.stop_line_m())
            + fleet.road.exit_distance_m;
        assert_eq!(t.trip_m, trip_m);
        assert_eq!(t.delay_s, Some(50.0 - trip_m / fleet.road.speed_limit_mps));
        assert_eq!(t.fuel_g_per_km, Some(100.0 / (trip_m / 1e3)));
        assert_eq!(trips[1].travel_time_s, None);
        let per_car = vec![
            PerCar {
                stops: 1,
                waiting_time_s: 7.0,
                time_loss_s: 12.0,
                fuel_g: 100.0,
                co2_g: 300.0,
                energy_kj: 4000.0
            };
            n
        ];
        let c = p.finish(&trips, &per_car);
        let first = &c.intersections[0];
        assert_eq!(first.crossed, 3);
        assert_eq!(first.crossed_in_yellow, 1);
        let greens: Vec<(u32, u32)> = first
            .per_green
            .iter()
            .map(|g| (g.green_index, g.cars))
            .collect();
        assert_eq!(greens, vec![(0, 1), (1, 0), (2, 2)]);
        assert_eq!(first.mean_per_green, 1.0);
        assert_eq!(first.max_per_green, 2);
        assert_eq!(c.intersections[1].crossed, 0);
        assert_eq!(c.totals.finished, 1);
        assert_eq!(c.totals.delayed_entries, 1);
        assert_eq!(c.totals.travel_time_s, 50.0);
        assert_eq!((c.totals.waiting_time_s, c.totals.time_loss_s), (7.0, 12.0));
        assert_eq!(c.totals.fuel_g_per_km, 100.0 / (trip_m / 1e3));
        assert!(is_corridor(2, trips.iter()));
    }
}
