//! Bad input: exit code 2, a message naming the file, the place and the problem, and
//! nothing left behind. A missing sibling binary is a clear error, not a panic.

use std::time::Duration;

use integration::*;

/// `plant run` on a file holding `text`, as the fleet (`flag` None) or after `flag`;
/// nothing may be recorded. Returns the output and the file's path as shown.
fn run_on_file(flag: Option<&str>, text: &str) -> (std::process::Output, String) {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.toml");
    std::fs::write(&file, text).unwrap();
    let mut c = plant();
    c.arg("run");
    if let Some(flag) = flag {
        c.arg(flag);
    }
    c.arg(&file)
        .arg("--quiet")
        .arg("--out")
        .arg(dir.path().join("x.mcap"));
    let out = run_with_timeout(c, Duration::from_secs(60));
    assert!(
        !dir.path().join("x.mcap").exists(),
        "a recording was left for bad input"
    );
    (out, file.display().to_string())
}

fn run_fleet(text: &str) -> (std::process::Output, String) {
    run_on_file(None, text)
}

#[test]
fn invalid_fleet_is_exit_2_with_file_line_and_key() {
    let paper = std::fs::read_to_string(repo_root().join("fleets/paper.toml")).unwrap();
    // Car 3's speed above the limit.
    let bad = paper.replacen("speed_mps = 14.42", "speed_mps = 20.0", 1);
    assert_ne!(
        bad, paper,
        "paper.toml no longer has car 3's speed as written"
    );
    let (out, file) = run_fleet(&bad);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains(&file), "{err}");
    assert!(err.contains("speed"), "{err}");
    // The message points at the offending key's line or at its car's `[[car]]` line.
    let lines: Vec<&str> = bad.lines().collect();
    let key_line = lines
        .iter()
        .position(|l| l.contains("speed_mps = 20.0"))
        .unwrap();
    let car_line = (0..key_line)
        .rev()
        .find(|&i| lines[i].trim() == "[[car]]")
        .unwrap();
    let at_key = format!("{file}:{}:", key_line + 1);
    let at_car = format!("{file}:{}:", car_line + 1);
    assert!(err.contains(&at_key) || err.contains(&at_car), "{err}");
}

/// A two-signal arterial with demand (the format of issue 15).
const ARTERIAL: &str = "[road]\nlanes = [\"a\", \"b\"]\nspeed_limit_mps = 13.89\n\
    exit_distance_m = 100.0\nlane_width_m = 3.5\nlane_change_s = 3.0\n\
    entry_distance_m = 300.0\n\n\
    [[intersection]]\nid = 1\nstop_line_m = 0.0\n[intersection.signal]\n\
    phases = [{ state = \"red\", duration_s = 30.0 }, { state = \"green\", duration_s = 27.0 }]\n\n\
    [[intersection]]\nid = 2\nstop_line_m = 250.0\n[intersection.signal]\noffset_s = 18.0\n\
    phases = [{ state = \"red\", duration_s = 30.0 }, { state = \"green\", duration_s = 27.0 }]\n\n\
    [[flow]]\nvehicles_per_hour = 700.0\nto_s = 600.0\nspeed_min_mps = 11.0\nspeed_max_mps = 13.89\n";

#[test]
fn an_invalid_arterial_is_exit_2_with_file_line_and_key() {
    let bad = ARTERIAL.replacen("stop_line_m = 250.0", "stop_line_m = -10.0", 1);
    let (out, file) = run_fleet(&bad);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    let line = bad
        .lines()
        .position(|l| l == "stop_line_m = -10.0")
        .unwrap()
        + 1;
    assert!(err.contains(&format!("{file}:{line}:")), "{err}");
    assert!(err.contains("intersection[1].stop_line_m"), "{err}");
    let bad = ARTERIAL.replacen("vehicles_per_hour = 700.0", "vehicles_per_hour = 9000.0", 1);
    let (out, file) = run_fleet(&bad);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&file) && err.contains("flow[0].vehicles_per_hour"),
        "{err}"
    );
}

#[test]
fn unknown_key_and_syntax_error_are_exit_2() {
    for text in [
        "[road]\nlanes = [\"a\"]\nbogus = 1\n",
        "this is = = not toml",
    ] {
        let (out, file) = run_fleet(text);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(&file), "{err}");
    }
}

#[test]
fn missing_fleet_file_and_bad_arguments_are_exit_2() {
    let mut c = plant();
    c.args(["run", "/nonexistent/fleet.toml", "--quiet"]);
    let out = run_with_timeout(c, Duration::from_secs(30));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/fleet.toml"));

    let mut c = plant();
    c.args(["run", "--step", "0.03", "--quiet"]);
    let out = run_with_timeout(c, Duration::from_secs(30));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--step"));

    for (cmd, flag) in [
        ("run", "--max-sim-s"),
        ("compare", "--max-sim-s"),
        ("compare", "--startup-timeout-s"),
        ("compare", "--answer-timeout-s"),
    ] {
        let mut c = plant();
        c.args([cmd, flag, "0", "--quiet"]);
        let out = run_with_timeout(c, Duration::from_secs(30));
        assert_eq!(out.status.code(), Some(2), "{cmd}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(&format!("{flag} 0")),
            "{cmd} {flag}"
        );
    }

    let mut c = plant();
    c.args(["inspect", "metrics", "/nonexistent.mcap"]);
    let out = run_with_timeout(c, Duration::from_secs(30));
    assert_eq!(out.status.code(), Some(2));
}

/// A corridor that cannot be (`plant fleet gen --intersections`) is exit 2 naming the
/// option, and writes no file; a good one writes a fleet `plant run` accepts.
#[test]
fn a_generated_corridor_is_checked_before_it_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("corridor.toml");
    for (args, named) in [
        (&["--intersections", "0"][..], "--intersections"),
        (&["--intersections", "65"][..], "--intersections"),
        (
            &["--intersections", "3", "--block-m", "20"][..],
            "--block-m",
        ),
        (&["--intersections", "3", "--flow=-5"][..], "--flow"),
        (
            &[
                "--intersections",
                "3",
                "--flow",
                "2000",
                "--duration",
                "100000",
            ][..],
            "100000",
        ),
    ] {
        let mut c = plant();
        c.args(["fleet", "gen"]).args(args).arg("--out").arg(&out);
        let o = run_with_timeout(c, Duration::from_secs(30));
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(named), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?} wrote a file");
    }
    let mut c = plant();
    c.args(["fleet", "gen", "--intersections", "3", "--block-m", "300"])
        .arg("--out")
        .arg(&out);
    assert!(
        run_with_timeout(c, Duration::from_secs(30))
            .status
            .success()
    );
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(text.matches("[[intersection]]").count(), 3);
    assert!(text.contains("stop_line_m = 600.0"), "{text}");
}

#[test]
fn a_file_that_is_not_mcap_is_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("not.mcap");
    std::fs::write(&f, b"hello, this is not a recording").unwrap();
    let mut c = plant();
    c.args(["inspect", "metrics"]).arg(&f);
    let out = run_with_timeout(c, Duration::from_secs(30));
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn missing_sibling_binary_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let lonely = dir.path().join("plant");
    std::fs::copy(bin_dir().join("plant"), &lonely).unwrap();
    let mut c = std::process::Command::new(&lonely);
    // A PATH without our binaries: the plant looks there after its own folder.
    c.env("PATH", "/usr/bin:/bin")
        .args(["run", "--quiet", "--out"])
        .arg(dir.path().join("x.mcap"));
    let out = run_with_timeout(c, Duration::from_secs(30));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("rsu") && err.contains("cargo build --release") && err.contains("PATH"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

/// Installed apart (`cargo install` of each), the plant finds its children on PATH;
/// one of another version is refused with both versions named, before anything
/// starts.
#[test]
fn siblings_are_found_on_path_and_must_be_of_the_plant_version() {
    let dir = tempfile::tempdir().unwrap();
    let lonely = dir.path().join("plant");
    std::fs::copy(bin_dir().join("plant"), &lonely).unwrap();
    let path = format!("{}:/usr/bin:/bin", bin_dir().display());
    let mut c = std::process::Command::new(&lonely);
    c.env("PATH", &path)
        .args(["run", "--quiet", "--duration", "0.5", "--out"])
        .arg(dir.path().join("a.mcap"));
    let out = run_with_timeout(c, Duration::from_secs(60));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // An `rsu` of another version first on PATH.
    let fake = dir.path().join("fake");
    std::fs::create_dir(&fake).unwrap();
    let rsu = fake.join("rsu");
    std::fs::write(&rsu, "#!/bin/sh\necho rsu 9.9.9\n").unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&rsu, std::fs::Permissions::from_mode(0o755)).unwrap();
    let mut c = std::process::Command::new(&lonely);
    c.env("PATH", format!("{}:{path}", fake.display()))
        .args(["run", "--quiet", "--duration", "0.5", "--out"])
        .arg(dir.path().join("b.mcap"));
    let out = run_with_timeout(c, Duration::from_secs(60));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("version 9.9.9") && err.contains(env!("CARGO_PKG_VERSION")),
        "{err}"
    );
    assert!(!dir.path().join("b.mcap").exists());
}

fn run_faults(text: &str) -> (std::process::Output, String) {
    run_on_file(Some("--faults"), text)
}

#[test]
fn fault_plan_errors_are_exit_2_naming_file_key_and_line() {
    let cases = [
        ("[loss]\np = 0.1\nbogus = 1\n", "bogus", ":3:"),
        ("[loss]\np = 1.5\n", "loss.p", ":2:"),
        ("[latency]\nfixed_ms = -5.0\n", "latency.fixed_ms", ":2:"),
        // Accepted once, then every child aborted allocating 604 GB of hold buffers.
        ("[latency]\nfixed_ms = 1e12\n", "latency.fixed_ms", ":2:"),
        (
            "[[scheduled]]\nkind = \"radio_silent\"\ncar = 99\n",
            "scheduled[0].car",
            ":3:",
        ),
    ];
    for (text, key, line) in cases {
        let (out, file) = run_faults(text);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{text}: {err}");
        assert!(err.contains(&file), "{text}: {err}");
        assert!(err.contains(key), "{text}: {err}");
        assert!(err.contains(line), "{text}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// An output that cannot be written is refused before anything starts (exit 2,
/// naming the flag and the path), and nothing is made.
#[test]
fn an_unwritable_output_is_refused_before_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "not a folder").unwrap();
    let under_file = file.join("x.mcap");
    let cases: Vec<(Vec<std::ffi::OsString>, &str)> = vec![
        (
            vec!["run".into(), "--out".into(), under_file.clone().into()],
            "is a file, not a folder",
        ),
        (
            vec!["run".into(), "--out".into(), dir.path().into()],
            "is a folder",
        ),
        (
            vec![
                "compare".into(),
                "--out-dir".into(),
                file.join("sub").into(),
            ],
            "is a file, not a folder",
        ),
    ];
    for (args, message) in cases {
        let mut c = plant();
        c.args(&args).arg("--quiet");
        let o = run_with_timeout(c, Duration::from_secs(60));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(message), "{args:?}: {err}");
        // The message names the path as given.
        let given = args.last().unwrap().to_string_lossy();
        assert!(err.contains(&*given), "{err}");
    }
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "{left:?}");
}

/// All three binaries say their version (the plant, and the two it starts).
#[test]
fn every_binary_has_a_version() {
    for bin in ["plant", "rsu", "vehicle"] {
        let mut c = std::process::Command::new(bin_dir().join(bin));
        c.arg("--version");
        let o = run_with_timeout(c, Duration::from_secs(30));
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{bin}: {:?}", o.status);
        assert_eq!(
            out.trim(),
            format!("{bin} {}", env!("CARGO_PKG_VERSION")),
            "{bin}"
        );
    }
}

/// A result is never replaced silently: the default name carries the fault plan, a
/// second run to an existing recording is refused (exit 2, the file untouched)
/// unless `--force`, and so is a comparison or a plot over an earlier one.
#[test]
fn an_existing_result_is_refused_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let urban = repo_root().join("fleets/faults/urban.toml");
    let run = |extra: &[&str]| {
        let mut c = plant();
        c.current_dir(dir.path())
            .args(["run", "--quiet", "--duration", "1", "--faults"])
            .arg(&urban)
            .args(extra);
        run_with_timeout(c, Duration::from_secs(120))
    };
    let o = run(&[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let made = dir.path().join("recordings/paper-coop-urban-seed0.mcap");
    let before = std::fs::read(&made).expect("the default name carries the fault plan");
    let o = run(&[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("paper-coop-urban-seed0.mcap exists") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read(&made).unwrap(), before);
    let o = run(&["--force"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // A plot over the diagram of the same name, and a comparison over an earlier
    // one's files.
    let mut c = plant();
    c.current_dir(dir.path())
        .args(["inspect", "plot"])
        .arg(&made);
    assert!(
        run_with_timeout(c, Duration::from_secs(60))
            .status
            .success()
    );
    let mut c = plant();
    c.current_dir(dir.path())
        .args(["inspect", "plot"])
        .arg(&made);
    let o = run_with_timeout(c, Duration::from_secs(60));
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let mut c = plant();
    c.current_dir(dir.path())
        .args(["compare", "--quiet", "--faults"])
        .arg(&urban)
        .args(["--out-dir", "recordings"]);
    let o = run_with_timeout(c, Duration::from_secs(60));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("exists"), "{err}");
}

/// A start-up that runs out of time says in one short line what it waited for (how
/// many ports, the first few kinds) and which flag gives it longer; nothing is
/// recorded. (`--startup-timeout-s` is set far below any start-up, so it cannot
/// race the machine's load.)
#[test]
fn a_start_up_timeout_is_one_short_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.mcap");
    let mut c = plant();
    c.args(["run", "--quiet", "--startup-timeout-s", "0.000001", "--out"])
        .arg(&out);
    let o = run_with_timeout(c, Duration::from_secs(60));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let line = err.trim();
    assert_eq!(line.lines().count(), 1, "{err}");
    assert!(line.len() < 400, "{} chars: {line}", line.len());
    assert!(
        line.contains(" ports: ") && line.contains("--startup-timeout-s"),
        "{line}"
    );
    assert!(!out.exists());
    for bad in ["0", "-1", "nan"] {
        let mut c = plant();
        c.args(["run", "--quiet", "--answer-timeout-s", bad]);
        let o = run_with_timeout(c, Duration::from_secs(30));
        assert_eq!(o.status.code(), Some(2), "--answer-timeout-s {bad}");
    }
}

/// `--live` on an address already taken is exit 2 naming it, before any process of
/// the run starts: no recording, no shared-memory file of the run. A `--realtime`
/// that is not a positive factor is exit 2 naming it.
#[test]
fn a_live_address_in_use_and_a_bad_realtime_are_exit_2() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let dir = tempfile::tempdir().unwrap();
    let out_file = dir.path().join("x.mcap");
    let mut c = plant();
    c.args(["run", "--quiet", "--live", &addr, "--out"])
        .arg(&out_file)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped());
    let child = c.spawn().unwrap();
    let pid = child.id();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("--live {addr}: cannot listen there")),
        "{err}"
    );
    assert!(!out_file.exists(), "a recording was left");
    assert!(shm_entries_of(pid).is_empty(), "{:?}", shm_entries_of(pid));
    drop(taken);

    for bad in ["0", "-2", "inf"] {
        let mut c = plant();
        c.args(["run", "--quiet", &format!("--realtime={bad}"), "--out"])
            .arg(&out_file);
        let out = run_with_timeout(c, Duration::from_secs(30));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad}: {err}");
        assert!(err.contains(&format!("--realtime {bad}")), "{err}");
        assert!(!out_file.exists());
    }
}
