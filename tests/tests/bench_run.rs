//! `plant bench` for real: the bare barrier and the full emulator side by side. Alone
//! in its test binary, since tests running beside it would load the two cores and
//! make its one short repetition meaningless (cargo runs test binaries one at a time).

use std::time::Duration;

use integration::*;

#[test]
fn bench_measures_the_bare_barrier_and_the_full_emulator_side_by_side() {
    let mut c = plant();
    c.args(["bench", "--cars", "16", "--reps", "1", "--sim-s", "10"]);
    let o = run_with_timeout(c, Duration::from_secs(120));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    let rows: Vec<Vec<&str>> = text
        .lines()
        .filter(|l| l.starts_with("| 16 |"))
        .map(|l| l.split('|').map(str::trim).collect())
        .collect();
    assert_eq!(rows.len(), 6, "{text}");
    let modes: Vec<&str> = rows.iter().map(|r| r[3]).collect();
    assert_eq!(
        modes,
        [
            "bare barrier, socket",
            "bare barrier, semaphore",
            "full, recording on",
            "full, recording on, scene off",
            "full, recording on, --live without a client",
            "full, recording off"
        ]
    );
    for r in &rows {
        // Median tick time: a positive number of microseconds.
        let median: f64 = r[4].split('/').nth(1).unwrap().trim().parse().unwrap();
        assert!(median > 0.0, "{r:?}");
    }
    let header: Vec<&str> = text
        .lines()
        .find(|l| l.starts_with("| cars |"))
        .unwrap_or_else(|| panic!("no table header: {text}"))
        .split('|')
        .map(str::trim)
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h.starts_with(name))
            .unwrap_or_else(|| panic!("no column {name}: {text}"))
    };
    // Every mode against the socket barrier, which is the column's unit. (Not
    // asserted: that the full emulator costs more. One short repetition on a
    // loaded machine may not show it; the benchmark's job is to measure it.)
    let ratio = |row: usize| -> f64 { rows[row][col("/ bare socket")].parse().unwrap() };
    assert_eq!(ratio(0), 1.0, "{text}");
    assert!((0..6).all(|r| ratio(r) > 0.0), "{text}");
    // Both barriers compared in the run itself.
    let line = text
        .lines()
        .find(|l| l.starts_with("bare barrier, semaphore / socket"))
        .unwrap_or_else(|| panic!("{text}"));
    let r: f64 = line.rsplit(' ').next().unwrap().parse().unwrap();
    assert!((r - ratio(1) / ratio(0)).abs() < 0.02, "{line}: {text}");
    // The recorder's lag is reported: batches queued of the bound, time blocked.
    let lag = rows[2][col("writer lag")];
    let (queued, rest) = lag.split_once(" of ").unwrap_or_else(|| panic!("{lag}"));
    let bound: usize = rest.split(',').next().unwrap().trim().parse().unwrap();
    assert!(queued.parse::<usize>().unwrap() <= bound, "{lag}");
    // The scene topics' cost in size, measured: the same sim time without them is a
    // smaller recording, by at most the 10 % the Foxglove issue allows.
    let kb = |row: usize| -> f64 { rows[row][col("recording")].parse().unwrap() };
    let (with, without) = (kb(2), kb(3));
    assert!(
        with > without && with <= without * 1.10,
        "{with} / {without} kB/s: {text}"
    );
}

/// `plant bench --startup`: the launcher's phases for each fleet size, in order
/// (services, then every process started, then the first tick), and the teardown.
#[test]
fn bench_startup_reports_the_phases_from_launch_to_first_tick_for_each_size() {
    let mut c = plant();
    c.args(["bench", "--startup", "--cars", "16,64", "--reps", "1"]);
    let o = run_with_timeout(c, Duration::from_secs(120));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    for (cars, processes) in [(16, 18), (64, 66)] {
        let row: Vec<f64> = text
            .lines()
            .find(|l| l.starts_with(&format!("| {cars} |")))
            .unwrap_or_else(|| panic!("no row for {cars} cars: {text}"))
            .split('|')
            .map(str::trim)
            .filter(|c| !c.is_empty())
            .map(|c| c.parse().unwrap())
            .collect();
        let [n, procs, services, started, first, per_process_ms, teardown] = row[..] else {
            panic!("{row:?}");
        };
        assert_eq!((n, procs), (cars as f64, processes as f64), "{text}");
        assert!(
            0.0 < services && services <= started && started <= first,
            "{text}"
        );
        // Both printed to 2 decimals: the first tick's rounding, spread over the processes.
        assert!(
            (per_process_ms - first * 1e3 / procs).abs() <= 6.0 / procs,
            "{text}"
        );
        assert!(teardown >= 0.0, "{text}");
    }
}
