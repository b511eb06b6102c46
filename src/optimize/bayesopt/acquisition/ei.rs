//! Expected improvement and its logarithm.
//!
//! With posterior mean μ and standard deviation σ of the lap time at x and the
//! best lap time so far `best`, the improvement is `max(0, best − f)` and
//!
//! ```text
//! z = (best − μ) / σ,   EI = σ h(z),   h(z) = φ(z) + z Φ(z),
//! ln EI = ln h(z) + ln σ
//! ```
//!
//! with `ln h` from [`crate::optimize::bayesopt::special::log_h`], finite far below the
//! incumbent.
//!
//! Reference: D. R. Jones, M. Schonlau and W. J. Welch, "Efficient global
//! optimization of expensive black-box functions", J. Global Optim. 1998 (EI);
//! S. Ament et al., "Unexpected improvements to expected improvement for
//! Bayesian optimization", NeurIPS 2023 (log-EI).

use super::AcquisitionFunction;
use crate::optimize::bayesopt::gp::Gp;
use crate::optimize::bayesopt::special::{log_h, log_normal_cdf, normal_cdf, normal_pdf};

/// Posterior standard deviations below this (seconds) are treated as this.
pub(crate) const MIN_STD: f64 = 1e-12;

/// Expected improvement `E[max(0, best − f)]` for f ~ N(mean, std²), in the
/// units of `best` (seconds); `max(0, best − mean)` when std ≤ 0.
pub fn expected_improvement(mean: f64, std: f64, best: f64) -> f64 {
    if std.is_nan() || std <= 0.0 {
        return (best - mean).max(0.0);
    }
    let z = (best - mean) / std;
    if z > -1.0 {
        std * (normal_pdf(z) + z * normal_cdf(z))
    } else {
        std * log_h(z).exp()
    }
}

/// ln EI, finite and smooth far from the incumbent (see module docs); with
/// std ≤ 0 it is `ln max(0, best − mean)`, possibly −∞.
pub fn log_expected_improvement(mean: f64, std: f64, best: f64) -> f64 {
    if std.is_nan() || std <= 0.0 {
        return (best - mean).max(0.0).ln();
    }
    log_h((best - mean) / std) + std.ln()
}

/// ln EI and its partial derivatives `(ln EI, ∂/∂mean, ∂/∂std)`; std must be > 0.
pub fn log_expected_improvement_with_gradient(mean: f64, std: f64, best: f64) -> (f64, f64, f64) {
    let z = (best - mean) / std;
    let lh = log_h(z);
    // d ln h / dz = Φ(z) / h(z), formed in log space to survive z ≪ 0.
    let r = (log_normal_cdf(z) - lh).exp();
    (lh + std.ln(), -r / std, (1.0 - z * r) / std)
}

/// Posterior mean and standard deviation (floored at `MIN_STD`, where its
/// gradient is zero) with their gradients in x.
pub fn mean_std_with_gradient(gp: &Gp, x: &[f64]) -> (f64, f64, Vec<f64>, Vec<f64>) {
    let (m, v, dm, dv) = gp.predict_with_gradient(x);
    let raw_std = v.sqrt();
    let dstd = dv
        .iter()
        .map(|b| {
            if raw_std > MIN_STD {
                b / (2.0 * raw_std)
            } else {
                0.0
            }
        })
        .collect();
    (m, raw_std.max(MIN_STD), dm, dstd)
}

/// Expected improvement (seconds) over the incumbent lap time `best` of the
/// lap-time GP: `forward` is EI itself.
pub struct ExpectedImprovement<'a> {
    /// GP of the lap time.
    pub gp: &'a Gp,
    /// Incumbent lap time (s).
    pub best: f64,
}

impl AcquisitionFunction for ExpectedImprovement<'_> {
    fn forward(&self, x: &[f64]) -> f64 {
        let (m, v) = self.gp.predict(x);
        expected_improvement(m, v.sqrt().max(MIN_STD), self.best)
    }

    fn forward_with_gradient(&self, x: &[f64]) -> Option<(f64, Vec<f64>)> {
        let (m, std, dm, dstd) = mean_std_with_gradient(self.gp, x);
        let z = (self.best - m) / std;
        // dEI/dμ = −Φ(z), dEI/dσ = φ(z).
        let (cdf, pdf) = (normal_cdf(z), normal_pdf(z));
        let grad = dm
            .iter()
            .zip(&dstd)
            .map(|(a, b)| -cdf * a + pdf * b)
            .collect();
        Some((expected_improvement(m, std, self.best), grad))
    }

    fn forward_batch(&self, xs: &[Vec<f64>]) -> Vec<f64> {
        let (means, vars) = self.gp.predict_batch(xs);
        means
            .iter()
            .zip(&vars)
            .map(|(m, v)| expected_improvement(*m, v.sqrt().max(MIN_STD), self.best))
            .collect()
    }
}

/// ln EI over the incumbent lap time `best` (what `ei` maximises); `value`
/// is EI in seconds.
pub struct LogExpectedImprovement<'a> {
    /// GP of the lap time.
    pub gp: &'a Gp,
    /// Incumbent lap time (s).
    pub best: f64,
}

impl AcquisitionFunction for LogExpectedImprovement<'_> {
    fn forward(&self, x: &[f64]) -> f64 {
        let (m, v) = self.gp.predict(x);
        log_expected_improvement(m, v.sqrt().max(MIN_STD), self.best)
    }

    fn forward_with_gradient(&self, x: &[f64]) -> Option<(f64, Vec<f64>)> {
        let (m, std, dm, dstd) = mean_std_with_gradient(self.gp, x);
        let (lv, d_mean, d_std) = log_expected_improvement_with_gradient(m, std, self.best);
        let grad = dm
            .iter()
            .zip(&dstd)
            .map(|(a, b)| d_mean * a + d_std * b)
            .collect();
        Some((lv, grad))
    }

    fn forward_batch(&self, xs: &[Vec<f64>]) -> Vec<f64> {
        let (means, vars) = self.gp.predict_batch(xs);
        means
            .iter()
            .zip(&vars)
            .map(|(m, v)| log_expected_improvement(*m, v.sqrt().max(MIN_STD), self.best))
            .collect()
    }

    fn value(&self, x: &[f64]) -> f64 {
        ExpectedImprovement {
            gp: self.gp,
            best: self.best,
        }
        .forward(x)
    }
}

#[cfg(test)]
mod tests {
    use super::super::maximize::tests::bowl_gp;
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    /// EI by Simpson's rule: σ ∫₀^∞ t φ(t − z) dt, with t the improvement in σ.
    fn ei_by_quadrature(mean: f64, std: f64, best: f64) -> f64 {
        let z = (best - mean) / std;
        let upper = z.max(0.0) + 12.0;
        let steps = 40_000;
        let h = upper / steps as f64;
        let g = |t: f64| t * (-0.5 * (t - z) * (t - z)).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let mut s = g(0.0) + g(upper);
        for i in 1..steps {
            s += g(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
        }
        std * s * h / 3.0
    }

    #[test]
    fn expected_improvement_and_its_log_match_quadrature() {
        let (best, std) = (10.0, 0.3);
        for i in 0..=26 {
            let z = -10.0 + 0.5 * i as f64;
            let mean = best - z * std;
            let truth = ei_by_quadrature(mean, std, best);
            let ei = expected_improvement(mean, std, best);
            assert!(rel(ei, truth) < 1e-8, "EI at z={z}: {ei} vs {truth}");
            let log_ei = log_expected_improvement(mean, std, best);
            assert!((log_ei - truth.ln()).abs() < 1e-8, "log-EI at z={z}");
        }
        assert_eq!(expected_improvement(9.0, 0.0, 10.0), 1.0);
        assert_eq!(expected_improvement(11.0, 0.0, 10.0), 0.0);
    }

    #[test]
    fn log_expected_improvement_is_finite_and_monotone_down_to_z_minus_40() {
        let (best, std) = (0.0, 1.0);
        let mut previous = f64::INFINITY;
        for i in 0..=900 {
            let z = 5.0 - 0.05 * i as f64;
            let v = log_expected_improvement(best - z * std, std, best);
            assert!(v.is_finite(), "z={z}");
            assert!(v < previous, "not decreasing at z={z}");
            previous = v;
        }
        assert!(previous < -800.0);
    }

    #[test]
    fn log_expected_improvement_gradient_matches_finite_differences() {
        for z in [-30.0, -5.0, -1.0, -0.3, 0.0, 1.5, 4.0] {
            let (best, std) = (3.0, 0.7);
            let mean = best - z * std;
            let (_, dm, ds) = log_expected_improvement_with_gradient(mean, std, best);
            let h = 1e-6;
            let fm = (log_expected_improvement(mean + h, std, best)
                - log_expected_improvement(mean - h, std, best))
                / (2.0 * h);
            let fs = (log_expected_improvement(mean, std + h, best)
                - log_expected_improvement(mean, std - h, best))
                / (2.0 * h);
            assert!(rel(dm, fm) < 1e-6, "z={z}: {dm} vs {fm}");
            assert!(rel(ds, fs) < 1e-6, "z={z}: {ds} vs {fs}");
        }
    }

    #[test]
    fn batched_ei_equals_the_per_point_values_and_the_gradient_matches_finite_differences() {
        let gp = bowl_gp();
        let best = 5.01;
        let xs: Vec<Vec<f64>> = (0..50)
            .map(|i| vec![(i as f64 * 0.137).fract(), (i as f64 * 0.311).fract()])
            .collect();
        let ei = ExpectedImprovement { gp: &gp, best };
        let log_ei = LogExpectedImprovement { gp: &gp, best };
        for (a, x) in ei.forward_batch(&xs).iter().zip(&xs) {
            assert!((a - ei.forward(x)).abs() <= 1e-12 * (1e-12 + ei.forward(x)));
        }
        for (a, x) in log_ei.forward_batch(&xs).iter().zip(&xs) {
            assert!(
                (a - log_ei.forward(x)).abs() <= 1e-9 * (1.0 + a.abs()),
                "{a}"
            );
            assert!((log_ei.value(x) - ei.forward(x)).abs() <= 1e-15);
        }
        let x = [0.45, 0.5];
        let (v, g) = ei.forward_with_gradient(&x).expect("gradient");
        assert_eq!(v, ei.forward(&x));
        for j in 0..2 {
            let h = 1e-6;
            let (mut p, mut m) = (x, x);
            p[j] += h;
            m[j] -= h;
            let fd = (ei.forward(&p) - ei.forward(&m)) / (2.0 * h);
            assert!(rel(g[j], fd) < 1e-5, "{} vs {fd}", g[j]);
        }
    }
}
