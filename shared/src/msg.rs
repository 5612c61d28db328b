//! The messages that cross a process boundary. Each is a fixed-size `#[repr(C)]` type
//! that iceoryx2 shares without copying (written in place into loaned shared memory),
//! and derives serde and a JSON schema for the MCAP recording.
//!
//! Field choices follow SAE J2735 where one exists, in SI units. Optional values are
//! encoded without `Option` (not `ZeroCopySend`): a flag byte or NaN, as documented per
//! field.

use iceoryx2::prelude::ZeroCopySend;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Reads back the NaN that JSON wrote as null (the recording's form of an absent or
/// malformed value): `#[serde(deserialize_with = "nan_from_null")]` on such a field
/// makes the recorded JSON decode into the very type that was recorded.
pub fn nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Tick of the lockstep clock, published by the plant. Sim time is `k * step_s`.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("v2x::Tick")]
pub struct Tick {
    pub k: u64,
    pub t_s: f64,
    /// 1 when the run is over: children leave their loop and exit.
    pub stop: u8,
    pub _pad: [u8; 7],
}

/// What the vehicle's own sensors tell it at tick `k`: odometry and GNSS (position
/// along the road, map-matched), IMU, the lane it is in, and the forward radar's
/// reading of the car ahead in its lane. Published by the plant, which owns the truth.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("v2x::Sensed")]
pub struct Sensed {
    pub k: u64,
    pub t_s: f64,
    pub id: u32,
    /// Lane index the car occupies (the target lane once a lane change started).
    pub lane: u8,
    /// 1 while a lane change is under way.
    pub changing_lane: u8,
    /// 1 once the car has driven `exit_distance_m` past the stop line: trip over.
    pub finished: u8,
    /// 1 when the radar sees a car ahead in the lane (then `gap_m`, `rel_speed_mps` hold).
    pub has_lead: u8,
    /// Blind-spot and lane-change-aid sensors: bit 0 set when a car in lane - 1 is
    /// beside us (within `BLIND_SPOT_M` of our body) or closes in on us from behind
    /// (`LANE_CHANGE_AID_TTC_S`, `LANE_CHANGE_AID_RANGE_M`), bit 1 the same in
    /// lane + 1.
    pub blind_spot: u8,
    /// Camera: the state of the signal head (`PhaseState::code`) while the stop line
    /// is ahead within `SIGNAL_CAMERA_RANGE_M`; 0 when none is in view.
    pub signal_seen: u8,
    pub _pad: [u8; 6],
    /// Front bumper position on the road axis.
    pub x_front_m: f64,
    pub speed_mps: f64,
    pub accel_mps2: f64,
    /// Radar: rear bumper of the car ahead minus our front bumper.
    /// NaN when absent, which JSON writes as null.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "nan_from_null")]
    pub gap_m: f64,
    /// Radar: speed of the car ahead minus ours.
    /// NaN when absent, which JSON writes as null.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "nan_from_null")]
    pub rel_speed_mps: f64,
    /// Radar: acceleration of the car ahead (automotive radars track it).
    /// NaN when absent, which JSON writes as null.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "nan_from_null")]
    pub lead_accel_mps2: f64,
}

/// Reach of the blind-spot sensors ahead of the front and behind the rear bumper (m).
pub const BLIND_SPOT_M: f64 = 10.0;

/// The lane-change decision aid's closing-vehicle warning (ISO 17387:2008, Lane
/// Change Decision Aid Systems): a car approaching in the adjacent lane from behind
/// sets the blind-spot bit while it would reach our rear within this time at its
/// closing speed (s) ...
pub const LANE_CHANGE_AID_TTC_S: f64 = 3.5;
/// ... and is within this range behind our rear bumper (m: a Type III system's rear
/// coverage, for closing speeds up to 20 m/s).
pub const LANE_CHANGE_AID_RANGE_M: f64 = 70.0;

/// Range of the forward camera that reads the signal head (m, front bumper to stop
/// line): traffic-light recognition is reliable to about 100 m.
pub const SIGNAL_CAMERA_RANGE_M: f64 = 100.0;

/// Ticks between a car's BSMs and the RSU's SPaTs (10 Hz): every car and the RSU
/// send on the ticks `k` with `k % period == 0`, all on the same ticks (and the RSU's
/// MAP, at 1 Hz, on a tenth of them).
pub fn bsm_period_ticks(step_s: f64) -> u64 {
    (0.1 / step_s).round().max(1.0) as u64
}

/// Whether a receiver must read the BSMs, SPaT and MAP at the start of tick `k`: what
/// was sent in a tick is all in shared memory when the next one starts, so the tick
/// after a sending tick finds it all. Reading on the other ticks would find nothing,
/// and a read that finds nothing still costs a visit to the publisher's queue (a
/// cache miss into another process's memory) per subscriber per tick.
pub fn broadcast_arrival_tick(k: u64, period: u64) -> bool {
    period <= 1 || k % period == 1
}

/// Basic Safety Message, J2735 core data in SI units, plus the sender's planned stop
/// line arrival (the intent a cooperative car shares; J2735 Part II-like).
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("v2x::Bsm")]
pub struct Bsm {
    /// Plant tick at which the BSM was sent.
    pub k: u64,
    /// J2735 `id` (temporary id): the car id of the fleet.
    pub id: u32,
    /// J2735 `msgCnt`, per sender, wraps at 128 in J2735; we keep the full count.
    pub msg_cnt: u32,
    /// J2735 `secMark`: milliseconds within the minute of sim time.
    pub sec_mark_ms: u16,
    /// Lane the car is in, or moving into while `changing_lane` is 1.
    pub lane: u8,
    /// 1 while the car changes lanes (it then also occupies the lane it leaves).
    pub changing_lane: u8,
    /// J2735 id of the intersection whose stop line `planned_arrival_s` is for (on an
    /// arterial a car plans one signal after another); [`INTERSECTION_ID`] in
    /// recordings made before arterials.
    #[serde(default = "one_intersection_id")]
    pub arrival_intersection_id: u32,
    /// Antenna position on the road axis (the paper's x_i).
    /// Null in the recording when a malformed message carried NaN (fault injection).
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "nan_from_null")]
    pub x_m: f64,
    /// Null in the recording when a malformed message carried NaN (fault injection).
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "nan_from_null")]
    pub speed_mps: f64,
    pub heading_deg: f64,
    pub accel_mps2: f64,
    pub length_m: f64,
    pub width_m: f64,
    /// Planned arrival at the stop line of `arrival_intersection_id` (absolute sim
    /// time); NaN if none.
    /// NaN when absent, which JSON writes as null.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "nan_from_null")]
    pub planned_arrival_s: f64,
}

/// Up to this many movement events (current phase and those after it) in a SPaT.
pub const SPAT_EVENTS: usize = 6;

/// One J2735 `MovementEvent`: a phase state and its timing.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("v2x::MovementEvent")]
pub struct MovementEvent {
    /// `PhaseState::code()`; 0 = unused slot.
    pub state: u8,
    pub _pad: [u8; 7],
    /// Null in the recording when a malformed message carried NaN (fault injection).
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "nan_from_null")]
    pub start_s: f64,
    /// J2735 minEndTime and maxEndTime (equal for a fixed-time controller).
    pub min_end_s: f64,
    pub max_end_s: f64,
}

/// Signal Phase and Timing for the through movement, broadcast by the RSU at 10 Hz.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("v2x::Spat")]
pub struct Spat {
    pub k: u64,
    pub msg_cnt: u32,
    pub intersection_id: u32,
    pub t_s: f64,
    /// events[0] is the current phase, then the ones after it.
    pub events: [MovementEvent; SPAT_EVENTS],
}

/// The id of a fleet's one intersection in its SPaT and MAP.
pub const INTERSECTION_ID: u32 = 1;

/// What a recording made before arterials means by a field it lacks: its one
/// intersection.
pub fn one_intersection_id() -> u32 {
    INTERSECTION_ID
}

/// Intersection description (J2735 MAP, reduced): what a car needs to relate its
/// position to the stop line. Broadcast by the RSU at 1 Hz.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("v2x::Map")]
pub struct Map {
    pub k: u64,
    pub msg_cnt: u32,
    pub intersection_id: u32,
    /// Null in the recording when a malformed message carried NaN (fault injection).
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "nan_from_null")]
    pub stop_line_m: f64,
    pub lane_count: u32,
    pub _pad: u32,
    pub lane_width_m: f64,
    pub speed_limit_mps: f64,
    /// Position of the RSU antenna on the road axis.
    pub rsu_x_m: f64,
}

/// What the vehicle asks of its actuators for the next step. One per vehicle per tick:
/// it is also the vehicle's "done with tick k".
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("v2x::Command")]
pub struct Command {
    pub k: u64,
    pub id: u32,
    /// Lane the car wants to be in; a change starts when it differs from the current.
    pub target_lane: u8,
    /// Controller mode, `Mode as u8`, recorded so a run explains itself.
    pub mode: u8,
    /// Why the controller is in that mode, `ModeReason as u8`.
    pub reason: u8,
    pub _pad: u8,
    /// Commanded longitudinal acceleration (before actuator delay and bounds).
    pub accel_mps2: f64,
    /// The planned stop-line arrival the controller follows; NaN if none.
    /// NaN when absent, which JSON writes as null.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "nan_from_null")]
    pub planned_arrival_s: f64,
}

/// A car's role in its cluster (Sec. III.C, Fig. 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[repr(u8)]
pub enum Role {
    /// Runs the eco-approach profile for the whole cluster.
    ClusterLeader = 0,
    /// Leads a string: the first car of its lane, following the cluster leader with a
    /// time offset; or a car that cannot close up to the string ahead in its lane
    /// (its own earliest arrival binds), following the car ahead at the larger
    /// planned headway.
    StringLeader = 1,
    /// Follows its predecessor in the lane.
    Follower = 2,
}

impl Role {
    pub fn from_u8(v: u8) -> Option<Role> {
        Some(match v {
            0 => Role::ClusterLeader,
            1 => Role::StringLeader,
            2 => Role::Follower,
            _ => return None,
        })
    }
}

/// No car: the `predecessor_id` of a cluster leader.
pub const NO_CAR: u32 = u32::MAX;

/// One car's entry of the RSU's cluster plan (Coop-EAD). A plan revision is
/// broadcast as one entry per planned car, all with the same `plan_id`.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("v2x::PlanEntry")]
pub struct PlanEntry {
    /// Tick the entry was sent in.
    pub k: u64,
    /// Revision of the plan; a higher one replaces every entry of a lower one.
    pub plan_id: u32,
    /// The car this entry is for.
    pub id: u32,
    /// Index of the green window the cluster passes in.
    pub cluster: u32,
    /// The cluster leader.
    pub leader_id: u32,
    /// Whom this car follows: the car ahead in its lane, or for the first car of a
    /// lane the cluster leader; `NO_CAR` for the cluster leader.
    pub predecessor_id: u32,
    /// Cars in the cluster.
    pub cluster_size: u32,
    /// `Role as u8`.
    pub role: u8,
    /// Lane the car must be in.
    pub lane: u8,
    /// 1-based position in its lane's sequence.
    pub seq: u8,
    /// 1 when the cluster leaves the line as a queue discharge (a slow string,
    /// `shared::arrival::is_slow_string`): its leader departs past the line instead of
    /// holding its approach speed, and followers keep the string spacing, not their
    /// planned arrival gaps, behind the car ahead.
    pub discharge: u8,
    /// J2735 id of the intersection whose RSU made the plan (an arterial has one
    /// planner per intersection). Recordings made before arterials have none: theirs
    /// was [`INTERSECTION_ID`].
    #[serde(default = "one_intersection_id")]
    pub intersection_id: u32,
    /// Null in the recording when a malformed message carried NaN (fault injection).
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "nan_from_null")]
    pub planned_arrival_s: f64,
    /// Planned arrival of `predecessor_id` (NaN for the cluster leader).
    /// NaN when absent, which JSON writes as null.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "nan_from_null")]
    pub predecessor_arrival_s: f64,
    /// Last planned arrival of the cluster: the leader holds its speed until then.
    #[serde(deserialize_with = "nan_from_null")]
    pub cluster_last_arrival_s: f64,
    #[serde(deserialize_with = "nan_from_null")]
    pub green_start_s: f64,
    #[serde(deserialize_with = "nan_from_null")]
    pub green_end_s: f64,
}

/// Controller modes a vehicle reports in its command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum Mode {
    /// No SPaT or MAP yet: keep speed, keep the gap.
    Waiting = 0,
    /// Following its own eco-approach profile (Ego-EAD, or a Coop-EAD leader).
    EcoApproach = 1,
    /// The radar gap overrides the profile.
    GapControl = 2,
    /// Past the stop line, departing.
    Departing = 3,
    /// Trip over.
    Finished = 4,
    /// Coop-EAD: changing to the planned lane, or waiting for a safe gap to.
    LaneChange = 5,
    /// Coop-EAD: following by the consensus law (Eq. 22).
    Consensus = 6,
    /// Coop-EAD: the reference's messages stopped; following by Eq. 22 its state
    /// extrapolated from its last BSM, for a bounded time.
    Extrapolating = 7,
    /// Coop-EAD fallback: sensor-based ACC (radar gap at the larger Ego-EAD headway,
    /// speed from the car's own eco-approach to the last SPaT) until the reference is
    /// heard again.
    Acc = 8,
    /// Braking to stop at the line: no green is known for the car's arrival (a
    /// Coop-EAD cluster leader without SPaT, or the safety envelope).
    StopAtLine = 9,
    /// The car's process is gone: the plant holds its brakes until it stands.
    Halted = 10,
    /// Coop-EAD: the reference's messages are late, but it is the car the radar sees
    /// ahead: following by Eq. 22 on the radar's measurement of it.
    RadarConsensus = 11,
    /// A human drives (a `cv` or `hv` car): its car-following model
    /// (`shared::driver`), no controller and no advice.
    Human = 12,
}

impl Mode {
    pub const ALL: [Mode; 13] = [
        Mode::Waiting,
        Mode::EcoApproach,
        Mode::GapControl,
        Mode::Departing,
        Mode::Finished,
        Mode::LaneChange,
        Mode::Consensus,
        Mode::Extrapolating,
        Mode::Acc,
        Mode::StopAtLine,
        Mode::Halted,
        Mode::RadarConsensus,
        Mode::Human,
    ];

    pub fn from_u8(v: u8) -> Option<Mode> {
        Mode::ALL.get(v as usize).copied()
    }

    /// The name used in recordings, events and CSV.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Waiting => "waiting",
            Mode::EcoApproach => "eco_approach",
            Mode::GapControl => "gap_control",
            Mode::Departing => "departing",
            Mode::Finished => "finished",
            Mode::LaneChange => "lane_change",
            Mode::Consensus => "consensus",
            Mode::Extrapolating => "extrapolating",
            Mode::Acc => "acc",
            Mode::StopAtLine => "stop_at_line",
            Mode::Halted => "halted",
            Mode::RadarConsensus => "radar_consensus",
            Mode::Human => "human",
        }
    }
}

/// Why a controller is in its mode (Command::reason): the nominal case, or the
/// communication fault it is degrading around.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum ModeReason {
    /// As the policy intends.
    Nominal = 0,
    /// Coop-EAD without a cluster plan (none heard yet): driving as Ego-EAD.
    NoPlan = 1,
    /// The reference car's last BSM is older than the consensus timeout.
    ReferenceStale = 2,
    /// The reference car has not been heard for longer than extrapolation may last
    /// (or not at all, or it ended its trip).
    ReferenceLost = 3,
    /// No SPaT heard for longer than its timeout.
    SpatLost = 4,
    /// The cluster plan has not been heard again for longer than its lifetime.
    PlanExpired = 5,
    /// The car's own process died (set by the plant, which then drives the car).
    NodeFailed = 6,
    /// The safety envelope: no green is proven for the car's arrival (no fresh SPaT
    /// announces one, or the camera contradicts it, and the camera shows none near
    /// enough), so the car stays able to stop at the line.
    SignalUnproven = 7,
    /// The safety envelope: the car would reach the line before the green it can make
    /// begins.
    AheadOfGreen = 8,
    /// The safety envelope: the radar's car ahead could stop now and we would close
    /// below d_safe; full braking, whatever the controller wanted.
    RadarGap = 9,
    /// Coop-EAD: no car heard for 1 s, so the plan's lane change cannot be judged
    /// safe: driving as Ego-EAD in its own lane until the road is heard again.
    V2vSilent = 10,
    /// Coop-EAD: the reference's BSM announces an arrival its plan entry does not (one
    /// of the two missed a replan): no formation across two plans, driving as ACC
    /// until they agree.
    PlanMismatch = 11,
    /// Coop-EAD: the radar sees a car between us and the reference that no plan
    /// holds (a human's, or one no BSM tells of): the string breaks here, and the car
    /// drives as ACC behind it until the radar's car ahead is the reference again.
    UnplannedCarAhead = 12,
}

impl ModeReason {
    pub const ALL: [ModeReason; 13] = [
        ModeReason::Nominal,
        ModeReason::NoPlan,
        ModeReason::ReferenceStale,
        ModeReason::ReferenceLost,
        ModeReason::SpatLost,
        ModeReason::PlanExpired,
        ModeReason::NodeFailed,
        ModeReason::SignalUnproven,
        ModeReason::AheadOfGreen,
        ModeReason::RadarGap,
        ModeReason::V2vSilent,
        ModeReason::PlanMismatch,
        ModeReason::UnplannedCarAhead,
    ];

    pub fn from_u8(v: u8) -> Option<ModeReason> {
        ModeReason::ALL.get(v as usize).copied()
    }

    pub fn name(self) -> &'static str {
        match self {
            ModeReason::Nominal => "nominal",
            ModeReason::NoPlan => "no_plan",
            ModeReason::ReferenceStale => "reference_stale",
            ModeReason::ReferenceLost => "reference_lost",
            ModeReason::SpatLost => "spat_lost",
            ModeReason::PlanExpired => "plan_expired",
            ModeReason::NodeFailed => "node_failed",
            ModeReason::SignalUnproven => "signal_unproven",
            ModeReason::AheadOfGreen => "ahead_of_green",
            ModeReason::RadarGap => "radar_gap",
            ModeReason::V2vSilent => "v2v_silent",
            ModeReason::PlanMismatch => "plan_mismatch",
            ModeReason::UnplannedCarAhead => "unplanned_car_ahead",
        }
    }
}

/// What the emulated radio knows of a transmission and no application may read: the
/// transmitting antenna's *true* position on the road axis (a BSM's own position may
/// carry a GPS error). Sent as the iceoryx2 user header of every broadcast, so each
/// receiver can decide the reception from the true distance.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("v2x::TxMeta")]
pub struct TxMeta {
    pub true_x_m: f64,
    /// The transmitting node's id on the air (a car's id, or [`rsu_id`] of its
    /// intersection): what a MAC address tells a real receiver.
    pub sender: u32,
    pub _pad: u32,
}

/// A BSM as it went on the air: what the car sent and where its antenna truly was.
/// The plant relays a tick's BSMs to every receiver as a slice of these.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("v2x::AirBsm")]
pub struct AirBsm {
    pub meta: TxMeta,
    pub bsm: Bsm,
}

/// One reception decided by a receiver's channel (recorded, and recomputable from the
/// recording with `shared::channel::Channel::decide`).
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
#[type_name("v2x::Decision")]
pub struct Decision {
    /// Tick the message was sent in.
    pub sent_k: u64,
    pub sender: u32,
    pub receiver: u32,
    /// The message's sequence number (BSM/SPaT/MAP msgCnt, plan revision).
    pub seq: u32,
    /// `MsgClass as u8`.
    pub class: u8,
    /// 1 delivered, 0 dropped.
    pub delivered: u8,
    /// `DropReason as u8` + 1 when dropped, 0 when delivered.
    pub reason: u8,
    pub _pad: u8,
    /// Latency in plant ticks when delivered.
    pub latency_ticks: u32,
    pub _pad2: u32,
    /// True distance between the antennas at send time.
    pub distance_m: f64,
}

/// Message class, for the channel and the recording.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum MsgClass {
    Bsm = 0,
    Spat = 1,
    Map = 2,
    Plan = 3,
}

impl MsgClass {
    pub fn from_u8(v: u8) -> Option<MsgClass> {
        Some(match v {
            0 => MsgClass::Bsm,
            1 => MsgClass::Spat,
            2 => MsgClass::Map,
            3 => MsgClass::Plan,
            _ => return None,
        })
    }
}

/// Node id of the first intersection's RSU in channel decisions (car ids are the
/// fleet's, below [`FIRST_RSU_ID`]).
pub const RSU_ID: u32 = u32::MAX;

/// Most signalized intersections (one RSU process each) a run may have.
pub const MAX_RSUS: usize = 64;

/// The lowest node id an RSU may have: car ids stay below it.
pub const FIRST_RSU_ID: u32 = RSU_ID - (MAX_RSUS as u32 - 1);

/// Node id of the RSU of the fleet's intersection `index` (0-based, in the order cars
/// reach them), counting down from [`RSU_ID`], so that a one-intersection run's RSU
/// keeps the id it always had. `index` below [`MAX_RSUS`].
pub const fn rsu_id(index: usize) -> u32 {
    RSU_ID - index as u32
}

/// Whether node `id` is an RSU (V2I) rather than a car.
pub const fn is_rsu(id: u32) -> bool {
    id >= FIRST_RSU_ID
}

/// The intersection index of RSU node `id`, `None` for a car.
pub const fn rsu_index(id: u32) -> Option<usize> {
    if is_rsu(id) {
        Some((RSU_ID - id) as usize)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_fixed_size_and_8_aligned() {
        // Explicit padding keeps the layouts identical across processes and free of
        // uninitialised bytes in shared memory.
        assert_eq!(std::mem::size_of::<Tick>(), 24);
        assert_eq!(std::mem::size_of::<Sensed>() % 8, 0);
        assert_eq!(std::mem::size_of::<Bsm>() % 8, 0);
        assert_eq!(std::mem::size_of::<Spat>() % 8, 0);
        assert_eq!(std::mem::size_of::<Command>() % 8, 0);
        assert_eq!(std::mem::size_of::<PlanEntry>() % 8, 0);
        assert_eq!(std::mem::size_of::<Decision>() % 8, 0);
    }

    #[test]
    fn rsu_ids_count_down_from_the_first_and_never_meet_a_car() {
        assert_eq!(rsu_id(0), RSU_ID);
        assert_eq!(rsu_id(MAX_RSUS - 1), FIRST_RSU_ID);
        for i in [0, 1, MAX_RSUS - 1] {
            assert!(is_rsu(rsu_id(i)));
            assert_eq!(rsu_index(rsu_id(i)), Some(i));
        }
        assert!(!is_rsu(FIRST_RSU_ID - 1) && rsu_index(7).is_none());
    }

    #[test]
    fn mode_and_reason_round_trip_and_name_as_serde_does() {
        for m in Mode::ALL {
            assert_eq!(Mode::from_u8(m as u8), Some(m));
            assert_eq!(serde_json::to_value(m).unwrap(), m.name());
        }
        assert_eq!(Mode::from_u8(Mode::ALL.len() as u8), None);
        for r in ModeReason::ALL {
            assert_eq!(ModeReason::from_u8(r as u8), Some(r));
            assert_eq!(serde_json::to_value(r).unwrap(), r.name());
        }
        assert_eq!(ModeReason::from_u8(99), None);
    }

    /// The recorded JSON decodes into the type that was recorded, NaN (written as
    /// null) included: the offline tools read with the writer's own schema.
    #[test]
    fn recorded_json_reads_back_as_the_recorded_type() {
        let e = PlanEntry {
            k: 7,
            plan_id: 3,
            id: 2,
            predecessor_id: NO_CAR,
            discharge: 1,
            planned_arrival_s: f64::NAN,
            predecessor_arrival_s: f64::NAN,
            green_start_s: 30.0,
            ..PlanEntry::default()
        };
        let json = serde_json::to_string(&e).unwrap();
        assert!(json.contains(r#""planned_arrival_s":null"#), "{json}");
        let back: PlanEntry = serde_json::from_str(&json).unwrap();
        assert!(back.planned_arrival_s.is_nan() && back.predecessor_arrival_s.is_nan());
        let finite = |p: PlanEntry| PlanEntry {
            planned_arrival_s: 0.0,
            predecessor_arrival_s: 0.0,
            ..p
        };
        assert_eq!(finite(back), finite(e));

        let s = Sensed {
            k: 9,
            gap_m: f64::NAN,
            rel_speed_mps: f64::NAN,
            lead_accel_mps2: f64::NAN,
            speed_mps: 12.5,
            ..Sensed::default()
        };
        let back: Sensed = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert!(back.gap_m.is_nan() && back.rel_speed_mps.is_nan());
        assert_eq!((back.k, back.speed_mps), (9, 12.5));
    }
}
