//! The world the plant owns: every car's true longitudinal state and lane, advanced by
//! one plant step under the commanded accelerations (actuator delay, accel and jerk
//! bounds, Eq. 19-21), with the referee's checks: stop-line crossings and red-light
//! violations, collisions (bumper overlap in a lane, a lane-changing car occupying
//! both lanes), trip ends. It also produces each car's on-board sensing (radar).
//!
//! Pure: no I/O, no clock. Buffers are sized at construction, so `step` allocates
//! only when it has events to report.

use serde::{Deserialize, Serialize};
use shared::dynamics;
use shared::fleet::{Fleet, VehicleParams};
use shared::msg::{BLIND_SPOT_M, Command, LANE_CHANGE_AID_RANGE_M, LANE_CHANGE_AID_TTC_S, Sensed};
use shared::signal::{PhaseState, SignalPlan};

/// One car's true state.
#[derive(Debug, Clone)]
pub struct CarTruth {
    pub id: u32,
    pub params: VehicleParams,
    /// Lane the car is in, or moving into during a lane change.
    pub lane: usize,
    /// The lane it is leaving while `lane_change_left_s > 0`.
    pub from_lane: usize,
    pub lane_change_left_s: f64,
    pub x_front_m: f64,
    pub speed_mps: f64,
    /// Acceleration applied over the last step.
    pub accel_mps2: f64,
    /// Commanded accelerations waiting out the actuator delay (ring buffer).
    delay_line: Vec<f64>,
    delay_head: usize,
    /// Index of the next intersection whose stop line the car has to cross
    /// (`intersections.len()` once past the last).
    pub next: usize,
    pub presence: Presence,
    /// Ticks in a row the car has been past a line, in its box, below
    /// `STALL_SPEED_MPS`.
    slow_past_line_ticks: u64,
}

/// Whether a car is on the road.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Presence {
    /// Not yet: it enters at `enter_s`, or later once its entry spot is clear
    /// (`delayed` once it was due and was not), and only once the launcher said its
    /// process is `ready` for it.
    Waiting {
        enter_s: f64,
        delayed: bool,
        ready: bool,
    },
    OnRoad,
    /// Its trip is over; it has left.
    Finished,
}

/// An entering car needs this much time gap (s) to the car ahead in its lane, beyond
/// d_safe and the stopping distance it needs more than that car (`entry_gap_m`), at
/// its entry speed (the cooperative headway): a car does not enter into a queue that
/// reaches the road's start, it waits (as SUMO's insertion does).
pub const ENTRY_GAP_S: f64 = 1.0;

/// The first tick at or after entry time `enter_s`: a car enters on a tick.
pub fn entry_tick(enter_s: f64, step_s: f64) -> u64 {
    (enter_s / step_s - 1e-9).ceil().max(0.0) as u64
}

/// The gap (m) car `c` needs to enter behind car `ahead`: d_safe, `ENTRY_GAP_S` at its
/// speed, and what it needs more than `ahead` to stop if both braked fully now. (With
/// the time gap alone a car entering at 12 m/s behind one at 4.7 m/s braking for a
/// queue could not stop behind it.)
fn entry_gap_m(c: &CarTruth, ahead: &CarTruth) -> f64 {
    let stop_m = |v: f64| shared::arrival::stopping_distance_m(v, c.params.d_max_mps2);
    c.params.d_safe_m
        + c.speed_mps * ENTRY_GAP_S
        + (stop_m(c.speed_mps) - stop_m(ahead.speed_mps)).max(0.0)
}

impl CarTruth {
    fn rear_m(&self) -> f64 {
        self.x_front_m - self.params.length_m()
    }

    pub fn on_road(&self) -> bool {
        self.presence == Presence::OnRoad
    }

    pub fn finished(&self) -> bool {
        self.presence == Presence::Finished
    }

    fn occupies(&self, lane: usize) -> bool {
        self.on_road()
            && (self.lane == lane || (self.lane_change_left_s > 0.0 && self.from_lane == lane))
    }

    pub fn changing_lane(&self) -> bool {
        self.lane_change_left_s > 0.0
    }
}

/// What the referee saw during a step.
// Recorded on `/plant/events` and read back by the offline tools as this same type: one
// schema both ways. (A `//` comment: a doc comment would go into the recorded schema.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EventKind {
    /// A car of a later entry came onto the road, `delay_s` after the tick of its
    /// entry time (more than 0 when its entry spot was not clear before).
    Entered {
        delay_s: f64,
    },
    /// Front bumper crossed the stop line of `intersection` (its J2735 id) at `t_s`
    /// (interpolated inside the step).
    Crossing {
        t_s: f64,
        state: PhaseState,
        /// Index of the green window whose [start, end + yellow] holds `t_s`.
        green_index: Option<u32>,
        // Recordings made before arterials have none: their one intersection's.
        #[serde(default = "shared::msg::one_intersection_id")]
        intersection: u32,
    },
    RedLightViolation {
        t_s: f64,
        #[serde(default = "shared::msg::one_intersection_id")]
        intersection: u32,
    },
    /// Bumpers overlap in `lane`: reported once when the contact starts.
    Collision {
        other: u32,
        lane: usize,
    },
    LaneChangeStarted {
        from_lane: usize,
        to_lane: usize,
    },
    LaneChangeDone {
        lane: usize,
    },
    /// The car drove `exit_distance_m` past the last stop line.
    TripFinished,
    // The car has stood or crawled (below `STALL_SPEED_MPS`) past a stop line, in the
    // intersection's box (`box_m`), for `STALL_S`: it blocks the intersection. Once
    // per such standstill.
    StalledPastLine {
        past_line_m: f64,
        speed_mps: f64,
    },
    // The run reached its time limit (no `--duration` given) with the car's trip
    // unfinished: where it was (to the next stop line, or past the last one when
    // negative), and how fast.
    TripUnfinished {
        to_stop_line_m: f64,
        speed_mps: f64,
    },
    /// The car's controller changed mode or the reason for it (from its command);
    /// `from` is null for the first command.
    /// A child process (`vehicle <id>` or `rsu`) died during the run; `car` is its
    /// id, `RSU_ID` for the RSU.
    NodeFailed {
        process: String,
        status: String,
        /// What the plant does: "abort" or "continue".
        action: String,
    },
    ModeChange {
        from: Option<shared::msg::Mode>,
        from_reason: Option<shared::msg::ModeReason>,
        to: shared::msg::Mode,
        reason: shared::msg::ModeReason,
    },
}

impl EventKind {
    /// The `kind` tag it is recorded with.
    pub fn name(&self) -> &'static str {
        match self {
            EventKind::Entered { .. } => "entered",
            EventKind::Crossing { .. } => "crossing",
            EventKind::RedLightViolation { .. } => "red_light_violation",
            EventKind::Collision { .. } => "collision",
            EventKind::LaneChangeStarted { .. } => "lane_change_started",
            EventKind::LaneChangeDone { .. } => "lane_change_done",
            EventKind::TripFinished => "trip_finished",
            EventKind::StalledPastLine { .. } => "stalled_past_line",
            EventKind::TripUnfinished { .. } => "trip_unfinished",
            EventKind::ModeChange { .. } => "mode_change",
            EventKind::NodeFailed { .. } => "node_failed",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct PlantEvent {
    pub k: u64,
    pub car: u32,
    #[serde(flatten)]
    pub kind: EventKind,
}

/// One signalized stop line as the referee sees it.
struct Line {
    id: u32,
    stop_line_m: f64,
    signal: SignalPlan,
    /// How far past the line a standing car blocks the intersection, m: to the
    /// trip's end past the last line (as at a lone intersection), else
    /// `INTERSECTION_BOX_M`, beyond which a standing car queues for the next signal.
    box_m: f64,
}

/// Depth of an intersection's box past its stop line on an arterial, m: a car standing
/// further on queues for the next signal.
pub const INTERSECTION_BOX_M: f64 = 20.0;

pub struct World {
    pub cars: Vec<CarTruth>,
    lines: Vec<Line>,
    exit_m: f64,
    lane_change_s: f64,
    lanes: usize,
    pub step_s: f64,
    /// Pairs (i, j), i < j, in contact at the last step: a collision is counted once.
    in_contact: Vec<bool>,
    was_in_contact: Vec<bool>,
    /// Per lane, indices of the cars occupying it, sorted by position (scratch).
    order: Vec<Vec<usize>>,
}

impl World {
    pub fn new(fleet: &Fleet, step_s: f64) -> Self {
        let n_lines = fleet.intersections.len();
        let cars: Vec<CarTruth> = fleet
            .cars
            .iter()
            .map(|c| {
                let delay_ticks = (c.params.actuator_delay_s / step_s).round() as usize;
                let x_front_m = fleet.stop_line_m() - c.distance_m;
                CarTruth {
                    id: c.id,
                    params: c.params.clone(),
                    lane: c.lane,
                    from_lane: c.lane,
                    lane_change_left_s: 0.0,
                    x_front_m,
                    speed_mps: c.speed_mps,
                    accel_mps2: 0.0,
                    delay_line: vec![0.0; delay_ticks.max(1)],
                    delay_head: 0,
                    next: fleet.intersection_ahead(x_front_m).unwrap_or(n_lines),
                    slow_past_line_ticks: 0,
                    presence: if c.enter_s > 0.0 {
                        Presence::Waiting {
                            enter_s: c.enter_s,
                            delayed: false,
                            ready: false,
                        }
                    } else {
                        Presence::OnRoad
                    },
                }
            })
            .collect();
        let n = cars.len();
        let lanes = fleet.road.lanes.len();
        let last = fleet.intersections.len() - 1;
        let lines = fleet
            .intersections
            .iter()
            .enumerate()
            .map(|(i, at)| Line {
                id: at.id,
                stop_line_m: at.stop_line_m,
                signal: at.signal.clone(),
                box_m: if i == last {
                    fleet.road.exit_distance_m
                } else {
                    INTERSECTION_BOX_M
                },
            })
            .collect();
        Self {
            cars,
            lines,
            exit_m: fleet.road.exit_distance_m,
            lane_change_s: fleet.road.lane_change_s,
            lanes,
            step_s,
            in_contact: vec![false; n * n],
            was_in_contact: vec![false; n * n],
            order: (0..lanes).map(|_| Vec::with_capacity(n)).collect(),
        }
    }

    pub fn all_finished(&self) -> bool {
        self.cars.iter().all(CarTruth::finished)
    }

    /// A `trip_unfinished` event for every car still on its trip at tick `k`.
    pub fn unfinished_trips(&self, k: u64) -> Vec<PlantEvent> {
        self.cars
            .iter()
            .filter(|c| !c.finished())
            .map(|c| PlantEvent {
                k,
                car: c.id,
                kind: EventKind::TripUnfinished {
                    to_stop_line_m: self.line_ahead_or_last(c).stop_line_m - c.x_front_m,
                    speed_mps: c.speed_mps,
                },
            })
            .collect()
    }

    /// The stop line the car has to cross next, or the last one once past it.
    fn line_ahead_or_last(&self, c: &CarTruth) -> &Line {
        &self.lines[c.next.min(self.lines.len() - 1)]
    }

    fn sort_lanes(&mut self) {
        for (lane, list) in self.order.iter_mut().enumerate() {
            list.clear();
            list.extend((0..self.cars.len()).filter(|&i| self.cars[i].occupies(lane)));
            let cars = &self.cars;
            // Unstable (no scratch buffer) with the index as tie-break: the same order
            // every run.
            list.sort_unstable_by(|&a, &b| {
                cars[a]
                    .x_front_m
                    .total_cmp(&cars[b].x_front_m)
                    .then(a.cmp(&b))
            });
        }
    }

    /// The on-board sensing of car `i` at tick `k`: own state, and the radar's car
    /// ahead. A car changing lanes is in both lanes, and has a car ahead in each:
    /// the radar reports the one that leaves it less room to brake (the nearer one's
    /// rear can be further away once both stand). Reporting the nearer one, a car
    /// that merged behind a car braking hard in its new lane was blind to it, and
    /// ran into it.
    pub fn sensed(&self, i: usize, k: u64) -> Sensed {
        let c = &self.cars[i];
        // The nearest car ahead in the car's lane, and in the lane it is leaving.
        let mut nearest: [Option<(f64, usize)>; 2] = [None, None];
        for (j, o) in self.cars.iter().enumerate() {
            if j == i || !o.on_road() || !c.on_road() || o.x_front_m <= c.x_front_m {
                continue;
            }
            let slot = if o.occupies(c.lane) {
                0
            } else if c.changing_lane() && o.occupies(c.from_lane) {
                1
            } else {
                continue;
            };
            let gap = o.rear_m() - c.x_front_m;
            if nearest[slot].is_none_or(|(g, _)| gap < g) {
                nearest[slot] = Some((gap, j));
            }
        }
        let room_m = |&(gap, j): &(f64, usize)| {
            let o = &self.cars[j];
            gap + shared::arrival::braking_distance_m(
                o.speed_mps,
                o.accel_mps2,
                o.params.d_max_mps2,
                o.params.jerk_max_mps3,
            )
        };
        let lead = match nearest {
            [Some(a), Some(b)] => Some(if room_m(&b) < room_m(&a) { b } else { a }),
            [a, b] => a.or(b),
        }
        .map(|(gap, j)| {
            let o = &self.cars[j];
            (gap, o.speed_mps - c.speed_mps, o.accel_mps2)
        });
        let mut blind_spot = 0u8;
        for o in self
            .cars
            .iter()
            .filter(|o| o.on_road() && c.on_road() && o.id != c.id)
        {
            let beside =
                o.x_front_m > c.rear_m() - BLIND_SPOT_M && o.rear_m() < c.x_front_m + BLIND_SPOT_M;
            // The lane-change aid: a car closing in from behind. Without it, a car
            // that changed lanes at 3 m/s, its blind spot clear, did so 10 m before a
            // legacy car at 11 m/s that no BSM told of, which ran into it.
            let behind_m = c.rear_m() - o.x_front_m;
            let closing_mps = o.speed_mps - c.speed_mps;
            let closing_in = behind_m > 0.0
                && behind_m <= LANE_CHANGE_AID_RANGE_M
                && closing_mps > 0.0
                && behind_m <= closing_mps * LANE_CHANGE_AID_TTC_S;
            if !beside && !closing_in {
                continue;
            }
            if c.lane > 0 && o.occupies(c.lane - 1) {
                blind_spot |= 1;
            }
            if o.occupies(c.lane + 1) {
                blind_spot |= 2;
            }
        }
        Sensed {
            k,
            t_s: k as f64 * self.step_s,
            id: c.id,
            lane: c.lane as u8,
            changing_lane: c.changing_lane() as u8,
            finished: c.finished() as u8,
            has_lead: lead.is_some() as u8,
            blind_spot,
            signal_seen: self.signal_seen(c, k),
            _pad: [0; 6],
            x_front_m: c.x_front_m,
            speed_mps: c.speed_mps,
            accel_mps2: c.accel_mps2,
            gap_m: lead.map_or(f64::NAN, |l| l.0),
            rel_speed_mps: lead.map_or(f64::NAN, |l| l.1),
            lead_accel_mps2: lead.map_or(f64::NAN, |l| l.2),
        }
    }

    /// What car `c`'s camera reads off the signal head of the next stop line at tick
    /// `k`: its state while that line is ahead within `SIGNAL_CAMERA_RANGE_M`, else 0.
    fn signal_seen(&self, c: &CarTruth, k: u64) -> u8 {
        let Some(line) = self.lines.get(c.next) else {
            return 0;
        };
        let d_m = line.stop_line_m - c.x_front_m;
        if !c.on_road() || d_m <= 0.0 || d_m > shared::msg::SIGNAL_CAMERA_RANGE_M {
            return 0;
        }
        line.signal.state_at(k as f64 * self.step_s).code()
    }

    /// Advance from tick `k` to `k + 1` under `cmds` (indexed like `cars`), appending
    /// what the referee saw to `events`.
    pub fn step(&mut self, k: u64, cmds: &[Command], events: &mut Vec<PlantEvent>) {
        let dt = self.step_s;
        let t0 = k as f64 * dt;
        for (i, cmd) in cmds.iter().enumerate().take(self.cars.len()) {
            let lane_change_s = self.lane_change_s;
            let lanes = self.lanes;
            let c = &mut self.cars[i];
            if !c.on_road() {
                continue;
            }
            // Actuator delay: the command of tick k acts from tick k + delay.
            let n = c.delay_line.len();
            let demanded = c.delay_line[c.delay_head];
            c.delay_line[c.delay_head] = if cmd.accel_mps2.is_finite() {
                cmd.accel_mps2
            } else {
                0.0
            };
            c.delay_head = (c.delay_head + 1) % n;

            let target = cmd.target_lane as usize;
            if !c.changing_lane() && target != c.lane && target < lanes {
                events.push(PlantEvent {
                    k,
                    car: c.id,
                    kind: EventKind::LaneChangeStarted {
                        from_lane: c.lane,
                        to_lane: target,
                    },
                });
                c.from_lane = c.lane;
                c.lane = target;
                c.lane_change_left_s = lane_change_s;
            }

            // Constant longitudinal speed while changing lanes (paper, Sec. III.C):
            // no acceleration during the manoeuvre. Braking stays available, for a
            // car must be able to stop whatever it is doing; the controllers command
            // zero unless they must avoid a collision.
            let wanted = if c.changing_lane() {
                demanded.min(0.0)
            } else {
                demanded
            };
            let p = &c.params;
            let max_da = p.jerk_max_mps3 * dt;
            let a = wanted
                .clamp(c.accel_mps2 - max_da, c.accel_mps2 + max_da)
                .clamp(-p.d_max_mps2, p.a_max_mps2);
            // Eq. 20/21 give the actuation, Eq. 19 the acceleration it produces.
            let act = dynamics::actuation_for(p, a, c.speed_mps);
            let mut a = dynamics::accel_of(p, act, c.speed_mps);
            // Brakes hold a stopped car; they do not reverse it.
            if c.speed_mps + a * dt < 0.0 {
                a = -c.speed_mps / dt;
            }
            let x_old = c.x_front_m;
            c.x_front_m += c.speed_mps * dt + 0.5 * a * dt * dt;
            let v_old = c.speed_mps;
            c.speed_mps = (c.speed_mps + a * dt).max(0.0);
            c.accel_mps2 = a;

            if c.changing_lane() {
                c.lane_change_left_s -= dt;
                if c.lane_change_left_s <= 1e-9 {
                    c.lane_change_left_s = 0.0;
                    c.from_lane = c.lane;
                    events.push(PlantEvent {
                        k,
                        car: c.id,
                        kind: EventKind::LaneChangeDone { lane: c.lane },
                    });
                }
            }

            // Every line passed in this step (one, unless lines lie closer than a step).
            while let Some(line) = self.lines.get(c.next)
                && c.x_front_m >= line.stop_line_m
            {
                c.next += 1;
                judge_crossing(c.id, line, t0, (x_old, v_old, a), dt, k, events);
            }
            let last_crossed = c.next.checked_sub(1).map(|i| &self.lines[i]);
            judge_past_line(
                c,
                last_crossed,
                self.lines.len(),
                self.exit_m,
                dt,
                k,
                events,
            );
        }
        self.admit_entries(k, events);
        self.check_collisions(k, events);
    }

    /// Whether car `i`'s entry spot in its lane is clear now (`ENTRY_GAP_S`).
    pub fn entry_clear(&self, i: usize) -> bool {
        let c = &self.cars[i];
        let len = c.params.length_m();
        self.cars.iter().all(|o| {
            !o.occupies(c.lane)
                || o.rear_m() >= c.x_front_m + entry_gap_m(c, o)
                || o.x_front_m <= c.x_front_m - len - o.params.d_safe_m
        })
    }

    /// The launcher has car `i`'s process ready: the car may enter from now on.
    pub fn set_ready(&mut self, i: usize) {
        if let Presence::Waiting { ready, .. } = &mut self.cars[i].presence {
            *ready = true;
        }
    }

    /// Cars whose entry time has come by tick `k + 1` enter, each where its entry
    /// spot in its lane is clear (`ENTRY_GAP_S`) and its process ready; the others
    /// wait, and enter later.
    fn admit_entries(&mut self, k: u64, events: &mut Vec<PlantEvent>) {
        let dt = self.step_s;
        let now_s = (k + 1) as f64 * dt;
        for i in 0..self.cars.len() {
            let Presence::Waiting {
                enter_s,
                delayed,
                ready,
            } = self.cars[i].presence
            else {
                continue;
            };
            let due_s = entry_tick(enter_s, dt) as f64 * dt;
            if due_s > now_s + 1e-9 {
                continue;
            }
            let clear = self.entry_clear(i);
            let c = &mut self.cars[i];
            if clear && ready {
                c.presence = Presence::OnRoad;
                events.push(PlantEvent {
                    k,
                    car: c.id,
                    kind: EventKind::Entered {
                        delay_s: (now_s - due_s).max(0.0),
                    },
                });
            } else if !delayed {
                c.presence = Presence::Waiting {
                    enter_s,
                    delayed: true,
                    ready,
                };
            }
        }
    }

    fn check_collisions(&mut self, k: u64, events: &mut Vec<PlantEvent>) {
        self.sort_lanes();
        let n = self.cars.len();
        std::mem::swap(&mut self.in_contact, &mut self.was_in_contact);
        self.in_contact.fill(false);
        for lane in 0..self.lanes {
            for w in self.order[lane].windows(2) {
                let (rear, front) = (w[0], w[1]);
                if self.cars[rear].x_front_m <= self.cars[front].rear_m() {
                    continue;
                }
                let pair = rear.min(front) * n + rear.max(front);
                if !self.was_in_contact[pair] && !self.in_contact[pair] {
                    events.push(PlantEvent {
                        k,
                        car: self.cars[rear].id,
                        kind: EventKind::Collision {
                            other: self.cars[front].id,
                            lane,
                        },
                    });
                }
                self.in_contact[pair] = true;
            }
        }
    }
}

/// Time resolution of the referee at a phase change: 1 ms, a tenth of the default
/// plant step (a car at the speed limit covers 18 mm in it).
pub const CROSSING_RESOLUTION_S: f64 = 1e-3;

/// The referee at a line the car's front reached in the step from `t0` (from
/// position, speed and acceleration `(x_old, v_old, a)`): the crossing, and a
/// red-light violation if the signal showed red.
fn judge_crossing(
    car: u32,
    line: &Line,
    t0: f64,
    (x_old, v_old, a): (f64, f64, f64),
    dt: f64,
    k: u64,
    events: &mut Vec<PlantEvent>,
) {
    let t_s = t0 + crossing_offset_s(line.stop_line_m - x_old, v_old, a, dt);
    // A crossing within CROSSING_RESOLUTION_S of a phase change belongs to the later
    // phase: a plan that aims at the first instant of green and is tracked to a few
    // microseconds is not a red-light runner.
    let judged_s = t_s + CROSSING_RESOLUTION_S;
    let state = line.signal.state_at(judged_s);
    let green_index = line.signal.window_of_crossing(judged_s).map(|w| w.index);
    let intersection = line.id;
    events.push(PlantEvent {
        k,
        car,
        kind: EventKind::Crossing {
            t_s,
            state,
            green_index,
            intersection,
        },
    });
    if state == PhaseState::Red {
        events.push(PlantEvent {
            k,
            car,
            kind: EventKind::RedLightViolation { t_s, intersection },
        });
    }
}

/// The referee past a line (`last_crossed`, of `lines`): a car standing or crawling
/// in its box for `STALL_S` (once per standstill), and the end of its trip `exit_m`
/// past the last line.
fn judge_past_line(
    c: &mut CarTruth,
    last_crossed: Option<&Line>,
    lines: usize,
    exit_m: f64,
    dt: f64,
    k: u64,
    events: &mut Vec<PlantEvent>,
) {
    let Some(line) = last_crossed else {
        c.slow_past_line_ticks = 0;
        return;
    };
    let past_line_m = c.x_front_m - line.stop_line_m;
    if c.speed_mps < STALL_SPEED_MPS && past_line_m < line.box_m {
        c.slow_past_line_ticks += 1;
        if c.slow_past_line_ticks == (STALL_S / dt).round() as u64 {
            events.push(PlantEvent {
                k,
                car: c.id,
                kind: EventKind::StalledPastLine {
                    past_line_m,
                    speed_mps: c.speed_mps,
                },
            });
        }
    } else {
        c.slow_past_line_ticks = 0;
    }
    if c.next == lines && past_line_m >= exit_m {
        c.presence = Presence::Finished;
        events.push(PlantEvent {
            k,
            car: c.id,
            kind: EventKind::TripFinished,
        });
    }
}

/// A car past the line slower than this (m/s) for `STALL_S` (s) stalls there.
pub const STALL_SPEED_MPS: f64 = 0.5;
pub const STALL_S: f64 = 10.0;

/// Time after the start of a step at which a car `dist_m` short of the line, at speed
/// `v`, with constant acceleration `a`, reaches it.
fn crossing_offset_s(dist_m: f64, v: f64, a: f64, dt: f64) -> f64 {
    if a.abs() < 1e-9 {
        return if v > 0.0 { (dist_m / v).min(dt) } else { dt };
    }
    let disc = v * v + 2.0 * a * dist_m;
    if disc < 0.0 {
        return dt;
    }
    ((-v + disc.sqrt()) / a).clamp(0.0, dt)
}

#[cfg(test)]
mod tests;
