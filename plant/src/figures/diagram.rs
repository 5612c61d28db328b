//! Time-distance diagrams, the paper's Fig. 9 and 10: one panel per lane, time on
//! the x axis, distance on the y axis, one line per vehicle labelled with its id at
//! its start, and every signal drawn as a red/green/yellow strip along its stop line.
//! On a corridor, the time-space diagram traffic engineers read: position along the
//! arterial upwards, one strip per intersection, and with many cars thin lines in
//! one colour without labels.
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

use super::style::{FONT, SIZE, register_embedded_font};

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
    /// Each in a colour of its own by order of arrival, 2 px, with its id at its start.
    Labelled,
    /// All thin (1 px) in one colour, no labels: hundreds of cars stay legible.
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
}

const TITLE_PX: u32 = 32;
const TITLE_AREA_PX: u32 = 52;
const CAPTION_PX: u32 = 26;
const AXIS_DESC_PX: u32 = 21;
const TICK_PX: u32 = 18;
const ID_PX: u32 = 18;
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

fn signal_colour(state: PhaseState) -> RGBColor {
    match state {
        PhaseState::Red => RGBColor(214, 39, 40),
        PhaseState::Green => RGBColor(44, 160, 44),
        PhaseState::Yellow => RGBColor(250, 190, 0),
    }
}

/// Writes `<stem>.png` and `<stem>.svg`; returns both paths.
///
/// `stem` gets the extension appended (a stem `out/run.1` gives `out/run.1.png`);
/// its parent directory is created if missing. Every trajectory's `lane` must index
/// `diagram.lanes`, which must not be empty. Non-finite points are skipped.
pub fn time_distance(diagram: &Diagram, stem: &Path) -> Result<(PathBuf, PathBuf)> {
    register_embedded_font()?;
    let frame = Frame::new(diagram)?;
    let png = with_suffix(stem, ".png");
    let svg = with_suffix(stem, ".svg");
    if let Some(parent) = stem.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating directory {}", parent.display()))?;
    }

    {
        let root = BitMapBackend::new(&png, SIZE).into_drawing_area();
        draw(&root, diagram, &frame, true).with_context(|| format!("drawing {}", png.display()))?;
        root.present()
            .with_context(|| format!("writing {}", png.display()))?;
    }
    {
        let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
        draw(&root, diagram, &frame, false)
            .with_context(|| format!("drawing {}", svg.display()))?;
        root.present()
            .with_context(|| format!("writing {}", svg.display()))?;
    }
    Ok((png, svg))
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
        if t1 - t0 < 1e-9 {
            (t0, t1) = (t0 - 1.0, t1 + 1.0);
        }
        let span_t = t1 - t0;
        let span_d = if d1 - d0 < 1e-9 { 1.0 } else { d1 - d0 };
        Ok(Self {
            x: (t0 - 0.01 * span_t, t1 + 0.01 * span_t),
            // Headroom at the top for the id labels at the lines' starts.
            y: (d0 - 0.05 * span_d, d1 + 0.12 * span_d),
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

fn overlaps(a: (i32, i32, i32, i32), b: (i32, i32, i32, i32)) -> bool {
    a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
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
    let strip_half = 0.012 * (y1 - y0);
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
/// centring to the viewer), so the y tick labels are moved down to match their ticks.
fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    diagram: &Diagram,
    frame: &Frame,
    raster: bool,
) -> Result<()>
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
            .y_label_offset(if raster {
                (0.27 * f64::from(TICK_PX)).round() as i32
            } else {
                0
            })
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

        // Vehicles, in order of their first point so labels stack predictably.
        let mut vehicles: Vec<(&Trajectory, Vec<(f64, f64)>)> = diagram
            .trajectories
            .iter()
            .filter(|t| t.lane == lane)
            .map(|t| (t, t.points.iter().copied().filter(finite).collect()))
            .filter(|(_, pts): &(_, Vec<_>)| !pts.is_empty())
            .collect();
        vehicles.sort_by(|a, b| a.1[0].0.total_cmp(&b.1[0].0).then(a.0.id.cmp(&b.0.id)));

        let (pw, ph) = chart.plotting_area().dim_in_pixel();
        let px_scale = (
            f64::from(pw.max(1)) / (x1 - x0),
            f64::from(ph.max(1)) / (y1 - y0),
        );
        let mut placed: Vec<(i32, i32, i32, i32)> = Vec::new();
        for (rank, (t, pts)) in vehicles.iter().enumerate() {
            let (colour, width) = match diagram.lines {
                // By order of arrival in the lane, so neighbouring lines differ.
                Lines::Labelled => (PALETTE[rank % PALETTE.len()], 2),
                Lines::Dense(colour) => (colour, 1),
            };
            let start = pts[0];
            chart.draw_series(LineSeries::new(
                simplify(pts, px_scale, SIMPLIFY_PX),
                colour.stroke_width(width),
            ))?;
            if diagram.lines != Lines::Labelled {
                continue;
            }

            // Id label above the start; moved up a row while it would overlap another.
            let text = t.id.to_string();
            let style = TextStyle::from((FONT, ID_PX))
                .color(&colour)
                .pos(Pos::new(HPos::Center, VPos::Bottom));
            let (w, h) = panel.estimate_text_size(&text, &style)?;
            let (w, h) = (w as i32 + 2, h as i32 + 2);
            let (px, py) = chart.backend_coord(&start);
            let boxed = |row: i32| {
                let bottom = py - 4 - row * h;
                (px - w / 2, bottom - h, px + w / 2, bottom)
            };
            let row = (0..4)
                .find(|&r| placed.iter().all(|&b| !overlaps(b, boxed(r))))
                .unwrap_or(0);
            placed.push(boxed(row));
            chart.draw_series(std::iter::once(
                EmptyElement::at(start) + Text::new(text, (0, -4 - row * h), style),
            ))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    struct TempDir(PathBuf);

    impl TempDir {
        fn new(name: &str) -> Self {
            let nanos = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos())
                .unwrap_or(0);
            let dir = std::env::temp_dir()
                .join(format!("plant-plot-{name}-{}-{nanos}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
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

    const DISTANCE: &str = "distance to stop line (m)";

    /// One signal, at the stop line (distance 0).
    fn at_line(bands: &[SignalBand]) -> Vec<SignalStrip> {
        vec![SignalStrip {
            at_m: 0.0,
            bands: bands.to_vec(),
        }]
    }

    /// A fixed-time plan: red 30 s, green 27 s, yellow 3 s, from t = 0.
    fn plan(until: f64) -> Vec<SignalBand> {
        let phases = [
            (PhaseState::Red, 30.0),
            (PhaseState::Green, 27.0),
            (PhaseState::Yellow, 3.0),
        ];
        let mut bands = Vec::new();
        let mut t = 0.0;
        'outer: loop {
            for (state, dur) in phases {
                if t >= until {
                    break 'outer;
                }
                bands.push(SignalBand {
                    start_s: t,
                    end_s: t + dur,
                    state,
                });
                t += dur;
            }
        }
        bands
    }

    /// Constant speed `v` from distance `d0` at time `t0`, sampled every 0.5 s.
    fn cruise(id: u32, lane: usize, t0: f64, d0: f64, v: f64, until: f64) -> Trajectory {
        let points = (0..)
            .map(|k| t0 + 0.5 * k as f64)
            .take_while(|&t| t <= until)
            .map(|t| (t, d0 - v * (t - t0)))
            .collect();
        Trajectory { id, lane, points }
    }

    /// Brakes to a stop at the line during red, waits, leaves at green.
    fn stop_and_go(id: u32, lane: usize, until: f64) -> Trajectory {
        let (v, a) = (12.0, 1.5);
        let t_stop = v / a; // 8 s of braking
        let d_brake = v * v / (2.0 * a); // 48 m
        let t0 = 5.0;
        let t_brake = t0 + (250.0 - d_brake) / v;
        let mut points = Vec::new();
        let mut t = t0;
        while t <= until {
            let d = if t < t_brake {
                250.0 - v * (t - t0)
            } else if t < t_brake + t_stop {
                let s = t - t_brake;
                d_brake - (v * s - 0.5 * a * s * s)
            } else if t < 31.0 {
                0.0
            } else {
                // 2 m/s² back to 12 m/s (6 s, 36 m), then cruise.
                let s = t - 31.0;
                if s < 6.0 {
                    -(s * s)
                } else {
                    -(36.0 + 12.0 * (s - 6.0))
                }
            };
            points.push((t, d));
            t += 0.5;
        }
        Trajectory { id, lane, points }
    }

    fn synthetic() -> (Vec<String>, Vec<Trajectory>, Vec<SignalBand>) {
        let lanes = vec!["a".to_string(), "b".to_string()];
        let trajectories = vec![
            cruise(1, 0, 0.0, 400.0, 12.0, 45.0),
            stop_and_go(2, 0, 60.0),
            cruise(3, 1, 28.0, 260.0, 11.0, 60.0),
        ];
        (lanes, trajectories, plan(60.0))
    }

    #[test]
    fn draws_png_and_svg() {
        let dir = TempDir::new("draw");
        let (lanes, trajectories, signal) = synthetic();
        let diagram = Diagram {
            title: "Vehicle trajectories (synthetic)",
            lanes: &lanes,
            trajectories: &trajectories,
            signals: &at_line(&signal),
            y_desc: DISTANCE,
            lines: Lines::Labelled,
        };
        let (png, svg) = time_distance(&diagram, &dir.0.join("fig")).unwrap();
        assert_eq!(png, dir.0.join("fig.png"));
        assert_eq!(svg, dir.0.join("fig.svg"));

        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(&bytes[12..16], b"IHDR");
        let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
        assert_eq!((be(16), be(20)), SIZE);
        assert!(bytes.len() > 20_000, "PNG only {} bytes", bytes.len());

        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.starts_with("<svg"), "{}", &text[..text.len().min(80)]);
        for needle in [
            "lane a",
            "lane b",
            "distance to stop line (m)",
            "time (s)",
            "Vehicle trajectories (synthetic)",
        ] {
            assert!(text.contains(needle), "SVG lacks {needle:?}");
        }
        assert!(text.contains("<polyline") || text.contains("<path"));
        // The signal strip: one rectangle per band, in the signal colours.
        assert!(text.contains("#D62728"), "no red band");
        assert!(text.contains("#2CA02C"), "no green band");
        assert!(text.contains("#FABE00"), "no yellow band");
        // The id labels.
        let texts: Vec<&str> = text
            .split("</text>")
            .filter_map(|chunk| chunk.rsplit_once('>').map(|(_, t)| t.trim()))
            .collect();
        for id in ["1", "2", "3"] {
            assert!(texts.contains(&id), "no label {id}");
        }
    }

    #[test]
    fn many_vehicles() {
        let dir = TempDir::new("many");
        let lanes = vec!["a".to_string(), "b".to_string()];
        let trajectories: Vec<_> = (0..40)
            .map(|i| {
                cruise(
                    i,
                    (i % 2) as usize,
                    1.5 * i as f64,
                    300.0,
                    10.0 + (i % 5) as f64,
                    120.0,
                )
            })
            .collect();
        let signal = plan(120.0);
        let diagram = Diagram {
            title: "Vehicle trajectories of Coop-EAD",
            lanes: &lanes,
            trajectories: &trajectories,
            signals: &at_line(&signal),
            y_desc: DISTANCE,
            lines: Lines::Labelled,
        };
        let (png, svg) = time_distance(&diagram, &dir.0.join("many")).unwrap();
        assert!(std::fs::metadata(png).unwrap().len() > 20_000);
        assert!(
            std::fs::read_to_string(svg)
                .unwrap()
                .contains(">\n39\n</text>")
        );
    }

    #[test]
    fn rejects_bad_lanes() {
        let dir = TempDir::new("bad");
        let (lanes, mut trajectories, signal) = synthetic();
        trajectories[0].lane = 2;
        let diagram = Diagram {
            title: "",
            lanes: &lanes,
            trajectories: &trajectories,
            signals: &at_line(&signal),
            y_desc: DISTANCE,
            lines: Lines::Labelled,
        };
        assert!(time_distance(&diagram, &dir.0.join("x")).is_err());
        let diagram = Diagram {
            lanes: &[],
            trajectories: &[],
            ..diagram
        };
        assert!(time_distance(&diagram, &dir.0.join("y")).is_err());
    }

    #[test]
    fn signal_only_and_empty_points() {
        let dir = TempDir::new("empty");
        let lanes = vec!["lane 1".to_string()];
        let trajectories = vec![Trajectory {
            id: 7,
            lane: 0,
            points: vec![(f64::NAN, 1.0)],
        }];
        let signal = plan(60.0);
        let diagram = Diagram {
            title: "no vehicles",
            lanes: &lanes,
            trajectories: &trajectories,
            signals: &at_line(&signal),
            y_desc: DISTANCE,
            lines: Lines::Labelled,
        };
        let (png, svg) = time_distance(&diagram, &dir.0.join("sub/dir/fig")).unwrap();
        assert!(png.exists());
        let text = std::fs::read_to_string(svg).unwrap();
        assert!(text.contains("lane 1") && !text.contains("lane lane"));
    }

    #[test]
    fn frame_covers_data_and_stop_line() {
        let (lanes, trajectories, signal) = synthetic();
        let diagram = Diagram {
            title: "",
            lanes: &lanes,
            trajectories: &trajectories,
            signals: &at_line(&signal),
            y_desc: DISTANCE,
            lines: Lines::Labelled,
        };
        let f = Frame::new(&diagram).unwrap();
        assert!(f.x.0 < 0.0 && f.x.1 > 60.0);
        assert!(f.y.0 < -30.0 && f.y.1 > 400.0);
        assert_eq!(lane_title("a"), "lane a");
        assert_eq!(lane_title("Lane B"), "Lane B");
        assert_eq!(tick(&-0.0), "0");
        assert_eq!(tick(&2.5), "2.5");
    }

    /// A corridor: one strip per signal at its own line (twice the red bands of one),
    /// dense lines without labels.
    #[test]
    fn a_corridor_draws_every_signal_and_dense_lines() {
        let dir = TempDir::new("corridor");
        let lanes = vec!["a".to_string()];
        let trajectories: Vec<_> = (0..80)
            .map(|i| cruise(i, 0, 1.5 * i as f64, 0.0, -0.5, 120.0))
            .collect();
        let bands = plan(120.0);
        let one = at_line(&bands);
        let two = vec![
            one[0].clone(),
            SignalStrip {
                at_m: 250.0,
                bands: bands.clone(),
            },
        ];
        let draw = |signals: &[SignalStrip], name: &str| {
            let diagram = Diagram {
                title: "corridor",
                lanes: &lanes,
                trajectories: &trajectories,
                signals,
                y_desc: "position along the arterial (m)",
                lines: Lines::Dense(RGBColor(31, 119, 180)),
            };
            let f = Frame::new(&diagram).unwrap();
            let (_, svg) = time_distance(&diagram, &dir.0.join(name)).unwrap();
            (f, std::fs::read_to_string(svg).unwrap())
        };
        let (_, one_svg) = draw(&one, "one");
        let (frame, two_svg) = draw(&two, "two");
        let reds = |svg: &str| svg.matches("#D62728").count();
        assert!(reds(&one_svg) > 0);
        assert_eq!(reds(&two_svg), 2 * reds(&one_svg));
        assert!(frame.y.1 > 250.0, "{frame:?}");
        assert!(two_svg.contains("position along the arterial (m)"));
        assert!(
            !two_svg.contains(">\n79\n</text>"),
            "dense lines have no labels"
        );
    }

    #[test]
    fn simplify_keeps_shape() {
        let line: Vec<_> = (0..100).map(|i| (i as f64, 2.0 * i as f64)).collect();
        assert_eq!(
            simplify(&line, (1.0, 1.0), 0.4),
            vec![(0.0, 0.0), (99.0, 198.0)]
        );
        let corner = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (2.0, 1.0), (2.0, 2.0)];
        assert_eq!(
            simplify(&corner, (10.0, 10.0), 0.4),
            vec![(0.0, 0.0), (2.0, 0.0), (2.0, 2.0)]
        );
        // Below the tolerance in pixels, a bump is dropped.
        let bump = [(0.0, 0.0), (1.0, 0.01), (2.0, 0.0)];
        assert_eq!(simplify(&bump, (10.0, 10.0), 0.4).len(), 2);
        assert_eq!(simplify(&bump, (100.0, 100.0), 0.4).len(), 3);
    }
}
