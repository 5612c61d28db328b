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
use serde::{Deserialize, Serialize};
use shared::msg::{Bsm, Command, Decision, Map, PlanEntry, Sensed, Spat, Tick};

use crate::recording::foxglove;
use crate::recording::scene::{Delivery, Scene, SceneSetup, SceneTopic};
use crate::recording::tap::{Catalog, Tap};
use crate::recording::totals::Totals;
use crate::world::PlantEvent;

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
    /// One receiver's decisions of tick `k`: `len` decisions from `start` in the
    /// batch's decision buffer (a fixed-size record, so the queue holds no Vec).
    Decisions {
        receiver: u32,
        start: u32,
        len: u32,
    },
    Event(PlantEvent),
}

/// The recorded form of one receiver's channel decisions in one tick (topic
/// `/channel/decisions`): one column per field of `shared::msg::Decision`, element
/// `i` of every column being decision `i`, in the order of
/// `shared::radio::sort_decisions`. Columns rather than one message per decision: at
/// 256 cars a BSM tick has 65 000 decisions, and a message each (with its keys, its
/// header and its index entry) made the recorder, not the emulator, the limit.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct DecisionBatch {
    /// Tick the decisions were made in (the message's log time).
    pub k: u64,
    pub receiver: u32,
    /// Tick each message was sent in.
    pub sent_k: Vec<u64>,
    pub sender: Vec<u32>,
    /// The message's sequence number (BSM/SPaT/MAP msgCnt, plan revision).
    pub seq: Vec<u32>,
    /// `MsgClass as u8`: 0 BSM, 1 SPaT, 2 MAP, 3 plan.
    pub class: Vec<u8>,
    /// 1 delivered, 0 dropped.
    pub delivered: Vec<u8>,
    /// `DropReason as u8` + 1 when dropped, 0 when delivered.
    pub reason: Vec<u8>,
    /// Latency in plant ticks when delivered.
    pub latency_ticks: Vec<u32>,
    /// True distance between the antennas at send time.
    pub distance_m: Vec<f64>,
}

impl DecisionBatch {
    /// The recorded form of `d` (the writer streams the same JSON without building
    /// it, `DecisionColumns`; tests build it).
    pub fn of(k: u64, receiver: u32, d: &[Decision]) -> Self {
        Self {
            k,
            receiver,
            sent_k: d.iter().map(|x| x.sent_k).collect(),
            sender: d.iter().map(|x| x.sender).collect(),
            seq: d.iter().map(|x| x.seq).collect(),
            class: d.iter().map(|x| x.class).collect(),
            delivered: d.iter().map(|x| x.delivered).collect(),
            reason: d.iter().map(|x| x.reason).collect(),
            latency_ticks: d.iter().map(|x| x.latency_ticks).collect(),
            distance_m: d.iter().map(|x| x.distance_m).collect(),
        }
    }
}

/// Serialises as a [`DecisionBatch`] straight from the decisions, without building
/// its columns.
struct DecisionColumns<'a> {
    k: u64,
    receiver: u32,
    d: &'a [Decision],
}

impl Serialize for DecisionColumns<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        struct Col<'a, T, F: Fn(&Decision) -> T>(&'a [Decision], F);
        impl<T: Serialize, F: Fn(&Decision) -> T> Serialize for Col<'_, T, F> {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.collect_seq(self.0.iter().map(&self.1))
            }
        }
        let d = self.d;
        let mut st = s.serialize_struct("DecisionBatch", 10)?;
        st.serialize_field("k", &self.k)?;
        st.serialize_field("receiver", &self.receiver)?;
        st.serialize_field("sent_k", &Col(d, |x| x.sent_k))?;
        st.serialize_field("sender", &Col(d, |x| x.sender))?;
        st.serialize_field("seq", &Col(d, |x| x.seq))?;
        st.serialize_field("class", &Col(d, |x| x.class))?;
        st.serialize_field("delivered", &Col(d, |x| x.delivered))?;
        st.serialize_field("reason", &Col(d, |x| x.reason))?;
        st.serialize_field("latency_ticks", &Col(d, |x| x.latency_ticks))?;
        st.serialize_field("distance_m", &Col(d, |x| x.distance_m))?;
        st.end()
    }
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

/// The run's manifest beside a recording: `<recording>.run.json` (the one place that
/// names it; the recording itself holds nothing that differs between identical runs).
pub fn manifest_path(recording: &std::path::Path) -> std::path::PathBuf {
    std::path::PathBuf::from(format!("{}.run.json", recording.display()))
}

/// Name of the metadata record holding the run's description.
pub const RUN_METADATA: &str = "run";

/// The run's description, written as MCAP metadata.
#[derive(Debug, Clone)]
pub struct RunInfo {
    pub fleet_toml: String,
    pub fleet_source: String,
    pub policy: shared::policy::Policy,
    pub seed: u64,
    pub step_s: f64,
    pub faults_toml: String,
    pub faults_source: String,
    pub car_ids: Vec<u32>,
    /// The scene topics' scenario (`recording::scene`); None: no scene topics
    /// (`plant run --no-scene`).
    pub scene: Option<SceneSetup>,
}

pub struct Recorder {
    tx: Option<Sender<Batch>>,
    /// Emptied batches coming back from the writer: the loop reuses them, so recording
    /// allocates nothing per tick (Performance issue).
    free: Option<Receiver<Batch>>,
    batch: Batch,
    lag: RecorderLag,
    handle: Option<JoinHandle<Result<()>>>,
    /// Hand a batch over at least every this many ticks (0: only when full). A live
    /// viewer sees the run no later than this; the file is the same either way.
    every_ticks: u64,
    pub path: PathBuf,
}

/// Records handed to the writer in one go. A tick's records go in a batch of many
/// ticks, so the writer thread wakes once per batch, not once per message.
#[derive(Default)]
struct Batch {
    records: Vec<(u64, Record)>,
    /// What the batch's `Record::Decisions` point into.
    decisions: Vec<Decision>,
}

impl Batch {
    fn with_capacity(decisions: usize) -> Self {
        Self {
            records: Vec::with_capacity(BATCH_RECORDS),
            decisions: Vec::with_capacity(decisions),
        }
    }
}

/// Records per batch: at 16 cars about 80 ticks, at 256 cars about 4.
const BATCH_RECORDS: usize = 4096;

/// Decisions per batch (at least two receivers' worth of the largest tick).
const BATCH_DECISIONS: usize = 1 << 15;

/// Batches in the plant's hands and the writer's together. When all are queued the
/// loop waits for the writer (never drops): the queue is bounded at
/// `BATCHES * BATCH_RECORDS` records.
pub const BATCHES: usize = 8;

/// How far the writer fell behind the lockstep loop, for the run's report.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RecorderLag {
    /// Most batches queued and not yet written at a hand-over (at most `BATCHES`).
    pub max_batches_queued: usize,
    /// Queue bound, in batches.
    pub batches: usize,
    /// Wall time the loop waited for the writer to free a batch.
    pub blocked_s: f64,
}

/// Uncompressed bytes per chunk. The writer keeps one chunk index per chunk for the
/// summary section (a few kB: an offset per channel), the one part of the plant's
/// memory that grows with a run; 4 MiB chunks keep that to tens of MB for an hour of
/// 64 cars. A recording cut short loses at most its last chunk (under a second of
/// sim time at 64 cars, a few at 16).
pub const CHUNK_BYTES: u64 = 4 << 20;

/// zstd level of the chunks. Level 1 compresses this JSON to within a few per cent of
/// the default level 3 at well under half its CPU time, which on a 2-core machine is
/// taken from the run's own processes.
const ZSTD_LEVEL: u32 = 1;

impl Recorder {
    /// A recorder that records nothing (`plant bench` with recording off).
    pub fn disabled(path: &Path) -> Self {
        Self {
            tx: None,
            free: None,
            batch: Batch::default(),
            lag: RecorderLag::default(),
            handle: None,
            every_ticks: 0,
            path: path.to_path_buf(),
        }
    }

    pub fn start(path: &Path, info: RunInfo) -> Result<Self> {
        Self::start_with_tap(path, info, None)
    }

    /// A recorder whose writer also hands every message to `tap` (`--live`).
    pub fn start_with_tap(path: &Path, info: RunInfo, tap: Option<Box<dyn Tap>>) -> Result<Self> {
        // A receiver decides at most one message per sender and class a tick.
        let decisions = BATCH_DECISIONS.max(4 * (info.car_ids.len() + 16));
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating the recording folder {}", dir.display()))?;
        }
        // The manifest of an earlier recording at this path says that one finished: it
        // goes before the new one is begun (a resumed sweep keeps only runs that have
        // one).
        match std::fs::remove_file(manifest_path(path)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(anyhow::Error::new(e).context(format!(
                    "removing the manifest of the earlier recording {}",
                    path.display()
                )));
            }
            _ => {}
        }
        let file = File::create(path)
            .with_context(|| format!("creating the recording {}", path.display()))?;
        let (tx, rx) = crossbeam_channel::bounded(BATCHES);
        let (free_tx, free_rx) = crossbeam_channel::bounded(BATCHES);
        for _ in 1..BATCHES {
            let _ = free_tx.send(Batch::with_capacity(decisions));
        }
        let shown = path.display().to_string();
        let handle = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                yield_to_the_lockstep();
                write_all(BufWriter::new(file), &info, rx, free_tx, tap)
                    .with_context(|| format!("writing the recording {shown}"))
            })
            .context("starting the recorder thread")?;
        Ok(Self {
            tx: Some(tx),
            free: Some(free_rx),
            batch: Batch::with_capacity(decisions),
            lag: RecorderLag {
                batches: BATCHES,
                ..RecorderLag::default()
            },
            handle: Some(handle),
            every_ticks: 0,
            path: path.to_path_buf(),
        })
    }

    /// Hand over what is batched at least every `ticks` ticks (`--live`: 10, so a
    /// viewer is at most 0.1 s of sim time behind the writer).
    pub fn hand_over_every(&mut self, ticks: u64) {
        self.every_ticks = ticks;
    }

    pub fn record(&mut self, k: u64, r: Record) {
        if self.tx.is_none() {
            return;
        }
        if self.every_ticks > 0
            && matches!(r, Record::Tick(_))
            && k.is_multiple_of(self.every_ticks)
            && !self.batch.records.is_empty()
        {
            self.hand_over();
        }
        self.batch.records.push((k, r));
        if self.batch.records.len() >= BATCH_RECORDS {
            self.hand_over();
        }
    }

    /// Record one receiver's decisions of tick `k` (in recording order).
    pub fn record_decisions(&mut self, k: u64, receiver: u32, d: &[Decision]) {
        if self.tx.is_none() || d.is_empty() {
            return;
        }
        let b = &self.batch.decisions;
        if b.len() + d.len() > b.capacity() && !b.is_empty() {
            self.hand_over();
        }
        let start = self.batch.decisions.len() as u32;
        self.batch.decisions.extend_from_slice(d);
        self.record(
            k,
            Record::Decisions {
                receiver,
                start,
                len: d.len() as u32,
            },
        );
    }

    fn hand_over(&mut self) {
        let (Some(tx), Some(free)) = (&self.tx, &self.free) else {
            return;
        };
        let t = std::time::Instant::now();
        let mut waited = false;
        // Polled rather than a blocking recv: crossbeam's first blocking wait on a
        // thread allocates, and the loop must not (a sleep does not). While the loop
        // sleeps the run's processes wait for the tick, so the writer has the cores.
        let next = loop {
            match free.try_recv() {
                Ok(b) => break b,
                Err(crossbeam_channel::TryRecvError::Empty) => {
                    waited = true;
                    std::thread::sleep(std::time::Duration::from_micros(100));
                }
                // The writer died; finish() reports why.
                Err(crossbeam_channel::TryRecvError::Disconnected) => break Batch::default(),
            }
        };
        if waited {
            self.lag.blocked_s += t.elapsed().as_secs_f64();
        }
        let full = std::mem::replace(&mut self.batch, next);
        // A send fails only when the writer died; finish() reports why.
        let _ = tx.send(full);
        self.lag.max_batches_queued = self.lag.max_batches_queued.max(tx.len());
    }

    /// Hand over what is batched, close the queue, let the writer drain it and write
    /// the summary and footer.
    pub fn finish(mut self) -> Result<(PathBuf, RecorderLag)> {
        if !self.batch.records.is_empty() {
            let full = std::mem::take(&mut self.batch);
            if let Some(tx) = &self.tx {
                let _ = tx.send(full);
            }
        }
        self.tx.take();
        if let Some(h) = self.handle.take() {
            h.join()
                .map_err(|_| anyhow::anyhow!("the recorder thread panicked"))??;
        }
        Ok((self.path.clone(), self.lag))
    }
}

/// The writer is background work: at the lowest priority it runs in the time the
/// lockstep leaves idle (the plant's own step, the wake-ups between processes) and
/// never preempts a vehicle on the run's critical path. If it falls behind, the
/// bounded queue makes the loop wait for it, and then it has the cores to itself.
fn yield_to_the_lockstep() {
    // SAFETY: sched_setscheduler on the calling thread (pid 0) with a plain struct.
    unsafe {
        let param = libc::sched_param { sched_priority: 0 };
        libc::sched_setscheduler(0, libc::SCHED_IDLE, &param);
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
    /// The scene topics' builder and channels (in `SceneTopic::ALL`'s order).
    scene: Option<(Scene, Vec<u16>)>,
    /// Log time of tick k is k * step_s.
    step_s: f64,
    /// `--live`: every message also goes to it.
    tap: Option<Box<dyn Tap>>,
    /// One message's JSON, reused.
    buf: Vec<u8>,
}

fn schema_json<T: JsonSchema>() -> Vec<u8> {
    serde_json::to_vec(&schemars::schema_for!(T)).expect("a derived schema serialises")
}

fn write_all(
    out: BufWriter<File>,
    info: &RunInfo,
    rx: Receiver<Batch>,
    free: Sender<Batch>,
    mut tap: Option<Box<dyn Tap>>,
) -> Result<()> {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(ZSTD_LEVEL)
        .chunk_size(Some(CHUNK_BYTES))
        .profile("")
        .library(concat!("v2x-emulator plant ", env!("CARGO_PKG_VERSION")))
        .create(out)?;

    let mut meta = BTreeMap::new();
    meta.insert("fleet_toml".to_string(), info.fleet_toml.clone());
    meta.insert("fleet_source".to_string(), info.fleet_source.clone());
    meta.insert("policy".to_string(), info.policy.name().to_string());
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

    let mut cat = Catalog::new(tap.is_some());
    let s_tick = cat.schema(&mut w, "v2x.Tick", &schema_json::<Tick>())?;
    let s_sensed = cat.schema(&mut w, "v2x.Sensed", &schema_json::<Sensed>())?;
    let s_cmd = cat.schema(&mut w, "v2x.Command", &schema_json::<Command>())?;
    let s_bsm = cat.schema(&mut w, "v2x.Bsm", &schema_json::<Bsm>())?;
    let s_spat = cat.schema(&mut w, "v2x.Spat", &schema_json::<Spat>())?;
    let s_map = cat.schema(&mut w, "v2x.Map", &schema_json::<Map>())?;
    let s_plan = cat.schema(&mut w, "v2x.PlanEntry", &schema_json::<PlanEntry>())?;
    let s_event = cat.schema(&mut w, "v2x.PlantEvent", &schema_json::<PlantEvent>())?;
    let s_decision = cat.schema(&mut w, "v2x.DecisionBatch", &schema_json::<DecisionBatch>())?;
    let scene = add_scene_channels(&mut w, &mut cat, info)?;
    let mut ch = Channels {
        clock: cat.channel(&mut w, topic::CLOCK, s_tick)?,
        spat: cat.channel(&mut w, topic::SPAT, s_spat)?,
        map: cat.channel(&mut w, topic::MAP, s_map)?,
        plan: cat.channel(&mut w, topic::PLAN, s_plan)?,
        events: cat.channel(&mut w, topic::EVENTS, s_event)?,
        decisions: cat.channel(&mut w, topic::DECISIONS, s_decision)?,
        sensed: Vec::new(),
        cmd: Vec::new(),
        bsm: Vec::new(),
        seq: BTreeMap::new(),
        scene,
        step_s: info.step_s,
        tap: None,
        buf: Vec::with_capacity(4096),
    };
    for &id in &info.car_ids {
        ch.sensed
            .push(cat.channel(&mut w, &topic::sensed(id), s_sensed)?);
        ch.cmd.push(cat.channel(&mut w, &topic::cmd(id), s_cmd)?);
        ch.bsm.push(cat.channel(&mut w, &topic::bsm(id), s_bsm)?);
    }
    if let Some(t) = &mut tap {
        t.advertise(cat.into_channels());
    }
    ch.tap = tap;

    let mut totals = Totals::default();
    for mut batch in rx {
        for (k, record) in batch.records.drain(..) {
            write_one(&mut w, &mut ch, &mut totals, k, record, &batch.decisions)?;
        }
        batch.decisions.clear();
        // The loop may have finished with its pool; then the batch is simply dropped.
        let _ = free.try_send(batch);
    }
    if let Some((scene, _)) = &mut ch.scene {
        scene.finish();
    }
    write_scene(&mut w, &mut ch, &mut totals)?;
    // What `plant inspect summary` needs beyond the MCAP statistics, so that it can
    // answer from the summary section without reading the chunks.
    w.write_metadata(&mcap::records::Metadata {
        name: RUN_TOTALS_METADATA.to_string(),
        metadata: totals.into_metadata(),
    })?;
    w.finish()?;
    Ok(())
}

fn write_one(
    w: &mut mcap::Writer<BufWriter<File>>,
    ch: &mut Channels,
    totals: &mut Totals,
    k: u64,
    record: Record,
    decisions: &[Decision],
) -> Result<()> {
    if let Some((scene, _)) = &mut ch.scene {
        scene.observe(k, &record);
        if let Record::Decisions { start, len, .. } = &record {
            scene.decisions(&decisions[*start as usize..(*start + *len) as usize]);
        }
    }
    // A tick's record closes the tick before: its scene goes first, in time order.
    write_scene(w, ch, totals)?;
    {
        let mut buf = std::mem::take(&mut ch.buf);
        buf.clear();
        let channel = match &record {
            Record::Tick(m) => serde_json::to_writer(&mut buf, m).map(|_| ch.clock),
            Record::Sensed(i, m) => serde_json::to_writer(&mut buf, m).map(|_| ch.sensed[*i]),
            Record::Command(i, m) => serde_json::to_writer(&mut buf, m).map(|_| ch.cmd[*i]),
            Record::Bsm(i, m) => serde_json::to_writer(&mut buf, m).map(|_| ch.bsm[*i]),
            Record::Spat(m) => serde_json::to_writer(&mut buf, m).map(|_| ch.spat),
            Record::Map(m) => serde_json::to_writer(&mut buf, m).map(|_| ch.map),
            Record::Plan(m) => serde_json::to_writer(&mut buf, m).map(|_| ch.plan),
            Record::Decisions {
                receiver,
                start,
                len,
            } => {
                let d = &decisions[*start as usize..(*start + *len) as usize];
                totals.count_decisions(d);
                let cols = DecisionColumns {
                    k,
                    receiver: *receiver,
                    d,
                };
                serde_json::to_writer(&mut buf, &cols).map(|_| ch.decisions)
            }
            Record::Event(m) => serde_json::to_writer(&mut buf, m).map(|_| ch.events),
        }?;
        let time_ns = (k as f64 * ch.step_s * 1e9).round() as u64;
        totals.count(channel, time_ns, &record);
        write_message(w, &mut ch.seq, &mut ch.tap, channel, time_ns, &buf)?;
        ch.buf = buf;
    }
    Ok(())
}

/// The scene topics' schemas and channels, and their builder (None: `--no-scene`).
fn add_scene_channels(
    w: &mut mcap::Writer<BufWriter<File>>,
    cat: &mut Catalog,
    info: &RunInfo,
) -> Result<Option<(Scene, Vec<u16>)>> {
    Ok(match &info.scene {
        None => None,
        Some(setup) => {
            let s_update = cat.schema(
                w,
                foxglove::SCENE_UPDATE,
                foxglove::SCENE_UPDATE_SCHEMA.as_bytes(),
            )?;
            let s_tf = cat.schema(
                w,
                foxglove::FRAME_TRANSFORMS,
                foxglove::FRAME_TRANSFORMS_SCHEMA.as_bytes(),
            )?;
            let s_delivery = cat.schema(w, "v2x.Delivery", &schema_json::<Delivery>())?;
            let mut ids = Vec::new();
            for t in SceneTopic::ALL {
                let schema = match t {
                    SceneTopic::Road | SceneTopic::Signals | SceneTopic::Cars => s_update,
                    SceneTopic::Transforms => s_tf,
                    SceneTopic::Delivery => s_delivery,
                };
                ids.push(cat.channel(w, t.topic(), schema)?);
            }
            Some((Scene::new(setup.clone(), info.step_s), ids))
        }
    })
}

/// Write the scene messages made so far.
fn write_scene(
    w: &mut mcap::Writer<BufWriter<File>>,
    ch: &mut Channels,
    totals: &mut Totals,
) -> Result<()> {
    let Some((scene, ids)) = &mut ch.scene else {
        return Ok(());
    };
    for m in scene.drain() {
        let channel = ids[m.topic as usize];
        totals.span(channel, m.time_ns);
        write_message(w, &mut ch.seq, &mut ch.tap, channel, m.time_ns, &m.json)?;
    }
    Ok(())
}

/// One message to the file, and to the tap if there is one.
fn write_message(
    w: &mut mcap::Writer<BufWriter<File>>,
    seqs: &mut BTreeMap<u16, u32>,
    tap: &mut Option<Box<dyn Tap>>,
    channel: u16,
    time_ns: u64,
    data: &[u8],
) -> Result<()> {
    if let Some(t) = tap {
        t.message(channel, time_ns, data);
    }
    let seq = seqs.entry(channel).or_insert(0);
    *seq += 1;
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: channel,
            sequence: *seq,
            log_time: time_ns,
            publish_time: time_ns,
        },
        data,
    )?;
    Ok(())
}

/// Name of the metadata record written at the end of a run with its totals.
pub const RUN_TOTALS_METADATA: &str = "run_totals";

#[cfg(test)]
mod tests {
    use super::*;

    /// Reading a batch back, decision by decision (only the tests need it: the
    /// readers of the product take the columns they use).
    impl DecisionBatch {
        fn len(&self) -> usize {
            self.sender.len()
        }

        /// Decision `i`, as the receiver made it. Panics if `i` is out of range or the
        /// columns differ in length (check with [`Self::columns_agree`] first).
        fn get(&self, i: usize) -> Decision {
            Decision {
                sent_k: self.sent_k[i],
                sender: self.sender[i],
                receiver: self.receiver,
                seq: self.seq[i],
                class: self.class[i],
                delivered: self.delivered[i],
                reason: self.reason[i],
                _pad: 0,
                latency_ticks: self.latency_ticks[i],
                _pad2: 0,
                distance_m: self.distance_m[i],
            }
        }

        /// Whether every column has the same length (a damaged file may say otherwise).
        fn columns_agree(&self) -> bool {
            let n = self.len();
            [
                self.sent_k.len(),
                self.seq.len(),
                self.class.len(),
                self.delivered.len(),
                self.reason.len(),
                self.latency_ticks.len(),
                self.distance_m.len(),
            ]
            .iter()
            .all(|&l| l == n)
        }
    }

    fn some_decisions() -> Vec<Decision> {
        (0..5u32)
            .map(|i| Decision {
                sent_k: 100 + u64::from(i % 2),
                sender: 10 + i,
                receiver: 3,
                seq: 7 * i,
                class: (i % 4) as u8,
                delivered: (i % 2) as u8,
                reason: if i % 2 == 1 { 0 } else { 2 },
                latency_ticks: i,
                distance_m: 12.5 * f64::from(i) + 0.1,
                ..Decision::default()
            })
            .collect()
    }

    /// What the writer streams out of the decisions is exactly a `DecisionBatch`, and
    /// reads back decision for decision.
    #[test]
    fn decision_columns_serialise_as_a_decision_batch() {
        let d = some_decisions();
        let streamed = serde_json::to_string(&DecisionColumns {
            k: 101,
            receiver: 3,
            d: &d,
        })
        .unwrap();
        let built = serde_json::to_string(&DecisionBatch::of(101, 3, &d)).unwrap();
        assert_eq!(streamed, built);
        let back: DecisionBatch = serde_json::from_str(&streamed).unwrap();
        assert!(back.columns_agree());
        assert_eq!(back.len(), d.len());
        for (i, want) in d.iter().enumerate() {
            assert_eq!(back.get(i), *want);
        }
    }

    #[test]
    fn a_batch_with_ragged_columns_is_told_apart() {
        let mut b = DecisionBatch::of(1, 3, &some_decisions());
        assert!(b.columns_agree());
        b.distance_m.pop();
        assert!(!b.columns_agree());
    }
}
