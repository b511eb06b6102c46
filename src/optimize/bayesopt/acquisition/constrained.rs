//! Constraints: the probability that a line stays on the track, alone or
//! as a factor of another acquisition.

use super::ei::{mean_std_with_gradient, MIN_STD};
use super::AcquisitionFunction;
use crate::optimize::bayesopt::gp::Gp;
use crate::optimize::bayesopt::special::log_normal_cdf;

/// A constraint c(x) <= 0 modelled by its own GP, and which training points
/// satisfy it. The acquisition is multiplied by the probability of
/// feasibility Phi(-mu_c / sigma_c) (constrained EI).
///
/// Reference: J. Gardner et al., "Bayesian optimization with inequality
/// constraints", ICML 2014.
pub struct Feasibility<'a> {
    /// GP of the constraint value (feasible where <= 0).
    pub gp: &'a Gp,
    /// Whether each training point of the objective GP is feasible.
    pub feasible: Vec<bool>,
}

impl Feasibility<'_> {
    /// ln P(c(x) <= 0).
    pub fn log_probability(&self, x: &[f64]) -> f64 {
        let (m, v) = self.gp.predict(x);
        log_normal_cdf(-m / v.sqrt().max(MIN_STD))
    }

    /// ln P(c(x) <= 0) at many points, from one batched posterior.
    pub fn log_probability_batch(&self, xs: &[Vec<f64>]) -> Vec<f64> {
        let (means, vars) = self.gp.predict_batch(xs);
        means
            .iter()
            .zip(&vars)
            .map(|(m, v)| log_normal_cdf(-m / v.sqrt().max(MIN_STD)))
            .collect()
    }

    /// ln P(c(x) <= 0) and its gradient in x.
    pub fn log_probability_with_gradient(&self, x: &[f64]) -> (f64, Vec<f64>) {
        let (m, std, dm, dstd) = mean_std_with_gradient(self.gp, x);
        let z = -m / std;
        let lp = log_normal_cdf(z);
        // d ln Phi(z) / dz = phi(z) / Phi(z), formed in log space for large -z.
        let ratio = (-0.5 * z * z - 0.5 * (2.0 * std::f64::consts::PI).ln() - lp).exp();
        let grad = dm
            .iter()
            .zip(&dstd)
            .map(|(a, b)| ratio * (-a / std + m * b / (std * std)))
            .collect();
        (lp, grad)
    }
}

/// `inner` times the probability of feasibility, for an `inner` whose
/// `forward` is a logarithm (ln EI, ln NEI): `forward` is
/// `inner.forward + ln P(feasible)`, `value` is `inner.value · P(feasible)`.
///
/// Reference: J. Gardner et al., "Bayesian optimization with inequality
/// constraints", ICML 2014.
pub struct Constrained<'a, A> {
    /// The acquisition in log space.
    pub inner: A,
    /// The constraint model.
    pub feasibility: &'a Feasibility<'a>,
}

impl<A: AcquisitionFunction> AcquisitionFunction for Constrained<'_, A> {
    fn forward(&self, x: &[f64]) -> f64 {
        self.inner.forward(x) + self.feasibility.log_probability(x)
    }

    fn forward_with_gradient(&self, x: &[f64]) -> Option<(f64, Vec<f64>)> {
        let (v, mut g) = self.inner.forward_with_gradient(x)?;
        let (lp, gp) = self.feasibility.log_probability_with_gradient(x);
        g.iter_mut().zip(&gp).for_each(|(a, b)| *a += b);
        Some((v + lp, g))
    }

    fn forward_batch(&self, xs: &[Vec<f64>]) -> Vec<f64> {
        let inner = self.inner.forward_batch(xs);
        let lp = self.feasibility.log_probability_batch(xs);
        inner.iter().zip(&lp).map(|(a, b)| a + b).collect()
    }

    fn value(&self, x: &[f64]) -> f64 {
        self.inner.value(x) * self.feasibility.log_probability(x).exp()
    }
}

/// ln P(feasible) alone: the search for a first line on the track, before
/// there is a lap time to improve on (Gelbart et al. 2014, section 3);
/// `value` is the probability.
///
/// Reference: M. A. Gelbart, J. Snoek and R. P. Adams, "Bayesian
/// optimization with unknown constraints", UAI 2014.
pub struct ProbabilityOfFeasibility<'a> {
    /// The constraint model.
    pub feasibility: &'a Feasibility<'a>,
}

impl AcquisitionFunction for ProbabilityOfFeasibility<'_> {
    fn forward(&self, x: &[f64]) -> f64 {
        self.feasibility.log_probability(x)
    }

    fn forward_with_gradient(&self, x: &[f64]) -> Option<(f64, Vec<f64>)> {
        Some(self.feasibility.log_probability_with_gradient(x))
    }

    fn forward_batch(&self, xs: &[Vec<f64>]) -> Vec<f64> {
        self.feasibility.log_probability_batch(xs)
    }

    fn value(&self, x: &[f64]) -> f64 {
        self.forward(x).exp()
    }
}
