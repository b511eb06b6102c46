//! Cubic splines through 2-D waypoints, parameterised by cumulative chord length.
//!
//! Two kinds: the *natural* spline (second derivative zero at both ends), as in
//! the paper's `Spline2D` (so that the same waypoints give the same path), and
//! the *periodic* spline, which closes the loop with continuous first and second
//! derivatives (the flying lap).
//!
//! Reference: C. de Boor, *A Practical Guide to Splines* (1978), ch. IV.

use super::Point;

/// A 1-D cubic spline y(t) on knots t_0 < ... < t_n, stored as the values and
/// second derivatives at the knots.
#[derive(Clone, Debug)]
struct Spline1 {
    t: Vec<f64>,
    y: Vec<f64>,
    m: Vec<f64>,
}

impl Spline1 {
    /// Natural spline: m_0 = m_n = 0; tridiagonal system by the Thomas algorithm.
    fn natural(t: &[f64], y: &[f64]) -> Spline1 {
        let n = t.len();
        let mut m = vec![0.0; n];
        if n > 2 {
            let k = n - 2; // interior unknowns m_1..m_{n-2}
            let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
            let mut diag = vec![0.0; k];
            let mut rhs = vec![0.0; k];
            for i in 0..k {
                diag[i] = 2.0 * (h[i] + h[i + 1]);
                rhs[i] = 6.0 * ((y[i + 2] - y[i + 1]) / h[i + 1] - (y[i + 1] - y[i]) / h[i]);
            }
            // Forward elimination; sub- and super-diagonal of row i are h[i], h[i+1].
            for i in 1..k {
                let f = h[i] / diag[i - 1];
                diag[i] -= f * h[i];
                rhs[i] -= f * rhs[i - 1];
            }
            m[k] = rhs[k - 1] / diag[k - 1];
            for i in (0..k - 1).rev() {
                m[i + 1] = (rhs[i] - h[i + 1] * m[i + 2]) / diag[i];
            }
        }
        Spline1 {
            t: t.to_vec(),
            y: y.to_vec(),
            m,
        }
    }

    /// Periodic spline on knots t_0..t_n where y_n = y_0 (y has n + 1 entries).
    /// Cyclic tridiagonal system solved by Sherman-Morrison.
    fn periodic(t: &[f64], y: &[f64]) -> Spline1 {
        let n = t.len() - 1; // number of intervals = number of unknowns
        let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
        let hm = |i: usize| h[(i + n - 1) % n];
        let ym = |i: usize| y[(i + n - 1) % n];
        // Row i: hm(i) m_{i-1} + 2(hm(i)+h_i) m_i + h_i m_{i+1} = rhs_i (indices mod n).
        let a: Vec<f64> = (0..n).map(hm).collect(); // sub-diagonal (a[0] wraps)
        let b: Vec<f64> = (0..n).map(|i| 2.0 * (hm(i) + h[i])).collect();
        let c: Vec<f64> = h.clone(); // super-diagonal (c[n-1] wraps)
        let r: Vec<f64> = (0..n)
            .map(|i| 6.0 * ((y[i + 1] - y[i]) / h[i] - (y[i] - ym(i)) / hm(i)))
            .collect();
        let mut m = cyclic_tridiagonal(&a, &b, &c, &r);
        m.push(m[0]);
        Spline1 {
            t: t.to_vec(),
            y: y.to_vec(),
            m,
        }
    }

    fn interval(&self, s: f64) -> usize {
        // Last knot index i with t_i <= s, kept inside 0..n-1.
        let n = self.t.len();
        match self.t.partition_point(|&ti| ti <= s) {
            0 => 0,
            i if i >= n => n - 2,
            i => i - 1,
        }
    }

    /// [`Spline1::interval`] of s, for an s at or past the one whose
    /// interval `from` is (walked on from it; updated).
    fn interval_after(&self, s: f64, from: &mut usize) -> usize {
        let last = self.t.len() - 2;
        while *from < last && self.t[*from + 1] <= s {
            *from += 1;
        }
        *from
    }

    /// Value, first and second derivative at s.
    fn eval(&self, s: f64) -> (f64, f64, f64) {
        self.eval_in(s, self.interval(s))
    }

    /// [`Spline1::eval`] in knot interval i.
    fn eval_in(&self, s: f64, i: usize) -> (f64, f64, f64) {
        let h = self.t[i + 1] - self.t[i];
        let (y0, y1, m0, m1) = (self.y[i], self.y[i + 1], self.m[i], self.m[i + 1]);
        let a = self.t[i + 1] - s;
        let b = s - self.t[i];
        let v = (m0 * a * a * a + m1 * b * b * b) / (6.0 * h)
            + (y0 / h - m0 * h / 6.0) * a
            + (y1 / h - m1 * h / 6.0) * b;
        let d1 = (-m0 * a * a + m1 * b * b) / (2.0 * h) - (y0 / h - m0 * h / 6.0)
            + (y1 / h - m1 * h / 6.0);
        let d2 = (m0 * a + m1 * b) / h;
        (v, d1, d2)
    }
}

/// Solves a cyclic tridiagonal system (a: sub-diagonal with a[0] the corner
/// entry, b: diagonal, c: super-diagonal with c[n-1] the corner entry).
fn cyclic_tridiagonal(a: &[f64], b: &[f64], c: &[f64], r: &[f64]) -> Vec<f64> {
    let n = b.len();
    if n == 1 {
        return vec![r[0] / (b[0] + a[0] + c[0])];
    }
    if n == 2 {
        // [b0, c0 + a0; a1 + c1, b1]
        let (p, q, s, t) = (b[0], c[0] + a[0], a[1] + c[1], b[1]);
        let det = p * t - q * s;
        return vec![(r[0] * t - q * r[1]) / det, (p * r[1] - s * r[0]) / det];
    }
    let gamma = -b[0];
    let mut bb = b.to_vec();
    bb[0] -= gamma;
    bb[n - 1] -= a[0] * c[n - 1] / gamma;
    let x = tridiagonal(a, &bb, c, r);
    let mut u = vec![0.0; n];
    u[0] = gamma;
    u[n - 1] = c[n - 1];
    let z = tridiagonal(a, &bb, c, &u);
    let v0 = 1.0;
    let vn = a[0] / gamma;
    let fact = (x[0] * v0 + x[n - 1] * vn) / (1.0 + z[0] * v0 + z[n - 1] * vn);
    x.iter().zip(&z).map(|(xi, zi)| xi - fact * zi).collect()
}

/// Thomas algorithm; a[0] and c[n-1] are ignored.
fn tridiagonal(a: &[f64], b: &[f64], c: &[f64], r: &[f64]) -> Vec<f64> {
    let n = b.len();
    let mut cp = vec![0.0; n];
    let mut dp = vec![0.0; n];
    cp[0] = c[0] / b[0];
    dp[0] = r[0] / b[0];
    for i in 1..n {
        let den = b[i] - a[i] * cp[i - 1];
        cp[i] = c[i] / den;
        dp[i] = (r[i] - a[i] * dp[i - 1]) / den;
    }
    let mut x = vec![0.0; n];
    x[n - 1] = dp[n - 1];
    for i in (0..n - 1).rev() {
        x[i] = dp[i] - cp[i] * x[i + 1];
    }
    x
}

/// A planar cubic spline through waypoints, parameterised by cumulative chord
/// length s (metres).
#[derive(Clone, Debug)]
pub struct Spline2 {
    x: Spline1,
    y: Spline1,
    periodic: bool,
}

/// A point on a spline with its derivatives with respect to the chord parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SplinePoint {
    /// Position (m).
    pub pos: Point,
    /// First derivative d pos / ds.
    pub d1: Point,
    /// Second derivative d^2 pos / ds^2.
    pub d2: Point,
}

impl SplinePoint {
    /// Heading of the tangent (rad).
    pub fn heading(&self) -> f64 {
        self.d1[1].atan2(self.d1[0])
    }

    /// Signed curvature (1/m), positive when turning left.
    pub fn curvature(&self) -> f64 {
        let [dx, dy] = self.d1;
        let [ddx, ddy] = self.d2;
        (dx * ddy - dy * ddx) / (dx * dx + dy * dy).powf(1.5)
    }
}

/// Cumulative chord lengths of a sequence of points (starts at 0).
pub fn chord_lengths(points: &[Point]) -> Vec<f64> {
    let mut s = Vec::with_capacity(points.len());
    let mut acc = 0.0;
    s.push(0.0);
    for w in points.windows(2) {
        acc += (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        s.push(acc);
    }
    s
}

impl Spline2 {
    /// Natural cubic spline through the waypoints in order. The caller makes
    /// sure there are at least two and that consecutive ones differ.
    pub fn natural(waypoints: &[Point]) -> Spline2 {
        let s = chord_lengths(waypoints);
        let xs: Vec<f64> = waypoints.iter().map(|p| p[0]).collect();
        let ys: Vec<f64> = waypoints.iter().map(|p| p[1]).collect();
        Spline2 {
            x: Spline1::natural(&s, &xs),
            y: Spline1::natural(&s, &ys),
            periodic: false,
        }
    }

    /// Periodic cubic spline through the waypoints as a closed loop (the last
    /// waypoint is joined back to the first; do not repeat the first).
    pub fn periodic(waypoints: &[Point]) -> Spline2 {
        let mut closed = waypoints.to_vec();
        closed.push(waypoints[0]);
        let s = chord_lengths(&closed);
        let xs: Vec<f64> = closed.iter().map(|p| p[0]).collect();
        let ys: Vec<f64> = closed.iter().map(|p| p[1]).collect();
        Spline2 {
            x: Spline1::periodic(&s, &xs),
            y: Spline1::periodic(&s, &ys),
            periodic: true,
        }
    }

    /// Periodic cubic spline through `values` (a closed loop, the first not
    /// repeated) at the given parameters: `knots[i]` for value i, and
    /// `knots[n]` where the loop closes.
    pub fn periodic_at(values: &[Point], knots: &[f64]) -> Spline2 {
        let mut closed = values.to_vec();
        closed.push(values[0]);
        let xs: Vec<f64> = closed.iter().map(|p| p[0]).collect();
        let ys: Vec<f64> = closed.iter().map(|p| p[1]).collect();
        Spline2 {
            x: Spline1::periodic(knots, &xs),
            y: Spline1::periodic(knots, &ys),
            periodic: true,
        }
    }

    /// Total chord length of the parameter range (m).
    pub fn length(&self) -> f64 {
        *self.x.t.last().expect("a spline has knots")
    }

    /// The point at parameter s (wrapped into range for a periodic spline).
    pub fn eval(&self, s: f64) -> SplinePoint {
        let s = if self.periodic {
            s.rem_euclid(self.length())
        } else {
            s
        };
        let (x, dx, ddx) = self.x.eval(s);
        let (y, dy, ddy) = self.y.eval(s);
        SplinePoint {
            pos: [x, y],
            d1: [dx, dy],
            d2: [ddx, ddy],
        }
    }

    /// The paper's re-sampling of an open spline: `linspace(0, s_end - 1e-3, n)`,
    /// as its code does, stopping a millimetre short of the end.
    pub fn resample_open(&self, n: usize) -> Vec<SplinePoint> {
        let end = self.length() - 1e-3;
        self.eval_rising((0..n).map(|i| end * i as f64 / (n - 1) as f64))
    }

    /// n equally spaced points around a closed spline, starting at s = 0; the
    /// point after the last is the first again.
    pub fn resample_closed(&self, n: usize) -> Vec<SplinePoint> {
        let len = self.length();
        self.eval_rising((0..n).map(|i| len * i as f64 / n as f64))
    }

    /// [`Spline2::eval`] at arc lengths that do not fall, in [0, length]
    /// on a closed spline: the same points, each knot interval found by
    /// walking on from the last one's instead of a search from the start.
    fn eval_rising(&self, s: impl Iterator<Item = f64>) -> Vec<SplinePoint> {
        let mut k = 0;
        s.map(|s| {
            if self.periodic && !(0.0..self.length()).contains(&s) {
                return self.eval(s);
            }
            // x and y share their knots (the chord lengths).
            let i = self.x.interval_after(s, &mut k);
            let (x, dx, ddx) = self.x.eval_in(s, i);
            let (y, dy, ddy) = self.y.eval_in(s, i);
            SplinePoint {
                pos: [x, y],
                d1: [dx, dy],
                d2: [ddx, ddy],
            }
        })
        .collect()
    }

    /// Where the points of [`Spline2::resample_closed`] lie among the
    /// waypoints: for each, the index of the waypoint it follows and the
    /// fraction of the way to the next (by the chord parameter).
    pub fn resample_closed_knots(&self, n: usize) -> Vec<(usize, f64)> {
        let len = self.length();
        let t = &self.x.t;
        (0..n)
            .map(|i| {
                let s = len * i as f64 / n as f64;
                let k = self.x.interval(s);
                (k, (s - t[k]) / (t[k + 1] - t[k]))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_spline_reproduces_a_straight_line_exactly() {
        let pts = [[0.0, 0.0], [1.0, 2.0], [3.0, 6.0], [3.5, 7.0]];
        let sp = Spline2::natural(&pts);
        for i in 0..=20 {
            let s = sp.length() * i as f64 / 20.0;
            let p = sp.eval(s).pos;
            assert!((p[1] - 2.0 * p[0]).abs() < 1e-12);
            assert!((sp.eval(s).d2[0]).abs() < 1e-12);
        }
    }

    #[test]
    fn natural_spline_interpolates_and_has_zero_end_curvature() {
        let pts = [[0.0, 0.0], [1.0, 1.0], [2.0, 0.0], [3.0, 1.5], [4.0, -1.0]];
        let sp = Spline2::natural(&pts);
        let s = chord_lengths(&pts);
        for (p, si) in pts.iter().zip(&s) {
            let q = sp.eval(*si).pos;
            assert!((q[0] - p[0]).abs() < 1e-12 && (q[1] - p[1]).abs() < 1e-12);
        }
        assert!(sp.eval(0.0).d2[0].abs() < 1e-12);
        assert!(sp.eval(sp.length()).d2[1].abs() < 1e-12);
        // C2 continuity across an interior knot.
        let a = sp.eval(s[2] - 1e-9);
        let b = sp.eval(s[2] + 1e-9);
        assert!((a.d2[1] - b.d2[1]).abs() < 1e-6);
        assert!((a.d1[1] - b.d1[1]).abs() < 1e-6);
    }

    #[test]
    fn resampling_gives_the_points_of_eval_at_the_same_arc_lengths() {
        // Uneven waypoints, so that several samples share a knot interval
        // and some intervals hold none: the walked interval must be the
        // searched one at every sample.
        let pts: Vec<Point> = (0..13)
            .map(|i| {
                let a = std::f64::consts::TAU * (i as f64 + 0.4 * (i % 3) as f64) / 13.0;
                [(3.0 + a.sin()) * a.cos(), 2.0 * a.sin()]
            })
            .collect();
        for n in [7, 50, 401] {
            let closed = Spline2::periodic(&pts);
            let len = closed.length();
            for (i, p) in closed.resample_closed(n).iter().enumerate() {
                assert_eq!(
                    *p,
                    closed.eval(len * i as f64 / n as f64),
                    "closed, n {n}, {i}"
                );
            }
            let open = Spline2::natural(&pts);
            let end = open.length() - 1e-3;
            for (i, p) in open.resample_open(n).iter().enumerate() {
                let s = end * i as f64 / (n - 1) as f64;
                assert_eq!(*p, open.eval(s), "open, n {n}, {i}");
            }
        }
    }

    #[test]
    fn periodic_spline_through_a_regular_polygon_is_nearly_a_circle() {
        let r = 2.0;
        let n = 24;
        let pts: Vec<Point> = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        let sp = Spline2::periodic(&pts);
        for p in sp.resample_closed(97) {
            let rad = p.pos[0].hypot(p.pos[1]);
            assert!((rad - r).abs() < 1e-4 * r, "radius {rad}");
            assert!((p.curvature() - 1.0 / r).abs() < 1e-2 / r);
        }
        // Closed with continuous derivatives at the seam.
        let a = sp.eval(sp.length() - 1e-9);
        let b = sp.eval(0.0);
        for k in 0..2 {
            assert!((a.pos[k] - b.pos[k]).abs() < 1e-8);
            assert!((a.d1[k] - b.d1[k]).abs() < 1e-6);
            assert!((a.d2[k] - b.d2[k]).abs() < 1e-5);
        }
    }

    #[test]
    fn cyclic_solver_matches_a_dense_solve() {
        let a = [0.3, 1.0, 0.5, 0.7, 0.2];
        let b = [4.0, 5.0, 3.5, 4.2, 3.9];
        let c = [1.1, 0.4, 0.9, 0.6, 0.8];
        let r = [1.0, -2.0, 0.5, 3.0, -1.0];
        let x = cyclic_tridiagonal(&a, &b, &c, &r);
        let n = 5;
        for i in 0..n {
            let lhs = a[i] * x[(i + n - 1) % n] + b[i] * x[i] + c[i] * x[(i + 1) % n];
            assert!((lhs - r[i]).abs() < 1e-12, "row {i}");
        }
    }
}
