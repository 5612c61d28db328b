//! Unit tests of `plot`.

use std::collections::BTreeMap;

use super::*;
use crate::experiments::sweep::{Job, Provenance, grid};
use crate::inspect::corridor::CorridorTotals;
use crate::inspect::metrics::{ChannelMetrics, Latency, Metrics, Totals};

struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let dir = std::env::temp_dir().join(format!(
            "plant-sweep-plot-{name}-{}-{nanos}",
            std::process::id()
        ));
        Self(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        // Set PLANT_PLOT_KEEP to look at the images afterwards.
        if std::env::var_os("PLANT_PLOT_KEEP").is_none() {
            let _ = std::fs::remove_dir_all(&self.0);
        } else {
            eprintln!("kept {}", self.0.display());
        }
    }
}

/// A deterministic number in [0, 1) from `a` and `b` (splitmix64).
fn noise(a: u64, b: u64) -> f64 {
    let mut z = a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_add(0x6A09_E667_F3BC_C909);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

fn totals(collisions: u32, min_gap_m: Option<f64>, energy_kj: f64, crossed: u32) -> Totals {
    Totals {
        crossed_first_green: crossed,
        crossed_in_yellow: 0,
        collisions,
        red_light_violations: 0,
        human_red_light_violations: 0,
        stalled_past_line: 0,
        min_gap_m,
        human_min_gap_m: None,
        energy_kj,
        tractive_energy_kj: 0.4 * energy_kj,
        fuel_g: energy_kj / 43.0,
        co2_g: energy_kj / 43.0 * 3.1,
        co_g: 0.5,
        hc_g: 0.05,
        nox_g: 0.2,
        pm_g: 0.01,
        max_speed_mps: 15.6,
        max_abs_accel_mps2: 2.5,
        max_abs_jerk_mps3: 4.0,
        finished: 10,
        unfinished: 0,
    }
}

/// A run whose metrics worsen with loss and latency, the coop policy more so.
fn fake(job: Job) -> Outcome {
    let get = |key: &str| {
        job.settings
            .iter()
            .find(|(k, _)| k == key)
            .map_or(0.0, |(_, v)| *v)
    };
    let coop = job.policy == Policy::Coop;
    let risk = get("loss.p") * 2.0 + get("latency.fixed_ms") / 300.0 + get("burst.p");
    let n = |salt: u64| noise(job.index as u64 * 7 + job.seed, salt);
    let k = if coop { 1.0 } else { 0.4 };
    let collisions = if risk * k * n(1) > 0.35 {
        1 + (n(2) * 2.0) as u32
    } else {
        0
    };
    let gap = (6.5 - 4.5 * risk * k * (0.6 + 0.8 * n(3))).max(0.3);
    // Now and then a run without a leader.
    let min_gap = (n(4) > 0.04).then_some(gap);
    let energy = if coop { 380.0 } else { 455.0 } + 90.0 * risk * k + 25.0 * n(5);
    let crossed = (if coop { 9.0 } else { 7.0 } - 4.0 * risk * k * n(6)).round() as u32;
    let metrics = Metrics {
        policy: job.policy.to_string(),
        seed: job.seed,
        step_s: 0.01,
        sim_duration_s: 120.0,
        emission_class: "PC_petrol_Euro6".into(),
        vehicles: Vec::new(),
        totals: totals(collisions, min_gap, energy, crossed),
        channel: ChannelMetrics {
            sent: 12_000,
            receptions: 110_000,
            delivered: 100_000,
            dropped: BTreeMap::new(),
            delivery_ratio: 0.91,
            latency_ms: Latency {
                mean: 20.0,
                p99: 45.0,
            },
        },
        corridor: Default::default(),
        recording_warning: None,
    };
    let recording = PathBuf::from(format!("run-{}.mcap", job.index));
    Outcome {
        job,
        recording: Some(recording),
        metrics,
        provenance: Provenance::Ran,
    }
}

fn axis(key: &str, values: &[f64]) -> Axis {
    Axis {
        key: key.into(),
        knob: super::super::Knob::Fault(key.into()),
        values: values.to_vec(),
    }
}

fn outcomes(axes: &[Axis], seeds: u64, policies: &[&str]) -> Vec<Outcome> {
    let policies: Vec<Policy> = policies.iter().map(|p| p.parse().unwrap()).collect();
    grid(axes, seeds, &policies).into_iter().map(fake).collect()
}

fn check_png(path: &Path) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    assert_eq!((be(16), be(20)), SIZE);
    assert!(
        bytes.len() > 10_000,
        "{}: only {} bytes",
        path.display(),
        bytes.len()
    );
}

/// Each PNG followed by its SVG.
fn figures(pngs: &[PathBuf]) -> Vec<PathBuf> {
    pngs.iter()
        .flat_map(|p| [p.clone(), p.with_extension("svg")])
        .collect()
}

/// Every PNG a PNG of the figure's size, every SVG a document of the same size whose
/// text holds the figure's title.
fn check_figures(written: &[PathBuf]) {
    for path in written {
        if path.extension().is_some_and(|x| x == "svg") {
            let svg = std::fs::read_to_string(path).unwrap();
            assert!(svg.starts_with("<svg"), "{}", path.display());
            let size = format!("width=\"{}\" height=\"{}\"", SIZE.0, SIZE.1);
            assert!(svg.contains(&size), "{}: not {size}", path.display());
            assert!(
                svg.contains(" over ") && svg.matches("<text").count() > 20,
                "{}: no title or too little text",
                path.display()
            );
        } else {
            check_png(path);
        }
    }
}

#[test]
fn one_axis_line_plots() {
    let dir = TempDir::new("one");
    let axes = [axis("loss.p", &[0.0, 0.05, 0.1, 0.2, 0.3, 0.5])];
    let outcomes = outcomes(&axes, 8, &["ego", "coop"]);
    let written = plot_sweep(&axes, &outcomes, &dir.0, false).unwrap();
    assert_eq!(written, figures(&[dir.0.join("sweep.png")]));
    check_figures(&written);
}

#[test]
fn one_axis_one_policy_one_seed() {
    let dir = TempDir::new("one-single");
    let axes = [axis("latency.fixed_ms", &[0.0, 50.0, 100.0, 300.0])];
    let outcomes = outcomes(&axes, 1, &["coop"]);
    let written = plot_sweep(&axes, &outcomes, &dir.0, false).unwrap();
    assert_eq!(written, figures(&[dir.0.join("sweep.png")]));
    check_figures(&written);
}

#[test]
fn two_axes_heat_maps() {
    let dir = TempDir::new("two");
    let axes = [
        axis("loss.p", &[0.0, 0.1, 0.2, 0.3, 0.5]),
        axis("latency.fixed_ms", &[0.0, 20.0, 100.0, 300.0]),
    ];
    let outcomes = outcomes(&axes, 4, &["coop"]);
    let written = plot_sweep(&axes, &outcomes, &dir.0, false).unwrap();
    assert_eq!(written, figures(&[dir.0.join("sweep.png")]));
    check_figures(&written);
}

#[test]
fn dense_heat_map() {
    let dir = TempDir::new("dense");
    let axes = [
        axis(
            "range.v2v_m",
            &[
                25.0, 50.0, 100.0, 150.0, 200.0, 300.0, 400.0, 600.0, 800.0, 1200.0, 1600.0,
            ],
        ),
        axis(
            "latency.jitter_ms",
            &(0..9).map(|i| f64::from(i) * 12.5).collect::<Vec<_>>(),
        ),
    ];
    let outcomes = outcomes(&axes, 2, &["coop"]);
    let written = plot_sweep(&axes, &outcomes, &dir.0, false).unwrap();
    check_figures(&written);
}

#[test]
fn three_axes_two_policies_one_figure_each() {
    let dir = TempDir::new("three");
    let axes = [
        axis("loss.p", &[0.0, 0.2, 0.4]),
        axis("latency.fixed_ms", &[0.0, 100.0]),
        axis("burst.p", &[0.0, 0.1]),
    ];
    let outcomes = outcomes(&axes, 3, &["ego", "coop"]);
    let written = plot_sweep(&axes, &outcomes, &dir.0.join("sub"), false).unwrap();
    assert_eq!(
        written,
        figures(&[
            dir.0.join("sub/sweep-ego.png"),
            dir.0.join("sub/sweep-coop.png")
        ])
    );
    check_figures(&written);
}

#[test]
fn rejects_no_axes_and_unmatched_outcomes() {
    let dir = TempDir::new("bad");
    let axes = [axis("loss.p", &[0.0, 0.1])];
    let runs = outcomes(&axes, 1, &["coop"]);
    assert!(plot_sweep(&[], &runs, &dir.0, false).is_err());
    assert!(plot_sweep(&axes, &[], &dir.0, false).is_err());
    let other = [axis("burst.p", &[0.0])];
    assert!(plot_sweep(&other, &runs, &dir.0, false).is_err());
}

#[test]
fn table_places_runs_and_means() {
    let axes = [
        axis("loss.p", &[0.3, 0.0, 0.1]),
        axis("latency.fixed_ms", &[20.0]),
    ];
    let runs = outcomes(&axes, 2, &["ego", "coop"]);
    let t = Table::new(&axes, &runs).unwrap();
    assert_eq!(t.values[0], vec![0.0, 0.1, 0.3]);
    assert_eq!(t.policies, vec![Policy::Ego, Policy::Coop]);
    assert_eq!(t.seeds, 2);
    assert_eq!(t.rows.len(), 12);
    let heat = t.heat(1, Metric::Energy);
    let want = mean(
        runs.iter()
            .filter(|o| o.job.policy == Policy::Coop && o.job.settings[0].1 == 0.1)
            .map(|o| o.metrics.totals.energy_kj),
    );
    assert_eq!(heat[1][0], want);
    // The gap cell is the worst run's, not the mean.
    let gaps = t.heat(1, Metric::MinGap);
    let worst = runs
        .iter()
        .filter(|o| o.job.policy == Policy::Coop && o.job.settings[0].1 == 0.1)
        .filter_map(|o| o.metrics.totals.min_gap_m)
        .reduce(f64::min);
    assert_eq!(gaps[1][0], worst);
}

#[test]
fn labels_and_colours() {
    assert_eq!(key_label("loss.p"), "loss.p (probability)");
    assert_eq!(key_label("latency.fixed_ms"), "latency.fixed_ms (ms)");
    assert_eq!(key_label("range.v2v_m"), "range.v2v_m (m)");
    assert_eq!(
        key_label("range.nakagami_m"),
        "range.nakagami_m (Nakagami shape)"
    );
    assert_eq!(tick(0.30000000000000004), "0.3");
    assert_eq!(tick(-0.0), "0");
    assert_eq!(tick(100.0), "100");
    assert_eq!(Metric::Violations.format(0.25), "0.25");
    assert_eq!(file_safe("a b/c"), "a_b_c");
    let s = Scale::new(Metric::Violations, vec![0.0, 0.1, 3.0]);
    assert_eq!(s.colour(0.0), ZERO_COLLISIONS);
    let red = s.colour(0.1);
    assert!(red.0 > 200 && red.1 < 160, "{red:?}");
    let g = Scale::new(Metric::MinGap, vec![3.0, 6.0]);
    assert_eq!((g.lo, g.hi), (D_SAFE_M, 6.0));
    assert!(g.colour(1.5).0 > g.colour(1.5).2, "below d_safe is red");
}

/// A sweep of a corridor adds `corridor.png` (fuel per km, travel time, stops,
/// throughput against the key), and its lines are the corridor's totals.
#[test]
fn a_corridor_sweep_adds_its_figure() {
    let dir = TempDir::new("corridor");
    let axes = [Axis {
        key: "cav_share".into(),
        knob: super::super::Knob::CavShare,
        values: vec![0.0, 0.5, 1.0],
    }];
    let policies = [Policy::Ego, Policy::Coop];
    let outcomes: Vec<Outcome> = grid(&axes, 2, &policies)
        .into_iter()
        .map(|job| {
            let share = job.settings[0].1;
            let travel = 150.0 - 20.0 * share + job.seed as f64;
            let mut o = fake(job);
            o.metrics.corridor.totals = CorridorTotals {
                cars: 100,
                finished: 100,
                travel_time_s: travel,
                stops_per_car: 1.5 - share,
                fuel_g_per_km: 70.0 - 5.0 * share,
                throughput_veh_per_h: 900.0 + 200.0 * share,
                ..CorridorTotals::default()
            };
            o
        })
        .collect();
    let written = plot_sweep(&axes, &outcomes, &dir.0, true).unwrap();
    assert_eq!(
        written,
        figures(&[dir.0.join("sweep.png"), dir.0.join("corridor.png")])
    );
    check_figures(&written);
    let t = Table::new(&axes, &outcomes).unwrap();
    assert_eq!(t.line_values(1, 2, Metric::TravelTime), vec![130.0, 131.0]);
    assert_eq!(t.line_values(0, 0, Metric::Throughput), vec![900.0, 900.0]);
    // A run that finished no trip has no corridor figures to show.
    let mut none = outcomes[0].clone();
    none.metrics.corridor.totals.finished = 0;
    assert_eq!(Metric::FuelPerKm.value(&none.metrics), None);
    assert_eq!(
        key_label("cav_share"),
        "cav_share (share of automated cars)"
    );
}
