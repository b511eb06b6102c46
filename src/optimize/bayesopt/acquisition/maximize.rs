//! The maximiser of an acquisition function over the unit box (BoTorch's
//! `optimize_acqf`): raw samples, uniform and around the best training
//! points, then projected L-BFGS from the best few.

use super::ei::ExpectedImprovement;
use super::parallel::{map_in_parallel, pieces};
use super::{Acquisition, AcquisitionFunction, AcquisitionStrategy, Feasibility, Models};
use crate::optimize::bayesopt::gp::Gp;
use crate::optimize::bayesopt::special::inverse_normal_cdf;
use crate::optimize::bounded::minimize_box;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Settings of [`maximize`], with documented defaults.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MaximizeSettings {
    /// Uniform raw samples in the box (default 128).
    pub raw_samples: usize,
    /// Best training points (lowest lap time) to perturb (default 5).
    pub perturbed_points: usize,
    /// Perturbations around each of them (default 32).
    pub perturbations_per_point: usize,
    /// Standard deviation of a perturbation, unit-box units (default 0.05).
    pub perturbation_scale: f64,
    /// Best raw samples refined by the bounded quasi-Newton search (default 4).
    pub starts: usize,
    /// Iteration limit of each refinement (default 40).
    pub max_iters: usize,
    /// Monte-Carlo samples of NEI (default 128).
    pub nei_samples: usize,
    /// Seed of NEI's quasi-random base samples (default 0).
    pub nei_seed: u64,
}

impl Default for MaximizeSettings {
    fn default() -> Self {
        Self {
            raw_samples: 128,
            perturbed_points: 5,
            perturbations_per_point: 32,
            perturbation_scale: 0.05,
            starts: 4,
            max_iters: 40,
            nei_samples: 128,
            nei_seed: 0,
        }
    }
}

/// The next candidate chosen by [`optimize_acqf`], [`propose`] or [`maximize`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Proposal {
    /// Candidate in the unit box.
    pub x: Vec<f64>,
    /// Acquisition value at `x` in its own units (EI or NEI in seconds, not
    /// log; [`AcquisitionFunction::value`]); for `Random` the EI at `x`.
    pub value: f64,
    /// Best acquisition value among the raw samples, before refinement.
    pub raw_best_value: f64,
    /// Best `forward` among the raw samples (−∞: the acquisition is zero at
    /// every one of them).
    pub raw_best_forward: f64,
    /// Whether the strategy's fallback was maximised (NEI zero at every raw
    /// sample, so EI).
    pub fell_back: bool,
}

/// A standard normal deviate from `rng` (inverse-CDF method).
fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u: f64 = rng.random();
    inverse_normal_cdf(u.max(f64::MIN_POSITIVE))
}

/// The starting points of a maximisation in `[0, 1]^d`, d the GP's input
/// dimension: `settings.raw_samples` uniform draws, then
/// `settings.perturbations_per_point` Gaussian perturbations of each of the
/// `settings.perturbed_points` best training points (lowest lap time, the
/// feasible ones first where there is a constraint), clamped to the box.
pub fn raw_samples(
    gp: &Gp,
    feasibility: Option<&Feasibility>,
    rng: &mut impl Rng,
    settings: &MaximizeSettings,
) -> Vec<Vec<f64>> {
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
    raw
}

/// Maximises `acq` over the unit box from the points `raw` (at least one,
/// all of one dimension): all are scored in one batch, then projected
/// L-BFGS on `forward` runs from the `settings.starts` best.
/// Deterministic.
pub fn optimize_acqf(
    acq: &dyn AcquisitionFunction,
    raw: &[Vec<f64>],
    settings: &MaximizeSettings,
) -> Proposal {
    let d = raw[0].len();
    let scores: Vec<f64> = map_in_parallel(&pieces(raw), |piece| acq.forward_batch(piece))
        .into_iter()
        .flatten()
        .collect();
    let mut ranked: Vec<usize> = (0..raw.len()).collect();
    ranked.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    let raw_best = ranked[0];
    let raw_best_value = acq.value(&raw[raw_best]);
    let lower = vec![0.0; d];
    let upper = vec![1.0; d];
    let mut best_x = raw[raw_best].clone();
    let mut best_score = scores[raw_best];
    let starts = &ranked[..settings.starts.max(1).min(ranked.len())];
    let refined = map_in_parallel(starts, |&i| {
        minimize_box(
            |x| {
                acq.forward_with_gradient(x)
                    .map(|(v, g)| (-v, g.iter().map(|g| -g).collect()))
            },
            &raw[i],
            &lower,
            &upper,
            settings.max_iters,
        )
    });
    for m in refined {
        if -m.value > best_score {
            best_score = -m.value;
            best_x = m.x;
        }
    }
    let value = acq.value(&best_x);
    Proposal {
        x: best_x,
        value,
        raw_best_value,
        raw_best_forward: scores[raw_best],
        fell_back: false,
    }
}

/// The next candidate of a model-based `strategy` (its
/// [`AcquisitionStrategy::uses_models`] true): the raw samples of the
/// models, the strategy's function maximised from them, and its fallback
/// from the same samples where the function is −∞ at all of them.
pub fn propose(
    strategy: &dyn AcquisitionStrategy,
    models: &Models,
    rng: &mut impl Rng,
) -> Proposal {
    let raw = raw_samples(models.objective, models.feasibility, rng, models.settings);
    let acq = strategy.build(models);
    let p = optimize_acqf(&*acq, &raw, models.settings);
    if p.raw_best_forward == f64::NEG_INFINITY {
        if let Some(fallback) = strategy.fallback(models) {
            return Proposal {
                fell_back: true,
                ..optimize_acqf(&*fallback, &raw, models.settings)
            };
        }
    }
    p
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
    if !acq.uses_models() {
        let x: Vec<f64> = (0..dim).map(|_| rng.random::<f64>()).collect();
        let value = if x.len() == gp.dim() {
            ExpectedImprovement { gp, best }.forward(&x)
        } else {
            f64::NAN
        };
        return Proposal {
            x,
            value,
            raw_best_value: value,
            raw_best_forward: value,
            fell_back: false,
        };
    }
    let models = Models {
        objective: gp,
        feasibility,
        best,
        settings,
    };
    propose(&acq, &models, rng)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::optimize::bayesopt::acquisition::expected_improvement;
    use crate::optimize::bayesopt::gp::{GpSettings, Hyperparameters};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A GP of a 2-d quadratic bowl on a 5 × 5 grid.
    pub(crate) fn bowl_gp() -> Gp {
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
        assert!(!p.fell_back);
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
    fn scores_of_the_raw_samples_do_not_depend_on_how_they_are_cut() {
        // The maximiser scores its raw samples in one piece per thread: each
        // point's score must be the same bits whichever piece it is in.
        let gp = bowl_gp();
        let best = gp.train_y().iter().copied().fold(f64::INFINITY, f64::min);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let settings = MaximizeSettings::default();
        let raw = raw_samples(&gp, None, &mut rng, &settings);
        let models = Models {
            objective: &gp,
            feasibility: None,
            best,
            settings: &settings,
        };
        for acq in [Acquisition::Ei, Acquisition::Nei] {
            let f = acq.build(&models);
            let whole = f.forward_batch(&raw);
            for cut in [1, 7, raw.len() / 2, raw.len() - 1] {
                let mut parts = f.forward_batch(&raw[..cut]);
                parts.extend(f.forward_batch(&raw[cut..]));
                assert_eq!(parts, whole, "{acq:?} cut at {cut}");
            }
        }
    }

    #[test]
    fn maximiser_with_nei_and_random_returns_points_in_the_box() {
        let gp = bowl_gp();
        let best = gp.train_y().iter().copied().fold(f64::INFINITY, f64::min);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let settings = MaximizeSettings::default();
        let p = maximize(&gp, Acquisition::Nei, best, 2, &mut rng, &settings);
        assert!(!p.fell_back);
        assert!(p.value >= p.raw_best_value && p.value > 0.0);
        let r = maximize(&gp, Acquisition::Random, best, 2, &mut rng, &settings);
        for x in p.x.iter().chain(&r.x) {
            assert!((0.0..=1.0).contains(x));
        }
    }
}
