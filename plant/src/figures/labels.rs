//! Where each vehicle's id goes on a time-distance diagram: near its line's end, clear
//! of the other labels and of every line, with a leader line back to the end when it
//! had to move. Pure geometry in pixels, so it is tested without drawing.
//!
//! A greedy placement, in the order the labels are given (the diagram gives them by
//! the time their lines end): each label tries positions on rings around its anchor,
//! nearest ring first, and on each ring the direction the line was going first, then
//! turning away from it by 30 degrees at a time to either side. The first position
//! inside the plot, overlapping no placed label and crossed by no line, wins. When
//! none is free, [`Crowding::PlaceAll`] takes the least bad one (fewest overlaps, then
//! crossings, then nearest) and [`Crowding::Thin`] leaves the label out: a dense
//! diagram shows the ids that fit, the rest of the lines stay unlabelled.
//!
//! Written by hand: plotters has no label placement, and the figure must be the same
//! bytes on every machine (no randomised layout).

/// A point or vector in pixels (x right, y down).
pub type Px = (f64, f64);

/// An axis-aligned box in pixels: (left, top, right, bottom).
pub type PxBox = (f64, f64, f64, f64);

/// One label to place.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// Its text's box size, px.
    pub size: Px,
    /// The point it labels: its line's end.
    pub anchor: Px,
    /// The direction the line was going at the anchor (any length, zero: none).
    pub heading: Px,
    /// Index into the obstacle lines of its own line (it may touch its own end).
    pub line: usize,
}

/// Where one label went.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// Index of its [`Request`].
    pub request: usize,
    pub center: Px,
    pub bounds: PxBox,
    /// From the anchor to the label's nearest edge, when the label sits away from it.
    pub leader: Option<(Px, Px)>,
}

/// What to do with a label that finds no free place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Crowding {
    /// Place it anyway, where it does the least harm (a diagram of a few dozen cars:
    /// every id is wanted).
    PlaceAll,
    /// Leave it out (hundreds of cars: the ids that fit).
    Thin,
}

/// A label farther than this from its anchor gets a leader line, px.
pub const LEADER_FROM_PX: f64 = 4.0;
/// Space kept between labels, px.
const PAD_PX: f64 = 1.0;
/// Rings tried around an anchor.
const RINGS: usize = 14;
/// How far a thinned label may move before it is left out, in rings.
const THIN_RINGS: usize = 4;
/// Turns away from the heading, degrees, in the order tried.
const TURNS_DEG: [f64; 12] = [
    0.0, 30.0, -30.0, 60.0, -60.0, 90.0, -90.0, 120.0, -120.0, 150.0, -150.0, 180.0,
];
/// Cell size of the grid that finds the line segments near a box, px.
const CELL_PX: f64 = 32.0;

/// Place `requests` inside `area`, clear of `lines` (each a polyline in pixels) and
/// of the `blocked` boxes (the signal strips).
pub fn place(
    requests: &[Request],
    lines: &[Vec<Px>],
    blocked: &[PxBox],
    area: PxBox,
    crowding: Crowding,
) -> Vec<Placement> {
    let grid = SegmentGrid::new(lines, area);
    let mut placed: Vec<Placement> = Vec::with_capacity(requests.len());
    for (i, r) in requests.iter().enumerate() {
        let rings = match crowding {
            Crowding::PlaceAll => RINGS,
            Crowding::Thin => THIN_RINGS,
        };
        let mut best: Option<(Cost, PxBox, Px)> = None;
        'search: for ring in 0..rings {
            let distance = 2.0 + ring as f64 * 0.6 * r.size.1;
            for turn in TURNS_DEG {
                let (center, b) = candidate(r, distance, turn);
                if !inside(b, area) {
                    continue;
                }
                let cost = Cost {
                    overlaps: placed.iter().filter(|p| overlaps(p.bounds, b)).count(),
                    crossings: grid.crossings(b, r.line, r.anchor)
                        + blocked.iter().filter(|&&x| overlaps(x, b)).count(),
                    ring,
                };
                let free = cost.overlaps == 0 && cost.crossings == 0;
                if best.as_ref().is_none_or(|(c, _, _)| cost.better_than(c)) {
                    best = Some((cost, b, center));
                }
                if free {
                    break 'search;
                }
            }
        }
        let Some((cost, b, center)) = best else {
            continue;
        };
        let free = cost.overlaps == 0 && cost.crossings == 0;
        if !free && crowding == Crowding::Thin {
            continue;
        }
        let near = nearest_on_box(b, r.anchor);
        let leader = (distance(near, r.anchor) > LEADER_FROM_PX).then_some((r.anchor, near));
        placed.push(Placement {
            request: i,
            center,
            bounds: b,
            leader,
        });
    }
    placed
}

/// How bad a position is: overlaps first, then lines crossed, then distance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Cost {
    overlaps: usize,
    crossings: usize,
    ring: usize,
}

impl Cost {
    fn better_than(&self, other: &Cost) -> bool {
        (self.overlaps, self.crossings, self.ring) < (other.overlaps, other.crossings, other.ring)
    }
}

/// The label's centre and box `distance` px from the anchor, `turn_deg` away from
/// its heading (straight down the page when it has none).
fn candidate(r: &Request, distance: f64, turn_deg: f64) -> (Px, PxBox) {
    let len = r.heading.0.hypot(r.heading.1);
    let base = if len > 1e-9 {
        r.heading.1.atan2(r.heading.0)
    } else {
        std::f64::consts::FRAC_PI_2
    };
    let a = base + turn_deg.to_radians();
    let (c, s) = (a.cos(), a.sin());
    // The box's half extent along the direction, so its edge is `distance` away.
    let (hw, hh) = (r.size.0 / 2.0, r.size.1 / 2.0);
    let reach = distance + (c.abs() * hw).max(s.abs() * hh).min(hw.hypot(hh));
    let center = (r.anchor.0 + c * reach, r.anchor.1 + s * reach);
    (
        center,
        (center.0 - hw, center.1 - hh, center.0 + hw, center.1 + hh),
    )
}

fn inside(b: PxBox, area: PxBox) -> bool {
    b.0 >= area.0 && b.1 >= area.1 && b.2 <= area.2 && b.3 <= area.3
}

/// Two boxes closer than the padding.
pub fn overlaps(a: PxBox, b: PxBox) -> bool {
    a.0 < b.2 + PAD_PX && b.0 < a.2 + PAD_PX && a.1 < b.3 + PAD_PX && b.1 < a.3 + PAD_PX
}

pub fn distance(a: Px, b: Px) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

/// The point of box `b` nearest to `p`.
pub fn nearest_on_box(b: PxBox, p: Px) -> Px {
    (p.0.clamp(b.0, b.2), p.1.clamp(b.1, b.3))
}

/// Distance from `p` to the segment `a`-`b`.
pub fn to_segment(p: Px, a: Px, b: Px) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    if len2 < 1e-12 {
        return distance(p, a);
    }
    let t = (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0);
    distance(p, (a.0 + t * dx, a.1 + t * dy))
}

/// Does the segment `a`-`b` pass through box `r`? (Liang-Barsky clipping.)
pub fn segment_hits_box(a: Px, b: Px, r: PxBox) -> bool {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    for (p, q) in [
        (-dx, a.0 - r.0),
        (dx, r.2 - a.0),
        (-dy, a.1 - r.1),
        (dy, r.3 - a.1),
    ] {
        if p.abs() < 1e-12 {
            if q < 0.0 {
                return false;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// Every line's segments, binned by the grid cells their bounding boxes touch.
struct SegmentGrid<'a> {
    lines: &'a [Vec<Px>],
    origin: Px,
    cols: usize,
    rows: usize,
    /// Per cell: (line, index of the segment's first point).
    cells: Vec<Vec<(usize, usize)>>,
}

impl<'a> SegmentGrid<'a> {
    fn new(lines: &'a [Vec<Px>], area: PxBox) -> SegmentGrid<'a> {
        let cols = (((area.2 - area.0) / CELL_PX).ceil() as usize).max(1);
        let rows = (((area.3 - area.1) / CELL_PX).ceil() as usize).max(1);
        let mut grid = SegmentGrid {
            lines,
            origin: (area.0, area.1),
            cols,
            rows,
            cells: vec![Vec::new(); cols * rows],
        };
        for (l, pts) in lines.iter().enumerate() {
            for (s, w) in pts.windows(2).enumerate() {
                let b = (
                    w[0].0.min(w[1].0),
                    w[0].1.min(w[1].1),
                    w[0].0.max(w[1].0),
                    w[0].1.max(w[1].1),
                );
                for cell in grid.cells_of(b) {
                    grid.cells[cell].push((l, s));
                }
            }
        }
        grid
    }

    fn cells_of(&self, b: PxBox) -> impl Iterator<Item = usize> + use<> {
        let cell =
            |v: f64, o: f64, n: usize| (((v - o) / CELL_PX).floor().max(0.0) as usize).min(n - 1);
        let (c0, c1) = (
            cell(b.0, self.origin.0, self.cols),
            cell(b.2, self.origin.0, self.cols),
        );
        let (r0, r1) = (
            cell(b.1, self.origin.1, self.rows),
            cell(b.3, self.origin.1, self.rows),
        );
        let cols = self.cols;
        (r0..=r1).flat_map(move |r| (c0..=c1).map(move |c| r * cols + c))
    }

    /// How many lines pass through box `b`; the label's own line may touch it only
    /// at its anchor (the end it labels).
    fn crossings(&self, b: PxBox, own: usize, anchor: Px) -> usize {
        let mut hit: Vec<usize> = Vec::new();
        for cell in self.cells_of(b) {
            for &(l, s) in &self.cells[cell] {
                if hit.contains(&l) {
                    continue;
                }
                let (p, q) = (self.lines[l][s], self.lines[l][s + 1]);
                if !segment_hits_box(p, q, b) {
                    continue;
                }
                let touches_own_end = l == own
                    && to_segment(anchor, p, q) < 1.0
                    && !segment_hits_box(p, q, shrunk(b, 1.5));
                if !touches_own_end {
                    hit.push(l);
                }
            }
        }
        hit.len()
    }
}

fn shrunk(b: PxBox, by: f64) -> PxBox {
    (b.0 + by, b.1 + by, b.2 - by, b.3 - by)
}

#[cfg(test)]
mod tests {
    use super::*;

    const AREA: PxBox = (0.0, 0.0, 400.0, 300.0);

    fn req(anchor: Px, heading: Px, line: usize) -> Request {
        Request {
            size: (20.0, 16.0),
            anchor,
            heading,
            line,
        }
    }

    #[test]
    fn a_lone_label_sits_beyond_its_line_end_without_a_leader() {
        // A line going down-right, ending at (100, 100).
        let lines = vec![vec![(50.0, 50.0), (100.0, 100.0)]];
        let p = place(
            &[req((100.0, 100.0), (1.0, 1.0), 0)],
            &lines,
            &[],
            AREA,
            Crowding::PlaceAll,
        );
        assert_eq!(p.len(), 1);
        let c = p[0].center;
        assert!(c.0 > 100.0 && c.1 > 100.0, "{c:?}");
        assert!(p[0].leader.is_none());
        let near = nearest_on_box(p[0].bounds, (100.0, 100.0));
        assert!(distance(near, (100.0, 100.0)) <= LEADER_FROM_PX);
    }

    #[test]
    fn crowded_ends_spread_out_with_leaders_and_never_overlap() {
        // Twenty lines ending 3 px apart along the bottom, all going down.
        let lines: Vec<Vec<Px>> = (0..20)
            .map(|i| {
                vec![
                    (100.0 + 3.0 * i as f64, 100.0),
                    (100.0 + 3.0 * i as f64, 200.0),
                ]
            })
            .collect();
        let reqs: Vec<Request> = (0..20)
            .map(|i| req((100.0 + 3.0 * i as f64, 200.0), (0.0, 1.0), i))
            .collect();
        let p = place(&reqs, &lines, &[], AREA, Crowding::PlaceAll);
        assert_eq!(p.len(), 20);
        for (i, a) in p.iter().enumerate() {
            assert!(inside(a.bounds, AREA));
            for b in &p[i + 1..] {
                assert!(!overlaps(a.bounds, b.bounds), "{a:?} {b:?}");
            }
            // A moved label has a leader from its anchor to its box.
            let anchor = reqs[a.request].anchor;
            let near = nearest_on_box(a.bounds, anchor);
            match a.leader {
                Some((from, to)) => {
                    assert_eq!(from, anchor);
                    assert!(distance(to, near) < 1e-9);
                }
                None => assert!(distance(near, anchor) <= LEADER_FROM_PX),
            }
            // No label sits on another line.
            for (l, line) in lines.iter().enumerate() {
                if l != a.request {
                    assert!(
                        !segment_hits_box(line[0], line[1], a.bounds),
                        "{a:?} on line {l}"
                    );
                }
            }
        }
        assert!(p.iter().any(|a| a.leader.is_some()));
    }

    #[test]
    fn thinning_leaves_out_what_does_not_fit_near() {
        let lines: Vec<Vec<Px>> = (0..60)
            .map(|i| vec![(100.0 + i as f64, 100.0), (100.0 + i as f64, 200.0)])
            .collect();
        let reqs: Vec<Request> = (0..60)
            .map(|i| req((100.0 + i as f64, 200.0), (0.0, 1.0), i))
            .collect();
        let all = place(&reqs, &lines, &[], AREA, Crowding::PlaceAll);
        let thin = place(&reqs, &lines, &[], AREA, Crowding::Thin);
        assert_eq!(all.len(), 60);
        assert!(!thin.is_empty() && thin.len() < 60, "{}", thin.len());
        for (i, a) in thin.iter().enumerate() {
            for b in &thin[i + 1..] {
                assert!(!overlaps(a.bounds, b.bounds));
            }
        }
    }

    #[test]
    fn labels_keep_off_blocked_boxes() {
        // A line ending just above a strip across the plot: the label goes above it.
        let lines = vec![vec![(100.0, 50.0), (100.0, 190.0)]];
        let strip = (0.0, 192.0, 400.0, 208.0);
        let p = place(
            &[req((100.0, 190.0), (0.0, 1.0), 0)],
            &lines,
            &[strip],
            AREA,
            Crowding::PlaceAll,
        );
        assert!(!overlaps(p[0].bounds, strip), "{p:?}");
        let free = place(
            &[req((100.0, 190.0), (0.0, 1.0), 0)],
            &lines,
            &[],
            AREA,
            Crowding::PlaceAll,
        );
        assert!(
            overlaps(free[0].bounds, strip),
            "the strip is what moved it: {free:?}"
        );
    }

    #[test]
    fn labels_stay_inside_the_plot() {
        // An end in the bottom-right corner, heading out of the plot.
        let lines = vec![vec![(300.0, 200.0), (399.0, 299.0)]];
        let p = place(
            &[req((399.0, 299.0), (1.0, 1.0), 0)],
            &lines,
            &[],
            AREA,
            Crowding::PlaceAll,
        );
        assert_eq!(p.len(), 1);
        assert!(inside(p[0].bounds, AREA), "{p:?}");
    }

    #[test]
    fn geometry() {
        assert!(segment_hits_box(
            (0.0, 0.0),
            (10.0, 10.0),
            (4.0, 4.0, 6.0, 6.0)
        ));
        assert!(!segment_hits_box(
            (0.0, 0.0),
            (10.0, 0.0),
            (4.0, 1.0, 6.0, 6.0)
        ));
        assert!(segment_hits_box(
            (5.0, -5.0),
            (5.0, 5.0),
            (4.0, 1.0, 6.0, 6.0)
        ));
        assert!((to_segment((5.0, 3.0), (0.0, 0.0), (10.0, 0.0)) - 3.0).abs() < 1e-12);
        assert!((to_segment((13.0, 4.0), (0.0, 0.0), (10.0, 0.0)) - 5.0).abs() < 1e-12);
        assert_eq!(nearest_on_box((0.0, 0.0, 2.0, 2.0), (5.0, 1.0)), (2.0, 1.0));
    }
}
