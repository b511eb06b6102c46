//! An independent containment check: the track as the region between its
//! two edge polygons, and the distance of a path's points to the nearer edge
//! by brute force over every edge segment. It shares nothing with the offset
//! frame's bounds, so it can check them.

use crate::geometry::{Point, Spline2};
use crate::track::Track;

/// The area between a track's left and right edge polygons.
#[derive(Clone, Debug)]
pub struct TrackRegion {
    left: Vec<Point>,
    right: Vec<Point>,
}

/// Distance from p to the segment a-b.
fn segment_distance(p: Point, a: Point, b: Point) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

/// Whether p is inside the closed polygon (even-odd rule).
fn inside_polygon(poly: &[Point], p: Point) -> bool {
    let n = poly.len();
    let mut inside = false;
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// Smallest distance from p to the closed polyline.
fn polyline_distance(poly: &[Point], p: Point) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| segment_distance(p, poly[i], poly[(i + 1) % n]))
        .fold(f64::INFINITY, f64::min)
}

impl TrackRegion {
    /// The region between two closed edge polylines.
    pub fn new(left: &[Point], right: &[Point]) -> TrackRegion {
        TrackRegion {
            left: left.to_vec(),
            right: right.to_vec(),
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
        if refine > 1 {
            TrackRegion::from_edge_points(&left, &right, refine)
        } else {
            TrackRegion::new(&left, &right)
        }
    }

    /// Signed distance of p to the nearer edge (m): positive inside the
    /// track (inside exactly one of the two edge polygons), negative outside.
    pub fn signed_distance(&self, p: Point) -> f64 {
        let d = polyline_distance(&self.left, p).min(polyline_distance(&self.right, p));
        if inside_polygon(&self.left, p) != inside_polygon(&self.right, p) {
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
    fn annulus_distances_are_positive_between_the_rings_and_negative_outside() {
        let region = TrackRegion::new(&circle(12.0, 2000), &circle(8.0, 2000));
        assert!((region.signed_distance([10.0, 0.0]) - 2.0).abs() < 1e-3);
        assert!((region.signed_distance([0.0, 11.5]) - 0.5).abs() < 1e-3);
        assert!((region.signed_distance([0.0, 13.0]) + 1.0).abs() < 1e-3);
        assert!((region.signed_distance([5.0, 0.0]) + 3.0).abs() < 1e-3);
    }
}
