//! Time-distance diagrams, the paper's Fig. 9 and 10: one panel per lane, time on
//! the x axis, distance on the y axis, one line per vehicle labelled with its id where
//! the line ends (moved clear of the other labels and lines, with a leader line back to
//! the end when it had to move: [`super::labels`]), and every signal drawn as a
//! red/green/yellow strip along its stop line. On a corridor, the time-space diagram
//! traffic engineers read: position along the arterial upwards, one strip per
//! intersection, and with many cars thin lines in one colour, the ids thinned to those
//! that fit.
//!
//! Neighbouring lines in a lane never share a style: eight colours by order of arrival,
//! then the same eight dashed, then dotted (24 styles before one repeats).
//!
//! Text is rendered with DejaVu Sans embedded in the binary (`assets/`, Bitstream
//! Vera licence) through plotters' `ab_glyph` feature, so no system font or
//! fontconfig is needed.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use shared::signal::PhaseState;

use super::labels;
use super::style::{FONT, SIZE, raster_shift, register_embedded_font};

/// One vehicle's path through one lane.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub id: u32,
    /// Index into [`Diagram::lanes`].
    pub lane: usize,
    /// (sim time s, distance m on the diagram's y axis: to the stop line, positive
    /// before it, or on a corridor along the arterial from the first stop line)
    pub points: Vec<(f64, f64)>,
}

/// The signal state over `[start_s, end_s)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalBand {
    pub start_s: f64,
    pub end_s: f64,
    pub state: PhaseState,
}

/// One signal's states, drawn as a strip at its stop line.
#[derive(Debug, Clone, PartialEq)]
pub struct SignalStrip {
    /// Where its stop line is on the y axis, m.
    pub at_m: f64,
    pub bands: Vec<SignalBand>,
}

/// How vehicle lines are drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lines {
    /// Each in a style of its own by order of arrival in its lane, 2 px, every id
    /// labelled.
    Labelled,
    /// All thin (1 px) in one colour, the ids thinned to those that fit: hundreds of
    /// cars stay legible.
    Dense(RGBColor),
}

/// What [`time_distance`] draws.
#[derive(Debug, Clone, Copy)]
pub struct Diagram<'a> {
    /// Figure title, drawn above all panels.
    pub title: &'a str,
    /// Lane names, one panel each, top to bottom; a name `a` is titled "lane a".
    pub lanes: &'a [String],
    pub trajectories: &'a [Trajectory],
    /// Every signal, each at its stop line.
    pub signals: &'a [SignalStrip],
    /// What the y axis measures ("distance to stop line (m)").
    pub y_desc: &'a str,
    pub lines: Lines,
    /// Draw the ids (false: lines only).
    pub labels: bool,
    /// The time axis, s: the data's extent where None.
    pub window: (Option<f64>, Option<f64>),
    /// Image size, px (None: [`default_size`] for the lanes).
    pub size: Option<(u32, u32)>,
}

/// The image size for `lanes` panels: [`SIZE`]'s width, a panel's height per lane.
pub fn default_size(lanes: usize) -> (u32, u32) {
    (SIZE.0, TITLE_AREA_PX + PANEL_PX * lanes.max(1) as u32)
}

/// Where a panel's plot sits in the image, and what it shows: data to pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PanelPx {
    /// Plot area in image pixels: (left, top, right, bottom).
    pub area: (i32, i32, i32, i32),
    pub x: (f64, f64),
    pub y: (f64, f64),
}

impl PanelPx {
    /// The pixel of data point `(t_s, d_m)`, as plotters maps it.
    pub fn px(&self, (t, d): (f64, f64)) -> (f64, f64) {
        let (l, top, r, b) = self.area;
        let w = f64::from(r - l - 1);
        let h = f64::from(b - top - 1);
        (
            f64::from(l) + (t - self.x.0) / (self.x.1 - self.x.0) * w,
            f64::from(top) + (self.y.1 - d) / (self.y.1 - self.y.0) * h,
        )
    }
}

/// One id as drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawnLabel {
    pub id: u32,
    pub lane: usize,
    /// The text's centre, image pixels (the SVG's `x`, `y`).
    pub center: (f64, f64),
    pub colour: RGBColor,
    /// From the line's end to the label, when it sits away from it.
    pub leader: Option<((f64, f64), (f64, f64))>,
}

/// What [`time_distance`] wrote and where it put things (the SVG's geometry).
#[derive(Debug, Clone, PartialEq)]
pub struct Drawn {
    pub png: PathBuf,
    pub svg: PathBuf,
    pub size: (u32, u32),
    pub panels: Vec<PanelPx>,
    pub labels: Vec<DrawnLabel>,
}

const TITLE_PX: u32 = 32;
const TITLE_AREA_PX: u32 = 52;
const CAPTION_PX: u32 = 26;
const AXIS_DESC_PX: u32 = 21;
const TICK_PX: u32 = 18;
const ID_PX: u32 = 16;
/// A dense diagram's ids.
const DENSE_ID_PX: u32 = 13;
/// One lane's panel height in the default size, px.
const PANEL_PX: u32 = 474;
/// Lines are simplified to within this many pixels before drawing (plotters
/// rasterises thick polylines with integer vertices, so dense samples wobble).
const SIMPLIFY_PX: f64 = 0.4;

/// Vehicle line colours, chosen to stay apart from the signal's red, green, yellow.
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(23, 150, 170),
    RGBColor(40, 40, 40),
    RGBColor(227, 119, 194),
    RGBColor(120, 120, 120),
    RGBColor(0, 0, 140),
];

/// Half a signal strip's height, as a share of the y axis.
const STRIP_HALF: f64 = 0.012;

/// Dash patterns (dash, gap in px; None: solid), taken in turn after each round of
/// the palette.
const DASHES: [Option<(u32, u32)>; 3] = [None, Some((9, 5)), Some((2, 4))];

/// The style of the `rank`-th line of a lane (by order of arrival): neighbours differ
/// in colour, lines of one colour in dashes, for 24 lines.
pub fn line_style(rank: usize) -> (RGBColor, Option<(u32, u32)>) {
    (
        PALETTE[rank % PALETTE.len()],
        DASHES[(rank / PALETTE.len()) % DASHES.len()],
    )
}

fn signal_colour(state: PhaseState) -> RGBColor {
    match state {
        PhaseState::Red => RGBColor(214, 39, 40),
        PhaseState::Green => RGBColor(44, 160, 44),
        PhaseState::Yellow => RGBColor(250, 190, 0),
    }
}

/// Writes `<stem>.png` and `<stem>.svg`; returns both paths and the SVG's geometry.
///
/// `stem` gets the extension appended (a stem `out/run.1` gives `out/run.1.png`);
/// its parent directory is created if missing. Every trajectory's `lane` must index
/// `diagram.lanes`, which must not be empty. Non-finite points are skipped.
pub fn time_distance(diagram: &Diagram, stem: &Path) -> Result<Drawn> {
    register_embedded_font()?;
    let frame = Frame::new(diagram)?;
    let size = diagram
        .size
        .unwrap_or_else(|| default_size(diagram.lanes.len()));
    let png = with_suffix(stem, ".png");
    let svg = with_suffix(stem, ".svg");
    if let Some(parent) = stem.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating directory {}", parent.display()))?;
    }

    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw(&root, diagram, &frame, true).with_context(|| format!("drawing {}", png.display()))?;
        root.present()
            .with_context(|| format!("writing {}", png.display()))?;
    }
    let (panels, labels) = {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        let drawn = draw(&root, diagram, &frame, false)
            .with_context(|| format!("drawing {}", svg.display()))?;
        root.present()
            .with_context(|| format!("writing {}", svg.display()))?;
        drawn
    };
    Ok(Drawn {
        png,
        svg,
        size,
        panels,
        labels,
    })
}

fn with_suffix(stem: &Path, suffix: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

fn lane_title(name: &str) -> String {
    if name.to_ascii_lowercase().starts_with("lane") {
        name.to_string()
    } else {
        format!("lane {name}")
    }
}

fn finite(p: &(f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

/// The axis ranges shared by all panels.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    x: (f64, f64),
    y: (f64, f64),
}

impl Frame {
    fn new(diagram: &Diagram) -> Result<Self> {
        if diagram.lanes.is_empty() {
            bail!("a time-distance diagram needs at least one lane");
        }
        for t in diagram.trajectories {
            if t.lane >= diagram.lanes.len() {
                bail!(
                    "vehicle {} is on lane index {} but the diagram has {} lane(s)",
                    t.id,
                    t.lane,
                    diagram.lanes.len()
                );
            }
        }

        let points = || {
            diagram
                .trajectories
                .iter()
                .flat_map(|t| t.points.iter())
                .filter(|p| finite(p))
        };
        let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
        // Every stop line in view (0 when there is none).
        let lines = diagram
            .signals
            .iter()
            .map(|s| s.at_m)
            .filter(|d| d.is_finite());
        let (mut d0, mut d1) = lines.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), d| {
            (lo.min(d), hi.max(d))
        });
        if d0 > d1 {
            (d0, d1) = (0.0, 0.0);
        }
        for &(t, d) in points() {
            t0 = t0.min(t);
            t1 = t1.max(t);
            d0 = d0.min(d);
            d1 = d1.max(d);
        }
        if t0 > t1 {
            // No vehicle: show the signal plan alone.
            for b in diagram
                .signals
                .iter()
                .flat_map(|s| &s.bands)
                .filter(|b| b.start_s.is_finite() && b.end_s.is_finite())
            {
                t0 = t0.min(b.start_s);
                t1 = t1.max(b.end_s);
            }
        }
        if t0 > t1 {
            (t0, t1) = (0.0, 1.0);
        }
        let windowed = diagram.window.0.is_some() || diagram.window.1.is_some();
        t0 = diagram.window.0.unwrap_or(t0);
        t1 = diagram.window.1.unwrap_or(t1);
        if t1 - t0 < 1e-9 {
            (t0, t1) = (t0 - 1.0, t1 + 1.0);
        }
        let span_t = t1 - t0;
        let span_d = if d1 - d0 < 1e-9 { 1.0 } else { d1 - d0 };
        let pad_t = if windowed { 0.0 } else { 0.01 * span_t };
        Ok(Self {
            x: (t0 - pad_t, t1 + pad_t),
            // Room above and below for the ids at the lines' ends.
            y: (d0 - 0.08 * span_d, d1 + 0.08 * span_d),
        })
    }
}

fn tick(v: &f64) -> String {
    let r = v.round();
    if (v - r).abs() < 1e-6 {
        // `+ 0.0` turns -0 into 0.
        format!("{:.0}", r + 0.0)
    } else {
        format!("{v:.1}")
    }
}

/// Ramer-Douglas-Peucker: the points of `pts` needed to stay within `tol` pixels
/// of it, distances measured after scaling x and y by `scale` (pixels per unit).
fn simplify(pts: &[(f64, f64)], scale: (f64, f64), tol: f64) -> Vec<(f64, f64)> {
    if pts.len() < 3 {
        return pts.to_vec();
    }
    let px = |p: (f64, f64)| (p.0 * scale.0, p.1 * scale.1);
    let mut keep = vec![false; pts.len()];
    keep[0] = true;
    keep[pts.len() - 1] = true;
    let mut stack = vec![(0, pts.len() - 1)];
    while let Some((a, b)) = stack.pop() {
        let (pa, pb) = (px(pts[a]), px(pts[b]));
        let (dx, dy) = (pb.0 - pa.0, pb.1 - pa.1);
        let len = dx.hypot(dy);
        let mut worst = (0.0, a);
        for (i, &p) in pts.iter().enumerate().take(b).skip(a + 1) {
            let q = px(p);
            let d = if len < 1e-12 {
                (q.0 - pa.0).hypot(q.1 - pa.1)
            } else {
                ((q.0 - pa.0) * dy - (q.1 - pa.1) * dx).abs() / len
            };
            if d > worst.0 {
                worst = (d, i);
            }
        }
        if worst.0 > tol {
            keep[worst.1] = true;
            stack.push((a, worst.1));
            stack.push((worst.1, b));
        }
    }
    pts.iter()
        .zip(keep)
        .filter_map(|(&p, k)| k.then_some(p))
        .collect()
}

/// Each stop line, then its signal's strip on it.
fn draw_signals<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    signals: &[SignalStrip],
    frame: &Frame,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let ((x0, x1), (y0, y1)) = (frame.x, frame.y);
    let strip_half = STRIP_HALF * (y1 - y0);
    for strip in signals {
        let at = strip.at_m;
        chart.draw_series(LineSeries::new(
            [(x0, at), (x1, at)],
            BLACK.mix(0.45).stroke_width(1),
        ))?;
        chart.draw_series(strip.bands.iter().filter_map(|b| {
            let (s, e) = (b.start_s.max(x0), b.end_s.min(x1));
            (e > s).then(|| {
                Rectangle::new(
                    [(s, at - strip_half), (e, at + strip_half)],
                    signal_colour(b.state).filled(),
                )
            })
        }))?;
    }
    Ok(())
}

/// `raster` is true for the bitmap backend: plotters' ab_glyph rasteriser draws a
/// vertically centred label about 0.27 em above its anchor (the SVG backend leaves
/// centring to the viewer), so the y tick labels and the ids are moved down to match.
/// Returns each panel's geometry and the ids as placed.
fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    diagram: &Diagram,
    frame: &Frame,
    raster: bool,
) -> Result<(Vec<PanelPx>, Vec<DrawnLabel>)>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    // Title drawn by hand: ab_glyph places glyphs above a top-anchored position,
    // which would clip `titled`'s text at the image edge.
    let (top, body) = root.split_vertically(TITLE_AREA_PX);
    let (w, _) = top.dim_in_pixel();
    top.draw_text(
        diagram.title,
        &TextStyle::from((FONT, TITLE_PX)).pos(Pos::new(HPos::Center, VPos::Center)),
        ((w / 2) as i32, (TITLE_AREA_PX as i32 * 3) / 5),
    )?;
    let panels = body.split_evenly((diagram.lanes.len(), 1));
    let (x0, x1) = frame.x;
    let (y0, y1) = frame.y;
    let mut geometry = Vec::with_capacity(diagram.lanes.len());
    let mut labels = Vec::new();

    for (lane, (panel, name)) in panels.iter().zip(diagram.lanes).enumerate() {
        let last = lane + 1 == diagram.lanes.len();
        let mut chart = ChartBuilder::on(panel)
            .caption(lane_title(name), (FONT, CAPTION_PX))
            .margin(8)
            .margin_right(30)
            .x_label_area_size(if last { 62 } else { 36 })
            .y_label_area_size(96)
            .build_cartesian_2d(x0..x1, y0..y1)?;

        let mut mesh = chart.configure_mesh();
        mesh.x_labels(15)
            .y_labels(12)
            .y_label_offset(if raster { raster_shift(TICK_PX) } else { 0 })
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .label_style((FONT, TICK_PX))
            .axis_desc_style((FONT, AXIS_DESC_PX))
            .y_desc(diagram.y_desc)
            .bold_line_style(RGBColor(205, 205, 205))
            .light_line_style(RGBColor(238, 238, 238));
        if last {
            mesh.x_desc("time (s)");
        }
        mesh.draw()?;

        draw_signals(&mut chart, diagram.signals, frame)?;

        let (xr, yr) = chart.plotting_area().get_pixel_range();
        let px = PanelPx {
            area: (xr.start, yr.start, xr.end, yr.end),
            x: frame.x,
            y: frame.y,
        };
        geometry.push(px);
        let lines = draw_vehicles(&mut chart, diagram, lane, &px)?;
        if diagram.labels {
            labels.extend(draw_labels(root, diagram, lane, &px, &lines, raster)?);
        }
    }
    Ok((geometry, labels))
}

/// One vehicle line as drawn, in image pixels.
struct DrawnLine {
    id: u32,
    colour: RGBColor,
    px: Vec<(f64, f64)>,
}

/// Lane `lane`'s vehicles, in order of their first point (the order of arrival their
/// styles follow). Returns the lines in pixels, in the order their ends come.
fn draw_vehicles<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    diagram: &Diagram,
    lane: usize,
    px: &PanelPx,
) -> Result<Vec<DrawnLine>>
where
    DB::ErrorType: 'static,
{
    let mut vehicles: Vec<(&Trajectory, Vec<(f64, f64)>)> = diagram
        .trajectories
        .iter()
        .filter(|t| t.lane == lane)
        .map(|t| (t, t.points.iter().copied().filter(finite).collect()))
        .filter(|(_, pts): &(_, Vec<_>)| !pts.is_empty())
        .collect();
    vehicles.sort_by(|a, b| a.1[0].0.total_cmp(&b.1[0].0).then(a.0.id.cmp(&b.0.id)));

    let (x0, x1) = px.x;
    let (y0, y1) = px.y;
    let scale = (
        f64::from((px.area.2 - px.area.0).max(1)) / (x1 - x0),
        f64::from((px.area.3 - px.area.1).max(1)) / (y1 - y0),
    );
    let mut drawn = Vec::with_capacity(vehicles.len());
    for (rank, (t, pts)) in vehicles.iter().enumerate() {
        let ((colour, dash), width) = match diagram.lines {
            Lines::Labelled => (line_style(rank), 2),
            Lines::Dense(colour) => ((colour, None), 1),
        };
        let simple = simplify(pts, scale, SIMPLIFY_PX);
        let style = colour.stroke_width(width);
        match dash {
            None => chart.draw_series(LineSeries::new(simple.iter().copied(), style))?,
            Some((on, off)) => chart.draw_series(DashedLineSeries::new(
                simple.iter().copied(),
                on,
                off,
                style,
            ))?,
        };
        drawn.push(DrawnLine {
            id: t.id,
            colour,
            px: pts.iter().map(|&p| px.px(p)).collect(),
        });
    }
    // Labels are placed in the order the lines end: left to right along the ends.
    drawn.sort_by(|a, b| {
        let end = |l: &DrawnLine| l.px.last().map_or(0.0, |p| p.0);
        end(a).total_cmp(&end(b)).then(a.id.cmp(&b.id))
    });
    Ok(drawn)
}

/// The ids of one panel's lines at their ends ([`labels::place`]), with leader lines.
fn draw_labels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    diagram: &Diagram,
    lane: usize,
    px: &PanelPx,
    lines: &[DrawnLine],
    raster: bool,
) -> Result<Vec<DrawnLabel>>
where
    DB::ErrorType: 'static,
{
    let (font_px, crowding) = match diagram.lines {
        Lines::Labelled => (ID_PX, labels::Crowding::PlaceAll),
        Lines::Dense(_) => (DENSE_ID_PX, labels::Crowding::Thin),
    };
    let mut requests = Vec::with_capacity(lines.len());
    for (i, l) in lines.iter().enumerate() {
        let style = TextStyle::from((FONT, font_px));
        let (w, h) = root.estimate_text_size(&l.id.to_string(), &style)?;
        let end = *l.px.last().expect("lines have points");
        requests.push(labels::Request {
            size: (f64::from(w) + 2.0, f64::from(h) + 2.0),
            anchor: end,
            heading: heading(&l.px),
            line: i,
        });
    }
    let area = (
        f64::from(px.area.0),
        f64::from(px.area.1),
        f64::from(px.area.2),
        f64::from(px.area.3),
    );
    let obstacles: Vec<Vec<(f64, f64)>> = lines.iter().map(|l| l.px.clone()).collect();
    // Every signal's strip, across the plot.
    let half = STRIP_HALF * f64::from(px.area.3 - px.area.1);
    let strips: Vec<labels::PxBox> = diagram
        .signals
        .iter()
        .map(|s| px.px((px.x.0, s.at_m)).1)
        .map(|y| (area.0, y - half, area.2, y + half))
        .collect();
    let shift = if raster { raster_shift(font_px) } else { 0 };
    let mut out = Vec::new();
    for p in labels::place(&requests, &obstacles, &strips, area, crowding) {
        let line = &lines[p.request];
        let round = |q: (f64, f64)| (q.0.round() as i32, q.1.round() as i32);
        if let Some((from, to)) = p.leader {
            root.draw(&PathElement::new(
                vec![round(from), round(to)],
                line.colour.stroke_width(1),
            ))?;
        }
        let style = TextStyle::from((FONT, font_px))
            .color(&line.colour)
            .pos(Pos::new(HPos::Center, VPos::Center));
        let (cx, cy) = round(p.center);
        root.draw_text(&line.id.to_string(), &style, (cx, cy + shift))?;
        out.push(DrawnLabel {
            id: line.id,
            lane,
            center: (f64::from(cx), f64::from(cy)),
            colour: line.colour,
            leader: p.leader,
        });
    }
    Ok(out)
}

/// The direction a pixel line goes at its end: from about 12 px back to the end.
fn heading(px: &[(f64, f64)]) -> (f64, f64) {
    let Some(&end) = px.last() else {
        return (0.0, 0.0);
    };
    let back = px
        .iter()
        .rev()
        .find(|p| labels::distance(**p, end) >= 12.0)
        .or(px.first())
        .copied()
        .unwrap_or(end);
    (end.0 - back.0, end.1 - back.1)
}

#[cfg(test)]
mod tests;
