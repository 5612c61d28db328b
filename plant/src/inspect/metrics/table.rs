//! The text report of `plant inspect metrics` and `plant run`: one row per car, the
//! totals, the corridor's figures on a corridor, and the channel.

use super::Metrics;

/// Human-readable result table, one row per car.
pub fn table(m: &Metrics) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "policy {}  seed {}  sim {:.2} s  step {} s\n",
        m.policy, m.seed, m.sim_duration_s, m.step_s
    ));
    // On a corridor, "cross_s" and "green" are the first signal's; the trip's travel
    // time and delay follow.
    let corridor = m.is_corridor();
    s.push_str("car  lane  cross_s   green   stops  fuel_kJ  co2_g  wheel_kJ  min_gap_m");
    s.push_str(if corridor {
        "  travel_s  delay_s\n"
    } else {
        "\n"
    });
    for v in &m.vehicles {
        let green = match (v.green_index, v.crossed_in_yellow) {
            (Some(g), false) => format!("{}", g + 1),
            (Some(g), true) => format!("{} (y)", g + 1),
            (None, _) => "-".into(),
        };
        s.push_str(&format!(
            "{:>3}  {:>4}  {:>7}  {:>6}  {:>5}  {:>7.1}  {:>5.1}  {:>8.1}  {:>9}\n",
            v.id,
            match &v.cross_lane {
                Some(l) if *l != v.lane => format!("{}>{l}", v.lane),
                _ => v.lane.clone(),
            },
            v.cross_time_s.map_or("-".into(), |t| format!("{t:.2}")),
            green,
            v.stops,
            v.energy_kj,
            v.co2_g,
            v.tractive_energy_kj,
            v.min_gap_m.map_or("-".into(), |g| format!("{g:.2}")),
        ));
        if corridor {
            let secs = |t: Option<f64>| t.map_or("-".into(), |t| format!("{t:.1}"));
            s.pop();
            s.push_str(&format!(
                "  {:>8}  {:>7}\n",
                secs(v.trip.travel_time_s),
                secs(v.trip.delay_s)
            ));
        }
    }
    let t = &m.totals;
    s.push_str(&format!(
        "first green: {} cars ({} in yellow)  collisions: {}  red-light violations: {}  \
         min gap: {}  max speed: {:.2} m/s  max |a|: {:.2} m/s^2\n\
         per car{}: fuel energy {:.1} kJ  CO2 {:.1} g  wheel energy {:.1} kJ\n",
        t.crossed_first_green,
        t.crossed_in_yellow,
        t.collisions,
        match t.human_red_light_violations {
            0 => t.red_light_violations.to_string(),
            h => format!("{} (and {h} by human drivers)", t.red_light_violations),
        },
        match (t.min_gap_m, t.human_min_gap_m) {
            (g, Some(h)) => format!(
                "{} (human drivers {h:.2} m)",
                g.map_or("-".into(), |g| format!("{g:.2} m"))
            ),
            (g, None) => g.map_or("-".into(), |g| format!("{g:.2} m")),
        },
        t.max_speed_mps,
        t.max_abs_accel_mps2,
        if t.unfinished > 0 && t.finished > 0 {
            format!(" (the {} finished trips)", t.finished)
        } else {
            String::new()
        },
        t.energy_kj,
        t.co2_g,
        t.tractive_energy_kj,
    ));
    if t.stalled_past_line > 0 || t.finished < m.vehicles.len() as u32 {
        s.push_str(&format!(
            "WARNING: {} of {} trips finished; {} standstill(s) past the stop line\n",
            t.finished,
            m.vehicles.len(),
            t.stalled_past_line
        ));
    }
    if m.is_corridor() {
        s.push_str(&crate::inspect::corridor::table(&m.corridor));
    }
    s.push_str(&format!(
        "channel: {} sent, {} of {} receptions delivered ({:.1} %), latency mean {:.1} ms p99 {:.1} ms\n",
        m.channel.sent,
        m.channel.delivered,
        m.channel.receptions,
        100.0 * m.channel.delivery_ratio,
        m.channel.latency_ms.mean,
        m.channel.latency_ms.p99,
    ));
    s
}
