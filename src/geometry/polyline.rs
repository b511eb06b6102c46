//! Piecewise-linear curves: interpolation by arc length and projection of a
//! point onto a closed loop.

use super::{chord_lengths, Point};

/// A polyline with its cumulative arc lengths.
#[derive(Clone, Debug)]
pub struct Polyline {
    points: Vec<Point>,
    theta: Vec<f64>,
}

/// Where a point lies relative to a closed polyline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projection {
    /// Index of the segment (from point `segment` to the next, cyclically).
    pub segment: usize,
    /// Fraction along that segment, in [0, 1].
    pub fraction: f64,
    /// Signed lateral distance (m), positive to the left of the direction of travel.
    pub lateral: f64,
}

impl Polyline {
    /// The open polyline through `points` in order (the caller guarantees at
    /// least two points).
    pub fn new(points: &[Point]) -> Polyline {
        Polyline {
            points: points.to_vec(),
            theta: chord_lengths(points),
        }
    }

    /// The points.
    pub fn points(&self) -> &[Point] {
        &self.points
    }

    /// Cumulative arc length at every point (m), starting at 0.
    pub fn arc_lengths(&self) -> &[f64] {
        &self.theta
    }

    /// Linear interpolation by arc length. Outside [0, length] the first or
    /// last segment is extended straight on, as `scipy.interpolate.interp1d(...,
    /// fill_value="extrapolate")` does in the paper's code.
    pub fn at(&self, theta: f64) -> Point {
        let n = self.points.len();
        let i = match self.theta.partition_point(|&t| t <= theta) {
            0 => 0,
            i if i >= n => n - 2,
            i => i - 1,
        };
        let (t0, t1) = (self.theta[i], self.theta[i + 1]);
        let f = (theta - t0) / (t1 - t0);
        let (a, b) = (self.points[i], self.points[i + 1]);
        [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
    }

    /// Unit left normal at arc length theta from the chord between
    /// `at(theta - eps)` and `at(theta + eps)`, as the paper's code computes
    /// the normals of its nodes.
    pub fn left_normal(&self, theta: f64, eps: f64) -> Point {
        let a = self.at(theta - eps);
        let b = self.at(theta + eps);
        let (tx, ty) = (b[0] - a[0], b[1] - a[1]);
        let len = tx.hypot(ty);
        [-ty / len, tx / len]
    }

    /// Projects p onto the polyline taken as a closed loop (the last point
    /// joined to the first): the nearest point over all segments.
    pub fn project_closed(&self, p: Point) -> Projection {
        let mut best = Projection {
            segment: 0,
            fraction: 0.0,
            lateral: 0.0,
        };
        let mut best_d2 = f64::INFINITY;
        for i in 0..self.points.len() {
            let (d2, proj) = self.segment_projection(p, i);
            if d2 < best_d2 {
                best_d2 = d2;
                best = proj;
            }
        }
        best
    }

    /// Squared distance from p to segment i (to point i + 1, cyclically) and
    /// the projection onto it.
    fn segment_projection(&self, p: Point, i: usize) -> (f64, Projection) {
        let segment = self.segment(i);
        let (d2, f) = distance2_to(&segment, p);
        let [ax, ay, dx, dy, _] = segment;
        let cross = dx * (p[1] - ay) - dy * (p[0] - ax);
        let proj = Projection {
            segment: i,
            fraction: f,
            lateral: d2.sqrt().copysign(cross),
        };
        (d2, proj)
    }

    /// Segment i as `[ax, ay, dx, dy, len2]`: its start, direction and
    /// squared length.
    fn segment(&self, i: usize) -> [f64; 5] {
        let n = self.points.len();
        let a = self.points[i];
        let b = self.points[(i + 1) % n];
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        [a[0], a[1], dx, dy, dx * dx + dy * dy]
    }
}

/// Squared distance from p to the segment `[ax, ay, dx, dy, len2]`
/// ([`Polyline::segment`]) and the fraction of its nearest point.
#[inline]
fn distance2_to(&[ax, ay, dx, dy, len2]: &[f64; 5], p: Point) -> (f64, f64) {
    let f = (((p[0] - ax) * dx + (p[1] - ay) * dy) / len2).clamp(0.0, 1.0);
    let q = [ax + f * dx, ay + f * dy];
    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2), f)
}

/// Most segment entries a [`SegmentGrid`] holds (32 MiB of indices).
const MAX_GRID_ENTRIES: usize = 8 << 20;

/// A uniform grid over a closed polyline that finds the nearest segment to a
/// point by looking only at the segments that pass within `reach` of the
/// point's cell; exact: when no segment lies within `reach`, it searches them
/// all.
#[derive(Clone, Debug)]
pub struct SegmentGrid {
    line: Polyline,
    /// Every segment as [`Polyline::segment`] gives it.
    segments: Vec<[f64; 5]>,
    origin: Point,
    reach: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
    /// Arc length of every point along the closed loop, then its length.
    stations: Vec<f64>,
}

/// Cosine of the largest angle (25 degrees) between a path's direction and
/// a segment for the path to be taken as following that segment's branch
/// ([`SegmentGrid::project_along`]).
const FOLLOWING_COS: f64 = 0.906;

impl SegmentGrid {
    /// Indexes the segments of `line` taken as a closed loop for queries
    /// whose nearest segment lies within `reach` (m).
    pub fn new(line: &Polyline, reach: f64) -> SegmentGrid {
        let pts = &line.points;
        let n = pts.len();
        let reach = reach.max(1e-9);
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in pts {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let origin = [lo[0] - reach, lo[1] - reach];
        // Cells of about `reach`, at most 512 to a side.
        let span = (hi[0] - lo[0]).max(hi[1] - lo[1]) + 2.0 * reach;
        let cell = reach.max(span / 512.0);
        let nx = ((hi[0] - lo[0] + 2.0 * reach) / cell).ceil() as usize + 1;
        let ny = ((hi[1] - lo[1] + 2.0 * reach) / cell).ceil() as usize + 1;
        // A segment is listed in the cells whose centre lies within
        // reach + half a cell diagonal of it: every point within `reach` of
        // the segment is then in a listing cell, and a long diagonal segment
        // costs cells along it, not its whole bounding box.
        let mut cells = vec![Vec::new(); nx * ny];
        let grow = reach + cell * std::f64::consts::FRAC_1_SQRT_2;
        let mut entries = 0usize;
        let r = (grow / cell).ceil() as isize + 1;
        'segments: for i in 0..n {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            // Walk along the segment in steps of half a cell and look at the
            // cells around each step.
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            let steps = (2.0 * len / cell).ceil().max(1.0) as usize;
            for k in 0..=steps {
                let f = k as f64 / steps as f64;
                let q = [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
                let qx = ((q[0] - origin[0]) / cell).floor() as isize;
                let qy = ((q[1] - origin[1]) / cell).floor() as isize;
                for gx in (qx - r).max(0)..=(qx + r).min(nx as isize - 1) {
                    for gy in (qy - r).max(0)..=(qy + r).min(ny as isize - 1) {
                        let c = gy as usize * nx + gx as usize;
                        // Segments go in in order: one already listed here is last.
                        if cells[c].last() == Some(&(i as u32)) {
                            continue;
                        }
                        let centre = [
                            origin[0] + (gx as f64 + 0.5) * cell,
                            origin[1] + (gy as f64 + 0.5) * cell,
                        ];
                        if line.segment_projection(centre, i).0.sqrt() <= grow {
                            cells[c].push(i as u32);
                            entries += 1;
                            if entries > MAX_GRID_ENTRIES {
                                // A pathological line (long segments criss-crossing
                                // the box): no index, every query searches all.
                                cells = Vec::new();
                                break 'segments;
                            }
                        }
                    }
                }
            }
        }
        let segments: Vec<[f64; 5]> = (0..n).map(|i| line.segment(i)).collect();
        let mut stations = Vec::with_capacity(n + 1);
        stations.push(0.0);
        for seg in &segments {
            stations.push(stations[stations.len() - 1] + seg[4].sqrt());
        }
        SegmentGrid {
            line: line.clone(),
            segments,
            origin,
            reach,
            cell,
            nx,
            ny,
            cells,
            stations,
        }
    }

    /// The segments (indices into the closed loop, ascending) listed in
    /// p's cell, a superset of those within `reach` of p; `None` where p is
    /// outside the grid or the line has no index.
    pub fn near(&self, p: Point) -> Option<&[u32]> {
        let gx = ((p[0] - self.origin[0]) / self.cell).floor();
        let gy = ((p[1] - self.origin[1]) / self.cell).floor();
        let inside = gx >= 0.0 && gy >= 0.0 && (gx as usize) < self.nx && (gy as usize) < self.ny;
        (!self.cells.is_empty() && inside)
            .then(|| &self.cells[gy as usize * self.nx + gx as usize][..])
    }

    /// The polyline the grid indexes.
    pub fn line(&self) -> &Polyline {
        &self.line
    }

    /// The same answer as [`Polyline::project_closed`], faster.
    pub fn project(&self, p: Point) -> Projection {
        if let Some(list) = self.near(p) {
            // The nearest listed segment by squared distance alone (the
            // first of equals, as before); its projection is taken once.
            let mut best: Option<(f64, u32)> = None;
            for &i in list {
                let (d2, _) = distance2_to(&self.segments[i as usize], p);
                if best.is_none_or(|(b, _)| d2 < b) {
                    best = Some((d2, i));
                }
            }
            // Every segment within `reach` of p is listed in p's cell (its box
            // grown by `reach` covers p), so a listed one within reach is the
            // nearest of all.
            if let Some((d2, i)) = best {
                if d2.sqrt() <= self.reach {
                    return self.line.segment_projection(p, i as usize).1;
                }
            }
            if let Some(i) = self.nearest_by_rings(p) {
                return self.line.segment_projection(p, i).1;
            }
        }
        self.line.project_closed(p)
    }

    /// The segment [`Polyline::project_closed`] picks for p (the nearest,
    /// the first of equals), found by looking at the grid's cells in rings
    /// of growing radius around p's cell; `None` where that would look at
    /// more cells than there are segments (then the full search is
    /// cheaper), or p is outside the grid.
    ///
    /// Exact: every segment that meets a cell is listed in it (a cell's
    /// centre is within half its diagonal of any segment that meets it), and
    /// the segments lie inside the grid, so a segment not listed in the
    /// cells within `r` of p's cell is at least `r` cells from p; the
    /// search stops once the best one so far is nearer than that.
    fn nearest_by_rings(&self, p: Point) -> Option<usize> {
        let gx = ((p[0] - self.origin[0]) / self.cell).floor();
        let gy = ((p[1] - self.origin[1]) / self.cell).floor();
        if self.cells.is_empty()
            || !(gx >= 0.0 && gy >= 0.0 && (gx as usize) < self.nx && (gy as usize) < self.ny)
        {
            return None;
        }
        let (gx, gy) = (gx as usize, gy as usize);
        // Rings until the block around p's cell covers the whole grid.
        let last = gx.max(self.nx - 1 - gx).max(gy).max(self.ny - 1 - gy);
        let mut best: Option<(f64, usize)> = None;
        let mut visited = 0usize;
        let consider = |c: usize, best: &mut Option<(f64, usize)>| {
            for &i in &self.cells[c] {
                let i = i as usize;
                let (d2, _) = distance2_to(&self.segments[i], p);
                // The smallest distance, then the smallest index: the
                // segment the full search in index order keeps.
                if best.is_none_or(|(b, j)| d2 < b || (d2 == b && i < j)) && !d2.is_nan() {
                    *best = Some((d2, i));
                }
            }
        };
        for r in 0..=last {
            let (x0, x1) = (gx.saturating_sub(r), (gx + r).min(self.nx - 1));
            let (y0, y1) = (gy.saturating_sub(r), (gy + r).min(self.ny - 1));
            for y in y0..=y1 {
                // On the ring's top and bottom rows every cell, else its two ends.
                let edge_row = y + r == gy || y == gy + r;
                let mut x = x0;
                while x <= x1 {
                    if edge_row || x + r == gx || x == gx + r {
                        consider(y * self.nx + x, &mut best);
                        visited += 1;
                    }
                    x = if edge_row || x + r == gx || x >= gx + r {
                        x + 1
                    } else {
                        // Jump to the ring's right end (or past the grid).
                        gx + r
                    };
                }
            }
            if let Some((d2, i)) = best {
                // A margin far above the rounding of the cell index and
                // the distances.
                if d2.sqrt() < r as f64 * self.cell * (1.0 - 1e-9) {
                    return Some(i);
                }
            }
            if visited > self.segments.len() {
                return None;
            }
        }
        best.map(|(_, i)| i)
    }

    /// Length of the closed loop (m).
    pub fn loop_length(&self) -> f64 {
        self.stations[self.stations.len() - 1]
    }

    /// Arc length along the closed loop (from its first point) of a
    /// projection onto it (m).
    pub fn station(&self, proj: &Projection) -> f64 {
        let i = proj.segment;
        self.stations[i] + proj.fraction * (self.stations[i + 1] - self.stations[i])
    }

    /// Projects the points of a path that runs along the loop, in order,
    /// each onto the part of the loop near the previous point's projection:
    /// its nearest segment ([`SegmentGrid::project`]) where that lies
    /// within `window` (m of arc length, plus the step from the previous
    /// point) of the previous projection, else the nearest of the segments
    /// that do. The first point goes to the nearest segment within `reach`
    /// that runs within 25 degrees of the path's direction (where the loop
    /// crosses itself, the branch the path follows), else to the nearest.
    /// A part of the loop that passes near a point but far from it along
    /// the loop (the other level of a crossing) is never taken.
    pub fn project_along(&self, path: &[Point], window: f64) -> Vec<Projection> {
        let mut out: Vec<Projection> = Vec::with_capacity(path.len());
        for (k, &p) in path.iter().enumerate() {
            let proj = match out.last() {
                None => self.project_following(p, path.get(1).map(|q| [q[0] - p[0], q[1] - p[1]])),
                Some(last) => {
                    let q = path[k - 1];
                    let reach = window + (p[0] - q[0]).hypot(p[1] - q[1]);
                    let around = self.station(last);
                    let nearest = self.project(p);
                    if self.along_distance(self.station(&nearest), around) <= reach {
                        nearest
                    } else {
                        self.project_within(p, around, reach)
                    }
                }
            };
            out.push(proj);
        }
        out
    }

    /// Distance between two arc lengths along the closed loop (m).
    fn along_distance(&self, a: f64, b: f64) -> f64 {
        let length = self.loop_length();
        let d = (a - b).rem_euclid(length);
        d.min(length - d)
    }

    /// The nearest segment to p that runs within 25 degrees of `direction`
    /// and within `reach`, else the nearest ([`SegmentGrid::project_along`]).
    fn project_following(&self, p: Point, direction: Option<Point>) -> Projection {
        let nearest = self.project(p);
        let Some(dir) = direction else {
            return nearest;
        };
        let len = dir[0].hypot(dir[1]);
        let follows = |i: usize| {
            let [_, _, dx, dy, len2] = self.segments[i];
            len > 0.0 && (dx * dir[0] + dy * dir[1]) >= FOLLOWING_COS * len * len2.sqrt()
        };
        if follows(nearest.segment) {
            return nearest;
        }
        let all: Vec<u32> = (0..self.segments.len() as u32).collect();
        let listed = self.near(p).unwrap_or(&all);
        let mut best: Option<(f64, usize)> = None;
        for &i in listed {
            let (d2, _) = distance2_to(&self.segments[i as usize], p);
            if d2.sqrt() <= self.reach && follows(i as usize) && best.is_none_or(|(b, _)| d2 < b) {
                best = Some((d2, i as usize));
            }
        }
        best.map_or(nearest, |(_, i)| self.line.segment_projection(p, i).1)
    }

    /// The nearest to p of the segments that come within `reach` (m of arc
    /// length) of arc length `around`.
    fn project_within(&self, p: Point, around: f64, reach: f64) -> Projection {
        let n = self.segments.len();
        let length = self.loop_length();
        if 2.0 * reach >= length {
            return self.line.project_closed(p);
        }
        let from = (around - reach).rem_euclid(length);
        let first = self.stations.partition_point(|&s| s <= from).clamp(1, n) - 1;
        let mut best: Option<(f64, usize)> = None;
        let mut covered = self.stations[first + 1] - from;
        let mut i = first;
        loop {
            let (d2, _) = distance2_to(&self.segments[i], p);
            if best.is_none_or(|(b, _)| d2 < b) {
                best = Some((d2, i));
            }
            if covered >= 2.0 * reach {
                break;
            }
            i = (i + 1) % n;
            covered += self.stations[i + 1] - self.stations[i];
        }
        let (_, i) = best.expect("at least one segment");
        self.line.segment_projection(p, i).1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_extends_the_end_segments_straight_on() {
        let pl = Polyline::new(&[[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]]);
        assert_eq!(pl.at(0.5), [0.5, 0.0]);
        assert_eq!(pl.at(2.0), [1.0, 1.0]);
        assert_eq!(pl.at(4.0), [1.0, 3.0]);
        assert_eq!(pl.at(-1.0), [-1.0, 0.0]);
    }

    #[test]
    fn left_normal_points_left_of_travel() {
        let pl = Polyline::new(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]);
        let n = pl.left_normal(1.0, 0.1);
        assert!((n[0]).abs() < 1e-12 && (n[1] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn projection_onto_a_square_gives_signed_distance() {
        let sq = Polyline::new(&[[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]);
        // Counter-clockwise loop: the inside is to the left.
        let p = sq.project_closed([1.0, 0.3]);
        assert_eq!(p.segment, 0);
        assert!((p.lateral - 0.3).abs() < 1e-12);
        let q = sq.project_closed([-0.5, 1.0]);
        assert_eq!(q.segment, 3);
        assert!((q.lateral + 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_criss_crossing_line_gets_a_bounded_index_and_still_exact_answers() {
        // Long diagonals back and forth across a 1 km square.
        let pts: Vec<Point> = (0..400)
            .map(|i| {
                if i % 2 == 0 {
                    [0.01 * i as f64, 0.0]
                } else {
                    [1000.0 + 0.01 * i as f64, 1000.0]
                }
            })
            .collect();
        let pl = Polyline::new(&pts);
        let grid = SegmentGrid::new(&pl, 2.0);
        let entries: usize = grid.cells.iter().map(Vec::len).sum();
        assert!(entries <= MAX_GRID_ENTRIES);
        for p in [[500.0, 500.0], [10.0, 900.0], [999.0, 3.0]] {
            assert!((grid.project(p).lateral - pl.project_closed(p).lateral).abs() < 1e-12);
        }
    }

    /// A wavy loop of `n` points with `lobes` lobes that comes close to itself.
    fn wavy_loop(n: usize, lobes: f64) -> Vec<Point> {
        (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                let r = 3.0 + 1.5 * (lobes * a).sin();
                [r * a.cos(), r * a.sin()]
            })
            .collect()
    }

    /// The next pair of a deterministic scatter in [0, 1) from state `k`.
    fn scatter(k: &mut u64) -> (f64, f64) {
        *k = k
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let u = (*k >> 11) as f64 / (1u64 << 53) as f64;
        let v = ((*k >> 7) % 10007) as f64 / 10007.0;
        (u, v)
    }

    #[test]
    fn the_ring_search_finds_the_segment_of_the_full_search() {
        // A wavy loop with a fine grid (reach 0.05: most points are out of
        // reach of their cell's segments), points over and far around it.
        let pl = Polyline::new(&wavy_loop(500, 7.0));
        let grid = SegmentGrid::new(&pl, 0.05);
        let (mut rings, mut k) = (0, 1u64);
        for _ in 0..5000 {
            let (u, v) = scatter(&mut k);
            let p = [10.0 * u - 5.0, 10.0 * v - 5.0];
            let want = pl.project_closed(p);
            if let Some(i) = grid.nearest_by_rings(p) {
                rings += 1;
                assert_eq!(i, want.segment, "{p:?}");
            }
            assert_eq!(grid.project(p), want, "{p:?}");
        }
        // About half the points are answered by the rings (the rest by
        // their own cell, or the full search far out).
        assert!(rings > 1500, "{rings}");
        // Ties go to the first segment, as in the full search: the centre
        // of a square of unit segments is exactly 20 from the ends of
        // segments 19 and 20 (and six others).
        let side = |k: usize| -> Point {
            match k / 40 {
                0 => [k as f64, 0.0],
                1 => [40.0, (k - 40) as f64],
                2 => [(120 - k) as f64, 40.0],
                _ => [0.0, (160 - k) as f64],
            }
        };
        let square = Polyline::new(&(0..160).map(side).collect::<Vec<_>>());
        let grid = SegmentGrid::new(&square, 5.0);
        assert_eq!(grid.nearest_by_rings([20.0, 20.0]), Some(19));
        assert_eq!(
            grid.project([20.0, 20.0]),
            square.project_closed([20.0, 20.0])
        );
    }

    #[test]
    fn a_cell_lists_its_segments_in_ascending_order() {
        let grid = SegmentGrid::new(&Polyline::new(&wavy_loop(400, 6.0)), 0.5);
        let (mut listed, mut k) = (0, 5u64);
        for _ in 0..2000 {
            let (u, v) = scatter(&mut k);
            if let Some(list) = grid.near([10.0 * u - 5.0, 10.0 * v - 5.0]) {
                assert!(list.windows(2).all(|w| w[0] < w[1]), "{list:?}");
                listed += list.len();
            }
        }
        assert!(listed > 10_000, "{listed}");
    }

    #[test]
    fn grid_projection_agrees_with_the_full_search_near_and_far() {
        let pl = Polyline::new(&wavy_loop(300, 5.0));
        let grid = SegmentGrid::new(&pl, 0.3);
        let mut k = 0u64;
        for i in 0..4000 {
            let (u, v) = scatter(&mut k);
            let p = [12.0 * u - 6.0, 12.0 * v - 6.0 + 1e-3 * i as f64];
            let a = pl.project_closed(p);
            let b = grid.project(p);
            assert!(
                (a.lateral - b.lateral).abs() < 1e-12,
                "{p:?}: {a:?} vs {b:?}"
            );
        }
    }
}
