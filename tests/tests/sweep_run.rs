//! `plant sweep` over a fleet setting, and the recordings it keeps (`--keep`): real
//! runs of the paper fleet, two per sweep.

use std::path::Path;
use std::time::Duration;

use integration::*;

const LIMIT: Duration = Duration::from_secs(600);

/// `results.csv` as a header and rows of strings.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect());
    let header = lines.next().unwrap();
    (header, lines.collect())
}

fn mcaps_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".mcap") || n.ends_with(".run.json"))
        .collect();
    names.sort();
    names
}

/// A sweep started in `cwd` writing into the relative folder `out`.
fn sweep_in(cwd: &Path, out: &str, extra: &[&str]) -> std::process::Output {
    let mut c = plant();
    c.current_dir(cwd)
        .args(["sweep", "--vary", "vehicle.headway_coop_s=1,1.5"])
        .args(["--policy", "coop", "--quiet", "--out", out])
        .args(extra);
    run_with_timeout(c, LIMIT)
}

#[test]
fn a_sweep_varies_a_fleet_setting_and_keeps_the_recordings_asked_for() {
    let dir = tempfile::tempdir().unwrap();

    // Every run safe and finished: `--keep failed` keeps none of them, and the
    // results still hold both.
    let o = sweep_in(dir.path(), "fine", &["--keep", "failed"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fine = dir.path().join("fine");
    assert_eq!(mcaps_in(&fine), Vec::<String>::new());
    let (header, rows) = read_csv(&fine.join("results.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    assert_eq!(header[0], "vehicle.headway_coop_s");
    assert_eq!(rows.len(), 2);
    assert_eq!((rows[0][0].as_str(), rows[1][0].as_str()), ("1", "1.5"));
    // The paper's 15 cars at 1 s; a 1.5 s headway fits fewer into the 8 s green.
    let crossed: Vec<u32> = rows
        .iter()
        .map(|r| r[col("crossed_first_green")].parse().unwrap())
        .collect();
    assert_eq!(crossed[0], 15, "{rows:?}");
    assert!(crossed[1] < crossed[0], "{rows:?}");
    assert!(
        rows.iter().all(|r| r[col("recording")].is_empty()),
        "{rows:?}"
    );
    for figure in ["sweep.png", "sweep.svg"] {
        assert!(fine.join(figure).is_file(), "{figure}");
    }

    // Stopped at 20 s of sim time, every run has unfinished trips: a failed run,
    // kept, named in the results by its absolute path.
    let o = sweep_in(
        dir.path(),
        "cut",
        &["--keep", "failed", "--max-sim-s", "20"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cut = dir.path().join("cut");
    let (header, rows) = read_csv(&cut.join("results.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    assert_eq!(mcaps_in(&cut).len(), 4, "{:?}", mcaps_in(&cut));
    for r in &rows {
        assert_eq!(r[col("finished")], "0", "{r:?}");
        let recording = Path::new(&r[col("recording")]);
        assert!(recording.is_absolute(), "{r:?}");
        assert!(recording.starts_with(&cut) && recording.is_file(), "{r:?}");
    }

    // `--no-record`: no recording kept, not even a failed run's; the results whole.
    let o = sweep_in(dir.path(), "bare", &["--no-record", "--max-sim-s", "20"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bare = dir.path().join("bare");
    assert_eq!(mcaps_in(&bare), Vec::<String>::new());
    assert_eq!(read_csv(&bare.join("results.csv")).1.len(), 2);
    let o = sweep_in(dir.path(), "both", &["--no-record", "--keep", "all"]);
    assert_eq!(o.status.code(), Some(2));

    // A bad setting is exit 2 naming it, before anything runs.
    let o = sweep_in(dir.path(), "bad", &["--vary", "vehicle.colour=1"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("vehicle.colour") && err.contains("headway_coop_s"),
        "{err}"
    );
    assert!(!dir.path().join("bad").exists());
}
