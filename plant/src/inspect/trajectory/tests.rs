use super::*;
use crate::inspect::metrics;
use crate::inspect::test_support::tiny_recording;
use shared::msg::Mode;

/// The tiny recording on disk, and its export folder.
fn on_disk(name: &str) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!(
        "plant-trajectory-test-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("tiny.mcap");
    std::fs::write(&file, tiny_recording().0).unwrap();
    (file, dir)
}

fn read_csv(path: &Path) -> Vec<csv::StringRecord> {
    let mut r = csv::Reader::from_path(path).unwrap();
    assert_eq!(
        r.headers().unwrap().iter().collect::<Vec<_>>().join(","),
        LONG_CSV_HEADER
    );
    r.records().map(Result::unwrap).collect()
}

/// Per car: the sum of a column.
fn sums(rows: &[csv::StringRecord], column: usize) -> BTreeMap<u32, f64> {
    let mut out = BTreeMap::new();
    for r in rows {
        *out.entry(r[1].parse().unwrap()).or_insert(0.0) += r[column].parse::<f64>().unwrap();
    }
    out
}

#[test]
fn one_row_per_car_and_tick_in_time_then_id_order() {
    let (file, dir) = on_disk("every");
    let outputs = Outputs {
        long_csv: Some(dir.join("long.csv")),
        fcd: None,
    };
    let written = export_trajectories(&file, &outputs, 1).unwrap();
    assert_eq!(written, [dir.join("long.csv")]);
    let rows = read_csv(&dir.join("long.csv"));
    let keys: Vec<(String, String)> = rows
        .iter()
        .map(|r| (r[0].to_string(), r[1].to_string()))
        .collect();
    let want: Vec<(String, String)> = [
        ("0", "1"),
        ("0", "2"),
        ("0.01", "1"),
        ("0.01", "2"),
        ("0.02", "1"),
        ("0.02", "2"),
        ("0.03", "2"),
        ("0.04", "2"),
    ]
    .iter()
    .map(|(t, id)| (t.to_string(), id.to_string()))
    .collect();
    // Car 1's trip ends at tick 3: no row from there.
    assert_eq!(keys, want);
    // Columns: kind, x on the road axis, lane name, speed, accel, mode.
    assert_eq!(&rows[3][2], "cav");
    assert_eq!(rows[3][3].parse::<f64>().unwrap(), -300.0 + 0.1);
    assert_eq!(&rows[3][4], "b");
    assert_eq!(rows[3][5].parse::<f64>().unwrap(), 10.0 + 0.1);
    assert_eq!(rows[3][6].parse::<f64>().unwrap(), 1.0);
    assert_eq!(&rows[0][7], Mode::Waiting.name());
    assert_eq!(&rows[2][7], Mode::EcoApproach.name());
    // Car 2's command for tick 2 is missing: an empty mode, the row still there.
    assert_eq!(&rows[5][7], "");
    // One step's fuel per row, as the metrics integrate it.
    let class = EmissionClass::by_name("PC_petrol_Euro-4").unwrap();
    let step = class.rates_g_per_s(10.0 + 0.1, 0.5).scaled(0.01);
    assert_eq!(rows[2][8].parse::<f64>().unwrap(), step.fuel_g);
    assert_eq!(rows[2][9].parse::<f64>().unwrap(), step.co2_g);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_period_sums_to_the_metrics_totals() {
    let (file, dir) = on_disk("period");
    let m = metrics::from_file(&file).unwrap();
    for (period, rows_of_car2) in [(None, 5), (Some(0.02), 3), (Some(0.03), 2)] {
        let out = dir.join("long.csv");
        let outputs = Outputs {
            long_csv: Some(out.clone()),
            fcd: None,
        };
        export_trajectories(&file, &outputs, ticks_per_row_of(&file, period).unwrap()).unwrap();
        let rows = read_csv(&out);
        let n2 = rows.iter().filter(|r| &r[1] == "2").count();
        assert_eq!(n2, rows_of_car2, "period {period:?}");
        let (fuel, co2) = (sums(&rows, 8), sums(&rows, 9));
        for v in &m.vehicles {
            let rel = |a: f64, b: f64| ((a - b) / b).abs();
            assert!(rel(fuel[&v.id], v.fuel_g) < 1e-12, "period {period:?}");
            assert!(rel(co2[&v.id], v.co2_g) < 1e-12, "period {period:?}");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn fcd_is_well_formed_and_matches_the_long_csv() {
    let (file, dir) = on_disk("fcd");
    let outputs = Outputs {
        long_csv: Some(dir.join("long.csv")),
        fcd: Some(dir.join("sub/fcd.xml")),
    };
    let written = export_trajectories(&file, &outputs, 1).unwrap();
    assert_eq!(written.len(), 2);
    let rows = read_csv(&dir.join("long.csv"));
    let text = std::fs::read_to_string(dir.join("sub/fcd.xml")).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "fcd-export");
    let steps: Vec<_> = root.children().filter(|n| n.is_element()).collect();
    assert_eq!(steps.len(), 5);
    let mut i = 0;
    for step in steps {
        assert_eq!(step.tag_name().name(), "timestep");
        for v in step.children().filter(|n| n.is_element()) {
            let r = &rows[i];
            i += 1;
            let num = |a: &str| v.attribute(a).unwrap().parse::<f64>().unwrap();
            assert_eq!(step.attribute("time"), Some(&r[0]));
            assert_eq!(v.attribute("id"), Some(&r[1]));
            assert_eq!(v.attribute("type"), Some(&r[2]));
            assert_eq!(num("x"), r[3].parse::<f64>().unwrap());
            assert_eq!(v.attribute("lane"), Some(&r[4]));
            assert_eq!(num("speed"), r[5].parse::<f64>().unwrap());
            assert_eq!(num("acceleration"), r[6].parse::<f64>().unwrap());
            assert_eq!(num("angle"), 90.0);
            // Lane b is the second: one lane width to the right of lane a.
            let lane_y = if &r[4] == "a" { 0.0 } else { -3.5 };
            assert_eq!(num("y"), lane_y, "{r:?}");
            // pos from the farthest-back start of the paper fleet's cars.
            assert!(num("pos") >= 0.0);
        }
    }
    assert_eq!(i, rows.len());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_period_must_be_a_multiple_of_the_step() {
    assert_eq!(ticks_per_row(None, 0.01).unwrap(), 1);
    assert_eq!(ticks_per_row(Some(0.1), 0.01).unwrap(), 10);
    assert_eq!(ticks_per_row(Some(1.0), 0.01).unwrap(), 100);
    for bad in [0.0, -1.0, 0.015, 0.001, f64::NAN, f64::INFINITY] {
        let e = ticks_per_row(Some(bad), 0.01).unwrap_err();
        assert!(e.0.contains("multiple of the run's step"), "{bad}: {}", e.0);
    }
}

#[test]
fn the_fcd_header_is_well_formed() {
    let (start, rest) = FCD_HEADER.split_once("<!--").unwrap();
    let (comment, end) = rest.split_once("-->").unwrap();
    assert!(start.starts_with("<?xml") && end.trim() == "<fcd-export>");
    assert!(!comment.contains("--"), "{comment}");
}
