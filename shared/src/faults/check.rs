//! The semantic checks of a fault plan: every value against its bound, every key
//! against its kind, each error with the file, the line and the key.

use std::ops::Range;

use toml::Spanned;

use super::raw::*;
use super::*;

// ---------------------------------------------------------------------------------
// Semantic checks.

impl Checker<'_> {
    pub(super) fn plan(&mut self, raw: RawPlan) -> FaultPlan {
        let mut plan = FaultPlan::ideal();
        if let Some(r) = &raw.range {
            plan.range = self.range(r);
        }
        if let Some(l) = &raw.latency {
            let o = self.latency("latency", l);
            o.apply(&mut plan.latency);
        }
        if let Some(l) = &raw.loss {
            plan.loss_p = self.number("loss.p", &l.p, Bound::Probability);
        }
        if let Some(b) = &raw.burst {
            plan.burst = Some(self.burst("burst", b));
        }
        if let Some(classes) = &raw.class {
            let all = [&classes.bsm, &classes.spat, &classes.map, &classes.plan];
            for (c, o) in CLASSES.iter().zip(all) {
                if let Some(o) = o {
                    let prefix = format!("class.{}", class_name(*c));
                    plan.classes[*c as usize] =
                        self.overrides(&prefix, &o.latency, &o.loss, &o.burst);
                }
            }
        }
        for (i, car) in raw.car.iter().flatten().enumerate() {
            let rc = car.get_ref();
            let id = *rc.id.get_ref();
            if let Some(first) = plan.cars.iter().position(|c| c.id == id) {
                let message = format!(
                    "car {id} has overrides twice (also car[{first}]): each car may appear once"
                );
                self.fail(Some(rc.id.span()), &format!("car[{i}].id"), message);
            }
            self.place(format!("car[{i}].id"), rc.id.span());
            let overrides = self.overrides(&format!("car[{i}]"), &rc.latency, &rc.loss, &rc.burst);
            plan.cars.push(CarOverrides { id, overrides });
        }
        for (i, s) in raw.scheduled.iter().flatten().enumerate() {
            if let Some(s) = self.scheduled(i, s) {
                plan.scheduled.push(s);
            }
        }
        self.jitter_without_distribution(&raw, &plan);
        plan
    }

    /// `jitter_ms` in a table whose effective distribution is "none" would silently do
    /// nothing: reject it.
    fn jitter_without_distribution(&mut self, raw: &RawPlan, plan: &FaultPlan) {
        let base = plan.latency.jitter;
        let class_has = plan
            .classes
            .iter()
            .any(|c| c.latency.jitter.is_some_and(|j| j != Jitter::None));
        let mut tables: Vec<(String, &RawLatency, bool)> = Vec::new();
        if let Some(l) = &raw.latency {
            tables.push(("latency".to_string(), l, base != Jitter::None));
        }
        if let Some(classes) = &raw.class {
            let all = [&classes.bsm, &classes.spat, &classes.map, &classes.plan];
            for (c, o) in CLASSES.iter().zip(all) {
                if let Some(l) = o.as_ref().and_then(|o| o.latency.as_ref()) {
                    let j = plan.classes[*c as usize].latency.jitter.unwrap_or(base);
                    let prefix = format!("class.{}.latency", class_name(*c));
                    tables.push((prefix, l, j != Jitter::None));
                }
            }
        }
        for (i, car) in raw.car.iter().flatten().enumerate() {
            if let Some(l) = &car.get_ref().latency {
                let j = plan.cars[i].overrides.latency.jitter.unwrap_or(base);
                tables.push((
                    format!("car[{i}].latency"),
                    l,
                    j != Jitter::None || class_has,
                ));
            }
        }
        for (prefix, l, has_distribution) in tables {
            if let Some(jm) = &l.jitter_ms
                && *jm.get_ref() > 0.0
                && !has_distribution
            {
                self.fail(
                    Some(jm.span()),
                    &format!("{prefix}.jitter_ms"),
                    "jitter_ms is set but the jitter distribution is \"none\": add jitter = \
                     \"uniform\", \"normal\" or \"exponential\""
                        .to_string(),
                );
            }
        }
    }

    fn range(&mut self, r: &RawRange) -> RangeModel {
        let mut m = RangeModel {
            v2v_m: self.opt_number("range.v2v_m", &r.v2v_m, Bound::Positive),
            v2i_m: self.opt_number("range.v2i_m", &r.v2i_m, Bound::Positive),
            cutoff_v2v_m: self.opt_number("range.cutoff_v2v_m", &r.cutoff_v2v_m, Bound::Positive),
            cutoff_v2i_m: self.opt_number("range.cutoff_v2i_m", &r.cutoff_v2i_m, Bound::Positive),
            ..RangeModel::default()
        };
        if let Some(v) = self.opt_number(
            "range.path_loss_exponent",
            &r.path_loss_exponent,
            Bound::Positive,
        ) {
            m.path_loss_exponent = v;
        }
        if let Some(v) = self.opt_number("range.nakagami_m", &r.nakagami_m, Bound::NakagamiM) {
            m.nakagami_m = v;
        }
        if let Some(steps) = &r.m_steps {
            for (i, s) in steps.get_ref().iter().enumerate() {
                let s = s.get_ref();
                let key = format!("range.m_steps[{i}].from_m");
                let from_m = self.number(&key, &s.from_m, Bound::Positive);
                if let Some(prev) = m.m_steps.last()
                    && from_m.is_finite()
                    && from_m <= prev.from_m
                {
                    let message = format!(
                        "must be greater than the previous step's from_m ({} m), got {from_m} m",
                        prev.from_m
                    );
                    self.fail(Some(s.from_m.span()), &key, message);
                }
                let mv = self.number(&format!("range.m_steps[{i}].m"), &s.m, Bound::NakagamiM);
                m.m_steps.push(MStep { from_m, m: mv });
            }
        }
        m
    }

    fn latency(&mut self, prefix: &str, l: &RawLatency) -> LatencyOverride {
        LatencyOverride {
            fixed_ms: self.opt_number(&format!("{prefix}.fixed_ms"), &l.fixed_ms, Bound::Latency),
            jitter: l.jitter.as_ref().map(|j| *j.get_ref()),
            jitter_ms: self.opt_number(
                &format!("{prefix}.jitter_ms"),
                &l.jitter_ms,
                Bound::Latency,
            ),
        }
    }

    fn burst(&mut self, prefix: &str, b: &RawBurst) -> Burst {
        let key = |k: &str| format!("{prefix}.{k}");
        Burst {
            p: self.number(&key("p"), &b.p, Bound::Probability),
            r: self.number(&key("r"), &b.r, Bound::Probability),
            bad_loss: self
                .opt_number(&key("bad_loss"), &b.bad_loss, Bound::Probability)
                .unwrap_or(1.0),
            good_loss: self
                .opt_number(&key("good_loss"), &b.good_loss, Bound::Probability)
                .unwrap_or(0.0),
        }
    }

    fn overrides(
        &mut self,
        prefix: &str,
        latency: &Option<RawLatency>,
        loss: &Option<RawLoss>,
        burst: &Option<RawBurst>,
    ) -> Overrides {
        Overrides {
            latency: latency
                .as_ref()
                .map(|l| self.latency(&format!("{prefix}.latency"), l))
                .unwrap_or_default(),
            loss_p: loss
                .as_ref()
                .map(|l| self.number(&format!("{prefix}.loss.p"), &l.p, Bound::Probability)),
            burst: burst
                .as_ref()
                .map(|b| self.burst(&format!("{prefix}.burst"), b)),
        }
    }

    fn scheduled(&mut self, i: usize, spanned: &Spanned<RawScheduled>) -> Option<Scheduled> {
        let s = spanned.get_ref();
        let key = |k: &str| format!("scheduled[{i}].{k}");
        let name = s.kind.get_ref().as_str();
        let Some(kind) = FaultKind::from_name(name) else {
            let known: Vec<String> = FaultKind::ALL
                .iter()
                .map(|k| format!("\"{}\"", k.name()))
                .collect();
            let message = format!(
                "unknown kind \"{name}\": expected one of {}",
                known.join(", ")
            );
            self.fail(Some(s.kind.span()), &key("kind"), message);
            return None;
        };
        let mut ok = self.only_keys_of(kind, s, &key);
        let from_s = self
            .opt_number(&key("from_s"), &s.from_s, Bound::NonNegative)
            .unwrap_or(0.0);
        let to_s = self.opt_number(&key("to_s"), &s.to_s, Bound::Positive);
        if let (Some(to), Some(span)) = (to_s, s.to_s.as_ref().map(Spanned::span))
            && from_s.is_finite()
            && to.is_finite()
            && to <= from_s
        {
            let message = format!("must be after from_s ({from_s} s), got {to} s");
            self.fail(Some(span), &key("to_s"), message);
        }
        let table = ScheduledTable {
            raw: s,
            span: spanned.span(),
            kind,
            key: &key,
        };
        let fault = match kind {
            FaultKind::RadioSilent => Fault::RadioSilent {
                car: self.scheduled_car(&table, &mut ok),
            },
            FaultKind::LinkDown => self.scheduled_link(&table, &mut ok),
            FaultKind::RsuDown => Fault::RsuDown,
            FaultKind::V2vDown => Fault::V2vDown,
            FaultKind::Malformed => Fault::Malformed {
                sender: self.malformed_sender(&table, &mut ok),
            },
            FaultKind::GpsError => Fault::GpsError {
                car: self.scheduled_car(&table, &mut ok),
                bias_m: self
                    .opt_number(&key("bias_m"), &s.bias_m, Bound::Any)
                    .unwrap_or(0.0),
                noise_m: self
                    .opt_number(&key("noise_m"), &s.noise_m, Bound::NonNegative)
                    .unwrap_or(0.0),
            },
        };
        ok.then_some(Scheduled {
            fault,
            class: s.class.as_ref().map(|c| *c.get_ref()),
            from_s,
            to_s,
        })
    }

    /// Every key present is one `kind` takes.
    fn only_keys_of(
        &mut self,
        kind: FaultKind,
        s: &RawScheduled,
        key: &dyn Fn(&str) -> String,
    ) -> bool {
        let allowed = kind.keys();
        let present: [(&str, Option<Range<usize>>); 7] = [
            ("car", s.car.as_ref().map(Spanned::span)),
            ("sender", s.sender.as_ref().map(Spanned::span)),
            ("receiver", s.receiver.as_ref().map(Spanned::span)),
            ("one_way", s.one_way.as_ref().map(Spanned::span)),
            ("class", s.class.as_ref().map(Spanned::span)),
            ("bias_m", s.bias_m.as_ref().map(Spanned::span)),
            ("noise_m", s.noise_m.as_ref().map(Spanned::span)),
        ];
        let mut ok = true;
        for (name, span) in present {
            if let Some(span) = span
                && !allowed.contains(&name)
            {
                let message = format!(
                    "`{name}` does not apply to kind \"{}\" (its keys: kind, {}, from_s, to_s)",
                    kind.name(),
                    allowed.join(", ")
                );
                self.fail(Some(span), &key(name), message);
                ok = false;
            }
        }
        ok
    }

    /// A key the kind needs is there; if not, says so at the table.
    fn require(&mut self, t: &ScheduledTable<'_>, name: &str, present: bool) -> bool {
        if !present {
            let message = format!("missing key `{name}`: kind \"{}\" needs it", t.kind.name());
            self.fail(Some(t.span.clone()), &(t.key)(name), message);
        }
        present
    }

    /// The `car` of a fault on one car's radio.
    fn scheduled_car(&mut self, t: &ScheduledTable<'_>, ok: &mut bool) -> u32 {
        *ok &= self.require(t, "car", t.raw.car.is_some());
        t.raw.car.as_ref().map_or(0, |c| {
            self.place((t.key)("car"), c.span());
            *c.get_ref()
        })
    }

    fn scheduled_link(&mut self, t: &ScheduledTable<'_>, ok: &mut bool) -> Fault {
        let s = t.raw;
        *ok &= self.require(t, "sender", s.sender.is_some());
        *ok &= self.require(t, "receiver", s.receiver.is_some());
        let mut end = |name: &str, n: &Option<Spanned<RawNode>>| {
            n.as_ref().map_or(0, |n| {
                self.place((t.key)(name), n.span());
                n.get_ref().id()
            })
        };
        let sender = end("sender", &s.sender);
        let receiver = end("receiver", &s.receiver);
        if let (Some(_), Some(r)) = (&s.sender, &s.receiver)
            && sender == receiver
        {
            let message = "a link needs two different ends: sender and receiver are \
                           the same"
                .to_string();
            self.fail(Some(r.span()), &(t.key)("receiver"), message);
        }
        Fault::LinkDown {
            sender,
            receiver,
            one_way: s.one_way.as_ref().is_some_and(|o| *o.get_ref()),
        }
    }

    /// A malformed sender: `car = N` or `sender = "rsu"`, once.
    fn malformed_sender(&mut self, t: &ScheduledTable<'_>, ok: &mut bool) -> u32 {
        let key = t.key;
        match (&t.raw.car, &t.raw.sender) {
            (Some(c), None) => {
                self.place(key("car"), c.span());
                *c.get_ref()
            }
            (None, Some(n)) if *n.get_ref() == RawNode::Rsu => RSU_ID,
            (None, Some(n)) => {
                let message = format!(
                    "`sender` names the RSU here (`sender = \"rsu\"`); for a car \
                     write `car = {}`",
                    n.get_ref().id()
                );
                self.fail(Some(n.span()), &key("sender"), message);
                *ok = false;
                0
            }
            (Some(_), Some(n)) => {
                let message = "give the malformed sender once: `car = N` or \
                               `sender = \"rsu\"`, not both"
                    .to_string();
                self.fail(Some(n.span()), &key("sender"), message);
                *ok = false;
                0
            }
            (None, None) => {
                let message = "missing key `car` (or `sender = \"rsu\"`): kind \
                               \"malformed\" needs a sender"
                    .to_string();
                self.fail(Some(t.span.clone()), &key("car"), message);
                *ok = false;
                0
            }
        }
    }
}

/// One `[[scheduled]]` table being checked.
struct ScheduledTable<'a> {
    raw: &'a RawScheduled,
    /// The whole table, where a missing key is reported.
    span: Range<usize>,
    kind: FaultKind,
    key: &'a dyn Fn(&str) -> String,
}
