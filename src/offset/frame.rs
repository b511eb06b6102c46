//! The reference frame of offset lines: a smooth closed reference curve c(s)
//! through the center line, parameterised by arc length, with its unit left
//! normal n(s), its curvature and the distances w_left(s), w_right(s) from it
//! to the track's edges.
//!
//! The edges are those of the track as given: center point plus or minus its
//! width along the normal of the spline through the raw center line. A noisy
//! center line (OpenStreetMap, a SLAM map) is smoothed lightly before the
//! reference spline is fitted, and the widths are re-measured from the
//! smoothed curve to the same edge points, so the edges stay where they are.

use crate::geometry::{Point, Polyline, SegmentGrid, Spline2};
use crate::track::{Track, SECTION_WIDTHS};
use std::ops::Range;

/// Control spacing of the least-squares B-spline that smooths a center
/// line, in mean track widths: kinks of a few metres go, bends stay.
const SMOOTHING_SPACING_WIDTHS: f64 = 1.0;
/// Weight of the second differences of the smoothing spline's control
/// points against the fit to the center points.
const SMOOTHING_PENALTY: f64 = 0.05;

/// Fewest center points per control point of the smoothing spline: a
/// center line given by sparser points (20-100 m apart on a 10 m wide
/// track) has no kinks finer than a width to smooth, and a spline with
/// controls a width apart cannot follow its corners (on such a track the
/// smoothed line left the edges by up to 87 % of the half width at its
/// points, farther between them). The built-in circuits have 1.8 to 14.
const MIN_POINTS_PER_CONTROL: f64 = 1.5;
/// Largest shift of a center point by the smoothing, as a share of the
/// narrower of its two widths (0.50 on ETHZ, 0.27 at most on the full-size
/// circuits): where it moves farther, the center line is not smoothed.
const MAX_SMOOTHING_SHIFT: f64 = 0.75;

/// Reach of the finer grid of a rebase's edge segments over the distance
/// within which its answers are taken: a margin far above the rounding of
/// the distances, so that a crossing that close is listed for certain.
const CLOSE_MARGIN: f64 = 1.01;

/// Largest spacing of the knots of a rebased frame, in mean track widths.
const KNOT_SPACING_WIDTHS: f64 = 0.02;

/// The reference curve of a track with its edges and widths.
#[derive(Clone, Debug)]
pub struct ReferenceFrame {
    spline: Spline2,
    /// The unit normals at the knots, interpolated by a periodic cubic
    /// spline in arc length: a normal field with a continuous second
    /// derivative. (The reference spline's own normal has a second
    /// derivative that jumps at every knot, and so would the curvature of
    /// every offset line: thousands of small steps that the lap time
    /// resolves only on grids far finer than the knots.)
    normals: Spline2,
    /// Arc length of every reference knot (one per center point), then the length.
    knots: Vec<f64>,
    /// The reference points at the knots.
    center: Vec<Point>,
    width_left: Vec<f64>,
    width_right: Vec<f64>,
    left_edge: Vec<Point>,
    right_edge: Vec<Point>,
}

/// A point of the reference curve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FramePoint {
    /// Position (m).
    pub pos: Point,
    /// Unit tangent in the race direction.
    pub tangent: Point,
    /// Unit normal to the left: at the knots the reference's own, between
    /// them the frame's smooth normal field (so not exactly square to
    /// `tangent` there).
    pub normal: Point,
    /// Signed curvature (1/m, positive turning left).
    pub curvature: f64,
}

/// Unit left normal of a spline at arc length s.
fn left_normal(spline: &Spline2, s: f64) -> Point {
    let d = spline.eval(s).d1;
    let len = d[0].hypot(d[1]);
    [-d[1] / len, d[0] / len]
}

impl ReferenceFrame {
    /// The frame of `track`, with light smoothing of its center line when
    /// `smooth` is set.
    pub fn new(track: &Track, smooth: bool) -> ReferenceFrame {
        let raw = &track.center_line;
        let n = raw.len();
        let raw_spline = Spline2::periodic(raw);
        let raw_knots = knots_of(raw);
        let mut left_edge = Vec::with_capacity(n);
        let mut right_edge = Vec::with_capacity(n);
        for i in 0..n {
            let nv = left_normal(&raw_spline, raw_knots[i]);
            let (wl, wr) = (track.width_left[i], track.width_right[i]);
            left_edge.push([raw[i][0] + wl * nv[0], raw[i][1] + wl * nv[1]]);
            right_edge.push([raw[i][0] - wr * nv[0], raw[i][1] - wr * nv[1]]);
        }
        let frame = ReferenceFrame::from_edges(raw, left_edge, right_edge);
        if smooth {
            let spacing = SMOOTHING_SPACING_WIDTHS * frame.mean_width();
            let smooth_center = smoothed(raw, spacing)
                .filter(|c| {
                    (0..n).all(|i| {
                        let shift = (c[i][0] - raw[i][0]).hypot(c[i][1] - raw[i][1]);
                        shift <= MAX_SMOOTHING_SHIFT * track.width_left[i].min(track.width_right[i])
                    })
                })
                .unwrap_or_else(|| raw.to_vec());
            // Rebased in either case, so that the widths are measured at
            // knots close enough for the curved edges.
            frame.rebase(&smooth_center)
        } else {
            frame
        }
    }

    /// The frame of a closed center line given by points and, for each, the
    /// point of the left and of the right edge beside it.
    pub fn from_edges(
        raw: &[Point],
        left_edge: Vec<Point>,
        right_edge: Vec<Point>,
    ) -> ReferenceFrame {
        let n = raw.len();
        let spline = Spline2::periodic(raw);
        let knots = knots_of(raw);
        let knot_normals: Vec<Point> = (0..n).map(|i| left_normal(&spline, knots[i])).collect();
        let mut width_left = Vec::with_capacity(n);
        let mut width_right = Vec::with_capacity(n);
        for i in 0..n {
            let (nv, c) = (knot_normals[i], raw[i]);
            let along = |e: Point| (e[0] - c[0]) * nv[0] + (e[1] - c[1]) * nv[1];
            width_left.push(along(left_edge[i]));
            width_right.push(-along(right_edge[i]));
        }
        let normals = Spline2::periodic_at(&knot_normals, &knots);
        ReferenceFrame {
            spline,
            normals,
            knots,
            center: raw.to_vec(),
            width_left,
            width_right,
            left_edge,
            right_edge,
        }
    }

    /// A frame on a new closed reference line (for example the
    /// minimum-curvature line) with the same edges: each point's widths are
    /// where its normal meets this frame's edges, the edges of its own
    /// section: the new line's points are followed along this frame's
    /// reference ([`SegmentGrid::project_along`]), and only the edges within
    /// a few track widths of arc length of where a point is count, never
    /// those of a part of the track that passes over or under it.
    pub fn rebase(&self, center: &[Point]) -> ReferenceFrame {
        self.rebase_scanning(center, true)
    }

    /// [`ReferenceFrame::rebase`]; where `windowed` is set, each point's
    /// edges are looked for only among the edge segments whose arc lengths
    /// are near its own, and first in a finer grid (the same edges, found
    /// faster), else among all segments in the one grid, then all.
    fn rebase_scanning(&self, center: &[Point], windowed: bool) -> ReferenceFrame {
        // The refined edges, with the arc length on this frame's reference
        // of every point (where it lies between the edge points, which sit
        // beside the knots).
        let refine = |pts: &[Point]| -> (Vec<Point>, Vec<f64>) {
            let spline = Spline2::periodic(pts);
            let count = 8 * pts.len();
            let points = spline
                .resample_closed(count)
                .iter()
                .map(|p| p.pos)
                .collect();
            let stations = spline
                .resample_closed_knots(count)
                .iter()
                .map(|&(k, f)| self.knots[k] + f * (self.knots[k + 1] - self.knots[k]))
                .collect();
            (points, stations)
        };
        let ((left, left_st), (right, right_st)) =
            (refine(&self.left_edge), refine(&self.right_edge));
        // The widths are linear between the knots, and an edge that bends
        // between them leaves less room than they say (the sagitta, c^2 / 8R:
        // 5 cm at 2 m knots on a 10 m radius; Norisring's default line, at
        // margin 0, was 11 cm outside the file's edges with the line's own
        // 2 m knots, 2 cm with knots 0.05 widths apart): knots at most
        // KNOT_SPACING_WIDTHS track widths apart.
        let length = knots_of(center)[center.len()];
        let wanted = (length / (KNOT_SPACING_WIDTHS * self.mean_width())).ceil() as usize;
        let dense: Vec<Point>;
        let center = if wanted > center.len() {
            dense = Spline2::periodic(center)
                .resample_closed(wanted)
                .iter()
                .map(|p| p.pos)
                .collect();
            &dense[..]
        } else {
            center
        };
        let spline = Spline2::periodic(center);
        let knots = knots_of(center);
        // The normals meet the edges within about a track width: look there
        // first, in a grid of the edges' segments (each rebase on thousands
        // of points against tens of thousands of edge segments), and scan
        // every segment only where nothing is that close.
        let widest = (0..self.width_left.len())
            .map(|i| self.width_left[i] + self.width_right[i])
            .fold(0.0, f64::max);
        let reach = 2.0 * widest + 1.0;
        // Most crossings are within the widest width (from a point inside
        // the track): a finer grid for those first, whose answer is the
        // coarse grid's wherever it has one (a segment that close is listed
        // in both), and the coarse one where it has none.
        let close = widest;
        let index = |points: Vec<Point>, stations: Vec<f64>| {
            let line = Polyline::new(&points);
            EdgeIndex {
                grid: SegmentGrid::new(&line, reach),
                close: windowed.then(|| SegmentGrid::new(&line, CLOSE_MARGIN * close)),
                sorted: windowed && stations.is_sorted(),
                stations,
            }
        };
        let (left, right) = (index(left, left_st), index(right, right_st));
        // Where each new point is on this frame's reference, and the arc
        // length to either side whose edges are its section's.
        let longest = self
            .knots
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(0.0, f64::max);
        let section = SECTION_WIDTHS * widest + longest;
        let reference = SegmentGrid::new(&Polyline::new(&self.center), reach);
        let stations: Vec<f64> = reference
            .project_along(center, section)
            .iter()
            .map(|p| reference.station(p))
            .collect();
        let lap = self.length();
        let mut left_edge = Vec::with_capacity(center.len());
        let mut right_edge = Vec::with_capacity(center.len());
        for (i, &p) in center.iter().enumerate() {
            let nv = left_normal(&spline, knots[i]);
            let own = |st: f64| {
                let d = if windowed {
                    rem_euclid(st - stations[i], lap)
                } else {
                    (st - stations[i]).rem_euclid(lap)
                };
                d.min(lap - d) <= 2.0 * section
            };
            let hit = |edge: &EdgeIndex, sign: f64| -> Point {
                let dir = [sign * nv[0], sign * nv[1]];
                let (st, poly) = (&edge.stations, edge.grid.line().points());
                let m = poly.len();
                let keep = |j: usize| own(st[j]) || own(st[(j + 1) % m]);
                // Only the segments near the point's station can be kept.
                let window = if edge.sorted {
                    own_window(st, stations[i], lap, 2.0 * section)
                } else {
                    every_segment(m)
                };
                let back = [-dir[0], -dir[1]];
                let t = (edge.close.as_ref())
                    .and_then(|g| ray_hit_near(g, p, dir, close, &window, &keep))
                    .or_else(|| ray_hit_near(&edge.grid, p, dir, reach, &window, &keep))
                    .or_else(|| ray_hit(poly, p, dir, &window, &keep))
                    // No crossing ahead: the point is beyond that edge,
                    // which the normal meets behind it (a negative width).
                    .or_else(|| ray_hit(poly, p, back, &window, &keep).map(|t| -t))
                    .unwrap_or_else(|| {
                        // No crossing at all: the nearest edge point.
                        window
                            .iter()
                            .flat_map(|r| r.clone())
                            .filter(|&j| keep(j))
                            .map(|j| (poly[j][0] - p[0]).hypot(poly[j][1] - p[1]))
                            .fold(f64::INFINITY, f64::min)
                    });
                [p[0] + t * dir[0], p[1] + t * dir[1]]
            };
            left_edge.push(hit(&left, 1.0));
            right_edge.push(hit(&right, -1.0));
        }
        ReferenceFrame::from_edges(center, left_edge, right_edge)
    }

    /// The same reference with the arc length counted from s0 of this frame
    /// (a standing course starts at its start line), on the edges of
    /// `base`, the frame this one was rebased from (or itself): rebased
    /// from this one, the edges would move by the re-sampling of its edge
    /// points.
    pub fn starting_at(&self, s0: f64, base: &ReferenceFrame) -> ReferenceFrame {
        let n = self.knots.len() - 1;
        let step = self.length() / n as f64;
        let points: Vec<Point> = (0..n).map(|i| self.at(s0 + i as f64 * step).pos).collect();
        base.rebase(&points)
    }

    /// Where p lies in the frame: the arc length s within `reach` of
    /// `around` whose normal line passes through p (the one nearest
    /// `around` where several do), and p's offset d along that normal.
    /// Arc lengths are not wrapped (s may leave [0, length]).
    pub fn locate(&self, p: Point, around: f64, reach: f64) -> (f64, f64) {
        // Signed distance of p ahead of the normal line at s.
        let ahead = |s: f64| {
            let f = self.at(s);
            let (dx, dy) = (p[0] - f.pos[0], p[1] - f.pos[1]);
            f.normal[1] * dx - f.normal[0] * dy
        };
        let step = self.mean_width() / 20.0;
        let steps = (reach / step).ceil() as i64;
        // The nearest bracket of a crossing, searched outwards from `around`.
        let bracket = (0..steps).find_map(|k| {
            [around + k as f64 * step, around - (k + 1) as f64 * step]
                .into_iter()
                .find(|&a| ahead(a) >= 0.0 && ahead(a + step) <= 0.0)
        });
        let s = match bracket {
            Some(mut lo) => {
                let mut hi = lo + step;
                for _ in 0..40 {
                    let mid = 0.5 * (lo + hi);
                    if ahead(mid) >= 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                0.5 * (lo + hi)
            }
            None => around,
        };
        let f = self.at(s);
        let d = (p[0] - f.pos[0]) * f.normal[0] + (p[1] - f.pos[1]) * f.normal[1];
        (s, d)
    }

    /// Mean track width (m).
    pub fn mean_width(&self) -> f64 {
        let n = self.width_left.len();
        (self.width_left.iter().sum::<f64>() + self.width_right.iter().sum::<f64>()) / n as f64
    }

    /// Length of the closed reference curve (m).
    pub fn length(&self) -> f64 {
        self.spline.length()
    }

    /// The reference point at arc length s (taken modulo the length).
    pub fn at(&self, s: f64) -> FramePoint {
        let sp = self.spline.eval(s);
        let len = sp.d1[0].hypot(sp.d1[1]);
        let tangent = [sp.d1[0] / len, sp.d1[1] / len];
        let nv = self.normals.eval(s).pos;
        let nlen = nv[0].hypot(nv[1]);
        FramePoint {
            pos: sp.pos,
            tangent,
            normal: [nv[0] / nlen, nv[1] / nlen],
            curvature: sp.curvature(),
        }
    }

    /// Distances from the reference to the left and right edge at arc length
    /// s (m), interpolated linearly between the knots.
    pub fn widths(&self, s: f64) -> (f64, f64) {
        let len = self.length();
        let s = s.rem_euclid(len);
        let n = self.width_left.len();
        let k = self.knots.partition_point(|&t| t <= s).clamp(1, n) - 1;
        let span = self.knots[k + 1] - self.knots[k];
        let f = if span > 0.0 {
            (s - self.knots[k]) / span
        } else {
            0.0
        };
        let j = (k + 1) % n;
        let lerp = |w: &[f64]| w[k] + f * (w[j] - w[k]);
        (lerp(&self.width_left), lerp(&self.width_right))
    }

    /// Arc lengths of the reference knots (one per center point).
    pub fn knots(&self) -> &[f64] {
        &self.knots[..self.width_left.len()]
    }

    /// The track's left edge, one point per center point (closed implicitly).
    pub fn left_edge(&self) -> &[Point] {
        &self.left_edge
    }

    /// The track's right edge, one point per center point (closed implicitly).
    pub fn right_edge(&self) -> &[Point] {
        &self.right_edge
    }
}

/// One refined edge of a frame as `rebase` searches it.
struct EdgeIndex {
    /// Its segments, for crossings within twice the widest width.
    grid: SegmentGrid,
    /// Its segments again, in finer cells, for crossings within the widest
    /// width; `None` in the full scan.
    close: Option<SegmentGrid>,
    /// Arc length of every point on the frame's reference.
    stations: Vec<f64>,
    /// Whether `stations` ascend (they do, but for roundings), so that the
    /// segments of a section are a window of them; else all are scanned.
    sorted: bool,
}

/// The smallest t >= 0 at which the ray p + t dir crosses the closed
/// polyline, over the segments i in `window` (ascending, disjoint ranges)
/// that `keep` keeps.
fn ray_hit(
    poly: &[Point],
    p: Point,
    dir: Point,
    window: &[Range<usize>],
    keep: &dyn Fn(usize) -> bool,
) -> Option<f64> {
    window
        .iter()
        .flat_map(|r| r.clone())
        .filter(|&i| keep(i))
        .filter_map(|i| segment_hit(poly, i, p, dir))
        .fold(None, |best: Option<f64>, t| {
            Some(best.map_or(t, |b| b.min(t)))
        })
}

/// `x.rem_euclid(y)`, bit for bit, without the division where |x| < |y|
/// (there the remainder is x itself: `fmod` is exact).
fn rem_euclid(x: f64, y: f64) -> f64 {
    let r = if x.abs() < y.abs() { x } else { x % y };
    if r < 0.0 {
        r + y.abs()
    } else {
        r
    }
}

/// All m segments as one range, for [`ray_hit`] and [`ray_hit_near`].
fn every_segment(m: usize) -> Vec<Range<usize>> {
    std::iter::once(0..m).collect()
}

/// Ranges (ascending, disjoint) of the segments of the closed polyline
/// whose points have the `sorted` arc lengths that hold every segment with
/// an end within `half` (m, along the closed loop of length `lap`) of arc
/// length `s`, as `rebase` measures it (`rem_euclid`, then the shorter way
/// round). The ranges come from the arc lengths taken exactly, widened by
/// far more than the rounding of that measure: a superset, and every
/// segment outside it fails the measure.
fn own_window(sorted: &[f64], s: f64, lap: f64, half: f64) -> Vec<Range<usize>> {
    let m = sorted.len();
    let (Some(&lo), Some(&hi)) = (sorted.first(), sorted.last()) else {
        return Vec::new();
    };
    // The measure of a point at arc length t is within a few roundings of
    // |t - s - q lap| for some integer q.
    let slack = 1e-9 * (lap.abs() + s.abs() + half.abs() + lo.abs() + hi.abs());
    let h = half + slack;
    let (q0, q1) = (
        ((lo - s - h) / lap).floor() - 1.0,
        ((hi - s + h) / lap).ceil() + 1.0,
    );
    if !(lap > 0.0 && 2.0 * h < lap && q0.is_finite() && q1.is_finite() && q1 - q0 <= 8.0) {
        return every_segment(m);
    }
    let mut ranges: Vec<Range<usize>> = Vec::with_capacity(4);
    let mut q = q0;
    while q <= q1 {
        let mid = s + q * lap;
        let first = sorted.partition_point(|&t| t < mid - h);
        let end = sorted.partition_point(|&t| t <= mid + h);
        if first < end {
            // Segment j has its ends at points j and j + 1: the one before
            // the first point (the last, before point 0) counts too.
            if first == 0 {
                ranges.push(m - 1..m);
                ranges.push(0..end);
            } else {
                ranges.push(first - 1..end);
            }
        }
        q += 1.0;
    }
    ranges.sort_by_key(|r| r.start);
    let mut merged: Vec<Range<usize>> = Vec::with_capacity(ranges.len());
    for r in ranges {
        match merged.last_mut() {
            Some(last) if r.start <= last.end => last.end = last.end.max(r.end),
            _ => merged.push(r),
        }
    }
    merged
}

/// Where the ray p + t dir (t >= 0) crosses segment i of the closed polyline.
fn segment_hit(poly: &[Point], i: usize, p: Point, dir: Point) -> Option<f64> {
    let a = poly[i];
    let b = poly[(i + 1) % poly.len()];
    let e = [b[0] - a[0], b[1] - a[1]];
    let denom = dir[0] * e[1] - dir[1] * e[0];
    if denom.abs() < 1e-15 {
        return None;
    }
    let r = [a[0] - p[0], a[1] - p[1]];
    let t = (r[0] * e[1] - r[1] * e[0]) / denom;
    let u = (r[0] * dir[1] - r[1] * dir[0]) / denom;
    (t >= 0.0 && (0.0..=1.0).contains(&u)).then_some(t)
}

/// The smallest t in [0, reach] at which the ray p + t dir crosses the
/// grid's polyline, the same as [`ray_hit`] wherever that is at most
/// `reach` (the grid's own): a segment crossing the ray that close lies
/// within `reach` of p, so p's cell lists it. Over the segments in
/// `window` (ascending, disjoint ranges) that `keep` keeps.
fn ray_hit_near(
    grid: &SegmentGrid,
    p: Point,
    dir: Point,
    reach: f64,
    window: &[Range<usize>],
    keep: &dyn Fn(usize) -> bool,
) -> Option<f64> {
    let poly = grid.line().points();
    let listed = grid.near(p)?;
    // The cell lists its segments in ascending order: each range of the
    // window is a slice of it, and the slices go in the list's order.
    window
        .iter()
        .flat_map(|r| {
            let first = listed.partition_point(|&i| (i as usize) < r.start);
            let end = listed.partition_point(|&i| (i as usize) < r.end);
            &listed[first..end.max(first)]
        })
        .filter(|&&i| keep(i as usize))
        .filter_map(|&i| segment_hit(poly, i as usize, p, dir))
        .filter(|&t| t <= reach)
        .fold(None, |best: Option<f64>, t| {
            Some(best.map_or(t, |b| b.min(t)))
        })
}

/// Cumulative chord lengths of a closed polygon, the closing one included.
fn knots_of(points: &[Point]) -> Vec<f64> {
    let mut closed = points.to_vec();
    closed.push(points[0]);
    crate::geometry::chord_lengths(&closed)
}

/// The center line smoothed by a periodic cubic B-spline fitted by least
/// squares (control points about `spacing_m` apart, a small penalty on their
/// second differences), sampled where the center points are; `None` where
/// the points are sparser than [`MIN_POINTS_PER_CONTROL`] per control.
fn smoothed(raw: &[Point], spacing_m: f64) -> Option<Vec<Point>> {
    use nalgebra::{DMatrix, DVector};
    let n = raw.len();
    let knots = knots_of(raw);
    let length = knots[n];
    if (n as f64) < MIN_POINTS_PER_CONTROL * length / spacing_m {
        return None;
    }
    // At least 8 control points, at most one per center point (a track of
    // fewer than 8 points is not smoothed past its own points).
    let k = ((length / spacing_m).round() as usize).max(8).min(n);
    let basis = super::CubicBSpline::periodic(k);
    let us: Vec<f64> = (0..n).map(|i| k as f64 * knots[i] / length).collect();
    let mut ata = DMatrix::<f64>::zeros(k, k);
    let mut atx = DVector::<f64>::zeros(k);
    let mut aty = DVector::<f64>::zeros(k);
    for (i, &u) in us.iter().enumerate() {
        let b = basis.basis(u);
        for j in 0..4 {
            atx[b.index[j]] += b.weight[j] * raw[i][0];
            aty[b.index[j]] += b.weight[j] * raw[i][1];
            for l in 0..4 {
                ata[(b.index[j], b.index[l])] += b.weight[j] * b.weight[l];
            }
        }
    }
    // Penalty on second differences of the control points, scaled to the
    // number of center points per control.
    let lambda = SMOOTHING_PENALTY * n as f64 / k as f64;
    for m in 0..k {
        let idx = [(m + k - 1) % k, m, (m + 1) % k];
        let c = [1.0, -2.0, 1.0];
        for a in 0..3 {
            for b in 0..3 {
                ata[(idx[a], idx[b])] += lambda * c[a] * c[b];
            }
        }
    }
    let Some(chol) = ata.cholesky() else {
        return Some(raw.to_vec());
    };
    let cx = chol.solve(&atx);
    let cy = chol.solve(&aty);
    let points = us
        .iter()
        .map(|&u| {
            let b = basis.basis(u);
            let x = (0..4).map(|j| b.weight[j] * cx[b.index[j]]).sum();
            let y = (0..4).map(|j| b.weight[j] * cy[b.index[j]]).sum();
            [x, y]
        })
        .collect();
    Some(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_field_has_a_continuous_second_derivative_at_the_knots() {
        // The tangent of a cubic spline has a second derivative that jumps
        // at every knot; the frame's normal field must not (an offset line
        // takes its curvature from it). Second differences just left and
        // just right of knots, for the frame's normal and for the normal
        // of the reference spline's tangent.
        let track = Track::builtin("Spielberg").unwrap();
        let frame = ReferenceFrame::new(&track, true);
        let knots = frame.knots();
        let (mut jump_frame, mut jump_tangent) = (0.0f64, 0.0f64);
        for k in (1..knots.len() - 1).step_by(97) {
            let h = 1e-3 * (knots[k + 1] - knots[k]).min(knots[k] - knots[k - 1]);
            let second = |f: &dyn Fn(f64) -> Point, s0: f64| -> Point {
                let (a, b, c) = (f(s0 - h), f(s0), f(s0 + h));
                [
                    (a[0] - 2.0 * b[0] + c[0]) / (h * h),
                    (a[1] - 2.0 * b[1] + c[1]) / (h * h),
                ]
            };
            let normal = |s: f64| frame.at(s).normal;
            let of_tangent = |s: f64| {
                let t = frame.at(s).tangent;
                [-t[1], t[0]]
            };
            let jump = |f: &dyn Fn(f64) -> Point| {
                let (l, r) = (second(f, knots[k] - 2.0 * h), second(f, knots[k] + 2.0 * h));
                (l[0] - r[0]).hypot(l[1] - r[1])
            };
            jump_frame = jump_frame.max(jump(&normal));
            jump_tangent = jump_tangent.max(jump(&of_tangent));
            // At the knots the field is the reference's own normal.
            let (n, t) = (normal(knots[k]), of_tangent(knots[k]));
            assert!((n[0] - t[0]).hypot(n[1] - t[1]) < 1e-9);
        }
        assert!(
            jump_tangent > 1e-4,
            "the tangent's normal jumps: {jump_tangent}"
        );
        assert!(
            jump_frame < 1e-2 * jump_tangent,
            "frame normal's jump {jump_frame} against {jump_tangent}"
        );
    }

    #[test]
    fn grid_ray_hits_equal_the_full_scan() {
        // A wiggly closed curve and rays from points inside and outside it.
        let n = 700;
        let poly: Vec<Point> = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                let r = 50.0 + 8.0 * (7.0 * a).sin();
                [r * a.cos(), 0.6 * r * a.sin()]
            })
            .collect();
        let reach = 12.0;
        let grid = SegmentGrid::new(&Polyline::new(&poly), reach);
        let (mut within, mut beyond) = (0, 0);
        for k in 0..2000 {
            let a = 0.37 * k as f64;
            let r = 10.0 + (k % 53) as f64;
            let p = [r * a.cos(), 0.6 * r * a.sin()];
            let dir = [(1.3 * a).cos(), (1.3 * a).sin()];
            let all = |_: usize| true;
            let full = ray_hit(&poly, p, dir, &every_segment(n), &all);
            match full {
                Some(t) if t <= reach => {
                    assert_eq!(
                        ray_hit_near(&grid, p, dir, reach, &every_segment(n), &all),
                        Some(t)
                    );
                    within += 1;
                }
                _ => {
                    assert_eq!(
                        ray_hit_near(&grid, p, dir, reach, &every_segment(n), &all),
                        None
                    );
                    beyond += 1;
                }
            }
        }
        assert!(
            within > 200 && beyond > 200,
            "{within} within, {beyond} beyond"
        );
    }

    #[test]
    fn the_remainder_is_the_standard_library_s_bit_for_bit() {
        let lap = 1234.5678;
        let mut xs = vec![0.0, -0.0, 1e-300, -1e-300, f64::INFINITY, f64::NAN];
        for k in -3..=3 {
            let q = k as f64 * lap;
            for x in [q, q.next_up(), q.next_down(), q + 0.5 * lap, q - 1e-9] {
                xs.extend([x, -x]);
            }
        }
        let mut state = 7u64;
        for _ in 0..10_000 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            xs.push(((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 5.0 * lap);
        }
        for y in [lap, -lap, 1.0, 0.0, f64::INFINITY, f64::NAN] {
            for &x in &xs {
                let (ours, std) = (rem_euclid(x, y), x.rem_euclid(y));
                assert!(
                    ours.to_bits() == std.to_bits() || (ours.is_nan() && std.is_nan()),
                    "{x} mod {y}: {ours} vs {std}"
                );
            }
        }
    }

    #[test]
    fn the_windowed_rebase_finds_the_edges_of_the_full_scan() {
        // On every built-in track and the figure-eight (whose branches
        // cross), rebased on the center line and on a line that swings
        // across the track and out past both edges at its peaks (where the
        // normal meets an edge behind the point, or none): the same edge
        // points, bit for bit, as the scan of every edge segment.
        let mut tracks = Track::builtins();
        tracks.push(
            Track::from_json_str(include_str!("../../tests/data/figure_eight.json")).unwrap(),
        );
        let mut outside = 0;
        for track in tracks {
            let frame = ReferenceFrame::new(&track, false);
            let n = 2 * track.center_line.len();
            let step = frame.length() / n as f64;
            let swinging: Vec<Point> = (0..n)
                .map(|i| {
                    let s = i as f64 * step;
                    let f = frame.at(s);
                    let (wl, wr) = frame.widths(s);
                    let wave = (std::f64::consts::TAU * 7.0 * i as f64 / n as f64).sin();
                    let d = 1.1 * wave.powi(9) * if wave > 0.0 { wl } else { wr };
                    [f.pos[0] + d * f.normal[0], f.pos[1] + d * f.normal[1]]
                })
                .collect();
            for line in [&track.center_line, &swinging] {
                let (fast, full) = (
                    frame.rebase_scanning(line, true),
                    frame.rebase_scanning(line, false),
                );
                for (a, b) in [
                    (fast.left_edge(), full.left_edge()),
                    (fast.right_edge(), full.right_edge()),
                ] {
                    assert_eq!(a.len(), b.len());
                    for (p, q) in a.iter().zip(b) {
                        assert!(
                            p[0].to_bits() == q[0].to_bits() && p[1].to_bits() == q[1].to_bits(),
                            "{}: {p:?} vs {q:?}",
                            track.name
                        );
                    }
                }
                outside += (0..full.width_left.len())
                    .filter(|&i| full.width_left[i] < 0.0 || full.width_right[i] < 0.0)
                    .count();
            }
        }
        assert!(outside > 1000, "{outside} points outside an edge");
    }

    #[test]
    fn widths_at_a_crossing_are_those_of_the_own_level() {
        // A figure-eight 8-12 m wide whose branches cross at 60 degrees:
        // the widths of the frame (rebased on the smoothed center line)
        // are its own edges' everywhere, not the other branch's at the
        // crossing (there they were a few metres).
        let track =
            Track::from_json_str(include_str!("../../tests/data/figure_eight.json")).unwrap();
        let frame = ReferenceFrame::new(&track, true);
        let narrowest = frame
            .knots()
            .iter()
            .map(|&s| {
                let (wl, wr) = frame.widths(s);
                wl + wr
            })
            .fold(f64::INFINITY, f64::min);
        let given = (0..track.center_line.len())
            .map(|i| track.width_left[i] + track.width_right[i])
            .fold(f64::INFINITY, f64::min);
        assert!(
            (narrowest - given).abs() < 0.05,
            "narrowest {narrowest} m, the file's {given} m"
        );
    }
}
