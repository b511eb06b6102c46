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
    /// `at(theta - eps)` and `at(theta + eps)` (PAPER.md, "Parameterisation").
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
        self.project_segments(p, 0, self.points.len())
    }

    /// The nearest point over `count` segments starting at segment `start`.
    fn project_segments(&self, p: Point, start: usize, count: usize) -> Projection {
        let n = self.points.len();
        let mut best = Projection {
            segment: 0,
            fraction: 0.0,
            lateral: 0.0,
        };
        let mut best_d2 = f64::INFINITY;
        for k in 0..count {
            let i = (start + k) % n;
            let a = self.points[i];
            let b = self.points[(i + 1) % n];
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len2 = dx * dx + dy * dy;
            let f = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0);
            let q = [a[0] + f * dx, a[1] + f * dy];
            let d2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
            if d2 < best_d2 {
                best_d2 = d2;
                let cross = dx * (p[1] - a[1]) - dy * (p[0] - a[0]);
                best = Projection {
                    segment: i,
                    fraction: f,
                    lateral: d2.sqrt().copysign(cross),
                };
            }
        }
        best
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
}
