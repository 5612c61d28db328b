//! The integration tests live in `tests/tests/`, one binary per concern: they launch
//! the real release binaries and assert on their recordings and exit codes. This
//! library is what they share: find the binaries, run them with a hard timeout, read
//! what they leave.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Folder of the release binaries: the tests run from `target/release/deps/`, the
/// binaries sit one level up (`cargo build --release` builds them; the README's test
/// command does that first).
pub fn bin_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("V2X_BIN_DIR") {
        return PathBuf::from(dir);
    }
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target folder")
        .to_path_buf();
    for b in ["plant", "rsu", "vehicle"] {
        assert!(
            dir.join(b).is_file(),
            "{} is missing: run `cargo build --release --workspace` before the tests",
            dir.join(b).display()
        );
    }
    dir
}

pub fn plant() -> Command {
    let mut c = Command::new(bin_dir().join("plant"));
    c.stdin(Stdio::null());
    c
}

/// Run to completion, killing it after `limit`. Its output is read while it runs, so
/// a child that writes more than a pipe holds does not block.
pub fn run_with_timeout(mut cmd: Command, limit: Duration) -> Output {
    use std::io::Read;
    cmd.stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut child = cmd.spawn().expect("spawn");
    let drain = |mut r: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            let _ = r.read_to_end(&mut buf);
            buf
        })
    };
    let out = drain(Box::new(child.stdout.take().expect("piped")));
    let err = drain(Box::new(child.stderr.take().expect("piped")));
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "timed out after {limit:?}\nstdout:\n{}\nstderr:\n{}",
                String::from_utf8_lossy(&out.join().unwrap_or_default()),
                String::from_utf8_lossy(&err.join().unwrap_or_default())
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Output {
        status,
        stdout: out.join().unwrap_or_default(),
        stderr: err.join().unwrap_or_default(),
    }
}

/// `fleets/corridor2.toml` (two signals, twelve cars at t = 0) with a flow that keeps
/// cars coming for `demand_s` (700 veh/h/lane, Poisson), written into `dir`.
pub fn corridor_with_demand(dir: &Path, demand_s: f64) -> PathBuf {
    let text = std::fs::read_to_string(repo_root().join("fleets/corridor2.toml")).unwrap();
    let text = text.replacen(
        "lane_change_s = 3.0\n",
        "lane_change_s = 3.0\nentry_distance_m = 300.0\n",
        1,
    ) + &format!(
        "\n[[flow]]\nvehicles_per_hour = 700.0\nto_s = {demand_s:?}\nspeed_min_mps = 11.0\n\
         speed_max_mps = 13.89\n"
    );
    let path = dir.join("demand.toml");
    std::fs::write(&path, text).unwrap();
    path
}

pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("repo root")
        .to_path_buf()
}

/// Entries in /dev/shm that belong to the run of launcher `pid`.
pub fn shm_entries_of(pid: u32) -> Vec<String> {
    let prefix = format!("v2x_p{pid}_");
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .filter_map(|e| e.file_name().into_string().ok())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default()
}

pub fn process_alive(pid: u32) -> bool {
    // A zombie still has a /proc entry; look at its state.
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !stat
            .rsplit(')')
            .next()
            .is_some_and(|rest| rest.trim_start().starts_with('Z')),
        Err(_) => false,
    }
}

/// Blocks until the run recording to `out` holds `bytes`: the plant opens its recording
/// only once start-up is over, and the file grows with sim time (about 120 kB per sim
/// second on the paper fleet). Waiting for it reaches a point in the run itself; a
/// wall-clock sleep after a process appears does not, on a loaded machine (a kill
/// meant for mid-run landed inside the start-up barrier).
pub fn wait_for_recording(out: &Path, bytes: u64) {
    let start = std::time::Instant::now();
    while std::fs::metadata(out).map_or(0, |m| m.len()) < bytes {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{} never reached {bytes} bytes",
            out.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

pub fn metrics_json(file: &Path) -> serde_json::Value {
    let out = run_with_timeout(
        {
            let mut c = plant();
            c.args(["inspect", "metrics"]).arg(file).arg("--json");
            c
        },
        Duration::from_secs(60),
    );
    assert!(
        out.status.success(),
        "inspect metrics failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("metrics JSON")
}

pub fn manifest(recording: &Path) -> serde_json::Value {
    let path = format!("{}.run.json", recording.display());
    serde_json::from_str(&std::fs::read_to_string(&path).expect("run manifest"))
        .expect("manifest JSON")
}

/// Processes of the run launched by plant `pid` (found by their command line, which
/// names the run id `p<pid>_...`), alive ones only.
pub fn children_of_run(pid: u32) -> Vec<u32> {
    let needle = format!("p{pid}");
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(child) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(format!("/proc/{child}/cmdline")) else {
            continue;
        };
        let args: Vec<&[u8]> = cmd.split(|b| *b == 0).collect();
        if args.contains(&needle.as_bytes()) && process_alive(child) {
            out.push(child);
        }
    }
    out
}

/// The pid of the child of `parent` whose command line has `--id <id>`.
pub fn vehicle_pid(parent: u32, id: u32) -> Option<u32> {
    child_pid(parent, |args| {
        args.windows(2)
            .any(|w| w[0] == b"--id" && w[1] == id.to_string().as_bytes())
    })
}

/// The pid of the child of `parent` whose arguments satisfy `want`.
pub fn child_pid(parent: u32, want: impl Fn(&[&[u8]]) -> bool) -> Option<u32> {
    for e in std::fs::read_dir("/proc").ok()?.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|n| n.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // Fields after the command name in parentheses: state, ppid, ...
        let ppid = stat
            .rsplit_once(") ")
            .and_then(|(_, rest)| rest.split_whitespace().nth(1))
            .and_then(|p| p.parse::<u32>().ok());
        if ppid != Some(parent) {
            continue;
        }
        let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        let args: Vec<&[u8]> = cmd.split(|b| *b == 0).collect();
        if want(&args) {
            return Some(pid);
        }
    }
    None
}

/// Every entry of ours in the shared-memory folder and the iceoryx2 folders: names
/// starting with `v2x_` in /dev/shm, and anything in /tmp/iceoryx2 (iceoryx2's default
/// root, which our runs must never use).
pub fn all_our_ipc_files() -> Vec<String> {
    let mut out: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .filter_map(|e| e.file_name().into_string().ok())
                .filter(|n| n.starts_with("v2x_"))
                .map(|n| format!("/dev/shm/{n}"))
                .collect()
        })
        .unwrap_or_default();
    if let Ok(d) = std::fs::read_dir("/tmp/iceoryx2") {
        out.extend(
            d.flatten()
                .map(|e| format!("/tmp/iceoryx2/{}", e.file_name().to_string_lossy())),
        );
    }
    out.sort();
    out
}

/// The decisions of one recorded `/channel/decisions` message (a receiver's tick, in
/// columns), as one JSON object per decision with the fields of `shared::msg::Decision`.
pub fn decisions_of(batch: &serde_json::Value) -> Vec<serde_json::Value> {
    let columns = [
        "sent_k",
        "sender",
        "seq",
        "class",
        "delivered",
        "reason",
        "latency_ticks",
        "distance_m",
    ];
    let n = batch["sender"].as_array().map_or(0, |a| a.len());
    (0..n)
        .map(|i| {
            let mut d = serde_json::Map::new();
            d.insert("receiver".into(), batch["receiver"].clone());
            for c in columns {
                let col = batch[c]
                    .as_array()
                    .unwrap_or_else(|| panic!("no column {c}"));
                assert_eq!(col.len(), n, "column {c} of {batch}");
                d.insert(c.into(), col[i].clone());
            }
            serde_json::Value::Object(d)
        })
        .collect()
}

/// `plant fleet gen ARGS --out DIR/NAME`: the fleet file written (panics if the
/// generator fails).
pub fn generated_fleet(dir: &Path, name: &str, args: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let mut c = plant();
    c.args(["fleet", "gen"]).args(args).arg("--out").arg(&out);
    let o = run_with_timeout(c, Duration::from_secs(60));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

/// `plant run FLEET --faults FAULTS --policy POLICY --seed SEED --quiet --out OUT`.
pub fn run_under_faults(
    fleet: &Path,
    faults: &Path,
    policy: &str,
    seed: u64,
    out: &Path,
    limit: Duration,
) -> Output {
    let mut c = plant();
    c.arg("run")
        .arg(fleet)
        .arg("--faults")
        .arg(faults)
        .args([
            "--policy",
            policy,
            "--seed",
            &seed.to_string(),
            "--quiet",
            "--out",
        ])
        .arg(out);
    run_with_timeout(c, limit)
}
