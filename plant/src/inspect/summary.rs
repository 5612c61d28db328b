//! `plant inspect summary`: what a recording is and holds, answered from the MCAP
//! summary section (statistics, channels, metadata index) and the `run_totals`
//! metadata the recorder writes at the end, without reading a single chunk. A file
//! without them (cut short, or from an older version) is scanned in one streaming
//! pass instead, and the summary says which way it was answered. So is a file whose
//! summary section does not match the CRC in its footer, with a warning: one flipped
//! bit in the statistics is a plausible count, and a wrong one.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use anyhow::{Context, Result, anyhow};
use mcap::records::Record;
use serde::Serialize;

use crate::recording::reader::{self, Item};
use crate::recording::tally::{DecisionOutcomes, RadioTally};
use crate::recording::writer::{RUN_METADATA, RUN_TOTALS_METADATA, topic};
use crate::world::{EventKind, PlantEvent};

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TopicSummary {
    pub topic: String,
    pub messages: u64,
    /// Messages per sim second over the run.
    pub rate_hz: f64,
    pub first_s: Option<f64>,
    pub last_s: Option<f64>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    pub file: String,
    pub bytes: u64,
    pub complete: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
    /// "summary section" or "full scan".
    pub answered_from: &'static str,
    pub fleet: String,
    pub cars: usize,
    pub policy: String,
    /// `None` when the recording's metadata does not say (or not as a number).
    pub seed: Option<u64>,
    pub step_s: Option<f64>,
    pub faults: String,
    pub version: String,
    /// From the manifest beside the recording (`<file>.run.json`), if it is there:
    /// the recording itself holds nothing that differs between identical runs.
    pub recorded_at_utc: Option<String>,
    pub processes: Option<usize>,
    pub run_id: Option<String>,
    pub sim_duration_s: f64,
    pub messages: u64,
    pub topics: Vec<TopicSummary>,
    pub radio: RadioTally,
    pub events: BTreeMap<String, u64>,
    pub mode_changes: BTreeMap<String, u64>,
}

/// Footer record (opcode, length, summary start, summary offset start, CRC) and the
/// closing magic.
const FOOTER_BYTES: u64 = 1 + 8 + 8 + 8 + 4 + 8;

/// Footer bytes the summary CRC covers after the section: opcode, length, summary
/// start and summary offset start (everything before the CRC itself).
const FOOTER_CRC_BYTES: usize = 1 + 8 + 8 + 8;

/// What the summary section of a file is good for.
enum Section {
    /// Intact and ours: the summary is answered from it.
    Usable(Indexed),
    /// None (a file cut short), or not ours (no `run_totals`): scanned, nothing to say.
    Absent,
    /// Its bytes do not give the CRC the footer holds: nothing in it can be believed.
    Damaged { stored: u32, computed: u32 },
}

/// What the summary section gives: per-channel topics and counts, and the metadata.
struct Indexed {
    topics: BTreeMap<u16, String>,
    counts: BTreeMap<u16, u64>,
    run: BTreeMap<String, String>,
    totals: BTreeMap<String, String>,
    messages: u64,
}

pub fn summarize(path: &Path) -> Result<Summary> {
    let (_, bytes) = reader::open(path)?;
    // A summary section that is missing, unreadable or not ours: scan the file instead.
    let section = from_summary_section(path, bytes).unwrap_or(Section::Absent);
    let mut s = match section {
        Section::Usable(ix) => match fast(path, bytes, ix) {
            Ok(s) => s,
            Err(_) => scan(path, bytes)?,
        },
        Section::Absent => scan(path, bytes)?,
        Section::Damaged { stored, computed } => {
            let mut s = scan(path, bytes)?;
            let damaged = format!(
                "warning: {}: the summary section is damaged (CRC mismatch: the footer \
                 holds {stored:#010x}, the section gives {computed:#010x}); answered by \
                 scanning the chunks instead",
                path.display()
            );
            // The scan's own warning, if any, is about the rest of the file: keep both.
            s.warning = Some(match s.warning.take() {
                Some(w) => format!("{damaged}\n{w}"),
                None => damaged,
            });
            s
        }
    };
    manifest(path, &mut s);
    Ok(s)
}

/// The summary section of a complete recording with our `run_totals`, checked
/// against the footer's CRC.
fn from_summary_section(path: &Path, bytes: u64) -> Result<Section> {
    if bytes < 8 + FOOTER_BYTES {
        return Ok(Section::Absent);
    }
    let mut f = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut tail = [0u8; FOOTER_BYTES as usize];
    f.seek(SeekFrom::End(-(FOOTER_BYTES as i64)))?;
    f.read_exact(&mut tail)?;
    if &tail[29..] != mcap::MAGIC || tail[0] != mcap::records::op::FOOTER {
        return Ok(Section::Absent);
    }
    let summary_start = u64::from_le_bytes(tail[9..17].try_into().expect("8 bytes"));
    // Our summary sections hold a few kB; a damaged offset that makes one huge is
    // answered by a scan instead of a buffer of that size.
    if summary_start == 0
        || summary_start >= bytes - FOOTER_BYTES
        || bytes - FOOTER_BYTES - summary_start
            > crate::recording::reader::RECORD_LIMIT_BYTES as u64
    {
        return Ok(Section::Absent);
    }
    let mut section = vec![0u8; (bytes - FOOTER_BYTES - summary_start) as usize];
    f.seek(SeekFrom::Start(summary_start))?;
    f.read_exact(&mut section)?;
    // MCAP: the CRC of the section and of the footer up to the CRC field; 0 when the
    // writer computed none (ours always does).
    let stored = u32::from_le_bytes(tail[25..29].try_into().expect("4 bytes"));
    if stored != 0 {
        let mut crc = crc32fast::Hasher::new();
        crc.update(&section);
        crc.update(&tail[..FOOTER_CRC_BYTES]);
        let computed = crc.finalize();
        if computed != stored {
            return Ok(Section::Damaged { stored, computed });
        }
    }
    let mut ix = Indexed {
        topics: BTreeMap::new(),
        counts: BTreeMap::new(),
        run: BTreeMap::new(),
        totals: BTreeMap::new(),
        messages: 0,
    };
    let mut metadata_at: Vec<(String, u64, u64)> = Vec::new();
    let mut have_stats = false;
    for record in mcap::read::LinearReader::sans_magic(&section) {
        match record.map_err(|e| anyhow!("{}: summary section: {e}", path.display()))? {
            Record::Channel(c) => {
                ix.topics.insert(c.id, c.topic);
            }
            Record::Statistics(st) => {
                have_stats = true;
                ix.messages = st.message_count;
                ix.counts = st.channel_message_counts;
            }
            Record::MetadataIndex(m) => metadata_at.push((m.name, m.offset, m.length)),
            _ => {}
        }
    }
    for (name, offset, length) in metadata_at {
        let target = match name.as_str() {
            RUN_METADATA => &mut ix.run,
            RUN_TOTALS_METADATA => &mut ix.totals,
            _ => continue,
        };
        // Damaged offsets must neither wrap around nor size a huge buffer.
        if length < 9 || offset.checked_add(length).is_none_or(|end| end > bytes) {
            return Ok(Section::Absent);
        }
        let mut rec = vec![0u8; length as usize];
        f.seek(SeekFrom::Start(offset))?;
        f.read_exact(&mut rec)?;
        if let Record::Metadata(m) = mcap::parse_record(rec[0], &rec[9..])? {
            *target = m.metadata;
        }
    }
    if have_stats && !ix.run.is_empty() && !ix.totals.is_empty() {
        Ok(Section::Usable(ix))
    } else {
        Ok(Section::Absent)
    }
}

fn identity(path: &Path, bytes: u64, run: &BTreeMap<String, String>) -> Summary {
    let get = |k: &str| run.get(k).cloned().unwrap_or_else(|| "?".into());
    let cars = run
        .get("fleet_toml")
        .and_then(|t| shared::fleet::Fleet::from_toml_str(t, "<recording metadata>").ok())
        .map_or(0, |f| f.cars.len());
    Summary {
        file: path.display().to_string(),
        bytes,
        complete: true,
        warning: None,
        answered_from: "summary section",
        fleet: get("fleet_source"),
        cars,
        policy: get("policy"),
        seed: run.get("seed").and_then(|v| v.parse().ok()),
        step_s: run.get("step_s").and_then(|v| v.parse().ok()),
        faults: get("faults_source"),
        version: get("version"),
        recorded_at_utc: None,
        processes: None,
        run_id: None,
        sim_duration_s: 0.0,
        messages: 0,
        topics: Vec::new(),
        radio: RadioTally::default(),
        events: BTreeMap::new(),
        mode_changes: BTreeMap::new(),
    }
}

fn fast(path: &Path, bytes: u64, ix: Indexed) -> Result<Summary> {
    let mut s = identity(path, bytes, &ix.run);
    let totals = &ix.totals;
    fn entry<T: serde::de::DeserializeOwned>(
        totals: &BTreeMap<String, String>,
        k: &str,
        path: &Path,
    ) -> Result<T> {
        let t = totals
            .get(k)
            .ok_or_else(|| anyhow!("{}: `run_totals` lacks `{k}`", path.display()))?;
        serde_json::from_str(t).with_context(|| format!("`run_totals` `{k}`"))
    }
    let spans: BTreeMap<String, (u64, u64)> = entry(totals, "channel_span_ns", path)?;
    let end_ns: u64 = entry(totals, "sim_end_ns", path)?;
    s.sim_duration_s = end_ns as f64 * 1e-9;
    s.messages = ix.messages;
    for (id, topic) in &ix.topics {
        let n = ix.counts.get(id).copied().unwrap_or(0);
        let span = spans.get(&id.to_string());
        s.topics
            .push(topic_row(topic, n, span.copied(), s.sim_duration_s));
    }
    s.radio = entry(totals, "radio", path)?;
    s.events = entry(totals, "events", path)?;
    s.mode_changes = entry(totals, "mode_changes", path)?;
    sort_topics(&mut s.topics);
    Ok(s)
}

fn topic_row(topic: &str, n: u64, span_ns: Option<(u64, u64)>, duration_s: f64) -> TopicSummary {
    TopicSummary {
        topic: topic.to_string(),
        messages: n,
        rate_hz: rate_hz(n, span_ns, duration_s),
        first_s: span_ns.map(|s| s.0 as f64 * 1e-9),
        last_s: span_ns.map(|s| s.1 as f64 * 1e-9),
    }
}

/// A topic's message rate over its own span: `n - 1` intervals between its first and
/// last message (car 1's BSMs, sent at 10 Hz until its trip ended at 44 s, are 10 Hz,
/// not 441 over the recording's 140 s). Without a span (a scan that kept none), over
/// the recording's duration; 0 for a single message.
fn rate_hz(n: u64, span_ns: Option<(u64, u64)>, duration_s: f64) -> f64 {
    match span_ns {
        Some((first, last)) if last > first && n >= 2 => {
            (n - 1) as f64 / ((last - first) as f64 * 1e-9)
        }
        Some(_) => 0.0,
        None if duration_s > 0.0 => n as f64 / duration_s,
        None => 0.0,
    }
}

/// Topics in a reading order: clock, RSU, channel, plant, then vehicles by id.
fn sort_topics(topics: &mut [TopicSummary]) {
    let key = |t: &str| -> (u8, u32, String) {
        match t.strip_prefix("/vehicle/").and_then(|r| r.split_once('/')) {
            Some((id, kind)) => (1, id.parse().unwrap_or(u32::MAX), kind.to_string()),
            None => (0, 0, t.to_string()),
        }
    };
    topics.sort_by_key(|t| key(&t.topic));
}

/// One streaming pass: for a file cut short, one without `run_totals`, or one whose
/// summary section is damaged.
fn scan(path: &Path, bytes: u64) -> Result<Summary> {
    let mut run = BTreeMap::new();
    let mut per_topic: BTreeMap<String, (u64, u64, u64)> = BTreeMap::new();
    let mut radio = RadioTally::default();
    let mut events: BTreeMap<String, u64> = BTreeMap::new();
    let mut modes: BTreeMap<String, u64> = BTreeMap::new();
    let mut messages = 0u64;
    let mut end_ns = 0u64;
    let ending = reader::for_each(path, |item| {
        match item {
            Item::Metadata(m) if m.name == RUN_METADATA => run = m.metadata.clone(),
            Item::Metadata(_) => {}
            Item::Message(msg) => {
                messages += 1;
                end_ns = end_ns.max(msg.log_time);
                let t = msg.channel.topic.as_str();
                let e = per_topic
                    .entry(t.to_string())
                    .or_insert((0, msg.log_time, msg.log_time));
                e.0 += 1;
                e.1 = e.1.min(msg.log_time);
                e.2 = e.2.max(msg.log_time);
                if t == topic::SPAT || t == topic::MAP || t.ends_with("/bsm") {
                    radio.broadcast();
                } else if t == topic::DECISIONS {
                    radio.outcomes(&DecisionOutcomes::decode(&msg.data, t)?);
                } else if t == topic::EVENTS {
                    let e: PlantEvent = serde_json::from_slice(&msg.data)
                        .with_context(|| format!("decoding a message on {t}"))?;
                    if let EventKind::ModeChange { reason, .. } = &e.kind {
                        *modes.entry(reason.name().to_string()).or_insert(0) += 1;
                    }
                    *events.entry(e.kind.name().to_string()).or_insert(0) += 1;
                }
            }
        }
        Ok(true)
    })?;
    let mut s = identity(path, bytes, &run);
    s.answered_from = "full scan";
    s.complete = ending.is_complete();
    s.warning = ending.warning(path);
    s.sim_duration_s = end_ns as f64 * 1e-9;
    s.messages = messages;
    s.topics = per_topic
        .iter()
        .map(|(t, (n, a, b))| topic_row(t, *n, Some((*a, *b)), s.sim_duration_s))
        .collect();
    sort_topics(&mut s.topics);
    s.radio = radio;
    s.events = events;
    s.mode_changes = modes;
    Ok(s)
}

/// Date, processes and run id from `<file>.run.json`, when it is beside the file.
fn manifest(path: &Path, s: &mut Summary) {
    let side = crate::recording::writer::manifest_path(path);
    let Ok(text) = std::fs::read_to_string(&side) else {
        return;
    };
    /// The manifest's fields the summary shows (the launcher writes more).
    #[derive(serde::Deserialize)]
    struct Side {
        recorded_at_utc: Option<String>,
        processes: Option<Vec<serde::de::IgnoredAny>>,
        run_id: Option<String>,
    }
    let Ok(v) = serde_json::from_str::<Side>(&text) else {
        return;
    };
    s.recorded_at_utc = v.recorded_at_utc;
    s.processes = v.processes.as_ref().map(Vec::len);
    s.run_id = v.run_id;
}

/// The human-readable summary.
pub fn render(s: &Summary) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let state = if s.complete { "complete" } else { "CUT SHORT" };
    let _ = writeln!(
        o,
        "recording  {} ({:.1} MB, {state}; answered from the {})",
        s.file,
        s.bytes as f64 / 1e6,
        s.answered_from
    );
    let _ = writeln!(
        o,
        "run        fleet {} ({} cars), policy {}, seed {}, step {} s, faults {}, plant {}",
        s.fleet,
        s.cars,
        s.policy,
        s.seed.map_or_else(|| "?".into(), |v| v.to_string()),
        s.step_s.map_or_else(|| "?".into(), |v| v.to_string()),
        s.faults,
        s.version
    );
    let _ = writeln!(
        o,
        "recorded   {}, {} processes{}",
        s.recorded_at_utc
            .as_deref()
            .unwrap_or("(no manifest beside the file)"),
        s.processes.map_or("?".into(), |n| n.to_string()),
        s.run_id
            .as_ref()
            .map_or(String::new(), |r| format!(" (run {r})"))
    );
    let _ = writeln!(
        o,
        "sim time   {:.2} s, {} messages on {} topics",
        s.sim_duration_s,
        s.messages,
        s.topics.len()
    );
    let r = &s.radio;
    let dropped = if r.dropped.is_empty() {
        "none".to_string()
    } else {
        r.dropped
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let _ = writeln!(
        o,
        "radio      {} sent; {} receptions: {} delivered ({:.1} %); dropped: {dropped}",
        r.sent,
        r.receptions,
        r.delivered,
        if r.receptions == 0 {
            0.0
        } else {
            100.0 * r.delivered as f64 / r.receptions as f64
        }
    );
    let list = |m: &BTreeMap<String, u64>| {
        if m.is_empty() {
            "none".to_string()
        } else {
            m.iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        }
    };
    let _ = writeln!(o, "events     {}", list(&s.events));
    let _ = writeln!(o, "modes      changes by reason: {}", list(&s.mode_changes));
    let _ = writeln!(
        o,
        "\n{:<24} {:>9} {:>9} {:>9} {:>9}",
        "topic", "messages", "rate_hz", "first_s", "last_s"
    );
    let t = |x: Option<f64>| x.map_or("-".into(), |x| format!("{x:.2}"));
    for row in &s.topics {
        let _ = writeln!(
            o,
            "{:<24} {:>9} {:>9.1} {:>9} {:>9}",
            row.topic,
            row.messages,
            row.rate_hz,
            t(row.first_s),
            t(row.last_s)
        );
    }
    if let Some(w) = &s.warning {
        let _ = writeln!(o, "\n{w}");
    }
    o
}
