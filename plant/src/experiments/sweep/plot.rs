//! Plots of a parameter sweep (`plant sweep`): four metrics of every run (safety
//! violations: collisions, red-light runs and unfinished trips; the smallest gap, fuel energy per car, cars through the first green) against the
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
use plotters::prelude::*;
use plotters::style::FontTransform;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{Axis, Outcome};
use crate::figures::style::{FONT, SIZE, raster_shift, register_embedded_font};
use crate::inspect::metrics::Metrics;
use shared::policy::Policy;

/// The minimum inter-vehicle gap the min-gap panels are compared with (Table I).
pub const D_SAFE_M: f64 = 2.0;

pub(super) const TITLE_PX: u32 = 30;
pub(super) const SUBTITLE_PX: u32 = 20;
pub(super) const HEADER_PX: u32 = 92;
pub(super) const CAPTION_PX: u32 = 25;
pub(super) const AXIS_DESC_PX: u32 = 21;
pub(super) const TICK_PX: u32 = 19;
pub(super) const BAR_AREA_PX: u32 = 130;

/// One colour per policy, in the order the policies first appear.
pub(super) const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(44, 160, 44),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];
pub(super) const D_SAFE_COLOUR: RGBColor = RGBColor(214, 39, 40);
pub(super) const NO_DATA: RGBColor = RGBColor(225, 225, 225);
pub(super) const ZERO_COLLISIONS: RGBColor = RGBColor(161, 217, 155);
pub(super) const MARK_COLOUR: RGBColor = RGBColor(103, 0, 13);

pub(super) type Area<DB> = DrawingArea<DB, Shift>;

/// A backend a sweep figure is drawn on: PNG (rasterised here) or SVG (text laid out
/// by the viewer), the same drawing code for both.
pub(super) trait Canvas: DrawingBackend<ErrorType: 'static> {
    /// Whether plotters' own rasteriser draws the text (and its offsets need mending,
    /// [`text_line`]).
    const RASTER: bool;
}

impl Canvas for BitMapBackend<'_> {
    const RASTER: bool = true;
}

impl Canvas for SVGBackend<'_> {
    const RASTER: bool = false;
}

/// Write PNG plots of the sweep into `dir` and return their paths:
/// - with one varied key: one figure `sweep.png` with four panels (safety
///   violations: collisions, red-light runs, unfinished trips; min gap m, fuel energy kJ per car, cars through the first green) against the key's
///   values: the mean over seeds as a line with markers, and every seed's value as
///   small dots; one line per policy if several.
/// - with two or more varied keys: `sweep.png` as heat maps, one panel per metric,
///   x = first key, y = second key, cell = mean over seeds (and over any further
///   keys; for the min gap the smallest of them), value printed in the cell; 0 violations green, > 0 red; if several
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
pub fn plot_sweep(
    axes: &[Axis],
    outcomes: &[Outcome],
    dir: &Path,
    corridor: bool,
) -> Result<Vec<PathBuf>> {
    register_embedded_font()?;
    let table = Table::new(axes, outcomes)?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut written = figures(&table, dir, Figure::Sweep)?;
    if corridor {
        written.extend(figures(&table, dir, Figure::Corridor)?);
    }
    Ok(written)
}

/// Which figure of a sweep: its panels and its file name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Figure {
    /// `sweep.png`: safety and the paper's figures.
    Sweep,
    /// `corridor.png`: fuel per km, travel time, stops and throughput.
    Corridor,
}

impl Figure {
    pub(super) fn metrics(self) -> [Metric; 4] {
        match self {
            Figure::Sweep => METRICS,
            Figure::Corridor => CORRIDOR_METRICS,
        }
    }

    fn stem(self) -> &'static str {
        match self {
            Figure::Sweep => "sweep",
            Figure::Corridor => "corridor",
        }
    }

    /// What the title says the figure is of.
    pub(super) fn title(self) -> &'static str {
        match self {
            Figure::Sweep => "Sweep",
            Figure::Corridor => "Corridor",
        }
    }
}

/// One figure's files: a line figure for one key, else a heat map per policy.
fn figures(table: &Table, dir: &Path, figure: Figure) -> Result<Vec<PathBuf>> {
    let stem = figure.stem();
    let mut written = Vec::new();
    if table.keys.len() == 1 {
        let path = dir.join(format!("{stem}.png"));
        written.extend(draw_png_and_svg(
            &path,
            |root| line_figure(root, table, figure),
            |root| line_figure(root, table, figure),
        )?);
        return Ok(written);
    }
    let scales = figure.metrics().map(|m| Scale::new(m, table.heat_cells(m)));
    for policy in 0..table.policies.len() {
        let path = if table.policies.len() == 1 {
            dir.join(format!("{stem}.png"))
        } else {
            dir.join(format!(
                "{stem}-{}.png",
                file_safe(table.policies[policy].name())
            ))
        };
        written.extend(draw_png_and_svg(
            &path,
            |root| heat_figure(root, table, policy, &scales, figure),
            |root| heat_figure(root, table, policy, &scales, figure),
        )?);
    }
    Ok(written)
}

/// The figure as `png` and beside it as SVG (same stem): the two closures are the
/// same drawing, once per backend (a closure cannot be generic).
pub(super) fn draw_png_and_svg(
    png: &Path,
    raster: impl FnOnce(&Area<BitMapBackend>) -> Result<()>,
    vector: impl FnOnce(&Area<SVGBackend>) -> Result<()>,
) -> Result<[PathBuf; 2]> {
    let svg = png.with_extension("svg");
    {
        let root = BitMapBackend::new(png, SIZE).into_drawing_area();
        root.fill(&WHITE)?;
        raster(&root).with_context(|| format!("drawing {}", png.display()))?;
        root.present()
            .with_context(|| format!("writing {}", png.display()))?;
    }
    {
        let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
        root.fill(&WHITE)?;
        vector(&root).with_context(|| format!("drawing {}", svg.display()))?;
        root.present()
            .with_context(|| format!("writing {}", svg.display()))?;
    }
    Ok([png.to_path_buf(), svg])
}

pub(super) fn file_safe(name: &str) -> String {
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
pub(super) enum Metric {
    /// Collisions, red-light violations and unfinished trips of a run.
    Violations,
    MinGap,
    Energy,
    Crossed,
    /// The corridor's (`crate::inspect::corridor::CorridorTotals`).
    FuelPerKm,
    TravelTime,
    Stops,
    Throughput,
}

/// The panels of `sweep.png`: safety, and the paper's efficiency figures.
pub(super) const METRICS: [Metric; 4] = [
    Metric::Violations,
    Metric::MinGap,
    Metric::Energy,
    Metric::Crossed,
];

/// The panels of `corridor.png`, for a scenario with several signals or demand.
pub(super) const CORRIDOR_METRICS: [Metric; 4] = [
    Metric::FuelPerKm,
    Metric::TravelTime,
    Metric::Stops,
    Metric::Throughput,
];

/// How many metrics a row holds (every variant).
const METRIC_COUNT: usize = 8;
const ALL_METRICS: [Metric; METRIC_COUNT] = [
    Metric::Violations,
    Metric::MinGap,
    Metric::Energy,
    Metric::Crossed,
    Metric::FuelPerKm,
    Metric::TravelTime,
    Metric::Stops,
    Metric::Throughput,
];

impl Metric {
    fn index(self) -> usize {
        self as usize
    }

    fn value(self, m: &Metrics) -> Option<f64> {
        let (t, c) = (&m.totals, &m.corridor.totals);
        match self {
            Metric::Violations => Some(f64::from(t.safety_violations())),
            Metric::MinGap => t.min_gap_m,
            Metric::Energy => Some(t.energy_kj),
            Metric::Crossed => Some(f64::from(t.crossed_first_green)),
            Metric::FuelPerKm => (c.finished > 0).then_some(c.fuel_g_per_km),
            Metric::TravelTime => (c.finished > 0).then_some(c.travel_time_s),
            Metric::Stops => (c.finished > 0).then_some(c.stops_per_car),
            Metric::Throughput => (c.finished > 0).then_some(c.throughput_veh_per_h),
        }
        .filter(|v| v.is_finite())
    }

    /// Whether the metric counts events (its axis starts at 0).
    fn is_count(self) -> bool {
        matches!(self, Metric::Violations | Metric::Crossed | Metric::MinGap)
    }

    fn caption(self) -> &'static str {
        match self {
            Metric::Violations => "Collisions, red-light runs, unfinished trips (per run)",
            Metric::MinGap => "Smallest gap to the car ahead (m)",
            Metric::Energy => "Fuel energy (kJ per car)",
            Metric::Crossed => "Cars through the first green (count per run)",
            Metric::FuelPerKm => "Fuel per km (g/km, finished trips)",
            Metric::TravelTime => "Travel time (s per finished trip)",
            Metric::Stops => "Stops per car (finished trips)",
            Metric::Throughput => "Throughput (finished trips per hour)",
        }
    }

    fn y_desc(self) -> &'static str {
        match self {
            Metric::Violations => "violations",
            Metric::MinGap => "min gap (m)",
            Metric::Energy => "fuel energy (kJ per car)",
            Metric::Crossed => "cars",
            Metric::FuelPerKm => "fuel (g/km)",
            Metric::TravelTime => "travel time (s)",
            Metric::Stops => "stops per car",
            Metric::Throughput => "veh/h",
        }
    }

    /// A cell's or tick's value as text.
    fn format(self, v: f64) -> String {
        match self {
            Metric::Violations | Metric::Crossed => {
                if (v - v.round()).abs() < 1e-9 {
                    format!("{:.0}", v.round() + 0.0)
                } else if v.abs() < 1.0 {
                    let s = format!("{v:.2}");
                    s.trim_end_matches('0').to_string()
                } else {
                    format!("{v:.1}")
                }
            }
            Metric::MinGap | Metric::Stops => format!("{v:.2}"),
            Metric::Energy | Metric::FuelPerKm | Metric::TravelTime | Metric::Throughput => {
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
pub(super) fn key_label(key: &str) -> String {
    let last = key.rsplit('.').next().unwrap_or(key);
    let unit = match last {
        "p" | "r" | "bad_loss" | "good_loss" => "probability",
        "nakagami_m" => "Nakagami shape",
        "cav_share" => "share of automated cars",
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
pub(super) fn tick(v: f64) -> String {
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

pub(super) fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

pub(super) fn mean(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (sum, n) = values
        .into_iter()
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// One run, placed on the axes.
#[derive(Debug, Clone)]
pub(super) struct Row {
    policy: usize,
    /// Index into `Table::values[axis]`, per axis.
    at: Vec<usize>,
    seed: u64,
    /// Every metric's value, by [`Metric::index`].
    values: [Option<f64>; METRIC_COUNT],
}

/// The outcomes placed on the axes.
#[derive(Debug, Clone)]
pub(super) struct Table {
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
                values: ALL_METRICS.map(|m| m.value(&o.metrics)),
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
    /// The range (smallest, largest) of the runs' values of `m` in each cell of
    /// [`Table::heat`]; `None` for a cell of fewer than two runs.
    fn heat_range(&self, policy: usize, m: Metric) -> Vec<Vec<Option<(f64, f64)>>> {
        let (nx, ny) = (self.values[0].len(), self.values[1].len());
        (0..nx)
            .map(|ix| {
                (0..ny)
                    .map(|iy| {
                        let values: Vec<f64> = self
                            .rows
                            .iter()
                            .filter(|r| r.policy == policy && r.at[0] == ix && r.at[1] == iy)
                            .filter_map(|r| r.values[m.index()])
                            .collect();
                        let lo = values.iter().copied().reduce(f64::min)?;
                        let hi = values.iter().copied().reduce(f64::max)?;
                        (values.len() > 1).then_some((lo, hi))
                    })
                    .collect()
            })
            .collect()
    }

    fn heat_cells(&self, m: Metric) -> Vec<f64> {
        (0..self.policies.len())
            .flat_map(|p| self.heat(p, m).into_iter().flatten().flatten())
            .collect()
    }
}

pub(super) fn text_style(px: u32, colour: RGBColor, h: HPos) -> TextStyle<'static> {
    TextStyle {
        font: (FONT, px).into(),
        color: colour.to_backend_color(),
        pos: Pos::new(h, VPos::Center),
    }
}

/// `text` vertically centred on `y` (pixels of `area`), anchored at `x` by `h`.
pub(super) fn label<DB: Canvas>(
    area: &Area<DB>,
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
pub(super) const J_SHIFT_EM: f64 = 0.18;

/// A line of text, read left to right or, with `up`, bottom to top, centred across
/// its line on `at` (pixels of `area`) and anchored there by `h` along it.
///
/// Works around plotters' ab_glyph rasteriser, which draws a centred line about
/// 0.27 em before its anchor (see [`crate::figures::diagram`]) and puts each glyph's ink at the
/// pen, ignoring its left side bearing: that leaves a gap before a `J` ("k J"), so a
/// J is drawn on its own, moved back.
pub(super) fn text_line<DB: Canvas>(
    area: &Area<DB>,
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
        if c == 'J' && DB::RASTER {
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
    let across = if DB::RASTER { raster_shift(px) } else { 0 };
    for (i, piece) in pieces {
        let mut along = start + text_width(area, &text[..i], px)?;
        if piece == "J" && DB::RASTER {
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

pub(super) fn text_width<DB: Canvas>(area: &Area<DB>, text: &str, px: u32) -> Result<i32> {
    if text.is_empty() {
        return Ok(0);
    }
    let (w, _) = area.estimate_text_size(text, &text_style(px, BLACK, HPos::Left))?;
    Ok(w as i32)
}

/// Title and subtitle, centred in the header strip.
pub(super) fn header<DB: Canvas>(area: &Area<DB>, title: &str, subtitle: &str) -> Result<()> {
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

mod heat;
mod lines;

use heat::*;
use lines::*;

#[cfg(test)]
mod tests;
