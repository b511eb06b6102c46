//! Pure math on planar curves: cubic splines, polylines, arc length, normals.

mod polyline;
mod spline;

pub use polyline::{Polyline, Projection, SegmentGrid};
pub use spline::{chord_lengths, Spline2, SplinePoint};

/// A point or vector in the plane, metres.
pub type Point = [f64; 2];

/// Euclidean distance between two points (m).
pub fn distance(a: Point, b: Point) -> f64 {
    (b[0] - a[0]).hypot(b[1] - a[1])
}
