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
            let i = span as isize + 3;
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
            Basis {
                index: [0, 1, 2, 3].map(|j| span + j),
                weight: n,
            }
        }
    }

    /// The value at u of the spline with control values `z`.
    pub fn value(&self, z: &[f64], u: f64) -> f64 {
        let b = self.basis(u);
        (0..4).map(|j| b.weight[j] * z[b.index[j]]).sum()
    }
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
}
