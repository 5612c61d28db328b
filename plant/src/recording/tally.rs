//! The one count of what crossed the air: broadcasts sent, receptions decided, how many
//! delivered, and the dropped ones by cause. The writer keeps it for the `run_totals`
//! metadata, `inspect summary` reads it back from there (or counts it again on a file
//! without one), and `inspect metrics` counts it on its pass; all three with this type,
//! so they cannot disagree on what a reception or a drop is.

use std::collections::BTreeMap;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

/// Radio counts of a run (or of the part of it read so far).
///
/// The fields are in alphabetical order: the `radio` entry of `run_totals` has always
/// been written with its keys sorted, and keeping the order keeps recordings
/// byte-identical.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RadioTally {
    pub delivered: u64,
    /// Dropped receptions by cause (out_of_range, fading, random_loss, burst, ...).
    pub dropped: BTreeMap<String, u64>,
    /// Receptions decided by the receivers' channels (one per message per receiver).
    pub receptions: u64,
    /// Broadcasts recorded (BSM, SPaT, MAP).
    pub sent: u64,
}

impl RadioTally {
    /// One broadcast sent.
    pub fn broadcast(&mut self) {
        self.sent += 1;
    }

    /// One reception decided: delivered, or dropped with `reason` (`DropReason as u8`
    /// + 1, as recorded; an unknown code counts as "unknown").
    pub fn reception(&mut self, delivered: bool, reason: u8) {
        self.receptions += 1;
        if delivered {
            self.delivered += 1;
            return;
        }
        let why = shared::radio::reason_of(reason).map_or("unknown", |r| r.as_str());
        // No allocation once a cause has been seen: this runs for every drop of a run.
        match self.dropped.get_mut(why) {
            Some(n) => *n += 1,
            None => {
                self.dropped.insert(why.to_string(), 1);
            }
        }
    }

    /// The receptions of one recorded decision batch.
    pub fn outcomes(&mut self, o: &DecisionOutcomes) {
        for (&delivered, &reason) in o.delivered.iter().zip(&o.reason) {
            self.reception(delivered == 1, reason);
        }
    }
}

/// The columns of a recorded `DecisionBatch` (`/channel/decisions`) that say what
/// became of each reception: whether delivered, why not, and how late.
#[derive(Debug, PartialEq, Deserialize)]
pub struct DecisionOutcomes {
    pub delivered: Vec<u8>,
    pub reason: Vec<u8>,
    pub latency_ticks: Vec<u64>,
}

impl DecisionOutcomes {
    /// Decodes one message of `/channel/decisions`, by the fast scan when it is as the
    /// recorder writes it and by serde otherwise; columns of different lengths are an
    /// error (a damaged file).
    pub fn decode(data: &[u8], topic: &str) -> Result<Self> {
        let o = match Self::scan(data) {
            Some(o) => o,
            None => serde_json::from_slice(data)
                .with_context(|| format!("decoding a message on {topic}"))?,
        };
        if o.delivered.len() != o.reason.len() || o.delivered.len() != o.latency_ticks.len() {
            bail!("a message on {topic} has columns of different lengths");
        }
        Ok(o)
    }

    /// The three columns straight from the JSON the recorder writes: the other five
    /// columns, a number per decision each, need not be parsed at all (at 256 cars a
    /// BSM tick has 65 000 decisions). `None` for anything else; the caller then
    /// parses it with serde, so this only decides how fast, never what is accepted.
    fn scan(data: &[u8]) -> Option<Self> {
        fn column<T: std::str::FromStr>(data: &[u8], key: &[u8]) -> Option<Vec<T>> {
            let from = find(data, key)? + key.len();
            let len = data.get(from..)?.iter().position(|&c| c == b']')?;
            let body = std::str::from_utf8(data.get(from..from + len)?).ok()?;
            if body.is_empty() {
                return Some(Vec::new());
            }
            body.split(',').map(|v| v.parse().ok()).collect()
        }
        Some(Self {
            delivered: column(data, b"\"delivered\":[")?,
            reason: column(data, b"\"reason\":[")?,
            latency_ticks: column(data, b"\"latency_ticks\":[")?,
        })
    }
}

/// Where `needle` first occurs in `hay` (the fast scans of recorded JSON).
pub fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    let (&first, rest) = needle.split_first()?;
    let mut from = 0;
    while let Some(i) = hay.get(from..)?.iter().position(|&b| b == first) {
        let at = from + i;
        if hay.get(at + 1..at + needle.len()) == Some(rest) {
            return Some(at);
        }
        from = at + 1;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::msg::Decision;

    #[test]
    fn the_decision_scan_agrees_with_serde() {
        let d: Vec<Decision> = (0..4u8)
            .map(|i| Decision {
                sender: u32::from(i),
                delivered: i % 2,
                reason: if i % 2 == 1 { 0 } else { 3 },
                latency_ticks: u32::from(i),
                distance_m: 1.5 * f64::from(i),
                ..Decision::default()
            })
            .collect();
        for batch in [&d[..], &d[..0]] {
            let json =
                serde_json::to_vec(&crate::recording::writer::DecisionBatch::of(5, 2, batch))
                    .unwrap();
            let by_serde: DecisionOutcomes = serde_json::from_slice(&json).unwrap();
            assert_eq!(DecisionOutcomes::scan(&json), Some(by_serde));
        }
        assert_eq!(DecisionOutcomes::scan(br#"{"delivered":[1,x]}"#), None);
    }

    #[test]
    fn columns_of_different_lengths_are_refused() {
        let e = DecisionOutcomes::decode(
            br#"{"delivered":[1,0],"reason":[0],"latency_ticks":[1,2]}"#,
            "/channel/decisions",
        )
        .unwrap_err();
        assert!(format!("{e:#}").contains("different lengths"), "{e:#}");
    }

    /// Read back as written, and written as `run_totals` always held it (keys sorted).
    #[test]
    fn the_tally_counts_and_round_trips() {
        let mut t = RadioTally::default();
        t.broadcast();
        t.reception(true, 0);
        t.reception(false, 1);
        t.reception(false, 1);
        t.reception(false, 250);
        assert_eq!((t.sent, t.receptions, t.delivered), (1, 4, 1));
        assert_eq!(t.dropped.get("unknown"), Some(&1));
        assert_eq!(t.dropped.values().sum::<u64>(), 2 + 1);
        let json = serde_json::to_string(&t).unwrap();
        assert!(json.starts_with(r#"{"delivered":1,"dropped":{"#), "{json}");
        assert_eq!(serde_json::from_str::<RadioTally>(&json).unwrap(), t);
    }
}
