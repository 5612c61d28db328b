//! A human at the wheel of a `cv` or `hv` car (issue 16): the shell that feeds
//! `shared::driver`'s models what a driver perceives, as its eyes would. The radar's
//! gap and closing speed stand for what the driver sees of the car ahead, the
//! camera's `signal_seen` for the signal head it sees (within
//! `shared::msg::SIGNAL_CAMERA_RANGE_M`), and the stop line ahead comes from the map a
//! driver knows. It takes no advice: no SPaT timing, no plan. What it saw reaches the
//! pedals `reaction_s` later.

use shared::driver::{self, HumanParams, Model, Obstacle, SignalDecision};
use shared::fleet::VehicleParams;
use shared::msg::{Command, Mode, ModeReason, Sensed};
use shared::rng::{counter_hash, unit_f64};
use shared::signal::PhaseState;

/// A driver stops this far before the stop line (its front bumper), m.
const STOP_SHORT_M: f64 = 1.0;
/// Salt of the Krauss dawdling draws.
const DAWDLE_STREAM: u64 = 0x6461_776c; // "dawl"

/// What the driver perceives in one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Seen {
    speed_mps: f64,
    ahead: Option<Obstacle>,
    signal: Option<PhaseState>,
    to_line_m: f64,
}

/// A human driver.
pub struct HumanDriver {
    p: HumanParams,
    limits: VehicleParams,
    v0_mps: f64,
    step_s: f64,
    id: u32,
    seed: u64,
    stop_line_m: f64,
    /// What it saw over the last `reaction_s` (a ring of `delay_ticks + 1`,
    /// allocated once).
    seen: Vec<Seen>,
    delay_ticks: usize,
    next: usize,
    /// At yellow the driver decides once, and keeps to it while the yellow lasts.
    yellow_decision: Option<SignalDecision>,
}

impl HumanDriver {
    pub fn new(
        p: HumanParams,
        limits: VehicleParams,
        speed_limit_mps: f64,
        step_s: f64,
        id: u32,
        seed: u64,
        first_stop_line_m: f64,
    ) -> Self {
        let delay_ticks = (p.reaction_s / step_s).round() as usize;
        Self {
            v0_mps: speed_limit_mps * p.speed_factor,
            p,
            limits,
            step_s,
            id,
            seed,
            stop_line_m: first_stop_line_m,
            seen: Vec::with_capacity(delay_ticks + 1),
            delay_ticks,
            next: 0,
            yellow_decision: None,
        }
    }

    /// The next stop line is ahead (an arterial's next intersection).
    pub fn new_approach(&mut self, stop_line_m: f64) {
        self.stop_line_m = stop_line_m;
        self.yellow_decision = None;
    }

    /// What the driver does this tick.
    pub fn step(&mut self, s: &Sensed) -> Command {
        let now = Seen {
            speed_mps: s.speed_mps,
            ahead: (s.has_lead == 1 && s.gap_m.is_finite()).then(|| Obstacle {
                gap_m: s.gap_m,
                speed_mps: (s.speed_mps + s.rel_speed_mps).max(0.0),
            }),
            signal: PhaseState::from_code(s.signal_seen),
            to_line_m: self.stop_line_m - s.x_front_m,
        };
        let seen = self.react(now);
        let ahead = self.obstacle(&seen);
        let accel = match self.p.model {
            Model::Idm => driver::idm_accel(&self.p, seen.speed_mps, self.v0_mps, ahead),
            Model::Krauss => {
                let u = unit_f64(counter_hash(&[
                    self.seed,
                    u64::from(self.id),
                    s.k,
                    DAWDLE_STREAM,
                ]));
                driver::krauss_accel(&self.p, s.speed_mps, self.v0_mps, ahead, self.step_s, u)
            }
        };
        Command {
            k: s.k,
            id: s.id,
            target_lane: s.lane,
            mode: Mode::Human as u8,
            reason: ModeReason::Nominal as u8,
            _pad: 0,
            accel_mps2: accel.clamp(-self.limits.d_max_mps2, self.limits.a_max_mps2),
            planned_arrival_s: f64::NAN,
        }
    }

    /// What the driver saw `reaction_s` ago (now, without a reaction time).
    fn react(&mut self, now: Seen) -> Seen {
        let cap = self.delay_ticks + 1;
        if cap == 1 {
            return now;
        }
        if self.seen.len() < cap {
            self.seen.push(now);
            return self.seen[0];
        }
        self.seen[self.next] = now;
        self.next = (self.next + 1) % cap;
        self.seen[self.next]
    }

    /// The nearer of the car ahead and, when the driver means to stop, the stop line
    /// (a standing obstacle `STOP_SHORT_M` before it).
    fn obstacle(&mut self, seen: &Seen) -> Option<Obstacle> {
        let line = (seen.to_line_m > 0.0 && self.stops(seen)).then_some(Obstacle {
            gap_m: seen.to_line_m - STOP_SHORT_M,
            speed_mps: 0.0,
        });
        match (seen.ahead, line) {
            (Some(a), Some(l)) => Some(if a.gap_m <= l.gap_m { a } else { l }),
            (a, l) => a.or(l),
        }
    }

    /// Whether the driver stops for the signal it sees.
    fn stops(&mut self, seen: &Seen) -> bool {
        let (red, yellow) = match seen.signal {
            Some(PhaseState::Red) => (true, false),
            Some(PhaseState::Yellow) => (false, true),
            Some(PhaseState::Green) | None => {
                self.yellow_decision = None;
                return false;
            }
        };
        let decision = match self.yellow_decision {
            // Decided at yellow: kept while it lasts. At red the line is a standing
            // obstacle again, whatever was decided: the driver brakes for it as hard
            // as the car can, and crosses only if it cannot stop (as SUMO's drivers
            // do; keeping a yellow "go" through the red, 58 of 222 IDM city drivers
            // ran reds on the example arterial that SUMO's stopped for, and the
            // cross-check against SUMO failed).
            Some(d) if yellow => d,
            _ => {
                let d = driver::at_signal(
                    &self.p,
                    seen.speed_mps,
                    seen.to_line_m - STOP_SHORT_M,
                    red,
                    yellow,
                );
                if yellow {
                    self.yellow_decision = Some(d);
                }
                d
            }
        };
        decision == SignalDecision::Stop
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensed(k: u64, x: f64, v: f64, signal: Option<PhaseState>) -> Sensed {
        Sensed {
            k,
            id: 7,
            x_front_m: x,
            speed_mps: v,
            gap_m: f64::NAN,
            rel_speed_mps: f64::NAN,
            lead_accel_mps2: f64::NAN,
            signal_seen: signal.map_or(0, PhaseState::code),
            ..Sensed::default()
        }
    }

    fn driver(p: HumanParams) -> HumanDriver {
        HumanDriver::new(p, VehicleParams::default(), 13.89, 0.1, 7, 1, 0.0)
    }

    /// At red the driver brakes for the line as for a standing car; at green it
    /// drives on; a car ahead closer than the line is what it brakes for.
    #[test]
    fn a_driver_stops_at_red_and_follows_the_car_ahead() {
        let mut d = driver(HumanParams::IDM_CITY);
        let free = d
            .step(&sensed(0, -60.0, 12.0, Some(PhaseState::Green)))
            .accel_mps2;
        let red = d
            .step(&sensed(1, -60.0, 12.0, Some(PhaseState::Red)))
            .accel_mps2;
        assert!(free > 0.0 && red < 0.0, "{free} {red}");
        assert_eq!(
            d.step(&sensed(2, -60.0, 12.0, Some(PhaseState::Red))).mode,
            Mode::Human as u8
        );
        let mut behind = sensed(3, -60.0, 12.0, Some(PhaseState::Green));
        behind.has_lead = 1;
        behind.gap_m = 8.0;
        behind.rel_speed_mps = -12.0;
        assert_eq!(
            d.step(&behind).accel_mps2,
            -VehicleParams::default().d_max_mps2
        );
    }

    /// At yellow the driver decides once: too close to stop, it goes on; at red it
    /// brakes for the line whatever it decided (and crosses only if it cannot stop).
    #[test]
    fn a_driver_keeps_its_yellow_decision_until_red() {
        let mut d = driver(HumanParams::IDM_CITY);
        let go = d
            .step(&sensed(0, -20.0, 13.0, Some(PhaseState::Yellow)))
            .accel_mps2;
        let still = d
            .step(&sensed(1, -19.0, 13.0, Some(PhaseState::Yellow)))
            .accel_mps2;
        assert!(go > -0.5 && still > -0.5, "{go} {still}");
        let red = d
            .step(&sensed(2, -8.0, 13.0, Some(PhaseState::Red)))
            .accel_mps2;
        assert_eq!(red, -VehicleParams::default().d_max_mps2);
        let mut far = driver(HumanParams::IDM_CITY);
        assert!(
            far.step(&sensed(0, -95.0, 13.0, Some(PhaseState::Yellow)))
                .accel_mps2
                < 0.0
        );
    }

    /// With a reaction time the driver acts on what it saw that long ago.
    #[test]
    fn a_reaction_time_delays_what_the_driver_acts_on() {
        let p = HumanParams {
            reaction_s: 0.3,
            ..HumanParams::IDM_CITY
        };
        let mut d = driver(p);
        let green = |k| sensed(k, -60.0, 12.0, Some(PhaseState::Green));
        let red = |k| sensed(k, -60.0, 12.0, Some(PhaseState::Red));
        for k in 0..5 {
            assert!(d.step(&green(k)).accel_mps2 > 0.0);
        }
        // Red for three ticks: still the green it saw.
        for k in 5..8 {
            assert!(d.step(&red(k)).accel_mps2 > 0.0, "tick {k}");
        }
        assert!(d.step(&red(8)).accel_mps2 < 0.0);
    }

    /// Krauss dawdles by the run's seed: the same seed, the same commands.
    #[test]
    fn krauss_is_deterministic_in_the_seed() {
        let run = |seed| {
            let mut d = HumanDriver::new(
                HumanParams::KRAUSS_SUMO,
                VehicleParams::default(),
                13.89,
                0.1,
                7,
                seed,
                0.0,
            );
            (0..20)
                .map(|k| d.step(&sensed(k, -200.0, 10.0, None)).accel_mps2)
                .collect::<Vec<_>>()
        };
        assert_eq!(run(1), run(1));
        assert_ne!(run(1), run(2));
    }
}
