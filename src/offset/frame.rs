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

use crate::geometry::{Point, Spline2};
use crate::track::Track;

/// Laplacian smoothing passes of the center line (each moves a point half way
/// to the mean of its neighbours), enough to remove the few-metre kinks of a
/// map-derived center line, never more than a fifth of the narrower half-width.
const SMOOTHING_PASSES: usize = 12;
/// Knot spacing of the reference spline of a smoothed center line, in
/// multiples of the mean track width.
const KNOT_SPACING_WIDTHS: f64 = 0.25;
/// Largest displacement of a smoothed center point, as a fraction of its
/// narrower half-width.
const MAX_SMOOTHING_SHIFT: f64 = 0.2;

/// The reference curve of a track with its edges and widths.
#[derive(Clone, Debug)]
pub struct ReferenceFrame {
    spline: Spline2,
    /// Spline parameter of the first center point: s = 0 is the start.
    shift: f64,
    /// Arc length of every reference knot (one per center point), then the length.
    knots: Vec<f64>,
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
    /// Unit normal to the left.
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
        // The reference: the (smoothed) center line, thinned to knots about
        // a quarter of the track's width apart (and at least the center
        // line's own spacing), so that the spline has no wiggles of its own
        // between them; a lateral offset d multiplies every wiggle of the
        // reference's normal.
        let center = if smooth {
            smoothed(raw, &track.width_left, &track.width_right)
        } else {
            raw.clone()
        };
        let length = *knots_of(&center).last().unwrap_or(&0.0);
        let mean_width = (track.width_left.iter().sum::<f64>()
            + track.width_right.iter().sum::<f64>())
            / n as f64;
        let stride = if smooth {
            ((KNOT_SPACING_WIDTHS * mean_width) / (length / n as f64))
                .floor()
                .max(1.0) as usize
        } else {
            1
        };
        let thinned: Vec<Point> = center.iter().step_by(stride).copied().collect();
        let spline = Spline2::periodic(&thinned);
        // Arc length of every center point on the reference: the foot of the
        // perpendicular, by Newton's method from the chord estimate.
        let chord = knots_of(&center);
        let total = spline.length();
        let mut knots = Vec::with_capacity(n + 1);
        for i in 0..n {
            let mut s = chord[i] / chord[n] * total;
            for _ in 0..8 {
                let sp = spline.eval(s);
                let r = [sp.pos[0] - raw[i][0], sp.pos[1] - raw[i][1]];
                let f = r[0] * sp.d1[0] + r[1] * sp.d1[1];
                let df =
                    sp.d1[0] * sp.d1[0] + sp.d1[1] * sp.d1[1] + r[0] * sp.d2[0] + r[1] * sp.d2[1];
                if df <= 0.0 {
                    break;
                }
                s -= f / df;
            }
            knots.push(s);
        }
        // Keep the knots increasing (a foot can only step back on a wild
        // center line; there the chord estimate stands).
        for i in 1..n {
            if knots[i] <= knots[i - 1] {
                knots[i] = knots[i - 1] + 1e-9 * total;
            }
        }
        let shift = knots[0];
        for k in &mut knots {
            *k -= shift;
        }
        knots.push(total);
        let mut width_left = Vec::with_capacity(n);
        let mut width_right = Vec::with_capacity(n);
        for i in 0..n {
            let nv = left_normal(&spline, knots[i] + shift);
            let c = spline.eval(knots[i] + shift).pos;
            let along = |e: Point| (e[0] - c[0]) * nv[0] + (e[1] - c[1]) * nv[1];
            width_left.push(along(left_edge[i]));
            width_right.push(-along(right_edge[i]));
        }
        ReferenceFrame {
            spline,
            shift,
            knots,
            width_left,
            width_right,
            left_edge,
            right_edge,
        }
    }

    /// Length of the closed reference curve (m).
    pub fn length(&self) -> f64 {
        self.spline.length()
    }

    /// The reference point at arc length s (taken modulo the length).
    pub fn at(&self, s: f64) -> FramePoint {
        let sp = self.spline.eval(s + self.shift);
        let len = sp.d1[0].hypot(sp.d1[1]);
        let tangent = [sp.d1[0] / len, sp.d1[1] / len];
        FramePoint {
            pos: sp.pos,
            tangent,
            normal: [-tangent[1], tangent[0]],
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

/// Cumulative chord lengths of a closed polygon, the closing one included.
fn knots_of(points: &[Point]) -> Vec<f64> {
    let mut closed = points.to_vec();
    closed.push(points[0]);
    crate::geometry::chord_lengths(&closed)
}

/// The center line after [`SMOOTHING_PASSES`] Laplacian passes, each point kept
/// within [`MAX_SMOOTHING_SHIFT`] of its narrower half-width of where it was.
fn smoothed(raw: &[Point], wl: &[f64], wr: &[f64]) -> Vec<Point> {
    let n = raw.len();
    let mut c = raw.to_vec();
    for _ in 0..SMOOTHING_PASSES {
        let prev = c.clone();
        for i in 0..n {
            let a = prev[(i + n - 1) % n];
            let b = prev[(i + 1) % n];
            let mut q = [
                0.5 * prev[i][0] + 0.25 * (a[0] + b[0]),
                0.5 * prev[i][1] + 0.25 * (a[1] + b[1]),
            ];
            let limit = MAX_SMOOTHING_SHIFT * wl[i].min(wr[i]);
            let shift = [q[0] - raw[i][0], q[1] - raw[i][1]];
            let len = shift[0].hypot(shift[1]);
            if len > limit {
                q = [
                    raw[i][0] + shift[0] * limit / len,
                    raw[i][1] + shift[1] * limit / len,
                ];
            }
            c[i] = q;
        }
    }
    c
}
