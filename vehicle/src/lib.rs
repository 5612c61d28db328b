//! One vehicle's on-board unit: what it has heard (the inbox), the BSM it sends, and
//! its controllers. Everything here is a pure function of (state, inputs); the process
//! in `main.rs` only moves messages between iceoryx2 and these functions.

pub mod coop;
pub mod ego;
pub mod envelope;
pub mod gap;
pub mod human;
pub mod inbox;

pub use coop::CoopController;
pub use ego::EgoController;
pub use envelope::{Envelope, OnboardMap};
pub use human::HumanDriver;
pub use inbox::Inbox;

use shared::fleet::VehicleParams;
use shared::msg::{Bsm, Sensed};

/// The speed a car drives back up to after a stop or a stop line, and departs at: the
/// speed it entered the road with, or, for a car that entered standing (a queue at
/// t = 0, a parked start), the speed limit once its MAP says one. (Kept as the entry
/// speed alone, a car that started at rest planned to depart at 0 m/s, a profile no
/// planner accepts, and never moved: issue 21.)
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CruiseSpeed {
    entered_mps: Option<f64>,
}

impl CruiseSpeed {
    /// Below this entry speed (m/s) a car counts as having started standing.
    pub const STANDING_START_MPS: f64 = 1.0;

    /// The car's speed at its first step (later calls change nothing).
    pub fn note_entry(&mut self, v_mps: f64) {
        self.entered_mps.get_or_insert(v_mps);
    }

    /// The cruise speed, given the speed limit if the car knows it yet.
    pub fn mps(&self, v_lim_mps: Option<f64>) -> f64 {
        let entered = self.entered_mps.unwrap_or(0.0);
        match v_lim_mps {
            Some(v_lim) if entered < Self::STANDING_START_MPS => v_lim,
            _ => entered,
        }
    }
}

/// Upper bound on the commanded acceleration that keeps the car at or below `v_lim`
/// although the actuator only follows with a delay and at bounded jerk: the
/// acceleration must be able to fall to zero (at `jerk` m/s^3, after `delay_s`)
/// before the speed reaches the limit, i.e. a <= sqrt(2 j (v_lim - v - a_now delay)).
/// Close to the limit the linear term takes over, so the approach is smooth.
pub fn speed_limit_cap(
    v_mps: f64,
    a_now_mps2: f64,
    v_lim_mps: f64,
    jerk_mps3: f64,
    delay_s: f64,
) -> f64 {
    /// Pull towards the limit (1/s); gain x delay << 1/e, so no overshoot.
    const K_LIMIT: f64 = 2.0;
    /// Plan the fall of acceleration at this share of the jerk bound, leaving the
    /// rest for tracking corrections.
    const JERK_SHARE: f64 = 0.8;
    let room = v_lim_mps - v_mps - a_now_mps2.max(0.0) * delay_s;
    let jerk_limited = (2.0 * JERK_SHARE * jerk_mps3 * room.max(0.0)).sqrt();
    (K_LIMIT * (v_lim_mps - v_mps)).min(jerk_limited)
}

/// Stop-line guard: while the car's green has not begun, it must stay able to stop
/// before the line, unless at its current speed it would not reach it before green
/// anyway. So its speed is capped at the larger of the speed it can still stop from
/// a metre short of the line at a comfortable `GUARD_DECEL_MPS2`, and the speed at
/// which it reaches the line exactly as its green starts. A plan on time never meets the
/// cap; a car whose reference crossed in an earlier green, or whose plan went stale,
/// stops at the line.
/// `late_s`: how long after green starts the car may reach the line at the earliest
/// (the actuator follows the cap with a delay; a string leader aims a little late so
/// that a noisy reference cannot pull it over the line early).
pub fn stop_line_cap(
    d_m: f64,
    v_mps: f64,
    t_to_green_s: f64,
    late_s: f64,
    reaction: Reaction,
) -> Option<f64> {
    /// Deceleration of the guard's braking curve (m/s^2).
    const GUARD_DECEL_MPS2: f64 = 1.5;
    stop_line_cap_at(GUARD_DECEL_MPS2, d_m, v_mps, t_to_green_s, late_s, reaction)
}

/// [`stop_line_cap`] on a braking curve of `decel_mps2` (the safety envelope's is
/// harder than the controllers' comfortable one, so it binds only where they failed).
pub fn stop_line_cap_at(
    decel_mps2: f64,
    d_m: f64,
    v_mps: f64,
    t_to_green_s: f64,
    late_s: f64,
    reaction: Reaction,
) -> Option<f64> {
    const STOP_MARGIN_M: f64 = 1.0;
    /// Pull towards the capped speed (1/s).
    const K_GUARD: f64 = 2.0;
    if d_m <= 0.0 || t_to_green_s <= 0.0 {
        return None;
    }
    // Braking does not start at once: the actuator delay, then the acceleration falls
    // at the jerk bound from where it is to the guard's deceleration.
    let a_now = reaction.accel_mps2.max(0.0);
    let t_react = reaction.delay_s + (a_now + decel_mps2) / reaction.jerk_mps3;
    let d_eff = d_m - STOP_MARGIN_M - (v_mps + 0.5 * a_now * t_react) * t_react;
    let can_stop = (2.0 * decel_mps2 * d_eff.max(0.0)).sqrt();
    // Aim a little after the green starts: the actuator follows the cap with a delay.
    let on_time = d_m / (t_to_green_s + late_s);
    let v_cap = can_stop.max(on_time);
    (v_mps > v_cap - 1.0).then_some(K_GUARD * (v_cap - v_mps))
}

/// How fast a car's braking can begin: its actuator delay, its jerk bound, and the
/// acceleration it has now.
#[derive(Debug, Clone, Copy)]
pub struct Reaction {
    pub delay_s: f64,
    pub jerk_mps3: f64,
    pub accel_mps2: f64,
}

impl Reaction {
    /// No delay and an instant change of acceleration.
    pub const INSTANT: Reaction = Reaction {
        delay_s: 0.0,
        jerk_mps3: f64::INFINITY,
        accel_mps2: 0.0,
    };
}

/// The stop-line guard's input (`SafetyContext::green`) for a car that aims at
/// `window`: before its green, stay able to stop (it may reach the line `late_s` after
/// the green starts at the earliest); once it has begun, go if the car can still reach
/// the line before the yellow ends (`earliest_s`: its earliest time to the line),
/// else stop at the line. With no window known for it (no green in the SPaT it has,
/// or none it can make) a car stops at the line too: it never crosses on a green it
/// does not know.
pub fn stop_line_guard(
    now_s: f64,
    d_m: f64,
    earliest_s: f64,
    window: Option<&shared::signal::GreenWindow>,
    late_s: f64,
) -> Option<(f64, f64)> {
    /// Margin (s) before the end of yellow a car must reach the line by.
    const YELLOW_MARGIN_S: f64 = 0.5;
    if d_m <= 0.0 {
        return None;
    }
    let Some(w) = window else {
        return Some((f64::INFINITY, 0.0));
    };
    if now_s < w.start_s {
        Some((w.start_s - now_s, late_s))
    } else if now_s + earliest_s <= w.end_s + w.yellow_s - YELLOW_MARGIN_S {
        None
    } else {
        Some((f64::INFINITY, 0.0))
    }
}

/// What the safety layers need to know besides the car's own sensing.
#[derive(Debug, Clone, Copy)]
pub struct SafetyContext {
    pub gap: gap::GapPolicy,
    pub step_s: f64,
    pub v_lim_mps: f64,
    /// Distance to the stop line (negative past it).
    pub d_m: f64,
    /// Time until the green the car aims at begins, and how late after its start the
    /// car may reach the line at the earliest (`stop_line_cap`); None: no green to wait for.
    pub green: Option<(f64, f64)>,
}

/// Pass a controller's wanted acceleration through the safety layers, in order: the
/// radar gap cap, the emergency check, the stop-line guard, the speed-limit cap, the
/// accel bounds. `mode` becomes `GapControl` when the radar overrides the controller.
pub fn safe_accel(
    wanted_mps2: f64,
    mode: &mut u8,
    s: &Sensed,
    p: &VehicleParams,
    ctx: &SafetyContext,
) -> f64 {
    let mut a = wanted_mps2;
    if let Some(cap) = gap::gap_cap(s, p, ctx.gap)
        && cap < a
    {
        a = cap;
        *mode = shared::msg::Mode::GapControl as u8;
    }
    if gap::emergency_brake_needed(s, p, ctx.step_s) {
        a = -p.d_max_mps2;
        *mode = shared::msg::Mode::GapControl as u8;
    }
    if let Some((t_to_green_s, late_s)) = ctx.green
        && let Some(cap) = stop_line_cap(
            ctx.d_m,
            s.speed_mps,
            t_to_green_s,
            late_s,
            Reaction {
                delay_s: p.actuator_delay_s,
                jerk_mps3: p.jerk_max_mps3,
                accel_mps2: s.accel_mps2,
            },
        )
        && cap < a
    {
        a = cap;
    }
    a = a.min(speed_limit_cap(
        s.speed_mps,
        s.accel_mps2,
        ctx.v_lim_mps,
        p.jerk_max_mps3,
        p.actuator_delay_s,
    ));
    a.clamp(-p.d_max_mps2, p.a_max_mps2)
}

/// Width reported in the BSM (J2735 VehicleSize); not used by the physics.
pub const WIDTH_M: f64 = 1.8;

/// The BSM a vehicle sends at tick `k`: J2735 core data from its own sensing, plus
/// its planned stop-line arrival.
/// The BSM of the car sensed `s`; `planned_arrival_s` is at the stop line of
/// intersection `arrival_intersection_id` (the one ahead, or the last one passed).
pub fn bsm_of(
    s: &Sensed,
    p: &VehicleParams,
    msg_cnt: u32,
    (planned_arrival_s, arrival_intersection_id): (f64, u32),
) -> Bsm {
    Bsm {
        k: s.k,
        id: s.id,
        msg_cnt,
        sec_mark_ms: ((s.t_s * 1000.0).round() as u64 % 60_000) as u16,
        lane: s.lane,
        changing_lane: s.changing_lane,
        arrival_intersection_id,
        x_m: s.x_front_m - p.antenna_to_front_m,
        speed_mps: s.speed_mps,
        heading_deg: 90.0,
        accel_mps2: s.accel_mps2,
        length_m: p.length_m(),
        width_m: WIDTH_M,
        planned_arrival_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::signal::GreenWindow;

    #[test]
    fn the_guard_lets_a_car_cross_only_on_a_green_it_knows() {
        let w = GreenWindow {
            index: 1,
            start_s: 64.0,
            end_s: 72.0,
            yellow_s: 2.0,
        };
        let stop = Some((f64::INFINITY, 0.0));
        // Before green: stay able to stop, aiming a little late.
        assert_eq!(
            stop_line_guard(60.0, 40.0, 3.0, Some(&w), 0.05),
            Some((4.0, 0.05))
        );
        // During green, able to reach the line in time: go.
        assert_eq!(stop_line_guard(70.0, 40.0, 3.0, Some(&w), 0.05), None);
        // During green, but it could not reach the line before the yellow ends.
        assert_eq!(stop_line_guard(71.0, 40.0, 3.0, Some(&w), 0.05), stop);
        // Green over, it still clears the line in the yellow.
        assert_eq!(stop_line_guard(72.5, 5.0, 0.5, Some(&w), 0.05), None);
        // Green over, too far: stop at the line.
        assert_eq!(stop_line_guard(72.5, 40.0, 3.0, Some(&w), 0.05), stop);
        // No green known: stop at the line; past the line: nothing to guard.
        assert_eq!(stop_line_guard(10.0, 40.0, 3.0, None, 0.05), stop);
        assert_eq!(stop_line_guard(10.0, -1.0, 3.0, None, 0.05), None);
    }
    #[test]
    fn stop_line_guard_bites_only_when_early_and_close() {
        // On time: 100 m at 10 m/s, green in 10 s (at most no acceleration).
        assert!(
            stop_line_cap(100.0, 10.0, 10.0, 0.05, Reaction::INSTANT).is_none_or(|c| c >= -0.11)
        );
        // Early but far: it could still stop.
        assert_eq!(
            stop_line_cap(200.0, 10.0, 40.0, 0.05, Reaction::INSTANT),
            None
        );
        // Early and close: slow down towards a stop short of the line.
        let cap = stop_line_cap(30.0, 10.0, 20.0, 0.05, Reaction::INSTANT).unwrap();
        let v_cap = (2.0f64 * 1.5 * 29.0).sqrt().max(30.0 / 20.05);
        assert!((cap - 2.0 * (v_cap - 10.0)).abs() < 1e-9, "{cap}");
        assert!(cap < 0.0);
        // Creeping up to the line before green: no acceleration past the curve.
        let creep = stop_line_cap(1.2, 1.0, 4.0, 0.05, Reaction::INSTANT).unwrap();
        assert!(creep < 0.0, "{creep}");
        // Moving off with +1.5 m/s^2 and a jerk bound, it must begin braking earlier.
        let eager = Reaction {
            delay_s: 0.05,
            jerk_mps3: 2.0,
            accel_mps2: 1.5,
        };
        let late = stop_line_cap(15.0, 5.0, f64::INFINITY, 0.0, eager).unwrap();
        assert!(stop_line_cap(15.0, 5.0, f64::INFINITY, 0.0, Reaction::INSTANT).is_none());
        assert!(late < 0.0, "{late}");
        // Green already on: nothing to guard.
        assert_eq!(
            stop_line_cap(30.0, 10.0, 0.0, 0.05, Reaction::INSTANT),
            None
        );
    }
}

#[cfg(test)]
mod cruise_tests {
    use super::CruiseSpeed;

    #[test]
    fn a_car_cruises_at_its_entry_speed_or_at_the_limit_if_it_started_standing() {
        let mut moving = CruiseSpeed::default();
        moving.note_entry(13.4);
        moving.note_entry(5.0); // later speeds change nothing
        assert_eq!(moving.mps(None), 13.4);
        assert_eq!(moving.mps(Some(17.88)), 13.4);

        let mut standing = CruiseSpeed::default();
        standing.note_entry(0.0);
        assert_eq!(standing.mps(Some(17.88)), 17.88);
        // Before it has heard a MAP it knows no limit: it holds (still standing).
        assert_eq!(standing.mps(None), 0.0);
        let mut crawling = CruiseSpeed::default();
        crawling.note_entry(CruiseSpeed::STANDING_START_MPS);
        assert_eq!(crawling.mps(Some(17.88)), CruiseSpeed::STANDING_START_MPS);
    }
}
