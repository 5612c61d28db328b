//! `plant compare`: Ego-EAD against Coop-EAD on one fleet, as two real runs, and the
//! paper's tables side by side: clusters and sequences per lane (Tables III and IV),
//! cars through the first green and the throughput change, energy and emissions per
//! car per trip with signed changes (Table V), safety figures, and the time-distance
//! diagrams of both runs (Fig. 9 and 10).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;

use crate::inspect::metrics::{Metrics, VehicleMetrics};

/// Signed relative change from `base` to `new`, in percent (None if base is 0).
pub fn change_pct(base: f64, new: f64) -> Option<f64> {
    (base != 0.0).then(|| 100.0 * (new - base) / base)
}

/// `inspect diff --json`: both runs' metrics and the signed changes from `a` to `b`.
pub fn diff_json(a: &Metrics, b: &Metrics) -> serde_json::Value {
    serde_json::json!({
        "a": a,
        "b": b,
        "energy_change_pct": change_pct(a.totals.energy_kj, b.totals.energy_kj),
        "co2_change_pct": change_pct(a.totals.co2_g, b.totals.co2_g),
        "throughput_change_pct": change_pct(
            a.totals.crossed_first_green as f64,
            b.totals.crossed_first_green as f64
        ),
    })
}

fn fmt_change(c: Option<f64>) -> String {
    c.map_or("-".into(), |c| format!("{c:+.1} %"))
}

/// The signed change from `base` to `new`, printed (`-` when base is 0).
pub fn fmt_change_from(base: f64, new: f64) -> String {
    fmt_change(change_pct(base, new))
}

/// Cars per green window and lane, in crossing order: the table the paper prints as
/// Table III (Ego-EAD) and Table IV (Coop-EAD), here from what actually crossed.
pub fn clusters(m: &Metrics) -> BTreeMap<Option<u32>, BTreeMap<String, Vec<u32>>> {
    let mut crossed: Vec<&VehicleMetrics> = m.vehicles.iter().collect();
    crossed.sort_by(|a, b| {
        a.cross_time_s
            .unwrap_or(f64::INFINITY)
            .total_cmp(&b.cross_time_s.unwrap_or(f64::INFINITY))
    });
    let mut out: BTreeMap<Option<u32>, BTreeMap<String, Vec<u32>>> = BTreeMap::new();
    for v in crossed {
        let lane = v.cross_lane.clone().unwrap_or_else(|| v.lane.clone());
        out.entry(v.green_index)
            .or_default()
            .entry(lane)
            .or_default()
            .push(v.id);
    }
    out
}

fn cluster_table(m: &Metrics, name: &str, lanes: &[String]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{name}: clusters and sequences per lane (what crossed when)"
    );
    for (window, by_lane) in clusters(m) {
        let title = match window {
            Some(g) => format!("  green {}", g + 1),
            None => "  never crossed".to_string(),
        };
        let _ = writeln!(s, "{title}");
        for lane in lanes {
            let cars = by_lane.get(lane).map(Vec::as_slice).unwrap_or(&[]);
            let list: Vec<String> = cars.iter().map(|c| c.to_string()).collect();
            let _ = writeln!(s, "    lane {lane}: {}", list.join(" "));
        }
    }
    s
}

#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    pub ego: Metrics,
    pub coop: Metrics,
    pub throughput_change_pct: Option<f64>,
    pub energy_change_pct: Option<f64>,
    pub co2_change_pct: Option<f64>,
}

impl Comparison {
    pub fn new(ego: Metrics, coop: Metrics) -> Self {
        let throughput_change_pct = change_pct(
            ego.totals.crossed_first_green as f64,
            coop.totals.crossed_first_green as f64,
        );
        let energy_change_pct = change_pct(ego.totals.energy_kj, coop.totals.energy_kj);
        let co2_change_pct = change_pct(ego.totals.co2_g, coop.totals.co2_g);
        Self {
            ego,
            coop,
            throughput_change_pct,
            energy_change_pct,
            co2_change_pct,
        }
    }

    /// The report `plant compare` prints.
    pub fn report(&self, lanes: &[String]) -> String {
        let (e, c) = (&self.ego.totals, &self.coop.totals);
        let mut s = String::new();
        s.push_str(&cluster_table(&self.ego, "Ego-EAD", lanes));
        s.push('\n');
        s.push_str(&cluster_table(&self.coop, "Coop-EAD", lanes));
        s.push('\n');
        let _ = writeln!(
            s,
            "through the first green: Ego-EAD {}, Coop-EAD {}  (throughput {})",
            e.crossed_first_green,
            c.crossed_first_green,
            fmt_change(self.throughput_change_pct)
        );
        s.push('\n');
        s.push_str(&side_by_side(&self.ego, &self.coop, "Ego-EAD", "Coop-EAD"));
        s
    }
}

/// Two runs' metrics side by side with signed changes from `a` to `b`: energy and
/// emissions per car per trip (Table V), safety, the channel, and on a corridor its
/// travel times, queues and throughput per green. `plant compare` prints it for
/// Ego-EAD against Coop-EAD, `plant inspect diff` for any two files.
pub fn side_by_side(a: &Metrics, b: &Metrics, name_a: &str, name_b: &str) -> String {
    let (e, c) = (&a.totals, &b.totals);
    let mut s = String::new();
    let class = if a.emission_class == b.emission_class {
        a.emission_class.clone()
    } else {
        format!("{} / {}", a.emission_class, b.emission_class)
    };
    let _ = writeln!(
        s,
        "{:<34} {name_a:>10}  {name_b:>10}    change",
        format!("per car per trip (HBEFA4 {class})")
    );
    let rows: [(&str, f64, f64, usize); 8] = [
        ("fuel energy (kJ)", e.energy_kj, c.energy_kj, 1),
        ("CO2 (g)", e.co2_g, c.co2_g, 2),
        ("CO (g)", e.co_g, c.co_g, 4),
        ("HC (g)", e.hc_g, c.hc_g, 4),
        ("NOx (g)", e.nox_g, c.nox_g, 4),
        ("PM (g)", e.pm_g, c.pm_g, 5),
        ("fuel (g)", e.fuel_g, c.fuel_g, 2),
        (
            "wheel energy (kJ, Eq. 19-21)",
            e.tractive_energy_kj,
            c.tractive_energy_kj,
            1,
        ),
    ];
    for (name, x, y, prec) in rows {
        let _ = writeln!(
            s,
            "  {name:<32} {x:>10.prec$}  {y:>10.prec$}  {:>8}",
            fmt_change(change_pct(x, y))
        );
    }
    s.push('\n');
    let _ = writeln!(s, "{:<34} {name_a:>10}  {name_b:>10}", "safety");
    let gap = |g: Option<f64>| g.map_or("-".into(), |g| format!("{g:.2}"));
    let int_rows: [(&str, u32, u32); 3] = [
        (
            "cars through the first green",
            e.crossed_first_green,
            c.crossed_first_green,
        ),
        ("collisions", e.collisions, c.collisions),
        (
            "red-light violations",
            e.red_light_violations,
            c.red_light_violations,
        ),
    ];
    for (name, x, y) in int_rows {
        let _ = writeln!(s, "  {name:<32} {x:>10}  {y:>10}");
    }
    let _ = writeln!(
        s,
        "  {:<32} {:>10}  {:>10}",
        "min gap (m)",
        gap(e.min_gap_m),
        gap(c.min_gap_m)
    );
    let f_rows: [(&str, f64, f64); 3] = [
        ("max speed (m/s)", e.max_speed_mps, c.max_speed_mps),
        (
            "max |accel| (m/s^2)",
            e.max_abs_accel_mps2,
            c.max_abs_accel_mps2,
        ),
        (
            "max |jerk| (m/s^3)",
            e.max_abs_jerk_mps3,
            c.max_abs_jerk_mps3,
        ),
    ];
    for (name, x, y) in f_rows {
        let _ = writeln!(s, "  {name:<32} {x:>10.2}  {y:>10.2}");
    }
    s.push('\n');
    s.push_str(&channel_rows(a, b, name_a, name_b));
    if a.is_corridor() || b.is_corridor() {
        s.push('\n');
        s.push_str(&crate::inspect::corridor::side_by_side(
            &a.corridor,
            &b.corridor,
            name_a,
            name_b,
        ));
    }
    s
}

/// The channel rows of [`side_by_side`].
fn channel_rows(a: &Metrics, b: &Metrics, name_a: &str, name_b: &str) -> String {
    let mut s = String::new();
    let (ca, cb) = (&a.channel, &b.channel);
    let _ = writeln!(s, "{:<34} {name_a:>10}  {name_b:>10}    change", "channel");
    let _ = writeln!(
        s,
        "  {:<32} {:>10}  {:>10}  {:>8}",
        "messages sent",
        ca.sent,
        cb.sent,
        fmt_change(change_pct(ca.sent as f64, cb.sent as f64))
    );
    let _ = writeln!(
        s,
        "  {:<32} {:>9.1}%  {:>9.1}%",
        "delivered",
        100.0 * ca.delivery_ratio,
        100.0 * cb.delivery_ratio
    );
    let _ = writeln!(
        s,
        "  {:<32} {:>10.1}  {:>10.1}",
        "latency mean (ms)", ca.latency_ms.mean, cb.latency_ms.mean
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changes_are_signed() {
        assert_eq!(change_pct(10.0, 15.0), Some(50.0));
        assert!((change_pct(1.161, 1.398).unwrap() - 20.41).abs() < 0.01);
        assert_eq!(change_pct(0.0, 1.0), None);
        assert_eq!(fmt_change(Some(-11.04)), "-11.0 %");
        assert_eq!(fmt_change(Some(50.0)), "+50.0 %");
    }
}
