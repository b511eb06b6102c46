//! Cubic B-splines of one variable on uniform knots: periodic (a closed lap)
//! or clamped (an open course whose end values are the first and last
//! control values). Every value is a convex combination of four control
//! values, so bounds on the control values bound the whole curve.
//!
//! Reference: L. Piegl and W. Tiller, *The NURBS Book* (1997), ch. 2
//! (algorithm A2.2 for the basis functions).

/// The four nonzero basis functions at one parameter value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Basis {
    /// Control indices.
    pub index: [usize; 4],
    /// Their weights (non-negative, summing to 1).
    pub weight: [f64; 4],
}

/// A cubic B-spline basis on `controls` control values over u in [0, spans].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CubicBSpline {
    controls: usize,
    periodic: bool,
}

impl CubicBSpline {
    /// A periodic basis: `controls` spans, u taken modulo `controls`.
    pub fn periodic(controls: usize) -> CubicBSpline {
        CubicBSpline {
            controls,
            periodic: true,
        }
    }

    /// A clamped basis: `controls - 3` spans, knots of multiplicity 4 at both ends.
    pub fn clamped(controls: usize) -> CubicBSpline {
        CubicBSpline {
            controls,
            periodic: false,
        }
    }

    /// Number of control values.
    pub fn controls(&self) -> usize {
        self.controls
    }

    /// Number of knot spans: the range of u.
    pub fn spans(&self) -> usize {
        if self.periodic {
            self.controls
        } else {
            self.controls - 3
        }
    }

    /// The basis at u.
    pub fn basis(&self, u: f64) -> Basis {
        let k = self.controls;
        if self.periodic {
            let u = u.rem_euclid(k as f64);
            let span = (u.floor() as usize).min(k - 1);
            let t = u - span as f64;
            let t2 = t * t;
            let t3 = t2 * t;
            let r = 1.0 - t;
            Basis {
                index: [0, 1, 2, 3].map(|j| (span + k + j - 1) % k),
                weight: [
                    r * r * r / 6.0,
                    (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
                    (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
                    t3 / 6.0,
                ],
            }
        } else {
            let spans = self.spans();
            let u = u.clamp(0.0, spans as f64);
            let span = (u.floor() as usize).min(spans - 1);
            // Knots t_i: 0 (i <= 3), i - 3, spans (i >= spans + 3).
            let knot = |i: isize| (i - 3).clamp(0, spans as isize) as f64;
            Basis {
                index: [0, 1, 2, 3].map(|j| span + j),
                weight: cox_de_boor(u, span as isize + 3, knot),
            }
        }
    }

    /// The value at u of the spline with control values `z`.
    pub fn value(&self, z: &[f64], u: f64) -> f64 {
        let b = self.basis(u);
        (0..4).map(|j| b.weight[j] * z[b.index[j]]).sum()
    }
}

/// A cubic B-spline on knots at any positions (Cox-de Boor, Piegl and
/// Tiller's algorithm A2.2): periodic over u in [0, range) with one control
/// value per break (the knots repeat with the period), or clamped on the
/// breaks 0 = b_0 < ... < b_m = range with `m + 3` control values. Inserting
/// breaks into a spline's (knot insertion) gives a space that holds every
/// spline of the old one exactly: [`KnotSpline::split`].
#[derive(Clone, Debug, PartialEq)]
pub struct KnotSpline {
    /// The breaks: periodic, the n knots in [0, range); clamped, from 0 to
    /// range inclusive.
    breaks: Vec<f64>,
    range: f64,
    periodic: bool,
}

impl KnotSpline {
    /// The knots of the uniform spline `uniform` (integer breaks).
    pub fn of_uniform(uniform: &CubicBSpline) -> KnotSpline {
        let spans = uniform.spans();
        let breaks = if uniform.periodic {
            (0..spans).map(|k| k as f64).collect()
        } else {
            (0..=spans).map(|k| k as f64).collect()
        };
        KnotSpline {
            breaks,
            range: spans as f64,
            periodic: uniform.periodic,
        }
    }

    /// Number of control values.
    pub fn controls(&self) -> usize {
        if self.periodic {
            self.breaks.len()
        } else {
            self.breaks.len() + 2
        }
    }

    /// Number of knot spans.
    pub fn spans(&self) -> usize {
        if self.periodic {
            self.breaks.len()
        } else {
            self.breaks.len() - 1
        }
    }

    /// The range of u.
    pub fn range(&self) -> f64 {
        self.range
    }

    /// The span of u (its index among [`KnotSpline::spans`]).
    pub fn span_of(&self, u: f64) -> usize {
        let u = if self.periodic {
            u.rem_euclid(self.range)
        } else {
            u.clamp(0.0, self.range)
        };
        self.breaks
            .partition_point(|&b| b <= u)
            .saturating_sub(1)
            .min(self.spans() - 1)
    }

    /// The same spline space with a break inserted in the middle of every
    /// span where `split` is true (one flag a span): every spline of this
    /// space is a spline of the new one.
    pub fn split(&self, split: &[bool]) -> KnotSpline {
        let mut breaks = Vec::with_capacity(2 * self.breaks.len());
        for (k, &halve) in split.iter().enumerate().take(self.spans()) {
            let a = self.breaks[k];
            breaks.push(a);
            if halve {
                let b = if k + 1 < self.breaks.len() {
                    self.breaks[k + 1]
                } else {
                    self.range
                };
                breaks.push(0.5 * (a + b));
            }
        }
        if !self.periodic {
            breaks.push(self.range);
        }
        KnotSpline {
            breaks,
            range: self.range,
            periodic: self.periodic,
        }
    }

    /// Knot t_i (any integer i: periodic knots repeat with the range;
    /// clamped ones have multiplicity 4 at both ends).
    fn knot(&self, i: isize) -> f64 {
        if self.periodic {
            let n = self.breaks.len() as isize;
            self.breaks[i.rem_euclid(n) as usize] + self.range * i.div_euclid(n) as f64
        } else {
            let m = self.breaks.len() as isize - 1;
            self.breaks[(i - 3).clamp(0, m) as usize]
        }
    }

    /// Where control value m's basis function peaks, about (the mean of
    /// its three inner knots, the Greville abscissa), in u.
    pub fn greville(&self, m: usize) -> f64 {
        let m = m as isize;
        // Control m has the knots t_m .. t_(m + 4).
        let g = (self.knot(m + 1) + self.knot(m + 2) + self.knot(m + 3)) / 3.0;
        if self.periodic {
            g.rem_euclid(self.range)
        } else {
            g
        }
    }

    /// The basis at u.
    pub fn basis(&self, u: f64) -> Basis {
        let (u, i) = if self.periodic {
            let u = u.rem_euclid(self.range);
            (u, self.span_of(u) as isize + self.breaks.len() as isize)
        } else {
            let u = u.clamp(0.0, self.range);
            (u, self.span_of(u) as isize + 3)
        };
        // Periodic: the span's knots shifted by one period (i = span + n),
        // u inside [t_i, t_(i+1)] once shifted the same.
        let shift = if self.periodic { self.range } else { 0.0 };
        let count = self.controls() as isize;
        Basis {
            index: [0, 1, 2, 3].map(|j| (i - 3 + j as isize).rem_euclid(count) as usize),
            weight: cox_de_boor(u + shift, i, |k| self.knot(k)),
        }
    }
}

/// The four nonzero cubic basis functions at u in the knot span
/// [t_i, t_(i+1)] of the knots `knot` (Piegl and Tiller's algorithm A2.2):
/// those of control values i - 3 to i.
fn cox_de_boor(u: f64, i: isize, knot: impl Fn(isize) -> f64) -> [f64; 4] {
    let mut n = [0.0; 4];
    let mut left = [0.0; 4];
    let mut right = [0.0; 4];
    n[0] = 1.0;
    for j in 1..4 {
        left[j] = u - knot(i + 1 - j as isize);
        right[j] = knot(i + j as isize) - u;
        let mut saved = 0.0;
        for r in 0..j {
            let denom = right[r + 1] + left[j - r];
            let temp = if denom > 0.0 { n[r] / denom } else { 0.0 };
            n[r] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        n[j] = saved;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_form_a_partition_of_unity_and_are_non_negative() {
        for sp in [CubicBSpline::periodic(12), CubicBSpline::clamped(12)] {
            for i in 0..=400 {
                let u = sp.spans() as f64 * i as f64 / 400.0;
                let b = sp.basis(u);
                assert!((b.weight.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                assert!(b.weight.iter().all(|&w| w >= -1e-15));
                assert!(b.index.iter().all(|&i| i < sp.controls()));
            }
        }
    }

    #[test]
    fn clamped_spline_starts_and_ends_at_its_end_controls_and_reproduces_lines() {
        let sp = CubicBSpline::clamped(9);
        // Greville abscissae of a clamped cubic: the control values of a
        // linear function make the spline that function.
        let greville: Vec<f64> = (0..9)
            .map(|m| {
                let knot = |i: isize| (i - 3).clamp(0, 6) as f64;
                (knot(m + 1) + knot(m + 2) + knot(m + 3)) / 3.0
            })
            .collect();
        let z: Vec<f64> = greville.iter().map(|g| 2.0 * g - 1.0).collect();
        assert!((sp.value(&z, 0.0) - z[0]).abs() < 1e-12);
        assert!((sp.value(&z, 6.0) - z[8]).abs() < 1e-12);
        for i in 0..=60 {
            let u = 6.0 * i as f64 / 60.0;
            assert!((sp.value(&z, u) - (2.0 * u - 1.0)).abs() < 1e-12);
        }
    }

    #[test]
    fn periodic_spline_of_a_constant_is_that_constant_and_wraps() {
        let sp = CubicBSpline::periodic(7);
        let z = vec![0.3; 7];
        for i in 0..50 {
            assert!((sp.value(&z, i as f64 * 0.37) - 0.3).abs() < 1e-12);
        }
        let z: Vec<f64> = (0..7).map(|i| (i as f64).sin()).collect();
        assert!((sp.value(&z, 0.25) - sp.value(&z, 7.25)).abs() < 1e-12);
    }
    #[test]
    fn knots_of_a_uniform_spline_give_its_basis() {
        // Clamped: the same control values; periodic: the same weights on
        // control values two places on (a convention of the indices).
        for sp in [CubicBSpline::periodic(11), CubicBSpline::clamped(11)] {
            let knots = KnotSpline::of_uniform(&sp);
            assert_eq!(knots.controls(), sp.controls());
            for i in 0..=300 {
                let u = sp.spans() as f64 * i as f64 / 300.0;
                let (a, b) = (sp.basis(u), knots.basis(u));
                for j in 0..4 {
                    let w = (0..4)
                        .filter(|&k| {
                            if sp.spans() == sp.controls() {
                                b.index[k] == (a.index[j] + 11 - 2) % 11
                            } else {
                                b.index[k] == a.index[j]
                            }
                        })
                        .map(|k| b.weight[k])
                        .sum::<f64>();
                    assert!((w - a.weight[j]).abs() < 1e-12, "u {u}: {a:?} {b:?}");
                }
            }
        }
    }

    #[test]
    fn a_split_spline_holds_every_spline_of_the_coarser_one() {
        // A spline on uneven knots, split in some spans: the coarse
        // spline's values are a spline of the split one, fitted exactly
        // by least squares at dense samples (every value inside the range
        // of the control values, the weights a partition of unity).
        for uniform in [CubicBSpline::periodic(10), CubicBSpline::clamped(10)] {
            let base = KnotSpline::of_uniform(&uniform);
            let coarse = base.split(&(0..base.spans()).map(|k| k % 3 == 0).collect::<Vec<_>>());
            let fine = coarse.split(&(0..coarse.spans()).map(|k| k % 2 == 1).collect::<Vec<_>>());
            assert!(fine.controls() > coarse.controls());
            let z: Vec<f64> = (0..coarse.controls())
                .map(|m| (m as f64 * 1.3).sin())
                .collect();
            let n = fine.controls();
            let samples = 40 * n;
            let us: Vec<f64> = (0..samples)
                .map(|i| fine.range() * i as f64 / (samples - 1) as f64)
                .collect();
            let mut normal = nalgebra::DMatrix::<f64>::zeros(n, n);
            let mut rhs = nalgebra::DVector::<f64>::zeros(n);
            for &u in &us {
                let b = fine.basis(u);
                assert!((b.weight.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                assert!(b.weight.iter().all(|&w| w >= -1e-15));
                let c = coarse.basis(u);
                let v: f64 = (0..4).map(|j| c.weight[j] * z[c.index[j]]).sum();
                for j in 0..4 {
                    rhs[b.index[j]] += b.weight[j] * v;
                    for k in 0..4 {
                        normal[(b.index[j], b.index[k])] += b.weight[j] * b.weight[k];
                    }
                }
            }
            let zf = normal.cholesky().expect("a full-rank fit").solve(&rhs);
            let worst = us
                .iter()
                .map(|&u| {
                    let (b, c) = (fine.basis(u), coarse.basis(u));
                    let vf: f64 = (0..4).map(|j| b.weight[j] * zf[b.index[j]]).sum();
                    let vc: f64 = (0..4).map(|j| c.weight[j] * z[c.index[j]]).sum();
                    (vf - vc).abs()
                })
                .fold(0.0, f64::max);
            assert!(worst < 1e-9, "largest misfit {worst}");
        }
    }
}
