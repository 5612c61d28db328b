//! Hostile recordings for everything that reads one: `inspect summary`, `dump`,
//! `metrics` and `export`, and the run metadata and fleet `compare` and `plot` start
//! from. Starting from the recordings of `tests/corpus/mcap/` (real runs, see its
//! README), each round mutates one (bit flips, bytes set to 0 or 0xFF, a field
//! overwritten with an extreme length, a span deleted or duplicated, a splice from
//! another file, a truncation) and reads it with each reader: no panic, no hang (every
//! read of a round within a time bound), and an error always names the file.
//!
//! Rounds: `V2X_FUZZ_ROUNDS` (default 300, what CI runs), or as many as fit in
//! `V2X_FUZZ_SECS` seconds. Recorded runs are in `BENCHMARKS.md` ("Hostile input").

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use plant::inspect::{dump, export, metrics, summary};
use plant::recording::reader;

/// A read of a mutated ~80 kB file that takes longer than this is a hang.
const ROUND_LIMIT: Duration = Duration::from_secs(10);

/// Values that break length and offset fields: zero, one, the limits of 8, 32 and 64
/// bit integers.
const EXTREMES: [u64; 8] = [
    0,
    1,
    0xFF,
    0x7FFF_FFFF,
    0xFFFF_FFFF,
    0x1_0000_0000,
    0x7FFF_FFFF_FFFF_FFFF,
    u64::MAX,
];

use shared::rng::XorShift64 as Rng;

fn corpus() -> Vec<(PathBuf, Vec<u8>)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/corpus/mcap");
    let mut files: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .map(|p| {
            let b = std::fs::read(&p).unwrap();
            (p, b)
        })
        .collect();
    files.sort();
    assert!(files.len() >= 3, "corpus too small: {files:?}");
    files
}

fn mutate(src: &[u8], other: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = src.to_vec();
    for _ in 0..1 + rng.below(4) {
        if b.is_empty() {
            break;
        }
        // Half the mutations land near the ends, where the header, the summary
        // section, its offsets and the footer are.
        let at = match rng.below(4) {
            0 => rng.below(b.len().min(256)),
            1 => b.len() - 1 - rng.below(b.len().min(512)),
            _ => rng.below(b.len()),
        };
        match rng.below(8) {
            0 => b[at] ^= 1 << rng.below(8),
            1 => b[at] = if rng.below(2) == 0 { 0 } else { 0xFF },
            2 => {
                let v = EXTREMES[rng.below(EXTREMES.len())].to_le_bytes();
                let width = [1, 2, 4, 8][rng.below(4)];
                for (i, byte) in v.iter().take(width).enumerate() {
                    if let Some(slot) = b.get_mut(at + i) {
                        *slot = *byte;
                    }
                }
            }
            3 => {
                let end = (at + 1 + rng.below(64)).min(b.len());
                b.drain(at..end);
            }
            4 => {
                let end = (at + 1 + rng.below(64)).min(b.len());
                let span: Vec<u8> = b[at..end].to_vec();
                b.splice(at..at, span);
            }
            5 if !other.is_empty() => {
                let from = rng.below(other.len());
                let end = (from + 1 + rng.below(4096)).min(other.len());
                let to = (at + end - from).min(b.len());
                b.splice(at..to, other[from..end].iter().copied());
            }
            6 => b.truncate(at),
            _ => {
                // A random record opcode where one may be expected.
                b[at] = rng.below(0x12) as u8;
            }
        }
    }
    b
}

/// Read `path` every way the inspector does; panics propagate to the caller.
fn read_all_ways(path: &Path, out_dir: &Path) -> Vec<String> {
    let text = |e: anyhow::Error| format!("{e:#}");
    let results = [
        summary::summarize(path).map(|_| ()).map_err(text),
        dump::dump(path, &dump::Filter::default(), &mut std::io::sink())
            .map(|_| ())
            .map_err(text),
        metrics::from_file(path).map(|_| ()).map_err(text),
        reader::run_metadata(path).map(|_| ()).map_err(text),
        reader::run_fleet(path).map(|_| ()).map_err(text),
        export::export_csv(path, out_dir).map(|_| ()).map_err(text),
    ];
    results.into_iter().filter_map(Result::err).collect()
}

fn rounds() -> (u64, Option<Duration>) {
    let secs = std::env::var("V2X_FUZZ_SECS")
        .ok()
        .and_then(|s| s.parse::<u64>().ok());
    let rounds = std::env::var("V2X_FUZZ_ROUNDS")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .unwrap_or(300);
    match secs {
        Some(s) => (u64::MAX, Some(Duration::from_secs(s))),
        None => (rounds, None),
    }
}

#[test]
fn the_corpus_reads_as_expected() {
    let dir = tempfile::tempdir().unwrap();
    for (path, _) in corpus() {
        let errors = read_all_ways(&path, dir.path());
        assert!(errors.is_empty(), "{}: {errors:?}", path.display());
        let s = summary::summarize(&path).unwrap();
        let cut = path.file_name().is_some_and(|n| n == "cut_short.mcap");
        assert_eq!(s.complete, !cut, "{}", path.display());
    }
}

/// Where the summary section of a complete recording starts and where its footer
/// does, or None for a file without a footer (cut short).
fn summary_section(b: &[u8]) -> Option<(usize, usize)> {
    // Footer: opcode, length, summary start, summary offset start, CRC; then magic.
    let footer = b.len().checked_sub(8 + 1 + 8 + 8 + 8 + 4)?;
    if !b.ends_with(mcap::MAGIC) || b[footer] != mcap::records::op::FOOTER {
        return None;
    }
    let start = u64::from_le_bytes(b[footer + 9..footer + 17].try_into().unwrap()) as usize;
    (start > 8 && start < footer).then_some((start, footer))
}

/// The offset of the first record with `opcode` in `b[from..to]`, walking records.
fn record_at(b: &[u8], from: usize, to: usize, opcode: u8) -> usize {
    let mut at = from;
    while at + 9 <= to {
        if b[at] == opcode {
            return at;
        }
        at += 9 + u64::from_le_bytes(b[at + 1..at + 9].try_into().unwrap()) as usize;
    }
    panic!("no record {opcode:#04x} in bytes {from}..{to}");
}

/// Messages per topic, as `inspect dump` writes them.
fn dumped(path: &Path) -> BTreeMap<String, u64> {
    let mut out = Vec::new();
    dump::dump(path, &dump::Filter::default(), &mut out).unwrap();
    let mut n = BTreeMap::new();
    for line in out.split(|b| *b == b'\n').filter(|l| !l.is_empty()) {
        let v: serde_json::Value = serde_json::from_slice(line).unwrap();
        let topic = v["topic"].as_str().unwrap().to_string();
        *n.entry(topic).or_insert(0) += 1;
    }
    n
}

/// Messages per topic, as the summary reports them (topics without any left out: the
/// summary section lists every channel, a scan only those it saw a message on).
fn summarized(s: &summary::Summary) -> BTreeMap<String, u64> {
    s.topics
        .iter()
        .filter(|t| t.messages > 0)
        .map(|t| (t.topic.clone(), t.messages))
        .collect()
}

#[test]
fn a_damaged_summary_section_is_not_believed() {
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("case.mcap");
    let mut files = 0;
    for (path, src) in corpus() {
        let Some((start, footer)) = summary_section(&src) else {
            continue;
        };
        files += 1;
        let name = path.display();
        let intact = summary::summarize(&path).unwrap();
        assert_eq!(intact.answered_from, "summary section", "{name}");
        let want = dumped(&path);
        assert_eq!(summarized(&intact), want, "{name}");
        let total: u64 = want.values().sum();

        // The audit's case: one bit of the statistics' message count, a plausible and
        // wrong count (+ 2^20) that only the CRC tells apart.
        let stats = record_at(&src, start, footer, mcap::records::op::STATISTICS);
        let mut damaged = src.clone();
        damaged[stats + 9 + 2] ^= 0x10;
        std::fs::write(&case, &damaged).unwrap();
        let s = summary::summarize(&case).unwrap();
        assert_eq!(s.messages, total, "{name}: the damaged statistics");
        assert_eq!(s.answered_from, "full scan", "{name}");
        let warning = s.warning.clone().unwrap_or_default();
        assert!(
            warning.contains("summary section is damaged") && warning.contains("CRC mismatch"),
            "{name}: {warning}"
        );

        // One bit anywhere in the section, or in the footer field the CRC covers after
        // it: never believed, always the counts of the messages themselves.
        let places = (start..footer).step_by(29).chain(footer + 17..footer + 25);
        for at in places {
            let mut damaged = src.clone();
            damaged[at] ^= 1 << (at % 8);
            std::fs::write(&case, &damaged).unwrap();
            let s =
                summary::summarize(&case).unwrap_or_else(|e| panic!("{name}, bit at {at}: {e:#}"));
            let warning = s.warning.clone().unwrap_or_default();
            assert!(
                warning.contains("summary section is damaged"),
                "{name}, bit at {at}: {warning}"
            );
            assert_eq!(s.answered_from, "full scan", "{name}, bit at {at}");
            assert_eq!(s.messages, total, "{name}, bit at {at}");
            assert_eq!(summarized(&s), dumped(&case), "{name}, bit at {at}");
        }
    }
    assert!(files >= 2, "the corpus has too few complete recordings");
}

#[test]
fn mutated_recordings_never_panic_or_hang_and_errors_name_the_file() {
    let files = corpus();
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("case.mcap");
    let out_dir = dir.path().join("csv");
    let (max_rounds, budget) = rounds();
    let start = Instant::now();
    let mut rng = Rng(0x5eed_1234_abcd_0001);
    let (mut n, mut refused, mut read) = (0u64, 0u64, 0u64);
    while n < max_rounds && budget.is_none_or(|b| start.elapsed() < b) {
        let (_, src) = &files[rng.below(files.len())];
        let (_, other) = &files[rng.below(files.len())];
        let bytes = mutate(src, other, &mut rng);
        std::fs::write(&case, &bytes).unwrap();
        let t0 = Instant::now();
        let got = catch_unwind(AssertUnwindSafe(|| read_all_ways(&case, &out_dir)));
        let took = t0.elapsed();
        let keep = |why: &str| -> ! {
            let kept = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("fuzz-{n}.mcap"));
            std::fs::write(&kept, &bytes).unwrap();
            panic!("round {n}: {why}; the input is kept at {}", kept.display());
        };
        let Ok(errors) = got else {
            keep("a reader panicked");
        };
        if took > ROUND_LIMIT {
            keep(&format!("reading took {took:?}"));
        }
        if let Some(e) = errors.iter().find(|e| !e.contains(case.to_str().unwrap())) {
            keep(&format!("an error does not name the file: {e}"));
        }
        let warning = metrics::from_file(&case)
            .ok()
            .and_then(|m| m.recording_warning);
        let said = errors.iter().chain(warning.as_ref());
        if let Some(e) = said
            .clone()
            .find(|e| e.chars().any(|c| c.is_control() && c != '\n'))
        {
            keep(&format!("a message writes control characters: {e:?}"));
        }
        if errors.is_empty() {
            read += 1;
        } else {
            refused += 1;
        }
        n += 1;
    }
    eprintln!(
        "{n} mutated recordings in {:.1} s: {refused} refused with an error by some \
         reader, {read} read by all (a damaged file still yields what it holds)",
        start.elapsed().as_secs_f64()
    );
    assert!(n > 0);
}
