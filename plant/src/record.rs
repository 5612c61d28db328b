//! The MCAP recorder: a writer thread fed through a bounded crossbeam channel, so the
//! lockstep loop only copies fixed-size messages into a queue. One MCAP channel per
//! topic, `json` messages with a `jsonschema` schema per type, log time = sim time in
//! ns, zstd chunks, summary and indexes. The run's description (fleet, policy, seed,
//! step, fault plan, version) goes in as metadata and the fleet file and fault plan as
//! attachments.
//!
//! Nothing here reads the wall clock: the file is a pure function of what it is fed.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

use anyhow::{Context, Result};
use crossbeam_channel::{Receiver, Sender};
use schemars::JsonSchema;
use shared::msg::{Bsm, Command, Decision, Map, PlanEntry, Sensed, Spat, Tick};

use crate::physics::PlantEvent;

/// What the lockstep loop hands the writer. `k` is the tick it belongs to.
#[derive(Debug, Clone)]
pub enum Record {
    Tick(Tick),
    Sensed(usize, Sensed),
    Command(usize, Command),
    Bsm(usize, Bsm),
    Spat(Spat),
    Map(Map),
    Plan(PlanEntry),
    Decision(Decision),
    Event(PlantEvent),
}

/// Topic names: the contract between the recorder and every reader.
pub mod topic {
    pub const CLOCK: &str = "/clock";
    pub const SPAT: &str = "/rsu/spat";
    pub const MAP: &str = "/rsu/map";
    pub const PLAN: &str = "/rsu/plan";
    pub const EVENTS: &str = "/plant/events";
    pub const DECISIONS: &str = "/channel/decisions";
    pub fn sensed(id: u32) -> String {
        format!("/vehicle/{id}/sensed")
    }
    pub fn cmd(id: u32) -> String {
        format!("/vehicle/{id}/cmd")
    }
    pub fn bsm(id: u32) -> String {
        format!("/vehicle/{id}/bsm")
    }
}

/// Name of the metadata record holding the run's description.
pub const RUN_METADATA: &str = "run";

/// The run's description, written as MCAP metadata.
#[derive(Debug, Clone)]
pub struct RunInfo {
    pub fleet_toml: String,
    pub fleet_source: String,
    pub policy: String,
    pub seed: u64,
    pub step_s: f64,
    pub faults_toml: String,
    pub faults_source: String,
    pub car_ids: Vec<u32>,
}

pub struct Recorder {
    tx: Option<Sender<(u64, Record)>>,
    handle: Option<JoinHandle<Result<()>>>,
    pub path: PathBuf,
}

/// Enough for several seconds of a large fleet; the loop blocks (never drops) if the
/// writer falls that far behind.
const QUEUE_CAPACITY: usize = 1 << 16;

/// Uncompressed bytes per chunk. The writer keeps one chunk index per chunk for the
/// summary section (a few kB: an offset per channel), the one part of the plant's
/// memory that grows with a run; 4 MiB chunks keep that to tens of MB for an hour of
/// 64 cars. A recording cut short loses at most its last chunk (under a second of
/// sim time at 64 cars, a few at 16).
pub const CHUNK_BYTES: u64 = 4 << 20;

impl Recorder {
    /// A recorder that records nothing (`plant bench` with recording off).
    pub fn disabled(path: &Path) -> Self {
        Self {
            tx: None,
            handle: None,
            path: path.to_path_buf(),
        }
    }

    pub fn start(path: &Path, info: RunInfo) -> Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating the recording folder {}", dir.display()))?;
        }
        let file = File::create(path)
            .with_context(|| format!("creating the recording {}", path.display()))?;
        let (tx, rx) = crossbeam_channel::bounded(QUEUE_CAPACITY);
        let shown = path.display().to_string();
        let handle = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                write_all(BufWriter::new(file), &info, rx)
                    .with_context(|| format!("writing the recording {shown}"))
            })
            .context("starting the recorder thread")?;
        Ok(Self {
            tx: Some(tx),
            handle: Some(handle),
            path: path.to_path_buf(),
        })
    }

    pub fn record(&self, k: u64, r: Record) {
        if let Some(tx) = &self.tx {
            // A send fails only when the writer died; finish() reports why.
            let _ = tx.send((k, r));
        }
    }

    /// Close the queue, let the writer drain it and write the summary and footer.
    pub fn finish(mut self) -> Result<PathBuf> {
        self.tx.take();
        if let Some(h) = self.handle.take() {
            h.join()
                .map_err(|_| anyhow::anyhow!("the recorder thread panicked"))??;
        }
        Ok(self.path.clone())
    }
}

struct Channels {
    clock: u16,
    spat: u16,
    map: u16,
    plan: u16,
    events: u16,
    decisions: u16,
    sensed: Vec<u16>,
    cmd: Vec<u16>,
    bsm: Vec<u16>,
    seq: BTreeMap<u16, u32>,
}

fn schema_json<T: JsonSchema>() -> Vec<u8> {
    serde_json::to_vec(&schemars::schema_for!(T)).expect("a derived schema serialises")
}

fn write_all(out: BufWriter<File>, info: &RunInfo, rx: Receiver<(u64, Record)>) -> Result<()> {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(CHUNK_BYTES))
        .profile("")
        .library(concat!("v2x-emulator plant ", env!("CARGO_PKG_VERSION")))
        .create(out)?;

    let mut meta = BTreeMap::new();
    meta.insert("fleet_toml".to_string(), info.fleet_toml.clone());
    meta.insert("fleet_source".to_string(), info.fleet_source.clone());
    meta.insert("policy".to_string(), info.policy.clone());
    meta.insert("seed".to_string(), info.seed.to_string());
    meta.insert("step_s".to_string(), info.step_s.to_string());
    meta.insert("faults_toml".to_string(), info.faults_toml.clone());
    meta.insert("faults_source".to_string(), info.faults_source.clone());
    meta.insert("version".to_string(), env!("CARGO_PKG_VERSION").to_string());
    w.write_metadata(&mcap::records::Metadata {
        name: RUN_METADATA.to_string(),
        metadata: meta,
    })?;
    w.attach(&mcap::Attachment {
        log_time: 0,
        create_time: 0,
        name: "fleet.toml".into(),
        media_type: "application/toml".into(),
        data: std::borrow::Cow::Borrowed(info.fleet_toml.as_bytes()),
    })?;
    w.attach(&mcap::Attachment {
        log_time: 0,
        create_time: 0,
        name: "faults.toml".into(),
        media_type: "application/toml".into(),
        data: std::borrow::Cow::Borrowed(info.faults_toml.as_bytes()),
    })?;

    let add = |w: &mut mcap::Writer<BufWriter<File>>, topic: &str, schema: u16| {
        w.add_channel(schema, topic, "json", &BTreeMap::new())
    };
    let s_tick = w.add_schema("v2x.Tick", "jsonschema", &schema_json::<Tick>())?;
    let s_sensed = w.add_schema("v2x.Sensed", "jsonschema", &schema_json::<Sensed>())?;
    let s_cmd = w.add_schema("v2x.Command", "jsonschema", &schema_json::<Command>())?;
    let s_bsm = w.add_schema("v2x.Bsm", "jsonschema", &schema_json::<Bsm>())?;
    let s_spat = w.add_schema("v2x.Spat", "jsonschema", &schema_json::<Spat>())?;
    let s_map = w.add_schema("v2x.Map", "jsonschema", &schema_json::<Map>())?;
    let s_plan = w.add_schema("v2x.PlanEntry", "jsonschema", &schema_json::<PlanEntry>())?;
    let s_event = w.add_schema("v2x.PlantEvent", "jsonschema", &schema_json::<PlantEvent>())?;
    let s_decision = w.add_schema("v2x.Decision", "jsonschema", &schema_json::<Decision>())?;
    let mut ch = Channels {
        clock: add(&mut w, topic::CLOCK, s_tick)?,
        spat: add(&mut w, topic::SPAT, s_spat)?,
        map: add(&mut w, topic::MAP, s_map)?,
        plan: add(&mut w, topic::PLAN, s_plan)?,
        events: add(&mut w, topic::EVENTS, s_event)?,
        decisions: add(&mut w, topic::DECISIONS, s_decision)?,
        sensed: Vec::new(),
        cmd: Vec::new(),
        bsm: Vec::new(),
        seq: BTreeMap::new(),
    };
    for &id in &info.car_ids {
        ch.sensed.push(add(&mut w, &topic::sensed(id), s_sensed)?);
        ch.cmd.push(add(&mut w, &topic::cmd(id), s_cmd)?);
        ch.bsm.push(add(&mut w, &topic::bsm(id), s_bsm)?);
    }

    let mut totals = Totals::default();
    let mut buf = Vec::with_capacity(4096);
    for (k, record) in rx {
        buf.clear();
        let channel = match &record {
            Record::Tick(m) => serde_json::to_writer(&mut buf, m).map(|_| ch.clock),
            Record::Sensed(i, m) => serde_json::to_writer(&mut buf, m).map(|_| ch.sensed[*i]),
            Record::Command(i, m) => serde_json::to_writer(&mut buf, m).map(|_| ch.cmd[*i]),
            Record::Bsm(i, m) => serde_json::to_writer(&mut buf, m).map(|_| ch.bsm[*i]),
            Record::Spat(m) => serde_json::to_writer(&mut buf, m).map(|_| ch.spat),
            Record::Map(m) => serde_json::to_writer(&mut buf, m).map(|_| ch.map),
            Record::Plan(m) => serde_json::to_writer(&mut buf, m).map(|_| ch.plan),
            Record::Decision(m) => serde_json::to_writer(&mut buf, m).map(|_| ch.decisions),
            Record::Event(m) => serde_json::to_writer(&mut buf, m).map(|_| ch.events),
        }?;
        let seq = ch.seq.entry(channel).or_insert(0);
        *seq += 1;
        let time_ns = (k as f64 * info.step_s * 1e9).round() as u64;
        totals.count(channel, time_ns, &record);
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: *seq,
                log_time: time_ns,
                publish_time: time_ns,
            },
            &buf,
        )?;
    }
    // What `plant inspect summary` needs beyond the MCAP statistics, so that it can
    // answer from the summary section without reading the chunks.
    w.write_metadata(&mcap::records::Metadata {
        name: RUN_TOTALS_METADATA.to_string(),
        metadata: totals.into_metadata(),
    })?;
    w.finish()?;
    Ok(())
}

/// Name of the metadata record written at the end of a run with its totals.
pub const RUN_TOTALS_METADATA: &str = "run_totals";

/// Counts kept while writing, for the `run_totals` metadata.
#[derive(Default)]
struct Totals {
    /// Per channel id: first and last log time (ns).
    span_ns: BTreeMap<u16, (u64, u64)>,
    sent: u64,
    receptions: u64,
    delivered: u64,
    dropped: BTreeMap<&'static str, u64>,
    events: BTreeMap<&'static str, u64>,
    mode_changes: BTreeMap<&'static str, u64>,
    last_ns: u64,
}

impl Totals {
    fn count(&mut self, channel: u16, time_ns: u64, record: &Record) {
        let span = self.span_ns.entry(channel).or_insert((time_ns, time_ns));
        span.1 = span.1.max(time_ns);
        self.last_ns = self.last_ns.max(time_ns);
        match record {
            Record::Bsm(..) | Record::Spat(_) | Record::Map(_) => self.sent += 1,
            Record::Decision(d) => {
                self.receptions += 1;
                if d.delivered == 1 {
                    self.delivered += 1;
                } else {
                    let why = shared::radio::reason_of(d.reason).map_or("unknown", |r| r.as_str());
                    *self.dropped.entry(why).or_insert(0) += 1;
                }
            }
            Record::Event(e) => {
                *self.events.entry(e.kind.name()).or_insert(0) += 1;
                if let crate::physics::EventKind::ModeChange { reason, .. } = &e.kind {
                    *self.mode_changes.entry(reason.name()).or_insert(0) += 1;
                }
            }
            _ => {}
        }
    }

    fn into_metadata(self) -> BTreeMap<String, String> {
        let spans: BTreeMap<String, (u64, u64)> = self
            .span_ns
            .iter()
            .map(|(id, span)| (id.to_string(), *span))
            .collect();
        let mut m = BTreeMap::new();
        let json = |v: serde_json::Value| v.to_string();
        m.insert("channel_span_ns".into(), json(serde_json::json!(spans)));
        m.insert(
            "radio".into(),
            json(serde_json::json!({
                "sent": self.sent,
                "receptions": self.receptions,
                "delivered": self.delivered,
                "dropped": self.dropped,
            })),
        );
        m.insert("events".into(), json(serde_json::json!(self.events)));
        m.insert(
            "mode_changes".into(),
            json(serde_json::json!(self.mode_changes)),
        );
        m.insert("sim_end_ns".into(), self.last_ns.to_string());
        m
    }
}
