//! What drives each car (issue 16): an automated car, a connected car a human drives,
//! or a legacy car with no radio; a flow's shares of each; and what the human drivers
//! are like (`[human]`, `crate::driver`).

use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::driver::{HumanParams, Model};
use crate::input::{Bound, Checker};

/// The kinds of vehicle of a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VehicleKind {
    /// Connected and automated: the run's policy drives it (Ego-EAD or Coop-EAD).
    #[default]
    Cav,
    /// Connected, human-driven: it sends BSMs and hears SPaT and MAP, but a human
    /// drives it, by the `[human]` model, and takes no advice from the RSU.
    Cv,
    /// Legacy: no radio at all; a human drives it. Others see it only with their
    /// sensors.
    Hv,
}

impl VehicleKind {
    pub const ALL: [VehicleKind; 3] = [VehicleKind::Cav, VehicleKind::Cv, VehicleKind::Hv];

    pub fn name(self) -> &'static str {
        match self {
            VehicleKind::Cav => "cav",
            VehicleKind::Cv => "cv",
            VehicleKind::Hv => "hv",
        }
    }

    pub fn is_cav(&self) -> bool {
        *self == VehicleKind::Cav
    }

    /// Whether it sends BSMs and hears the RSU.
    pub fn has_radio(self) -> bool {
        self != VehicleKind::Hv
    }
}

/// A flow's shares of each kind of vehicle, adding up to 1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct KindShares {
    pub cav: f64,
    pub cv: f64,
    pub hv: f64,
}

impl Default for KindShares {
    fn default() -> Self {
        Self {
            cav: 1.0,
            cv: 0.0,
            hv: 0.0,
        }
    }
}

impl KindShares {
    pub fn all_cav(&self) -> bool {
        *self == Self::default()
    }

    /// These shares with `cav` of the cars automated (clamped to [0, 1]); the humans
    /// keep this flow's ratio of `cv` to `hv`, and are all `hv` when it had none (a
    /// penetration rate: the cars that are not automated are legacy unless the flow
    /// says otherwise).
    pub fn with_cav_share(&self, cav: f64) -> KindShares {
        let cav = cav.clamp(0.0, 1.0);
        let humans = self.cv + self.hv;
        let cv_of_humans = if humans > 0.0 { self.cv / humans } else { 0.0 };
        let cv = (1.0 - cav) * cv_of_humans;
        KindShares {
            cav,
            cv,
            hv: 1.0 - cav - cv,
        }
    }

    /// The kind of a car for a uniform draw `u` in [0, 1): the shares side by side,
    /// cav first.
    pub fn pick(&self, u: f64) -> VehicleKind {
        if u < self.cav {
            VehicleKind::Cav
        } else if u < self.cav + self.cv {
            VehicleKind::Cv
        } else {
            VehicleKind::Hv
        }
    }
}

/// `kinds = { cav = 0.4, cv = 0.2, hv = 0.4 }` as written; a kind left out is 0.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawShares {
    #[serde(default)]
    cav: Option<Spanned<f64>>,
    #[serde(default)]
    cv: Option<Spanned<f64>>,
    #[serde(default)]
    hv: Option<Spanned<f64>>,
}

/// `[human]` as written: a model and any of its parameters.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawHuman {
    #[serde(default)]
    model: Option<Model>,
    #[serde(default)]
    speed_factor: Option<Spanned<f64>>,
    #[serde(default)]
    accel_mps2: Option<Spanned<f64>>,
    #[serde(default)]
    decel_mps2: Option<Spanned<f64>>,
    #[serde(default)]
    headway_s: Option<Spanned<f64>>,
    #[serde(default)]
    min_gap_m: Option<Spanned<f64>>,
    #[serde(default)]
    delta: Option<Spanned<f64>>,
    #[serde(default)]
    sigma: Option<Spanned<f64>>,
    #[serde(default)]
    reaction_s: Option<Spanned<f64>>,
}

/// The most a human keeps above the limit, as a share (SUMO's speedFactor of 2 is
/// already a reckless driver).
const MAX_SPEED_FACTOR: f64 = 2.0;
/// Longer reactions than this are no driver's (Green 2000 puts braking reaction times
/// at 0.7-1.5 s).
const MAX_REACTION_S: f64 = 3.0;

impl Checker<'_> {
    /// `[human]`: the model's published defaults (`HumanParams::IDM_CITY` or
    /// `KRAUSS_SUMO`) with what the file sets.
    pub(super) fn human(&mut self, raw: Option<&RawHuman>) -> HumanParams {
        let Some(r) = raw else {
            return HumanParams::default();
        };
        let mut p = match r.model {
            Some(Model::Krauss) => HumanParams::KRAUSS_SUMO,
            Some(Model::Idm) | None => HumanParams::IDM_CITY,
        };
        use Bound::{NonNegative, Positive};
        let fields: [(&str, &Option<Spanned<f64>>, Bound, &mut f64); 8] = [
            (
                "speed_factor",
                &r.speed_factor,
                Positive,
                &mut p.speed_factor,
            ),
            ("accel_mps2", &r.accel_mps2, Positive, &mut p.accel_mps2),
            ("decel_mps2", &r.decel_mps2, Positive, &mut p.decel_mps2),
            ("headway_s", &r.headway_s, NonNegative, &mut p.headway_s),
            ("min_gap_m", &r.min_gap_m, NonNegative, &mut p.min_gap_m),
            ("delta", &r.delta, Positive, &mut p.delta),
            ("sigma", &r.sigma, NonNegative, &mut p.sigma),
            ("reaction_s", &r.reaction_s, NonNegative, &mut p.reaction_s),
        ];
        let mut capped: Vec<(String, &Spanned<f64>, f64)> = Vec::new();
        for (name, value, bound, slot) in fields {
            let Some(v) = value else {
                continue;
            };
            let key = format!("human.{name}");
            if self.check(&key, v, bound) {
                *slot = *v.get_ref();
                let cap = match name {
                    "speed_factor" => Some(MAX_SPEED_FACTOR),
                    "sigma" => Some(1.0),
                    "reaction_s" => Some(MAX_REACTION_S),
                    _ => None,
                };
                if let Some(cap) = cap {
                    capped.push((key, v, cap));
                }
            }
        }
        for (key, v, cap) in capped {
            if *v.get_ref() > cap {
                let message = format!("{} is above the largest accepted, {cap}", v.get_ref());
                self.fail(Some(v.span()), &key, message);
            }
        }
        p
    }

    /// A flow's `kinds`, checked: each share in [0, 1], adding up to 1.
    pub(super) fn kind_shares(&mut self, raw: Option<&RawShares>, key: &str) -> KindShares {
        let Some(r) = raw else {
            return KindShares::default();
        };
        let mut shares = KindShares {
            cav: 0.0,
            cv: 0.0,
            hv: 0.0,
        };
        let mut first: Option<&Spanned<f64>> = None;
        let mut ok = true;
        let fields: [(&str, &Option<Spanned<f64>>, &mut f64); 3] = [
            ("cav", &r.cav, &mut shares.cav),
            ("cv", &r.cv, &mut shares.cv),
            ("hv", &r.hv, &mut shares.hv),
        ];
        for (name, value, slot) in fields {
            let Some(v) = value else {
                continue;
            };
            first.get_or_insert(v);
            let k = format!("{key}.{name}");
            if !self.check(&k, v, Bound::NonNegative) {
                ok = false;
            } else if *v.get_ref() > 1.0 {
                self.fail(
                    Some(v.span()),
                    &k,
                    format!("{} is a share: at most 1", v.get_ref()),
                );
                ok = false;
            } else {
                *slot = *v.get_ref();
            }
        }
        let sum = shares.cav + shares.cv + shares.hv;
        match first {
            None => {
                self.fail(
                    None,
                    key,
                    "give the share of at least one of cav, cv, hv".into(),
                );
            }
            Some(v) if ok && (sum - 1.0).abs() > 1e-9 => {
                let message = format!(
                    "cav + cv + hv = {sum}: the shares must add up to 1 (a kind left out is 0)"
                );
                self.fail(Some(v.span()), key, message);
            }
            _ => {}
        }
        shares
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fleet::{CavShareError, Fleet};

    #[test]
    fn shares_pick_kinds_side_by_side() {
        let s = KindShares {
            cav: 0.4,
            cv: 0.2,
            hv: 0.4,
        };
        assert_eq!(s.pick(0.0), VehicleKind::Cav);
        assert_eq!(s.pick(0.399), VehicleKind::Cav);
        assert_eq!(s.pick(0.4), VehicleKind::Cv);
        assert_eq!(s.pick(0.61), VehicleKind::Hv);
        assert_eq!(s.pick(0.999), VehicleKind::Hv);
        assert!(KindShares::default().all_cav() && !s.all_cav());
        assert!(VehicleKind::Cv.has_radio() && !VehicleKind::Hv.has_radio());
    }

    /// A penetration rate keeps the flow's ratio of connected to legacy humans, and makes
    /// every human legacy when the flow had none; a fleet without flows has no share.
    #[test]
    fn a_cav_share_sets_every_flows_kinds() {
        let mixed = KindShares {
            cav: 0.4,
            cv: 0.2,
            hv: 0.4,
        };
        let half = mixed.with_cav_share(0.7);
        assert!((half.cav - 0.7).abs() < 1e-12);
        assert!((half.cv - 0.1).abs() < 1e-12 && (half.hv - 0.2).abs() < 1e-12);
        let legacy = KindShares::default().with_cav_share(0.25);
        assert_eq!((legacy.cav, legacy.cv, legacy.hv), (0.25, 0.0, 0.75));
        assert!(KindShares::default().with_cav_share(1.0).all_cav());

        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../fleets/arterial.toml"
        ))
        .unwrap();
        let mut fleet = Fleet::from_toml_str(&text, "arterial.toml").unwrap();
        assert!(fleet.is_corridor());
        fleet.set_cav_share(0.5).unwrap();
        assert!(
            fleet
                .flows
                .iter()
                .all(|f| f.kinds.cav == 0.5 && f.kinds.hv == 0.5)
        );
        let kinds: Vec<VehicleKind> = fleet.released(3).cars.iter().map(|c| c.kind).collect();
        let cavs = kinds.iter().filter(|k| k.is_cav()).count();
        assert!(
            cavs > kinds.len() / 3 && cavs < 2 * kinds.len() / 3,
            "{cavs} of {}",
            kinds.len()
        );
        assert_eq!(
            Fleet::paper().set_cav_share(0.5),
            Err(CavShareError::NoFlow)
        );
        assert!(!Fleet::paper().is_corridor());
        let mut f = Fleet::paper();
        assert_eq!(f.set_cav_share(1.5), Err(CavShareError::NotAShare(1.5)));
    }
}
