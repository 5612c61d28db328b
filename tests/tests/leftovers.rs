//! Reliability, "no leftovers" and "the plant dies": the shared-memory folder and the
//! iceoryx2 folder are listed before and after runs that end every way a run can end
//! (normally, aborted by a dead car, refused for bad input, the plant killed), and the
//! next run cleans what a killed one left and says so.
//!
//! This file holds one run test on purpose: a run cleans what any dead run left, so a
//! run of a test beside it would remove the files this test expects a killed plant to
//! leave. Cargo runs test binaries one after another, so nothing else of the suite
//! runs meanwhile; runs of other launchers on the machine (a sweep) are left alone.

use std::process::Stdio;
use std::time::{Duration, Instant};

use integration::*;

const LIMIT: Duration = Duration::from_secs(300);

/// Entries of runs whose launcher is still alive (another run on this machine, a
/// sweep's among them) are none of this test's business.
fn files_of_dead_runs() -> Vec<String> {
    all_our_ipc_files()
        .into_iter()
        .filter(|f| !launcher_of(f).is_some_and(process_alive))
        .collect()
}

/// The launcher's pid in a run's file name: `v2x_p<pid>_...`, or `v2x_p<pid>r<n>_...`
/// for the n-th run of one launcher (a sweep's).
fn launcher_of(file: &str) -> Option<u32> {
    let digits: String = file
        .strip_prefix("/dev/shm/v2x_p")?
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    digits.parse().ok()
}

#[test]
fn a_sweeps_run_files_name_their_launcher() {
    assert_eq!(launcher_of("/dev/shm/v2x_p23050r4_fleet.toml"), Some(23050));
    assert_eq!(launcher_of("/dev/shm/v2x_p77_root"), Some(77));
    assert_eq!(launcher_of("/tmp/iceoryx2/x"), None);
}

fn run_ok(args: &[&str], out: &std::path::Path) -> std::process::Output {
    let mut c = plant();
    c.args(args).arg("--quiet").arg("--out").arg(out);
    run_with_timeout(c, LIMIT)
}

#[test]
fn no_run_leaves_files_behind_and_a_killed_plant_is_cleaned_up_by_the_next_run() {
    let dir = tempfile::tempdir().unwrap();
    let before = all_our_ipc_files();
    eprintln!("before: {before:?}");

    // A normal run: nothing of it is left (and whatever a dead run left before this
    // test is gone too, since a run cleans those first).
    let o = run_ok(&["run", "--duration", "2"], &dir.path().join("normal.mcap"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        files_of_dead_runs(),
        Vec::<String>::new(),
        "after a normal run"
    );

    // Bad input: exit 2, nothing made.
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[intersection]\nlanes = \"four\"\n").unwrap();
    let mut c = plant();
    c.arg("run")
        .arg(&bad)
        .arg("--out")
        .arg(dir.path().join("bad.mcap"));
    let o = run_with_timeout(c, LIMIT);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!dir.path().join("bad.mcap").exists());
    assert_eq!(
        files_of_dead_runs(),
        Vec::<String>::new(),
        "after bad input"
    );

    // Aborted: car 3 killed, the run stops with exit 1 and removes its files.
    let mut c = plant();
    let abort = dir.path().join("abort.mcap");
    c.args(["run", "--quiet", "--out"])
        .arg(&abort)
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let mut child = c.spawn().unwrap();
    let start = Instant::now();
    let car = loop {
        if let Some(p) = vehicle_pid(child.id(), 3) {
            break p;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "no vehicle 3");
        std::thread::sleep(Duration::from_millis(10));
    };
    wait_for_recording(&abort, 100_000);
    // SAFETY: kill(2) takes plain integers and touches no memory of ours.
    unsafe { libc::kill(car as i32, libc::SIGKILL) };
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(1));
    assert_eq!(files_of_dead_runs(), Vec::<String>::new(), "after an abort");

    // The plant killed: its children follow within 2 s; its files stay until the
    // next run.
    let mut c = plant();
    let killed_out = dir.path().join("killed.mcap");
    c.args(["run", "--quiet", "--out"])
        .arg(&killed_out)
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let mut child = c.spawn().unwrap();
    let pid = child.id();
    wait_for_recording(&killed_out, 100_000);
    assert_eq!(children_of_run(pid).len(), 17, "the whole fleet runs");
    kill_plant_and_see_its_children_follow(&mut child, "killed");
    let left = files_of_dead_runs();
    assert!(!left.is_empty(), "a SIGKILLed run leaves its files");
    assert!(
        left.iter()
            .all(|f| f.starts_with(&format!("/dev/shm/v2x_p{pid}_"))),
        "{left:?}"
    );

    // The next run removes them and says so in one line.
    let o = run_ok(&["run", "--duration", "1"], &dir.path().join("next.mcap"));
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    let said: Vec<&str> = err.lines().filter(|l| l.contains("removed")).collect();
    assert_eq!(said.len(), 1, "{err}");
    assert!(said[0].contains(&format!("p{pid}")), "{err}");
    let after = all_our_ipc_files();
    eprintln!("after: {after:?}");
    assert_eq!(
        files_of_dead_runs(),
        Vec::<String>::new(),
        "after the next run"
    );

    killed_in_start_up(dir.path());
}

/// The plant killed during start-up, its first children just spawned: they die with
/// it (they watch it from their first instruction), none is left blocked in its
/// start-up. Once more the next run removes what they left.
fn killed_in_start_up(dir: &std::path::Path) {
    let mut c = plant();
    c.args(["run", "--quiet", "--out"])
        .arg(dir.join("startup.mcap"))
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let mut child = c.spawn().unwrap();
    let pid = child.id();
    let spawned = Instant::now();
    while children_of_run(pid).is_empty() {
        assert!(
            spawned.elapsed() < Duration::from_secs(60),
            "no child started"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    kill_plant_and_see_its_children_follow(&mut child, "killed in start-up");
    let o = run_ok(&["run", "--duration", "1"], &dir.join("after.mcap"));
    assert!(o.status.success());
    assert_eq!(
        files_of_dead_runs(),
        Vec::<String>::new(),
        "after the run after a start-up kill"
    );
}

/// SIGKILL the plant `child`; its children must be gone within 2 s.
fn kill_plant_and_see_its_children_follow(child: &mut std::process::Child, how: &str) {
    let pid = child.id();
    // SAFETY: kill(2) takes plain integers and touches no memory of ours.
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    child.wait().unwrap();
    let killed = Instant::now();
    while !children_of_run(pid).is_empty() {
        assert!(
            killed.elapsed() < Duration::from_secs(2),
            "children of a plant {how} still alive after 2 s: {:?}",
            children_of_run(pid)
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}
