use super::*;

struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let dir =
            std::env::temp_dir().join(format!("plant-plot-{name}-{}-{nanos}", std::process::id()));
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
        labels: true,
        window: (None, None),
        size: None,
    };
    let Drawn { png, svg, .. } = time_distance(&diagram, &dir.0.join("fig")).unwrap();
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
        labels: true,
        window: (None, None),
        size: None,
    };
    let Drawn { png, svg, .. } = time_distance(&diagram, &dir.0.join("many")).unwrap();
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
        labels: true,
        window: (None, None),
        size: None,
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
        labels: true,
        window: (None, None),
        size: None,
    };
    let Drawn { png, svg, .. } = time_distance(&diagram, &dir.0.join("sub/dir/fig")).unwrap();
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
        labels: true,
        window: (None, None),
        size: None,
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
            labels: true,
            window: (None, None),
            size: None,
        };
        let f = Frame::new(&diagram).unwrap();
        let svg = time_distance(&diagram, &dir.0.join(name)).unwrap().svg;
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

/// A text element of an SVG: content, x, y, fill, font size (em, px).
struct SvgText {
    text: String,
    x: f64,
    y: f64,
    fill: String,
    em: f64,
}

fn svg_texts(doc: &roxmltree::Document) -> Vec<SvgText> {
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| {
            let num = |a: &str| n.attribute(a).unwrap().parse::<f64>().unwrap();
            SvgText {
                text: n.text().unwrap_or("").trim().to_string(),
                x: num("x"),
                y: num("y"),
                fill: n.attribute("fill").unwrap_or("").to_string(),
                // plotters writes the size divided by 1.24.
                em: num("font-size") * 1.24,
            }
        })
        .collect()
}

/// Every straight two-point stroke of an SVG (`<line>`, or a `<polyline>` of two
/// points): (stroke colour, from, to).
/// A straight stroke of an SVG: its colour, from, to.
type Stroke = (String, (f64, f64), (f64, f64));

fn svg_segments(doc: &roxmltree::Document) -> Vec<Stroke> {
    let mut out = Vec::new();
    for n in doc.descendants() {
        let stroke = n.attribute("stroke").unwrap_or("").to_string();
        let num = |a: &str| n.attribute(a).unwrap().parse::<f64>().unwrap();
        if n.has_tag_name("line") {
            out.push((stroke, (num("x1"), num("y1")), (num("x2"), num("y2"))));
        } else if n.has_tag_name("polyline") {
            let pts: Vec<(f64, f64)> = n
                .attribute("points")
                .unwrap()
                .split_whitespace()
                .map(|p| {
                    let (x, y) = p.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect();
            if pts.len() == 2 {
                out.push((stroke, pts[0], pts[1]));
            }
        }
    }
    out
}

fn hex(c: RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

/// Distance from `p` to a pixel polyline.
fn to_line(p: (f64, f64), line: &[(f64, f64)]) -> f64 {
    line.windows(2)
        .map(|w| labels::to_segment(p, w[0], w[1]))
        .fold(f64::INFINITY, f64::min)
}

/// Distance from a box to a pixel polyline (0 if it crosses it): its corners, edges'
/// midpoints and centre are close enough at label sizes.
fn box_to_line(b: labels::PxBox, line: &[(f64, f64)]) -> f64 {
    let (cx, cy) = ((b.0 + b.2) / 2.0, (b.1 + b.3) / 2.0);
    let probes = [
        (b.0, b.1),
        (b.2, b.1),
        (b.0, b.3),
        (b.2, b.3),
        (cx, b.1),
        (cx, b.3),
        (b.0, cy),
        (b.2, cy),
        (cx, cy),
    ];
    if line
        .windows(2)
        .any(|w| labels::segment_hits_box(w[0], w[1], b))
    {
        return 0.0;
    }
    probes
        .iter()
        .map(|&p| to_line(p, line))
        .fold(f64::INFINITY, f64::min)
}

/// Thirty cars in lane a whose lines end 0.6 s apart (their ids cannot all sit at the
/// ends), eight in lane b.
fn crowded() -> (Vec<String>, Vec<Trajectory>) {
    let lanes = vec!["a".to_string(), "b".to_string()];
    let mut trajectories: Vec<Trajectory> = (0..30)
        .map(|i| cruise(i + 1, 0, 0.6 * i as f64, 400.0, 12.0, 0.6 * i as f64 + 41.0))
        .collect();
    trajectories.extend((0..8).map(|i| {
        cruise(
            31 + i,
            1,
            3.0 * i as f64,
            300.0,
            10.0,
            3.0 * i as f64 + 40.0,
        )
    }));
    (lanes, trajectories)
}

/// The figure test: read the SVG's text positions back and check that each
/// id sits within a few pixels of its own line, or at the end of a leader line in its
/// colour that starts on its line; that every car has its id; and that no two ids
/// overlap.
#[test]
fn every_id_sits_by_its_line_or_at_the_end_of_a_leader_from_it() {
    let dir = TempDir::new("labels");
    let (lanes, trajectories) = crowded();
    let signal = plan(80.0);
    let diagram = Diagram {
        title: "crowded ends",
        lanes: &lanes,
        trajectories: &trajectories,
        signals: &at_line(&signal),
        y_desc: DISTANCE,
        lines: Lines::Labelled,
        labels: true,
        window: (None, None),
        size: None,
    };
    let drawn = time_distance(&diagram, &dir.0.join("crowded")).unwrap();
    let text = std::fs::read_to_string(&drawn.svg).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let texts = svg_texts(&doc);
    let segments = svg_segments(&doc);

    // The mapping the test uses is plotters' own: the stop line (distance 0) is drawn
    // where PanelPx puts it.
    for p in &drawn.panels {
        let y = p.px((p.x.0, 0.0)).1;
        assert!(
            segments
                .iter()
                .any(|(_, a, b)| (a.1 - y).abs() <= 1.0 && (b.1 - y).abs() <= 1.0),
            "no stop line at y = {y}"
        );
    }

    // The ids are the texts in a line colour (the axes' are black).
    let ids: Vec<&SvgText> = texts.iter().filter(|t| t.fill != "#000000").collect();
    assert_eq!(ids.len(), trajectories.len(), "one id per car");
    let mut boxes: Vec<labels::PxBox> = Vec::new();
    let mut leaders = 0;
    for t in &ids {
        let id: u32 = t
            .text
            .parse()
            .unwrap_or_else(|_| panic!("{:?} is not an id", t.text));
        let car = trajectories.iter().find(|c| c.id == id).unwrap();
        let panel = &drawn.panels[car.lane];
        let line: Vec<(f64, f64)> = car.points.iter().map(|&p| panel.px(p)).collect();
        // The text's box: DejaVu Sans digits are 0.64 em wide, 0.73 em high.
        let (hw, hh) = (0.32 * t.em * t.text.len() as f64, 0.365 * t.em);
        let b = (t.x - hw, t.y - hh, t.x + hw, t.y + hh);
        let near = box_to_line(b, &line);
        if near > 4.0 {
            // Then a leader in its colour runs from its line to it.
            let leader = segments.iter().find(|(colour, from, to)| {
                *colour == t.fill
                    && to_line(*from, &line) <= 1.5
                    && labels::distance(labels::nearest_on_box(b, *to), *to) <= 3.0
            });
            assert!(
                leader.is_some(),
                "id {id} at ({}, {}) is {near:.1} px from its line and has no leader",
                t.x,
                t.y
            );
            leaders += 1;
        }
        let shrunk = (b.0 + 1.0, b.1 + 1.0, b.2 - 1.0, b.3 - 1.0);
        for other in &boxes {
            assert!(
                !labels::overlaps(*other, shrunk),
                "id {id} overlaps another id"
            );
        }
        boxes.push(shrunk);
    }
    assert!(leaders > 0, "thirty ends 0.6 s apart need leader lines");
    // And the geometry the drawing reports is the SVG's.
    for l in &drawn.labels {
        assert!(ids.iter().any(|t| t.text == l.id.to_string()
            && (t.x - l.center.0).abs() < 0.5
            && (t.y - l.center.1).abs() < 0.5
            && t.fill == hex(l.colour)));
    }
}

/// Neighbours in a lane never share a style; 24 lines before a style repeats.
#[test]
fn neighbouring_lines_differ_in_style() {
    for rank in 0..100 {
        assert_ne!(line_style(rank), line_style(rank + 1));
        for gap in 1..24 {
            assert_ne!(
                line_style(rank),
                line_style(rank + gap),
                "{rank} and {}",
                rank + gap
            );
        }
    }
}

/// Many cars: thin lines, the ids thinned to those that fit, none overlapping; no
/// ids at all without labels; a time window and a size as asked; the image grows with
/// the lanes.
#[test]
fn dense_windows_sizes_and_no_labels() {
    let dir = TempDir::new("dense");
    let lanes: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
    let trajectories: Vec<_> = (0..300)
        .map(|i| {
            cruise(
                i,
                (i % 3) as usize,
                0.4 * i as f64,
                300.0,
                10.0 + (i % 4) as f64,
                0.4 * i as f64 + 60.0,
            )
        })
        .collect();
    let signal = plan(200.0);
    let base = Diagram {
        title: "dense",
        lanes: &lanes,
        trajectories: &trajectories,
        signals: &at_line(&signal),
        y_desc: DISTANCE,
        lines: Lines::Dense(RGBColor(31, 119, 180)),
        labels: true,
        window: (None, None),
        size: None,
    };
    let drawn = time_distance(&base, &dir.0.join("dense")).unwrap();
    assert_eq!(drawn.size, (SIZE.0, 52 + 3 * 474));
    assert_eq!(drawn.size, default_size(3));
    let n = drawn.labels.len();
    assert!(n > 20 && n < 300, "{n} ids of 300");
    let text = std::fs::read_to_string(&drawn.svg).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    assert_eq!(
        svg_texts(&doc)
            .iter()
            .filter(|t| t.fill != "#000000")
            .count(),
        n
    );

    let bare = Diagram {
        labels: false,
        window: (Some(50.0), Some(100.0)),
        size: Some((900, 700)),
        ..base
    };
    let drawn = time_distance(&bare, &dir.0.join("bare")).unwrap();
    assert!(drawn.labels.is_empty());
    assert_eq!(drawn.size, (900, 700));
    assert_eq!(drawn.panels[0].x, (50.0, 100.0));
    let png = std::fs::read(&drawn.png).unwrap();
    let be = |i: usize| u32::from_be_bytes(png[i..i + 4].try_into().unwrap());
    assert_eq!((be(16), be(20)), (900, 700));
    let text = std::fs::read_to_string(&drawn.svg).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    assert!(svg_texts(&doc).iter().all(|t| t.fill == "#000000"));
}
