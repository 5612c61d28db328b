//! Hostile input for the two files users write: the fleet and the fault plan. Starting
//! from the files in `fleets/` (the corpus), each round mutates one (flip, insert a
//! TOML-significant token, delete or duplicate a span, truncate) and parses it: no
//! panic, an error names the file, and a file that parses holds only finite numbers.
//!
//! Rounds per target: `V2X_FUZZ_ROUNDS` (default 3000, what CI runs), or as many as
//! fit in `V2X_FUZZ_SECS` seconds.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use shared::faults::FaultPlan;
use shared::fleet::Fleet;

const TOKENS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "-1",
    "0",
    "1e309",
    "-0.0",
    "18446744073709551616",
    "\"",
    "'",
    "[",
    "]",
    "[[",
    "]]",
    "=",
    "\n",
    "{",
    "}",
    ",",
    ".",
    "#",
    "true",
    "\"\"",
    "\\u0000",
    "car",
    "lanes",
    "speed_mps",
    "p",
    "from_s",
    "to_s",
    "kind",
    "\"radio_silent\"",
];

use shared::rng::XorShift64 as Rng;

fn mutate(src: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = src.to_vec();
    for _ in 0..1 + rng.below(3) {
        let at = rng.below(b.len() + 1);
        match rng.below(6) {
            0 if !b.is_empty() => {
                let i = at.min(b.len() - 1);
                b[i] ^= 1 << rng.below(8);
            }
            1 => {
                let t = TOKENS[rng.below(TOKENS.len())].as_bytes();
                b.splice(at..at, t.iter().copied());
            }
            2 => {
                let end = (at + rng.below(40)).min(b.len());
                b.drain(at..end);
            }
            3 => {
                let end = (at + rng.below(80)).min(b.len());
                let span: Vec<u8> = b[at..end].to_vec();
                b.splice(at..at, span);
            }
            4 => b.truncate(at),
            _ => {
                // Replace a number with a hostile one.
                if let Some(i) = b[at.min(b.len())..].iter().position(|c| c.is_ascii_digit()) {
                    let i = at + i;
                    let end = b[i..]
                        .iter()
                        .position(|c| !(c.is_ascii_digit() || *c == b'.'))
                        .map_or(b.len(), |e| i + e);
                    let t = TOKENS[rng.below(8)].as_bytes();
                    b.splice(i..end, t.iter().copied());
                }
            }
        }
    }
    b
}

fn corpus(pattern: &str) -> Vec<(String, Vec<u8>)> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fleets");
    let dir = if pattern == "faults" {
        root.join("faults")
    } else {
        root
    };
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| (p.display().to_string(), std::fs::read(&p).unwrap()))
        .collect();
    out.sort();
    assert!(!out.is_empty(), "no corpus in {}", dir.display());
    out
}

fn budget() -> (u64, Option<Duration>) {
    let secs = std::env::var("V2X_FUZZ_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .map(Duration::from_secs);
    let rounds = std::env::var("V2X_FUZZ_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3000);
    (if secs.is_some() { u64::MAX } else { rounds }, secs)
}

fn fuzz(
    target: &str,
    seed: u64,
    corpus: &[(String, Vec<u8>)],
    parse: impl Fn(&str) -> Result<(), String>,
) {
    let (rounds, secs) = budget();
    let start = Instant::now();
    let mut rng = Rng(seed);
    let (mut ok, mut err) = (0u64, 0u64);
    let mut n = 0u64;
    while n < rounds && secs.is_none_or(|s| start.elapsed() < s) {
        n += 1;
        let (_, src) = &corpus[rng.below(corpus.len())];
        let bytes = mutate(src, &mut rng);
        let text = String::from_utf8_lossy(&bytes).into_owned();
        match catch_unwind(AssertUnwindSafe(|| parse(&text))) {
            Ok(Ok(())) => ok += 1,
            Ok(Err(msg)) => {
                assert!(
                    msg.contains("fuzz.toml"),
                    "{target}: the error does not name the file: {msg}\n--- input ---\n{text}"
                );
                err += 1;
            }
            Err(_) => panic!("{target}: the parser panicked on\n--- input ---\n{text}"),
        }
    }
    eprintln!(
        "{target}: {n} mutated files in {:.1} s: {ok} parsed, {err} refused with a message",
        start.elapsed().as_secs_f64()
    );
    assert!(err > 0, "{target}: mutations never produced an error");
}

#[test]
fn the_fleet_parser_survives_mutated_fleets() {
    fuzz(
        "fleet",
        0x51ed,
        &corpus("fleet"),
        |text| match Fleet::from_toml_str(text, "fuzz.toml") {
            Ok(f) => {
                let finite = f.road.speed_limit_mps.is_finite()
                    && f.stop_line_m().is_finite()
                    && f.cars
                        .iter()
                        .all(|c| c.speed_mps.is_finite() && c.distance_m.is_finite());
                assert!(finite, "a fleet with a non-finite number parsed: {text}");
                Ok(())
            }
            Err(e) => Err(e.to_string()),
        },
    );
}

#[test]
fn the_fault_plan_parser_survives_mutated_fault_plans() {
    fuzz(
        "fault plan",
        0xfa17,
        &corpus("faults"),
        |text| match FaultPlan::from_toml_str(text, "fuzz.toml") {
            Ok(p) => {
                assert!(p.max_latency_s().is_finite(), "non-finite latency: {text}");
                Ok(())
            }
            Err(e) => Err(e.to_string()),
        },
    );
}
