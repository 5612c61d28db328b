//! Heat maps: two or more varied keys, one cell per pair of the first two.

use super::*;

pub(super) fn lerp(a: RGBColor, b: RGBColor, t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.5
    };
    let c = |x: u8, y: u8| (f64::from(x) + (f64::from(y) - f64::from(x)) * t).round() as u8;
    RGBColor(c(a.0, b.0), c(a.1, b.1), c(a.2, b.2))
}

pub(super) fn ink_on(bg: RGBColor) -> RGBColor {
    let lum = 0.299 * f64::from(bg.0) + 0.587 * f64::from(bg.1) + 0.114 * f64::from(bg.2);
    if lum < 140.0 { WHITE } else { BLACK }
}

/// The colour scale of a metric's heat maps, shared by all policies' figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Scale {
    pub(super) metric: Metric,
    pub(super) lo: f64,
    pub(super) hi: f64,
}

impl Scale {
    pub(super) fn new(metric: Metric, cells: Vec<f64>) -> Self {
        let (lo, hi) = cells
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
        let (lo, hi) = match metric {
            Metric::Violations => (0.0, hi.max(1.0)),
            Metric::MinGap => {
                let (lo, hi) = (lo.min(D_SAFE_M), hi.max(D_SAFE_M));
                if hi - lo < 1e-9 {
                    (lo - 0.5, hi + 0.5)
                } else {
                    (lo, hi)
                }
            }
            _ => padded(lo, hi, 0.0, 1.0),
        };
        Self { metric, lo, hi }
    }

    pub(super) fn colour(&self, v: f64) -> RGBColor {
        let t = (v - self.lo) / (self.hi - self.lo);
        match self.metric {
            Metric::Violations if v <= 1e-9 => ZERO_COLLISIONS,
            Metric::Violations => lerp(RGBColor(251, 140, 110), RGBColor(153, 0, 13), v / self.hi),
            Metric::MinGap if v < D_SAFE_M => lerp(
                RGBColor(239, 59, 44),
                RGBColor(153, 0, 13),
                (D_SAFE_M - v) / (D_SAFE_M - self.lo),
            ),
            Metric::MinGap => lerp(
                RGBColor(222, 235, 247),
                RGBColor(33, 102, 172),
                (v - D_SAFE_M) / (self.hi - D_SAFE_M),
            ),
            Metric::Energy => lerp(RGBColor(255, 247, 188), RGBColor(204, 76, 2), t),
            Metric::Crossed | Metric::Throughput => {
                lerp(RGBColor(242, 240, 247), RGBColor(84, 39, 143), t)
            }
            Metric::FuelPerKm => lerp(RGBColor(255, 247, 188), RGBColor(204, 76, 2), t),
            Metric::TravelTime | Metric::Stops => {
                lerp(RGBColor(254, 229, 217), RGBColor(165, 15, 21), t)
            }
        }
    }
}

pub(super) fn heat_figure<DB: Canvas>(
    root: &Area<DB>,
    table: &Table,
    policy: usize,
    scales: &[Scale; 4],
    figure: Figure,
) -> Result<()> {
    let (kx, ky) = (key_label(&table.keys[0]), key_label(&table.keys[1]));
    let (top, body) = root.split_vertically(HEADER_PX);
    let mut over = table.seeds_text();
    if table.keys.len() > 2 {
        over = format!("{over} and over {}", table.keys[2..].join(", "));
    }
    header(
        &top,
        &format!(
            "{} over {kx} \u{d7} {ky}: policy {}",
            figure.title(),
            table.policies[policy]
        ),
        &format!(
            "cell = mean over {over} (min gap: the smallest), below it the runs' range; green: no collision, \
             red-light run or unfinished trip; dark red frame: a gap below d_safe = {} m",
            tick(D_SAFE_M)
        ),
    )?;
    let panels = body.split_evenly((2, 2));
    for ((panel, metric), scale) in panels.iter().zip(figure.metrics()).zip(scales) {
        heat_panel(
            root,
            panel,
            &table.heat(policy, metric),
            &table.heat_range(policy, metric),
            table,
            (&kx, &ky),
            scale,
        )?;
    }
    Ok(())
}

/// One heat map and its colour bar; `root` is the whole image, for text drawn at
/// absolute pixels outside the plotting area.
// One plotters chart drawn in one pass, as `line_panel` (same reason).
#[allow(clippy::too_many_lines)]
pub(super) fn heat_panel<DB: Canvas>(
    root: &Area<DB>,
    panel: &Area<DB>,
    cells: &[Vec<Option<f64>>],
    ranges: &[Vec<Option<(f64, f64)>>],
    table: &Table,
    (kx, ky): (&str, &str),
    scale: &Scale,
) -> Result<()> {
    let metric = scale.metric;
    let (xs, ys) = (&table.values[0], &table.values[1]);
    let (nx, ny) = (xs.len(), ys.len());
    let (pw, _) = panel.dim_in_pixel();
    let (map, bar) = panel.split_horizontally(pw.saturating_sub(BAR_AREA_PX));
    let mut chart = ChartBuilder::on(&map)
        .margin(10)
        .margin_top(CAPTION_PX + 22)
        .margin_left(14)
        .x_label_area_size(62)
        .y_label_area_size(100)
        .build_cartesian_2d(0.0..nx as f64, 0.0..ny as f64)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(0)
        .y_labels(0)
        .axis_desc_style((FONT, AXIS_DESC_PX))
        .x_desc(kx)
        .y_desc(ky)
        .draw()?;

    let ((left, top), (right, bottom)) = (
        chart.backend_coord(&(0.0, ny as f64)),
        chart.backend_coord(&(nx as f64, 0.0)),
    );
    let cell_w = f64::from(right - left) / nx as f64;
    let cell_h = f64::from(bottom - top) / ny as f64;
    label(
        root,
        metric.caption(),
        CAPTION_PX,
        BLACK,
        HPos::Center,
        ((left + right) / 2, top - CAPTION_PX as i32 / 2 - 10),
    )?;

    for (ix, column) in cells.iter().enumerate() {
        for (iy, v) in column.iter().enumerate() {
            let (x, y) = (ix as f64, iy as f64);
            let fill = v.map_or(NO_DATA, |v| scale.colour(v));
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x, y), (x + 1.0, y + 1.0)],
                fill.filled(),
            )))?;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x, y), (x + 1.0, y + 1.0)],
                WHITE.stroke_width(2),
            )))?;
            let unsafe_gap = metric == Metric::MinGap && v.is_some_and(|v| v < D_SAFE_M);
            if unsafe_gap {
                let mut frame =
                    Rectangle::new([(x, y), (x + 1.0, y + 1.0)], MARK_COLOUR.stroke_width(4));
                frame.set_margin(4, 4, 4, 4);
                chart.draw_series(std::iter::once(frame))?;
            }
            let text = v.map_or_else(|| "n/a".to_string(), |v| metric.format(v));
            let px = (cell_h * 0.45)
                .min(cell_w * 0.85 / (0.62 * text.chars().count() as f64))
                .clamp(10.0, 26.0);
            let small = (px * 0.72).max(10.0);
            // Under the value: "< d_safe" for a gap below it, else the runs' range.
            // (None when the runs agree to the digits shown.)
            let spread = ranges[ix][iy]
                .map(|(lo, hi)| (metric.format(lo), metric.format(hi)))
                .filter(|(lo, hi)| lo != hi)
                .map(|(lo, hi)| format!("{lo}\u{2013}{hi}"));
            let note = match (unsafe_gap, spread) {
                (true, _) => Some("< d_safe".to_string()),
                (false, spread) => spread,
            }
            .filter(|note| {
                cell_h > 1.25 * px + 1.25 * small + 8.0
                    && cell_w * 0.92 > 0.62 * small * note.chars().count() as f64
            });
            let ink = ink_on(fill);
            let (cx, cy) = chart.backend_coord(&(x + 0.5, y + 0.5));
            let lift = if note.is_some() {
                (0.6 * small).round() as i32
            } else {
                0
            };
            label(root, &text, px as u32, ink, HPos::Center, (cx, cy - lift))?;
            if let Some(note) = note {
                let below = (0.65 * px + 0.15 * small).round() as i32;
                label(
                    root,
                    &note,
                    small as u32,
                    ink,
                    HPos::Center,
                    (cx, cy - lift + below),
                )?;
            }
        }
    }

    // The axes' values at the cells' centres, thinned out if they would overlap.
    let x_texts: Vec<String> = xs.iter().map(|v| tick(*v)).collect();
    let widest = x_texts
        .iter()
        .map(|t| text_width(root, t, TICK_PX))
        .collect::<Result<Vec<_>>>()?
        .into_iter()
        .max()
        .unwrap_or(0);
    let every = ((f64::from(widest) + 12.0) / cell_w).ceil().max(1.0) as usize;
    for (ix, t) in x_texts.iter().enumerate().step_by(every) {
        let cx = left + ((ix as f64 + 0.5) * cell_w).round() as i32;
        root.draw(&PathElement::new(
            vec![(cx, bottom), (cx, bottom + 6)],
            BLACK,
        ))?;
        label(root, t, TICK_PX, BLACK, HPos::Center, (cx, bottom + 20))?;
    }
    let every = ((f64::from(TICK_PX) + 6.0) / cell_h).ceil().max(1.0) as usize;
    for (iy, v) in ys.iter().enumerate().step_by(every) {
        let cy = bottom - ((iy as f64 + 0.5) * cell_h).round() as i32;
        root.draw(&PathElement::new(vec![(left - 6, cy), (left, cy)], BLACK))?;
        label(
            root,
            &tick(*v),
            TICK_PX,
            BLACK,
            HPos::Right,
            (left - 10, cy),
        )?;
    }

    let (bx, _) = bar.get_base_pixel();
    colour_bar(root, scale, (bx + 6, top, bottom))?;
    Ok(())
}

/// A vertical colour bar `x..x+24` from `top` to `bottom` (absolute pixels) with its
/// values to the right.
pub(super) fn colour_bar<DB: Canvas>(
    root: &Area<DB>,
    scale: &Scale,
    (x, top, bottom): (i32, i32, i32),
) -> Result<()> {
    const W: i32 = 24;
    let (lo, hi) = (scale.lo, scale.hi);
    // Collisions: a block for 0 at the bottom, the red ramp of (0, hi] above it.
    let (ramp_bottom, ramp_lo) = if scale.metric == Metric::Violations {
        let block = ((bottom - top) / 7).max(14);
        root.draw(&Rectangle::new(
            [(x, bottom - block), (x + W, bottom)],
            ZERO_COLLISIONS.filled(),
        ))?;
        root.draw(&Rectangle::new(
            [(x, bottom - block), (x + W, bottom)],
            BLACK,
        ))?;
        label(
            root,
            "0",
            TICK_PX,
            BLACK,
            HPos::Left,
            (x + W + 8, bottom - block / 2),
        )?;
        (bottom - block - 6, 1e-6 * hi)
    } else {
        (bottom, lo)
    };
    let h = f64::from((ramp_bottom - top).max(1));
    let value_at = |y: i32| ramp_lo + f64::from(ramp_bottom - y) / h * (hi - ramp_lo);
    let y_of = |v: f64| ramp_bottom - ((v - ramp_lo) / (hi - ramp_lo) * h).round() as i32;
    for y in top..ramp_bottom {
        root.draw(&Rectangle::new(
            [(x, y), (x + W, y + 1)],
            scale.colour(value_at(y) - 1e-9 * (hi - ramp_lo)).filled(),
        ))?;
    }
    root.draw(&Rectangle::new([(x, top), (x + W, ramp_bottom)], BLACK))?;

    let mut marks: Vec<(f64, String)> = Vec::new();
    match scale.metric {
        Metric::Violations => marks.push((hi, scale.metric.format(hi))),
        Metric::MinGap => {
            marks.push((D_SAFE_M, format!("{} d_safe", tick(D_SAFE_M))));
            marks.push((lo, scale.metric.format(lo)));
            marks.push((hi, scale.metric.format(hi)));
        }
        _ => {
            marks.push((lo, scale.metric.format(lo)));
            marks.push((hi, scale.metric.format(hi)));
            let mid = (lo + hi) / 2.0;
            marks.push((mid, scale.metric.format(mid)));
        }
    }
    let mut placed: Vec<i32> = Vec::new();
    for (v, text) in marks {
        let y = y_of(v).clamp(top, ramp_bottom);
        if placed.iter().any(|p| (p - y).abs() < TICK_PX as i32 + 4) {
            continue;
        }
        placed.push(y);
        root.draw(&PathElement::new(vec![(x + W, y), (x + W + 5, y)], BLACK))?;
        label(root, &text, TICK_PX, BLACK, HPos::Left, (x + W + 8, y))?;
    }
    Ok(())
}
