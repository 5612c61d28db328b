//! What the writer counts as it writes, for the `run_totals` metadata that lets
//! `inspect summary` answer without reading a chunk.

use std::collections::BTreeMap;

use shared::msg::Decision;

use crate::recording::tally::RadioTally;
use crate::recording::writer::Record;

/// Counts kept while writing, for the `run_totals` metadata.
#[derive(Default)]
pub(crate) struct Totals {
    /// Per channel id: first and last log time (ns).
    span_ns: BTreeMap<u16, (u64, u64)>,
    radio: RadioTally,
    events: BTreeMap<&'static str, u64>,
    mode_changes: BTreeMap<&'static str, u64>,
    last_ns: u64,
}

impl Totals {
    pub(crate) fn span(&mut self, channel: u16, time_ns: u64) {
        let span = self.span_ns.entry(channel).or_insert((time_ns, time_ns));
        span.1 = span.1.max(time_ns);
        self.last_ns = self.last_ns.max(time_ns);
    }

    pub(crate) fn count(&mut self, channel: u16, time_ns: u64, record: &Record) {
        self.span(channel, time_ns);
        match record {
            Record::Bsm(..) | Record::Spat(_) | Record::Map(_) => self.radio.broadcast(),
            Record::Event(e) => {
                *self.events.entry(e.kind.name()).or_insert(0) += 1;
                if let crate::world::EventKind::ModeChange { reason, .. } = &e.kind {
                    *self.mode_changes.entry(reason.name()).or_insert(0) += 1;
                }
            }
            _ => {}
        }
    }

    pub(crate) fn count_decisions(&mut self, d: &[Decision]) {
        for d in d {
            self.radio.reception(d.delivered == 1, d.reason);
        }
    }

    pub(crate) fn into_metadata(self) -> BTreeMap<String, String> {
        let spans: BTreeMap<String, (u64, u64)> = self
            .span_ns
            .iter()
            .map(|(id, span)| (id.to_string(), *span))
            .collect();
        let mut m = BTreeMap::new();
        let json = |v: serde_json::Value| v.to_string();
        m.insert("channel_span_ns".into(), json(serde_json::json!(spans)));
        m.insert("radio".into(), json(serde_json::json!(self.radio)));
        m.insert("events".into(), json(serde_json::json!(self.events)));
        m.insert(
            "mode_changes".into(),
            json(serde_json::json!(self.mode_changes)),
        );
        m.insert("sim_end_ns".into(), self.last_ns.to_string());
        m
    }
}
