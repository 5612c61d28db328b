//! Timing a cluster's strings once it is sequenced: at one speed behind the cluster
//! leader (Sec. III.C), closed up to one headway a car, or, where the cars are as
//! slow as a queue, as a queue discharge from the line.

use super::*;

/// Time (s) a car that catches up with its string needs beyond the kinematic bound
/// of [`earliest_time_to_arrival_at_speed`] to settle at its spacing: the consensus
/// law closes the last metres smoothly, not at full braking: the paper fleet's
/// tails, the cars furthest behind their strings, crossed 0.57-0.65 s after the
/// bound when this was 0.5 s.
pub const JOIN_SETTLE_S: f64 = 1.0;

/// The cluster crosses at its leader's approach speed; a car that must join the
/// string behind it cannot cross faster, so its release is its earliest arrival at
/// that speed. Sequence again with those releases, and close every string up
/// ([`close_strings`]), until the leader and the arrivals stay the same: closing a
/// string up delays its leader, which slows the string and delays the releases
/// behind it a little more, so the rounds converge from below (at most
/// [`STRING_SPEED_ROUNDS`]).
pub(super) fn resequence_at_string_speed(
    now_s: f64,
    window_end_s: f64,
    candidates: &[(CarObs, f64)],
    mut seq_cars: Vec<SeqCar>,
    mut slots: Vec<Slot>,
    obstacles: &[Obstacle],
    params: &PlanParams,
) -> (Vec<Slot>, f64, bool) {
    let mut headway_s = params.headway_s;
    let base: Vec<f64> = seq_cars.iter().map(|c| c.release_s).collect();
    // Where some car is as slow as a queue, the same cars timed as a queue
    // discharge behind the leader's approach speed, kept to compare with the
    // one-speed string the rounds converge to. (Among cruising cars a queue timing
    // passed one car more on paper, and the string crossed later on more fuel.)
    let mut as_queue: Option<Vec<Slot>> = None;
    for round in 0..STRING_SPEED_ROUNDS {
        let leader = leader_of(&slots, candidates);
        let Some(li) = candidates.iter().position(|(c, _)| c.id == leader) else {
            break;
        };
        let v_string = string_speed(now_s, &candidates[li].0, &slots[li], params);
        if round == 0 && is_slow_string(v_string) {
            // Too slow to cross as a string at one speed: the cluster leaves as a
            // queue does, the lanes and order as sequenced.
            time_discharge(&mut slots, &seq_cars, v_string, window_end_s, params);
            return (slots, params.headway_s, true);
        }
        if round == 0 && candidates.iter().any(|(c, _)| is_slow_string(c.v_mps)) {
            let mut q = slots.clone();
            time_discharge(&mut q, &seq_cars, v_string, window_end_s, params);
            as_queue = Some(q);
        }
        // A string that crosses at one speed below the one that keeps the minimum
        // headway with a safe gap is planned with the headway that gap needs.
        let local = PlanParams {
            headway_s: min_string_headway_s(
                v_string,
                params.car_length_m,
                params.d_safe_m,
                params.headway_s,
            ),
            ..*params
        };
        for (i, (c, _)) in candidates.iter().enumerate() {
            let at_speed = now_s
                + earliest_time_to_arrival_at_speed(
                    c.d0_m,
                    c.v_mps,
                    v_string,
                    params.v_lim_mps,
                    c.a_max_mps2,
                    STRING_APPROACH_DECEL_MPS2,
                );
            seq_cars[i].release_s = if i == li {
                base[i]
            } else if at_speed > base[i] {
                // Joining the string binds: the follower settles behind its
                // predecessor rather than braking at the last instant.
                at_speed + JOIN_SETTLE_S
            } else {
                base[i]
            };
        }
        let Some(mut next) = sequence(&seq_cars, obstacles, &local) else {
            break;
        };
        close_strings(&mut next, local.headway_s, window_end_s);
        let settled = leader_of(&next, candidates) == leader
            && next
                .iter()
                .zip(&slots)
                .all(|(a, b)| a.lane == b.lane && (a.t_arr_s - b.t_arr_s).abs() < 1e-3);
        slots = next;
        headway_s = local.headway_s;
        if settled {
            break;
        }
    }
    // A string whose cars are still slow behind a moving leader (a queue starting
    // up: some car of it below the queue speed) cannot close up at one speed: the
    // rounds push its leader, then every car, later, and the cut moves them to the
    // next green. Timed as the queue it is, more
    // of them pass. The one-speed string is kept unless the queue passes more cars
    // in the green. (A 40-car fleet whose RSU was down from 22 s to 32 s, green from
    // 30 s: replanned at 36 s with every string crawling behind its leader, the
    // one-speed plan kept 3 cars in the green, 10 crossed in it; the cars crawling
    // behind kept their slots in the next green, 33 s later.)
    if let Some(q) = as_queue
        && passing_in_green(&q, window_end_s) > passing_in_green(&slots, window_end_s)
    {
        return (q, params.headway_s, true);
    }
    (slots, headway_s, false)
}

/// The speed at which a cluster whose leader is `lc`, in `slot`, crosses: its
/// leader's approach speed for its planned arrival.
fn string_speed(now_s: f64, lc: &CarObs, slot: &Slot, params: &PlanParams) -> f64 {
    let limits = Limits {
        v_max_mps: params.v_lim_mps,
        a_max_mps2: lc.a_max_mps2,
        d_max_mps2: lc.d_max_mps2,
        jerk_max_mps3: lc.jerk_max_mps3,
    };
    // (A standing leader departs too: a profile must leave the line moving. With
    // its speed of 0 as the departure the plan failed, and the string was taken
    // to cross at the speed limit, which no car behind a standing queue can.)
    // A leader that changes lanes first does so at constant speed, and plans its
    // approach once in its lane: planned from now, its approach speed came out
    // 0.9 m/s above the one it drove (a generated fleet, 3 s lane change), and
    // every headway of its string 0.15 s short.
    let (t0_s, d0_m) = if slot.lane != lc.lane {
        (
            now_s + params.lane_change_s,
            lc.d0_m - lc.v_mps * params.lane_change_s,
        )
    } else {
        (now_s, lc.d0_m)
    };
    ApproachProfile::plan(
        t0_s,
        d0_m,
        lc.v_mps,
        slot.t_arr_s,
        lc.v_mps.max(shared::profile::MIN_APPROACH_SPEED_MPS),
        &limits,
    )
    .map_or(params.v_lim_mps, |p| p.approach_speed_mps())
}

/// How many of `slots` pass before `window_end_s`: in every lane, the cars in
/// sequence up to the first planned after it (those behind that one wait too,
/// whatever their slots say: [`time_discharge`] leaves them untimed).
fn passing_in_green(slots: &[Slot], window_end_s: f64) -> usize {
    let lanes = slots.iter().map(|s| s.lane + 1).max().unwrap_or(0);
    (0..lanes)
        .map(|lane| {
            let mut seqs: Vec<(usize, f64)> = slots
                .iter()
                .filter(|s| s.lane == lane)
                .map(|s| (s.seq, s.t_arr_s))
                .collect();
            seqs.sort_by_key(|e| e.0);
            seqs.iter()
                .take_while(|e| e.1 <= window_end_s + GreenWindow::EPS_S)
                .count()
        })
        .sum()
}

/// Times a cluster that leaves the line as a queue discharge: every lane's first car
/// keeps its slot and crosses at about `v_first_mps` (the cluster leader's approach
/// speed), and every car after it crosses once the car ahead has departed a safe
/// spacing past the line ([`discharge_step`]), or at its own release if that is
/// later. Cars planned after `window_end_s` are the lane's tail, left to the cut:
/// timing stops at the first of them, and the cars behind it keep their earlier
/// slots. (Timing them all was tried: under 3 s bursts, seed 0, two paper-fleet
/// trips then never ended, not yet traced; the stalled cluster's retiming in
/// `coop.rs` keeps its tail without a cut. The cut moves a car behind a cut one
/// only in the lane that one is in now, so one kept behind a cut lane changer can
/// hold a stale slot: left for the planner-fidelity issue.)
pub fn time_discharge(
    slots: &mut [Slot],
    cars: &[SeqCar],
    v_first_mps: f64,
    window_end_s: f64,
    params: &PlanParams,
) {
    let lanes = slots.iter().map(|s| s.lane + 1).max().unwrap_or(0);
    for lane in 0..lanes {
        let mut order: Vec<usize> = (0..slots.len())
            .filter(|&i| slots[i].lane == lane)
            .collect();
        order.sort_by_key(|&i| slots[i].seq);
        let mut ahead: Option<(f64, f64)> = None;
        for &i in &order {
            let release = cars[i].release_s;
            let (t, v) = match ahead {
                None => (slots[i].t_arr_s, v_first_mps),
                Some((t_prev, v_prev)) => {
                    let (h, v) = discharge_step(
                        v_prev,
                        params.v_lim_mps,
                        params.car_length_m,
                        params.d_safe_m,
                        params.headway_s,
                    );
                    ((t_prev + h).max(release), v)
                }
            };
            slots[i].t_arr_s = t;
            ahead = Some((t, v));
            if t > window_end_s + GreenWindow::EPS_S {
                break;
            }
        }
    }
}

/// Most rounds of [`resequence_at_string_speed`].
pub const STRING_SPEED_ROUNDS: usize = 8;

/// Closes every lane's string up so that it crosses at exactly one headway per car
/// (Sec. III.C: a string of CACC followers behind its string leader). Sequencing
/// gives each car `max(release, t_prev + h)`; where a car's own release binds, the
/// string ahead of it would cross with a hole that no follower can keep while it
/// tracks its predecessor. So the string ahead is delayed until the hole closes:
/// with `T_1 = max_j (t_j - (j - 1) h)` over the lane's cars in sequence order, car
/// `j` arrives at `T_1 + (j - 1) h`. That is the least delay that closes every hole
/// (no car arrives earlier than before, the last one not later), so the sum of
/// arrivals (Eq. 10) grows by no more than it must. Cars planned after
/// `window_end_s` are the lane's tail, which the cut (Eq. 17-18) moves to the next
/// green: they do not delay the string they will leave.
pub fn close_strings(slots: &mut [Slot], headway_s: f64, window_end_s: f64) {
    let lanes = slots.iter().map(|s| s.lane + 1).max().unwrap_or(0);
    for lane in 0..lanes {
        let in_green = |s: &Slot| s.lane == lane && s.t_arr_s <= window_end_s + GreenWindow::EPS_S;
        let first = slots
            .iter()
            .filter(|s| in_green(s))
            .map(|s| s.t_arr_s - (s.seq - 1) as f64 * headway_s)
            .fold(f64::NEG_INFINITY, f64::max);
        if first == f64::NEG_INFINITY {
            continue;
        }
        for s in slots.iter_mut().filter(|s| in_green(s)) {
            s.t_arr_s = first + (s.seq - 1) as f64 * headway_s;
        }
    }
}

/// The first car of a lane with the smallest earliest arrival (Sec. III.C).
fn leader_of(slots: &[Slot], candidates: &[(CarObs, f64)]) -> u32 {
    slots
        .iter()
        .zip(candidates)
        .filter(|(s, _)| s.seq == 1)
        .min_by(|a, b| a.1.1.total_cmp(&b.1.1).then(a.0.id.cmp(&b.0.id)))
        .map_or(0, |(s, _)| s.id)
}
