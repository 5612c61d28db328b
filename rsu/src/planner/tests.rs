//! Unit tests of `planner`.

use super::*;
use shared::fleet::Fleet;

fn paper_params() -> PlanParams {
    let f = Fleet::paper();
    PlanParams {
        lanes: 2,
        v_lim_mps: f.road.speed_limit_mps,
        headway_s: f.defaults.headway_coop_s,
        d_min_h_m: f.defaults.length_m() + f.defaults.d_safe_m,
        car_length_m: f.defaults.length_m(),
        d_safe_m: f.defaults.d_safe_m,
        lane_change_s: f.road.lane_change_s,
        realistic: false,
    }
}

fn paper_cars() -> Vec<CarObs> {
    let f = Fleet::paper();
    f.cars
        .iter()
        .map(|c| CarObs {
            id: c.id,
            lane: c.lane,
            d0_m: c.distance_m,
            v_mps: c.speed_mps,
            a_max_mps2: c.params.a_max_mps2,
            d_max_mps2: c.params.d_max_mps2,
            jerk_max_mps3: c.params.jerk_max_mps3,
        })
        .collect()
}

/// A queue standing at the line when its green starts (cars stopped by a fault):
/// it leaves as a discharge, with headways that shrink from about 3.6 s to t_min, so
/// an 8 s green takes five cars a lane. Held at the leader's crawl, the string
/// got one car a lane (5 s and more a car).
#[test]
fn a_queue_standing_at_the_line_leaves_as_a_discharge() {
    let cars: Vec<CarObs> = (0..12)
        .map(|i| CarObs {
            id: i + 1,
            lane: (i % 2) as usize,
            d0_m: 1.0 + 7.5 * (i / 2) as f64,
            v_mps: 0.0,
            a_max_mps2: 3.5,
            d_max_mps2: 3.5,
            jerk_max_mps3: 2.0,
        })
        .collect();
    let p = PlanParams {
        realistic: true,
        ..paper_params()
    };
    let windows = [GreenWindow {
        index: 0,
        start_s: 2.0,
        end_s: 10.0,
        yellow_s: 2.0,
    }];
    let clusters = plan_clusters(0.0, &cars, &windows, &p);
    let c = &clusters[0];
    assert!(c.discharge, "{c:?}");
    assert_eq!(c.headway_s, p.headway_s);
    for lane in 0..2 {
        let mut lane_slots: Vec<&Slot> = c.slots.iter().filter(|s| s.lane == lane).collect();
        lane_slots.sort_by_key(|s| s.seq);
        assert_eq!(lane_slots.len(), 5, "{lane_slots:?}");
        let h: Vec<f64> = lane_slots
            .windows(2)
            .map(|w| w[1].t_arr_s - w[0].t_arr_s)
            .collect();
        assert!(h[0] > 3.0 && h[0] < 4.0, "{h:?}");
        assert!(h.windows(2).all(|w| w[1] <= w[0] + 1e-9), "{h:?}");
        assert!(h.iter().all(|&x| x >= p.headway_s - 1e-9), "{h:?}");
        // Nobody before its own earliest arrival, nobody after the green.
        for s in &lane_slots {
            assert!(s.t_arr_s + 1e-9 >= s.t_e_s.max(2.0), "{s:?}");
            assert!(s.t_arr_s <= 10.0 + GreenWindow::EPS_S, "{s:?}");
        }
    }
}

/// A queue starting up behind leaders already moving (the 40-car fleet replanned
/// 6 s into its green after an RSU outage, speeds as its BSMs gave them): each lane
/// is led by a car 10 m out at 5.5 m/s, and the cars behind it still crawl at
/// 0.5-4 m/s, 7.5-9 m apart. Timed as a one-speed string, the string's leader was
/// pushed back until only its three leaders passed in the 9 s left; timed as the
/// queue it is, every lane passes its leader and at least two cars behind it,
/// each no earlier than it can arrive, with t_min between them.
#[test]
fn a_queue_starting_up_behind_a_moving_leader_leaves_as_a_discharge() {
    let speeds = [5.5, 4.0, 2.5, 1.5, 1.0, 0.8, 0.5];
    let cars: Vec<CarObs> = (0..21)
        .map(|i| CarObs {
            id: i + 1,
            lane: (i % 3) as usize,
            d0_m: 10.0 + 8.5 * (i / 3) as f64,
            v_mps: speeds[(i / 3) as usize],
            a_max_mps2: 2.5,
            d_max_mps2: 4.5,
            jerk_max_mps3: 2.0,
        })
        .collect();
    let p = PlanParams {
        lanes: 3,
        realistic: true,
        ..paper_params()
    };
    let windows = [GreenWindow {
        index: 0,
        start_s: -6.0,
        end_s: 9.0,
        yellow_s: 3.0,
    }];
    let clusters = plan_clusters(0.0, &cars, &windows, &p);
    let c = &clusters[0];
    assert_eq!(c.window.index, 0, "{clusters:?}");
    assert!(c.discharge, "{c:?}");
    for lane in 0..3 {
        let mut lane_slots: Vec<&Slot> = c.slots.iter().filter(|s| s.lane == lane).collect();
        lane_slots.sort_by_key(|s| s.seq);
        assert!(lane_slots.len() >= 3, "lane {lane}: {lane_slots:?}");
        for w in lane_slots.windows(2) {
            assert!(w[1].t_arr_s >= w[0].t_arr_s + p.headway_s - 1e-9, "{w:?}");
        }
        for s in &lane_slots {
            assert!(s.t_arr_s + 1e-9 >= s.t_e_s, "{s:?}");
            assert!(s.t_arr_s <= 9.0 + GreenWindow::EPS_S, "{s:?}");
        }
    }
}

/// Among cruising cars the one-speed string stands: the queue timing is only an
/// alternative where some car of the cluster is as slow as a queue. The paper fleet
/// with its last car at a crawl builds the alternative, and its first green still
/// takes the cars the paper fleet's does but for, at most, the crawler.
#[test]
fn cruising_cars_cross_as_a_one_speed_string() {
    let p = PlanParams {
        realistic: true,
        ..paper_params()
    };
    let f = Fleet::paper();
    let windows = f.signal().green_windows_from(0.0, 2);
    let clusters = plan_clusters(0.0, &paper_cars(), &windows, &p);
    assert!(clusters.iter().all(|c| !c.discharge), "{clusters:?}");
    let first = |cs: &[Cluster]| {
        cs.iter()
            .find(|c| c.window.index == 0)
            .map_or(0, |c| c.slots.len())
    };
    let mut cars = paper_cars();
    let crawler = cars
        .iter_mut()
        .max_by(|a, b| a.d0_m.total_cmp(&b.d0_m))
        .unwrap();
    crawler.v_mps = 2.0;
    let with_crawler = plan_clusters(0.0, &cars, &windows, &p);
    assert!(
        first(&with_crawler) + 1 >= first(&clusters),
        "{with_crawler:?}"
    );
}

#[test]
fn paper_fleet_plans_15_cars_into_the_first_green_at_the_optimum() {
    let f = Fleet::paper();
    let windows = f.signal().green_windows_from(0.0, 3);
    let clusters = plan_clusters(0.0, &paper_cars(), &windows, &paper_params());
    assert_eq!(clusters.len(), 2);
    let c1 = &clusters[0];
    assert_eq!(c1.window.index, 0);
    assert_eq!(c1.slots.len(), 15);
    assert!(c1.slots.iter().all(|s| s.id != 16));
    // paper-notes 3: the least total first-green arrival time is 454.0 s.
    let total: f64 = c1.slots.iter().map(|s| s.t_arr_s).sum();
    assert!((total - 454.0).abs() < 1e-6, "total {total}");
    // paper-notes 4: with one lane change.
    let changes = c1.slots.iter().filter(|s| s.lane != s.from_lane).count();
    assert_eq!(changes, 1, "{:?}", c1.slots);
    assert_eq!(c1.leader, 1);
    let c2 = &clusters[1];
    assert_eq!(c2.window.index, 1);
    assert_eq!(c2.slots.iter().map(|s| s.id).collect::<Vec<_>>(), vec![16]);
    assert_eq!(c2.leader, 16);
    assert_plan_satisfies_constraints(c1, &paper_cars(), &paper_params());

    // With the jerk-bounded earliest arrivals the cars really drive, the same 15
    // cars make the first green; the last slots move a little later.
    let smooth = PlanParams {
        realistic: true,
        ..paper_params()
    };
    let clusters = plan_clusters(0.0, &paper_cars(), &windows, &smooth);
    assert_eq!(clusters[0].slots.len(), 15);
    let total: f64 = clusters[0].slots.iter().map(|s| s.t_arr_s).sum();
    assert!(total >= 454.0 - 1e-6, "{total}");
    assert_plan_satisfies_constraints(&clusters[0], &paper_cars(), &smooth);
    // One string per lane (Sec. III.C), closed up: the tails whose own earliest
    // arrival binds (15 on lane a, 14 on lane b) delay the string ahead of them
    // rather than cross behind a hole, so every car crosses exactly one headway
    // after its predecessor.
    let c = &clusters[0];
    assert_eq!(c.headway_s, 1.0);
    let mut leaders: Vec<u32> = c.string_leaders().map(|s| s.id).collect();
    leaders.sort();
    assert_eq!(leaders, vec![1, 4]);
    for s in c.slots.iter().filter(|s| s.seq > 1) {
        let p = c.predecessor(s.id).unwrap();
        assert!(
            (s.t_arr_s - p.t_arr_s - 1.0).abs() < 1e-9,
            "{s:?} after {p:?}"
        );
    }
    // The tails still make the first green.
    for tail in [14, 15] {
        let s = c.slots.iter().find(|s| s.id == tail).unwrap();
        assert!(s.t_arr_s <= c.window.end_s, "{s:?}");
    }
}

/// The paper fleet's 16 cars, released at the first green (27 s) or their earliest
/// arrival: the sequencing search never fills its beam, so it is exact there.
#[test]
fn the_paper_fleet_never_reaches_the_sequencing_bound() {
    let p = paper_params();
    let cars: Vec<SeqCar> = paper_cars()
        .iter()
        .map(|c| SeqCar {
            id: c.id,
            lane: c.lane,
            d0_m: c.d0_m,
            release_s: earliest_arrival_s(0.0, c, &p).max(27.0),
        })
        .collect();
    let (slots, bounded) = sequence_within(&cars, &[], &p, SEQUENCE_BEAM);
    assert!(slots.is_some());
    assert!(!bounded);
    // A beam far too small for it is reached, and still gives a feasible plan.
    let (slots, bounded) = sequence_within(&cars, &[], &p, 2);
    assert!(bounded && slots.is_some());
}

/// A 60-car green on 4 lanes, beyond any exact search: the beam gives a plan that
/// meets Eq. 11-15, no worse than the plan of a much wider beam by more than a
/// few headways, and no worse than every car staying in its lane.
#[test]
fn a_large_cluster_is_planned_within_the_bound() {
    let mut rng = Rng(0x5151_2727_0042_0001);
    let p = PlanParams {
        lanes: 4,
        ..paper_params()
    };
    let mut next_d = [40.0, 45.0, 50.0, 55.0];
    let cars: Vec<SeqCar> = (0..60)
        .map(|i| {
            let lane = (rng.unit_f64() * 4.0) as usize % 4;
            let d = next_d[lane];
            next_d[lane] += 8.0 + rng.unit_f64() * 30.0;
            SeqCar {
                id: i + 1,
                lane,
                d0_m: d,
                release_s: 27.0
                    + if rng.unit_f64() < 0.5 {
                        0.0
                    } else {
                        rng.unit_f64() * 10.0
                    },
            }
        })
        .collect();
    let (slots, bounded) = sequence_within(&cars, &[], &p, SEQUENCE_BEAM);
    assert!(bounded, "the instance is meant to exceed the beam");
    let slots = slots.expect("a plan");
    let sum = |s: &[Slot]| s.iter().map(|x| x.t_arr_s).sum::<f64>();
    let own = own_lanes(&cars, &p);
    assert!(
        sum(&slots) <= sum(&own) + 1e-6,
        "{} vs own lanes {}",
        sum(&slots),
        sum(&own)
    );
    let (wide, _) = sequence_within(&cars, &[], &p, 8 * SEQUENCE_BEAM);
    let wide = wide.expect("a plan");
    assert!(
        sum(&slots) <= sum(&wide) + 3.0 * p.headway_s,
        "{} vs {}",
        sum(&slots),
        sum(&wide)
    );
    assert_sequence_satisfies_constraints(slots, &cars, &p);
}

/// [`assert_plan_satisfies_constraints`] on a bare sequence of `cars` (one
/// open-ended window from 27 s; the car's kinematics do not enter Eq. 11-15).
fn assert_sequence_satisfies_constraints(slots: Vec<Slot>, cars: &[SeqCar], p: &PlanParams) {
    let cluster = Cluster {
        window: GreenWindow {
            index: 0,
            start_s: 27.0,
            end_s: 1e9,
            yellow_s: 0.0,
        },
        slots,
        leader: 0,
        headway_s: p.headway_s,
        discharge: false,
    };
    let obs: Vec<CarObs> = cars
        .iter()
        .map(|c| CarObs {
            id: c.id,
            lane: c.lane,
            d0_m: c.d0_m,
            v_mps: 10.0,
            a_max_mps2: 3.5,
            d_max_mps2: 3.5,
            jerk_max_mps3: 2.0,
        })
        .collect();
    assert_plan_satisfies_constraints(&cluster, &obs, p);
}

/// Eq. 11-15 on a cluster: one slot per car (11), positions unique (12), headways
/// (13), lane changes clear (14), no arrival before release (15).
fn assert_plan_satisfies_constraints(c: &Cluster, cars: &[CarObs], p: &PlanParams) {
    let ids: std::collections::BTreeSet<u32> = c.slots.iter().map(|s| s.id).collect();
    assert_eq!(ids.len(), c.slots.len(), "Eq. 11");
    let mut seen = std::collections::BTreeSet::new();
    for s in &c.slots {
        assert!(seen.insert((s.lane, s.seq)), "Eq. 12: {s:?}");
        assert!(
            s.t_arr_s + 1e-9 >= s.t_e_s.max(c.window.start_s),
            "Eq. 15: {s:?}"
        );
        assert!(s.lane.abs_diff(s.from_lane) <= 1);
        if let Some(prev) = c.predecessor(s.id) {
            assert!(
                s.t_arr_s - prev.t_arr_s >= p.headway_s - 1e-9,
                "Eq. 13: {s:?}"
            );
        }
        if s.lane != s.from_lane {
            let d_i = cars.iter().find(|x| x.id == s.id).unwrap().d0_m;
            for o in c.slots.iter().filter(|o| o.id != s.id && o.lane == s.lane) {
                let d_o = cars.iter().find(|x| x.id == o.id).unwrap().d0_m;
                assert!((d_i - d_o).abs() >= p.d_min_h_m, "Eq. 14: {s:?} vs {o:?}");
            }
        }
    }
}

/// Exhaustive reference: every lane assignment, arrivals in road order per lane.
fn brute_force(cars: &[SeqCar], p: &PlanParams) -> Option<(f64, usize)> {
    let n = cars.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| {
        cars[a]
            .d0_m
            .total_cmp(&cars[b].d0_m)
            .then(cars[a].id.cmp(&cars[b].id))
    });
    let mut best: Option<(f64, usize)> = None;
    let mut choice = vec![0usize; n];
    let total = 3usize.pow(n as u32);
    'outer: for code in 0..total {
        let mut c = code;
        for i in 0..n {
            let delta = c % 3;
            c /= 3;
            let lane = cars[i].lane as i64 + delta as i64 - 1;
            if lane < 0 || lane >= p.lanes as i64 {
                continue 'outer;
            }
            choice[i] = lane as usize;
        }
        for i in 0..n {
            for j in 0..n {
                if i != j
                    && choice[i] == choice[j]
                    && (choice[i] != cars[i].lane || choice[j] != cars[j].lane)
                    && (cars[i].d0_m - cars[j].d0_m).abs() < p.d_min_h_m
                {
                    continue 'outer;
                }
            }
        }
        let mut last = vec![f64::NEG_INFINITY; p.lanes];
        let mut sum = 0.0;
        for &i in &order {
            let l = choice[i];
            let t = if last[l] == f64::NEG_INFINITY {
                cars[i].release_s
            } else {
                cars[i].release_s.max(last[l] + p.headway_s)
            };
            last[l] = t;
            sum += t;
        }
        let changes = (0..n).filter(|&i| choice[i] != cars[i].lane).count();
        if best.is_none_or(|(s, ch)| sum < s - 1e-9 || ((sum - s).abs() <= 1e-9 && changes < ch)) {
            best = Some((sum, changes));
        }
    }
    best
}

use shared::rng::XorShift64 as Rng;

#[test]
fn sequencing_is_optimal_against_exhaustive_search() {
    let mut rng = Rng(0x9e3779b97f4a7c15);
    for case in 0..300 {
        let lanes = 2 + (case % 2);
        let n = 2 + (rng.unit_f64() * 7.0) as usize; // 2..=8 cars
        let p = PlanParams {
            lanes,
            v_lim_mps: 17.88,
            headway_s: 1.0,
            d_min_h_m: 7.0,
            car_length_m: 5.0,
            d_safe_m: 2.0,
            lane_change_s: 3.0,
            realistic: false,
        };
        let cars: Vec<SeqCar> = (0..n)
            .map(|i| SeqCar {
                id: i as u32 + 1,
                lane: (rng.unit_f64() * lanes as f64) as usize,
                d0_m: 50.0 + rng.unit_f64() * 60.0,
                // Many equal releases (clipped to green start) and some later ones.
                release_s: 27.0
                    + if rng.unit_f64() < 0.5 {
                        0.0
                    } else {
                        rng.unit_f64() * 6.0
                    },
            })
            .collect();
        // Keep the validated-fleet invariant: no two cars of a lane overlap.
        let overlap = cars.iter().enumerate().any(|(i, a)| {
            cars.iter()
                .skip(i + 1)
                .any(|b| a.lane == b.lane && (a.d0_m - b.d0_m).abs() < 5.0)
        });
        if overlap {
            continue;
        }
        let want = brute_force(&cars, &p).expect("staying put is always feasible");
        let got = sequence(&cars, &[], &p).expect("feasible");
        let sum: f64 = got.iter().map(|s| s.t_arr_s).sum();
        let changes = got.iter().filter(|s| s.lane != s.from_lane).count();
        assert!(
            (sum - want.0).abs() < 1e-6,
            "case {case}: {sum} vs {} for {cars:?}",
            want.0
        );
        assert_eq!(changes, want.1, "case {case}: {cars:?}");
        assert_sequence_satisfies_constraints(got, &cars, &p);
    }
}

/// `close_strings` on random sequences: every lane crosses at exactly one headway
/// per car up to the green's end, no car earlier than sequencing gave it, each
/// lane's last car in the green at its own time, and the cars after the green's
/// end (the tail the cut will move) untouched.
#[test]
fn closed_strings_cross_at_one_headway_and_no_car_earlier() {
    let mut rng = Rng(0x2545f4914f6cdd1d);
    for _ in 0..500 {
        let lanes = 1 + rng.below(3);
        let h = 1.0 + rng.unit_f64();
        let end_s = 30.0;
        let cars: Vec<SeqCar> = (0..1 + rng.below(10))
            .map(|i| SeqCar {
                id: i as u32 + 1,
                lane: rng.below(lanes),
                d0_m: 100.0 + 50.0 * i as f64,
                release_s: 20.0 + 15.0 * rng.unit_f64(),
            })
            .collect();
        let p = PlanParams {
            lanes,
            v_lim_mps: 17.88,
            headway_s: h,
            d_min_h_m: 7.0,
            car_length_m: 5.0,
            d_safe_m: 2.0,
            lane_change_s: 3.0,
            realistic: false,
        };
        let before = own_lanes(&cars, &p);
        let mut after = before.clone();
        close_strings(&mut after, h, end_s);
        for (b, a) in before.iter().zip(&after) {
            assert_eq!((a.id, a.lane, a.seq), (b.id, b.lane, b.seq));
            assert!(a.t_arr_s >= b.t_arr_s - 1e-9, "{a:?} earlier than {b:?}");
            if b.t_arr_s > end_s {
                assert_eq!(a.t_arr_s, b.t_arr_s, "after the green: {b:?}");
            }
        }
        for lane in 0..lanes {
            let mut kept: Vec<(&Slot, &Slot)> = before
                .iter()
                .zip(&after)
                .filter(|(b, _)| b.lane == lane && b.t_arr_s <= end_s)
                .collect();
            kept.sort_by_key(|(b, _)| b.seq);
            for w in kept.windows(2) {
                let gap = w[1].1.t_arr_s - w[0].1.t_arr_s;
                assert!((gap - h).abs() < 1e-9, "lane {lane}: {w:?}");
            }
            if let Some((b, a)) = kept.last() {
                assert!(
                    (a.t_arr_s - b.t_arr_s).abs() < 1e-9,
                    "last car moved: {a:?}"
                );
            }
        }
    }
}

/// A car cut into the next green that is still in the lane another car is
/// planned to cross in, ahead of it, takes that car with it (and the one behind),
/// but not a car ahead of it, nor one in another lane.
#[test]
fn a_car_behind_a_cut_car_in_its_lane_is_cut_too() {
    let slot = |id: u32, lane: usize, seq: usize, t_arr_s: f64| Slot {
        id,
        from_lane: lane,
        lane,
        seq,
        t_e_s: 0.0,
        t_arr_s,
    };
    // Car 2 is in lane 1 at 20 m, planned into lane 0 after the green's end (10 s).
    let slots = [
        slot(1, 1, 1, 5.0),
        Slot {
            from_lane: 1,
            ..slot(2, 0, 2, 11.0)
        },
        slot(3, 1, 2, 6.0),
        slot(4, 1, 3, 7.0),
        slot(5, 0, 1, 5.0),
    ];
    let where_now = [(1, 10.0), (1, 20.0), (1, 30.0), (1, 40.0), (0, 35.0)];
    let cut = cut_at_green_end(&slots, &where_now, 10.0);
    assert_eq!(cut, vec![false, true, true, true, false]);
    // With car 2 already in lane 0, only the car behind it there waits.
    let elsewhere = [(1, 10.0), (0, 20.0), (1, 30.0), (1, 40.0), (0, 15.0)];
    let cut = cut_at_green_end(&slots, &elsewhere, 10.0);
    assert_eq!(cut, vec![false, true, false, false, false]);
}

/// A fast car behind a slow one in its lane cannot cross before it: it is not in
/// an earlier green's cluster than the slow one.
#[test]
fn no_car_is_clustered_before_the_car_ahead_in_its_lane() {
    let car = |id: u32, d0_m: f64, v_mps: f64| CarObs {
        id,
        lane: 0,
        d0_m,
        v_mps,
        a_max_mps2: 3.5,
        d_max_mps2: 3.5,
        jerk_max_mps3: 2.0,
    };
    let p = PlanParams {
        lanes: 1,
        realistic: true,
        ..paper_params()
    };
    let windows = [
        GreenWindow {
            index: 0,
            start_s: 0.0,
            end_s: 5.5,
            yellow_s: 3.0,
        },
        GreenWindow {
            index: 1,
            start_s: 40.0,
            end_s: 52.0,
            yellow_s: 3.0,
        },
    ];
    // Car 1 stands 60 m from the line (t_e past 5.5 s); car 2, 20 m behind it at
    // the limit, could be there in 4.5 s were it alone.
    let cars = [car(1, 60.0, 0.0), car(2, 80.0, 17.88)];
    assert!(earliest_arrival_s(0.0, &cars[0], &p) > 5.5);
    assert!(earliest_arrival_s(0.0, &cars[1], &p) < 5.5);
    let clusters = plan_clusters(0.0, &cars, &windows, &p);
    assert_eq!(clusters.len(), 1, "{clusters:?}");
    assert_eq!(clusters[0].window.index, 1);
    let ids: Vec<u32> = clusters[0].slots.iter().map(|s| s.id).collect();
    assert_eq!(ids.len(), 2, "{ids:?}");
}

#[test]
fn a_car_that_cannot_make_the_green_is_cut_into_the_next() {
    let p = PlanParams {
        lanes: 1,
        v_lim_mps: 17.88,
        headway_s: 1.0,
        d_min_h_m: 7.0,
        car_length_m: 5.0,
        d_safe_m: 2.0,
        lane_change_s: 3.0,
        realistic: false,
    };
    let windows = [
        GreenWindow {
            index: 0,
            start_s: 27.0,
            end_s: 29.0,
            yellow_s: 2.0,
        },
        GreenWindow {
            index: 1,
            start_s: 64.0,
            end_s: 72.0,
            yellow_s: 2.0,
        },
    ];
    let cars: Vec<CarObs> = (0..4)
        .map(|i| CarObs {
            id: i + 1,
            lane: 0,
            d0_m: 100.0 + 10.0 * i as f64,
            v_mps: 10.0,
            a_max_mps2: 3.5,
            d_max_mps2: 3.5,
            jerk_max_mps3: 2.0,
        })
        .collect();
    let c = plan_clusters(0.0, &cars, &windows, &p);
    assert_eq!(c[0].slots.len(), 3); // 27, 28, 29
    assert_eq!(c[1].slots.len(), 1);
    assert_eq!(c[1].slots[0].id, 4);
    assert_eq!(c[1].slots[0].t_arr_s, 64.0);
}
