//! Human driver models (issue 16), as pure functions of what a driver perceives: its
//! own speed, the gap to the car ahead and that car's speed, the distance to the stop
//! line and the signal head it sees. Each returns the acceleration the driver asks
//! for; the vehicle process is the shell that feeds them (`vehicle::human`).
//!
//! - **IDM**, the Intelligent Driver Model: M. Treiber, A. Hennecke, D. Helbing,
//!   "Congested traffic states in empirical observations and microscopic
//!   simulations", Phys. Rev. E 62 (2000) 1805-1824, Eq. (2)-(3). Default parameters:
//!   the city-traffic column of Treiber and Kesting, *Traffic Flow Dynamics* (Springer
//!   2013), Table 11.2 (T = 1.0 s, s0 = 2 m, a = 1.0 m/s^2, b = 1.5 m/s^2, delta = 4).
//! - **Krauss**: S. Krauss, "Microscopic modeling of traffic flow: investigation of
//!   collision free vehicle dynamics", DLR report 98-08 (1998), Eq. (2.26), the safe
//!   speed, with the random "dawdling" SUMO applies (`sigma`): SUMO's documentation,
//!   "Car-Following-Models, Krauss". SUMO's defaults: accel 2.6 m/s^2, decel 4.5 m/s^2,
//!   sigma 0.5, tau 1.0 s, minGap 2.5 m.
//! - **Stop or go at yellow**: D. Gazis, R. Herman, A. Maradudin, "The problem of the
//!   amber signal light in traffic flow", Operations Research 8 (1960) 112-132: a
//!   driver stops if the stopping distance at a comfortable deceleration, after the
//!   reaction time, fits before the line; otherwise it goes on.

use serde::{Deserialize, Serialize};

/// Which car-following model a human driver follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    Idm,
    Krauss,
}

/// What a human driver is like (the fleet file's `[human]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HumanParams {
    pub model: Model,
    /// Desired speed as a share of the speed limit (SUMO's `speedFactor`).
    pub speed_factor: f64,
    /// Maximum (IDM: desired) acceleration, m/s^2.
    pub accel_mps2: f64,
    /// Comfortable deceleration, m/s^2 (positive).
    pub decel_mps2: f64,
    /// Desired time headway (IDM `T`, Krauss `tau`), s.
    pub headway_s: f64,
    /// Gap kept when standing (IDM `s0`, SUMO `minGap`), m.
    pub min_gap_m: f64,
    /// IDM's acceleration exponent.
    pub delta: f64,
    /// Krauss's driver imperfection, 0..1 (SUMO `sigma`).
    pub sigma: f64,
    /// Time from what the driver sees to what the pedals do, s.
    pub reaction_s: f64,
}

impl HumanParams {
    /// Treiber and Kesting's city driver (IDM).
    pub const IDM_CITY: HumanParams = HumanParams {
        model: Model::Idm,
        speed_factor: 1.0,
        accel_mps2: 1.0,
        decel_mps2: 1.5,
        headway_s: 1.0,
        min_gap_m: 2.0,
        delta: 4.0,
        sigma: 0.0,
        reaction_s: 0.0,
    };

    /// SUMO's default passenger car driver (Krauss).
    pub const KRAUSS_SUMO: HumanParams = HumanParams {
        model: Model::Krauss,
        speed_factor: 1.0,
        accel_mps2: 2.6,
        decel_mps2: 4.5,
        headway_s: 1.0,
        min_gap_m: 2.5,
        delta: 4.0,
        sigma: 0.5,
        reaction_s: 0.0,
    };
}

impl Default for HumanParams {
    fn default() -> Self {
        Self::IDM_CITY
    }
}

/// What is ahead of the driver that it must not run into: a car (gap from our front
/// to its rear, its speed), or a stop line it means to stop at (a standing obstacle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    pub gap_m: f64,
    pub speed_mps: f64,
}

/// IDM's acceleration at speed `v_mps` with desired speed `v0_mps`, behind `ahead`
/// (None: a free road). Eq. (2)-(3) of Treiber et al. 2000; the interaction term is
/// kept from going negative, as in Treiber and Kesting's book (Eq. 11.5).
pub fn idm_accel(p: &HumanParams, v_mps: f64, v0_mps: f64, ahead: Option<Obstacle>) -> f64 {
    let free = 1.0 - (v_mps / v0_mps.max(1e-6)).powf(p.delta);
    let Some(o) = ahead else {
        return p.accel_mps2 * free;
    };
    let approach = v_mps - o.speed_mps;
    let s_star = p.min_gap_m
        + (v_mps * p.headway_s + v_mps * approach / (2.0 * (p.accel_mps2 * p.decel_mps2).sqrt()))
            .max(0.0);
    let s = o.gap_m.max(0.01);
    p.accel_mps2 * (free - (s_star / s).powi(2))
}

/// Krauss's safe speed behind `o` (Krauss 1998, Eq. 2.26): the speed from which the
/// driver, reacting after `headway_s` and braking at `decel_mps2`, stops behind a
/// leader braking as hard. The gap is net of `min_gap_m`.
pub fn krauss_safe_speed(p: &HumanParams, v_mps: f64, o: Obstacle) -> f64 {
    let g = o.gap_m - p.min_gap_m;
    let v_l = o.speed_mps;
    v_l + (g - v_l * p.headway_s) / ((v_mps + v_l) / (2.0 * p.decel_mps2) + p.headway_s)
}

/// Krauss's acceleration over one step of `dt_s`: the desired speed is the least of
/// the desired free speed, what the acceleration reaches in a step and the safe speed;
/// dawdling then takes up to `sigma * accel * dt` off it, by `uniform01` (a draw in
/// [0, 1) from the run's seed). Never below standstill.
pub fn krauss_accel(
    p: &HumanParams,
    v_mps: f64,
    v0_mps: f64,
    ahead: Option<Obstacle>,
    dt_s: f64,
    uniform01: f64,
) -> f64 {
    let safe = ahead.map_or(f64::INFINITY, |o| krauss_safe_speed(p, v_mps, o));
    let desired = v0_mps.min(v_mps + p.accel_mps2 * dt_s).min(safe);
    let dawdled = (desired - p.sigma * p.accel_mps2 * dt_s * uniform01).max(0.0);
    (dawdled - v_mps) / dt_s
}

/// What the driver does about the signal ahead.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SignalDecision {
    /// Treat the stop line as a standing car.
    Stop,
    Go,
}

/// Gazis-Herman-Maradudin at yellow: stop when the distance the driver needs to stop,
/// `v * reaction + v^2 / (2 * decel)`, fits in `to_line_m`; else go on. At red the
/// driver stops (a human that cannot stop in time runs the red: the referee counts
/// it); at green it goes.
pub fn at_signal(
    p: &HumanParams,
    v_mps: f64,
    to_line_m: f64,
    red: bool,
    yellow: bool,
) -> SignalDecision {
    if !red && !yellow {
        return SignalDecision::Go;
    }
    let stopping_m = v_mps * p.reaction_s + v_mps * v_mps / (2.0 * p.decel_mps2);
    if red || stopping_m <= to_line_m {
        SignalDecision::Stop
    } else {
        SignalDecision::Go
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CITY: HumanParams = HumanParams::IDM_CITY;

    /// On a free road IDM accelerates at `a` from standstill and not at all at v0.
    #[test]
    fn idm_on_a_free_road() {
        assert_eq!(idm_accel(&CITY, 0.0, 15.0, None), 1.0);
        assert!(idm_accel(&CITY, 15.0, 15.0, None).abs() < 1e-12);
        assert!(idm_accel(&CITY, 16.0, 15.0, None) < 0.0);
    }

    /// In a steady queue at speed v the IDM equilibrium gap is
    /// (s0 + v T) / sqrt(1 - (v/v0)^delta) (Treiber-Kesting Eq. 11.9): there the
    /// acceleration is zero, closer it brakes, further it speeds up.
    #[test]
    fn idm_holds_its_equilibrium_gap() {
        let (v, v0) = (10.0, 15.0);
        let s_e = (CITY.min_gap_m + v * CITY.headway_s) / (1.0 - (v / v0).powi(4)).sqrt();
        let at = |gap_m| {
            idm_accel(
                &CITY,
                v,
                v0,
                Some(Obstacle {
                    gap_m,
                    speed_mps: v,
                }),
            )
        };
        assert!(at(s_e).abs() < 1e-9, "{}", at(s_e));
        assert!(at(0.9 * s_e) < 0.0 && at(1.1 * s_e) > 0.0);
        // Standing behind a standing car at s0: no creeping forward.
        let standing = idm_accel(
            &CITY,
            0.0,
            v0,
            Some(Obstacle {
                gap_m: CITY.min_gap_m,
                speed_mps: 0.0,
            }),
        );
        assert!(standing <= 0.0);
    }

    /// Approaching a standing queue, IDM brakes harder the faster it closes in, and
    /// beyond b when the situation is critical (the model's intelligent braking).
    #[test]
    fn idm_brakes_for_a_standing_car() {
        let ahead = |gap_m| {
            Some(Obstacle {
                gap_m,
                speed_mps: 0.0,
            })
        };
        let far = idm_accel(&CITY, 13.0, 15.0, ahead(200.0));
        let near = idm_accel(&CITY, 13.0, 15.0, ahead(40.0));
        let critical = idm_accel(&CITY, 13.0, 15.0, ahead(15.0));
        assert!(far > near && near > critical);
        assert!(critical < -CITY.decel_mps2);
    }

    /// Krauss's safe speed: the leader's speed when the gap is exactly the distance
    /// covered at it in tau (plus minGap); with sigma 0 the desired speed is the least
    /// of v0, v + a dt and the safe speed.
    #[test]
    fn krauss_safe_speed_and_step() {
        let p = HumanParams {
            sigma: 0.0,
            ..HumanParams::KRAUSS_SUMO
        };
        let v_l = 10.0;
        let o = Obstacle {
            gap_m: p.min_gap_m + v_l * p.headway_s,
            speed_mps: v_l,
        };
        assert!((krauss_safe_speed(&p, 12.0, o) - v_l).abs() < 1e-12);
        let dt = 0.1;
        // Free road: accelerate at a, then hold v0.
        assert!((krauss_accel(&p, 5.0, 13.0, None, dt, 0.7) - p.accel_mps2).abs() < 1e-9);
        assert!(krauss_accel(&p, 13.0, 13.0, None, dt, 0.7).abs() < 1e-9);
        // Behind the leader at the safe gap, from 12 m/s: down to its speed in a step.
        assert!((krauss_accel(&p, 12.0, 13.0, Some(o), dt, 0.0) - (v_l - 12.0) / dt).abs() < 1e-9);
    }

    /// Dawdling takes at most sigma * a * dt off the desired speed, never below 0.
    #[test]
    fn krauss_dawdles_by_sigma() {
        let p = HumanParams::KRAUSS_SUMO;
        let dt = 0.1;
        let calm = krauss_accel(&p, 10.0, 10.0, None, dt, 0.0);
        let worst = krauss_accel(&p, 10.0, 10.0, None, dt, 0.999_999);
        assert!(calm.abs() < 1e-9);
        assert!((worst + p.sigma * p.accel_mps2).abs() < 1e-5, "{worst}");
        assert_eq!(
            krauss_accel(
                &p,
                0.0,
                10.0,
                Some(Obstacle {
                    gap_m: 0.5,
                    speed_mps: 0.0
                }),
                dt,
                0.5
            ),
            0.0
        );
    }

    /// GHM at yellow: stop when the stopping distance fits, go when it does not; red
    /// always stops and green always goes.
    #[test]
    fn yellow_stop_or_go() {
        let p = HumanParams {
            reaction_s: 1.0,
            ..CITY
        };
        // 12 m/s: 12 m of reaction plus 144 / 3 = 48 m of braking = 60 m.
        assert_eq!(at_signal(&p, 12.0, 61.0, false, true), SignalDecision::Stop);
        assert_eq!(at_signal(&p, 12.0, 59.0, false, true), SignalDecision::Go);
        assert_eq!(at_signal(&p, 12.0, 5.0, true, false), SignalDecision::Stop);
        assert_eq!(at_signal(&p, 12.0, 5.0, false, false), SignalDecision::Go);
    }
}
