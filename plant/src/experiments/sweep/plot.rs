//! Plots of a parameter sweep (`plant sweep`): four metrics of every run (collisions,
//! the smallest gap, fuel energy per car, cars through the first green) against the
//! varied fault-plan settings.
//!
//! One varied key gives line plots: the mean over seeds as a line with markers, every
//! seed's value as a small dot, one line per policy. Two or more give heat maps over
//! the first two keys, the cells the mean over seeds and over any further keys (the
//! smallest, for the gap), one figure per policy. d_safe = 2 m is drawn on the min-gap panels.
//!
//! Text uses DejaVu Sans embedded in the binary, registered with plotters the same
//! way as in [`crate::figures::style`].

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::FontTransform;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{Axis, Outcome};
use crate::figures::style::{FONT, SIZE, raster_shift, register_embedded_font};
use crate::inspect::metrics::Totals;
use shared::policy::Policy;

/// The minimum inter-vehicle gap the min-gap panels are compared with (Table I).
pub const D_SAFE_M: f64 = 2.0;

const TITLE_PX: u32 = 30;
const SUBTITLE_PX: u32 = 20;
const HEADER_PX: u32 = 92;
const CAPTION_PX: u32 = 25;
const AXIS_DESC_PX: u32 = 21;
const TICK_PX: u32 = 19;
const BAR_AREA_PX: u32 = 130;

/// One colour per policy, in the order the policies first appear.
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(44, 160, 44),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];
const D_SAFE_COLOUR: RGBColor = RGBColor(214, 39, 40);
const NO_DATA: RGBColor = RGBColor(225, 225, 225);
const ZERO_COLLISIONS: RGBColor = RGBColor(161, 217, 155);
const MARK_COLOUR: RGBColor = RGBColor(103, 0, 13);

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Write PNG plots of the sweep into `dir` and return their paths:
/// - with one varied key: one figure `sweep.png` with four panels (collisions, min
///   gap m, fuel energy kJ per car, cars through the first green) against the key's
///   values: the mean over seeds as a line with markers, and every seed's value as
///   small dots; one line per policy if several.
/// - with two or more varied keys: `sweep.png` as heat maps, one panel per metric,
///   x = first key, y = second key, cell = mean over seeds (and over any further
///   keys; for the min gap the smallest of them), value printed in the cell; 0 collisions green, > 0 red; if several
///   policies, one `sweep-<policy>.png` per policy (characters other than ASCII
///   letters, digits, `-` and `_` in the name become `_`).
///
/// d_safe = 2 m is a dashed reference line on the min-gap panel (line plots), and
/// cells whose smallest gap is below it are red with a dark frame (heat maps). Runs that
/// never had a car ahead (no min gap) are left out of the gap means.
///
/// `dir` is created if missing. An outcome is matched to the axes by its
/// `job.settings` keys; outcomes lacking a key or with a value not on its axis are
/// skipped. Errors if `axes` is empty or no outcome matches.
pub fn plot_sweep(axes: &[Axis], outcomes: &[Outcome], dir: &Path) -> Result<Vec<PathBuf>> {
    register_embedded_font()?;
    let table = Table::new(axes, outcomes)?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut written = Vec::new();
    if axes.len() == 1 {
        let path = dir.join("sweep.png");
        draw_png(&path, |root| line_figure(root, &table))?;
        written.push(path);
    } else {
        let scales = METRICS.map(|m| Scale::new(m, table.heat_cells(m)));
        for policy in 0..table.policies.len() {
            let path = if table.policies.len() == 1 {
                dir.join("sweep.png")
            } else {
                dir.join(format!(
                    "sweep-{}.png",
                    file_safe(table.policies[policy].name())
                ))
            };
            draw_png(&path, |root| heat_figure(root, &table, policy, &scales))?;
            written.push(path);
        }
    }
    Ok(written)
}

fn draw_png(path: &Path, draw: impl FnOnce(&Area) -> Result<()>) -> Result<()> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    draw(&root).with_context(|| format!("drawing {}", path.display()))?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn file_safe(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Metric {
    Collisions,
    MinGap,
    Energy,
    Crossed,
}

const METRICS: [Metric; 4] = [
    Metric::Collisions,
    Metric::MinGap,
    Metric::Energy,
    Metric::Crossed,
];

impl Metric {
    fn index(self) -> usize {
        self as usize
    }

    fn value(self, t: &Totals) -> Option<f64> {
        match self {
            Metric::Collisions => Some(f64::from(t.collisions)),
            Metric::MinGap => t.min_gap_m,
            Metric::Energy => Some(t.energy_kj),
            Metric::Crossed => Some(f64::from(t.crossed_first_green)),
        }
        .filter(|v| v.is_finite())
    }

    fn caption(self) -> &'static str {
        match self {
            Metric::Collisions => "Collisions (count per run)",
            Metric::MinGap => "Smallest gap to the car ahead (m)",
            Metric::Energy => "Fuel energy (kJ per car)",
            Metric::Crossed => "Cars through the first green (count per run)",
        }
    }

    fn y_desc(self) -> &'static str {
        match self {
            Metric::Collisions => "collisions",
            Metric::MinGap => "min gap (m)",
            Metric::Energy => "fuel energy (kJ per car)",
            Metric::Crossed => "cars",
        }
    }

    /// A cell's or tick's value as text.
    fn format(self, v: f64) -> String {
        match self {
            Metric::Collisions | Metric::Crossed => {
                if (v - v.round()).abs() < 1e-9 {
                    format!("{:.0}", v.round() + 0.0)
                } else if v.abs() < 1.0 {
                    let s = format!("{v:.2}");
                    s.trim_end_matches('0').to_string()
                } else {
                    format!("{v:.1}")
                }
            }
            Metric::MinGap => format!("{v:.2}"),
            Metric::Energy => {
                if v.abs() >= 100.0 {
                    format!("{v:.0}")
                } else {
                    format!("{v:.1}")
                }
            }
        }
    }
}

/// A key with its unit, from its last part: `loss.p (probability)`, `latency.fixed_ms (ms)`.
fn key_label(key: &str) -> String {
    let last = key.rsplit('.').next().unwrap_or(key);
    let unit = match last {
        "p" | "r" | "bad_loss" | "good_loss" => "probability",
        "nakagami_m" => "Nakagami shape",
        "path_loss_exponent" => "exponent",
        l if l.ends_with("_ms") => "ms",
        l if l.ends_with("_m") => "m",
        l if l.ends_with("_s") => "s",
        _ => "",
    };
    if unit.is_empty() {
        key.to_string()
    } else {
        format!("{key} ({unit})")
    }
}

/// A number as short text: integers without decimals, others with up to three.
fn tick(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 * v.abs().max(1.0) {
        return format!("{:.0}", v.round() + 0.0);
    }
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

fn mean(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (sum, n) = values
        .into_iter()
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// One run, placed on the axes.
#[derive(Debug, Clone)]
struct Row {
    policy: usize,
    /// Index into `Table::values[axis]`, per axis.
    at: Vec<usize>,
    seed: u64,
    values: [Option<f64>; 4],
}

/// The outcomes placed on the axes.
#[derive(Debug, Clone)]
struct Table {
    keys: Vec<String>,
    /// Per axis, its distinct values ascending.
    values: Vec<Vec<f64>>,
    /// In order of first appearance.
    policies: Vec<Policy>,
    seeds: usize,
    rows: Vec<Row>,
}

impl Table {
    fn new(axes: &[Axis], outcomes: &[Outcome]) -> Result<Self> {
        if axes.is_empty() {
            bail!("a sweep plot needs at least one varied key");
        }
        let values: Vec<Vec<f64>> = axes
            .iter()
            .map(|a| {
                let mut v: Vec<f64> = a.values.iter().copied().filter(|v| v.is_finite()).collect();
                v.sort_by(f64::total_cmp);
                v.dedup_by(|a, b| close(*a, *b));
                v
            })
            .collect();
        let mut policies: Vec<Policy> = Vec::new();
        let mut seeds: Vec<u64> = Vec::new();
        let mut rows = Vec::new();
        'outcomes: for o in outcomes {
            let mut at = Vec::with_capacity(axes.len());
            for (i, axis) in axes.iter().enumerate() {
                let setting = o
                    .job
                    .settings
                    .get(i)
                    .filter(|(k, _)| *k == axis.key)
                    .or_else(|| o.job.settings.iter().find(|(k, _)| *k == axis.key));
                let Some(j) =
                    setting.and_then(|(_, v)| values[i].iter().position(|x| close(*x, *v)))
                else {
                    continue 'outcomes;
                };
                at.push(j);
            }
            let policy = match policies.iter().position(|p| *p == o.job.policy) {
                Some(p) => p,
                None => {
                    policies.push(o.job.policy);
                    policies.len() - 1
                }
            };
            if !seeds.contains(&o.job.seed) {
                seeds.push(o.job.seed);
            }
            rows.push(Row {
                policy,
                at,
                seed: o.job.seed,
                values: METRICS.map(|m| m.value(&o.metrics.totals)),
            });
        }
        if rows.is_empty() {
            bail!(
                "none of the {} outcome(s) has a setting on every axis ({})",
                outcomes.len(),
                axes.iter()
                    .map(|a| a.key.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        Ok(Self {
            keys: axes.iter().map(|a| a.key.clone()).collect(),
            values,
            policies,
            seeds: seeds.len(),
            rows,
        })
    }

    fn seeds_text(&self) -> String {
        match self.seeds {
            1 => "1 seed".to_string(),
            n => format!("{n} seeds"),
        }
    }

    /// For the first axis's value `j` and `policy`: every run's value of `m` (seed order).
    fn line_values(&self, policy: usize, j: usize, m: Metric) -> Vec<f64> {
        let mut runs: Vec<(u64, f64)> = self
            .rows
            .iter()
            .filter(|r| r.policy == policy && r.at[0] == j)
            .filter_map(|r| r.values[m.index()].map(|v| (r.seed, v)))
            .collect();
        runs.sort_by_key(|r| r.0);
        runs.into_iter().map(|r| r.1).collect()
    }

    /// The heat map of `m` for `policy`: `[ix][iy]` over the cell's runs, the mean,
    /// or for the gap the smallest (a safety margin is its worst case: a mean of
    /// five seeds would hide the one that came close).
    fn heat(&self, policy: usize, m: Metric) -> Vec<Vec<Option<f64>>> {
        let (nx, ny) = (self.values[0].len(), self.values[1].len());
        (0..nx)
            .map(|ix| {
                (0..ny)
                    .map(|iy| {
                        let values = self
                            .rows
                            .iter()
                            .filter(|r| r.policy == policy && r.at[0] == ix && r.at[1] == iy)
                            .filter_map(|r| r.values[m.index()]);
                        match m {
                            Metric::MinGap => values.reduce(f64::min),
                            _ => mean(values),
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// Every policy's heat-map cells of `m`, for a colour scale shared by the figures.
    fn heat_cells(&self, m: Metric) -> Vec<f64> {
        (0..self.policies.len())
            .flat_map(|p| self.heat(p, m).into_iter().flatten().flatten())
            .collect()
    }
}

fn text_style(px: u32, colour: RGBColor, h: HPos) -> TextStyle<'static> {
    TextStyle {
        font: (FONT, px).into(),
        color: colour.to_backend_color(),
        pos: Pos::new(h, VPos::Center),
    }
}

/// `text` vertically centred on `y` (pixels of `area`), anchored at `x` by `h`.
fn label(
    area: &Area,
    text: &str,
    px: u32,
    colour: RGBColor,
    h: HPos,
    at: (i32, i32),
) -> Result<()> {
    text_line(area, text, px, colour, h, at, false)
}

/// How far left of the pen a `J` is drawn, in em: DejaVu Sans's J reaches left of
/// its origin, other glyphs start right of it.
const J_SHIFT_EM: f64 = 0.18;

/// A line of text, read left to right or, with `up`, bottom to top, centred across
/// its line on `at` (pixels of `area`) and anchored there by `h` along it.
///
/// Works around plotters' ab_glyph rasteriser, which draws a centred line about
/// 0.27 em before its anchor (see [`crate::figures::diagram`]) and puts each glyph's ink at the
/// pen, ignoring its left side bearing: that leaves a gap before a `J` ("k J"), so a
/// J is drawn on its own, moved back.
fn text_line(
    area: &Area,
    text: &str,
    px: u32,
    colour: RGBColor,
    h: HPos,
    (x, y): (i32, i32),
    up: bool,
) -> Result<()> {
    let mut style = text_style(px, colour, HPos::Left);
    if up {
        style = style.transform(FontTransform::Rotate270);
    }
    let total = text_width(area, text, px)?;
    let start = match h {
        HPos::Left => 0,
        HPos::Center => -total / 2,
        HPos::Right => -total,
    };
    let mut pieces: Vec<(usize, &str)> = Vec::new();
    let mut from = 0;
    for (i, c) in text.char_indices() {
        if c == 'J' {
            if i > from {
                pieces.push((from, &text[from..i]));
            }
            pieces.push((i, "J"));
            from = i + 1;
        }
    }
    if from < text.len() {
        pieces.push((from, &text[from..]));
    }
    let across = raster_shift(px);
    for (i, piece) in pieces {
        let mut along = start + text_width(area, &text[..i], px)?;
        if piece == "J" {
            along -= (J_SHIFT_EM * f64::from(px)).round() as i32;
        }
        // Rotate270 maps the line's (along, across) to (across, -along) on screen.
        let at = if up {
            (x + across, y - along)
        } else {
            (x + along, y + across)
        };
        area.draw_text(piece, &style, at)?;
    }
    Ok(())
}

fn text_width(area: &Area, text: &str, px: u32) -> Result<i32> {
    if text.is_empty() {
        return Ok(0);
    }
    let (w, _) = area.estimate_text_size(text, &text_style(px, BLACK, HPos::Left))?;
    Ok(w as i32)
}

/// Title and subtitle, centred in the header strip.
fn header(area: &Area, title: &str, subtitle: &str) -> Result<()> {
    let (w, _) = area.dim_in_pixel();
    let cx = (w / 2) as i32;
    label(area, title, TITLE_PX, BLACK, HPos::Center, (cx, 28))?;
    if !subtitle.is_empty() {
        label(
            area,
            subtitle,
            SUBTITLE_PX,
            RGBColor(60, 60, 60),
            HPos::Center,
            (cx, 66),
        )?;
    }
    Ok(())
}

// ---------------------------------------------------------------- line plots

#[derive(Clone)]
enum Swatch {
    Line(RGBColor),
    Dots(Vec<RGBColor>),
    Dashed(RGBColor),
}

/// A legend row centred in `area` at height `y`.
fn legend(area: &Area, y: i32, entries: &[(Swatch, String)]) -> Result<()> {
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

fn line_figure(root: &Area, table: &Table) -> Result<()> {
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
        &format!("Sweep over {key}: {policies}, {}", table.seeds_text()),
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
        entries.push((Swatch::Dots(colours), "one run (seed)".to_string()));
    }
    entries.push((
        Swatch::Dashed(D_SAFE_COLOUR),
        format!("d_safe = {} m", tick(D_SAFE_M)),
    ));
    legend(&top, 68, &entries)?;

    let panels = body.split_evenly((2, 2));
    for (panel, metric) in panels.iter().zip(METRICS) {
        line_panel(root, panel, table, metric, &key)?;
    }
    Ok(())
}

fn padded(lo: f64, hi: f64, frac: f64, min_span: f64) -> (f64, f64) {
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
fn line_panel(root: &Area, panel: &Area, table: &Table, metric: Metric, key: &str) -> Result<()> {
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
        Metric::Collisions | Metric::Crossed | Metric::MinGap => {
            let floor = if metric == Metric::MinGap {
                D_SAFE_M
            } else {
                1.0
            };
            let top = if hi.is_finite() { hi.max(floor) } else { floor } * 1.12;
            (-0.04 * top, top)
        }
        Metric::Energy if lo.is_finite() => padded(lo, hi, 0.12, 2.0),
        Metric::Energy => (0.0, 1.0),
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
        .y_label_offset(raster_shift(TICK_PX))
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

// ---------------------------------------------------------------- heat maps

fn lerp(a: RGBColor, b: RGBColor, t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.5
    };
    let c = |x: u8, y: u8| (f64::from(x) + (f64::from(y) - f64::from(x)) * t).round() as u8;
    RGBColor(c(a.0, b.0), c(a.1, b.1), c(a.2, b.2))
}

fn ink_on(bg: RGBColor) -> RGBColor {
    let lum = 0.299 * f64::from(bg.0) + 0.587 * f64::from(bg.1) + 0.114 * f64::from(bg.2);
    if lum < 140.0 { WHITE } else { BLACK }
}

/// The colour scale of a metric's heat maps, shared by all policies' figures.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Scale {
    metric: Metric,
    lo: f64,
    hi: f64,
}

impl Scale {
    fn new(metric: Metric, cells: Vec<f64>) -> Self {
        let (lo, hi) = cells
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
        let (lo, hi) = match metric {
            Metric::Collisions => (0.0, hi.max(1.0)),
            Metric::MinGap => {
                let (lo, hi) = (lo.min(D_SAFE_M), hi.max(D_SAFE_M));
                if hi - lo < 1e-9 {
                    (lo - 0.5, hi + 0.5)
                } else {
                    (lo, hi)
                }
            }
            Metric::Energy | Metric::Crossed => padded(lo, hi, 0.0, 1.0),
        };
        Self { metric, lo, hi }
    }

    fn colour(&self, v: f64) -> RGBColor {
        let t = (v - self.lo) / (self.hi - self.lo);
        match self.metric {
            Metric::Collisions if v <= 1e-9 => ZERO_COLLISIONS,
            Metric::Collisions => lerp(RGBColor(251, 140, 110), RGBColor(153, 0, 13), v / self.hi),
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
            Metric::Crossed => lerp(RGBColor(242, 240, 247), RGBColor(84, 39, 143), t),
        }
    }
}

fn heat_figure(root: &Area, table: &Table, policy: usize, scales: &[Scale; 4]) -> Result<()> {
    let (kx, ky) = (key_label(&table.keys[0]), key_label(&table.keys[1]));
    let (top, body) = root.split_vertically(HEADER_PX);
    let mut over = table.seeds_text();
    if table.keys.len() > 2 {
        over = format!("{over} and over {}", table.keys[2..].join(", "));
    }
    header(
        &top,
        &format!(
            "Sweep over {kx} \u{d7} {ky}: policy {}",
            table.policies[policy]
        ),
        &format!(
            "cell = mean over {over} (min gap: the smallest); green: no collision; \
             dark red frame: a gap below d_safe = {} m",
            tick(D_SAFE_M)
        ),
    )?;
    let panels = body.split_evenly((2, 2));
    for (panel, metric) in panels.iter().zip(METRICS) {
        heat_panel(
            root,
            panel,
            &table.heat(policy, metric),
            table,
            (&kx, &ky),
            &scales[metric.index()],
        )?;
    }
    Ok(())
}

/// One heat map and its colour bar; `root` is the whole image, for text drawn at
/// absolute pixels outside the plotting area.
// One plotters chart drawn in one pass, as `line_panel` (same reason).
#[allow(clippy::too_many_lines)]
fn heat_panel(
    root: &Area,
    panel: &Area,
    cells: &[Vec<Option<f64>>],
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
            let note = unsafe_gap && cell_h > 1.25 * px + 1.25 * small + 8.0;
            let ink = ink_on(fill);
            let (cx, cy) = chart.backend_coord(&(x + 0.5, y + 0.5));
            let lift = if note {
                (0.6 * small).round() as i32
            } else {
                0
            };
            label(root, &text, px as u32, ink, HPos::Center, (cx, cy - lift))?;
            if note {
                let below = (0.65 * px + 0.15 * small).round() as i32;
                label(
                    root,
                    "< d_safe",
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
fn colour_bar(root: &Area, scale: &Scale, (x, top, bottom): (i32, i32, i32)) -> Result<()> {
    const W: i32 = 24;
    let (lo, hi) = (scale.lo, scale.hi);
    // Collisions: a block for 0 at the bottom, the red ramp of (0, hi] above it.
    let (ramp_bottom, ramp_lo) = if scale.metric == Metric::Collisions {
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
        Metric::Collisions => marks.push((hi, scale.metric.format(hi))),
        Metric::MinGap => {
            marks.push((D_SAFE_M, format!("{} d_safe", tick(D_SAFE_M))));
            marks.push((lo, scale.metric.format(lo)));
            marks.push((hi, scale.metric.format(hi)));
        }
        Metric::Energy | Metric::Crossed => {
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

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::experiments::sweep::{Job, grid};
    use crate::inspect::metrics::{ChannelMetrics, Latency, Metrics};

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
            min_gap_m,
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
            recording_warning: None,
        };
        let recording = PathBuf::from(format!("run-{}.mcap", job.index));
        Outcome {
            job,
            recording,
            metrics,
        }
    }

    fn axis(key: &str, values: &[f64]) -> Axis {
        Axis {
            key: key.into(),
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

    #[test]
    fn one_axis_line_plots() {
        let dir = TempDir::new("one");
        let axes = [axis("loss.p", &[0.0, 0.05, 0.1, 0.2, 0.3, 0.5])];
        let outcomes = outcomes(&axes, 8, &["ego", "coop"]);
        let written = plot_sweep(&axes, &outcomes, &dir.0).unwrap();
        assert_eq!(written, vec![dir.0.join("sweep.png")]);
        check_png(&written[0]);
    }

    #[test]
    fn one_axis_one_policy_one_seed() {
        let dir = TempDir::new("one-single");
        let axes = [axis("latency.fixed_ms", &[0.0, 50.0, 100.0, 300.0])];
        let outcomes = outcomes(&axes, 1, &["coop"]);
        let written = plot_sweep(&axes, &outcomes, &dir.0).unwrap();
        assert_eq!(written, vec![dir.0.join("sweep.png")]);
        check_png(&written[0]);
    }

    #[test]
    fn two_axes_heat_maps() {
        let dir = TempDir::new("two");
        let axes = [
            axis("loss.p", &[0.0, 0.1, 0.2, 0.3, 0.5]),
            axis("latency.fixed_ms", &[0.0, 20.0, 100.0, 300.0]),
        ];
        let outcomes = outcomes(&axes, 4, &["coop"]);
        let written = plot_sweep(&axes, &outcomes, &dir.0).unwrap();
        assert_eq!(written, vec![dir.0.join("sweep.png")]);
        check_png(&written[0]);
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
        let written = plot_sweep(&axes, &outcomes, &dir.0).unwrap();
        check_png(&written[0]);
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
        let written = plot_sweep(&axes, &outcomes, &dir.0.join("sub")).unwrap();
        assert_eq!(
            written,
            vec![
                dir.0.join("sub/sweep-ego.png"),
                dir.0.join("sub/sweep-coop.png")
            ]
        );
        for p in &written {
            check_png(p);
        }
    }

    #[test]
    fn rejects_no_axes_and_unmatched_outcomes() {
        let dir = TempDir::new("bad");
        let axes = [axis("loss.p", &[0.0, 0.1])];
        let runs = outcomes(&axes, 1, &["coop"]);
        assert!(plot_sweep(&[], &runs, &dir.0).is_err());
        assert!(plot_sweep(&axes, &[], &dir.0).is_err());
        let other = [axis("burst.p", &[0.0])];
        assert!(plot_sweep(&other, &runs, &dir.0).is_err());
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
        assert_eq!(Metric::Collisions.format(0.25), "0.25");
        assert_eq!(file_safe("a b/c"), "a_b_c");
        let s = Scale::new(Metric::Collisions, vec![0.0, 0.1, 3.0]);
        assert_eq!(s.colour(0.0), ZERO_COLLISIONS);
        let red = s.colour(0.1);
        assert!(red.0 > 200 && red.1 < 160, "{red:?}");
        let g = Scale::new(Metric::MinGap, vec![3.0, 6.0]);
        assert_eq!((g.lo, g.hi), (D_SAFE_M, 6.0));
        assert!(g.colour(1.5).0 > g.colour(1.5).2, "below d_safe is red");
    }
}
