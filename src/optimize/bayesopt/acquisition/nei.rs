//! Noisy expected improvement (Letham et al. 2019).
//!
//! NEI averages, over S fixed quasi-random draws of the joint posterior of
//! the latent lap times at the observed points and the candidate, the
//! improvement `max(0, min_i f_obs,i − f_cand)`. The draws use the block
//! Cholesky factor of that joint covariance:
//!
//! ```text
//! f_obs = m_o + L_o ε_o,   f_cand = μ + lᵀ ε_o + l_c ε_c,
//! L_o l = Cov[f_obs, f_cand],   l_c² = σ² − lᵀ l,
//! ```
//!
//! so `L_o` is factorised once per maximisation and a candidate costs O(n² + S n):
//! `l = L_o⁻¹ C k` with the n × n map `L_o⁻¹ C` formed once (C the GP's
//! [`Gp::noise_map`], k the candidate's kernel against the observed points).
//! The standard normals come from a Halton sequence with fixed pseudo-random
//! digit permutations (the candidate's ε_c gets base 2), mapped by the inverse
//! normal CDF: deterministic, and free of the correlations that plain Halton
//! has in high dimensions.
//!
//! Reference: B. Letham et al., "Constrained Bayesian optimization with noisy
//! experiments", Bayesian Analysis 2019.

use super::AcquisitionFunction;
use crate::optimize::bayesopt::gp::{cholesky_with_jitter, forward_substitution, Gp, GpError};
use crate::optimize::bayesopt::special::inverse_normal_cdf;
use nalgebra::{DMatrix, DVector};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::{Arc, Mutex, OnceLock};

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

/// The normals of [`qmc_normal_samples`] for `count` samples from `seed`,
/// at least `dims` per sample, from a cache: the samples of fewer
/// dimensions are a prefix of those of more (the digit permutations are
/// drawn a dimension at a time), and a search asks for one more dimension
/// each iteration.
fn cached_normals(count: usize, dims: usize, seed: u64) -> Arc<Vec<Vec<f64>>> {
    const CACHED_SAMPLE_SETS: usize = 4;
    type Cache = Mutex<Vec<((usize, u64), Arc<Vec<Vec<f64>>>)>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(Vec::new()));
    let mut entries = cache
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some((_, normals)) = entries.iter().find(|(key, normals)| {
        *key == (count, seed) && normals.first().is_some_and(|r| r.len() >= dims)
    }) {
        return Arc::clone(normals);
    }
    // Room for the next iterations' dimensions too.
    let normals = Arc::new(qmc_normal_samples(
        count,
        dims.max(1).next_power_of_two(),
        seed,
    ));
    entries.retain(|(key, _)| *key != (count, seed));
    // A few (count, seed) pairs at most (the search uses one).
    if entries.len() >= CACHED_SAMPLE_SETS {
        entries.remove(0);
    }
    entries.push(((count, seed), Arc::clone(&normals)));
    normals
}

/// Monte-Carlo noisy expected improvement over a fitted GP, with its base
/// samples and the posterior at the observed points fixed at construction.
pub struct NoisyEi<'a> {
    gp: &'a Gp,
    /// `L_o⁻¹ C`, C the GP's [`Gp::noise_map`]: takes the kernel `k` of a
    /// candidate against the observed points to `l = L_o⁻¹ Cov[f_obs,
    /// f_cand]`, and its Jacobian J to `L_o⁻¹ C J`.
    map: DMatrix<f64>,
    /// ε_o for every sample (S × n).
    eps_obs: DMatrix<f64>,
    /// Its transpose (n × S: a sample's ε_o contiguous), for the gradient's
    /// sum over the improving samples.
    eps_obs_t: DMatrix<f64>,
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
        let (l_obs, _) = cholesky_with_jitter(&cov)?;
        let mut map = gp.noise_map();
        forward_substitution(&l_obs, map.as_mut_slice());
        let normals = cached_normals(samples.max(1), n + 1, seed);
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
            map,
            eps_obs_t: eps_obs.transpose(),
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
    pub fn improvement(&self, x: &[f64]) -> f64 {
        let k = self.gp.kernel_std(x);
        let l = &self.map * &k;
        let (mean, var) = self.gp.predict_from_kernel(k);
        let l_c = (var - l.dot(&l)).max(0.0).sqrt();
        let a = &self.eps_obs * &l;
        let total: f64 = (0..self.samples())
            .map(|s| (self.min_obs[s] - (mean + a[s] + l_c * self.eps_cand[s])).max(0.0))
            .sum();
        total / self.samples() as f64
    }

    /// NEI at `x` (seconds) and its gradient with respect to x. The
    /// Jacobian of `l` is `M J` (M the map, J the kernel's Jacobian), only
    /// ever needed times a vector u: `(M J)ᵀ u = Jᵀ (Mᵀ u)`, O(n²) instead
    /// of the O(n² d) of forming it.
    pub fn improvement_with_gradient(&self, x: &[f64]) -> (f64, Vec<f64>) {
        let (k, jac) = self.gp.kernel_std_with_jacobian(x);
        let l = &self.map * &k;
        let (mean, var, dmean, dvar) = self.gp.predict_with_gradient_from_kernel(k, &jac);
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
                let column = &self.eps_obs_t.as_slice()[s * n..(s + 1) * n];
                for (sum, e) in eps_obs_sum.as_mut_slice().iter_mut().zip(column) {
                    *sum += e;
                }
                eps_cand_sum += self.eps_cand[s];
            }
        }
        let s_count = self.samples() as f64;
        let d = x.len();
        let mut grad = vec![0.0; d];
        if active > 0.0 {
            let from_l = jac.tr_mul(&self.map.tr_mul(&eps_obs_sum));
            let ltdl = jac.tr_mul(&self.map.tr_mul(&l));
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

/// `forward` is ln NEI (−∞ where no draw improves), `value` NEI in seconds.
impl AcquisitionFunction for NoisyEi<'_> {
    fn forward(&self, x: &[f64]) -> f64 {
        self.improvement(x).ln()
    }

    fn forward_with_gradient(&self, x: &[f64]) -> Option<(f64, Vec<f64>)> {
        let (v, g) = self.improvement_with_gradient(x);
        (v > 0.0).then(|| (v.ln(), g.iter().map(|g| g / v).collect()))
    }

    /// The posterior of all points at once: one triangular solve and two
    /// matrix products for the draws of every point, instead of a loop.
    fn forward_batch(&self, xs: &[Vec<f64>]) -> Vec<f64> {
        let ks = self.gp.cross_kernel(xs);
        let l = &self.map * &ks;
        let (means, vars) = self.gp.predict_batch_from_kernel(ks);
        let a = &self.eps_obs * &l;
        let count = self.samples();
        (0..xs.len())
            .map(|c| {
                let l_c = (vars[c] - l.column(c).norm_squared()).max(0.0).sqrt();
                let total: f64 = (0..count)
                    .map(|s| {
                        (self.min_obs[s] - (means[c] + a[(s, c)] + l_c * self.eps_cand[s])).max(0.0)
                    })
                    .sum();
                (total / count as f64).ln()
            })
            .collect()
    }

    fn value(&self, x: &[f64]) -> f64 {
        self.improvement(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimize::bayesopt::acquisition::expected_improvement;
    use crate::optimize::bayesopt::gp::{GpSettings, Hyperparameters};

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    /// The GP of x, y with fixed hyperparameters: `lengthscale` in every
    /// dimension, unit output scale, zero mean, noise `noise`.
    fn fixed_gp(
        x: &[Vec<f64>],
        y: &[f64],
        lengthscale: f64,
        noise: f64,
        settings: &GpSettings,
    ) -> Gp {
        let hyper = Hyperparameters {
            log_lengthscales: vec![lengthscale.ln(); x[0].len()],
            log_outputscale: 0.0,
            log_noise: noise.ln(),
            mean: 0.0,
        };
        Gp::fit_fixed(x, y, hyper, settings).expect("fit")
    }

    fn sine_gp(noise: f64) -> Gp {
        let x: Vec<Vec<f64>> = (0..6).map(|i| vec![i as f64 / 5.0]).collect();
        let y: Vec<f64> = x.iter().map(|p| 20.0 + (6.0 * p[0]).sin()).collect();
        let settings = GpSettings {
            noise_floor: noise,
            ..GpSettings::default()
        };
        fixed_gp(&x, &y, 0.25, noise, &settings)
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
                let value = nei.improvement(&[t]);
                assert!(rel(value, ei) < 0.05, "t={t} S={samples}: {value} vs {ei}");
            }
        }
    }

    #[test]
    fn noisy_ei_is_deterministic_and_its_gradient_matches_finite_differences() {
        let gp = sine_gp(1e-4);
        let a = NoisyEi::new(&gp, 128, 3).expect("nei");
        let b = NoisyEi::new(&gp, 128, 3).expect("nei");
        assert_eq!(a.improvement(&[0.77]), b.improvement(&[0.77]));
        let (v, g) = a.improvement_with_gradient(&[0.77]);
        assert!((v - a.improvement(&[0.77])).abs() < 1e-15);
        let h = 1e-7;
        let fd = (a.improvement(&[0.77 + h]) - a.improvement(&[0.77 - h])) / (2.0 * h);
        assert!(rel(g[0], fd) < 1e-3, "{} vs {fd}", g[0]);
    }

    #[test]
    fn batched_noisy_ei_equals_the_per_point_values() {
        let gp = sine_gp(1e-4);
        let nei = NoisyEi::new(&gp, 128, 5).expect("nei");
        let xs: Vec<Vec<f64>> = (0..40).map(|i| vec![i as f64 / 39.0]).collect();
        for (b, x) in nei.forward_batch(&xs).iter().zip(&xs) {
            let single = nei.forward(x);
            assert!(
                (b - single).abs() <= 1e-9 * (1.0 + single.abs()) || *b == single,
                "at {x:?}: {b} vs {single}"
            );
        }
    }

    #[test]
    fn the_map_gives_the_draws_of_the_posterior_on_clustered_points_at_the_noise_floor() {
        // 80 points in 4-D, half of them within 1e-3 of one another (a
        // search closing in on its incumbent), the noise at its floor: l
        // by the map against L_o⁻¹ (k − Vᵀ L⁻¹ k), the form without K⁻¹.
        let mut x: Vec<Vec<f64>> = (0..40)
            .map(|i| {
                let t = i as f64;
                (1..=4).map(|j| (0.37 * t * j as f64).fract()).collect()
            })
            .collect();
        for i in 0..40 {
            let t = i as f64;
            x.push(
                (1..=4)
                    .map(|j| 0.6 + 1e-3 * (0.71 * t * j as f64).fract())
                    .collect(),
            );
        }
        let y: Vec<f64> = x
            .iter()
            .map(|p| 6.0 + p.iter().map(|v| (v - 0.6) * (v - 0.6)).sum::<f64>())
            .collect();
        let gp = fixed_gp(&x, &y, 0.2, 1e-6, &GpSettings::default());
        let nei = NoisyEi::new(&gp, 128, 2).expect("nei");
        let (_, cov) = gp.joint_posterior(gp.train_x());
        let (l_obs, _) = cholesky_with_jitter(&cov).expect("factor");
        for p in [[0.6005, 0.6002, 0.6008, 0.6001], [0.3, 0.7, 0.1, 0.5]] {
            let mut direct = gp.train_cross_covariance(&p);
            forward_substitution(&l_obs, direct.as_mut_slice());
            let via = &nei.map * gp.kernel_std(&p);
            // l itself, relative to the posterior standard deviation (L_o⁻¹
            // amplifies rounding along the posterior's near-null directions
            // in both forms alike).
            let (mean, var) = gp.predict(&p);
            assert!(
                (&via - &direct).norm() <= 1e-3 * var.sqrt(),
                "{p:?}: {} apart, sd {}",
                (&via - &direct).norm(),
                var.sqrt()
            );
            // NEI from the direct l, against NEI by the map (to 0.1 %: at
            // the clustered point NEI is 2e-7 s, a near-null direction).
            let a = &nei.eps_obs * &direct;
            let l_c = (var - direct.dot(&direct)).max(0.0).sqrt();
            let reference = (0..nei.samples())
                .map(|s| (nei.min_obs[s] - (mean + a[s] + l_c * nei.eps_cand[s])).max(0.0))
                .sum::<f64>()
                / nei.samples() as f64;
            let value = nei.improvement(&p);
            assert!(
                (value - reference).abs() <= 1e-3 * reference.max(1e-12),
                "{p:?}: NEI {value} against {reference}"
            );
        }
    }

    #[test]
    fn cached_normals_are_the_samples_of_their_dimensions() {
        // Fewer dimensions are a prefix of more: what the cache relies on.
        let few = qmc_normal_samples(64, 7, 9);
        let many = qmc_normal_samples(64, 20, 9);
        for (a, b) in few.iter().zip(&many) {
            assert_eq!(a[..], b[..7]);
        }
        for dims in [7, 20, 3, 33] {
            let cached = cached_normals(64, dims, 9);
            let fresh = qmc_normal_samples(64, dims, 9);
            for (a, b) in cached.iter().zip(&fresh) {
                assert_eq!(a[..dims], b[..]);
            }
        }
    }

    #[test]
    fn noisy_ei_gradient_matches_finite_differences_in_three_dimensions() {
        let x: Vec<Vec<f64>> = (0..25)
            .map(|i| {
                let t = i as f64;
                vec![(0.37 * t).fract(), (0.61 * t).fract(), (0.83 * t).fract()]
            })
            .collect();
        let y: Vec<f64> = x
            .iter()
            .map(|p| 6.0 + (p[0] - 0.4).powi(2) + 0.5 * (3.0 * p[1]).sin() * p[2])
            .collect();
        let gp = fixed_gp(&x, &y, 0.3, 1e-4, &GpSettings::default());
        let nei = NoisyEi::new(&gp, 128, 4).expect("nei");
        // Points of a grid near the minimum (x₀ = 0.4, x₂ = 0) where NEI
        // is positive.
        let grid = (0..64).map(|i| {
            let c = |v: usize| (v as f64 + 0.5) / 4.0;
            [0.2 + 0.4 * c(i % 4), c((i / 4) % 4), 0.3 * c(i / 16)]
        });
        let points: Vec<[f64; 3]> = grid.filter(|p| nei.improvement(p) > 1e-4).collect();
        assert!(points.len() >= 3, "{} points with NEI", points.len());
        for p in points {
            let (v, g) = nei.improvement_with_gradient(&p);
            assert!((v - nei.improvement(&p)).abs() < 1e-12);
            for j in 0..3 {
                let h = 1e-6;
                let (mut hi, mut lo) = (p, p);
                hi[j] += h;
                lo[j] -= h;
                let fd = (nei.improvement(&hi) - nei.improvement(&lo)) / (2.0 * h);
                assert!(
                    (g[j] - fd).abs() <= 1e-3 * g.iter().fold(0.0f64, |m, v| m.max(v.abs())),
                    "{p:?} dim {j}: {} vs {fd}",
                    g[j]
                );
            }
        }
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
}
