//! Gaussian-process regression of lap time over node offsets (the surrogate of
//! Jain & Morari's Algorithm 2).
//!
//! Inputs are points `x` in the unit box `[0, 1]^d` (the caller scales the
//! offsets); outputs `y` are lap times in seconds. The outputs are
//! standardised, `z = (y - ȳ) / s_y` (sample standard deviation, replaced by 1
//! when all `y` are equal or there is one point), and the model in that space is
//!
//! ```text
//! f ~ GP(c, k),   z_i = f(x_i) + ε_i,   ε_i ~ N(0, σ_n²),
//! k(x, x') = σ_f² (1 + √5 r + 5 r² / 3) exp(-√5 r),
//! r² = Σ_j (x_j - x'_j)² / ℓ_j²          (ARD Matérn-5/2, one ℓ_j per input)
//! ```
//!
//! with a constant mean `c` that is fitted as a hyperparameter (as BoTorch's
//! `ConstantMean`), and `σ_n² ≥ noise_floor`. Predictions are of the latent
//! `f`, mapped back to seconds: mean `ȳ + s_y μ_z`, variance `s_y² σ_z²`.
//!
//! Hyperparameters `θ = (ln ℓ_1..ln ℓ_d, ln σ_f², ln σ_n², c)` maximise the
//! log marginal likelihood plus log priors (MAP, as BoTorch's `SingleTaskGP`
//! with its classic priors):
//!
//! ```text
//! L(θ) = -½ (z - c)ᵀ K⁻¹ (z - c) - ½ ln|K| - n/2 ln 2π,   K = K_f + σ_n² I,
//! ∂L/∂θ_k = ½ tr((α αᵀ - K⁻¹) ∂K/∂θ_k),   ∂L/∂c = 1ᵀ α,   α = K⁻¹ (z - c),
//! ℓ_j ~ Gamma(3, 6),  σ_f² ~ Gamma(2, 0.15),  σ_n² ~ Gamma(1.1, 0.05)   (rate form),
//! ```
//!
//! the priors taken on the parameter value (no Jacobian of the log map, as
//! GPyTorch does) and dropped of their normalising constants. The search is a
//! projected L-BFGS ([`crate::optimize::bounded::minimize_box`]) in a box of log-parameters
//! (ℓ ∈ [1e-3, 1e3], σ_f² ∈ [1e-4, 1e4], σ_n² ∈ [floor, 10], |c| ≤ 10 by
//! default), from the warm start alone (the search loop refits from its last
//! fit) or, cold, from a default plus a deterministic restart. Between fits
//! [`Gp::extended`] conditions on new points with the same hyperparameters
//! by appending rows to the Cholesky factor.
//!
//! Every factorisation adds jitter `(0, 1e-9, …, 1e-3) × mean diag(K)` until
//! the Cholesky factor exists with pivots above `1e-13 × mean diag(K)`; the
//! jitter is recorded and treated as extra noise.
//!
//! Reference: C. E. Rasmussen and C. K. I. Williams, *Gaussian Processes for
//! Machine Learning*, MIT Press 2006, ch. 2 and 5 (alg. 2.1, eq. 5.9);
//! M. Balandat et al., *BoTorch*, NeurIPS 2020 (SingleTaskGP defaults).

mod kernel;
mod likelihood;
mod linalg;
mod model;
mod settings;
#[cfg(test)]
mod tests;

pub(crate) use linalg::forward_substitution;
pub use linalg::{cholesky_lower, cholesky_with_jitter};
pub use model::Gp;
pub use settings::{GpError, GpSettings, Hyperparameters};
