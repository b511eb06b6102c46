//! The fit objective: the log marginal likelihood, its gradient, the
//! hyperparameters' Gamma priors, and the box the fit searches.

use super::kernel::matern52;
use super::linalg::cholesky_with_jitter;
use super::linalg::forward_substitution;
use super::linalg::lower_triangular_inverse;
use super::settings::GpError;
use super::settings::GpSettings;
use super::settings::Hyperparameters;
use nalgebra::{DMatrix, DVector};

pub(super) const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// One evaluation of the fit objective.
pub(super) struct Evaluation {
    pub(super) lml: f64,
    pub(super) log_prior: f64,
    /// Gradient of `lml` (+ `log_prior` when priors are on) w.r.t. θ.
    pub(super) grad: Vec<f64>,
}

/// Gamma prior (shape, rate) of every length scale: mode 1/3 on the unit box
/// (BoTorch's default for `SingleTaskGP`).
pub(super) const LENGTHSCALE_PRIOR: (f64, f64) = (3.0, 6.0);
/// Gamma prior (shape, rate) of the signal variance on standardised outputs.
pub(super) const SIGNAL_VARIANCE_PRIOR: (f64, f64) = (2.0, 0.15);
/// Gamma prior (shape, rate) of the noise variance: small, but not zero.
pub(super) const NOISE_VARIANCE_PRIOR: (f64, f64) = (1.1, 0.05);

/// Gamma(shape, rate) log density of `exp(t)` up to a constant, and its
/// derivative with respect to `t`.
#[inline]
pub(super) fn gamma_log_prior(t: f64, (shape, rate): (f64, f64)) -> (f64, f64) {
    let v = t.exp();
    ((shape - 1.0) * t - rate * v, (shape - 1.0) - rate * v)
}

/// The Gamma log priors of θ (module docs), with their gradient added to `grad`.
pub(super) fn add_log_prior(theta: &[f64], d: usize, grad: &mut [f64]) -> f64 {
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

pub(super) fn check_hyper(h: &Hyperparameters, d: usize) -> Result<(), GpError> {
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
pub(super) fn evaluate(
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
pub(super) fn lml_and_gradient(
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
pub(super) fn log_posterior_and_gradient(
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
pub(super) fn parameter_box(d: usize, s: &GpSettings) -> (Vec<f64>, Vec<f64>) {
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

/// Standardised training data, shared by all evaluations of one fit.
pub(super) struct Data {
    pub(super) n: usize,
    pub(super) d: usize,
    pub(super) z: DVector<f64>,
    /// The inputs, point-major (`a * d + j`).
    pub(super) rows: Vec<f64>,
}

impl Data {
    pub(super) fn new(x: &[Vec<f64>], y: &[f64]) -> Result<(Self, f64, f64), GpError> {
        let (n, d) = validate(x, y)?;
        let (y_mean, y_std) = standardisation(y);
        let z = DVector::from_iterator(n, y.iter().map(|v| (v - y_mean) / y_std));
        let rows = x.concat();
        Ok((Self { n, d, z, rows }, y_mean, y_std))
    }
}

/// Number of points and input dimension of training data, or what is wrong
/// with it (empty, ragged, non-finite).
pub(super) fn validate(x: &[Vec<f64>], y: &[f64]) -> Result<(usize, usize), GpError> {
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
pub(super) fn standardisation(y: &[f64]) -> (f64, f64) {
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
