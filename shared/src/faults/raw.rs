//! The fault-plan file as written: private mirrors of the plan with spans, for
//! [`super::check`] to report errors at their place, and the same schema written back
//! (`toml::to_string(&plan)`).

use serde::{Deserialize, Serialize};
use toml::Spanned;

use super::*;

// ---------------------------------------------------------------------------------
// The file as written: private mirrors with spans, read and written.

pub(super) fn sp<T>(value: T) -> Spanned<T> {
    Spanned::new(0..0, value)
}

#[derive(Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPlan {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) range: Option<RawRange>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) latency: Option<RawLatency>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) loss: Option<RawLoss>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) burst: Option<RawBurst>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) class: Option<RawClasses>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) car: Option<Vec<Spanned<RawCar>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) scheduled: Option<Vec<Spanned<RawScheduled>>>,
}

#[derive(Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRange {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) v2v_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) v2i_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) cutoff_v2v_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) cutoff_v2i_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) path_loss_exponent: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) nakagami_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) m_steps: Option<Spanned<Vec<Spanned<RawMStep>>>>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMStep {
    pub(super) from_m: Spanned<f64>,
    pub(super) m: Spanned<f64>,
}

#[derive(Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLatency {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) fixed_ms: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) jitter: Option<Spanned<Jitter>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) jitter_ms: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLoss {
    pub(super) p: Spanned<f64>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawBurst {
    pub(super) p: Spanned<f64>,
    pub(super) r: Spanned<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) bad_loss: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) good_loss: Option<Spanned<f64>>,
}

#[derive(Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawClasses {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) bsm: Option<RawOverrides>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) spat: Option<RawOverrides>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) map: Option<RawOverrides>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) plan: Option<RawOverrides>,
}

#[derive(Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawOverrides {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) latency: Option<RawLatency>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) loss: Option<RawLoss>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) burst: Option<RawBurst>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCar {
    pub(super) id: Spanned<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) latency: Option<RawLatency>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) loss: Option<RawLoss>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) burst: Option<RawBurst>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawScheduled {
    pub(super) kind: Spanned<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) car: Option<Spanned<u32>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) sender: Option<Spanned<RawNode>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) receiver: Option<Spanned<RawNode>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) one_way: Option<Spanned<bool>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) class: Option<Spanned<MsgClass>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) bias_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) noise_m: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) from_s: Option<Spanned<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) to_s: Option<Spanned<f64>>,
}

/// An end of a link: a car id, or `"rsu"`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum RawNode {
    Car(u32),
    Rsu,
}

impl RawNode {
    pub(super) fn id(self) -> u32 {
        match self {
            RawNode::Car(id) => id,
            RawNode::Rsu => RSU_ID,
        }
    }

    pub(super) fn of(id: u32) -> RawNode {
        if id == RSU_ID {
            RawNode::Rsu
        } else {
            RawNode::Car(id)
        }
    }
}

impl Serialize for RawNode {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            RawNode::Car(id) => s.serialize_u32(*id),
            RawNode::Rsu => s.serialize_str("rsu"),
        }
    }
}

impl<'de> Deserialize<'de> for RawNode {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = RawNode;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a car id or \"rsu\"")
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<RawNode, E> {
                u32::try_from(v)
                    .ok()
                    .filter(|id| *id != RSU_ID)
                    .map(RawNode::Car)
                    .ok_or_else(|| E::custom(format!("expected a car id or \"rsu\", got {v}")))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<RawNode, E> {
                self.visit_i64(i64::try_from(v).unwrap_or(-1))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<RawNode, E> {
                if v == "rsu" {
                    Ok(RawNode::Rsu)
                } else {
                    Err(E::custom(format!(
                        "expected a car id or \"rsu\", got \"{v}\""
                    )))
                }
            }
        }
        d.deserialize_any(Visitor)
    }
}

// ---------------------------------------------------------------------------------
// Writing a plan back: the same schema as the input.

impl From<&Latency> for RawLatency {
    fn from(l: &Latency) -> Self {
        RawLatency {
            fixed_ms: Some(sp(l.fixed_ms)),
            jitter: (l.jitter != Jitter::None).then(|| sp(l.jitter)),
            jitter_ms: (l.jitter_ms != 0.0).then(|| sp(l.jitter_ms)),
        }
    }
}

impl From<&Burst> for RawBurst {
    fn from(b: &Burst) -> Self {
        RawBurst {
            p: sp(b.p),
            r: sp(b.r),
            bad_loss: Some(sp(b.bad_loss)),
            good_loss: Some(sp(b.good_loss)),
        }
    }
}

impl From<&Overrides> for RawOverrides {
    fn from(o: &Overrides) -> Self {
        let l = &o.latency;
        RawOverrides {
            latency: (!l.is_empty()).then(|| RawLatency {
                fixed_ms: l.fixed_ms.map(sp),
                jitter: l.jitter.map(sp),
                jitter_ms: l.jitter_ms.map(sp),
            }),
            loss: o.loss_p.map(|p| RawLoss { p: sp(p) }),
            burst: o.burst.as_ref().map(RawBurst::from),
        }
    }
}

impl From<FaultPlan> for RawPlan {
    fn from(plan: FaultPlan) -> Self {
        let r = &plan.range;
        let range = (*r != RangeModel::default()).then(|| RawRange {
            v2v_m: r.v2v_m.map(sp),
            v2i_m: r.v2i_m.map(sp),
            cutoff_v2v_m: r.cutoff_v2v_m.map(sp),
            cutoff_v2i_m: r.cutoff_v2i_m.map(sp),
            path_loss_exponent: Some(sp(r.path_loss_exponent)),
            nakagami_m: Some(sp(r.nakagami_m)),
            m_steps: (!r.m_steps.is_empty()).then(|| {
                sp(r.m_steps
                    .iter()
                    .map(|s| {
                        sp(RawMStep {
                            from_m: sp(s.from_m),
                            m: sp(s.m),
                        })
                    })
                    .collect())
            }),
        });
        let class_of = |c: MsgClass| {
            let o = &plan.classes[c as usize];
            (!o.is_empty()).then(|| RawOverrides::from(o))
        };
        let classes = RawClasses {
            bsm: class_of(MsgClass::Bsm),
            spat: class_of(MsgClass::Spat),
            map: class_of(MsgClass::Map),
            plan: class_of(MsgClass::Plan),
        };
        let any_class = plan.classes.iter().any(|o| !o.is_empty());
        let car: Vec<Spanned<RawCar>> = plan
            .cars
            .iter()
            .map(|c| {
                let o = RawOverrides::from(&c.overrides);
                sp(RawCar {
                    id: sp(c.id),
                    latency: o.latency,
                    loss: o.loss,
                    burst: o.burst,
                })
            })
            .collect();
        let scheduled: Vec<Spanned<RawScheduled>> = plan
            .scheduled
            .iter()
            .map(|s| {
                let mut raw = RawScheduled {
                    kind: sp(s.fault.kind().name().to_string()),
                    car: None,
                    sender: None,
                    receiver: None,
                    one_way: None,
                    class: s.class.map(sp),
                    bias_m: None,
                    noise_m: None,
                    from_s: Some(sp(s.from_s)),
                    to_s: s.to_s.map(sp),
                };
                match s.fault {
                    Fault::RadioSilent { car } => raw.car = Some(sp(car)),
                    Fault::Malformed { sender } if sender == RSU_ID => {
                        raw.sender = Some(sp(RawNode::Rsu))
                    }
                    Fault::Malformed { sender } => raw.car = Some(sp(sender)),
                    Fault::LinkDown {
                        sender,
                        receiver,
                        one_way,
                    } => {
                        raw.sender = Some(sp(RawNode::of(sender)));
                        raw.receiver = Some(sp(RawNode::of(receiver)));
                        raw.one_way = one_way.then(|| sp(true));
                    }
                    Fault::RsuDown | Fault::V2vDown => {}
                    Fault::GpsError {
                        car,
                        bias_m,
                        noise_m,
                    } => {
                        raw.car = Some(sp(car));
                        raw.bias_m = Some(sp(bias_m));
                        raw.noise_m = Some(sp(noise_m));
                    }
                }
                sp(raw)
            })
            .collect();
        RawPlan {
            range,
            latency: Some(RawLatency::from(&plan.latency)),
            loss: Some(RawLoss { p: sp(plan.loss_p) }),
            burst: plan.burst.as_ref().map(RawBurst::from),
            class: any_class.then_some(classes),
            car: (!car.is_empty()).then_some(car),
            scheduled: (!scheduled.is_empty()).then_some(scheduled),
        }
    }
}
