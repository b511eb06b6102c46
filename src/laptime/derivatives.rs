//! Finite differences of a path along theta in [0, 1], term for term as in
//! the paper's code (its Algorithm 1: first and second differences of the
//! path over a uniform theta grid).

use super::dynamics::Segment;
use super::{LapMode, LaptimeError};
use crate::geometry::Point;

/// S' and S'' on every segment of a path, and the quantities derived from them.
#[derive(Clone, Debug)]
pub struct PathDerivatives {
    /// d theta between points: 1/(N-1) for an open path, 1/N for a closed one.
    d: f64,
    /// S'_j on every segment.
    pub d1: Vec<Point>,
    /// S''_j on every segment (at the segment midpoint).
    pub d2: Vec<Point>,
    /// |S'_j|: metres per unit theta.
    pub speed_scale: Vec<f64>,
    /// Unit tangent of every segment.
    pub tangent: Vec<Point>,
    /// Whether the path is a closed loop (point N is point 0).
    pub closed: bool,
}

fn lin(terms: &[(f64, Point)], scale: f64) -> Point {
    let mut out = [0.0, 0.0];
    for (c, p) in terms {
        out[0] += c * p[0];
        out[1] += c * p[1];
    }
    [out[0] * scale, out[1] * scale]
}

/// The stencil of S''_j: point offsets from j, their coefficients and a
/// factor, so that `S''_j = factor / d^2 * sum_k coeff_k P_{j + offset_k}`.
/// The paper's stencils: a centred six-point one on a closed path and inside
/// an open one, shorter ones at the ends of an open path.
pub(super) fn second_difference_stencil(
    j: usize,
    n: usize,
    mode: LapMode,
) -> (&'static [isize], &'static [f64], f64) {
    const CENTRED: ([isize; 6], [f64; 6]) = (
        [-2, -1, 0, 1, 2, 3],
        [
            -5.0 / 48.0,
            13.0 / 16.0,
            -17.0 / 24.0,
            -17.0 / 24.0,
            13.0 / 16.0,
            -5.0 / 48.0,
        ],
    );
    const END_FIRST: ([isize; 3], [f64; 3]) = ([0, 1, 2], [0.5, -1.0, 0.5]);
    const END_LAST: ([isize; 3], [f64; 3]) = ([-1, 0, 1], [0.5, -1.0, 0.5]);
    const NEAR_END: ([isize; 4], [f64; 4]) = ([-1, 0, 1, 2], [1.0, -1.0, -1.0, 1.0]);
    let nseg = n - 1;
    match mode {
        LapMode::Flying => (&CENTRED.0, &CENTRED.1, 1.0),
        LapMode::Standing if j == 0 => (&END_FIRST.0, &END_FIRST.1, 1.0),
        LapMode::Standing if j == nseg - 1 => (&END_LAST.0, &END_LAST.1, 1.0),
        LapMode::Standing if j == 1 || j == n - 3 => (&NEAR_END.0, &NEAR_END.1, 0.5),
        LapMode::Standing => (&CENTRED.0, &CENTRED.1, 1.0),
    }
}

impl PathDerivatives {
    /// The derivatives of the path; an open path for a standing start, a
    /// closed loop (point N = point 0) for a flying lap.
    pub fn new(path: &[Point], mode: LapMode) -> Result<PathDerivatives, LaptimeError> {
        let n = path.len();
        let needed = match mode {
            LapMode::Standing => 4,
            LapMode::Flying => 6,
        };
        if n < needed {
            return Err(LaptimeError::TooFewPoints { needed, got: n });
        }
        if let Some(i) = path
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(LaptimeError::NonFinite(i));
        }
        let (nseg, d) = match mode {
            LapMode::Standing => (n - 1, 1.0 / (n - 1) as f64),
            LapMode::Flying => (n, 1.0 / n as f64),
        };
        let p = |j: isize| path[j.rem_euclid(n as isize) as usize];
        let inv_d2 = 1.0 / (d * d);
        let mut d1 = Vec::with_capacity(nseg);
        let mut d2 = Vec::with_capacity(nseg);
        for j in 0..nseg {
            let ji = j as isize;
            d1.push(lin(&[(-1.0, p(ji)), (1.0, p(ji + 1))], 1.0 / d));
            let (offsets, coeffs, scale) = second_difference_stencil(j, n, mode);
            let mut sum = [0.0, 0.0];
            for (&o, &c) in offsets.iter().zip(coeffs) {
                let q = p(ji + o);
                sum[0] += c * q[0];
                sum[1] += c * q[1];
            }
            let scale = scale * inv_d2;
            d2.push([sum[0] * scale, sum[1] * scale]);
        }
        let mut speed_scale = Vec::with_capacity(nseg);
        let mut tangent = Vec::with_capacity(nseg);
        for (j, v) in d1.iter().enumerate() {
            let len = v[0].hypot(v[1]);
            if len * d <= 1e-12 {
                return Err(LaptimeError::ZeroLengthSegment(j, (j + 1) % n));
            }
            speed_scale.push(len);
            tangent.push([v[0] / len, v[1] / len]);
        }
        Ok(PathDerivatives {
            d,
            d1,
            d2,
            speed_scale,
            tangent,
            closed: mode == LapMode::Flying,
        })
    }

    /// The theta step d.
    pub fn step(&self) -> f64 {
        self.d
    }

    /// Number of segments.
    pub fn segments(&self) -> usize {
        self.d1.len()
    }

    /// The geometry of segment j for the dynamics.
    pub(super) fn segment(&self, j: usize) -> Segment<f64> {
        Segment {
            d1: self.d1[j],
            d2: self.d2[j],
            d: self.d,
        }
    }

    /// The segments a point's speed is measured on, with their weights: the
    /// mean of the two either side, or the one at an open end.
    pub fn point_segments(&self, p: usize) -> [(usize, f64); 2] {
        let nseg = self.segments();
        match (self.closed, p) {
            (false, 0) => [(0, 1.0), (0, 0.0)],
            (false, p) if p >= nseg => [(nseg - 1, 1.0), (nseg - 1, 0.0)],
            (_, p) => [((p + nseg - 1) % nseg, 0.5), (p % nseg, 0.5)],
        }
    }

    /// |S'| at a point: metres per unit theta (the speed is this times sqrt(b)).
    pub fn point_scale(&self, p: usize) -> f64 {
        self.point_segments(p)
            .iter()
            .map(|&(j, w)| w * self.speed_scale[j])
            .sum()
    }

    /// Signed curvature of segment j, (S' x S'') / |S'|^3 (1/m).
    pub fn curvature(&self, j: usize) -> f64 {
        let [dx, dy] = self.d1[j];
        let [ddx, ddy] = self.d2[j];
        (dx * ddy - dy * ddx) / self.speed_scale[j].powi(3)
    }
}
