//! The safety envelope: the last layer between any controller and the actuators,
//! applied to every command whatever the controller (ours, or a foreign one) and
//! whatever the radio delivered. It never plans; it only lowers the acceleration, on
//! two rules, and says so in the command's mode and reason (which the plant records
//! as a `mode_change` event):
//!
//! - **The car ahead is known by radar.** If the car ahead could start an emergency
//!   stop now and we would then close below d_safe, brake fully
//!   (`gap::emergency_brake_needed`); V2V plays no part in it.
//! - **A signal is red unless proven green.** The car stays able to stop before the
//!   line unless a green is proven for its arrival, by either
//!   - a fresh SPaT (at most `SPAT_STALE_S` old) that the camera does not
//!     contradict, announcing a green window the car can reach the line in before its
//!     yellow ends (and before that window starts, the car stays able to be held off
//!     the line until it does: braking fully from its next command, it stops or
//!     reaches the line after the green begins, `Envelope::latest_arrival_s`); or
//!   - the camera (`Sensed::signal_seen`) showing green, with the car out of the
//!     dilemma zone now and a moment from now: a yellow beginning then would find it
//!     either able to stop before the line, or reaching the line before the yellow
//!     ends (red never follows green without the intersection's yellow in between).
//!
//!   **The commitment rule:** a car that can no longer stop before the line braking
//!   at d_max (after its actuator delay, at its jerk bound) is committed and crosses;
//!   the envelope keeps its braking curve harder than the controllers' but softer than
//!   d_max (`ENVELOPE_DECEL_SHARE`), so a car only becomes committed without a proof
//!   when its proof lapsed within its last stopping distance.
//!
//! Where the stop line is comes from the on-board map (`OnboardMap`), not from the
//! MAP message: a car that has heard nothing still knows where to stop.

use shared::fleet::{Fleet, VehicleParams};
use shared::msg::{Command, Mode, ModeReason, Sensed, Spat};
use shared::profile::Limits;
use shared::signal::{GreenWindow, PhaseState};

use crate::Reaction;
use crate::inbox::Inbox;

/// A SPaT older than this (s, 20 SPaT periods) proves nothing.
pub const SPAT_STALE_S: f64 = 2.0;
/// Margin (s) before the end of yellow a proven car must be able to reach the line by.
const YELLOW_MARGIN_S: f64 = 0.5;
/// How far ahead (s) the envelope looks for a state it could not brake out of: the
/// actuator delay and a few control steps of the acceleration ramping down.
const LOOKAHEAD_S: f64 = 0.3;
/// How late after its green (s) a car held for it aims to reach the line: its
/// actuator follows the cap 50 ms late and at the jerk bound, and aimed at the
/// green's first instant, a car held at 2.5 m/s under 90 % loss crossed 4 ms early.
const HOLD_LATE_S: f64 = 0.1;
/// What the radar rule keeps over d_safe (m): the discretisation of its simulation.
const RADAR_MARGIN_M: f64 = 0.1;
/// The envelope's braking curve, as a share of the car's d_max.
const ENVELOPE_DECEL_SHARE: f64 = 0.75;

/// What the car carries on board about the intersection ahead, independent of the
/// radio: where the stop line is, the speed limit, and the yellow interval (the
/// shortest of the signal plan's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnboardMap {
    pub stop_line_m: f64,
    pub speed_limit_mps: f64,
    pub yellow_s: f64,
}

impl OnboardMap {
    /// The on-board map of the fleet's first intersection.
    pub fn of_fleet(f: &Fleet) -> Self {
        Self::of_intersection(f, 0)
    }

    /// The on-board map of the fleet's intersection `index` (0-based, in the order
    /// cars reach them).
    pub fn of_intersection(f: &Fleet, index: usize) -> Self {
        let at = &f.intersections[index];
        let yellow_s = at
            .signal
            .phases
            .iter()
            .filter(|p| p.state == PhaseState::Yellow)
            .map(|p| p.duration_s)
            .reduce(f64::min)
            .unwrap_or(0.0);
        Self {
            stop_line_m: at.stop_line_m,
            speed_limit_mps: f.road.speed_limit_mps,
            yellow_s,
        }
    }
}

/// What the envelope found for the car's arrival at the line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SignalProof {
    /// A fresh, uncontradicted SPaT announces a green the car can reach the line in;
    /// it begins in `t_to_green_s` (0 once it has begun).
    Spat { t_to_green_s: f64 },
    /// The camera shows green and the car reaches the line before a yellow that began
    /// now could end.
    Camera,
    /// No green proven, but the car can no longer stop before the line: it crosses.
    Committed,
    /// No green proven: the car must stay able to stop at the line.
    Unproven,
}

/// Whether the envelope is holding the car back for a green that has not begun.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LineHold {
    Free,
    ForGreen,
}

#[derive(Debug, Clone)]
pub struct Envelope {
    map: OnboardMap,
    params: VehicleParams,
    step_s: f64,
    windows: Vec<GreenWindow>,
    hold: LineHold,
    /// The accelerations commanded over the actuator delay, newest last.
    sent: DelayLine,
}

/// The last few commanded accelerations (a ring, sized once).
#[derive(Debug, Clone)]
struct DelayLine {
    values: Vec<f64>,
    next: usize,
}

impl DelayLine {
    fn new(len: usize) -> Self {
        Self {
            // As the plant's: zeros until the first commands come out.
            values: vec![0.0; len.max(1)],
            next: 0,
        }
    }

    fn push(&mut self, v: f64) {
        self.values[self.next] = v;
        self.next = (self.next + 1) % self.values.len();
    }

    fn max(&self) -> f64 {
        self.values
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The commands in the order the actuator will apply them.
    fn oldest_first(&self) -> impl Iterator<Item = f64> + '_ {
        let n = self.values.len();
        (0..n).map(move |i| self.values[(self.next + i) % n])
    }
}

impl Envelope {
    pub fn new(map: OnboardMap, params: VehicleParams, step_s: f64) -> Self {
        // The plant's delay line: the command of tick k acts from tick k + this.
        let delay_ticks = ((params.actuator_delay_s / step_s).round() as usize).max(1);
        Self {
            map,
            params,
            step_s,
            windows: Vec::with_capacity(shared::msg::SPAT_EVENTS),
            hold: LineHold::Free,
            sent: DelayLine::new(delay_ticks),
        }
    }

    /// The car has passed a stop line: the signal rule guards the next one, `map`,
    /// from now on.
    pub fn approach(&mut self, map: OnboardMap) {
        self.map = map;
        self.hold = LineHold::Free;
    }

    /// Lower `cmd`'s acceleration to what the two rules allow; where that changes the
    /// command, its mode and reason say why.
    pub fn apply(&mut self, s: &Sensed, inbox: &Inbox, cmd: &mut Command) {
        if s.finished == 1 {
            return;
        }
        self.radar_rule(s, cmd);
        self.signal_rule(s, inbox, cmd);
        self.sent.push(cmd.accel_mps2);
    }

    /// The car ahead could brake fully now: brake fully too if we would otherwise
    /// close below d_safe ([`Self::stops_clear_of_lead`]). The controllers' own check
    /// (`gap::emergency_brake_needed`) holds the car's acceleration now through the
    /// delay; behind a car braking at d_max that left it 1.3 m short, for what was
    /// still in the delay line was more.
    fn radar_rule(&mut self, s: &Sensed, cmd: &mut Command) {
        let p = &self.params;
        if cmd.accel_mps2 > -p.d_max_mps2 && !self.stops_clear_of_lead(s, cmd.accel_mps2) {
            cmd.accel_mps2 = -p.d_max_mps2;
            cmd.mode = Mode::GapControl as u8;
            cmd.reason = ModeReason::RadarGap as u8;
        }
    }

    /// Whether, sending `proposed_mps2` now and braking fully from the next command
    /// on, the car stays at least d_safe behind the radar's car ahead should that one
    /// brake fully now. (Checked so, every tick, braking from the next command is
    /// always still enough: asked only of braking from now, a car that was let go
    /// for one more tick of full acceleration could no longer make it.) The actuator
    /// is simulated as the plant has it, tick by tick: the commands already in its
    /// delay line first (the envelope sent them), then `proposed_mps2`, then full
    /// braking, the acceleration moving at the jerk bound throughout; the car ahead
    /// ramps from its acceleration now (the radar tracks it) to d_max at that bound.
    pub fn stops_clear_of_lead(&self, s: &Sensed, proposed_mps2: f64) -> bool {
        let p = &self.params;
        if s.has_lead != 1 || !s.gap_m.is_finite() {
            return true;
        }
        let need = p.d_safe_m + RADAR_MARGIN_M;
        // Far enough that stopping short of where the car ahead is now suffices (the
        // closed form holds the highest acceleration to come for the delay alone; the
        // line holds one command more, hence the slack).
        let dt = self.step_s;
        let a_bound = s.accel_mps2.max(self.sent.max()).max(proposed_mps2);
        let slack_m = 1.0 + 2.0 * dt * (s.speed_mps + a_bound.max(0.0));
        if s.gap_m - need > stopping_distance_m(s.speed_mps, a_bound, p) + slack_m {
            return true;
        }
        let step_da = p.jerk_max_mps3 * dt;
        let (mut gap, mut v, mut a) = (s.gap_m, s.speed_mps, s.accel_mps2);
        let mut v_lead = (s.speed_mps + s.rel_speed_mps).max(0.0);
        let mut a_lead = if s.lead_accel_mps2.is_finite() {
            s.lead_accel_mps2
        } else {
            -p.d_max_mps2
        };
        let mut queued = self.sent.oldest_first().chain([proposed_mps2]);
        let max_ticks = (60.0 / dt) as u32;
        for _ in 0..max_ticks {
            if gap < need {
                return false;
            }
            if v <= 0.0 && a <= 0.0 {
                return true;
            }
            let wanted = queued.next();
            if wanted.is_none() && a <= -p.d_max_mps2 && a_lead <= -p.d_max_mps2 {
                // Both brake at d_max from here on: the rest in closed form (exact,
                // and most of the ticks). Faster than the car ahead, the gap shrinks
                // to its end, both stopped; slower, we stop first and it only grows.
                let d = p.d_max_mps2;
                let end = gap + (v_lead * v_lead - v * v) / (2.0 * d);
                return v < v_lead || end >= need;
            }
            let wanted = wanted.unwrap_or(-p.d_max_mps2);
            a = wanted
                .clamp(a - step_da, a + step_da)
                .clamp(-p.d_max_mps2, p.a_max_mps2);
            a_lead = (a_lead - step_da).max(-p.d_max_mps2);
            let v_next = (v + a * dt).max(0.0);
            let vl_next = (v_lead + a_lead * dt).max(0.0);
            gap -= 0.5 * (v + v_next) * dt - 0.5 * (v_lead + vl_next) * dt;
            v = v_next;
            v_lead = vl_next;
        }
        gap >= need
    }

    /// No green proven: stay able to stop at the line (see the module's rules).
    fn signal_rule(&mut self, s: &Sensed, inbox: &Inbox, cmd: &mut Command) {
        let d_m = self.map.stop_line_m - s.x_front_m;
        if d_m <= 0.0 {
            self.hold = LineHold::Free;
            return;
        }
        let proof = self.signal_proof(s, inbox, d_m);
        let was_held = self.hold == LineHold::ForGreen;
        // Once held back for its green, a car stays held until the green begins (or
        // the proof changes): released at the edge of its stopping distance, it would
        // take back speed and be held again, each time a little closer to the line.
        self.hold = match (proof, self.hold) {
            (SignalProof::Spat { t_to_green_s }, LineHold::ForGreen) if t_to_green_s > 0.0 => {
                LineHold::ForGreen
            }
            (SignalProof::Spat { t_to_green_s }, _)
                if t_to_green_s > 0.0
                    && !self.waits_for_green(d_m, s, t_to_green_s, cmd.accel_mps2) =>
            {
                LineHold::ForGreen
            }
            _ => LineHold::Free,
        };
        // Held at the line for its green, a car rides the edge of its stopping
        // distance at d_max; if the proof lapses there (a burst of loss turns the SPaT
        // stale), the softer curve of an unproven signal no longer stops it, and the
        // proof's own test (braking from now, not from the next command) finds it
        // committed by a hair. The hold's test, the plant's actuator tick by tick,
        // says full braking still stops it: it goes on braking fully, held, until a
        // green is proven again. (Found by a 2 s burst of loss: the cap let go
        // 0.25 m before the line and the car crept 3 cm over it in red.)
        if matches!(proof, SignalProof::Unproven | SignalProof::Committed) && was_held {
            let d_max = self.params.d_max_mps2;
            if cmd.accel_mps2 > -d_max {
                cmd.accel_mps2 = -d_max;
                cmd.mode = Mode::StopAtLine as u8;
                cmd.reason = ModeReason::SignalUnproven as u8;
            }
            self.hold = LineHold::ForGreen;
            return;
        }
        let (t_to_green_s, reason) = match (proof, self.hold) {
            (SignalProof::Spat { t_to_green_s }, LineHold::ForGreen) => {
                (t_to_green_s, ModeReason::AheadOfGreen)
            }
            (SignalProof::Unproven, _) => (f64::INFINITY, ModeReason::SignalUnproven),
            _ => return,
        };
        let p = &self.params;
        let reaction = Reaction {
            delay_s: p.actuator_delay_s,
            jerk_mps3: p.jerk_max_mps3,
            accel_mps2: s.accel_mps2,
        };
        let decel = ENVELOPE_DECEL_SHARE * p.d_max_mps2;
        if let Some(cap) =
            crate::stop_line_cap_at(decel, d_m, s.speed_mps, t_to_green_s, HOLD_LATE_S, reaction)
            && cap < cmd.accel_mps2
        {
            cmd.accel_mps2 = cap.max(-p.d_max_mps2);
            cmd.mode = Mode::StopAtLine as u8;
            cmd.reason = reason as u8;
        }
        // The cap aims after the green on a softer curve; where even it would let
        // the car reach the line early, brake fully (always still enough: checked
        // every tick).
        if self.hold == LineHold::ForGreen
            && cmd.accel_mps2 > -p.d_max_mps2
            && !self.waits_for_green(d_m, s, t_to_green_s, cmd.accel_mps2)
        {
            cmd.accel_mps2 = -p.d_max_mps2;
            cmd.mode = Mode::StopAtLine as u8;
            cmd.reason = reason as u8;
        }
    }

    /// Which rule, if any, proves a green for the car's arrival, `d_m` before the line.
    pub fn signal_proof(&mut self, s: &Sensed, inbox: &Inbox, d_m: f64) -> SignalProof {
        let p = &self.params;
        let limits = Limits {
            v_max_mps: self.map.speed_limit_mps,
            a_max_mps2: p.a_max_mps2,
            d_max_mps2: p.d_max_mps2,
            jerk_max_mps3: p.jerk_max_mps3,
        };
        let now = s.t_s;
        let earliest_s =
            shared::arrival::earliest_time_to_arrival_smooth(d_m, s.speed_mps, &limits);
        let seen = PhaseState::from_code(s.signal_seen);
        let age_s = |spat: &Spat| s.k.saturating_sub(spat.k) as f64 * self.step_s;
        if let Some(spat) = &inbox.spat
            && age_s(spat) <= SPAT_STALE_S
            && !contradicts(spat, seen, now, self.step_s)
        {
            inbox.green_windows(&mut self.windows);
            if let Some(w) = self
                .windows
                .iter()
                .find(|w| now + earliest_s <= w.end_s + w.yellow_s - YELLOW_MARGIN_S)
            {
                let t_to_green_s = (w.start_s - now).max(0.0);
                // Proven also for a car that can no longer stop but can still be
                // held off the line until its green (the hold's work): proof for it
                // ended at its stopping distance once, and a car held at 2.5 m/s
                // went on free, 4 ms early.
                if t_to_green_s <= 0.0
                    || self.latest_arrival_s(d_m, s, -p.d_max_mps2) >= t_to_green_s
                {
                    return SignalProof::Spat { t_to_green_s };
                }
            }
        }
        if seen == Some(PhaseState::Green) && self.safe_on_yellow(d_m, s) {
            return SignalProof::Camera;
        }
        if can_stop_before(d_m, s.speed_mps, s.accel_mps2, p) {
            SignalProof::Unproven
        } else {
            SignalProof::Committed
        }
    }
}

impl Envelope {
    /// Whether a yellow that began now, or `LOOKAHEAD_S` from now, would find the car
    /// out of the dilemma zone: able to stop before the line at d_max, or reaching it
    /// at its speed and acceleration before the yellow ends.
    fn safe_on_yellow(&self, d_m: f64, s: &Sensed) -> bool {
        let clear_s = self.map.yellow_s - YELLOW_MARGIN_S;
        self.stoppable_or(d_m, s, |t_line_s, _| t_line_s <= clear_s)
    }

    /// Whether the car, a green beginning in `t_to_green_s` ahead, can still be kept
    /// off the line until then after `proposed_mps2` is sent now: braking fully from
    /// the next command on, it stops before the line or reaches it once the green
    /// has begun ([`Self::latest_arrival_s`]). Checked so every tick, braking fully
    /// is always still enough, as in the radar rule. (Judged instead by the arrival
    /// at the acceleration held, a prediction that needed 0.1 s of tolerance for
    /// approaches easing in on time, a car let through crossed 4 ms before green.)
    fn waits_for_green(&self, d_m: f64, s: &Sensed, t_to_green_s: f64, proposed_mps2: f64) -> bool {
        self.latest_arrival_s(d_m, s, proposed_mps2) >= t_to_green_s
    }

    /// When (s from now) the car, `d_m` before the line, reaches it sending
    /// `proposed_mps2` now and braking fully from the next command on: the latest it
    /// can. Infinite when that stops it before the line. The actuator simulated as
    /// the plant has it, tick by tick (the commands in its delay line first, the
    /// acceleration moving at the jerk bound), the crossing interpolated within its
    /// tick as the referee does.
    pub fn latest_arrival_s(&self, d_m: f64, s: &Sensed, proposed_mps2: f64) -> f64 {
        let p = &self.params;
        if d_m <= 0.0 {
            return 0.0;
        }
        let dt = self.step_s;
        let step_da = p.jerk_max_mps3 * dt;
        let (mut d, mut v, mut a, mut t) = (d_m, s.speed_mps, s.accel_mps2, 0.0);
        let mut queued = self.sent.oldest_first().chain([proposed_mps2]);
        let max_ticks = (60.0 / dt) as u32;
        for _ in 0..max_ticks {
            let wanted = queued.next();
            if wanted.is_none() && a <= -p.d_max_mps2 {
                // At d_max from here on: the rest in closed form.
                let dm = p.d_max_mps2;
                let disc = v * v - 2.0 * dm * d;
                return if disc <= 0.0 {
                    f64::INFINITY
                } else {
                    t + (v - disc.sqrt()) / dm
                };
            }
            let wanted = wanted.unwrap_or(-p.d_max_mps2);
            a = wanted
                .clamp(a - step_da, a + step_da)
                .clamp(-p.d_max_mps2, p.a_max_mps2);
            let v_next = (v + a * dt).max(0.0);
            let covered = 0.5 * (v + v_next) * dt;
            if covered >= d {
                return t + dt * d / covered;
            }
            d -= covered;
            v = v_next;
            t += dt;
        }
        f64::INFINITY
    }

    /// Whether, now and `LOOKAHEAD_S` from now (the car keeping its acceleration until
    /// then), the car either can stop before the line at d_max or, being `after_s`
    /// from now and `t_line_s` from the line at its speed and acceleration, meets
    /// `in_time`.
    fn stoppable_or(&self, d_m: f64, s: &Sensed, in_time: impl Fn(f64, f64) -> bool) -> bool {
        let p = &self.params;
        let safe = |after_s: f64, d: f64, v: f64, a: f64| {
            d <= 0.0 || can_stop_before(d, v, a, p) || in_time(time_to_cover_s(d, v, a), after_s)
        };
        let (v, a) = (s.speed_mps, s.accel_mps2);
        let t = LOOKAHEAD_S;
        let v_then = (v + a * t).max(0.0);
        let d_then = d_m - 0.5 * (v + v_then) * t;
        safe(0.0, d_m, v, a) && safe(t, d_then, v_then, a)
    }
}

/// Time (s) to cover `d_m` from `v_mps` keeping the acceleration (none if braking:
/// a car that brakes could stop instead); infinite for a car at rest.
pub fn time_to_cover_s(d_m: f64, v_mps: f64, a_mps2: f64) -> f64 {
    let a = a_mps2.max(0.0);
    if a <= 0.0 {
        return if v_mps > 0.0 {
            d_m / v_mps
        } else {
            f64::INFINITY
        };
    }
    (-v_mps + (v_mps * v_mps + 2.0 * a * d_m).sqrt()) / a
}

/// Whether what the camera sees now is not what `spat` announces for now (a step
/// either side forgiven: the camera reads the head at the tick, a transition may
/// fall between).
pub fn contradicts(spat: &Spat, seen: Option<PhaseState>, now_s: f64, step_s: f64) -> bool {
    let Some(seen) = seen else {
        return false;
    };
    let announced = |t: f64| {
        spat.events
            .iter()
            .find(|e| e.start_s <= t && t < e.min_end_s)
            .and_then(|e| PhaseState::from_code(e.state))
    };
    [now_s - step_s, now_s, now_s + step_s]
        .into_iter()
        .all(|t| announced(t) != Some(seen))
}

/// Whether braking at d_max, after the actuator delay and a ramp at the jerk bound
/// from the acceleration now, stops the car's front before the line `d_m` ahead.
pub fn can_stop_before(d_m: f64, v_mps: f64, a_mps2: f64, p: &VehicleParams) -> bool {
    stopping_distance_m(v_mps, a_mps2, p) < d_m
}

/// Distance to a standstill: `actuator_delay_s` at the acceleration now, then the
/// acceleration falling at `jerk_max` to `-d_max`, then `d_max` to the end.
pub fn stopping_distance_m(v_mps: f64, a_mps2: f64, p: &VehicleParams) -> f64 {
    let (j, d_max) = (p.jerk_max_mps3, p.d_max_mps2);
    let t_d = p.actuator_delay_s;
    let v1 = (v_mps + a_mps2 * t_d).max(0.0);
    let x1 = v_mps * t_d + 0.5 * a_mps2 * t_d * t_d;
    if v1 <= 0.0 {
        return x1.max(0.0);
    }
    // The ramp: a(t) = a - j t, v(t) = v1 + a t - j t^2 / 2, until a = -d_max or v = 0.
    let t_ramp = (a_mps2 + d_max) / j;
    let t_zero = (a_mps2 + (a_mps2 * a_mps2 + 2.0 * j * v1).sqrt()) / j;
    let t = t_ramp.min(t_zero);
    let x2 = v1 * t + 0.5 * a_mps2 * t * t - j * t * t * t / 6.0;
    let v2 = (v1 + a_mps2 * t - 0.5 * j * t * t).max(0.0);
    x1 + x2 + v2 * v2 / (2.0 * d_max)
}

#[cfg(test)]
mod tests;
