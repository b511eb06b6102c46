//! Acquisition functions for minimising lap time, and their maximiser (the
//! "next candidate" step of Jain & Morari's Algorithm 2).
//!
//! With posterior mean μ and standard deviation σ of the lap time at x and the
//! best lap time so far `best`, the improvement is `max(0, best − f)` and
//!
//! ```text
//! z = (best − μ) / σ,   EI = σ h(z),   h(z) = φ(z) + z Φ(z).
//! ```
//!
//! `ln EI = ln h(z) + ln σ` is evaluated as in Ament et al. (2023), eq. 9, so
//! it stays finite and smooth far below the incumbent:
//!
//! ```text
//! ln h(z) = ln(φ(z) + z Φ(z))                                     z > −1
//!         = −z²/2 − ln√(2π) + log1mexp(ln(erfcx(−z/√2) |z|) + ln√(π/2))   −1/√ε < z ≤ −1
//!         = −z²/2 − ln√(2π) − 2 ln|z|                              z ≤ −1/√ε
//! d ln h / dz = Φ(z) / h(z)
//! ```
//!
//! `erfc`/`erfcx` use the positive-term series of erf for |x| < 2 and the
//! Laplace continued fraction (60 terms) for x ≥ 2, both near machine
//! precision; the inverse normal CDF is Acklam's rational approximation
//! refined by one Halley step.
//!
//! Noisy EI (Letham et al. 2019) averages, over S fixed quasi-random draws of
//! the joint posterior of the latent lap times at the observed points and the
//! candidate, the improvement `max(0, min_i f_obs,i − f_cand)`. The draws use
//! the block Cholesky factor of that joint covariance:
//!
//! ```text
//! f_obs = m_o + L_o ε_o,   f_cand = μ + lᵀ ε_o + l_c ε_c,
//! L_o l = Cov[f_obs, f_cand],   l_c² = σ² − lᵀ l,
//! ```
//!
//! so `L_o` is factorised once per maximisation and a candidate costs O(n² + S n).
//! The standard normals come from a Halton sequence with fixed pseudo-random
//! digit permutations (the candidate's ε_c gets base 2), mapped by the inverse
//! normal CDF: deterministic, and free of the correlations that plain Halton
//! has in high dimensions.
//!
//! Reference: D. R. Jones, M. Schonlau and W. J. Welch, "Efficient global
//! optimization of expensive black-box functions", J. Global Optim. 1998 (EI);
//! S. Ament et al., "Unexpected improvements to expected improvement for
//! Bayesian optimization", NeurIPS 2023 (log-EI); B. Letham et al.,
//! "Constrained Bayesian optimization with noisy experiments", Bayesian
//! Analysis 2019 (NEI); P. J. Acklam, "An algorithm for computing the inverse
//! normal cumulative distribution function", 2003.

use super::gp::{cholesky_with_jitter, minimize_box, Gp, GpError};
use nalgebra::{DMatrix, DVector};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

const SQRT_2: f64 = std::f64::consts::SQRT_2;
const FRAC_1_SQRT_PI: f64 = 0.564_189_583_547_756_3;
const SQRT_2PI: f64 = 2.506_628_274_631_000_5;
/// ln √(2π).
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;
/// ln √(π/2).
const LN_SQRT_PI_OVER_2: f64 = 0.225_791_352_644_727_4;
/// Posterior standard deviations below this (seconds) are treated as this.
const MIN_STD: f64 = 1e-12;

/// Complementary error function erfc(x) = 1 − erf(x).
pub fn erfc(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    if x < 2.0 {
        1.0 - erf_series(x)
    } else {
        (-x * x).exp() * erfcx_continued_fraction(x)
    }
}

/// Scaled complementary error function erfcx(x) = exp(x²) erfc(x).
pub fn erfcx(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 * (x * x).exp() - erfcx(-x);
    }
    if x < 2.0 {
        (x * x).exp() * (1.0 - erf_series(x))
    } else {
        erfcx_continued_fraction(x)
    }
}

/// erf(x) = (2/√π) e^{−x²} Σ 2ⁿ x^{2n+1} / (1·3·…·(2n+1)): all terms positive,
/// so no cancellation; used for 0 ≤ x < 2.
fn erf_series(x: f64) -> f64 {
    let x2 = x * x;
    let mut term = x;
    let mut sum = x;
    let mut n = 0.0;
    while term > 1e-17 * sum {
        n += 1.0;
        term *= 2.0 * x2 / (2.0 * n + 1.0);
        sum += term;
    }
    2.0 * FRAC_1_SQRT_PI * (-x2).exp() * sum
}

/// erfcx(x) = (1/√π) / (x + (1/2)/(x + 1/(x + (3/2)/(x + …)))), for x ≥ 2,
/// evaluated bottom-up; 60 terms reach full precision at x = 2.
fn erfcx_continued_fraction(x: f64) -> f64 {
    let mut t = x;
    for k in (1..=60).rev() {
        t = x + 0.5 * k as f64 / t;
    }
    FRAC_1_SQRT_PI / t
}

/// Standard normal density φ(z).
pub fn normal_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / SQRT_2PI
}

/// Standard normal distribution function Φ(z).
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * erfc(-z / SQRT_2)
}

/// ln Φ(z), accurate in both tails.
pub fn log_normal_cdf(z: f64) -> f64 {
    if z < 0.0 {
        let u = -z / SQRT_2;
        (0.5 * erfcx(u)).ln() - u * u
    } else {
        (-0.5 * erfc(z / SQRT_2)).ln_1p()
    }
}

/// Inverse of Φ: the z with Φ(z) = p (−∞ at 0, +∞ at 1, NaN outside [0, 1]).
pub fn inverse_normal_cdf(p: f64) -> f64 {
    if !(0.0..=1.0).contains(&p) {
        return f64::NAN;
    }
    if p == 0.0 {
        return f64::NEG_INFINITY;
    }
    if p == 1.0 {
        return f64::INFINITY;
    }
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const P_LOW: f64 = 0.02425;
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    let mut x = if p < P_LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p <= 1.0 - P_LOW {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    };
    // One Halley step on Φ(x) − p (Acklam's refinement) gives full precision.
    let e = normal_cdf(x) - p;
    let u = e * SQRT_2PI * (0.5 * x * x).exp();
    if u.is_finite() {
        x -= u / (1.0 + 0.5 * x * u);
    }
    x
}

/// ln(1 − eˣ) for x < 0, accurate near 0 and far below it.
fn log1mexp(x: f64) -> f64 {
    if x > -std::f64::consts::LN_2 {
        (-x.exp_m1()).ln()
    } else {
        (-x.exp()).ln_1p()
    }
}

/// ln h(z) with h(z) = φ(z) + z Φ(z), finite for every finite z (Ament et al.
/// 2023, eq. 9).
pub fn log_h(z: f64) -> f64 {
    if z > -1.0 {
        (normal_pdf(z) + z * normal_cdf(z)).ln()
    } else if z > -1.0 / f64::EPSILON.sqrt() {
        let u = -z / SQRT_2;
        -0.5 * z * z - LN_SQRT_2PI + log1mexp((erfcx(u) * -z).ln() + LN_SQRT_PI_OVER_2)
    } else {
        -0.5 * z * z - LN_SQRT_2PI - 2.0 * (-z).ln()
    }
}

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

/// The first `count` primes.
fn first_primes(count: usize) -> Vec<u64> {
    let mut primes: Vec<u64> = Vec::with_capacity(count);
    let mut c = 2u64;
    while primes.len() < count {
        if primes
            .iter()
            .take_while(|p| *p * *p <= c)
            .all(|p| !c.is_multiple_of(*p))
        {
            primes.push(c);
        }
        c += 1;
    }
    primes
}

/// `count` quasi-random standard normal vectors of length `dims`: a Halton
/// sequence with fixed random digit permutations (seeded, 0 kept fixed),
/// centred in its finest stratum, mapped by [`inverse_normal_cdf`]. Row-major:
/// `result[sample][dim]`. Dimension 0 uses base 2.
pub fn qmc_normal_samples(count: usize, dims: usize, seed: u64) -> Vec<Vec<f64>> {
    let primes = first_primes(dims);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = vec![vec![0.0; dims]; count];
    for (j, &base) in primes.iter().enumerate() {
        let mut perm: Vec<u64> = (0..base).collect();
        perm[1..].shuffle(&mut rng);
        // Number of digits needed for `count` indices, for the centring shift.
        let mut resolution = 1.0;
        let mut span = 1u64;
        while span < count as u64 {
            span = span.saturating_mul(base);
            resolution /= base as f64;
        }
        for (i, row) in out.iter_mut().enumerate() {
            let mut idx = i as u64;
            let mut f = 1.0 / base as f64;
            let mut u = 0.0;
            while idx > 0 {
                u += f * perm[(idx % base) as usize] as f64;
                idx /= base;
                f /= base as f64;
            }
            let u = (u + 0.5 * resolution).fract();
            row[j] = inverse_normal_cdf(u);
        }
    }
    out
}

/// Monte-Carlo noisy expected improvement over a fitted GP, with its base
/// samples and the posterior at the observed points fixed at construction.
pub struct NoisyEi<'a> {
    gp: &'a Gp,
    /// Lower Cholesky factor of the posterior covariance at the observed points.
    l_obs: DMatrix<f64>,
    /// ε_o for every sample (S × n).
    eps_obs: DMatrix<f64>,
    /// ε_c for every sample.
    eps_cand: Vec<f64>,
    /// min_i f_obs,i for every sample (seconds).
    min_obs: Vec<f64>,
}

impl<'a> NoisyEi<'a> {
    /// Prepares NEI with `samples` quasi-random draws from `seed`; fails only if
    /// the posterior covariance at the observed points cannot be factorised.
    pub fn new(gp: &'a Gp, samples: usize, seed: u64) -> Result<Self, GpError> {
        Self::with_baseline(gp, samples, seed, None)
    }

    /// Like [`NoisyEi::new`], but the improvement is measured against the
    /// observed points with `baseline[i]` true only (the feasible ones, for
    /// constrained problems; Letham et al. 2019, section 4). All points when
    /// `None` or when no point is marked.
    pub fn with_baseline(
        gp: &'a Gp,
        samples: usize,
        seed: u64,
        baseline: Option<&[bool]>,
    ) -> Result<Self, GpError> {
        let n = gp.train_x().len();
        let in_base = |i: usize| match baseline {
            Some(b) if b.iter().any(|&x| x) => b.get(i).copied().unwrap_or(false),
            _ => true,
        };
        let (m_obs, cov) = gp.joint_posterior(gp.train_x());
        let (chol, _) = cholesky_with_jitter(&cov)?;
        let l_obs = chol.l();
        let normals = qmc_normal_samples(samples.max(1), n + 1, seed);
        let eps_cand: Vec<f64> = normals.iter().map(|r| r[0]).collect();
        let eps_obs = DMatrix::from_fn(normals.len(), n, |s, i| normals[s][i + 1]);
        let f_obs = &eps_obs * l_obs.transpose(); // S × n, without the mean
        let min_obs = (0..normals.len())
            .map(|s| {
                (0..n)
                    .filter(|&i| in_base(i))
                    .map(|i| m_obs[i] + f_obs[(s, i)])
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        Ok(Self {
            gp,
            l_obs,
            eps_obs,
            eps_cand,
            min_obs,
        })
    }

    /// Number of Monte-Carlo samples S.
    pub fn samples(&self) -> usize {
        self.eps_cand.len()
    }

    /// NEI at `x`, seconds.
    pub fn value(&self, x: &[f64]) -> f64 {
        let (mean, var) = self.gp.predict(x);
        let mut l = self.gp.train_cross_covariance(x);
        self.l_obs.solve_lower_triangular_unchecked_mut(&mut l);
        let l_c = (var - l.dot(&l)).max(0.0).sqrt();
        let a = &self.eps_obs * &l;
        let total: f64 = (0..self.samples())
            .map(|s| (self.min_obs[s] - (mean + a[s] + l_c * self.eps_cand[s])).max(0.0))
            .sum();
        total / self.samples() as f64
    }

    /// NEI at `x` (seconds) and its gradient with respect to x.
    pub fn value_with_gradient(&self, x: &[f64]) -> (f64, Vec<f64>) {
        let (mean, var, dmean, dvar) = self.gp.predict_with_gradient(x);
        let (mut l, mut dl) = self.gp.train_cross_covariance_with_jacobian(x);
        self.l_obs.solve_lower_triangular_unchecked_mut(&mut l);
        self.l_obs.solve_lower_triangular_unchecked_mut(&mut dl);
        let l_c2 = var - l.dot(&l);
        let l_c = l_c2.max(0.0).sqrt();
        let a = &self.eps_obs * &l;
        let n = l.len();
        let mut total = 0.0;
        let mut active = 0.0;
        let mut eps_obs_sum = DVector::zeros(n);
        let mut eps_cand_sum = 0.0;
        for s in 0..self.samples() {
            let imp = self.min_obs[s] - (mean + a[s] + l_c * self.eps_cand[s]);
            if imp > 0.0 {
                total += imp;
                active += 1.0;
                eps_obs_sum += self.eps_obs.row(s).transpose();
                eps_cand_sum += self.eps_cand[s];
            }
        }
        let s_count = self.samples() as f64;
        let d = x.len();
        let mut grad = vec![0.0; d];
        if active > 0.0 {
            let from_l = dl.tr_mul(&eps_obs_sum);
            let ltdl = dl.tr_mul(&l);
            for j in 0..d {
                let dl_c = if l_c2 > 0.0 && l_c > 0.0 {
                    (dvar[j] - 2.0 * ltdl[j]) / (2.0 * l_c)
                } else {
                    0.0
                };
                grad[j] = -(active * dmean[j] + from_l[j] + eps_cand_sum * dl_c) / s_count;
            }
        }
        (total / s_count, grad)
    }
}

/// Which acquisition chooses the next candidate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Acquisition {
    /// Expected improvement over the best observed lap time.
    Ei,
    /// Noisy expected improvement (Monte Carlo over the joint posterior).
    Nei,
    /// Uniform random sampling in the box (the paper's baseline).
    Random,
}

/// Settings of [`maximize`], with documented defaults.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MaximizeSettings {
    /// Uniform raw samples in the box (default 1024).
    pub raw_samples: usize,
    /// Best training points (lowest lap time) to perturb (default 5).
    pub perturbed_points: usize,
    /// Perturbations around each of them (default 32).
    pub perturbations_per_point: usize,
    /// Standard deviation of a perturbation, unit-box units (default 0.05).
    pub perturbation_scale: f64,
    /// Best raw samples refined by the bounded quasi-Newton search (default 5).
    pub starts: usize,
    /// Iteration limit of each refinement (default 50).
    pub max_iters: usize,
    /// Monte-Carlo samples of NEI (default 128).
    pub nei_samples: usize,
    /// Seed of NEI's quasi-random base samples (default 0).
    pub nei_seed: u64,
}

impl Default for MaximizeSettings {
    fn default() -> Self {
        Self {
            raw_samples: 1024,
            perturbed_points: 5,
            perturbations_per_point: 32,
            perturbation_scale: 0.05,
            starts: 5,
            max_iters: 50,
            nei_samples: 128,
            nei_seed: 0,
        }
    }
}

/// The next candidate chosen by [`maximize`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Proposal {
    /// Candidate in the unit box.
    pub x: Vec<f64>,
    /// Acquisition value at `x`: EI or NEI in seconds (not log); for `Random`
    /// the EI at `x`.
    pub value: f64,
    /// Best acquisition value among the raw samples, before refinement (seconds).
    pub raw_best_value: f64,
    /// The acquisition that was maximised: `Ei` when NEI was asked for but
    /// could not be set up or was zero at every raw sample.
    pub acquisition: Acquisition,
}

/// Posterior mean and standard deviation (floored at `MIN_STD`, where its
/// gradient is zero) with their gradients in x.
fn mean_std_with_gradient(gp: &Gp, x: &[f64]) -> (f64, f64, Vec<f64>, Vec<f64>) {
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

/// Log-acquisition used while maximising, times the probability of
/// feasibility where a constraint is given.
struct Scorer<'a> {
    kind: ScorerKind<'a>,
    feasibility: Option<&'a Feasibility<'a>>,
}

enum ScorerKind<'a> {
    Ei {
        gp: &'a Gp,
        best: f64,
    },
    Nei(NoisyEi<'a>),
    /// No feasible point yet: the probability of feasibility alone
    /// (Gelbart et al. 2014, section 3).
    FeasibilityOnly,
}

impl Scorer<'_> {
    /// Acquisition in seconds.
    fn value(&self, x: &[f64]) -> f64 {
        let pof = self.feasibility.map_or(1.0, |f| f.log_probability(x).exp());
        self.kind.value(x) * pof
    }

    /// ln acquisition.
    fn log_value(&self, x: &[f64]) -> f64 {
        self.kind.log_value(x) + self.feasibility.map_or(0.0, |f| f.log_probability(x))
    }

    /// ln acquisition and its gradient in x, `None` where it is −∞.
    fn log_value_with_gradient(&self, x: &[f64]) -> Option<(f64, Vec<f64>)> {
        let (v, mut g) = self.kind.log_value_with_gradient(x)?;
        match self.feasibility {
            None => Some((v, g)),
            Some(f) => {
                let (lp, gp) = f.log_probability_with_gradient(x);
                g.iter_mut().zip(&gp).for_each(|(a, b)| *a += b);
                Some((v + lp, g))
            }
        }
    }
}

impl ScorerKind<'_> {
    /// Acquisition in seconds.
    fn value(&self, x: &[f64]) -> f64 {
        match self {
            ScorerKind::Ei { gp, best } => {
                let (m, v) = gp.predict(x);
                expected_improvement(m, v.sqrt().max(MIN_STD), *best)
            }
            ScorerKind::Nei(nei) => nei.value(x),
            ScorerKind::FeasibilityOnly => 1.0,
        }
    }

    /// ln acquisition.
    fn log_value(&self, x: &[f64]) -> f64 {
        match self {
            ScorerKind::Ei { gp, best } => {
                let (m, v) = gp.predict(x);
                log_expected_improvement(m, v.sqrt().max(MIN_STD), *best)
            }
            ScorerKind::Nei(nei) => nei.value(x).ln(),
            ScorerKind::FeasibilityOnly => 0.0,
        }
    }

    /// ln acquisition and its gradient in x, `None` where it is −∞.
    fn log_value_with_gradient(&self, x: &[f64]) -> Option<(f64, Vec<f64>)> {
        match self {
            ScorerKind::Ei { gp, best } => {
                let (m, std, dm, dstd) = mean_std_with_gradient(gp, x);
                let (lv, d_mean, d_std) = log_expected_improvement_with_gradient(m, std, *best);
                let grad = dm
                    .iter()
                    .zip(&dstd)
                    .map(|(a, b)| d_mean * a + d_std * b)
                    .collect();
                Some((lv, grad))
            }
            ScorerKind::Nei(nei) => {
                let (v, g) = nei.value_with_gradient(x);
                (v > 0.0).then(|| (v.ln(), g.iter().map(|g| g / v).collect()))
            }
            ScorerKind::FeasibilityOnly => Some((0.0, vec![0.0; x.len()])),
        }
    }
}

/// A standard normal deviate from `rng` (inverse-CDF method).
fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u: f64 = rng.random();
    inverse_normal_cdf(u.max(f64::MIN_POSITIVE))
}

/// Chooses the next candidate in `[0, 1]^dim` by maximising `acq` (lap time
/// is minimised, `best` is the incumbent lap time in seconds): raw samples,
/// then projected L-BFGS on the log-acquisition from the best few. `Random`
/// draws one uniform point. Deterministic for a given `rng` state. The GP's
/// input dimension is used for EI and NEI (`dim` must equal it).
pub fn maximize(
    gp: &Gp,
    acq: Acquisition,
    best: f64,
    dim: usize,
    rng: &mut impl Rng,
    settings: &MaximizeSettings,
) -> Proposal {
    maximize_constrained(gp, None, acq, best, dim, rng, settings)
}

/// [`maximize`] with an optional constraint: the acquisition is weighted by
/// the probability of feasibility, NEI measures improvement over the
/// feasible observations only, and the local perturbations start from the
/// best feasible training points.
pub fn maximize_constrained(
    gp: &Gp,
    feasibility: Option<&Feasibility>,
    acq: Acquisition,
    best: f64,
    dim: usize,
    rng: &mut impl Rng,
    settings: &MaximizeSettings,
) -> Proposal {
    let wrap = |kind| Scorer { kind, feasibility };
    if acq == Acquisition::Random {
        let x: Vec<f64> = (0..dim).map(|_| rng.random::<f64>()).collect();
        let value = if x.len() == gp.dim() {
            ScorerKind::Ei { gp, best }.value(&x)
        } else {
            f64::NAN
        };
        return Proposal {
            x,
            value,
            raw_best_value: value,
            acquisition: Acquisition::Random,
        };
    }
    let d = gp.dim();
    let mut raw: Vec<Vec<f64>> = (0..settings.raw_samples)
        .map(|_| (0..d).map(|_| rng.random::<f64>()).collect())
        .collect();
    let mut order: Vec<usize> = (0..gp.train_y().len()).collect();
    let infeasible =
        |i: usize| feasibility.is_some_and(|f| !f.feasible.get(i).copied().unwrap_or(false));
    order.sort_by(|&a, &b| {
        infeasible(a)
            .cmp(&infeasible(b))
            .then(gp.train_y()[a].total_cmp(&gp.train_y()[b]))
    });
    for &i in order.iter().take(settings.perturbed_points) {
        for _ in 0..settings.perturbations_per_point {
            raw.push(
                gp.train_x()[i]
                    .iter()
                    .map(|v| {
                        (v + settings.perturbation_scale * standard_normal(rng)).clamp(0.0, 1.0)
                    })
                    .collect(),
            );
        }
    }
    if raw.is_empty() {
        raw.push(vec![0.5; d]);
    }

    let mut used = Acquisition::Ei;
    let mut scorer = wrap(ScorerKind::Ei { gp, best });
    if feasibility.is_some() && !best.is_finite() {
        scorer = wrap(ScorerKind::FeasibilityOnly);
    } else if acq == Acquisition::Nei {
        let baseline = feasibility.map(|f| f.feasible.as_slice());
        if let Ok(nei) =
            NoisyEi::with_baseline(gp, settings.nei_samples, settings.nei_seed, baseline)
        {
            scorer = wrap(ScorerKind::Nei(nei));
            used = Acquisition::Nei;
        }
    }
    let mut scores: Vec<f64> = raw.iter().map(|x| scorer.log_value(x)).collect();
    if used == Acquisition::Nei && scores.iter().all(|s| *s == f64::NEG_INFINITY) {
        scorer = wrap(ScorerKind::Ei { gp, best });
        used = Acquisition::Ei;
        scores = raw.iter().map(|x| scorer.log_value(x)).collect();
    }
    let mut ranked: Vec<usize> = (0..raw.len()).collect();
    ranked.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    let raw_best = ranked[0];
    let raw_best_value = scorer.value(&raw[raw_best]);

    let lower = vec![0.0; d];
    let upper = vec![1.0; d];
    let mut best_x = raw[raw_best].clone();
    let mut best_score = scores[raw_best];
    for &i in ranked.iter().take(settings.starts.max(1)) {
        let m = minimize_box(
            |x| {
                scorer
                    .log_value_with_gradient(x)
                    .map(|(v, g)| (-v, g.iter().map(|g| -g).collect()))
            },
            &raw[i],
            &lower,
            &upper,
            settings.max_iters,
        );
        if -m.value > best_score {
            best_score = -m.value;
            best_x = m.x;
        }
    }
    let value = scorer.value(&best_x);
    Proposal {
        x: best_x,
        value,
        raw_best_value,
        acquisition: used,
    }
}

#[cfg(test)]
mod tests {
    use super::super::gp::{GpSettings, Hyperparameters};
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn erfc_and_erfcx_match_high_precision_values() {
        // Reference values from mpmath at 40 digits.
        let erfc_ref = [
            (0.1, 0.887_537_083_981_715),
            (0.5, 0.479_500_122_186_953_5),
            (1.0, 0.157_299_207_050_285_13),
            (1.9, 0.007_209_570_764_742_532_8),
            (2.0, 0.004_677_734_981_047_266),
            (2.5, 0.000_406_952_017_444_958_9),
            (3.0, 2.209_049_699_858_544e-5),
            (5.0, 1.537_459_794_428_035e-12),
            (10.0, 2.088_487_583_762_545e-45),
        ];
        for (x, v) in erfc_ref {
            assert!(rel(erfc(x), v) < 1e-13, "erfc({x}) = {} vs {v}", erfc(x));
            assert!((erfc(-x) - (2.0 - v)).abs() < 1e-15);
        }
        let erfcx_ref = [
            (0.7, 0.525_930_337_349_441),
            (2.0, 0.255_395_676_310_505_74),
            (5.0, 0.110_704_637_733_068_63),
            (30.0, 0.018_795_888_861_416_75),
            (1e3, 0.000_564_189_301_453_387_6),
        ];
        for (x, v) in erfcx_ref {
            assert!(rel(erfcx(x), v) < 1e-13, "erfcx({x}) = {} vs {v}", erfcx(x));
        }
        // The two branches agree where both are valid.
        for i in 0..20 {
            let x = 2.0 + i as f64 * 0.05;
            let series = (x * x).exp() * (1.0 - erf_series(x));
            // 1 − erf(x) carries an absolute rounding error of a few ulps of 1.
            let tol = 4.0 * f64::EPSILON / erfc(x);
            assert!(rel(series, erfcx_continued_fraction(x)) < tol, "x={x}");
        }
    }

    #[test]
    fn normal_log_cdf_and_inverse_match_high_precision_values() {
        let log_cdf_ref = [
            (-40.0, -804.608_442_013_753_8),
            (-10.0, -53.231_285_150_512_47),
            (-3.0, -6.607_726_221_510_35),
            (0.0, -std::f64::consts::LN_2),
            (2.0, -0.023_012_909_328_963_488),
            (8.0, -6.220_960_574_271_786e-16),
        ];
        for (z, v) in log_cdf_ref {
            assert!(
                rel(log_normal_cdf(z), v) < 1e-12,
                "lnΦ({z}) = {}",
                log_normal_cdf(z)
            );
        }
        let ppf_ref = [
            (1e-10, -6.361_340_902_404_056),
            (0.01, -2.326_347_874_040_841),
            (0.3, -0.524_400_512_708_040_8),
            (0.975, 1.959_963_984_540_054),
        ];
        for (p, v) in ppf_ref {
            assert!(rel(inverse_normal_cdf(p), v) < 1e-12, "Φ⁻¹({p})");
        }
        for i in 1..200 {
            let p = i as f64 / 200.0;
            assert!((normal_cdf(inverse_normal_cdf(p)) - p).abs() < 1e-15);
        }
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
    fn log_h_matches_high_precision_values_and_the_asymptote() {
        let reference = [
            (-40.0, -808.298_568_356_619_9),
            (-10.0, -55.553_122_036_122_36),
            (-3.0, -7.869_686_059_603_029),
            (-1.0, -2.485_121_025_712_641_3),
            (-0.5, -1.620_516_264_387_32),
            (0.0, -0.918_938_533_204_672_7),
            (2.0, 0.697_383_545_788_228_3),
        ];
        for (z, v) in reference {
            assert!(rel(log_h(z), v) < 1e-11, "ln h({z}) = {}", log_h(z));
        }
        // h(z) ≈ φ(z)/z² (1 − 3/z² + 15/z⁴) for z ≪ 0.
        for z in [-1e3, -1e5, -1e7, -1e8] {
            let z2 = z * z;
            let asymptote =
                -0.5 * z2 - LN_SQRT_2PI - z2.ln() + (-3.0 / z2 + 15.0 / (z2 * z2)).ln_1p();
            assert!(rel(log_h(z), asymptote) < 1e-12, "z={z}");
        }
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

    fn sine_gp(noise: f64) -> Gp {
        let x: Vec<Vec<f64>> = (0..6).map(|i| vec![i as f64 / 5.0]).collect();
        let y: Vec<f64> = x.iter().map(|p| 20.0 + (6.0 * p[0]).sin()).collect();
        let settings = GpSettings {
            noise_floor: noise,
            ..GpSettings::default()
        };
        let hyper = Hyperparameters {
            log_lengthscales: vec![(0.25f64).ln()],
            log_outputscale: 0.0,
            log_noise: noise.ln(),
            mean: 0.0,
        };
        Gp::fit_fixed(&x, &y, hyper, &settings).expect("fit")
    }

    #[test]
    fn noisy_ei_approaches_ei_when_noise_vanishes() {
        let gp = sine_gp(1e-9);
        let best = gp.train_y().iter().copied().fold(f64::INFINITY, f64::min);
        // 128 stratified draws resolve EI well where it is not a far-tail
        // quantity; farther out (t = 0.9, z ≈ −1.9) more draws are needed.
        let cases: [(usize, &[f64]); 2] = [
            (128, &[0.7, 0.74, 0.78, 0.82, 0.86]),
            (2048, &[0.7, 0.74, 0.78, 0.82, 0.86, 0.9]),
        ];
        for (samples, points) in cases {
            let nei = NoisyEi::new(&gp, samples, 7).expect("nei");
            for &t in points {
                let (m, v) = gp.predict(&[t]);
                let ei = expected_improvement(m, v.sqrt(), best);
                assert!(ei > 1e-3, "test point {t} has too little EI");
                let value = nei.value(&[t]);
                assert!(rel(value, ei) < 0.05, "t={t} S={samples}: {value} vs {ei}");
            }
        }
    }

    #[test]
    fn noisy_ei_is_deterministic_and_its_gradient_matches_finite_differences() {
        let gp = sine_gp(1e-4);
        let a = NoisyEi::new(&gp, 128, 3).expect("nei");
        let b = NoisyEi::new(&gp, 128, 3).expect("nei");
        assert_eq!(a.value(&[0.77]), b.value(&[0.77]));
        let (v, g) = a.value_with_gradient(&[0.77]);
        assert!((v - a.value(&[0.77])).abs() < 1e-15);
        let h = 1e-7;
        let fd = (a.value(&[0.77 + h]) - a.value(&[0.77 - h])) / (2.0 * h);
        assert!(rel(g[0], fd) < 1e-3, "{} vs {fd}", g[0]);
    }

    #[test]
    fn qmc_normals_have_unit_moments_and_little_cross_correlation() {
        let s = qmc_normal_samples(512, 60, 1);
        for j in [0, 1, 30, 59] {
            let mean = s.iter().map(|r| r[j]).sum::<f64>() / 512.0;
            let var = s.iter().map(|r| r[j] * r[j]).sum::<f64>() / 512.0;
            assert!(
                mean.abs() < 0.05 && (var - 1.0).abs() < 0.1,
                "dim {j}: {mean} {var}"
            );
        }
        let corr = s.iter().map(|r| r[58] * r[59]).sum::<f64>() / 512.0;
        assert!(corr.abs() < 0.15, "{corr}");
    }

    fn bowl_gp() -> Gp {
        let mut x = Vec::new();
        for i in 0..5 {
            for j in 0..5 {
                x.push(vec![0.1 + 0.2 * i as f64, 0.1 + 0.2 * j as f64]);
            }
        }
        let y: Vec<f64> = x
            .iter()
            .map(|p| 5.0 + (p[0] - 0.37).powi(2) + 2.0 * (p[1] - 0.62).powi(2))
            .collect();
        let hyper = Hyperparameters {
            log_lengthscales: vec![(0.4f64).ln(), (0.3f64).ln()],
            log_outputscale: 0.5,
            log_noise: (1e-5f64).ln(),
            mean: 0.0,
        };
        Gp::fit_fixed(&x, &y, hyper, &GpSettings::default()).expect("fit")
    }

    #[test]
    fn maximiser_reaches_the_grid_maximum_of_ei_on_a_2d_bowl() {
        let gp = bowl_gp();
        let best = gp.train_y().iter().copied().fold(f64::INFINITY, f64::min);
        let mut grid_best = 0.0f64;
        for i in 0..=200 {
            for j in 0..=200 {
                let p = [i as f64 / 200.0, j as f64 / 200.0];
                let (m, v) = gp.predict(&p);
                grid_best = grid_best.max(expected_improvement(m, v.sqrt(), best));
            }
        }
        let settings = MaximizeSettings {
            raw_samples: 256,
            ..MaximizeSettings::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let p = maximize(&gp, Acquisition::Ei, best, 2, &mut rng, &settings);
        assert_eq!(p.acquisition, Acquisition::Ei);
        assert!(p.value >= p.raw_best_value);
        assert!(
            p.value >= grid_best * (1.0 - 1e-6),
            "{} vs grid {grid_best}",
            p.value
        );
        let (m, v) = gp.predict(&p.x);
        assert!((expected_improvement(m, v.sqrt(), best) - p.value).abs() < 1e-15);
        // Same rng state, same proposal.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let q = maximize(&gp, Acquisition::Ei, best, 2, &mut rng, &settings);
        assert_eq!(p.x, q.x);
    }

    #[test]
    fn maximiser_with_nei_and_random_returns_points_in_the_box() {
        let gp = bowl_gp();
        let best = gp.train_y().iter().copied().fold(f64::INFINITY, f64::min);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let settings = MaximizeSettings::default();
        let p = maximize(&gp, Acquisition::Nei, best, 2, &mut rng, &settings);
        assert_eq!(p.acquisition, Acquisition::Nei);
        assert!(p.value >= p.raw_best_value && p.value > 0.0);
        let r = maximize(&gp, Acquisition::Random, best, 2, &mut rng, &settings);
        assert_eq!(r.acquisition, Acquisition::Random);
        for x in p.x.iter().chain(&r.x) {
            assert!((0.0..=1.0).contains(x));
        }
    }

    #[test]
    fn acquisition_names_are_lowercase_in_serde() {
        // serde_json is not a dependency; check the derive through a tiny
        // serializer-free round trip of the variant names instead.
        let names = [
            (Acquisition::Ei, "ei"),
            (Acquisition::Nei, "nei"),
            (Acquisition::Random, "random"),
        ];
        for (a, n) in names {
            let de: Acquisition =
                serde::Deserialize::deserialize(serde::de::value::StrDeserializer::<
                    serde::de::value::Error,
                >::new(n))
                .expect("known name");
            assert_eq!(de, a);
        }
    }

    #[test]
    #[ignore = "timing report, run with --ignored --nocapture"]
    fn timing_of_one_maximize_at_paper_scale() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let x: Vec<Vec<f64>> = (0..110)
            .map(|_| (0..21).map(|_| rng.random::<f64>()).collect())
            .collect();
        let y: Vec<f64> = x
            .iter()
            .map(|p| 10.0 + p.iter().map(|v| (v - 0.4).powi(2)).sum::<f64>())
            .collect();
        let t = std::time::Instant::now();
        let gp = Gp::fit(&x, &y, &GpSettings::default(), None).expect("fit");
        println!("fit n=110 d=21: {:?}", t.elapsed());
        let best = y.iter().copied().fold(f64::INFINITY, f64::min);
        for acq in [Acquisition::Ei, Acquisition::Nei] {
            let t = std::time::Instant::now();
            let p = maximize(&gp, acq, best, 21, &mut rng, &MaximizeSettings::default());
            println!(
                "maximize {acq:?}: {:?}, value {:.3e}, raw best {:.3e}",
                t.elapsed(),
                p.value,
                p.raw_best_value
            );
        }
    }
}
