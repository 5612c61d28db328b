//! Line plots: one varied key, the mean over seeds as a line, every seed a dot.

use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;

use super::*;

#[derive(Clone)]
pub(super) enum Swatch {
    Line(RGBColor),
    Dots(Vec<RGBColor>),
    Dashed(RGBColor),
}

/// A legend row centred in `area` at height `y`.
pub(super) fn legend<DB: Canvas>(
    area: &Area<DB>,
    y: i32,
    entries: &[(Swatch, String)],
) -> Result<()> {
    const SWATCH: i32 = 34;
    const GAP: i32 = 10;
    const SPACING: i32 = 36;
    let widths = entries
        .iter()
        .map(|(_, t)| text_width(area, t, SUBTITLE_PX))
        .collect::<Result<Vec<_>>>()?;
    let total: i32 = widths.iter().map(|w| SWATCH + GAP + w).sum::<i32>()
        + SPACING * (entries.len() as i32 - 1).max(0);
    let (w, _) = area.dim_in_pixel();
    let mut x = (w as i32 - total) / 2;
    for ((swatch, text), tw) in entries.iter().zip(widths) {
        match swatch {
            Swatch::Line(c) => {
                area.draw(&PathElement::new(
                    vec![(x, y), (x + SWATCH, y)],
                    c.stroke_width(3),
                ))?;
                area.draw(&Circle::new((x + SWATCH / 2, y), 6, c.filled()))?;
            }
            Swatch::Dots(colours) => {
                let n = colours.len() as i32;
                for (k, c) in colours.iter().enumerate() {
                    let cx = x + SWATCH / 2 + (2 * k as i32 - (n - 1)) * 6;
                    area.draw(&Circle::new((cx, y), 4, c.mix(0.5).filled()))?;
                }
            }
            Swatch::Dashed(c) => area.draw(&DashedPathElement::new(
                vec![(x, y), (x + SWATCH, y)],
                8,
                5,
                c.stroke_width(2),
            ))?,
        }
        label(
            area,
            text,
            SUBTITLE_PX,
            BLACK,
            HPos::Left,
            (x + SWATCH + GAP, y),
        )?;
        x += SWATCH + GAP + tw + SPACING;
    }
    Ok(())
}

pub(super) fn line_figure<DB: Canvas>(
    root: &Area<DB>,
    table: &Table,
    figure: Figure,
) -> Result<()> {
    let key = key_label(&table.keys[0]);
    let (top, body) = root.split_vertically(HEADER_PX);
    let policies = match table.policies.len() {
        1 => format!("policy {}", table.policies[0]),
        _ => format!(
            "policies {}",
            table
                .policies
                .iter()
                .map(|p| p.name())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    label(
        &top,
        &format!(
            "{} over {key}: {policies}, {}",
            figure.title(),
            table.seeds_text()
        ),
        TITLE_PX,
        BLACK,
        HPos::Center,
        ((SIZE.0 / 2) as i32, 28),
    )?;
    let colours: Vec<RGBColor> = (0..table.policies.len())
        .map(|p| PALETTE[p % PALETTE.len()])
        .collect();
    let mut entries: Vec<(Swatch, String)> = table
        .policies
        .iter()
        .zip(&colours)
        .map(|(name, &c)| {
            let what = if table.seeds == 1 {
                name.to_string()
            } else {
                format!("{name}: mean over {}", table.seeds_text())
            };
            (Swatch::Line(c), what)
        })
        .collect();
    if table.seeds > 1 {
        entries.push((
            Swatch::Dots(colours),
            "one run (seed); bar: their range".to_string(),
        ));
    }
    if figure.metrics().contains(&Metric::MinGap) {
        entries.push((
            Swatch::Dashed(D_SAFE_COLOUR),
            format!("d_safe = {} m", tick(D_SAFE_M)),
        ));
    }
    legend(&top, 68, &entries)?;

    let panels = body.split_evenly((2, 2));
    for (panel, metric) in panels.iter().zip(figure.metrics()) {
        line_panel(root, panel, table, metric, &key)?;
    }
    Ok(())
}

pub(super) fn padded(lo: f64, hi: f64, frac: f64, min_span: f64) -> (f64, f64) {
    let span = hi - lo;
    if span < 1e-12 {
        let half = (lo.abs() * 0.1).max(min_span / 2.0);
        (lo - half, hi + half)
    } else {
        (lo - frac * span, hi + frac * span)
    }
}

/// One metric against the key; `root` is the whole image, for text placed at
/// absolute pixels.
// One plotters chart drawn in one pass: its coordinate system, mesh, series, the
// d_safe line and the labels placed in its pixels. Split, every piece would take the
// chart context and its coordinate spec; the sequence reads better whole.
#[allow(clippy::too_many_lines)]
pub(super) fn line_panel<DB: Canvas>(
    root: &Area<DB>,
    panel: &Area<DB>,
    table: &Table,
    metric: Metric,
    key: &str,
) -> Result<()> {
    let xs = &table.values[0];
    let (x0, x1) = padded(xs[0], xs[xs.len() - 1], 0.05, 1.0);
    let runs: Vec<Vec<Vec<f64>>> = (0..table.policies.len())
        .map(|p| {
            (0..xs.len())
                .map(|j| table.line_values(p, j, metric))
                .collect()
        })
        .collect();
    let all = runs.iter().flatten().flatten().copied();
    let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let (y0, y1) = match metric {
        m if m.is_count() => {
            let floor = if metric == Metric::MinGap {
                D_SAFE_M
            } else {
                1.0
            };
            let top = if hi.is_finite() { hi.max(floor) } else { floor } * 1.12;
            (-0.04 * top, top)
        }
        _ if lo.is_finite() => padded(lo, hi, 0.12, 2.0),
        _ => (0.0, 1.0),
    };

    let mut chart = ChartBuilder::on(panel)
        .margin(10)
        .margin_top(CAPTION_PX + 22)
        .margin_right(30)
        .x_label_area_size(62)
        .y_label_area_size(92)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_labels(10)
        .y_labels(8)
        .y_label_offset(if DB::RASTER { raster_shift(TICK_PX) } else { 0 })
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style((FONT, TICK_PX))
        .axis_desc_style((FONT, AXIS_DESC_PX))
        .x_desc(key)
        .bold_line_style(RGBColor(205, 205, 205))
        .light_line_style(RGBColor(238, 238, 238))
        .draw()?;
    let ((left, top), (right, bottom)) = (
        chart.backend_coord(&(x0, y1)),
        chart.backend_coord(&(x1, y0)),
    );
    label(
        root,
        metric.caption(),
        CAPTION_PX,
        BLACK,
        HPos::Center,
        ((left + right) / 2, top - CAPTION_PX as i32 / 2 - 10),
    )?;
    let (px, _) = panel.get_base_pixel();
    text_line(
        root,
        metric.y_desc(),
        AXIS_DESC_PX,
        BLACK,
        HPos::Center,
        (px + 8 + AXIS_DESC_PX as i32 / 2, (top + bottom) / 2),
        true,
    )?;

    if metric == Metric::MinGap {
        chart.draw_series(DashedLineSeries::new(
            [(x0, D_SAFE_M), (x1, D_SAFE_M)],
            10,
            6,
            D_SAFE_COLOUR.stroke_width(2),
        ))?;
        let (lx, ly) = chart.backend_coord(&(x0, D_SAFE_M));
        label(
            root,
            &format!("d_safe = {} m", tick(D_SAFE_M)),
            TICK_PX,
            D_SAFE_COLOUR,
            HPos::Left,
            (lx + 8, ly - 14),
        )?;
        // Values where no run had a car ahead.
        for (j, &x) in xs.iter().enumerate() {
            if runs.iter().all(|per_x| per_x[j].is_empty()) {
                let (cx, cy) = chart.backend_coord(&(x, 0.0));
                label(
                    root,
                    "n/a",
                    TICK_PX,
                    RGBColor(110, 110, 110),
                    HPos::Center,
                    (cx, cy - 16),
                )?;
            }
        }
    }

    let n_policies = runs.len() as f64;
    for (p, per_x) in runs.iter().enumerate() {
        let colour = PALETTE[p % PALETTE.len()];
        // Every run, spread a little sideways so equal values stay countable; the
        // policies side by side.
        let shift = ((p as f64 - (n_policies - 1.0) / 2.0) * 16.0).round() as i32;
        for (j, values) in per_x.iter().enumerate() {
            if table.seeds == 1 && n_policies == 1.0 {
                break;
            }
            let n = values.len() as f64;
            let step = (14.0 / n).min(4.0);
            chart.draw_series(values.iter().enumerate().map(|(k, &v)| {
                let dx = shift + ((k as f64 - (n - 1.0) / 2.0) * step).round() as i32;
                EmptyElement::at((xs[j], v)) + Circle::new((dx, 0), 4, colour.mix(0.45).filled())
            }))?;
            range_bar(root, &chart, (xs[j], values), shift, colour)?;
        }
        let means: Vec<(f64, f64)> = per_x
            .iter()
            .enumerate()
            .filter_map(|(j, v)| mean(v.iter().copied()).map(|m| (xs[j], m)))
            .collect();
        chart.draw_series(LineSeries::new(
            means.iter().copied(),
            colour.stroke_width(3),
        ))?;
        chart.draw_series(means.iter().map(|&pt| Circle::new(pt, 6, colour.filled())))?;
    }
    Ok(())
}

/// The range of one x's runs as a bar with end caps, `shift` pixels aside (the
/// policy's place), drawn when the runs differ.
fn range_bar<DB: Canvas>(
    root: &Area<DB>,
    chart: &ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    (x, values): (f64, &[f64]),
    shift: i32,
    colour: RGBColor,
) -> Result<()> {
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return Ok(());
    }
    let ((cx, y_lo), (_, y_hi)) = (chart.backend_coord(&(x, lo)), chart.backend_coord(&(x, hi)));
    let cx = cx + shift;
    let style = colour.mix(0.8).stroke_width(2);
    root.draw(&PathElement::new(vec![(cx, y_lo), (cx, y_hi)], style))?;
    for y in [y_lo, y_hi] {
        root.draw(&PathElement::new(vec![(cx - 5, y), (cx + 5, y)], style))?;
    }
    Ok(())
}
