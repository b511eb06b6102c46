//! An independent containment check: the track as the region between its
//! two edge polygons, and the distance of a path's points to the nearer edge
//! by brute force over every edge segment. It shares nothing with the offset
//! frame's bounds, so it can check them.
//!
//! On a track whose center line crosses itself (a figure-eight with a
//! bridge) the edge polygons cross too, and a point near the crossing is
//! near the other level's edges: [`TrackRegion::min_edge_distance_along`]
//! measures each point of a path against its own section only (the edges
//! within a few track widths of arc length of where the point is on the
//! center line, followed by brute force along the path).

use crate::geometry::{Point, Spline2};
use crate::track::{Track, SECTION_WIDTHS};

/// The area between a track's left and right edge polygons.
#[derive(Clone, Debug)]
pub struct TrackRegion {
    left: EdgeLoop,
    right: EdgeLoop,
    /// Where the edge points are along the track, for a region of a track.
    sections: Option<Sections>,
}

/// The arc length along a track's center line of every edge point of a
/// [`TrackRegion`], and how far along the line a point's section reaches.
#[derive(Clone, Debug)]
struct Sections {
    center: Vec<Point>,
    /// Arc length (chord length) of every center point, then the length.
    knots: Vec<f64>,
    /// Arc length of every left edge point beside the center line.
    left: Vec<f64>,
    /// Arc length of every right edge point beside the center line.
    right: Vec<f64>,
    /// Half the length of a section (m).
    reach: f64,
}

/// Squared distance from p to the segment a-b: a brute-force scan takes the
/// smallest of these and one root at the end (a root, or `hypot`, per
/// segment made the check of a 8000-point line against a circuit's refined
/// edges cost minutes).
fn segment_distance2(p: Point, a: Point, b: Point) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let (px, py) = (p[0] - a[0], p[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        ((px * dx + py * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (ex, ey) = (px - t * dx, py - t * dy);
    ex * ex + ey * ey
}

/// Whether p is inside the closed polygon (even-odd rule).
fn inside_polygon(poly: &[Point], p: Point) -> bool {
    let Some(&last) = poly.last() else {
        return false;
    };
    let mut inside = false;
    let mut a = last;
    for &b in poly {
        if crosses_to_the_right(a, b, p) {
            inside = !inside;
        }
        a = b;
    }
    inside
}

/// Whether the ray from p towards +x crosses the segment a-b (the even-odd
/// rule's test of one segment).
fn crosses_to_the_right(a: Point, b: Point, p: Point) -> bool {
    (a[1] > p[1]) != (b[1] > p[1]) && p[0] < a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0])
}

/// Segments of an [`EdgeLoop`] a bounding box covers.
const CHUNK: usize = 32;

/// A closed edge polyline with the bounding box of every run of [`CHUNK`]
/// segments: a scan over all segments that skips a run only where its box
/// shows that no segment of it can matter (farther than the nearest found,
/// or not crossed by the ray), so every answer is the full scan's.
#[derive(Clone, Debug)]
struct EdgeLoop {
    points: Vec<Point>,
    /// Per run: the box's lower and upper corners.
    boxes: Vec<(Point, Point)>,
}

impl EdgeLoop {
    fn new(points: Vec<Point>) -> EdgeLoop {
        let mut edge = EdgeLoop {
            points,
            boxes: Vec::new(),
        };
        edge.boxes = (0..edge.points.len().div_ceil(CHUNK))
            .map(|c| {
                let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
                for i in edge.run(c) {
                    let (a, b) = edge.segment(i);
                    for q in [a, b] {
                        lo = [lo[0].min(q[0]), lo[1].min(q[1])];
                        hi = [hi[0].max(q[0]), hi[1].max(q[1])];
                    }
                }
                (lo, hi)
            })
            .collect();
        edge
    }

    /// Segment i: from point i to the next (the last back to the first).
    fn segment(&self, i: usize) -> (Point, Point) {
        let n = self.points.len();
        (self.points[i], self.points[(i + 1) % n])
    }

    /// The segments of run c.
    fn run(&self, c: usize) -> std::ops::Range<usize> {
        c * CHUNK..((c + 1) * CHUNK).min(self.points.len())
    }

    /// Smallest distance from p to the loop.
    fn distance(&self, p: Point) -> f64 {
        let mut best = f64::INFINITY;
        for (c, &(lo, hi)) in self.boxes.iter().enumerate() {
            let dx = (lo[0] - p[0]).max(p[0] - hi[0]).max(0.0);
            let dy = (lo[1] - p[1]).max(p[1] - hi[1]).max(0.0);
            if dx * dx + dy * dy >= best {
                continue;
            }
            for i in self.run(c) {
                let (a, b) = self.segment(i);
                best = best.min(segment_distance2(p, a, b));
            }
        }
        best.sqrt()
    }

    /// Whether p is inside the loop (even-odd rule, as [`inside_polygon`]).
    fn contains(&self, p: Point) -> bool {
        let mut inside = false;
        for (c, &(lo, hi)) in self.boxes.iter().enumerate() {
            if p[1] < lo[1] || p[1] > hi[1] || p[0] > hi[0] {
                continue;
            }
            for i in self.run(c) {
                let (a, b) = self.segment(i);
                if crosses_to_the_right(a, b, p) {
                    inside = !inside;
                }
            }
        }
        inside
    }
}

impl TrackRegion {
    /// The region between two closed edge polylines.
    pub fn new(left: &[Point], right: &[Point]) -> TrackRegion {
        TrackRegion {
            left: EdgeLoop::new(left.to_vec()),
            right: EdgeLoop::new(right.to_vec()),
            sections: None,
        }
    }

    /// The region between two closed edges given by points, each refined by
    /// a periodic chord-length spline to `refine` points per given point (a
    /// polygon through sparse edge points cuts the outside of every bend).
    pub fn from_edge_points(left: &[Point], right: &[Point], refine: usize) -> TrackRegion {
        let dense = |pts: &[Point]| -> Vec<Point> {
            Spline2::periodic(pts)
                .resample_closed(pts.len() * refine.max(1))
                .iter()
                .map(|p| p.pos)
                .collect()
        };
        TrackRegion::new(&dense(left), &dense(right))
    }

    /// The region of a track file: each center point plus or minus its
    /// widths along the normal of the periodic spline through the center
    /// line, the edges refined as in [`TrackRegion::from_edge_points`]
    /// (`refine` 1: the polygons through the edge points alone). It shares
    /// nothing with the offset frame.
    pub fn of_track(track: &Track, refine: usize) -> TrackRegion {
        let sp = Spline2::periodic(&track.center_line);
        let n = track.center_line.len();
        let (mut left, mut right, mut s) = (Vec::new(), Vec::new(), 0.0);
        for i in 0..n {
            let d = sp.eval(s).d1;
            let len = d[0].hypot(d[1]);
            let nv = [-d[1] / len, d[0] / len];
            let c = track.center_line[i];
            let (wl, wr) = (track.width_left[i], track.width_right[i]);
            left.push([c[0] + wl * nv[0], c[1] + wl * nv[1]]);
            right.push([c[0] - wr * nv[0], c[1] - wr * nv[1]]);
            let next = track.center_line[(i + 1) % n];
            s += (next[0] - c[0]).hypot(next[1] - c[1]);
        }
        let mut knots = chord_knots(&track.center_line);
        let (mut region, left_st, right_st) = if refine > 1 {
            // Where every refined point lies between the edge points, which
            // sit beside the center points.
            let stations = |pts: &[Point]| -> Vec<f64> {
                Spline2::periodic(pts)
                    .resample_closed_knots(pts.len() * refine)
                    .iter()
                    .map(|&(k, f)| knots[k] + f * (knots[k + 1] - knots[k]))
                    .collect()
            };
            let (l, r) = (stations(&left), stations(&right));
            (TrackRegion::from_edge_points(&left, &right, refine), l, r)
        } else {
            let st = knots[..n].to_vec();
            (TrackRegion::new(&left, &right), st.clone(), st)
        };
        let widest = (0..n)
            .map(|i| track.width_left[i] + track.width_right[i])
            .fold(0.0, f64::max);
        let longest = knots.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
        knots.shrink_to_fit();
        region.sections = Some(Sections {
            center: track.center_line.clone(),
            knots,
            left: left_st,
            right: right_st,
            reach: SECTION_WIDTHS * widest + longest,
        });
        region
    }

    /// Signed distance of p to the nearer edge (m): positive inside the
    /// track (inside exactly one of the two edge polygons), negative outside.
    pub fn signed_distance(&self, p: Point) -> f64 {
        let d = self.left.distance(p).min(self.right.distance(p));
        if self.left.contains(p) != self.right.contains(p) {
            d
        } else {
            -d
        }
    }

    /// The smallest signed distance over a path's points (m).
    pub fn min_edge_distance(&self, path: &[Point]) -> f64 {
        path.iter()
            .map(|&p| self.signed_distance(p))
            .fold(f64::INFINITY, f64::min)
    }

    /// The smallest signed distance over the points of a path that runs
    /// along the track in race order (m), each point measured against its
    /// own section of the track ([`TrackRegion::section_distance`]): on a
    /// track that crosses itself, the level the path is on. A region not
    /// made by [`TrackRegion::of_track`] knows no sections: the same as
    /// [`TrackRegion::min_edge_distance`].
    pub fn min_edge_distance_along(&self, path: &[Point]) -> f64 {
        let Some(sections) = &self.sections else {
            return self.min_edge_distance(path);
        };
        sections
            .follow(path)
            .iter()
            .zip(path)
            .map(|(&s, &p)| self.section_distance(p, s))
            .fold(f64::INFINITY, f64::min)
    }

    /// Signed distance of p to the nearer edge of the section of the track
    /// around arc length s of its center line (m): positive inside the
    /// polygon of that section (its left edge points in order, then its
    /// right edge points back), negative outside. Without sections, the
    /// distance to the whole edges ([`TrackRegion::signed_distance`]).
    pub fn section_distance(&self, p: Point, s: f64) -> f64 {
        let Some(sections) = &self.sections else {
            return self.signed_distance(p);
        };
        let left: Vec<Point> = sections
            .within(&sections.left, s)
            .map(|j| self.left.points[j])
            .collect();
        let right: Vec<Point> = sections
            .within(&sections.right, s)
            .map(|j| self.right.points[j])
            .collect();
        let open_distance = |pts: &[Point]| {
            pts.windows(2)
                .map(|w| segment_distance2(p, w[0], w[1]))
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        };
        let d = open_distance(&left).min(open_distance(&right));
        let polygon: Vec<Point> = left.iter().chain(right.iter().rev()).copied().collect();
        if inside_polygon(&polygon, p) {
            d
        } else {
            -d
        }
    }
}

/// Cumulative chord lengths of a closed polygon, the closing one included.
fn chord_knots(points: &[Point]) -> Vec<f64> {
    let mut closed = points.to_vec();
    closed.push(points[0]);
    crate::geometry::chord_lengths(&closed)
}

impl Sections {
    /// The indices of the points whose arc length (`stations`, ascending)
    /// lies within `reach` of s along the closed center line, in order.
    fn within<'a>(&self, stations: &'a [f64], s: f64) -> impl Iterator<Item = usize> + 'a {
        let length = self.knots[self.knots.len() - 1];
        let m = stations.len();
        let (first, second) = if 2.0 * self.reach >= length {
            (0..m, 0..0)
        } else {
            let from = (s - self.reach).rem_euclid(length);
            let to = from + 2.0 * self.reach;
            let lo = stations.partition_point(|&t| t < from);
            if to <= length {
                (lo..stations.partition_point(|&t| t <= to), 0..0)
            } else {
                (lo..m, 0..stations.partition_point(|&t| t <= to - length))
            }
        };
        first.chain(second)
    }

    /// The arc length along the center line of every point of a path that
    /// runs along it, by brute force: each point's nearest center segment
    /// among those within `reach` (plus the step) of the previous point's,
    /// the first point's the nearest running within 25 degrees of the
    /// path's direction (else the nearest).
    fn follow(&self, path: &[Point]) -> Vec<f64> {
        let n = self.center.len();
        let length = self.knots[n];
        let nearest = |p: Point, admit: &dyn Fn(usize) -> bool| -> Option<f64> {
            let mut best: Option<(f64, f64)> = None;
            for i in (0..n).filter(|&i| admit(i)) {
                let (a, b) = (self.center[i], self.center[(i + 1) % n]);
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let len2 = dx * dx + dy * dy;
                let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0);
                let d = (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy);
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, self.knots[i] + t * (self.knots[i + 1] - self.knots[i])));
                }
            }
            best.map(|b| b.1)
        };
        let mut out: Vec<f64> = Vec::with_capacity(path.len());
        for (k, &p) in path.iter().enumerate() {
            let s = match out.last() {
                None => {
                    let dir = path
                        .get(1)
                        .map_or([0.0, 0.0], |q| [q[0] - p[0], q[1] - p[1]]);
                    let follows = |i: usize| {
                        let (a, b) = (self.center[i], self.center[(i + 1) % n]);
                        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                        dx * dir[0] + dy * dir[1] >= 0.906 * dx.hypot(dy) * dir[0].hypot(dir[1])
                    };
                    nearest(p, &|i| follows(i) && dir != [0.0, 0.0])
                        .or_else(|| nearest(p, &|_| true))
                        .expect("a center line has segments")
                }
                Some(&last) => {
                    let q = path[k - 1];
                    let reach = self.reach + (p[0] - q[0]).hypot(p[1] - q[1]);
                    let close = |t: f64| {
                        let d = (t - last).rem_euclid(length);
                        d.min(length - d) <= reach
                    };
                    nearest(p, &|i| close(self.knots[i]) || close(self.knots[i + 1]))
                        .unwrap_or(last)
                }
            };
            out.push(s);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn circle(r: f64, n: usize) -> Vec<Point> {
        (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                [r * a.cos(), r * a.sin()]
            })
            .collect()
    }

    #[test]
    fn the_boxed_scan_answers_as_the_full_scan_over_every_segment() {
        // A wavy closed loop of 1000 segments (runs of CHUNK with boxes that
        // overlap and nest) and points inside, outside and on its vertices'
        // rows: distance and inside-ness against a plain scan of every
        // segment.
        use rand::{Rng, SeedableRng};
        let n = 1000;
        let points: Vec<Point> = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                let r = 50.0 + 8.0 * (7.0 * a).sin() + 3.0 * (31.0 * a).cos();
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        let edge = EdgeLoop::new(points.clone());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut probes: Vec<Point> = (0..2000)
            .map(|_| [rng.random_range(-70.0..70.0), rng.random_range(-70.0..70.0)])
            .collect();
        probes.extend(points.iter().step_by(37).map(|q| [q[0] - 0.5, q[1]]));
        let (mut inside, mut outside) = (0, 0);
        for p in probes {
            let full = (0..n)
                .map(|i| segment_distance2(p, points[i], points[(i + 1) % n]))
                .fold(f64::INFINITY, f64::min)
                .sqrt();
            assert_eq!(edge.distance(p), full, "{p:?}");
            let is_in = inside_polygon(&points, p);
            assert_eq!(edge.contains(p), is_in, "{p:?}");
            if is_in {
                inside += 1;
            } else {
                outside += 1;
            }
        }
        assert!(inside > 500 && outside > 500, "{inside} / {outside}");
    }

    #[test]
    fn annulus_distances_are_positive_between_the_rings_and_negative_outside() {
        let region = TrackRegion::new(&circle(12.0, 2000), &circle(8.0, 2000));
        assert!((region.signed_distance([10.0, 0.0]) - 2.0).abs() < 1e-3);
        assert!((region.signed_distance([0.0, 11.5]) - 0.5).abs() < 1e-3);
        assert!((region.signed_distance([0.0, 13.0]) + 1.0).abs() < 1e-3);
        assert!((region.signed_distance([5.0, 0.0]) + 3.0).abs() < 1e-3);
    }

    #[test]
    fn along_its_sections_a_figure_eights_center_line_is_half_a_width_inside() {
        // The center line of a figure-eight, whose half widths are 4 m at
        // the least: at the crossing it runs through the other level's
        // edges, which the whole-edge check counts and the check along the
        // sections does not.
        let track =
            Track::from_json_str(include_str!("../../tests/data/figure_eight.json")).unwrap();
        let half = (0..track.center_line.len())
            .map(|i| track.width_left[i].min(track.width_right[i]))
            .fold(f64::INFINITY, f64::min);
        for refine in [1, 8] {
            let region = TrackRegion::of_track(&track, refine);
            let along = region.min_edge_distance_along(&track.center_line);
            assert!((along - half).abs() < 0.05, "{along} m against {half} m");
            assert!(region.min_edge_distance(&track.center_line) < 0.0);
        }
    }
}
