//! Byte-identical recordings across refactors: the paper fleet under both policies,
//! the paper fleet under `fleets/faults/urban.toml`, and a generated 40-car, 3-lane
//! fleet are run by the real binaries and their recordings hashed against
//! `tests/golden/recordings.sha256` (the `sha256sum` format, so
//! `sha256sum -c` reads it too).
//!
//! A change that is meant to change what a run does (a controller, the channel, the
//! recording's schema) updates the file on purpose: run this test with
//! `V2X_BLESS_GOLDEN=1` and commit the new hashes with a message that says why. A
//! change that is meant to change structure only (the house issue) must leave it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use integration::*;
use sha2::{Digest, Sha256};

const LIMIT: Duration = Duration::from_secs(600);

/// One golden run: its name in the hash file and its `plant run` arguments. Every path
/// in the arguments is relative to the folder the run starts in, because the recording
/// keeps the fleet's and the fault plan's source as given.
struct Golden {
    name: &'static str,
    args: &'static [&'static str],
}

const GOLDEN: [Golden; 4] = [
    Golden {
        name: "paper-ego-seed0.mcap",
        args: &["--policy", "ego"],
    },
    Golden {
        name: "paper-coop-seed0.mcap",
        args: &["--policy", "coop"],
    },
    Golden {
        name: "paper-coop-urban-seed0.mcap",
        args: &["--policy", "coop", "--faults", "urban.toml"],
    },
    Golden {
        name: "gen40-coop-seed0.mcap",
        args: &["gen40.toml", "--policy", "coop"],
    },
];

fn hash_file() -> PathBuf {
    repo_root().join("tests/golden/recordings.sha256")
}

fn sha256_hex(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn run_in(dir: &Path, mut cmd: Command) {
    cmd.current_dir(dir);
    let what = format!("{cmd:?}");
    let o = run_with_timeout(cmd, LIMIT);
    assert!(
        o.status.success(),
        "{what} failed ({:?})\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The expected hashes, by recording name.
fn expected() -> Vec<(String, String)> {
    let text = std::fs::read_to_string(hash_file()).unwrap_or_default();
    text.lines()
        .filter_map(|l| l.split_once("  "))
        .map(|(h, n)| (n.trim().to_string(), h.trim().to_string()))
        .collect()
}

#[test]
fn recordings_are_byte_identical_to_the_golden_hashes() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(
        repo_root().join("fleets/faults/urban.toml"),
        dir.path().join("urban.toml"),
    )
    .unwrap();
    let mut gen_cmd = plant();
    gen_cmd.args([
        "fleet",
        "gen",
        "--cars",
        "40",
        "--lanes",
        "3",
        "--seed",
        "1",
        "--out",
        "gen40.toml",
    ]);
    run_in(dir.path(), gen_cmd);

    let mut got = Vec::new();
    for g in &GOLDEN {
        let mut c = plant();
        c.arg("run")
            .args(g.args)
            .args(["--seed", "0", "--quiet", "--out", g.name]);
        run_in(dir.path(), c);
        got.push((g.name.to_string(), sha256_hex(&dir.path().join(g.name))));
    }

    if std::env::var_os("V2X_BLESS_GOLDEN").is_some() {
        let text: String = got.iter().map(|(n, h)| format!("{h}  {n}\n")).collect();
        std::fs::write(hash_file(), text).unwrap();
        return;
    }
    let want = expected();
    let mut differ = Vec::new();
    for (name, hash) in &got {
        match want.iter().find(|(n, _)| n == name) {
            Some((_, h)) if h == hash => {}
            Some((_, h)) => differ.push(format!("{name}: {hash}, golden {h}")),
            None => differ.push(format!("{name}: {hash}, no golden hash")),
        }
    }
    assert!(
        differ.is_empty(),
        "recordings differ from {} (rerun with V2X_BLESS_GOLDEN=1 only if the \
         change means to change what a run does):\n{}",
        hash_file().display(),
        differ.join("\n")
    );
}
