//! What a fit takes: its settings (BoTorch's `SingleTaskGP` defaults), the
//! hyperparameters, and why a Gaussian process could not be built.

use serde::{Deserialize, Serialize};

/// Why a Gaussian process could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpError {
    /// The data or hyperparameters are unusable (empty, ragged, non-finite).
    #[error("Bad input data: {0}")]
    BadInput(String),
    /// The kernel matrix stayed numerically singular with the largest jitter.
    #[error("kernel matrix is not positive definite even with jitter {jitter:e}")]
    NotPositiveDefinite {
        /// Largest absolute jitter that was tried (standardised units).
        jitter: f64,
    },
}

/// Settings of a fit; the defaults follow BoTorch's `SingleTaskGP`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GpSettings {
    /// Lower bound on the noise variance σ_n², standardised units (default 1e-6).
    pub noise_floor: f64,
    /// Upper bound on the noise variance σ_n², standardised units (default 10).
    pub noise_ceiling: f64,
    /// Iteration limit of the L-BFGS search, per start (default 60).
    pub max_iters: usize,
    /// Extra deterministic starts of a cold fit, besides the default (default 1).
    pub restarts: usize,
    /// Extra starts of a warm-started fit, besides the warm start (default 0):
    /// the search loop refits from the previous optimum.
    pub warm_restarts: usize,
    /// Bounds of every length scale ℓ_j, unit-box units (default [1e-3, 1e3]).
    pub lengthscale_bounds: (f64, f64),
    /// Bounds of the output scale σ_f², standardised units (default [1e-4, 1e4]).
    pub outputscale_bounds: (f64, f64),
    /// Bound on |c|, the constant mean, standardised units (default 10).
    pub mean_bound: f64,
    /// Add the Gamma log priors to the objective (default true).
    pub use_priors: bool,
    /// Seed of the restart points, so a fit is deterministic (default 0).
    pub seed: u64,
}

impl Default for GpSettings {
    fn default() -> Self {
        Self {
            noise_floor: 1e-6,
            noise_ceiling: 10.0,
            max_iters: 60,
            restarts: 1,
            warm_restarts: 0,
            lengthscale_bounds: (1e-3, 1e3),
            outputscale_bounds: (1e-4, 1e4),
            mean_bound: 10.0,
            use_priors: true,
            seed: 0,
        }
    }
}

/// Kernel and likelihood parameters, in log space where they are positive.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hyperparameters {
    /// ln ℓ_j, one per input dimension (unit-box units).
    pub log_lengthscales: Vec<f64>,
    /// ln σ_f², the kernel variance in standardised units.
    pub log_outputscale: f64,
    /// ln σ_n², the noise variance in standardised units.
    pub log_noise: f64,
    /// Constant prior mean c in standardised units.
    pub mean: f64,
}

impl Hyperparameters {
    /// The starting point used when no warm start is given: ℓ = ln 2 (GPyTorch's
    /// initial softplus(0)), σ_f² = 1, σ_n² = 1e-2, c = 0.
    pub fn default_for_dim(dim: usize) -> Self {
        Self {
            log_lengthscales: vec![std::f64::consts::LN_2.ln(); dim],
            log_outputscale: 0.0,
            log_noise: (1e-2f64).ln(),
            mean: 0.0,
        }
    }

    /// Flat parameter vector `(ln ℓ, ln σ_f², ln σ_n², c)`, the order of gradients.
    pub fn to_vec(&self) -> Vec<f64> {
        let mut v = self.log_lengthscales.clone();
        v.extend([self.log_outputscale, self.log_noise, self.mean]);
        v
    }

    /// Inverse of [`Hyperparameters::to_vec`] for `dim` inputs; `v.len()` must
    /// be `dim + 3` (internal use only).
    pub(super) fn from_vec(v: &[f64], dim: usize) -> Self {
        Self {
            log_lengthscales: v[..dim].to_vec(),
            log_outputscale: v[dim],
            log_noise: v[dim + 1],
            mean: v[dim + 2],
        }
    }
}
