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
//! projected L-BFGS ([`super::bounded::minimize_box`]) in a box of log-parameters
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

use super::bounded::minimize_box;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

const SQRT5: f64 = 2.236_067_977_499_79;
const LN_2PI: f64 = 1.837_877_066_409_345_5;
/// Relative jitters tried, in order, when a kernel matrix is factorised.
const JITTERS: [f64; 8] = [0.0, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3];
/// Smallest accepted squared Cholesky pivot, relative to the mean diagonal.
const MIN_PIVOT: f64 = 1e-13;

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
    fn from_vec(v: &[f64], dim: usize) -> Self {
        Self {
            log_lengthscales: v[..dim].to_vec(),
            log_outputscale: v[dim],
            log_noise: v[dim + 1],
            mean: v[dim + 2],
        }
    }
}

/// A Gaussian process conditioned on training data with fixed hyperparameters.
#[derive(Clone, Debug)]
pub struct Gp {
    x: Vec<Vec<f64>>,
    /// `x` dimension-major (`j * n + i`), for the kernel against all of it.
    cols: Vec<f64>,
    y: Vec<f64>,
    hyper: Hyperparameters,
    y_mean: f64,
    y_std: f64,
    inv_ell2: Vec<f64>,
    outputscale: f64,
    /// σ_n² plus jitter, standardised units.
    effective_noise: f64,
    jitter: f64,
    l: DMatrix<f64>,
    /// `L⁻¹ K_f` (noise-free kernel of the training points), standardised units.
    v_train: DMatrix<f64>,
    alpha: DVector<f64>,
    lml: f64,
    log_posterior: f64,
}

/// Standardised training data, shared by all evaluations of one fit.
struct Data {
    n: usize,
    d: usize,
    z: DVector<f64>,
    /// The inputs, point-major (`a * d + j`).
    rows: Vec<f64>,
}

impl Data {
    fn new(x: &[Vec<f64>], y: &[f64]) -> Result<(Self, f64, f64), GpError> {
        let (n, d) = validate(x, y)?;
        let (y_mean, y_std) = standardisation(y);
        let z = DVector::from_iterator(n, y.iter().map(|v| (v - y_mean) / y_std));
        let rows = x.concat();
        Ok((Self { n, d, z, rows }, y_mean, y_std))
    }
}

/// The points `x` (each of `d` coordinates) dimension-major: `j * n + a`.
fn dimension_major(x: &[Vec<f64>], d: usize) -> Vec<f64> {
    let n = x.len();
    let mut cols = vec![0.0; n * d];
    for (a, xa) in x.iter().enumerate() {
        for (j, v) in xa.iter().enumerate() {
            cols[j * n + a] = *v;
        }
    }
    cols
}

/// `out[b] = Σ_j (p_j − cols[j n + b])² w_j` over `b` in `range`, the
/// scaled squared distances from `p` to the points of the dimension-major
/// `cols` (`n` points): the same operations in the same order as
/// [`kernel_unit`]'s sum for each pair, done for all `b` at once (which
/// vectorises).
#[inline]
fn scaled_sq_dists(
    p: &[f64],
    cols: &[f64],
    n: usize,
    inv_ell2: &[f64],
    range: std::ops::Range<usize>,
    out: &mut [f64],
) {
    out.iter_mut().for_each(|v| *v = 0.0);
    for (j, (pj, w)) in p.iter().zip(inv_ell2).enumerate() {
        let col = &cols[j * n + range.start..j * n + range.end];
        for (o, q) in out.iter_mut().zip(col) {
            let diff = pj - q;
            *o += diff * diff * w;
        }
    }
}

/// Number of points and input dimension of training data, or what is wrong
/// with it (empty, ragged, non-finite).
fn validate(x: &[Vec<f64>], y: &[f64]) -> Result<(usize, usize), GpError> {
    let n = x.len();
    if n == 0 {
        return Err(GpError::BadInput("no training points".into()));
    }
    if y.len() != n {
        return Err(GpError::BadInput(format!(
            "{} inputs but {} outputs",
            n,
            y.len()
        )));
    }
    let d = x[0].len();
    if d == 0 {
        return Err(GpError::BadInput("inputs have zero dimensions".into()));
    }
    for (i, xi) in x.iter().enumerate() {
        if xi.len() != d {
            return Err(GpError::BadInput(format!(
                "input {i} has {} dimensions, expected {d}",
                xi.len()
            )));
        }
        if xi.iter().any(|v| !v.is_finite()) {
            return Err(GpError::BadInput(format!("input {i} is not finite")));
        }
    }
    if let Some(i) = y.iter().position(|v| !v.is_finite()) {
        return Err(GpError::BadInput(format!("output {i} is not finite")));
    }
    Ok((n, d))
}

/// Mean and sample standard deviation of `y`, the latter replaced by 1 when it
/// is not usable (one point, or all equal up to rounding).
fn standardisation(y: &[f64]) -> (f64, f64) {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    if y.len() < 2 {
        return (mean, 1.0);
    }
    let var = y.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0);
    let std = var.sqrt();
    if std > 1e-12 * mean.abs().max(1.0) {
        (mean, std)
    } else {
        (mean, 1.0)
    }
}

/// Matérn-5/2 value and `-(1/r) dk/dr` (finite at r = 0) for unit variance.
#[inline]
fn matern52(r: f64) -> (f64, f64) {
    let e = (-SQRT5 * r).exp();
    let k = (1.0 + SQRT5 * r + 5.0 / 3.0 * r * r) * e;
    let dk = 5.0 / 3.0 * (1.0 + SQRT5 * r) * e;
    (k, dk)
}

/// Lower Cholesky factor ([`cholesky_lower`]) of a symmetric matrix with the smallest jitter
/// `(0, 1e-9, …, 1e-3) × mean diagonal` that gives pivots above `1e-13 × mean
/// diagonal`; returns the factor and the absolute jitter added.
/// The lower Cholesky factor of the symmetric `m` (its lower triangle
/// read), with a zero upper triangle; `None` where a pivot is not positive.
/// nalgebra's left-looking algorithm (`Cholesky::new`), the same operations
/// in the same order, so bit-identical, on contiguous column slices (which
/// vectorise) instead of its strided generic loops.
pub fn cholesky_lower(mut m: DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = m.nrows();
    assert_eq!(n, m.ncols(), "the matrix must be square");
    let s = m.as_mut_slice();
    for j in 0..n {
        let (done, rest) = s.split_at_mut(j * n);
        let col_j = &mut rest[j..n];
        for k in 0..j {
            let factor = done[k * n + j];
            let col_k = &done[k * n + j..(k + 1) * n];
            for (y, x) in col_j.iter_mut().zip(col_k) {
                *y -= factor * x;
            }
        }
        let diag = col_j[0];
        if diag.is_nan() || diag <= 0.0 {
            return None;
        }
        let denom = diag.sqrt();
        col_j[0] = denom;
        col_j[1..].iter_mut().for_each(|v| *v /= denom);
    }
    m.fill_upper_triangle(0.0, 1);
    Some(m)
}

pub fn cholesky_with_jitter(k: &DMatrix<f64>) -> Result<(DMatrix<f64>, f64), GpError> {
    let n = k.nrows();
    let scale = (k.trace() / n as f64).abs().max(f64::MIN_POSITIVE);
    if !k.iter().all(|v| v.is_finite()) {
        return Err(GpError::BadInput("kernel matrix is not finite".into()));
    }
    for rel in JITTERS {
        let jitter = rel * scale;
        let mut m = k.clone();
        for i in 0..n {
            m[(i, i)] += jitter;
        }
        if let Some(l) = cholesky_lower(m) {
            if (0..n).all(|i| l[(i, i)] * l[(i, i)] > MIN_PIVOT * scale) {
                return Ok((l, jitter));
            }
        }
    }
    Err(GpError::NotPositiveDefinite {
        jitter: JITTERS[JITTERS.len() - 1] * scale,
    })
}

/// Inverse of the lower triangle of `l` (upper triangle ignored), by
/// column-oriented forward substitution that skips the known zeros (n³/6 flops).
fn lower_triangular_inverse(l: &DMatrix<f64>) -> DMatrix<f64> {
    let n = l.nrows();
    let mut inv = DMatrix::zeros(n, n);
    let ls = l.as_slice();
    for (j, column) in inv.as_mut_slice().chunks_exact_mut(n).enumerate() {
        // Rows j.. of column j of the inverse, computed where they are kept.
        let x = &mut column[j..];
        x[0] = 1.0;
        for k in 0..n - j {
            let xk = x[k] / ls[(j + k) * n + j + k];
            x[k] = xk;
            if xk != 0.0 {
                let col = &ls[(j + k) * n + j + k + 1..(j + k + 1) * n];
                for (xi, lik) in x[k + 1..].iter_mut().zip(col) {
                    *xi -= xk * lik;
                }
            }
        }
    }
    inv
}

/// One evaluation of the fit objective.
struct Evaluation {
    lml: f64,
    log_prior: f64,
    /// Gradient of `lml` (+ `log_prior` when priors are on) w.r.t. θ.
    grad: Vec<f64>,
}

/// Gamma prior (shape, rate) of every length scale: mode 1/3 on the unit box
/// (BoTorch's default for `SingleTaskGP`).
const LENGTHSCALE_PRIOR: (f64, f64) = (3.0, 6.0);
/// Gamma prior (shape, rate) of the signal variance on standardised outputs.
const SIGNAL_VARIANCE_PRIOR: (f64, f64) = (2.0, 0.15);
/// Gamma prior (shape, rate) of the noise variance: small, but not zero.
const NOISE_VARIANCE_PRIOR: (f64, f64) = (1.1, 0.05);

/// Gamma(shape, rate) log density of `exp(t)` up to a constant, and its
/// derivative with respect to `t`.
#[inline]
fn gamma_log_prior(t: f64, (shape, rate): (f64, f64)) -> (f64, f64) {
    let v = t.exp();
    ((shape - 1.0) * t - rate * v, (shape - 1.0) - rate * v)
}

/// The Gamma log priors of θ (module docs), with their gradient added to `grad`.
fn add_log_prior(theta: &[f64], d: usize, grad: &mut [f64]) -> f64 {
    let mut log_prior = 0.0;
    for j in 0..d {
        let (lp, g) = gamma_log_prior(theta[j], LENGTHSCALE_PRIOR);
        log_prior += lp;
        grad[j] += g;
    }
    let (lp, g) = gamma_log_prior(theta[d], SIGNAL_VARIANCE_PRIOR);
    log_prior += lp;
    grad[d] += g;
    let (lp, g) = gamma_log_prior(theta[d + 1], NOISE_VARIANCE_PRIOR);
    log_prior += lp;
    grad[d + 1] += g;
    log_prior
}

fn check_hyper(h: &Hyperparameters, d: usize) -> Result<(), GpError> {
    if h.log_lengthscales.len() != d {
        return Err(GpError::BadInput(format!(
            "{} length scales for {d} input dimensions",
            h.log_lengthscales.len()
        )));
    }
    if !h.to_vec().iter().all(|v| v.is_finite()) {
        return Err(GpError::BadInput("hyperparameters are not finite".into()));
    }
    Ok(())
}

/// Log marginal likelihood, log prior and their gradient at θ.
fn evaluate(
    data: &Data,
    theta: &[f64],
    noise_floor: f64,
    with_prior: bool,
) -> Result<Evaluation, GpError> {
    let (n, d) = (data.n, data.d);
    let inv_ell2: Vec<f64> = theta[..d].iter().map(|t| (-2.0 * t).exp()).collect();
    let sf2 = theta[d].exp();
    let sn2 = theta[d + 1].exp().max(noise_floor);
    let c = theta[d + 2];

    // Squared scaled distances by one Gram product of the scaled inputs
    // x̃ = (x − x̄) √w: |x̃_a|² + |x̃_b|² − 2 x̃_a·x̃_b (the matrix product
    // vectorises, the per-pair, per-dimension loop did not). Centred, so
    // that the cancellation between the terms is relative to the spread
    // of the points, not to their distance from the origin (distances and
    // the gradient below do not depend on a shift).
    let sqrt_w: Vec<f64> = inv_ell2.iter().map(|w| w.sqrt()).collect();
    let centre: Vec<f64> = (0..d)
        .map(|j| (0..n).map(|a| data.rows[a * d + j]).sum::<f64>() / n as f64)
        .collect();
    let xs = DMatrix::from_fn(n, d, |a, j| (data.rows[a * d + j] - centre[j]) * sqrt_w[j]);
    let sq: Vec<f64> = (0..n).map(|a| xs.row(a).norm_squared()).collect();
    let gram = &xs * xs.transpose();
    let mut k = DMatrix::zeros(n, n);
    // σ_f² · (−(1/r) dk/dr) of each pair, zero on the diagonal.
    let mut dk = DMatrix::zeros(n, n);
    for b in 0..n {
        k[(b, b)] = sf2 + sn2;
        for a in b + 1..n {
            let r2 = (sq[a] + sq[b] - 2.0 * gram[(a, b)]).max(0.0);
            let (kv, dkv) = matern52(r2.sqrt());
            k[(a, b)] = sf2 * kv;
            k[(b, a)] = sf2 * kv;
            dk[(a, b)] = sf2 * dkv;
            dk[(b, a)] = sf2 * dkv;
        }
    }
    let (l, _jitter) = cholesky_with_jitter(&k)?;
    let resid = data.z.add_scalar(-c);
    // nalgebra's `Cholesky::solve`: forward, then back substitution.
    let mut alpha = resid.clone();
    forward_substitution(&l, alpha.as_mut_slice());
    l.ad_solve_lower_triangular_unchecked_mut(&mut alpha);
    let log_det: f64 = 2.0 * l.diagonal().iter().map(|v| v.ln()).sum::<f64>();
    let lml = -0.5 * resid.dot(&alpha) - 0.5 * log_det - 0.5 * n as f64 * LN_2PI;

    // W = α αᵀ − K⁻¹; ∂L/∂θ = ½ tr(W ∂K/∂θ), Rasmussen & Williams eq. 5.9.
    // K⁻¹ = L⁻ᵀ L⁻¹: a triangular inverse and one (fast) matrix product.
    let l_inv = lower_triangular_inverse(&l);
    let mut w = l_inv.transpose() * &l_inv;
    for b in 0..n {
        for a in 0..n {
            w[(a, b)] = alpha[a] * alpha[b] - w[(a, b)];
        }
    }
    let mut tr_w_kf = 0.0;
    let mut tr_w = 0.0;
    // C = W ∘ dk (zero diagonal) and its row sums.
    let mut cw = dk;
    let mut row_sums = vec![0.0; n];
    for b in 0..n {
        for a in 0..n {
            let wab = w[(a, b)];
            if a == b {
                tr_w += wab;
                tr_w_kf += wab * sf2;
            } else {
                tr_w_kf += wab * k[(a, b)];
                let c = wab * cw[(a, b)];
                cw[(a, b)] = c;
                row_sums[a] += c;
            }
        }
    }
    // ∂k/∂ln ℓ_j = σ_f² (5/3)(1 + √5 r) e^{−√5 r} Δ_j² / ℓ_j², each pair
    // twice in the trace (cancelling the ½): Σ_{a<b} C_ab (x̃_aj − x̃_bj)² =
    // Σ_a r_a x̃_aj² − Σ_ab x̃_aj C_ab x̃_bj, r the row sums of C.
    let cx = &cw * &xs;
    let mut grad = vec![0.0; d + 3];
    for (j, g) in grad[..d].iter_mut().enumerate() {
        *g = (0..n)
            .map(|a| {
                let v = xs[(a, j)];
                v * (row_sums[a] * v - cx[(a, j)])
            })
            .sum();
    }
    grad[d] = 0.5 * tr_w_kf;
    grad[d + 1] = if theta[d + 1].exp() >= noise_floor {
        0.5 * sn2 * tr_w
    } else {
        0.0
    };
    grad[d + 2] = alpha.sum();

    let log_prior = if with_prior {
        add_log_prior(theta, d, &mut grad)
    } else {
        0.0
    };
    Ok(Evaluation {
        lml,
        log_prior,
        grad,
    })
}

/// Log marginal likelihood of the standardised outputs and its gradient with
/// respect to [`Hyperparameters::to_vec`] (no priors; the tests check the
/// fit objective's gradient against it).
#[cfg(test)]
fn lml_and_gradient(
    x: &[Vec<f64>],
    y: &[f64],
    hyper: &Hyperparameters,
    settings: &GpSettings,
) -> Result<(f64, Vec<f64>), GpError> {
    let (data, _, _) = Data::new(x, y)?;
    check_hyper(hyper, data.d)?;
    let e = evaluate(&data, &hyper.to_vec(), settings.noise_floor, false)?;
    Ok((e.lml, e.grad))
}

/// The fit objective, log marginal likelihood plus log priors (up to a
/// constant), and its gradient with respect to [`Hyperparameters::to_vec`].
#[cfg(test)]
fn log_posterior_and_gradient(
    x: &[Vec<f64>],
    y: &[f64],
    hyper: &Hyperparameters,
    settings: &GpSettings,
) -> Result<(f64, Vec<f64>), GpError> {
    let (data, _, _) = Data::new(x, y)?;
    check_hyper(hyper, data.d)?;
    let e = evaluate(
        &data,
        &hyper.to_vec(),
        settings.noise_floor,
        settings.use_priors,
    )?;
    Ok((e.lml + e.log_prior, e.grad))
}

/// Box of log-parameters searched by [`Gp::fit`].
fn parameter_box(d: usize, s: &GpSettings) -> (Vec<f64>, Vec<f64>) {
    let mut lo = vec![s.lengthscale_bounds.0.ln(); d];
    let mut hi = vec![s.lengthscale_bounds.1.ln(); d];
    lo.extend([
        s.outputscale_bounds.0.ln(),
        s.noise_floor.max(f64::MIN_POSITIVE).ln(),
        -s.mean_bound,
    ]);
    hi.extend([
        s.outputscale_bounds.1.ln(),
        s.noise_ceiling.max(s.noise_floor).ln(),
        s.mean_bound,
    ]);
    (lo, hi)
}

impl Gp {
    /// Fits hyperparameters by MAP (see module docs) from `warm` plus
    /// `settings.warm_restarts` restarts, or without `warm` from the default plus
    /// `settings.restarts` deterministic restarts; then conditions on the data.
    pub fn fit(
        x: &[Vec<f64>],
        y: &[f64],
        settings: &GpSettings,
        warm: Option<&Hyperparameters>,
    ) -> Result<Gp, GpError> {
        let (data, _, _) = Data::new(x, y)?;
        let d = data.d;
        if let Some(w) = warm {
            check_hyper(w, d)?;
        }
        let (lo, hi) = parameter_box(d, settings);
        let first = warm
            .cloned()
            .unwrap_or_else(|| Hyperparameters::default_for_dim(d))
            .to_vec();
        let mut starts = vec![first];
        let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
        let base = Hyperparameters::default_for_dim(d).to_vec();
        let extra = if warm.is_some() {
            settings.warm_restarts
        } else {
            settings.restarts
        };
        for _ in 0..extra {
            let mut s = base.clone();
            for v in s[..d].iter_mut() {
                *v += rng.random_range(-1.5..1.5);
            }
            s[d] += rng.random_range(-1.0..1.0);
            s[d + 1] = rng.random_range(-9.0..-1.0);
            starts.push(s);
        }

        let mut best: Option<(f64, Vec<f64>)> = None;
        for start in &starts {
            let objective = |t: &[f64]| {
                evaluate(&data, t, settings.noise_floor, settings.use_priors)
                    .ok()
                    .map(|e| (-(e.lml + e.log_prior), e.grad.iter().map(|g| -g).collect()))
            };
            let m = minimize_box(objective, start, &lo, &hi, settings.max_iters);
            if m.value.is_finite() && best.as_ref().is_none_or(|(v, _)| m.value < *v) {
                best = Some((m.value, m.x));
            }
        }
        let theta = match best {
            Some((_, t)) => t,
            None => {
                // Every start failed to factorise; fall back to the start itself
                // so the caller gets the precise error from conditioning.
                starts.swap_remove(0)
            }
        };
        Gp::condition(x, y, Hyperparameters::from_vec(&theta, d), settings)
    }

    /// Conditions on the data with the given hyperparameters (no optimisation);
    /// a noise below the floor is raised to it.
    pub fn fit_fixed(
        x: &[Vec<f64>],
        y: &[f64],
        hyper: Hyperparameters,
        settings: &GpSettings,
    ) -> Result<Gp, GpError> {
        Gp::condition(x, y, hyper, settings)
    }

    fn condition(
        x: &[Vec<f64>],
        y: &[f64],
        mut hyper: Hyperparameters,
        settings: &GpSettings,
    ) -> Result<Gp, GpError> {
        let (n, d) = validate(x, y)?;
        check_hyper(&hyper, d)?;
        let floor = settings.noise_floor.max(0.0);
        if floor > 0.0 && hyper.log_noise < floor.ln() {
            hyper.log_noise = floor.ln();
        }
        let inv_ell2: Vec<f64> = hyper
            .log_lengthscales
            .iter()
            .map(|t| (-2.0 * t).exp())
            .collect();
        let outputscale = hyper.log_outputscale.exp();
        let noise = hyper.log_noise.exp().max(floor);
        let mut k = DMatrix::zeros(n, n);
        for a in 0..n {
            for b in 0..n {
                k[(a, b)] = outputscale * kernel_unit(&x[a], &x[b], &inv_ell2);
            }
            k[(a, a)] += noise;
        }
        let (l, jitter) = cholesky_with_jitter(&k)?;
        let mut v_train = k;
        for i in 0..n {
            v_train[(i, i)] -= noise;
        }
        forward_substitution(&l, v_train.as_mut_slice());
        Gp::from_factor(x, y, hyper, settings, l, v_train, noise, jitter)
    }

    /// The model of `x`, `y` given the lower Cholesky factor `l` of its kernel
    /// matrix (noise and `jitter` included) and `v_train = L⁻¹ K_f`: the
    /// standardisation, `α`, and the log marginal likelihood and posterior.
    #[allow(clippy::too_many_arguments)]
    fn from_factor(
        x: &[Vec<f64>],
        y: &[f64],
        hyper: Hyperparameters,
        settings: &GpSettings,
        l: DMatrix<f64>,
        v_train: DMatrix<f64>,
        noise: f64,
        jitter: f64,
    ) -> Result<Gp, GpError> {
        let n = x.len();
        let d = hyper.log_lengthscales.len();
        let (y_mean, y_std) = standardisation(y);
        let resid = DVector::from_iterator(n, y.iter().map(|v| (v - y_mean) / y_std - hyper.mean));
        let mut alpha = resid.clone();
        forward_substitution(&l, alpha.as_mut_slice());
        l.tr_solve_lower_triangular_unchecked_mut(&mut alpha);
        let log_det: f64 = 2.0 * l.diagonal().iter().map(|v| v.ln()).sum::<f64>();
        let lml = -0.5 * resid.dot(&alpha) - 0.5 * log_det - 0.5 * n as f64 * LN_2PI;
        let log_prior = if settings.use_priors {
            add_log_prior(&hyper.to_vec(), d, &mut vec![0.0; d + 3])
        } else {
            0.0
        };
        let inv_ell2 = hyper
            .log_lengthscales
            .iter()
            .map(|t| (-2.0 * t).exp())
            .collect();
        Ok(Gp {
            x: x.to_vec(),
            cols: dimension_major(x, d),
            y: y.to_vec(),
            outputscale: hyper.log_outputscale.exp(),
            hyper,
            y_mean,
            y_std,
            inv_ell2,
            effective_noise: noise + jitter,
            jitter,
            l,
            v_train,
            alpha,
            lml,
            log_posterior: lml + log_prior,
        })
    }

    /// This model conditioned on `x`, `y` with its hyperparameters, where `x`
    /// starts with this model's inputs: each new point adds one row to the
    /// Cholesky factor and to `L⁻¹ K_f` (O(n²) a point, against O(n³) for a
    /// new factorisation), with the jitter of this model. The outputs may all
    /// differ from this model's (the standardisation is redone). Falls back to
    /// a new factorisation where `x` does not extend this model's inputs or a
    /// new pivot is too small for the jitter.
    ///
    /// Reference: M. Seeger, "Low rank updates for the Cholesky decomposition",
    /// 2004 (appending a row).
    pub fn extended(
        &self,
        x: &[Vec<f64>],
        y: &[f64],
        settings: &GpSettings,
    ) -> Result<Gp, GpError> {
        let n0 = self.x.len();
        let n = x.len();
        validate(x, y)?;
        if n < n0 || x[..n0] != self.x[..] || x[0].len() != self.dim() {
            return Gp::condition(x, y, self.hyper.clone(), settings);
        }
        let noise = self.effective_noise - self.jitter;
        let diag = self.outputscale + self.effective_noise;
        let scale = self.outputscale + noise;
        let mut l = self.l.clone().resize(n, n, 0.0);
        let mut v = self.v_train.clone().resize(n, n, 0.0);
        for i in n0..n {
            let k = DVector::from_iterator(
                i,
                x[..i]
                    .iter()
                    .map(|xa| self.outputscale * kernel_unit(&x[i], xa, &self.inv_ell2)),
            );
            let mut r = k.clone();
            l.view((0, 0), (i, i))
                .solve_lower_triangular_unchecked_mut(&mut r);
            let pivot2 = diag - r.dot(&r);
            if pivot2.is_nan() || pivot2 <= MIN_PIVOT * scale {
                return Gp::condition(x, y, self.hyper.clone(), settings);
            }
            let pivot = pivot2.sqrt();
            for a in 0..i {
                l[(i, a)] = r[a];
                v[(a, i)] = r[a];
            }
            l[(i, i)] = pivot;
            // Row i of L⁻¹ K_f: (K_f[i, j] − L[i, ..i] V[..i, j]) / L[i, i].
            let lv = v.view((0, 0), (i, i + 1)).tr_mul(&r);
            for j in 0..=i {
                let kf = if j < i { k[j] } else { self.outputscale };
                v[(i, j)] = (kf - lv[j]) / pivot;
            }
        }
        Gp::from_factor(x, y, self.hyper.clone(), settings, l, v, noise, self.jitter)
    }

    /// The hyperparameters the model is conditioned with.
    pub fn hyperparameters(&self) -> &Hyperparameters {
        &self.hyper
    }

    /// Log marginal likelihood of the standardised outputs (without priors).
    pub fn log_marginal_likelihood(&self) -> f64 {
        self.lml
    }

    /// The fit objective at these hyperparameters: log marginal likelihood plus
    /// log priors (up to a constant) when the settings use priors.
    pub fn log_posterior(&self) -> f64 {
        self.log_posterior
    }

    /// Absolute jitter (standardised units) added to the kernel diagonal.
    pub fn jitter(&self) -> f64 {
        self.jitter
    }

    /// Noise variance of an observation, in seconds².
    pub fn noise_variance(&self) -> f64 {
        self.effective_noise * self.y_std * self.y_std
    }

    /// Input dimension d.
    pub fn dim(&self) -> usize {
        self.inv_ell2.len()
    }

    /// Training inputs (unit box).
    pub fn train_x(&self) -> &[Vec<f64>] {
        &self.x
    }

    /// Training outputs (seconds).
    pub fn train_y(&self) -> &[f64] {
        &self.y
    }

    /// Posterior covariance `Cov[f(X_train), f(x) | data]` in seconds², computed
    /// as `k − Vᵀ L⁻¹ k` with `V = L⁻¹ K_f`, which stays accurate when the noise
    /// is tiny (no explicit `K⁻¹`).
    pub fn train_cross_covariance(&self, x: &[f64]) -> DVector<f64> {
        let mut v = self.kernel_std(x);
        let k = v.clone();
        forward_substitution(&self.l, v.as_mut_slice());
        (k - self.v_train.tr_mul(&v)) * (self.y_std * self.y_std)
    }

    /// Posterior mean and variance of the latent f at `x`, seconds and seconds².
    pub fn predict(&self, x: &[f64]) -> (f64, f64) {
        self.predict_from_kernel(self.kernel_std(x))
    }

    /// [`Gp::predict`] at the point whose kernel against the training
    /// points is `k` ([`Gp::kernel_std`]).
    pub(crate) fn predict_from_kernel(&self, k: DVector<f64>) -> (f64, f64) {
        let mean = self.hyper.mean + k.dot(&self.alpha);
        let mut v = k;
        forward_substitution(&self.l, v.as_mut_slice());
        let var = (self.outputscale - v.dot(&v)).max(0.0);
        (
            self.y_mean + self.y_std * mean,
            self.y_std * self.y_std * var,
        )
    }

    /// [`Gp::predict`] at many points: the cross-kernel of all of them with
    /// the training points in one matrix, one triangular solve with it as
    /// the right-hand side and one product for the means (seconds, seconds²).
    pub fn predict_batch(&self, xs: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
        self.predict_batch_from_kernel(self.cross_kernel(xs))
    }

    /// [`Gp::predict_batch`] at the points whose kernel against the
    /// training points is `ks` ([`Gp::cross_kernel`]).
    pub(crate) fn predict_batch_from_kernel(&self, mut ks: DMatrix<f64>) -> (Vec<f64>, Vec<f64>) {
        let means = ks.tr_mul(&self.alpha);
        solve_lower_by_blocks(&self.l, &mut ks);
        let s = self.y_std;
        let mean = means
            .iter()
            .map(|m| self.y_mean + s * (self.hyper.mean + m));
        let var = ks
            .column_iter()
            .map(|v| s * s * (self.outputscale - v.dot(&v)).max(0.0));
        (mean.collect(), var.collect())
    }

    /// The kernel between the training points (rows) and `xs` (columns),
    /// standardised units.
    pub(crate) fn cross_kernel(&self, xs: &[Vec<f64>]) -> DMatrix<f64> {
        let n = self.x.len();
        let mut ks = DMatrix::zeros(n, xs.len());
        for (xc, column) in xs.iter().zip(ks.as_mut_slice().chunks_exact_mut(n)) {
            self.kernel_std_into(xc, column);
        }
        ks
    }

    /// The kernel between `x` and every training point into `out` (length
    /// n), standardised units: equal, bit for bit, to `outputscale ·
    /// kernel_unit(x, x_i)`.
    fn kernel_std_into(&self, x: &[f64], out: &mut [f64]) {
        let n = self.x.len();
        scaled_sq_dists(x, &self.cols, n, &self.inv_ell2, 0..n, out);
        for v in out.iter_mut() {
            *v = self.outputscale * matern52(v.sqrt()).0;
        }
    }

    /// [`Gp::predict`] plus the gradients of mean and variance with respect to x.
    pub fn predict_with_gradient(&self, x: &[f64]) -> (f64, f64, Vec<f64>, Vec<f64>) {
        let (k, jac) = self.kernel_std_with_jacobian(x);
        self.predict_with_gradient_from_kernel(k, &jac)
    }

    /// [`Gp::predict_with_gradient`] at the point whose kernel against the
    /// training points is `k`, with Jacobian `jac` (n × d,
    /// [`Gp::kernel_std_with_jacobian`]).
    pub(crate) fn predict_with_gradient_from_kernel(
        &self,
        k: DVector<f64>,
        jac: &DMatrix<f64>,
    ) -> (f64, f64, Vec<f64>, Vec<f64>) {
        let mean = self.hyper.mean + k.dot(&self.alpha);
        let mut v = k;
        forward_substitution(&self.l, v.as_mut_slice());
        let raw_var = self.outputscale - v.dot(&v);
        // w = K⁻¹ k; ∂var/∂x = −2 Jᵀ w.
        let mut w = v;
        self.l.tr_solve_lower_triangular_unchecked_mut(&mut w);
        let s = self.y_std;
        let dmean: Vec<f64> = (jac.tr_mul(&self.alpha) * s).iter().copied().collect();
        let dvar: Vec<f64> = if raw_var > 0.0 {
            (jac.tr_mul(&w) * (-2.0 * s * s)).iter().copied().collect()
        } else {
            vec![0.0; jac.ncols()]
        };
        (
            self.y_mean + s * mean,
            s * s * raw_var.max(0.0),
            dmean,
            dvar,
        )
    }

    /// Joint posterior of the latent f at `xs`: mean (seconds) and covariance
    /// (seconds²).
    pub fn joint_posterior(&self, xs: &[Vec<f64>]) -> (DVector<f64>, DMatrix<f64>) {
        let n = self.x.len();
        let m = xs.len();
        let mut ks = DMatrix::zeros(n, m);
        for (c, xc) in xs.iter().enumerate() {
            ks.set_column(c, &self.kernel_std(xc));
        }
        let mean = (ks.tr_mul(&self.alpha)).add_scalar(self.hyper.mean);
        let mut v = ks;
        forward_substitution(&self.l, v.as_mut_slice());
        let mut cov = DMatrix::zeros(m, m);
        for a in 0..m {
            for b in 0..m {
                cov[(a, b)] = self.outputscale * kernel_unit(&xs[a], &xs[b], &self.inv_ell2);
            }
        }
        cov -= v.tr_mul(&v);
        let cov = (&cov + cov.transpose()) * 0.5;
        let s = self.y_std;
        (mean.map(|v| self.y_mean + s * v), cov * (s * s))
    }

    /// The noise map `C = s² (I − K_f (K_f + σ² I)⁻¹) = s² σ² (K_f + σ² I)⁻¹`
    /// (n × n, seconds²; K_f the noise-free kernel of the training points,
    /// σ² the noise with the jitter, s the output standard deviation),
    /// which takes the kernel of a point against the training points
    /// ([`Gp::kernel_std`]) to [`Gp::train_cross_covariance`]. Formed once,
    /// it makes that covariance one matrix-vector product, and its Jacobian
    /// `C J`. Built as `s² σ² L⁻ᵀ L⁻¹`: on clustered points at the noise
    /// floor it agrees with [`Gp::train_cross_covariance`] more closely than
    /// `s² (I − Vᵀ L⁻¹)` does (NEI within 1.2e-4 against 8e-4, test in
    /// `acquisition::nei`).
    pub(crate) fn noise_map(&self) -> DMatrix<f64> {
        let l_inv = lower_triangular_inverse(&self.l);
        l_inv.tr_mul(&l_inv) * (self.effective_noise * self.y_std * self.y_std)
    }

    /// The kernel between `x` and every training point, standardised units.
    pub(crate) fn kernel_std(&self, x: &[f64]) -> DVector<f64> {
        let mut k = DVector::zeros(self.x.len());
        self.kernel_std_into(x, k.as_mut_slice());
        k
    }

    /// [`Gp::kernel_std`] and its Jacobian with respect to x (n × d).
    pub(crate) fn kernel_std_with_jacobian(&self, x: &[f64]) -> (DVector<f64>, DMatrix<f64>) {
        let n = self.x.len();
        let mut k = vec![0.0; n];
        scaled_sq_dists(x, &self.cols, n, &self.inv_ell2, 0..n, &mut k);
        // −σ_f² (1/r) dk/dr per training point, then the Jacobian a column
        // (one input dimension) at a time.
        let mut scale = vec![0.0; n];
        for (kv, sc) in k.iter_mut().zip(scale.iter_mut()) {
            let (v, dk) = matern52(kv.sqrt());
            *kv = self.outputscale * v;
            *sc = -self.outputscale * dk;
        }
        let mut jac = Vec::with_capacity(n * x.len());
        for (j, (a, w)) in x.iter().zip(&self.inv_ell2).enumerate() {
            let col = &self.cols[j * n..(j + 1) * n];
            jac.extend(col.iter().zip(&scale).map(|(b, sc)| sc * (a - b) * w));
        }
        (DVector::from_vec(k), DMatrix::from_vec(n, x.len(), jac))
    }
}

/// Columns solved together by [`solve_lower_by_blocks`]: a block of them
/// (n × 16 values) stays in the first-level cache while L streams past once.
const SOLVE_BLOCK: usize = 16;

/// `B ← L⁻¹ B` for the lower triangle of `l`: nalgebra's column-by-column
/// forward substitution (`solve_lower_triangular_unchecked_mut`), the same
/// operations in the same order for every column, so bit-identical, but
/// with the columns taken [`SOLVE_BLOCK`] at a time, so that each column of
/// L is read once per block rather than once per column of B.
fn solve_lower_by_blocks(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    forward_substitution(l, b.as_mut_slice());
}

/// [`solve_lower_by_blocks`] on the columns of `b`, column-major (n values
/// a column): a vector, a Jacobian or many right-hand sides.
pub(crate) fn forward_substitution(l: &DMatrix<f64>, b: &mut [f64]) {
    let n = l.nrows();
    if n == 0 {
        return;
    }
    let ls = l.as_slice();
    for block in b.chunks_mut(n * SOLVE_BLOCK) {
        for i in 0..n {
            let diag = ls[i * n + i];
            let below = &ls[i * n + i + 1..(i + 1) * n];
            for column in block.chunks_exact_mut(n) {
                let coeff = column[i] / diag;
                column[i] = coeff;
                for (y, x) in column[i + 1..].iter_mut().zip(below) {
                    *y -= coeff * x;
                }
            }
        }
    }
}

/// Unit-variance Matérn-5/2 kernel between two points.
fn kernel_unit(a: &[f64], b: &[f64], inv_ell2: &[f64]) -> f64 {
    let r2: f64 = a
        .iter()
        .zip(b)
        .zip(inv_ell2)
        .map(|((p, q), w)| (p - q) * (p - q) * w)
        .sum();
    matern52(r2.sqrt()).0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings_without_priors() -> GpSettings {
        GpSettings {
            use_priors: false,
            ..GpSettings::default()
        }
    }

    fn random_data(n: usize, d: usize, seed: u64) -> (Vec<Vec<f64>>, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let x: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..d).map(|_| rng.random::<f64>()).collect())
            .collect();
        let y = x
            .iter()
            .map(|p| {
                10.0 + p
                    .iter()
                    .enumerate()
                    .map(|(j, v)| ((j + 1) as f64 * v).sin())
                    .sum::<f64>()
                    + 0.01 * rng.random::<f64>()
            })
            .collect();
        (x, y)
    }

    fn some_hyper(d: usize) -> Hyperparameters {
        Hyperparameters {
            log_lengthscales: (0..d).map(|j| (0.3 + 0.2 * j as f64).ln()).collect(),
            log_outputscale: 0.4,
            log_noise: (1e-3f64).ln(),
            mean: 0.2,
        }
    }

    #[test]
    fn posterior_matches_a_dense_textbook_computation() {
        let (x, y) = random_data(7, 2, 1);
        let hyper = some_hyper(2);
        let gp = Gp::fit_fixed(&x, &y, hyper.clone(), &GpSettings::default()).expect("fit");

        // Independent computation in original units with an explicit inverse.
        let n = x.len();
        let (ym, ys) = {
            let m = y.iter().sum::<f64>() / n as f64;
            let v = y.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n as f64 - 1.0);
            (m, v.sqrt())
        };
        let ell: Vec<f64> = hyper.log_lengthscales.iter().map(|v| v.exp()).collect();
        let sf2 = hyper.log_outputscale.exp() * ys * ys;
        let sn2 = hyper.log_noise.exp() * ys * ys;
        let kern = |a: &[f64], b: &[f64]| {
            let r = a
                .iter()
                .zip(b)
                .zip(&ell)
                .map(|((p, q), l)| ((p - q) / l).powi(2))
                .sum::<f64>()
                .sqrt();
            sf2 * (1.0 + 5f64.sqrt() * r + 5.0 * r * r / 3.0) * (-(5f64.sqrt()) * r).exp()
        };
        let k = DMatrix::from_fn(n, n, |a, b| {
            kern(&x[a], &x[b]) + if a == b { sn2 } else { 0.0 }
        });
        let k_inv = k.clone().try_inverse().expect("invertible");
        let m0 = ym + ys * hyper.mean;
        let resid = DVector::from_iterator(n, y.iter().map(|v| v - m0));
        let tests = [vec![0.1, 0.9], vec![0.5, 0.5], x[3].clone()];
        for t in &tests {
            let ks = DVector::from_iterator(n, x.iter().map(|xi| kern(t, xi)));
            let mean = m0 + (ks.transpose() * &k_inv * &resid)[0];
            let var = sf2 - (ks.transpose() * &k_inv * &ks)[0];
            let (pm, pv) = gp.predict(t);
            assert!((pm - mean).abs() < 1e-9 * mean.abs(), "{pm} vs {mean}");
            assert!((pv - var).abs() < 1e-9 * sf2, "{pv} vs {var}");
        }
        let (jm, jc) = gp.joint_posterior(&tests);
        for a in 0..tests.len() {
            let (pm, pv) = gp.predict(&tests[a]);
            assert!((jm[a] - pm).abs() < 1e-10 * pm.abs());
            assert!((jc[(a, a)] - pv).abs() < 1e-9 * sf2);
            for b in 0..tests.len() {
                let ka = DVector::from_iterator(n, x.iter().map(|xi| kern(&tests[a], xi)));
                let kb = DVector::from_iterator(n, x.iter().map(|xi| kern(&tests[b], xi)));
                let c = kern(&tests[a], &tests[b]) - (ka.transpose() * &k_inv * &kb)[0];
                assert!((jc[(a, b)] - c).abs() < 1e-9 * sf2);
            }
        }
    }

    #[test]
    fn extended_model_equals_a_fresh_factorisation() {
        let (x, y) = random_data(40, 3, 4);
        let settings = GpSettings::default();
        let hyper = some_hyper(3);
        let mut gp = Gp::fit_fixed(&x[..25], &y[..25], hyper.clone(), &settings).expect("fit");
        // One point at a time, then the rest at once; the outputs of the
        // first points change as well (as the search's fallback targets do).
        let mut y2 = y.clone();
        y2[3] += 0.5;
        for n in 26..=30 {
            gp = gp.extended(&x[..n], &y2[..n], &settings).expect("extend");
        }
        let gp = gp.extended(&x, &y2, &settings).expect("extend");
        let fresh = Gp::fit_fixed(&x, &y2, hyper, &settings).expect("fit");
        assert_eq!(gp.jitter(), fresh.jitter());
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-10 * (1.0 + b.abs());
        for (a, b) in gp.l.iter().zip(fresh.l.iter()) {
            assert!(close(*a, *b), "L: {a} vs {b}");
        }
        for (a, b) in gp.v_train.iter().zip(fresh.v_train.iter()) {
            assert!(close(*a, *b), "V: {a} vs {b}");
        }
        assert!(close(
            gp.log_marginal_likelihood(),
            fresh.log_marginal_likelihood()
        ));
        assert!(close(gp.log_posterior(), fresh.log_posterior()));
        for t in [vec![0.2, 0.7, 0.1], x[31].clone(), vec![0.9, 0.9, 0.5]] {
            let (m, v) = gp.predict(&t);
            let (fm, fv) = fresh.predict(&t);
            assert!(close(m, fm) && close(v, fv), "{m} {v} vs {fm} {fv}");
        }
    }

    #[test]
    fn the_noise_map_takes_a_kernel_to_the_posterior_cross_covariance() {
        // C k against k − V' L⁻¹ k, the form without K⁻¹, down to a noise
        // at the floor, and on an extended model.
        let (x, y) = random_data(40, 3, 21);
        for log_noise in [(1e-6f64).ln(), (1e-2f64).ln()] {
            let hyper = Hyperparameters {
                log_noise,
                ..some_hyper(3)
            };
            let full = Gp::fit_fixed(&x, &y, hyper.clone(), &GpSettings::default()).expect("fit");
            let part = Gp::fit_fixed(&x[..30], &y[..30], hyper, &GpSettings::default())
                .expect("fit")
                .extended(&x, &y, &GpSettings::default())
                .expect("extended");
            for gp in [full, part] {
                let map = gp.noise_map();
                for p in [
                    [0.1, 0.5, 0.9],
                    [0.33, 0.71, 0.2],
                    x[7].clone().try_into().expect("3"),
                ] {
                    let direct = gp.train_cross_covariance(&p);
                    let via = &map * gp.kernel_std(&p);
                    let scale = direct.amax().max(1e-3 * gp.y_std * gp.y_std);
                    assert!(
                        (&via - &direct).amax() <= 1e-8 * scale,
                        "noise {}: {} apart, scale {scale}",
                        log_noise.exp(),
                        (&via - &direct).amax()
                    );
                }
            }
        }
    }

    #[test]
    fn batched_prediction_equals_the_per_point_loop() {
        let (x, y) = random_data(30, 4, 6);
        let gp = Gp::fit_fixed(&x, &y, some_hyper(4), &GpSettings::default()).expect("fit");
        let (tests, _) = random_data(25, 4, 7);
        let (means, vars) = gp.predict_batch(&tests);
        for (t, (m, v)) in tests.iter().zip(means.iter().zip(&vars)) {
            let (pm, pv) = gp.predict(t);
            assert!((m - pm).abs() <= 1e-12 * pm.abs(), "{m} vs {pm}");
            assert!((v - pv).abs() <= 1e-12 * (1.0 + pv), "{v} vs {pv}");
        }
    }

    #[test]
    fn a_model_extended_by_other_inputs_is_refactorised() {
        let (x, y) = random_data(12, 2, 5);
        let settings = GpSettings::default();
        let gp = Gp::fit_fixed(&x[..6], &y[..6], some_hyper(2), &settings).expect("fit");
        let other: Vec<Vec<f64>> = x.iter().rev().cloned().collect();
        let ext = gp.extended(&other, &y, &settings).expect("extend");
        let fresh = Gp::fit_fixed(&other, &y, some_hyper(2), &settings).expect("fit");
        assert_eq!(ext.predict(&[0.3, 0.3]), fresh.predict(&[0.3, 0.3]));
    }

    #[test]
    fn log_marginal_likelihood_gradient_matches_finite_differences() {
        let (x, y) = random_data(15, 3, 2);
        let hyper = some_hyper(3);
        for settings in [settings_without_priors(), GpSettings::default()] {
            let f = |h: &Hyperparameters| {
                if settings.use_priors {
                    log_posterior_and_gradient(&x, &y, h, &settings).expect("eval")
                } else {
                    lml_and_gradient(&x, &y, h, &settings).expect("eval")
                }
            };
            let (_, grad) = f(&hyper);
            let theta = hyper.to_vec();
            for k in 0..theta.len() {
                let h = 1e-5;
                let mut tp = theta.clone();
                tp[k] += h;
                let mut tm = theta.clone();
                tm[k] -= h;
                let fd = (f(&Hyperparameters::from_vec(&tp, 3)).0
                    - f(&Hyperparameters::from_vec(&tm, 3)).0)
                    / (2.0 * h);
                let tol = 1e-5 * grad[k].abs().max(1e-2);
                assert!(
                    (fd - grad[k]).abs() < tol,
                    "component {k}: analytic {} vs fd {fd}",
                    grad[k]
                );
            }
        }
    }

    #[test]
    fn gp_fitted_to_sine_samples_interpolates_and_is_unsure_between_samples() {
        let truth = |x: f64| (6.0 * x).sin();
        let x: Vec<Vec<f64>> = (0..12).map(|i| vec![i as f64 / 11.0]).collect();
        let y: Vec<f64> = x.iter().map(|p| truth(p[0])).collect();
        let gp = Gp::fit(&x, &y, &GpSettings::default(), None).expect("fit");
        for i in 0..11 {
            let t = (i as f64 + 0.5) / 11.0;
            let (m, _) = gp.predict(&[t]);
            assert!((m - truth(t)).abs() < 0.02, "at {t}: {m} vs {}", truth(t));
        }
        let noise = gp.noise_variance();
        let (_, v_train) = gp.predict(&x[5]);
        let (_, v_mid) = gp.predict(&[5.5 / 11.0]);
        assert!(v_train <= 1.01 * noise, "{v_train} vs noise {noise}");
        assert!(v_mid > 2.0 * v_train, "{v_mid} vs {v_train}");
    }

    #[test]
    fn warm_started_fit_is_at_least_as_good_as_its_start() {
        let (x, y) = random_data(30, 4, 3);
        for settings in [settings_without_priors(), GpSettings::default()] {
            let start = some_hyper(4);
            let at_start = Gp::fit_fixed(&x, &y, start.clone(), &settings).expect("fixed");
            let fitted = Gp::fit(&x, &y, &settings, Some(&start)).expect("fit");
            assert!(fitted.log_posterior() >= at_start.log_posterior());
            if !settings.use_priors {
                assert!(fitted.log_marginal_likelihood() >= at_start.log_marginal_likelihood());
            }
            assert!(fitted.log_posterior() > at_start.log_posterior() + 1e-3);
            // A refit from the optimum stays there (up to the line search).
            let again = Gp::fit(&x, &y, &settings, Some(fitted.hyperparameters())).expect("refit");
            assert!(again.log_posterior() >= fitted.log_posterior() - 1e-9);
        }
    }

    #[test]
    fn duplicated_points_without_noise_factorise_with_jitter() {
        let x = vec![vec![0.2], vec![0.2], vec![0.7], vec![0.7], vec![0.9]];
        let y = vec![1.0, 1.2, 2.0, 2.0, 1.5];
        let settings = GpSettings {
            noise_floor: 0.0,
            ..GpSettings::default()
        };
        let hyper = Hyperparameters {
            log_lengthscales: vec![(0.3f64).ln()],
            log_outputscale: 0.0,
            log_noise: -700.0,
            mean: 0.0,
        };
        let gp = Gp::fit_fixed(&x, &y, hyper, &settings).expect("jitter rescues");
        assert!(gp.jitter() > 0.0);
        let (m, v) = gp.predict(&[0.2]);
        assert!((m - 1.1).abs() < 1e-3, "mean of duplicates {m}");
        assert!(v.is_finite() && v >= 0.0);
    }

    #[test]
    fn non_finite_inputs_are_errors_not_panics() {
        let (mut x, mut y) = random_data(5, 2, 4);
        let s = GpSettings::default();
        y[2] = f64::NAN;
        assert!(matches!(
            Gp::fit(&x, &y, &s, None),
            Err(GpError::BadInput(_))
        ));
        y[2] = 1.0;
        x[1][0] = f64::NAN;
        assert!(matches!(
            Gp::fit(&x, &y, &s, None),
            Err(GpError::BadInput(_))
        ));
        assert!(matches!(
            Gp::fit_fixed(&x, &y, some_hyper(2), &s),
            Err(GpError::BadInput(_))
        ));
        x[1][0] = 0.5;
        let mut h = some_hyper(2);
        h.mean = f64::NAN;
        assert!(matches!(
            Gp::fit_fixed(&x, &y, h, &s),
            Err(GpError::BadInput(_))
        ));
        assert!(Gp::fit(&x, &y[..4], &s, None).is_err());
        assert!(Gp::fit(&[], &[], &s, None).is_err());
    }

    #[test]
    fn constant_outputs_fit_and_predict_the_constant() {
        let x: Vec<Vec<f64>> = (0..6).map(|i| vec![i as f64 / 5.0, 0.3]).collect();
        let y = vec![4.2; 6];
        let gp = Gp::fit(&x, &y, &GpSettings::default(), None).expect("fit");
        let (m, v) = gp.predict(&[0.45, 0.3]);
        assert!((m - 4.2).abs() < 1e-6);
        assert!(v.is_finite());
    }

    #[test]
    fn prediction_gradients_match_finite_differences() {
        let (x, y) = random_data(12, 3, 5);
        let gp = Gp::fit_fixed(&x, &y, some_hyper(3), &GpSettings::default()).expect("fit");
        let p = vec![0.3, 0.6, 0.45];
        let (_, _, dm, dv) = gp.predict_with_gradient(&p);
        for j in 0..3 {
            let h = 1e-6;
            let mut a = p.clone();
            a[j] += h;
            let mut b = p.clone();
            b[j] -= h;
            let (ma, va) = gp.predict(&a);
            let (mb, vb) = gp.predict(&b);
            assert!(((ma - mb) / (2.0 * h) - dm[j]).abs() < 1e-5 * dm[j].abs().max(1.0));
            assert!(((va - vb) / (2.0 * h) - dv[j]).abs() < 1e-5 * dv[j].abs().max(1e-2));
        }
    }

    #[test]
    fn vectorised_kernels_and_blocked_solves_are_bit_identical_to_the_per_pair_loops() {
        let (x, y) = random_data(37, 5, 8);
        let gp = Gp::fit_fixed(&x, &y, some_hyper(5), &GpSettings::default()).expect("fit");
        let (tests, _) = random_data(41, 5, 9);
        let ks = gp.cross_kernel(&tests);
        for (c, t) in tests.iter().enumerate() {
            let (k, jac) = gp.kernel_std_with_jacobian(t);
            for (r, xr) in x.iter().enumerate() {
                // The loops these replace, term for term.
                let r2: f64 = t
                    .iter()
                    .zip(xr)
                    .zip(&gp.inv_ell2)
                    .map(|((a, b), w)| (a - b) * (a - b) * w)
                    .sum();
                let (kv, dk) = matern52(r2.sqrt());
                assert_eq!(
                    ks[(r, c)],
                    gp.outputscale * kernel_unit(t, xr, &gp.inv_ell2)
                );
                assert_eq!(k[r], gp.outputscale * kv);
                for (j, ((a, b), w)) in t.iter().zip(xr).zip(&gp.inv_ell2).enumerate() {
                    assert_eq!(jac[(r, j)], -gp.outputscale * dk * (a - b) * w);
                }
            }
        }
        let k = DMatrix::from_fn(37, 37, |a, b| {
            gp.outputscale * kernel_unit(&x[a], &x[b], &gp.inv_ell2)
                + if a == b { 1e-3 } else { 0.0 }
        });
        let ours = cholesky_lower(k.clone()).expect("positive definite");
        let theirs = nalgebra::Cholesky::new(k).expect("positive definite").l();
        assert_eq!(ours, theirs);
        assert!(cholesky_lower(DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0])).is_none());
        let mut blocked = ks.clone();
        solve_lower_by_blocks(&gp.l, &mut blocked);
        let mut columnwise = ks;
        gp.l.solve_lower_triangular_unchecked_mut(&mut columnwise);
        assert_eq!(blocked, columnwise);
    }

    #[test]
    fn the_fit_objective_equals_the_textbook_formulas() {
        // The log marginal likelihood and its length-scale gradient from a
        // dense inverse, against `evaluate` (which forms neither K⁻¹ nor the
        // pair distances the same way): on uniform points, and on points
        // clustered far from the origin (half of them within 1e-3 of
        // (0.9, 0.9, 0.9), as a search closing in on its incumbent), where
        // distances from a Gram product would cancel without centring.
        let (ux, uy) = random_data(23, 3, 10);
        let (cx, cy) = random_data(24, 3, 11);
        let clustered: Vec<Vec<f64>> = cx
            .iter()
            .enumerate()
            .map(|(i, p)| {
                if i % 2 == 0 {
                    p.iter().map(|v| 0.9 + 1e-3 * v).collect()
                } else {
                    p.clone()
                }
            })
            .collect();
        for (x, y) in [(ux, uy), (clustered, cy)] {
            textbook_check(&x, &y);
        }
    }

    fn textbook_check(x: &[Vec<f64>], y: &[f64]) {
        let h = some_hyper(3);
        let (data, _, _) = Data::new(x, y).expect("data");
        let e = evaluate(&data, &h.to_vec(), 1e-6, false).expect("eval");
        let n = x.len();
        let ell: Vec<f64> = h.log_lengthscales.iter().map(|v| v.exp()).collect();
        let (sf2, sn2) = (h.log_outputscale.exp(), h.log_noise.exp());
        let r = |a: usize, b: usize| {
            (0..3)
                .map(|j| ((x[a][j] - x[b][j]) / ell[j]).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let kern =
            |r: f64| sf2 * (1.0 + 5f64.sqrt() * r + 5.0 * r * r / 3.0) * (-(5f64.sqrt()) * r).exp();
        let k = DMatrix::from_fn(n, n, |a, b| kern(r(a, b)) + if a == b { sn2 } else { 0.0 });
        let k_inv = k.clone().try_inverse().expect("invertible");
        let resid = data.z.add_scalar(-h.mean);
        let alpha = &k_inv * &resid;
        let lml = -0.5 * resid.dot(&alpha) - 0.5 * k.determinant().ln() - 0.5 * n as f64 * LN_2PI;
        assert!((e.lml - lml).abs() < 1e-9 * lml.abs(), "{} vs {lml}", e.lml);
        for j in 0..3 {
            // ∂K/∂ln ℓ_j = σ_f² (5/3)(1 + √5 r) e^{−√5 r} Δ_j² / ℓ_j².
            let dk = DMatrix::from_fn(n, n, |a, b| {
                let rr = r(a, b);
                sf2 * 5.0 / 3.0
                    * (1.0 + 5f64.sqrt() * rr)
                    * (-(5f64.sqrt()) * rr).exp()
                    * ((x[a][j] - x[b][j]) / ell[j]).powi(2)
            });
            let w = &alpha * alpha.transpose() - &k_inv;
            let g = 0.5 * (w * dk).trace();
            assert!(
                (e.grad[j] - g).abs() < 1e-9 * g.abs().max(1.0),
                "{} vs {g}",
                e.grad[j]
            );
        }
    }

    #[test]
    fn triangular_inverse_times_factor_is_identity() {
        let (x, y) = random_data(9, 2, 7);
        let gp = Gp::fit_fixed(&x, &y, some_hyper(2), &GpSettings::default()).expect("fit");
        let inv = lower_triangular_inverse(&gp.l);
        let err = (&inv * &gp.l - DMatrix::<f64>::identity(9, 9)).abs().max();
        assert!(err < 1e-10, "{err}");
    }
}
