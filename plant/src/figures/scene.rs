//! A picture of the scene topics at one moment, seen from above: what Foxglove's 3D
//! panel is given, drawn from the recording's own `foxglove.SceneUpdate` messages
//! (read back as the `recording::foxglove` types they were written as) and nothing
//! else: every
//! cube, line and text of the newest `/scene/road`, the signals' entities as of the
//! moment, and the `/scene/cars` at or before it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::figures::style::{FONT, raster_shift, register_embedded_font};
use crate::recording::foxglove::{
    Color as SceneColor, DeletionType, LineType, SceneEntity, SceneUpdate,
};
use crate::recording::reader::{Item, ReadError, for_each};
use crate::recording::scene::SceneTopic;
use anyhow::{Context, Result};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Which part of the road to draw, and how big.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneView {
    /// Sim time, s: the newest scene at or before it is drawn.
    pub at_s: f64,
    /// Road-axis window, m (default: the whole road).
    pub from_m: Option<f64>,
    pub to_m: Option<f64>,
    /// Pixels (default 1600 x 400).
    pub size: Option<(u32, u32)>,
}

/// The entities to draw, by topic and id, as their newest messages left them.
#[derive(Debug, Default)]
struct Snapshot {
    entities: BTreeMap<(SceneTopic, String), SceneEntity>,
    cars_time_ns: Option<u64>,
}

impl Snapshot {
    /// Apply one `SceneUpdate`: its deletions, then its entities.
    fn apply(&mut self, topic: SceneTopic, update: SceneUpdate) {
        for d in update.deletions {
            match d.kind {
                DeletionType::All => self.entities.retain(|(t, _), _| *t != topic),
                DeletionType::MatchingId => {
                    self.entities.remove(&(topic, d.id));
                }
            }
        }
        for e in update.entities {
            self.entities.insert((topic, e.id.clone()), e);
        }
    }
}

fn read_snapshot(recording: &Path, at_ns: u64) -> Result<Snapshot> {
    let mut snap = Snapshot::default();
    let mut any = false;
    let ending = for_each(recording, |item| {
        let Item::Message(msg) = item else {
            return Ok(true);
        };
        let topic = msg.channel.topic.as_str();
        let Some(which) = SceneTopic::ALL.into_iter().find(|t| t.topic() == topic) else {
            return Ok(true);
        };
        if !matches!(
            which,
            SceneTopic::Road | SceneTopic::Signals | SceneTopic::Cars
        ) {
            return Ok(true);
        }
        any = true;
        if msg.log_time > at_ns {
            // Messages come in log-time order but for a few ms; later ones are done.
            return Ok(msg.log_time <= at_ns + 1_000_000_000);
        }
        let update: SceneUpdate = serde_json::from_slice(&msg.data)
            .with_context(|| format!("decoding a message on {topic}"))?;
        snap.apply(which, update);
        if which == SceneTopic::Cars {
            snap.cars_time_ns = Some(msg.log_time);
        }
        Ok(true)
    })?;
    if let Some(w) = ending.warning(recording) {
        eprintln!("{w}");
    }
    if !any {
        return Err(ReadError::Content {
            path: recording.to_path_buf(),
            why: "it has no scene topics (/scene/road, /scene/signals, /scene/cars): \
                  recorded with --no-scene, or before they existed"
                .into(),
        }
        .into());
    }
    Ok(snap)
}

/// Draw the scene of `recording` at `view.at_s` into `png`.
pub fn draw_scene(recording: &Path, png: &Path, view: &SceneView) -> Result<PathBuf> {
    register_embedded_font()?;
    let at_ns = (view.at_s * 1e9).round() as u64;
    let snap = read_snapshot(recording, at_ns)?;
    let (x0, x1, y_mid) = road_extent(&snap)?;
    let (from, to) = (view.from_m.unwrap_or(x0), view.to_m.unwrap_or(x1));
    let size = view.size.unwrap_or((1600, 400));
    // Equal scale on both axes: the window's height follows from its width.
    let half_h = (to - from) * f64::from(size.1) / f64::from(size.0) / 2.0;
    let y1 = y_mid + half_h;

    let root = BitMapBackend::new(png, size).into_drawing_area();
    root.fill(&RGBColor(43, 43, 43))?;
    let px_per_m = f64::from(size.0) / (to - from);
    let to_px = |x: f64, y: f64| -> (i32, i32) {
        (
            ((x - from) * px_per_m).round() as i32,
            ((y1 - y) * px_per_m).round() as i32,
        )
    };
    // Road first, then signals, then cars, each in id order: as a viewer stacks them.
    for e in snap.entities.values() {
        for c in &e.cubes {
            let (p, size) = (c.pose.position, c.size);
            let a = to_px(p.x - size.x / 2.0, p.y + size.y / 2.0);
            let b = to_px(p.x + size.x / 2.0, p.y - size.y / 2.0);
            root.draw(&Rectangle::new([a, b], colour(c.color).filled()))?;
        }
        for l in &e.lines {
            let points: Vec<(i32, i32)> = l.points.iter().map(|p| to_px(p.x, p.y)).collect();
            let width = ((l.thickness * px_per_m).round() as u32).max(1);
            let style = colour(l.color).stroke_width(width);
            match l.kind {
                // Segments 0-1, 2-3, ...
                LineType::List => {
                    for pair in points.chunks_exact(2) {
                        root.draw(&PathElement::new(pair.to_vec(), style))?;
                    }
                }
                LineType::Loop => {
                    let mut closed = points.clone();
                    closed.extend(points.first().copied());
                    root.draw(&PathElement::new(closed, style))?;
                }
                LineType::Strip => root.draw(&PathElement::new(points, style))?,
            }
        }
        for t in &e.texts {
            let (x, y) = to_px(t.pose.position.x, t.pose.position.y);
            let px = t.font_size.round().max(8.0) as u32;
            let fill = colour(t.color);
            let style = TextStyle::from((FONT, px))
                .color(&fill)
                .pos(Pos::new(HPos::Center, VPos::Bottom));
            // Above the box it labels (a billboard seen from above).
            root.draw_text(
                &t.text,
                &style,
                (x, y - px as i32 / 2 + raster_shift(px) / 4),
            )?;
        }
    }
    let title = match snap.cars_time_ns {
        Some(ns) => format!(
            "t = {:.1} s: /scene/road, /scene/signals, /scene/cars (foxglove.SceneUpdate), from above",
            ns as f64 / 1e9
        ),
        None => "no /scene/cars yet".to_string(),
    };
    let style = TextStyle::from((FONT, 18)).color(&WHITE);
    root.draw_text(&title, &style, (10, 8))?;
    draw_legend(&root, &snap, size)?;
    root.present()
        .with_context(|| format!("writing {}", png.display()))?;
    Ok(png.to_path_buf())
}

/// Along the bottom: each mode the drawn cars are in (their entities' `mode`
/// metadata) beside the colour their cube has.
fn draw_legend<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    snap: &Snapshot,
    size: (u32, u32),
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let mut modes: BTreeMap<String, RGBAColor> = BTreeMap::new();
    for ((topic, _), e) in &snap.entities {
        if *topic != SceneTopic::Cars {
            continue;
        }
        let mode = e.metadata.iter().find(|kv| kv.key == "mode");
        if let (Some(mode), Some(cube)) = (mode, e.cubes.first()) {
            modes
                .entry(mode.value.clone())
                .or_insert(colour(cube.color));
        }
    }
    let style = TextStyle::from((FONT, 15))
        .color(&WHITE)
        .pos(Pos::new(HPos::Left, VPos::Center));
    let y = size.1 as i32 - 20;
    let mut x = 10;
    for (mode, fill) in &modes {
        root.draw(&Rectangle::new(
            [(x, y - 7), (x + 24, y + 7)],
            fill.filled(),
        ))?;
        root.draw_text(mode, &style, (x + 30, y))?;
        x += 30 + 9 * mode.len() as i32 + 24;
    }
    Ok(())
}

/// The road surface's extent along x and its centre line, from the `road` entity.
fn road_extent(snap: &Snapshot) -> Result<(f64, f64, f64)> {
    let road = snap
        .entities
        .get(&(SceneTopic::Road, "road".to_string()))
        .and_then(|e| e.cubes.first())
        .context("the scene has no road surface (entity `road` on /scene/road)")?;
    let (centre, length) = (road.pose.position, road.size.x);
    Ok((centre.x - length / 2.0, centre.x + length / 2.0, centre.y))
}

fn colour(c: SceneColor) -> RGBAColor {
    let ch = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    RGBAColor(ch(c.r), ch(c.g), ch(c.b), c.a.clamp(0.0, 1.0))
}
