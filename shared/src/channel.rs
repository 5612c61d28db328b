//! The emulated DSRC channel, decided where a real radio decides: at each receiver.
//!
//! [`Channel::decide`] decides one reception from the run's [`FaultPlan`], its seed and
//! the reception's (sender, receiver, message class, sequence number, true distance,
//! send time). Every random draw is a counter-based hash of exactly those inputs (see
//! [`counter_hash`]), so a decision does not depend on scheduling, on the order in
//! which receivers decide, or on any global generator, and can be recomputed from a
//! recording. The one piece of state is the Gilbert-Elliott chain of each link
//! ([`LinkStates`]), which advances once per message of that link; replaying a link's
//! messages in sequence order recomputes it.
//!
//! Checks, in this order (the first that drops the message gives the reason):
//!
//! 1. **scheduled** faults active at the send time ([`DropReason::Scheduled`]);
//! 2. the **hard range cut-off** of V2V or V2I ([`DropReason::OutOfRange`]);
//! 3. **distance-dependent reception**, Nakagami-m fading on log-distance path loss
//!    ([`nakagami_reception_probability`], [`DropReason::Fading`]);
//! 4. the link's **Gilbert-Elliott** chain ([`DropReason::Burst`]);
//! 5. **independent loss** with probability `p` ([`DropReason::RandomLoss`]);
//! 6. **latency**: fixed part plus jitter, clamped at >= 0, quantised up to plant
//!    steps, at least one ([`latency_ticks`]).
//!
//! The Gilbert-Elliott chain advances for *every* message of its link, even one that
//! an earlier check already dropped, so the chain's state (and thus the burst pattern)
//! does not depend on range, fading or scheduled faults, only on the link's message
//! sequence. V2I is any reception whose sender or receiver is an RSU
//! ([`crate::msg::is_rsu`]); every other reception is V2V. Without a fault plan
//! ([`FaultPlan::ideal`]) every message is delivered after one 10 ms plant step.
//!
//! The format of fault plans and the models are documented in `fleets/faults/README.md`.

use serde::{Deserialize, Serialize};

pub use crate::faults::Reception;
use crate::faults::{FaultPlan, Jitter, Latency};
use crate::msg::MsgClass;
use crate::rng::{counter_hash, splitmix_at, standard_normal, unit_f64};

/// Why the channel dropped a message at a receiver. The discriminants are stable
/// (`reason as u8`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum DropReason {
    /// Beyond the hard cut-off of V2V or V2I range.
    OutOfRange = 0,
    /// Lost to distance-dependent reception (Nakagami-m fading).
    Fading = 1,
    /// Independent (Bernoulli) loss.
    RandomLoss = 2,
    /// Lost by the link's Gilbert-Elliott chain.
    Burst = 3,
    /// A scheduled fault was active: radio silent, link down, RSU down, all V2V down.
    Scheduled = 4,
    /// Not the channel: the receiver rejected the message as malformed (a sender
    /// not in the fleet, a value that is not finite or out of bounds), never acting
    /// on it (`shared::radio::check_bsm`).
    Malformed = 5,
}

impl DropReason {
    pub const ALL: [DropReason; 6] = [
        DropReason::OutOfRange,
        DropReason::Fading,
        DropReason::RandomLoss,
        DropReason::Burst,
        DropReason::Scheduled,
        DropReason::Malformed,
    ];

    /// The reason whose discriminant is `code`.
    pub fn from_u8(code: u8) -> Option<DropReason> {
        DropReason::ALL.get(code as usize).copied()
    }

    /// The snake_case name, as serialised.
    pub fn as_str(self) -> &'static str {
        match self {
            DropReason::OutOfRange => "out_of_range",
            DropReason::Fading => "fading",
            DropReason::RandomLoss => "random_loss",
            DropReason::Burst => "burst",
            DropReason::Scheduled => "scheduled",
            DropReason::Malformed => "malformed",
        }
    }
}

/// What the channel did with one message at one receiver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Outcome {
    /// Visible to the receiver `latency_ticks` (>= 1) after the tick it was sent in.
    Delivered {
        latency_ticks: u32,
    },
    Dropped(DropReason),
}

impl Outcome {
    pub fn is_delivered(&self) -> bool {
        matches!(self, Outcome::Delivered { .. })
    }
}

/// Latency in whole plant steps: quantised up, never zero (a message sent at tick k is
/// visible from k+1 at the earliest).
pub fn latency_ticks(latency_s: f64, step_s: f64) -> u32 {
    ((latency_s / step_s) - 1e-9).ceil().max(1.0) as u32
}

/// The per-link Gilbert-Elliott states of one receiver. A link is (sender, message
/// class) at this receiver; every link starts in the good state. Sized at start, so a
/// decision allocates nothing (a sender not given to [`LinkStates::new`] is added on
/// first use, which allocates once).
#[derive(Debug, Clone)]
pub struct LinkStates {
    /// Sorted, unique.
    senders: Vec<u32>,
    /// `bad[i][class as usize]` for `senders[i]`.
    bad: Vec<[bool; 4]>,
}

impl LinkStates {
    /// `senders`: every car id of the fleet and every RSU's (`crate::msg::rsu_id`).
    pub fn new(senders: &[u32]) -> Self {
        let mut senders = senders.to_vec();
        senders.sort_unstable();
        senders.dedup();
        let bad = vec![[false; 4]; senders.len()];
        Self { senders, bad }
    }

    /// Whether the chain of (sender, class) is in its bad state.
    pub fn is_bad(&self, sender: u32, class: MsgClass) -> bool {
        self.senders
            .binary_search(&sender)
            .is_ok_and(|i| self.bad[i][class as usize])
    }

    fn slot(&mut self, sender: u32) -> usize {
        match self.senders.binary_search(&sender) {
            Ok(i) => i,
            Err(i) => {
                self.senders.insert(i, sender);
                self.bad.insert(i, [false; 4]);
                i
            }
        }
    }

    /// Advances the chain of (sender, class) by one message and says whether that
    /// message is lost. As in Linux netem's `gemodel`: first the state transition
    /// (good to bad with `p`, bad to good with `r`), then the loss in the new state
    /// (`bad_loss` = netem's 1-h, `good_loss` = netem's 1-k).
    fn advance(
        &mut self,
        sender: u32,
        class: MsgClass,
        burst: &crate::faults::Burst,
        u_transition: f64,
        u_loss: f64,
    ) -> bool {
        let i = self.slot(sender);
        let bad = &mut self.bad[i][class as usize];
        *bad = if *bad {
            u_transition >= burst.r
        } else {
            u_transition < burst.p
        };
        u_loss
            < if *bad {
                burst.bad_loss
            } else {
                burst.good_loss
            }
    }
}

/// The channel of a run: the fault plan, the run's seed and the plant step, and the
/// RSU's own radio range (the scenario's, not a fault).
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    plan: FaultPlan,
    seed: u64,
    step_s: f64,
    /// Per RSU, by its intersection index (`crate::msg::rsu_index`): how far its
    /// radio reaches, if the scenario says.
    rsu_ranges_m: Vec<Option<f64>>,
}

/// Independent random streams of one reception (the last word hashed).
mod stream {
    pub const FADING: u64 = 1;
    pub const BURST_TRANSITION: u64 = 2;
    pub const BURST_LOSS: u64 = 3;
    pub const LOSS: u64 = 4;
    pub const JITTER_A: u64 = 5;
    pub const JITTER_B: u64 = 6;
}

impl Channel {
    pub fn new(plan: FaultPlan, seed: u64, step_s: f64) -> Self {
        Self {
            plan,
            seed,
            step_s,
            rsu_ranges_m: Vec::new(),
        }
    }

    /// The channel with each RSU's radio reaching its range (the fleet's
    /// `rsu_range_m` of each intersection, in fleet order): a V2I message over a
    /// longer distance is out of range, like one past the fault plan's
    /// `cutoff_v2i_m` (the shorter of the two cuts).
    pub fn with_rsu_ranges_m(mut self, ranges_m: impl IntoIterator<Item = Option<f64>>) -> Self {
        self.rsu_ranges_m = ranges_m.into_iter().collect();
        self
    }

    /// The radio range of the RSU at one end of V2I reception `rx`, if it has one.
    fn rsu_range_m(&self, rx: &Reception) -> Option<f64> {
        let rsu = crate::msg::rsu_index(rx.sender).or(crate::msg::rsu_index(rx.receiver))?;
        self.rsu_ranges_m.get(rsu).copied().flatten()
    }

    pub fn plan(&self) -> &FaultPlan {
        &self.plan
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    pub fn step_s(&self) -> f64 {
        self.step_s
    }

    /// Decides one reception. Pure in (plan, seed, step, `rx`) but for the
    /// Gilbert-Elliott chain of the link (`rx.sender`, `rx.class`) in `links`, which
    /// advances once per call whatever the outcome. `links` must belong to
    /// `rx.receiver`.
    pub fn decide(&self, links: &mut LinkStates, rx: &Reception) -> Outcome {
        let base = self.base_hash(rx);
        let draw = |s: u64| unit_f64(splitmix_at(base, s));
        let link = self.plan.link_params(rx.class, rx.sender);

        // The chain advances first, for every message of the link.
        let burst_lost = link.burst.as_ref().is_some_and(|b| {
            links.advance(
                rx.sender,
                rx.class,
                b,
                draw(stream::BURST_TRANSITION),
                draw(stream::BURST_LOSS),
            )
        });

        if self.plan.scheduled_drop(rx) {
            return Outcome::Dropped(DropReason::Scheduled);
        }

        let v2i = rx.is_v2i();
        let range = &self.plan.range;
        let (range_m, cutoff_m) = if v2i {
            let cut = match (range.cutoff_v2i_m, self.rsu_range_m(rx)) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            };
            (range.v2i_m, cut)
        } else {
            (range.v2v_m, range.cutoff_v2v_m)
        };
        let d = rx.distance_m.abs();
        if let Some(cutoff) = cutoff_m
            && (d.is_nan() || d > cutoff)
        {
            return Outcome::Dropped(DropReason::OutOfRange);
        }
        if range_m.is_some() {
            let p = self.reception_probability(v2i, d);
            // NaN (an unknown distance) is never received.
            if p.is_nan() || draw(stream::FADING) >= p {
                return Outcome::Dropped(DropReason::Fading);
            }
        }

        if burst_lost {
            return Outcome::Dropped(DropReason::Burst);
        }
        if draw(stream::LOSS) < link.loss_p {
            return Outcome::Dropped(DropReason::RandomLoss);
        }

        let latency_ms = link
            .latency
            .sample_ms(draw(stream::JITTER_A), draw(stream::JITTER_B));
        Outcome::Delivered {
            latency_ticks: latency_ticks(latency_ms / 1000.0, self.step_s),
        }
    }

    /// Probability that a message over `distance_m` is received under the plan's
    /// distance-dependent model (V2I or V2V), before the hard cut-off: 1 when the plan
    /// gives no range for that kind of link.
    pub fn reception_probability(&self, v2i: bool, distance_m: f64) -> f64 {
        let range = &self.plan.range;
        let range_m = if v2i { range.v2i_m } else { range.v2v_m };
        match range_m {
            Some(r) => nakagami_reception_probability(
                distance_m,
                r,
                range.m_at(distance_m),
                range.path_loss_exponent,
            ),
            None => 1.0,
        }
    }

    /// The hash all draws of one reception derive from: seed, sender, receiver, class,
    /// sequence number and send tick.
    fn base_hash(&self, rx: &Reception) -> u64 {
        let tick = (rx.sent_t_s / self.step_s).round().max(0.0) as u64;
        counter_hash(&[
            self.seed,
            rx.sender as u64,
            rx.receiver as u64,
            rx.class as u64,
            rx.seq as u64,
            tick,
        ])
    }
}

impl Latency {
    /// One latency draw in ms from two independent uniforms in [0, 1): fixed part
    /// plus jitter, clamped at >= 0 (not yet quantised).
    pub fn sample_ms(&self, u1: f64, u2: f64) -> f64 {
        let j = self.jitter_ms;
        let jitter = match self.jitter {
            Jitter::None => 0.0,
            Jitter::Uniform => u1 * j,
            Jitter::Normal => {
                standard_normal(u1, u2).clamp(-Jitter::NORMAL_CAP_SD, Jitter::NORMAL_CAP_SD) * j
            }
            Jitter::Exponential => (-(1.0 - u1).ln()).min(Jitter::EXPONENTIAL_CAP_MEANS) * j,
        };
        (self.fixed_ms + jitter).max(0.0)
    }

    /// The largest latency [`Latency::sample_ms`] can return, ms.
    pub fn max_ms(&self) -> f64 {
        let cap = match self.jitter {
            Jitter::None => 0.0,
            Jitter::Uniform => 1.0,
            Jitter::Normal => Jitter::NORMAL_CAP_SD,
            Jitter::Exponential => Jitter::EXPONENTIAL_CAP_MEANS,
        };
        (self.fixed_ms + cap * self.jitter_ms).max(0.0)
    }

    /// The mean of [`Latency::sample_ms`] before clamping at 0, ms (the truncation of
    /// the normal and exponential tails moves it by less than 0.01 %).
    pub fn mean_ms(&self) -> f64 {
        let mean = match self.jitter {
            Jitter::None | Jitter::Normal => 0.0,
            Jitter::Uniform => 0.5,
            Jitter::Exponential => 1.0,
        };
        self.fixed_ms + mean * self.jitter_ms
    }
}

// ---------------------------------------------------------------------------------
// Reception model.

/// Probability of receiving a message over `distance_m` with Nakagami-m fading on
/// log-distance path loss.
///
/// The mean received power falls as `d^-alpha` (`alpha` = `path_loss_exponent`, 2 is
/// free space) and equals the receiver's sensitivity at `range_m` = R; the received
/// power is Gamma(m, mean/m) distributed (Nakagami-m amplitude). The message is
/// received when the power reaches the sensitivity:
///
/// `P(d) = Q(m, m (d/R)^alpha)`, Q the regularised upper incomplete gamma function.
///
/// For integer m this is `exp(-y) sum_{i<m} y^i / i!` with `y = m (d/R)^alpha`; for
/// m = 3 and alpha = 2 it is Killat and Hartenstein's closed form (2009, Eq. 5)
/// `exp(-3 (d/R)^2) (1 + 3 (d/R)^2 + 4.5 (d/R)^4)`.
pub fn nakagami_reception_probability(
    distance_m: f64,
    range_m: f64,
    m: f64,
    path_loss_exponent: f64,
) -> f64 {
    let d = distance_m.abs();
    if d.is_nan() {
        return 0.0;
    }
    if d == 0.0 {
        return 1.0;
    }
    let y = m * (d / range_m).powf(path_loss_exponent);
    gamma_q(m, y)
}

/// Regularised upper incomplete gamma function Q(a, x) = Gamma(a, x) / Gamma(a), for
/// a > 0, x >= 0. Exact finite sum for integer a up to 20; otherwise the series (x <
/// a + 1) or the continued fraction (Lentz), as in Numerical Recipes' `gammq`.
pub fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    if !x.is_finite() {
        return 0.0;
    }
    if a.fract() == 0.0 && (1.0..=20.0).contains(&a) {
        let mut term = 1.0;
        let mut sum = 1.0;
        for i in 1..(a as u32) {
            term *= x / i as f64;
            sum += term;
        }
        return ((-x).exp() * sum).clamp(0.0, 1.0);
    }
    let front = (-x + a * x.ln() - ln_gamma(a)).exp();
    let q = if x < a + 1.0 {
        // P(a, x) by its series, Q = 1 - P.
        let mut ap = a;
        let mut del = 1.0 / a;
        let mut sum = del;
        for _ in 0..1000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        1.0 - sum * front
    } else {
        const TINY: f64 = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / TINY;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < TINY {
                d = TINY;
            }
            c = b + an / c;
            if c.abs() < TINY {
                c = TINY;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        front * h
    };
    q.clamp(0.0, 1.0)
}

/// ln Gamma(x) for x > 0 (Lanczos, g = 7, 9 terms; relative error ~1e-15).
fn ln_gamma(x: f64) -> f64 {
    #[allow(clippy::excessive_precision)]
    const COEF: [f64; 9] = [
        0.999_999_999_999_809_93,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_13,
        -176.615_029_162_140_59,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_571_6e-6,
        1.505_632_735_149_311_6e-7,
    ];
    use std::f64::consts::PI;
    if x < 0.5 {
        return (PI / (PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let mut a = COEF[0];
    for (i, c) in COEF.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Receiver-side hold buffer: messages that arrived in shared memory but are not yet
/// due. Capacity is fixed at start so holding costs no allocation per tick.
#[derive(Debug)]
pub struct HoldBuffer<T> {
    items: Vec<(u64, T)>,
}

impl<T: Copy> HoldBuffer<T> {
    pub fn with_capacity(n: usize) -> Self {
        Self {
            items: Vec::with_capacity(n),
        }
    }

    /// Hold `msg` until tick `due_k`. Returns false (and drops it) when full, which a
    /// correctly sized buffer never is.
    pub fn hold(&mut self, due_k: u64, msg: T) -> bool {
        if self.items.len() == self.items.capacity() {
            return false;
        }
        self.items.push((due_k, msg));
        true
    }

    /// Hand every message due at or before tick `k` to `f`, in the order held.
    pub fn release_due(&mut self, k: u64, mut f: impl FnMut(T)) {
        self.items.retain(|(due, msg)| {
            if *due <= k {
                f(*msg);
                false
            } else {
                true
            }
        });
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
}

#[cfg(test)]
mod tests;
