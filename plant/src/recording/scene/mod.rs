//! The scene topics: what a run looks like, in Foxglove's well-known schemas, built
//! from the records the writer is fed (so off the lockstep's hot path, in the writer
//! thread) and the scenario. A pure function of both: no clock, no I/O.
//!
//! - `/scene/road` (`foxglove.SceneUpdate`): the road surface, its edges and lane
//!   lines, each RSU's radio range; at t = 0 and every [`ROAD_PERIOD_S`].
//! - `/scene/signals`: each intersection's stop line and signal head in the colour of
//!   its state, whenever a state changes (and with the road).
//! - `/scene/cars`: every car on the road as a box of its size at its true pose,
//!   coloured by its controller's mode, labelled with its id and cluster; every
//!   [`SCENE_PERIOD_S`].
//! - `/tf` (`foxglove.FrameTransforms`): a frame `car/<id>` per car, so that a 3D
//!   panel can follow one; with the cars.
//! - `/channel/delivery` (our `v2x.Delivery`): the channel's delivery ratio since
//!   the last one; with the cars.
//!
//! Frame `road`: x along the road axis (the recording's `x_front_m`, stop lines at
//! their `stop_line_m`), y to the left, z up; lane `i`'s centre at `y = -i *
//! lane_width_m`. The signal head shows the signal's true state (its fixed-time plan,
//! which is what the RSU broadcasts in every SPaT that is not a fault's).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use shared::fleet::{Fleet, VehicleKind};
use shared::msg::{Decision, Mode, PlanEntry, Sensed};
use shared::signal::{PhaseState, SignalPlan};

use super::foxglove::{
    Color, CubePrimitive, DeletionType, FrameTransform, FrameTransforms, KeyValuePair,
    LinePrimitive, LineType, Point3, Pose, Quaternion, SceneEntity, SceneEntityDeletion,
    SceneUpdate, TextPrimitive, Time, Vector3,
};
use super::writer::Record;

/// Cars, transforms and the delivery ratio: 10 Hz, the BSM rate.
pub const SCENE_PERIOD_S: f64 = 0.1;
/// The road and the signals again, so that a viewer opened mid-file has them soon.
pub const ROAD_PERIOD_S: f64 = 10.0;

/// Frame of every scene entity.
pub const ROAD_FRAME: &str = "road";

/// Width and height of every car's box, m (ours: a passenger car; the fleet gives
/// only its length).
const CAR_WIDTH_M: f64 = 1.8;
const CAR_HEIGHT_M: f64 = 1.5;

/// One scene topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum SceneTopic {
    Road,
    Signals,
    Cars,
    Transforms,
    Delivery,
}

impl SceneTopic {
    pub const ALL: [SceneTopic; 5] = [
        SceneTopic::Road,
        SceneTopic::Signals,
        SceneTopic::Cars,
        SceneTopic::Transforms,
        SceneTopic::Delivery,
    ];

    pub fn topic(self) -> &'static str {
        match self {
            SceneTopic::Road => "/scene/road",
            SceneTopic::Signals => "/scene/signals",
            SceneTopic::Cars => "/scene/cars",
            SceneTopic::Transforms => "/tf",
            SceneTopic::Delivery => "/channel/delivery",
        }
    }
}

/// `/channel/delivery`: the channel's decisions since the previous message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Delivery {
    pub k: u64,
    pub t_s: f64,
    /// Messages delivered to a receiver in the window (every class).
    pub delivered: u64,
    /// Messages the channel dropped in the window (every reason).
    pub dropped: u64,
    /// `delivered / (delivered + dropped)`; null when nothing was sent.
    pub ratio: Option<f64>,
}

/// What the scene needs of the scenario (the released fleet: every car of the run).
#[derive(Debug, Clone)]
pub struct SceneSetup {
    lanes: usize,
    lane_width_m: f64,
    lane_change_s: f64,
    road_start_m: f64,
    road_end_m: f64,
    sites: Vec<Site>,
    /// By the car's index in the run (`Record::Sensed(i, ..)`).
    cars: Vec<Body>,
}

#[derive(Debug, Clone)]
struct Site {
    id: u32,
    stop_line_m: f64,
    rsu_x_m: f64,
    rsu_range_m: Option<f64>,
    signal: SignalPlan,
}

#[derive(Debug, Clone, Copy)]
struct Body {
    id: u32,
    length_m: f64,
    kind: VehicleKind,
}

impl SceneSetup {
    pub fn of(fleet: &Fleet) -> Self {
        let first = fleet.stop_line_m();
        let last = fleet.intersections.last().map_or(first, |i| i.stop_line_m);
        let farthest = fleet
            .cars
            .iter()
            .map(|c| c.distance_m + c.params.length_m())
            .chain(fleet.road.entry_distance_m)
            .fold(0.0, f64::max);
        Self {
            lanes: fleet.road.lanes.len(),
            lane_width_m: fleet.road.lane_width_m,
            lane_change_s: fleet.road.lane_change_s,
            road_start_m: first - farthest - 20.0,
            road_end_m: last + fleet.road.exit_distance_m + 20.0,
            sites: fleet
                .intersections
                .iter()
                .map(|i| Site {
                    id: i.id,
                    stop_line_m: i.stop_line_m,
                    rsu_x_m: i.rsu_x_m,
                    rsu_range_m: i.rsu_range_m,
                    signal: i.signal.clone(),
                })
                .collect(),
            cars: fleet
                .cars
                .iter()
                .map(|c| Body {
                    id: c.id,
                    length_m: c.params.length_m(),
                    kind: c.kind,
                })
                .collect(),
        }
    }

    fn lane_y_m(&self, lane: f64) -> f64 {
        -lane * self.lane_width_m
    }

    /// The road's left and right edges.
    fn edges_y_m(&self) -> (f64, f64) {
        let half = self.lane_width_m / 2.0;
        (half, self.lane_y_m((self.lanes - 1) as f64) - half)
    }
}

/// What the scene knows of one car from the records so far.
#[derive(Debug, Clone, Default)]
struct CarState {
    /// Its last sensed state and the tick of it.
    sensed: Option<Sensed>,
    mode: u8,
    reason: u8,
    /// The lane it left and the tick it began to, while a change is under way.
    change: Option<(u8, u64)>,
}

/// The newest plan of one intersection: its revision and each entry by car index.
#[derive(Debug, Clone, Default)]
struct SitePlan {
    plan_id: u32,
    /// (car id, cluster) of the newest revision.
    entries: Vec<(u32, u32)>,
}

/// A scene message ready to write: its topic, log time and JSON.
#[derive(Debug, Clone)]
pub struct SceneMessage {
    pub topic: SceneTopic,
    pub time_ns: u64,
    pub json: Vec<u8>,
}

/// Builds the scene topics from the records, tick by tick.
pub struct Scene {
    setup: SceneSetup,
    step_s: f64,
    every_ticks: u64,
    road_every_ticks: u64,
    cars: Vec<CarState>,
    plans: Vec<SitePlan>,
    signals: Vec<Option<PhaseState>>,
    delivered: u64,
    dropped: u64,
    /// The last tick seen, whose scene is still to come.
    open_k: Option<u64>,
    out: Vec<SceneMessage>,
}

impl Scene {
    pub fn new(setup: SceneSetup, step_s: f64) -> Self {
        let ticks = |s: f64| ((s / step_s).round() as u64).max(1);
        Self {
            cars: vec![CarState::default(); setup.cars.len()],
            plans: vec![SitePlan::default(); setup.sites.len()],
            signals: vec![None; setup.sites.len()],
            every_ticks: ticks(SCENE_PERIOD_S),
            road_every_ticks: ticks(ROAD_PERIOD_S),
            setup,
            step_s,
            delivered: 0,
            dropped: 0,
            open_k: None,
            out: Vec::new(),
        }
    }

    /// Take in one record of tick `k`, in the order the writer gets them. A tick's
    /// records come after its `Record::Tick`, so that one closes the tick before.
    pub fn observe(&mut self, k: u64, record: &Record) {
        match record {
            Record::Tick(t) => self.open_tick(t.k),
            Record::Sensed(i, s) => self.sensed(*i, s),
            Record::Command(i, c) => {
                if let Some(car) = self.cars.get_mut(*i) {
                    car.mode = c.mode;
                    car.reason = c.reason;
                }
            }
            Record::Plan(e) => self.plan_entry(e),
            _ => {}
        }
        let _ = k;
    }

    /// Count one receiver's channel decisions for `/channel/delivery`.
    pub fn decisions(&mut self, d: &[Decision]) {
        let delivered = d.iter().filter(|d| d.delivered == 1).count() as u64;
        self.delivered += delivered;
        self.dropped += d.len() as u64 - delivered;
    }

    /// The scene of the last tick seen (at the end of the run).
    pub fn finish(&mut self) {
        if let Some(k) = self.open_k.take() {
            self.close_tick(k);
        }
    }

    /// The messages made since the last call, in log-time order.
    pub fn drain(&mut self) -> std::vec::Drain<'_, SceneMessage> {
        self.out.drain(..)
    }

    fn open_tick(&mut self, k: u64) {
        if let Some(prev) = self.open_k.replace(k) {
            self.close_tick(prev);
        }
        let t_s = k as f64 * self.step_s;
        let states: Vec<PhaseState> = self
            .setup
            .sites
            .iter()
            .map(|s| s.signal.state_at(t_s))
            .collect();
        let changed = states
            .iter()
            .zip(&self.signals)
            .any(|(now, before)| Some(*now) != *before);
        let road_due =
            k.is_multiple_of(self.road_every_ticks) || self.signals.iter().all(Option::is_none);
        if road_due {
            let road = self.road(k);
            self.push(SceneTopic::Road, k, &road);
        }
        if changed || road_due {
            self.signals = states.iter().map(|s| Some(*s)).collect();
            let signals = self.signal_heads(k, &states);
            self.push(SceneTopic::Signals, k, &signals);
        }
    }

    fn close_tick(&mut self, k: u64) {
        if !k.is_multiple_of(self.every_ticks) {
            return;
        }
        let (cars, tf) = self.cars_and_frames(k);
        self.push(SceneTopic::Cars, k, &cars);
        self.push(SceneTopic::Transforms, k, &tf);
        let sent = self.delivered + self.dropped;
        let delivery = Delivery {
            k,
            t_s: k as f64 * self.step_s,
            delivered: self.delivered,
            dropped: self.dropped,
            ratio: (sent > 0).then(|| self.delivered as f64 / sent as f64),
        };
        self.push(SceneTopic::Delivery, k, &delivery);
        self.delivered = 0;
        self.dropped = 0;
    }

    fn sensed(&mut self, i: usize, s: &Sensed) {
        let Some(car) = self.cars.get_mut(i) else {
            return;
        };
        car.change = match (s.changing_lane == 1, car.change, car.sensed) {
            (false, _, _) => None,
            (true, Some(c), _) => Some(c),
            (true, None, Some(before)) => Some((before.lane, s.k)),
            // Seen first while changing: drawn in its target lane.
            (true, None, None) => Some((s.lane, s.k)),
        };
        car.sensed = Some(*s);
    }

    fn plan_entry(&mut self, e: &PlanEntry) {
        let Some(site) = self
            .setup
            .sites
            .iter()
            .position(|s| s.id == e.intersection_id)
        else {
            return;
        };
        let plan = &mut self.plans[site];
        if e.plan_id > plan.plan_id {
            plan.plan_id = e.plan_id;
            plan.entries.clear();
        }
        if e.plan_id == plan.plan_id {
            plan.entries.retain(|(id, _)| *id != e.id);
            plan.entries.push((e.id, e.cluster));
        }
    }

    fn push<T: Serialize>(&mut self, topic: SceneTopic, k: u64, msg: &T) {
        let json = serde_json::to_vec(msg).expect("scene messages serialise");
        self.out.push(SceneMessage {
            topic,
            time_ns: self.time_ns(k),
            json,
        });
    }

    fn time_ns(&self, k: u64) -> u64 {
        (k as f64 * self.step_s * 1e9).round() as u64
    }

    fn stamp(&self, k: u64) -> Time {
        Time::from_ns(self.time_ns(k))
    }

    /// Road surface, edges, dashed lane lines, RSU ranges.
    fn road(&self, k: u64) -> SceneUpdate {
        let s = &self.setup;
        let (left, right) = s.edges_y_m();
        let (x0, x1) = (s.road_start_m, s.road_end_m);
        let mut road = SceneEntity::new(self.stamp(k), ROAD_FRAME, "road".into());
        road.cubes.push(CubePrimitive {
            pose: Pose::at((x0 + x1) / 2.0, (left + right) / 2.0, -0.05),
            size: Vector3 {
                x: x1 - x0,
                y: left - right,
                z: 0.1,
            },
            color: ASPHALT,
        });
        let p = |x: f64, y: f64| Point3 { x, y, z: 0.01 };
        for y in [left, right] {
            road.lines.push(LinePrimitive::new(
                LineType::Strip,
                vec![p(x0, y), p(x1, y)],
                0.15,
                MARKING,
            ));
        }
        // Dashes of 3 m every 12 m between lanes (an urban lane line).
        let mut dashes = Vec::new();
        for lane in 1..s.lanes {
            let y = s.lane_y_m(lane as f64) + s.lane_width_m / 2.0;
            let mut x = x0;
            while x + 3.0 <= x1 {
                dashes.extend([p(x, y), p(x + 3.0, y)]);
                x += 12.0;
            }
        }
        if !dashes.is_empty() {
            road.lines
                .push(LinePrimitive::new(LineType::List, dashes, 0.12, MARKING));
        }
        let mut update = SceneUpdate {
            deletions: Vec::new(),
            entities: vec![road],
        };
        let centre_y = (left + right) / 2.0;
        for site in &s.sites {
            let Some(r) = site.rsu_range_m else { continue };
            let mut rsu = SceneEntity::new(self.stamp(k), ROAD_FRAME, format!("rsu/{}", site.id));
            let circle = (0..72)
                .map(|j| {
                    let a = f64::from(j) * std::f64::consts::TAU / 72.0;
                    p(site.rsu_x_m + r * a.cos(), centre_y + r * a.sin())
                })
                .collect();
            rsu.lines
                .push(LinePrimitive::new(LineType::Loop, circle, 0.3, RADIO_RANGE));
            rsu.metadata.push(kv("rsu_range_m", format!("{r}")));
            update.entities.push(rsu);
        }
        update
    }

    /// Each stop line and signal head in its state's colour.
    fn signal_heads(&self, k: u64, states: &[PhaseState]) -> SceneUpdate {
        let s = &self.setup;
        let (left, right) = s.edges_y_m();
        let entities = s
            .sites
            .iter()
            .zip(states)
            .map(|(site, state)| {
                let colour = phase_colour(*state);
                let x = site.stop_line_m;
                let mut e =
                    SceneEntity::new(self.stamp(k), ROAD_FRAME, format!("signal/{}", site.id));
                e.lines.push(LinePrimitive::new(
                    LineType::Strip,
                    vec![
                        Point3 {
                            x,
                            y: left,
                            z: 0.02,
                        },
                        Point3 {
                            x,
                            y: right,
                            z: 0.02,
                        },
                    ],
                    0.6,
                    colour,
                ));
                e.cubes.push(CubePrimitive {
                    pose: Pose::at(x, left + 1.5, 3.0),
                    size: Vector3 {
                        x: 0.6,
                        y: 0.6,
                        z: 1.2,
                    },
                    color: colour,
                });
                e.texts.push(label(
                    Pose::at(x, left + 1.5, 4.2),
                    format!("intersection {}", site.id),
                ));
                e.metadata.push(kv("state", state_name(*state).to_string()));
                e
            })
            .collect();
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        }
    }

    /// Every car on the road now, and its frame.
    fn cars_and_frames(&self, k: u64) -> (SceneUpdate, FrameTransforms) {
        let stamp = self.stamp(k);
        let mut update = SceneUpdate {
            deletions: vec![SceneEntityDeletion {
                timestamp: stamp,
                kind: DeletionType::All,
                id: String::new(),
            }],
            entities: Vec::new(),
        };
        let mut tf = FrameTransforms::default();
        for (body, car) in self.setup.cars.iter().zip(&self.cars) {
            let Some(s) = car.sensed.filter(|s| s.k == k && s.finished == 0) else {
                continue;
            };
            let centre = Vector3 {
                x: s.x_front_m - body.length_m / 2.0,
                y: self.lateral_m(&s, car.change, k),
                z: CAR_HEIGHT_M / 2.0,
            };
            let mode = Mode::from_u8(car.mode);
            let cluster = self.cluster_of(body.id, s.x_front_m);
            let mut e = SceneEntity::new(stamp, ROAD_FRAME, format!("car/{}", body.id));
            e.cubes.push(CubePrimitive {
                pose: Pose::at(centre.x, centre.y, centre.z),
                size: Vector3 {
                    x: body.length_m,
                    y: CAR_WIDTH_M,
                    z: CAR_HEIGHT_M,
                },
                color: car_colour(body.kind, mode),
            });
            let text = match cluster {
                Some((site, c)) => format!("{} · c{c}@{site}", body.id),
                None => body.id.to_string(),
            };
            e.texts.push(label(
                Pose::at(centre.x, centre.y, CAR_HEIGHT_M + 1.0),
                text,
            ));
            e.metadata = vec![
                kv("kind", body.kind.name().to_string()),
                kv("mode", mode.map_or("unknown", Mode::name).to_string()),
                kv(
                    "reason",
                    shared::msg::ModeReason::from_u8(car.reason)
                        .map_or("unknown", |r| r.name())
                        .to_string(),
                ),
                kv("speed_mps", format!("{:.2}", s.speed_mps)),
            ];
            update.entities.push(e);
            tf.transforms.push(FrameTransform {
                timestamp: stamp,
                parent_frame_id: ROAD_FRAME.to_string(),
                child_frame_id: format!("car/{}", body.id),
                translation: centre,
                rotation: Quaternion::IDENTITY,
            });
        }
        (update, tf)
    }

    /// The car's lateral position: its lane's centre, or on its way from the lane
    /// it left to its target, in proportion to the lane change's time.
    fn lateral_m(&self, s: &Sensed, change: Option<(u8, u64)>, k: u64) -> f64 {
        let to = self.setup.lane_y_m(f64::from(s.lane));
        let Some((from_lane, since_k)) = change else {
            return to;
        };
        let from = self.setup.lane_y_m(f64::from(from_lane));
        let done = ((k - since_k) as f64 * self.step_s / self.setup.lane_change_s).clamp(0.0, 1.0);
        from + (to - from) * done
    }

    /// (intersection id, cluster) of the car in the newest plan of the intersection
    /// ahead of it.
    fn cluster_of(&self, id: u32, x_front_m: f64) -> Option<(u32, u32)> {
        let site = self
            .setup
            .sites
            .iter()
            .position(|s| x_front_m < s.stop_line_m)?;
        self.plans[site]
            .entries
            .iter()
            .find(|(car, _)| *car == id)
            .map(|(_, cluster)| (self.setup.sites[site].id, *cluster))
    }
}

const ASPHALT: Color = Color::rgb(0.22, 0.22, 0.24);
const MARKING: Color = Color::rgb(0.95, 0.95, 0.95);
const RADIO_RANGE: Color = Color {
    r: 0.3,
    g: 0.8,
    b: 1.0,
    a: 0.5,
};

fn phase_colour(state: PhaseState) -> Color {
    match state {
        PhaseState::Red => Color::rgb(0.9, 0.1, 0.1),
        PhaseState::Yellow => Color::rgb(1.0, 0.8, 0.0),
        PhaseState::Green => Color::rgb(0.1, 0.8, 0.25),
    }
}

fn state_name(state: PhaseState) -> &'static str {
    match state {
        PhaseState::Red => "red",
        PhaseState::Yellow => "yellow",
        PhaseState::Green => "green",
    }
}

/// A car's colour: by its controller's mode for a CAV, by its kind for a human.
pub fn car_colour(kind: VehicleKind, mode: Option<Mode>) -> Color {
    match (kind, mode) {
        (VehicleKind::Hv, _) => Color::rgb(0.45, 0.45, 0.45),
        (VehicleKind::Cv, _) | (_, Some(Mode::Human)) => Color::rgb(0.7, 0.7, 0.75),
        (_, Some(Mode::EcoApproach)) => Color::rgb(0.2, 0.75, 0.3),
        (_, Some(Mode::Consensus)) => Color::rgb(0.2, 0.45, 0.95),
        (_, Some(Mode::RadarConsensus)) => Color::rgb(0.3, 0.75, 0.85),
        (_, Some(Mode::Extrapolating)) => Color::rgb(0.55, 0.85, 1.0),
        (_, Some(Mode::GapControl)) => Color::rgb(0.95, 0.85, 0.2),
        (_, Some(Mode::Acc)) => Color::rgb(1.0, 0.55, 0.1),
        (_, Some(Mode::LaneChange)) => Color::rgb(0.7, 0.35, 0.9),
        (_, Some(Mode::StopAtLine)) => Color::rgb(0.95, 0.2, 0.2),
        (_, Some(Mode::Halted)) => Color::rgb(0.45, 0.05, 0.05),
        (_, Some(Mode::Departing)) => Color::rgb(0.6, 0.9, 0.6),
        (_, Some(Mode::Waiting | Mode::Finished) | None) => Color::rgb(0.85, 0.85, 0.85),
    }
}

fn kv(key: &str, value: String) -> KeyValuePair {
    KeyValuePair {
        key: key.to_string(),
        value,
    }
}

fn label(pose: Pose, text: String) -> TextPrimitive {
    TextPrimitive {
        pose,
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: Color::rgb(1.0, 1.0, 1.0),
        text,
    }
}

#[cfg(test)]
mod tests;
