//! The search loop: a random initial design, then one candidate per
//! iteration from the acquisition, until the budget is spent, the best lap
//! time stops improving or the run is cancelled.

use crate::optimize::bayesopt::acquisition::{
    self, parallel, AcquisitionStrategy, Feasibility, MaximizeSettings, Models,
};
use crate::optimize::bayesopt::gp::{Gp, GpError, GpSettings, Hyperparameters};
use crate::optimize::error::OptimizeError;
use crate::optimize::options::OptimizeOptions;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use super::evaluator::{Evaluator, Problem, SearchRecord};
use crate::optimize::result::{
    EvalStatus, Evaluation, NodeMarker, OptimizeResult, ResumeState, SearchSpace, StopReason,
    MAX_CHECK_POINTS,
};

/// GP targets of the history: the lap time of every line that was timed
/// (on the track or not; failed or inaccurate solves take the worst lap time
/// so far, so they repel the search without distorting the model's scale),
/// and where lines are kept on the track the constraint value `margin -
/// min_edge_distance` (feasible where <= 0, clipped to +-h so that a wild
/// line does not dominate the model).
fn gp_targets(history: &[Evaluation], margin: f64, half_range: f64) -> (Vec<f64>, Vec<f64>) {
    let timed = |e: &Evaluation| match (e.status, e.lap_time_s) {
        (EvalStatus::Ok | EvalStatus::OffTrack, Some(t)) => Some(t),
        _ => None,
    };
    let constraint = |e: &Evaluation| {
        e.min_edge_distance_m
            .map(|d| (margin - d).clamp(-half_range, half_range))
    };
    let worst_t = history.iter().filter_map(timed).fold(f64::NAN, f64::max);
    let worst_c = history
        .iter()
        .filter_map(constraint)
        .fold(f64::NAN, f64::max);
    let or =
        |v: Option<f64>, fallback: f64| v.unwrap_or(if fallback.is_nan() { 1.0 } else { fallback });
    let ys = history.iter().map(|e| or(timed(e), worst_t)).collect();
    let cs = history.iter().map(|e| or(constraint(e), worst_c)).collect();
    (ys, cs)
}

/// The paper's budget (10 + 100 evaluations): up to this many training
/// points the maximiser's settings stay as given, and the hyperparameters
/// are fitted again every [`REFIT_EVERY`] points.
pub(super) const REFIT_ALWAYS: usize = 110;
/// Up to this many training points the hyperparameters are fitted at every
/// point (they move most while the model knows little).
const REFIT_EVERY_POINT_UNTIL: usize = 20;
/// From [`REFIT_EVERY_POINT_UNTIL`] to [`REFIT_ALWAYS`] points, a fit every
/// this many points; in between, the model keeps the hyperparameters and
/// extends its Cholesky factor by one row per evaluation (`Gp::extended`,
/// O(n²) against the fit's O(n³) per L-BFGS step). A fit at every point
/// was half of a 10 + 100 run; with this, 20-seed means of the paper
/// benchmark moved within their 95 % bands (README).
const REFIT_EVERY: usize = 5;
/// Beyond [`REFIT_ALWAYS`], the hyperparameters are fitted again once the
/// training points have grown by this fraction since the last fit: about
/// 13 fits per tenfold growth of a longer run.
const REFIT_GROWTH: f64 = 0.2;
/// Beyond this many training points the hyperparameters are fitted on this
/// many of them, evenly spaced through the history, and the model is then
/// conditioned on all of them with those: a fit costs O(FIT_POINTS³) per
/// L-BFGS step however long the run is.
const FIT_POINTS: usize = 200;
/// Beyond [`REFIT_ALWAYS`] training points the maximiser draws this
/// fraction of its uniform raw samples, `REFIT_ALWAYS / n` (at least
/// [`MIN_UNIFORM_SAMPLES`]): their posterior costs O(n²) each, so the
/// raw-sample stage grows as n instead of n².
const MIN_UNIFORM_SAMPLES: usize = 64;

/// Beyond [`REFIT_ALWAYS`] training points the maximiser refines this many
/// of its best raw samples at least, `starts · REFIT_ALWAYS / n` of them:
/// each L-BFGS step costs O(n²).
const MIN_STARTS: usize = 2;

/// Beyond [`REFIT_ALWAYS`] training points each L-BFGS refinement of the
/// maximiser takes this many iterations at least, `max_iters · REFIT_ALWAYS
/// / n` of them: each step reads the n × n Cholesky factor twice (8 MB at
/// 1000 points, out of cache), which made the refinements most of a long
/// run.
const MIN_REFINEMENT_ITERATIONS: usize = 10;

/// Beyond [`REFIT_ALWAYS`] training points the maximiser perturbs each of
/// its best points this many times at least, `perturbations_per_point ·
/// REFIT_ALWAYS / n`: like the uniform samples, each costs O(n²).
const MIN_PERTURBATIONS: usize = 8;

/// The maximiser's settings for a model of `n` training points.
fn maximize_settings(base: &MaximizeSettings, n: usize) -> MaximizeSettings {
    let mut s = base.clone();
    if n > REFIT_ALWAYS {
        let scaled = |v: usize, floor: usize| (v * REFIT_ALWAYS / n).max(floor).min(v);
        s.raw_samples = scaled(base.raw_samples, MIN_UNIFORM_SAMPLES);
        s.starts = scaled(base.starts, MIN_STARTS);
        s.max_iters = scaled(base.max_iters, MIN_REFINEMENT_ITERATIONS);
        s.perturbations_per_point = scaled(base.perturbations_per_point, MIN_PERTURBATIONS);
    }
    s
}

/// A hyperparameter fit (from `warm`) for the model of `xs`, `ys`: on all
/// points up to [`FIT_POINTS`], else on [`FIT_POINTS`] of them evenly spaced,
/// the model then conditioned on all.
fn fit_model(
    xs: &[Vec<f64>],
    ys: &[f64],
    settings: &GpSettings,
    warm: Option<&Hyperparameters>,
) -> Result<Gp, GpError> {
    let n = xs.len();
    if n <= FIT_POINTS {
        return Gp::fit(xs, ys, settings, warm);
    }
    let picked: Vec<usize> = (0..FIT_POINTS).map(|i| i * n / FIT_POINTS).collect();
    let sub_x: Vec<Vec<f64>> = picked.iter().map(|&i| xs[i].clone()).collect();
    let sub_y: Vec<f64> = picked.iter().map(|&i| ys[i]).collect();
    let fitted = Gp::fit(&sub_x, &sub_y, settings, warm)?;
    Gp::fit_fixed(xs, ys, fitted.hyperparameters().clone(), settings)
}

/// Whether a model of `n` points needs a new hyperparameter fit, the last
/// one having been made at `fitted_at` points.
fn refit_due(n: usize, fitted_at: usize) -> bool {
    if n < fitted_at || n <= REFIT_EVERY_POINT_UNTIL {
        return true;
    }
    let since = n - fitted_at;
    if n <= REFIT_ALWAYS {
        since >= REFIT_EVERY
    } else {
        since >= ((fitted_at as f64 * REFIT_GROWTH).ceil() as usize).max(1)
    }
}

/// One GP of the search (lap time or edge distance) between iterations:
/// the hyperparameters of its last fit, when that was, and the model.
#[derive(Default)]
struct Surrogate {
    warm: Option<Hyperparameters>,
    fitted_at: Option<usize>,
    model: Option<Gp>,
}

impl Surrogate {
    /// The model of `xs`, `ys`: a new hyperparameter fit from the last one
    /// where [`refit_due`], else the last model extended by the new points
    /// (rebuilt from the inputs of the last fit after a resume, so that a
    /// resumed run computes what the uninterrupted one did).
    fn update(
        &mut self,
        xs: &[Vec<f64>],
        ys: &[f64],
        settings: &GpSettings,
    ) -> Result<&Gp, GpError> {
        let n = xs.len();
        let extended = match (&self.warm, self.fitted_at) {
            (Some(h), Some(f)) if !refit_due(n, f) => {
                let base = match self.model.take() {
                    Some(m) if (f..=n).contains(&m.train_x().len()) => Ok(m),
                    _ => Gp::fit_fixed(&xs[..f], &ys[..f], h.clone(), settings),
                };
                base.and_then(|m| m.extended(xs, ys, settings)).ok()
            }
            _ => None,
        };
        let gp = match extended {
            Some(gp) => gp,
            None => {
                self.model = None;
                let gp = fit_model(xs, ys, settings, self.warm.as_ref())?;
                self.warm = Some(gp.hyperparameters().clone());
                self.fitted_at = Some(n);
                gp
            }
        };
        Ok(self.model.insert(gp))
    }

    /// Takes up the stored hyperparameters of a resumed run.
    fn restore(&mut self, warm: &Option<Hyperparameters>, fitted_at: Option<usize>) {
        self.warm = warm.clone();
        self.fitted_at = fitted_at;
        self.model = None;
    }
}

/// Chooses candidates: uniform draws, or the maximiser of the acquisition
/// over GP models of the lap time and (where lines are kept on the track) of
/// the containment constraint.
struct Proposer<'s> {
    rng: ChaCha8Rng,
    dim: usize,
    strategy: &'s dyn AcquisitionStrategy,
    constrained: bool,
    margin: f64,
    constraint_scale: f64,
    gp: GpSettings,
    maximize: MaximizeSettings,
    objective: Surrogate,
    constraint: Surrogate,
}

impl Proposer<'_> {
    /// The state to store with an evaluation.
    fn state(&self) -> ResumeState {
        ResumeState {
            rng_word_pos: self.rng.get_word_pos() as u64,
            warm: self.objective.warm.clone(),
            warm_c: self.constraint.warm.clone(),
            fitted_at: self.objective.fitted_at,
            fitted_at_c: self.constraint.fitted_at,
        }
    }

    /// Takes up a stored state.
    fn restore(&mut self, state: &ResumeState) {
        self.rng.set_word_pos(u128::from(state.rng_word_pos));
        self.objective.restore(&state.warm, state.fitted_at);
        self.constraint.restore(&state.warm_c, state.fitted_at_c);
    }

    fn uniform(&mut self) -> Vec<f64> {
        (0..self.dim).map(|_| self.rng.random::<f64>()).collect()
    }

    /// The next candidate in the unit box and its acquisition value.
    fn next(
        &mut self,
        xs: &[Vec<f64>],
        history: &[Evaluation],
        best: Option<f64>,
    ) -> (Vec<f64>, Option<f64>) {
        let (ys, cs) = gp_targets(history, self.margin, self.constraint_scale);
        // The two models are fitted side by side (they share nothing but
        // the inputs), each exactly as it would be alone.
        let before_c = (self.constraint.warm.clone(), self.constraint.fitted_at);
        let (objective, constraint) = (&mut self.objective, &mut self.constraint);
        let settings = &self.gp;
        let (fitted, fitted_c) = if self.constrained && parallel::thread_count() > 1 {
            std::thread::scope(|s| {
                let c = s.spawn(|| constraint.update(xs, &cs, settings).is_ok());
                let o = objective.update(xs, &ys, settings).is_ok();
                let c = c.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
                (o, c)
            })
        } else {
            let o = objective.update(xs, &ys, settings).is_ok();
            (
                o,
                o && self.constrained && constraint.update(xs, &cs, settings).is_ok(),
            )
        };
        // A GP that cannot be fitted gives a random candidate rather than
        // ending the run (and the constraint model stays as it was, as if
        // it had not been fitted either).
        if !fitted {
            self.constraint.restore(&before_c.0, before_c.1);
            return (self.uniform(), None);
        }
        // A constraint GP that cannot be fitted leaves plain EI.
        if self.constrained && !fitted_c {
            self.constraint.restore(&None, None);
        }
        let Some(gp) = self.objective.model.as_ref() else {
            return (self.uniform(), None);
        };
        let gp_c = self.constraint.model.as_ref().filter(|_| self.constrained);
        let feasibility = gp_c.map(|g| Feasibility {
            gp: g,
            feasible: history.iter().map(Evaluation::is_feasible).collect(),
        });
        // Without a feasible line yet, the constrained search looks for one
        // (an infinite incumbent: probability of feasibility alone).
        let incumbent = match (best, &feasibility) {
            (Some(b), _) => b,
            (None, Some(_)) => f64::INFINITY,
            (None, None) => ys.iter().copied().fold(f64::INFINITY, f64::min),
        };
        let maximize = maximize_settings(&self.maximize, xs.len());
        let models = Models {
            objective: gp,
            feasibility: feasibility.as_ref(),
            best: incumbent,
            settings: &maximize,
        };
        let p = acquisition::propose(self.strategy, &models, &mut self.rng);
        (p.x, Some(p.value))
    }
}

/// The paper's search on the nodes of `eval` (`bo`), and its result: the
/// best line re-timed at the fine resolution and checked at 4x. `observer`
/// receives every new evaluation; `cancel` is checked between evaluations;
/// `replay` holds evaluations of an earlier, interrupted run with the same
/// options, which are taken instead of being computed again for as long as
/// they match the candidates this run proposes (the run is deterministic, so
/// they all do), and are not passed to the observer again.
pub fn optimize_nodes(
    eval: &Evaluator,
    options: &OptimizeOptions,
    strategy: &dyn AcquisitionStrategy,
    observer: &mut dyn FnMut(&Evaluation),
    cancel: &AtomicBool,
    replay: &[Evaluation],
) -> Result<OptimizeResult, OptimizeError> {
    let record = search_with(eval, options, strategy, observer, cancel, replay);
    let start = Instant::now();
    let SearchRecord {
        history,
        best,
        stop_reason,
        wall_time_s,
    } = record;
    let Some((best_index, lap_time_s)) = best else {
        return Err(if stop_reason == StopReason::Cancelled {
            OptimizeError::Cancelled
        } else {
            OptimizeError::NoFeasibleLine(history.len())
        });
    };
    let w = history[best_index].w.clone();
    // The line at the fine resolution and its check at 4x, side by side.
    let check_points = 4 * options.fine_points;
    let (check, fine) = parallel::join(
        || {
            (check_points <= MAX_CHECK_POINTS)
                .then(|| eval.racing_line(&w, check_points).ok())
                .flatten()
        },
        || eval.racing_line(&w, options.fine_points),
    );
    let (raceline, fine, containment) = fine.map_err(OptimizeError::FineEvaluation)?;
    let node_markers = node_markers(&history, options.initial);
    let lap_time_check_s = check
        .filter(|(_, p, _)| p.status.is_optimal())
        .map(|(_, p, _)| p.lap_time_s);
    Ok(OptimizeResult {
        lap_time_s,
        lap_time_fine_s: fine.lap_time_s,
        lap_time_check_s,
        fine_status: fine.status,
        w,
        nodes: eval.space().nodes().to_vec(),
        bounds: [eval.space().lower().to_vec(), eval.space().upper().to_vec()],
        best_index,
        raceline,
        containment,
        history,
        node_markers,
        stop_reason,
        wall_time_s: wall_time_s + start.elapsed().as_secs_f64(),
        options: options.clone(),
        search_space: SearchSpace::Nodes,
        search: None,
    })
}

/// Best feasible w after 0, 10, 20, 30 and 40 evaluations beyond the initial ones.
/// Evaluations after the initial ones at which the best w is recorded (the
/// paper's node markers).
const MARKERS: [usize; 5] = [0, 10, 20, 30, 40];

pub(crate) fn node_markers(history: &[Evaluation], initial: usize) -> Vec<NodeMarker> {
    MARKERS
        .iter()
        .filter(|&&k| initial + k <= history.len())
        .filter_map(|&k| {
            history[..initial + k]
                .iter()
                .filter(|e| e.is_feasible())
                .filter_map(|e| e.lap_time_s.map(|t| (t, e)))
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map(|(t, e)| NodeMarker {
                    after: k,
                    w: e.w.clone(),
                    lap_time_s: t,
                })
        })
        .collect()
}

/// The search loop over any [`Problem`]: `options.initial` uniform draws,
/// then one candidate per iteration from the acquisition, until the budget
/// is spent, `patience` runs out or `cancel` is set. Only `initial`,
/// `iterations`, `seed`, `acquisition`, `patience` and `tolerance_s` of the
/// options are used here. See [`optimize_nodes`] for `observer` and `replay`.
pub fn search(
    problem: &dyn Problem,
    options: &OptimizeOptions,
    observer: &mut dyn FnMut(&Evaluation),
    cancel: &AtomicBool,
    replay: &[Evaluation],
) -> SearchRecord {
    let strategy = options.acquisition;
    search_with(problem, options, &strategy, observer, cancel, replay)
}

/// [`search`] with the candidates after the initial design chosen by
/// `strategy` instead of `options.acquisition`.
pub fn search_with(
    problem: &dyn Problem,
    options: &OptimizeOptions,
    strategy: &dyn AcquisitionStrategy,
    observer: &mut dyn FnMut(&Evaluation),
    cancel: &AtomicBool,
    replay: &[Evaluation],
) -> SearchRecord {
    let dim = problem.dim();
    let mut proposer = Proposer {
        rng: ChaCha8Rng::seed_from_u64(options.seed),
        dim,
        strategy,
        constrained: problem.constrained(),
        margin: problem.margin(),
        constraint_scale: problem.constraint_scale(),
        gp: GpSettings::default(),
        maximize: MaximizeSettings::default(),
        objective: Surrogate::default(),
        constraint: Surrogate::default(),
    };
    let stored_by_index: std::collections::HashMap<usize, &Evaluation> =
        replay.iter().map(|e| (e.index, e)).collect();
    let mut history: Vec<Evaluation> = Vec::new();
    let mut xs: Vec<Vec<f64>> = Vec::new();
    let mut best: Option<(usize, f64)> = None;
    let mut replaying = !replay.is_empty();
    // Wall time: what the replayed evaluations recorded, plus the time since
    // the replay ended (re-proposing them is not counted twice).
    let mut time_offset = 0.0;
    let mut clock = Instant::now();
    // Patience: the value at the last improvement by more than the tolerance.
    let mut reference: Option<f64> = None;
    let mut last_improvement = options.initial.saturating_sub(1);
    let mut stop_reason = StopReason::Budget;
    let total = options.evaluation_budget();

    for index in 0..total {
        if cancel.load(Ordering::Relaxed) {
            stop_reason = StopReason::Cancelled;
            break;
        }
        // A stored evaluation with the state after its proposal is taken as
        // it is, without proposing it again.
        let restored = stored_by_index
            .get(&index)
            .copied()
            .filter(|r| replaying && r.w.len() == dim && r.resume.is_some());
        let (w, acquisition_value, stored) = if let Some(r) = restored {
            if let Some(state) = &r.resume {
                proposer.restore(state);
            }
            (r.w.clone(), r.acquisition_value, Some(r))
        } else {
            // No line of the initial design stayed on the track: try the
            // problem's likely-feasible point once, so that the constrained
            // search has a line to improve on.
            let fallback = (index == options.initial && best.is_none())
                .then(|| problem.fallback())
                .flatten();
            let start = (index == 0).then(|| problem.start()).flatten();
            let (x, acquisition_value) = if let Some(x) = fallback.or(start) {
                (x, None)
            } else if index < options.initial || !strategy.uses_models() {
                (proposer.uniform(), None)
            } else {
                proposer.next(&xs, &history, best.map(|b| b.1))
            };
            // A proposal can take longer than an evaluation: look again.
            if cancel.load(Ordering::Relaxed) {
                stop_reason = StopReason::Cancelled;
                break;
            }
            let w = problem.params_of_unit(&x);
            // Take the stored evaluation of an interrupted run while it matches
            // the candidate proposed now (it does, the run being deterministic;
            // evaluations stored without a state come this way).
            let stored = stored_by_index.get(&index).copied().filter(|r| {
                replaying
                    && r.w.len() == w.len()
                    && r.w
                        .iter()
                        .zip(&w)
                        .all(|(a, b)| (a - b).abs() <= 1e-9 * (1.0 + b.abs()))
            });
            (w, acquisition_value, stored)
        };
        let state = proposer.state();
        let mut e = match stored {
            Some(r) => {
                // The recorded time stands; the clock counts from here on.
                time_offset = r.wall_time_s;
                clock = Instant::now();
                r.clone()
            }
            None => {
                replaying = false;
                let out = problem.evaluate(&w);
                Evaluation {
                    index,
                    w: w.clone(),
                    lap_time_s: out.lap_time_s,
                    status: out.status,
                    solver_status: out.solver_status,
                    excursion_m: out.excursion_m,
                    min_edge_distance_m: out.min_edge_distance_m,
                    best_lap_time_s: None,
                    acquisition_value,
                    wall_time_s: time_offset + clock.elapsed().as_secs_f64(),
                    message: out.message,
                    resume: Some(state),
                    run: None,
                }
            }
        };
        if let (true, Some(t)) = (e.is_feasible(), e.lap_time_s) {
            if best.is_none_or(|(_, b)| t < b) {
                best = Some((index, t));
            }
            if reference.is_none_or(|r| t < r - options.tolerance_s) {
                reference = Some(t);
                last_improvement = last_improvement.max(index);
            }
        }
        e.best_lap_time_s = best.map(|b| b.1);
        if stored.is_none() {
            observer(&e);
        }
        xs.push(problem.unit_of_params(&w));
        history.push(e);
        // Patience counts only once there is a line to improve on.
        if let (Some(p), Some(_)) = (options.patience, best) {
            if index >= options.initial && index - last_improvement >= p {
                stop_reason = StopReason::Converged;
                break;
            }
        }
    }
    SearchRecord {
        history,
        best,
        stop_reason,
        wall_time_s: time_offset + clock.elapsed().as_secs_f64(),
    }
}

#[cfg(test)]
mod schedule_tests {
    use super::*;

    #[test]
    fn the_maximiser_keeps_its_raw_samples_within_the_paper_budget_and_scales_them_past_it() {
        let base = MaximizeSettings::default();
        for n in [1, 50, REFIT_ALWAYS] {
            assert_eq!(maximize_settings(&base, n).raw_samples, base.raw_samples);
        }
        let at = |n: usize| maximize_settings(&base, n).raw_samples;
        assert_eq!(at(2 * REFIT_ALWAYS), base.raw_samples / 2);
        assert_eq!(at(100 * REFIT_ALWAYS), MIN_UNIFORM_SAMPLES);
        assert!((REFIT_ALWAYS + 1..3000).all(|n| at(n + 1) <= at(n)));
        assert_eq!(maximize_settings(&base, REFIT_ALWAYS).starts, base.starts);
        assert_eq!(
            maximize_settings(&base, 3 * REFIT_ALWAYS).starts,
            MIN_STARTS
        );
        let iterations = |n: usize| maximize_settings(&base, n).max_iters;
        assert_eq!(iterations(REFIT_ALWAYS), base.max_iters);
        assert_eq!(iterations(2 * REFIT_ALWAYS), base.max_iters / 2);
        assert_eq!(iterations(100 * REFIT_ALWAYS), MIN_REFINEMENT_ITERATIONS);
        let perturbations = |n: usize| maximize_settings(&base, n).perturbations_per_point;
        assert_eq!(perturbations(REFIT_ALWAYS), base.perturbations_per_point);
        assert_eq!(perturbations(100 * REFIT_ALWAYS), MIN_PERTURBATIONS);
    }

    #[test]
    fn a_fit_past_fit_points_conditions_on_all_points_with_the_subset_hyperparameters() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = FIT_POINTS + 37;
        let xs: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..2).map(|_| rng.random::<f64>()).collect())
            .collect();
        let ys: Vec<f64> = xs.iter().map(|x| 5.0 + (3.0 * x[0]).sin() + x[1]).collect();
        let settings = GpSettings::default();
        let gp = fit_model(&xs, &ys, &settings, None).expect("fit");
        assert_eq!(gp.train_x().len(), n);
        let picked: Vec<usize> = (0..FIT_POINTS).map(|i| i * n / FIT_POINTS).collect();
        let sub_x: Vec<Vec<f64>> = picked.iter().map(|&i| xs[i].clone()).collect();
        let sub_y: Vec<f64> = picked.iter().map(|&i| ys[i]).collect();
        let sub = Gp::fit(&sub_x, &sub_y, &settings, None).expect("fit");
        assert_eq!(gp.hyperparameters(), sub.hyperparameters());
        let small = fit_model(&xs[..FIT_POINTS], &ys[..FIT_POINTS], &settings, None).expect("fit");
        let direct = Gp::fit(&xs[..FIT_POINTS], &ys[..FIT_POINTS], &settings, None).expect("fit");
        assert_eq!(small.hyperparameters(), direct.hyperparameters());
    }
}
