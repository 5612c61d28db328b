//! The RSU's Coop-EAD planning loop: what it has heard, when it plans, what it
//! broadcasts. Pure: fed received BSMs and the time, it returns plan entries to send.
//!
//! ## When plans are made and revised
//!
//! - **A car enters range**: the first BSM of a car the last plan did not consider
//!   triggers a new plan of every car still approaching (new `plan_id`).
//! - **A car cannot keep its slot**: when a planned car's earliest arrival (Eq. 2-8,
//!   from its latest BSM) falls after the end of its cluster's green, so that it can
//!   no longer pass in it, the RSU plans again. A car that is late but still makes
//!   its green keeps the plan: its followers follow it, and replanning a string
//!   seconds before the line would only shuffle roles.
//! - **A green comes within the horizon** (the RSU knows `WINDOWS_AHEAD` greens) while
//!   a car is unplanned because no known green could take it: it is planned then,
//!   not on every tick before (on a long road most cars are that far).
//! - Otherwise the current plan is re-broadcast every [`REBROADCAST_S`], so that a
//!   car that missed it (loss, a late joiner) gets it.
//!
//! Cars are planned from what the RSU *received* (BSM position and speed), never from
//! the plant's truth; the fleet gives only what a registry would (lengths, limits).

use shared::fleet::Fleet;
use shared::msg::{Bsm, NO_CAR, PlanEntry, Role};
use shared::signal::GreenWindow;

use crate::planner::{CarObs, Cluster, PlanParams, SeqCar, plan_clusters};

/// Period of re-broadcasting an unchanged plan.
pub const REBROADCAST_S: f64 = 1.0;

/// A BSM older than this (s) says too little of where its car is now to judge that
/// the car has slipped from its slot: the RSU keeps the car's slot until it hears it
/// again. (Ten BSM periods; the vehicles extrapolate a reference for 1 s, too.)
pub const STALE_BSM_S: f64 = 1.0;

/// How long (s) the RSU gathers BSMs after hearing a car it has not planned before
/// it plans: one BSM period, in which every car in range sends one.
pub const NEWCOMER_GATHER_S: f64 = 0.1;

/// A car that could not stop before the line even braking at d_max (with a metre to
/// spare) crosses now, whatever a new plan said.
fn committed(c: &CarObs) -> bool {
    shared::arrival::committed_to_line(c.d0_m, c.v_mps, c.d_max_mps2)
}

pub struct CoopPlanner {
    params: PlanParams,
    /// J2735 id of the intersection planned for, in every entry.
    intersection_id: u32,
    stop_line_m: f64,
    /// The stop line of the intersection before this one on an arterial: a car is
    /// this RSU's once its front is past it (it plans for the next signal after
    /// crossing one). `NEG_INFINITY` for the first.
    upstream_line_m: f64,
    /// Per car of the fleet: id, antenna to front bumper, and its limits.
    registry: Vec<(u32, f64, shared::fleet::VehicleParams)>,
    step_s: f64,
    plan_id: u32,
    clusters: Vec<Cluster>,
    /// Per planned car (sorted by id): the end of its cluster's green.
    green_end: Vec<(u32, f64)>,
    /// Cars the last plan was made from (sorted), planned or left out for want of a
    /// known green window.
    considered: Vec<u32>,
    /// Index of the last green window the last plan could use.
    horizon: Option<u32>,
    /// This tick's observations (kept to reuse the allocation).
    obs: Vec<CarObs>,
    last_sent_s: f64,
    /// When the RSU first heard a car the current plan did not consider, if it has
    /// not planned since.
    newcomer_heard_s: Option<f64>,
}

impl CoopPlanner {
    /// The planner of intersection `index` of the fleet (0-based, in the order cars
    /// reach them).
    pub fn new(fleet: &Fleet, index: usize, step_s: f64) -> Self {
        let d = &fleet.defaults;
        let at = &fleet.intersections[index];
        Self {
            params: PlanParams {
                lanes: fleet.road.lanes.len(),
                v_lim_mps: fleet.road.speed_limit_mps,
                headway_s: d.headway_coop_s,
                d_min_h_m: d.length_m() + d.d_safe_m,
                car_length_m: d.length_m(),
                d_safe_m: d.d_safe_m,
                lane_change_s: fleet.road.lane_change_s,
                realistic: true,
            },
            intersection_id: at.id,
            stop_line_m: at.stop_line_m,
            upstream_line_m: index
                .checked_sub(1)
                .map_or(f64::NEG_INFINITY, |u| fleet.intersections[u].stop_line_m),
            registry: {
                // Only automated cars are planned: a `cv`'s BSMs are heard, but a
                // human drives it and takes no plan (an `hv` sends none).
                let mut r: Vec<_> = fleet
                    .cars
                    .iter()
                    .filter(|c| c.kind.is_cav())
                    .map(|c| (c.id, c.params.antenna_to_front_m, c.params.clone()))
                    .collect();
                r.sort_by_key(|e| e.0);
                r
            },
            step_s,
            plan_id: 0,
            clusters: Vec::new(),
            green_end: Vec::with_capacity(fleet.cars.len()),
            considered: Vec::with_capacity(fleet.cars.len()),
            horizon: None,
            obs: Vec::with_capacity(fleet.cars.len()),
            last_sent_s: f64::NEG_INFINITY,
            newcomer_heard_s: None,
        }
    }

    /// Revision of the current plan (0: none yet).
    pub fn plan_id(&self) -> u32 {
        self.plan_id
    }

    pub fn clusters(&self) -> &[Cluster] {
        &self.clusters
    }

    /// The car as its BSM describes it, moved on to `t_s` at its reported speed (the
    /// BSM is up to a BSM period plus the latency old).
    fn observe(&self, b: &Bsm, t_s: f64) -> Option<CarObs> {
        let at = self.registry.binary_search_by_key(&b.id, |r| r.0).ok()?;
        let (_, l_f, p) = &self.registry[at];
        let age_s = (t_s - b.k as f64 * self.step_s).max(0.0);
        // Still on the approach to the signal before ours: not ours to plan yet.
        if b.x_m + l_f < self.upstream_line_m {
            return None;
        }
        Some(CarObs {
            id: b.id,
            lane: b.lane as usize,
            d0_m: self.stop_line_m - (b.x_m + l_f) - b.speed_mps * age_s,
            v_mps: b.speed_mps,
            a_max_mps2: p.a_max_mps2,
            d_max_mps2: p.d_max_mps2,
            jerk_max_mps3: p.jerk_max_mps3,
        })
    }

    /// One RSU tick: `heard` is the latest BSM of every car heard so far, `windows`
    /// the green windows ahead. Appends to `out` the plan entries to broadcast now.
    pub fn step(
        &mut self,
        k: u64,
        t_s: f64,
        heard: &[Bsm],
        windows: &[GreenWindow],
        out: &mut Vec<PlanEntry>,
    ) {
        // Cars too close to stop before the line are committed to crossing now: they
        // keep the slot they have and are not planned again.
        let mut obs = std::mem::take(&mut self.obs);
        obs.clear();
        obs.extend(
            heard
                .iter()
                .filter_map(|b| self.observe(b, t_s))
                .filter(|c| !committed(c)),
        );
        let approaching = || obs.iter().filter(|c| c.d0_m > 0.0);
        // A newcomer is planned for one BSM period after it is first heard, so that
        // the cars that entered range with it, whose BSMs the channel's jitter
        // spreads over the next ticks, are in the same plan. (Planned at once, the
        // first plan of a run with 20-40 ms of latency held 7 of 16 cars; car 4
        // began the lane change it gave and the plan of all 16, 10 ms later, cost
        // three cars the first green.)
        if self.newcomer_heard_s.is_none()
            && approaching().any(|c| self.considered.binary_search(&c.id).is_err())
        {
            self.newcomer_heard_s = Some(t_s);
        }
        let newcomer = self
            .newcomer_heard_s
            .is_some_and(|t0| t_s - t0 >= NEWCOMER_GATHER_S - 1e-9);
        // A slip is judged from what the car reports, not from an old BSM moved on
        // at its old speed: an RSU that has been deaf for a few seconds would
        // otherwise see every car as slipped and replan (into the next green) cars
        // that were keeping their slots. (It did, under `outages.toml`'s RSU outage:
        // a car at 17 m/s was moved to the next green and braked at d_max.)
        let slipped = heard
            .iter()
            .filter(|b| t_s - b.k as f64 * self.step_s <= STALE_BSM_S)
            .filter_map(|b| self.observe(b, t_s))
            .filter(|c| c.d0_m > 0.0 && !committed(c))
            .any(|c| {
                self.green_end_of(c.id).is_some_and(|g_e| {
                    crate::planner::earliest_arrival_s(t_s, &c, &self.params)
                        > g_e + GreenWindow::EPS_S
                })
            });
        // A car left out for want of a known window is planned once a new window
        // comes within the horizon.
        let horizon = windows.last().map(|w| w.index);
        let unplanned = approaching().any(|c| {
            self.green_end_of(c.id).is_none() && self.considered.binary_search(&c.id).is_ok()
        });
        let further = unplanned && horizon > self.horizon;
        let replan = newcomer || slipped || further;
        // A cluster planned to cross at one speed whose leader has come to a stand
        // before the line (it waited for a lane change, say) leaves as a queue: its
        // plan is timed again as a discharge, in place (the same cars, lanes and
        // order; re-planning the whole fleet there moved cars between greens and
        // back). On a generated fleet such a cluster's followers crossed 2.3-3.3 s
        // after their one-speed slots.
        let stalled = if replan {
            None
        } else {
            self.clusters.iter().position(|c| {
                !c.discharge
                    && t_s <= c.window.end_s
                    && heard.iter().any(|b| {
                        b.id == c.leader
                            && t_s - b.k as f64 * self.step_s <= STALE_BSM_S
                            && b.speed_mps < shared::arrival::STANDSTILL_MPS
                            && self.observe(b, t_s).is_some_and(|o| o.d0_m > 0.0)
                    })
            })
        };
        if let Some(i) = stalled {
            self.retime_as_discharge(i, t_s, heard);
            self.plan_id += 1;
        } else if replan {
            self.clusters = plan_clusters(t_s, &obs, windows, &self.params);
            self.green_end.clear();
            for c in &self.clusters {
                self.green_end
                    .extend(c.slots.iter().map(|s| (s.id, c.window.end_s)));
            }
            self.green_end.sort_by_key(|e| e.0);
            self.considered.clear();
            self.considered.extend(approaching().map(|c| c.id));
            self.considered.sort_unstable();
            self.horizon = horizon;
            self.plan_id += 1;
            self.newcomer_heard_s = None;
        } else if t_s - self.last_sent_s < REBROADCAST_S - 1e-9 || self.clusters.is_empty() {
            self.obs = obs;
            return;
        }
        self.obs = obs;
        self.last_sent_s = t_s;
        self.entries(k, out);
    }

    /// Times cluster `i` again as a queue discharge from now: each car's release is
    /// its earliest arrival from its latest fresh BSM (its old one otherwise).
    fn retime_as_discharge(&mut self, i: usize, t_s: f64, heard: &[Bsm]) {
        let c = &self.clusters[i];
        let cars: Vec<SeqCar> = c
            .slots
            .iter()
            .map(|s| {
                let now = heard
                    .iter()
                    .find(|b| b.id == s.id && t_s - b.k as f64 * self.step_s <= STALE_BSM_S)
                    .and_then(|b| self.observe(b, t_s));
                let release = now.map_or(s.t_e_s, |o| {
                    crate::planner::earliest_arrival_s(t_s, &o, &self.params)
                });
                SeqCar {
                    id: s.id,
                    lane: s.lane,
                    d0_m: now.map_or(0.0, |o| o.d0_m),
                    release_s: release.max(c.window.start_s),
                }
            })
            .collect();
        let c = &mut self.clusters[i];
        for (s, car) in c.slots.iter_mut().zip(&cars) {
            if s.seq == 1 {
                s.t_arr_s = s.t_arr_s.max(car.release_s);
            }
        }
        crate::planner::time_discharge(&mut c.slots, &cars, 0.0, c.window.end_s, &self.params);
        c.discharge = true;
    }

    /// End of the green window the car is planned into.
    fn green_end_of(&self, id: u32) -> Option<f64> {
        self.green_end
            .binary_search_by_key(&id, |e| e.0)
            .ok()
            .map(|i| self.green_end[i].1)
    }

    fn entries(&self, k: u64, out: &mut Vec<PlanEntry>) {
        for c in &self.clusters {
            let leader_arrival = c
                .slots
                .iter()
                .find(|s| s.id == c.leader)
                .map_or(f64::NAN, |s| s.t_arr_s);
            let last = c.last_arrival_s();
            for s in &c.slots {
                // Fig. 4: the first car of a lane leads its string and follows the
                // cluster leader; every other car follows the car ahead in its lane.
                let (role, pred, pred_arrival) = match c.predecessor(s.id) {
                    _ if s.id == c.leader => (Role::ClusterLeader, NO_CAR, f64::NAN),
                    None => (Role::StringLeader, c.leader, leader_arrival),
                    Some(p) => (Role::Follower, p.id, p.t_arr_s),
                };
                out.push(PlanEntry {
                    k,
                    plan_id: self.plan_id,
                    id: s.id,
                    cluster: c.window.index,
                    leader_id: c.leader,
                    predecessor_id: pred,
                    cluster_size: c.slots.len() as u32,
                    role: role as u8,
                    lane: s.lane as u8,
                    seq: s.seq.min(255) as u8,
                    discharge: c.discharge as u8,
                    intersection_id: self.intersection_id,
                    planned_arrival_s: s.t_arr_s,
                    predecessor_arrival_s: pred_arrival,
                    cluster_last_arrival_s: last,
                    green_start_s: c.window.start_s,
                    green_end_s: c.window.end_s,
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_bsms(fleet: &Fleet) -> Vec<Bsm> {
        fleet
            .cars
            .iter()
            .map(|c| Bsm {
                id: c.id,
                msg_cnt: 1,
                lane: c.lane as u8,
                x_m: fleet.stop_line_m() - c.distance_m - c.params.antenna_to_front_m,
                speed_mps: c.speed_mps,
                ..Bsm::default()
            })
            .collect()
    }

    #[test]
    fn plans_once_for_the_paper_fleet_then_rebroadcasts_each_second() {
        let fleet = Fleet::paper();
        let mut p = CoopPlanner::new(&fleet, 0, 0.01);
        let windows = fleet.signal().green_windows_from(0.0, 3);
        let bsms = paper_bsms(&fleet);
        let mut out = Vec::new();
        // Heard at 0.01 s: gathered for one BSM period, planned at 0.11 s.
        p.step(1, 0.01, &bsms, &windows, &mut out);
        assert!(out.is_empty());
        p.step(11, 0.11, &bsms, &windows, &mut out);
        assert_eq!(out.len(), 16);
        assert!(out.iter().all(|e| e.plan_id == 1));
        let leader = out
            .iter()
            .find(|e| e.role == Role::ClusterLeader as u8 && e.cluster == 0)
            .unwrap();
        assert_eq!(leader.id, 1);
        let four = out.iter().find(|e| e.id == 4).unwrap();
        assert_eq!(four.role, Role::StringLeader as u8);
        assert_eq!(four.predecessor_id, 1);
        out.clear();
        p.step(12, 0.12, &bsms, &windows, &mut out);
        assert!(out.is_empty());
        p.step(111, 1.11, &bsms, &windows, &mut out);
        assert_eq!(out.len(), 16);
        assert!(
            out.iter().all(|e| e.plan_id == 1),
            "unchanged plan keeps its id"
        );
    }

    /// A cluster planned to cross at one speed whose leader comes to a stand before
    /// the line is timed again, once, as a queue discharge: same cars and lanes, a
    /// new plan id, headways that start near 3.6 s.
    #[test]
    fn a_stalled_cluster_is_timed_again_as_a_discharge() {
        let fleet = Fleet::paper();
        let mut p = CoopPlanner::new(&fleet, 0, 0.01);
        let windows = fleet.signal().green_windows_from(0.0, 3);
        let mut bsms = paper_bsms(&fleet);
        let mut out = Vec::new();
        p.step(1, 0.01, &bsms, &windows, &mut out);
        p.step(11, 0.11, &bsms, &windows, &mut out);
        let first: Vec<PlanEntry> = std::mem::take(&mut out);
        assert!(first.iter().all(|e| e.plan_id == 1 && e.discharge == 0));
        // 20 s in, car 1 (the leader) stands 20 m before the line; the others were
        // last heard long ago (so none can be judged to slip).
        let car1 = &fleet.cars[0];
        bsms[0].k = 2000;
        bsms[0].speed_mps = 0.0;
        bsms[0].x_m = fleet.stop_line_m() - 20.0 - car1.params.antenna_to_front_m;
        p.step(2000, 20.0, &bsms, &windows, &mut out);
        assert!(!out.is_empty(), "sent at once");
        assert!(out.iter().all(|e| e.plan_id == 2), "{out:?}");
        let c0: Vec<&PlanEntry> = out.iter().filter(|e| e.cluster == 0).collect();
        assert!(c0.iter().all(|e| e.discharge == 1));
        for e in &c0 {
            let before = first.iter().find(|f| f.id == e.id).unwrap();
            assert_eq!(
                (e.lane, e.seq, e.role),
                (before.lane, before.seq, before.role)
            );
        }
        let arrival = |lane: u8, seq: u8| {
            c0.iter()
                .find(|e| e.lane == lane && e.seq == seq)
                .unwrap()
                .planned_arrival_s
        };
        let lane = first.iter().find(|e| e.id == 1).unwrap().lane;
        assert!(arrival(lane, 1) >= 27.0);
        let h = arrival(lane, 2) - arrival(lane, 1);
        assert!(h > 3.0 && h < 4.0, "{h}");
        // Once: the next re-broadcast keeps the plan.
        out.clear();
        p.step(2100, 21.0, &bsms, &windows, &mut out);
        assert!(out.iter().all(|e| e.plan_id == 2));
    }

    #[test]
    fn a_newcomer_triggers_a_new_plan() {
        let fleet = Fleet::paper();
        let mut p = CoopPlanner::new(&fleet, 0, 0.01);
        let windows = fleet.signal().green_windows_from(0.0, 3);
        let bsms = paper_bsms(&fleet);
        let mut out = Vec::new();
        // Cars heard over the gathering period all go into the first plan.
        p.step(1, 0.01, &bsms[..7], &windows, &mut out);
        p.step(5, 0.05, &bsms[..15], &windows, &mut out);
        assert!(out.is_empty());
        p.step(11, 0.11, &bsms[..15], &windows, &mut out);
        assert_eq!(out.len(), 15);
        assert!(out.iter().all(|e| e.plan_id == 1));
        // A car heard later is planned one BSM period after it is heard.
        out.clear();
        p.step(20, 0.20, &bsms, &windows, &mut out);
        p.step(29, 0.29, &bsms, &windows, &mut out);
        assert!(out.is_empty());
        p.step(30, 0.30, &bsms, &windows, &mut out);
        assert_eq!(out.len(), 16);
        assert!(out.iter().all(|e| e.plan_id == 2));
    }
}
