//! `plant inspect dump`: the messages of a recording as JSON lines, in log-time order,
//! filtered by topic, car and time, in one streaming pass of bounded memory.
//!
//! Each line is `{"t_s":..,"topic":"..","seq":..,"msg":{..}}`, the message being the
//! recorded JSON as it is. Our recorder writes in log-time order; for files that are
//! not quite in order a small window (`REORDER_NS` of log time) is held back and
//! sorted before it is written.

use std::collections::BinaryHeap;
use std::io::Write;
use std::path::Path;

use anyhow::Result;
use serde_json::Value;

use crate::BadArgument;
use crate::recording::reader::{self, Ending, Item};

/// Log time held back to put slightly out-of-order messages in order (ns).
pub const REORDER_NS: u64 = 100_000_000;

#[derive(Debug, Clone, Default)]
pub struct Filter {
    /// Topic globs (`*` any run of characters, `?` one); empty: every topic.
    pub topics: Vec<String>,
    /// Only messages about this car: its own topics, and plan entries, events and
    /// channel decisions that name it.
    pub car: Option<u32>,
    pub from_s: Option<f64>,
    pub to_s: Option<f64>,
}

impl Filter {
    /// Whether the filter selects anything less than the whole recording.
    pub fn selects(&self) -> bool {
        !self.topics.is_empty()
            || self.car.is_some()
            || self.from_s.is_some()
            || self.to_s.is_some()
    }

    /// The selection in the command's words (`--topic /rsu/* --car 3`).
    pub fn describe(&self) -> String {
        let mut parts: Vec<String> = self.topics.iter().map(|t| format!("--topic {t}")).collect();
        if let Some(c) = self.car {
            parts.push(format!("--car {c}"));
        }
        if let Some(f) = self.from_s {
            parts.push(format!("--from {f}"));
        }
        if let Some(t) = self.to_s {
            parts.push(format!("--to {t}"));
        }
        parts.join(" ")
    }
}

/// The topic globs of a filter as one matcher (`*` any run of characters, `/`
/// included; `?` one character; `[...]` a class), or which glob is not one.
pub fn topic_matcher(globs: &[String]) -> Result<globset::GlobSet, BadArgument> {
    let mut set = globset::GlobSetBuilder::new();
    for g in globs {
        let glob = globset::Glob::new(g)
            .map_err(|e| BadArgument(format!("--topic {g}: not a glob ({e})")))?;
        set.add(glob);
    }
    set.build()
        .map_err(|e| BadArgument(format!("--topic: {e}")))
}

impl Filter {
    fn car_ok(&self, topic: &str, data: &[u8]) -> bool {
        let Some(car) = self.car else { return true };
        if let Some(rest) = topic.strip_prefix("/vehicle/") {
            return rest.split('/').next() == Some(car.to_string().as_str());
        }
        let Ok(v) = serde_json::from_slice::<Value>(data) else {
            return false;
        };
        let car = Value::from(car);
        // A recorded decision batch lists its senders in a column.
        let is = |k: &str| v[k] == car || v[k].as_array().is_some_and(|a| a.contains(&car));
        is("id") || is("car") || is("sender") || is("receiver")
    }
}

struct Held {
    log_time: u64,
    order: u64,
    line: Vec<u8>,
}

impl PartialEq for Held {
    fn eq(&self, o: &Self) -> bool {
        (self.log_time, self.order) == (o.log_time, o.order)
    }
}
impl Eq for Held {}
impl PartialOrd for Held {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Held {
    // Reversed: BinaryHeap is a max-heap and we want the earliest first.
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        (o.log_time, o.order).cmp(&(self.log_time, self.order))
    }
}

/// What a dump wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct DumpStats {
    pub written: u64,
    /// Messages that came later than the reorder window allowed (written anyway).
    pub late: u64,
    pub ending: Ending,
}

pub fn dump(path: &Path, filter: &Filter, out: &mut impl Write) -> Result<DumpStats> {
    let matcher = topic_matcher(&filter.topics)?;
    let topic_ok = |topic: &str| filter.topics.is_empty() || matcher.is_match(topic);
    let from_ns = filter.from_s.map(|s| (s.max(0.0) * 1e9).round() as u64);
    let to_ns = filter.to_s.map(|s| (s.max(0.0) * 1e9).round() as u64);
    let mut held: BinaryHeap<Held> = BinaryHeap::new();
    let mut newest = 0u64;
    let mut last_written = 0u64;
    let mut order = 0u64;
    let mut written = 0u64;
    let mut late = 0u64;
    let mut topics: std::collections::HashMap<u16, String> = std::collections::HashMap::new();
    let mut scratch: Vec<u8> = Vec::new();
    let mut emit = |log_time: u64, line: &[u8], out: &mut dyn Write| -> std::io::Result<()> {
        if log_time < last_written {
            late += 1;
        }
        last_written = last_written.max(log_time);
        written += 1;
        out.write_all(line)
    };
    let ending = reader::for_each(path, |item| {
        let Item::Message(msg) = item else {
            return Ok(true);
        };
        let t = msg.log_time;
        if to_ns.is_some_and(|to| t > to.saturating_add(REORDER_NS)) {
            // In log-time order, nothing later can still fall inside the range.
            return Ok(false);
        }
        let in_order = t >= newest;
        newest = newest.max(t);
        let topic = msg.channel.topic.as_str();
        let in_range = from_ns.is_none_or(|f| t >= f) && to_ns.is_none_or(|to| t <= to);
        if in_range && topic_ok(topic) && filter.car_ok(topic, &msg.data) {
            let quoted = topics
                .entry(msg.channel.id)
                .or_insert_with(|| serde_json::to_string(topic).unwrap_or_default());
            let mut line = if in_order && held.is_empty() {
                // The common case, a file in order: no need to hold anything back.
                std::mem::take(&mut scratch)
            } else {
                Vec::with_capacity(msg.data.len() + topic.len() + 64)
            };
            line.clear();
            write!(
                line,
                "{{\"t_s\":{},\"topic\":{quoted},\"seq\":{},\"msg\":",
                t as f64 * 1e-9,
                msg.sequence
            )?;
            line.extend_from_slice(&msg.data);
            line.extend_from_slice(b"}\n");
            if in_order && held.is_empty() {
                emit(t, &line, out)?;
                scratch = line;
            } else {
                held.push(Held {
                    log_time: t,
                    order,
                    line,
                });
                order += 1;
            }
        }
        while held
            .peek()
            .is_some_and(|h| h.log_time.saturating_add(REORDER_NS) < newest)
        {
            let h = held.pop().expect("peeked");
            emit(h.log_time, &h.line, out)?;
        }
        Ok(true)
    })?;
    while let Some(h) = held.pop() {
        emit(h.log_time, &h.line, out)?;
    }
    out.flush()?;
    Ok(DumpStats {
        written,
        late,
        ending,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn glob_match(pattern: &str, text: &str) -> bool {
        topic_matcher(&[pattern.to_string()])
            .unwrap()
            .is_match(text)
    }

    #[test]
    fn globs_match_as_a_shell_does() {
        assert!(glob_match("/vehicle/*/bsm", "/vehicle/12/bsm"));
        assert!(!glob_match("/vehicle/*/bsm", "/vehicle/12/cmd"));
        assert!(glob_match("/rsu/*", "/rsu/spat"));
        assert!(glob_match("*", "/clock"));
        assert!(glob_match("/vehicle/?/sensed", "/vehicle/3/sensed"));
        assert!(!glob_match("/vehicle/?/sensed", "/vehicle/13/sensed"));
        assert!(glob_match("/clock", "/clock"));
        assert!(!glob_match("/clock", "/clocks"));
        assert!(glob_match("*bsm*", "/vehicle/1/bsm"));
        assert!(glob_match("/a*b*c", "/axxbyyc"));
        assert!(!glob_match("/a*b*c", "/axxbyy"));
    }

    #[test]
    fn held_messages_come_out_earliest_first() {
        let mut h = BinaryHeap::new();
        for (t, o) in [(30, 0), (10, 1), (20, 2), (10, 3)] {
            h.push(Held {
                log_time: t,
                order: o,
                line: vec![],
            });
        }
        let got: Vec<(u64, u64)> = std::iter::from_fn(|| h.pop())
            .map(|x| (x.log_time, x.order))
            .collect();
        assert_eq!(got, vec![(10, 1), (10, 3), (20, 2), (30, 0)]);
    }
}
