//! Coop-EAD planning (paper Sec. III.A-B), pure functions only:
//!
//! - earliest arrival of every car (Eq. 2-8, [`shared::arrival`]);
//! - initial clustering by green window (Eq. 1, every window ahead: paper-notes 1);
//! - intra-cluster sequencing on all lanes (Eq. 9-16): an exact search, optimal for
//!   the objective of Eq. 10 (paper-notes 3), bounded for clusters far larger than
//!   the paper's (below);
//! - the cluster cut (Eq. 17-18): cars whose planned arrival falls after the green's
//!   end go to the next green's cluster, recursively (paper-notes 5).
//!
//! ## The sequencing problem as we solve it
//!
//! Each car gets a lane (its own or an adjacent one) and a position in that lane's
//! sequence. Its arrival is `t = max(r, t_prev + h)`, with release `r = max(T_e,
//! g_s)` (Eq. 15; nobody may pass before green) and `h` the minimum headway between
//! consecutive arrivals on one lane (Eq. 13). The objective is the sum of arrivals
//! (Eq. 10), ties broken by fewer lane changes, then by lower lane indices.
//!
//! Two physical readings complete the paper's formulation:
//! - **Order within a lane is the order along the road.** Cars do not overtake in a
//!   lane, and a lane changer changes at its current position, at constant speed (Sec.
//!   III.C), so it slots into the target lane where it is. (For equal releases, the
//!   common case, this is also the order that minimises Eq. 10.)
//! - **Eq. 14 checks every car that is on, or will move into, the target lane**
//!   (paper-notes 4): a car may be planned onto an adjacent lane only if its
//!   longitudinal distance at planning time to every such car is at least
//!   `d_min_h_m` (default car length + d_safe).
//!
//! With cars taken front to back, a plan is built by appending each car to the end of
//! one lane's sequence. The search is a dynamic programme over cars in that order
//! whose state is the last arrival on every lane plus the lanes of the cars close
//! enough behind to still conflict under Eq. 14; states that are no better on every
//! lane's last arrival and on cost than another with the same conflict window are
//! dropped (they can never lead to a better plan). The result is the exact optimum;
//! `tests` compare it with exhaustive enumeration on random instances.
//!
//! The undominated states grow with the cars of a cluster and the lanes: on the paper
//! fleet (16 cars, 2 lanes) a few dozen, on a 15 s green of a 4-lane road with 60 cars
//! tens of thousands, which made the RSU miss its tick. So the search carries at most
//! [`SEQUENCE_BEAM`] of them from one car to the next, the cheapest so far (a beam
//! search): below that bound, which the paper's clusters never reach (a test checks),
//! the plan is the exact optimum; above it, the best plan the beam found (and if
//! every partial plan it kept were to dead-end under Eq. 14, every car in its lane,
//! which is always feasible).

use shared::arrival::{
    STRING_APPROACH_DECEL_MPS2, discharge_step, earliest_time_to_arrival,
    earliest_time_to_arrival_at_speed, earliest_time_to_arrival_smooth, is_slow_string,
    min_string_headway_s,
};
use shared::profile::{ApproachProfile, Limits};
use shared::signal::GreenWindow;

/// A car as the RSU knows it from its last BSM.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarObs {
    pub id: u32,
    pub lane: usize,
    /// Front bumper to the stop line, > 0 while approaching.
    pub d0_m: f64,
    pub v_mps: f64,
    pub a_max_mps2: f64,
    pub d_max_mps2: f64,
    pub jerk_max_mps3: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanParams {
    pub lanes: usize,
    pub v_lim_mps: f64,
    /// t_min^h of Eq. 13.
    pub headway_s: f64,
    /// d_min^h of Eq. 14.
    pub d_min_h_m: f64,
    /// Car length and d_safe, for the safe string headway at low speed.
    pub car_length_m: f64,
    pub d_safe_m: f64,
    /// How long a lane change takes (s): a cluster leader planned onto another lane
    /// begins its eco-approach only once it is there.
    pub lane_change_s: f64,
    /// Earliest arrivals: false = Eq. 2-8 as printed (infinite jerk, crossing at
    /// any speed); true = as the cars really drive: the jerk-bounded half-sine ramp
    /// (Eq. 23-24), and a car that joins a string must cross at the string's speed
    /// (the cluster leader's approach speed), so that every planned slot can be met.
    pub realistic: bool,
}

/// One car's place in a plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slot {
    pub id: u32,
    pub from_lane: usize,
    pub lane: usize,
    /// 1-based position in its lane's sequence within the cluster.
    pub seq: usize,
    pub t_e_s: f64,
    pub t_arr_s: f64,
}

/// A cluster: the cars that pass in one green window, with their slots.
#[derive(Debug, Clone, PartialEq)]
pub struct Cluster {
    pub window: GreenWindow,
    pub slots: Vec<Slot>,
    /// The first car of a lane with the smallest earliest arrival (Sec. III.C).
    pub leader: u32,
    /// The headway (s) between consecutive arrivals of a string in this cluster:
    /// t_min^h, or more for a string that crosses at constant speed too slowly for it
    /// ([`min_string_headway_s`]). In a discharge, the spacing the followers keep.
    pub headway_s: f64,
    /// The cluster leaves the line as a queue discharge ([`time_discharge`]).
    pub discharge: bool,
}

impl Cluster {
    /// String leaders: the first car in every lane (the cluster leader among them).
    pub fn string_leaders(&self) -> impl Iterator<Item = &Slot> {
        self.slots.iter().filter(|s| s.seq == 1)
    }

    /// The car ahead of `id` in its lane's sequence, if any.
    pub fn predecessor(&self, id: u32) -> Option<&Slot> {
        let me = self.slots.iter().find(|s| s.id == id)?;
        self.slots
            .iter()
            .find(|s| s.lane == me.lane && s.seq + 1 == me.seq)
    }

    pub fn last_arrival_s(&self) -> f64 {
        self.slots
            .iter()
            .map(|s| s.t_arr_s)
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// A car to sequence: position, lane, release time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeqCar {
    pub id: u32,
    pub lane: usize,
    pub d0_m: f64,
    pub release_s: f64,
}

/// A car already planned (another cluster) that lane changers must keep clear of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    pub lane: usize,
    pub from_lane: usize,
    pub d0_m: f64,
}

/// Most partial plans the sequencing search carries from one car to the next.
pub const SEQUENCE_BEAM: usize = 512;

/// Optimal sequence of `cars` (Eq. 9-16 under the readings in the module docs).
/// Returns one slot per car, in the input order, or None if no plan satisfies Eq. 14
/// (never the case: keeping every car in its lane always does).
pub fn sequence(cars: &[SeqCar], obstacles: &[Obstacle], params: &PlanParams) -> Option<Vec<Slot>> {
    match sequence_within(cars, obstacles, params, SEQUENCE_BEAM) {
        (Some(slots), _) => Some(slots),
        (None, true) => Some(own_lanes(cars, params)),
        (None, false) => None,
    }
}

/// Every car stays in its lane, in road order.
fn own_lanes(cars: &[SeqCar], params: &PlanParams) -> Vec<Slot> {
    let mut order: Vec<usize> = (0..cars.len()).collect();
    order.sort_by(|&a, &b| {
        cars[a]
            .d0_m
            .total_cmp(&cars[b].d0_m)
            .then(cars[a].id.cmp(&cars[b].id))
    });
    let choice: Vec<u8> = order.iter().map(|&i| cars[i].lane as u8).collect();
    slots_from_choice(cars, &order, &choice, params)
}

/// [`sequence`] with a beam of `beam` partial plans; also says whether the beam was
/// ever full (if not, the plan is the exact optimum).
/// A partial plan of [`sequence_within`]: the cars placed so far.
#[derive(Clone)]
struct State {
    last: Vec<f64>,
    count: Vec<usize>,
    sum: f64,
    changes: usize,
    lane_sum: usize,
    /// Lane chosen per car, in `order`.
    choice: Vec<u8>,
}

impl State {
    fn by_cost(a: &State, b: &State) -> std::cmp::Ordering {
        cost_cmp(a.sum, a.changes, a.lane_sum, b.sum, b.changes, b.lane_sum)
            .then_with(|| a.choice.cmp(&b.choice))
    }

    /// The lanes of the cars from position `w0` on (the Eq. 14 window).
    fn window(&self, w0: usize) -> &[u8] {
        &self.choice[w0..]
    }
}

/// Of partial plans with the same Eq. 14 window (`choice[w0..]`), keep those no other
/// one dominates: one that costs no more and whose every lane is free no later.
fn prune_dominated(mut next: Vec<State>, w0: usize) -> Vec<State> {
    next.sort_by(|a, b| {
        a.window(w0)
            .cmp(b.window(w0))
            .then_with(|| State::by_cost(a, b))
    });
    let mut kept: Vec<State> = Vec::with_capacity(next.len());
    let mut group_start = 0;
    for s in next {
        if kept.last().is_some_and(|k| k.window(w0) != s.window(w0)) {
            group_start = kept.len();
        }
        // Sorted by cost inside a group: a kept state costs no more than `s`.
        let dominated = kept[group_start..]
            .iter()
            .any(|o| o.last.iter().zip(&s.last).all(|(a, b)| *a <= *b + 1e-9));
        if !dominated {
            kept.push(s);
        }
    }
    kept
}

pub fn sequence_within(
    cars: &[SeqCar],
    obstacles: &[Obstacle],
    params: &PlanParams,
    beam: usize,
) -> (Option<Vec<Slot>>, bool) {
    let mut bounded = false;
    let mut order: Vec<usize> = (0..cars.len()).collect();
    order.sort_by(|&a, &b| {
        cars[a]
            .d0_m
            .total_cmp(&cars[b].d0_m)
            .then(cars[a].id.cmp(&cars[b].id))
    });
    let lanes = params.lanes;

    let mut states = vec![State {
        last: vec![f64::NEG_INFINITY; lanes],
        count: vec![0; lanes],
        sum: 0.0,
        changes: 0,
        lane_sum: 0,
        choice: Vec::with_capacity(cars.len()),
    }];

    for (pos, &ci) in order.iter().enumerate() {
        let car = &cars[ci];
        let mut next: Vec<State> = Vec::new();
        for st in &states {
            for lane in candidate_lanes(car.lane, lanes) {
                let changed = lane != car.lane;
                if !eq14_ok(
                    pos, lane, changed, &order, cars, &st.choice, obstacles, params,
                ) {
                    continue;
                }
                let t = if st.count[lane] == 0 {
                    car.release_s
                } else {
                    car.release_s.max(st.last[lane] + params.headway_s)
                };
                let mut s = st.clone();
                s.last[lane] = t;
                s.count[lane] += 1;
                s.sum += t;
                s.changes += changed as usize;
                s.lane_sum += lane;
                s.choice.push(lane as u8);
                next.push(s);
            }
        }
        // Prune dominated states among those with the same Eq. 14 window: the lanes
        // of the cars still close enough to the next car to conflict with it. Cars
        // are taken front to back, so that window is a suffix of `choice`.
        let w0 = match order.get(pos + 1) {
            Some(&n) => {
                let ws = cars[n].d0_m - params.d_min_h_m;
                (0..=pos)
                    .find(|&j| cars[order[j]].d0_m > ws)
                    .unwrap_or(pos + 1)
            }
            None => pos + 1,
        };
        let mut kept = prune_dominated(next, w0);
        // The bound: beyond `SEQUENCE_BEAM` undominated partial plans, keep the
        // cheapest. Never reached by the paper's clusters (the search is then exact);
        // it keeps a 60-car green on 4 lanes to milliseconds.
        if kept.len() > beam.max(1) {
            kept.sort_by(State::by_cost);
            kept.truncate(beam.max(1));
            bounded = true;
        }
        states = kept;
        if states.is_empty() {
            return (None, bounded);
        }
    }

    let best = states.into_iter().min_by(|a, b| {
        cost_cmp(a.sum, a.changes, a.lane_sum, b.sum, b.changes, b.lane_sum)
            .then_with(|| a.choice.cmp(&b.choice))
    });
    let slots = best.map(|b| slots_from_choice(cars, &order, &b.choice, params));
    (slots, bounded)
}

/// Lexicographic cost: total arrival time (to a nanosecond), lane changes, lane sum.
fn cost_cmp(sa: f64, ca: usize, la: usize, sb: f64, cb: usize, lb: usize) -> std::cmp::Ordering {
    let ta = (sa * 1e9).round();
    let tb = (sb * 1e9).round();
    ta.total_cmp(&tb).then(ca.cmp(&cb)).then(la.cmp(&lb))
}

fn candidate_lanes(own: usize, lanes: usize) -> impl Iterator<Item = usize> {
    let lo = own.saturating_sub(1);
    let hi = (own + 1).min(lanes - 1);
    // Own lane first: among equal costs the search then meets it first.
    std::iter::once(own).chain((lo..=hi).filter(move |&l| l != own))
}

/// Eq. 14 for car `order[pos]` going to `lane`, against the cars before it (their
/// choices so far) and the fixed obstacles.
#[allow(clippy::too_many_arguments)]
fn eq14_ok(
    pos: usize,
    lane: usize,
    changed: bool,
    order: &[usize],
    cars: &[SeqCar],
    choice: &[u8],
    obstacles: &[Obstacle],
    params: &PlanParams,
) -> bool {
    let me = &cars[order[pos]];
    for j in (0..pos).rev() {
        let o = &cars[order[j]];
        if me.d0_m - o.d0_m >= params.d_min_h_m {
            break;
        }
        let o_lane = choice[j] as usize;
        let o_changed = o_lane != o.lane;
        if o_lane == lane && (changed || o_changed) {
            return false;
        }
    }
    obstacles.iter().all(|o| {
        !(o.lane == lane
            && (changed || o.lane != o.from_lane)
            && (me.d0_m - o.d0_m).abs() < params.d_min_h_m)
    })
}

fn slots_from_choice(
    cars: &[SeqCar],
    order: &[usize],
    choice: &[u8],
    params: &PlanParams,
) -> Vec<Slot> {
    let mut last = vec![f64::NEG_INFINITY; params.lanes];
    let mut count = vec![0usize; params.lanes];
    let mut slots = vec![None; cars.len()];
    for (pos, &ci) in order.iter().enumerate() {
        let lane = choice[pos] as usize;
        let car = &cars[ci];
        let t = if count[lane] == 0 {
            car.release_s
        } else {
            car.release_s.max(last[lane] + params.headway_s)
        };
        last[lane] = t;
        count[lane] += 1;
        slots[ci] = Some(Slot {
            id: car.id,
            from_lane: car.lane,
            lane,
            seq: count[lane],
            t_e_s: car.release_s,
            t_arr_s: t,
        });
    }
    slots
        .into_iter()
        .map(|s| s.expect("every car placed"))
        .collect()
}

/// Earliest arrival (absolute) of a car at `now_s`: Eq. 2-8, or with `realistic`
/// the jerk-bounded version.
pub fn earliest_arrival_s(now_s: f64, car: &CarObs, params: &PlanParams) -> f64 {
    let t = if params.realistic {
        // (The string-speed part is applied in `plan_clusters`, which knows the leader.)
        let limits = Limits {
            v_max_mps: params.v_lim_mps,
            a_max_mps2: car.a_max_mps2,
            d_max_mps2: car.d_max_mps2,
            jerk_max_mps3: car.jerk_max_mps3,
        };
        earliest_time_to_arrival_smooth(car.d0_m, car.v_mps, &limits)
    } else {
        earliest_time_to_arrival(car.d0_m, car.v_mps, params.v_lim_mps, car.a_max_mps2)
    };
    now_s + t
}

/// The cut (Eq. 17-18): which of `slots` wait for the next green. A car planned
/// after `window_end_s` does, and so does every car planned into a lane behind
/// where such a car still is (`where_now[i]`: car i's lane and distance to the line
/// now): it cannot pass it, however soon that car is to change lanes. (On a
/// generated fleet a cut car waited in its lane for a gap into its planned one, and
/// the five cars behind it lost the green they were planned into, 40 s off plan.)
pub fn cut_at_green_end(
    slots: &[Slot],
    where_now: &[(usize, f64)],
    window_end_s: f64,
) -> Vec<bool> {
    let mut cut: Vec<bool> = slots
        .iter()
        .map(|s| s.t_arr_s > window_end_s + GreenWindow::EPS_S)
        .collect();
    loop {
        let mut more = false;
        for i in 0..slots.len() {
            if cut[i] {
                continue;
            }
            let blocked = (0..slots.len()).any(|j| {
                cut[j] && where_now[j].0 == slots[i].lane && where_now[j].1 < where_now[i].1
            });
            if blocked {
                cut[i] = true;
                more = true;
            }
        }
        if !more {
            return cut;
        }
    }
}

/// Clusters for every car still approaching, one per green window that gets cars:
/// initial clustering by earliest arrival, sequencing, and the cut that moves cars
/// arriving after the green's end into the next window's cluster (Eq. 17-18).
/// Cars no known window can take are left out.
pub fn plan_clusters(
    now_s: f64,
    cars: &[CarObs],
    windows: &[GreenWindow],
    params: &PlanParams,
) -> Vec<Cluster> {
    let mut pending: Vec<(CarObs, f64)> = cars
        .iter()
        .filter(|c| c.d0_m > 0.0)
        .map(|c| (*c, earliest_arrival_s(now_s, c, params)))
        .collect();
    let mut clusters: Vec<Cluster> = Vec::new();
    let mut obstacles: Vec<Obstacle> = Vec::new();
    for w in windows {
        if pending.is_empty() {
            break;
        }
        if w.end_s < now_s {
            continue;
        }
        // Initial cluster (Sec. III.A): cars that can arrive by the window's end,
        // and that no car of a later window is ahead of in their lane: a car cannot
        // pass the one ahead of it. (A fast car behind a slow one was planned into
        // the earlier green, and the slow one, planned into the next, crossed in
        // the earlier one ahead of it: both 35-40 s off their plans.)
        let lanes = pending.iter().map(|(c, _)| c.lane + 1).max().unwrap_or(0);
        let mut blocked_from_m = vec![f64::INFINITY; lanes];
        for (c, t_e) in &pending {
            if *t_e > w.end_s + GreenWindow::EPS_S {
                blocked_from_m[c.lane] = blocked_from_m[c.lane].min(c.d0_m);
            }
        }
        let (candidates, later): (Vec<_>, Vec<_>) = pending.iter().partition(|(c, t_e)| {
            *t_e <= w.end_s + GreenWindow::EPS_S && c.d0_m < blocked_from_m[c.lane]
        });
        pending = later;
        if candidates.is_empty() {
            continue;
        }
        let seq_cars: Vec<SeqCar> = candidates
            .iter()
            .map(|(c, t_e)| SeqCar {
                id: c.id,
                lane: c.lane,
                d0_m: c.d0_m,
                release_s: t_e.max(w.start_s),
            })
            .collect();
        let Some(mut slots) = sequence(&seq_cars, &obstacles, params) else {
            pending.extend(candidates);
            continue;
        };
        let mut headway_s = params.headway_s;
        let mut discharge = false;
        if params.realistic {
            (slots, headway_s, discharge) = resequence_at_string_speed(
                now_s,
                w.end_s,
                &candidates,
                seq_cars,
                slots,
                &obstacles,
                params,
            );
        }
        // The cut (Eq. 17-18): arrivals after the green's end wait for the next one.
        let where_now: Vec<(usize, f64)> =
            candidates.iter().map(|(c, _)| (c.lane, c.d0_m)).collect();
        let cut = cut_at_green_end(&slots, &where_now, w.end_s);
        let mut kept = Vec::new();
        for ((slot, (car, t_e)), cut) in slots.drain(..).zip(candidates).zip(cut) {
            if cut {
                pending.push((car, t_e));
            } else {
                kept.push(Slot { t_e_s: t_e, ..slot });
            }
        }
        if kept.is_empty() {
            continue;
        }
        // A car cut from a lane is that lane's tail (a car behind a cut one in the
        // lane is cut too), so the kept sequence numbers stand.
        obstacles.extend(kept.iter().map(|s| {
            let d0 = cars.iter().find(|c| c.id == s.id).map_or(0.0, |c| c.d0_m);
            Obstacle {
                lane: s.lane,
                from_lane: s.from_lane,
                d0_m: d0,
            }
        }));
        let leader = kept
            .iter()
            .filter(|s| s.seq == 1)
            .min_by(|a, b| a.t_e_s.total_cmp(&b.t_e_s).then(a.id.cmp(&b.id)))
            .map(|s| s.id)
            .expect("a non-empty cluster has a first car");
        clusters.push(Cluster {
            window: *w,
            slots: kept,
            leader,
            headway_s,
            discharge,
        });
        pending.sort_by(|a, b| a.0.d0_m.total_cmp(&b.0.d0_m));
    }
    clusters
}

mod strings;

use strings::resequence_at_string_speed;
pub use strings::{JOIN_SETTLE_S, STRING_SPEED_ROUNDS, close_strings, time_discharge};

#[cfg(test)]
mod tests;
