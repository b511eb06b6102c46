//! The Gaussian process itself: the fitted
//! model, its conditioning on new points and its predictions.

use super::kernel::dimension_major;
use super::kernel::kernel_unit;
use super::kernel::matern52;
use super::kernel::scaled_sq_dists;
use super::likelihood::add_log_prior;
use super::likelihood::check_hyper;
use super::likelihood::evaluate;
use super::likelihood::parameter_box;
use super::likelihood::standardisation;
use super::likelihood::validate;
use super::likelihood::Data;
use super::likelihood::LN_2PI;
use super::linalg::cholesky_with_jitter;
use super::linalg::forward_substitution;
use super::linalg::lower_triangular_inverse;
use super::linalg::solve_lower_by_blocks;
use super::linalg::MIN_PIVOT;
use super::settings::GpError;
use super::settings::GpSettings;
use super::settings::Hyperparameters;
use crate::optimize::bounded::minimize_box;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A Gaussian process conditioned on training data with fixed hyperparameters.
#[derive(Clone, Debug)]
pub struct Gp {
    pub(super) x: Vec<Vec<f64>>,
    /// `x` dimension-major (`j * n + i`), for the kernel against all of it.
    pub(super) cols: Vec<f64>,
    pub(super) y: Vec<f64>,
    pub(super) hyper: Hyperparameters,
    pub(super) y_mean: f64,
    pub(super) y_std: f64,
    pub(super) inv_ell2: Vec<f64>,
    pub(super) outputscale: f64,
    /// σ_n² plus jitter, standardised units.
    pub(super) effective_noise: f64,
    pub(super) jitter: f64,
    pub(super) l: DMatrix<f64>,
    /// `L⁻¹ K_f` (noise-free kernel of the training points), standardised units.
    pub(super) v_train: DMatrix<f64>,
    pub(super) alpha: DVector<f64>,
    pub(super) lml: f64,
    pub(super) log_posterior: f64,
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

    pub(super) fn condition(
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
    pub(super) fn from_factor(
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
    pub(super) fn kernel_std_into(&self, x: &[f64], out: &mut [f64]) {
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
