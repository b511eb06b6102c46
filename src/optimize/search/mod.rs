//! The search loop: a random initial design, then one candidate per
//! iteration from the acquisition, until the budget is spent, the best lap
//! time stops improving or the run is cancelled.

use super::acquisition::{self, AcquisitionStrategy, Feasibility, MaximizeSettings, Models};
use super::gp::{Gp, GpError, GpSettings, Hyperparameters};
use super::line::RacingLine;
use super::{OptimizeError, OptimizeOptions};
use crate::candidate::{default_nodes, CandidateError, CandidateSpace, MAX_NODES};
use crate::laptime::{min_lap_time_with, SolveStatus, SolverSettings, SpeedProfile};
use crate::track::Track;
use crate::track::{Containment, TrackEdges};
use crate::vehicle::Vehicle;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Evaluations after the initial ones at which the best w is recorded (the
/// paper's node markers).
const MARKERS: [usize; 5] = [0, 10, 20, 30, 40];

/// How one evaluation ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EvalStatus {
    /// Optimal lap time on a line inside the track.
    Ok,
    /// The line leaves the track (edges less the margin).
    OffTrack,
    /// The conic solver did not reach an optimal status.
    SolverNotOptimal,
    /// The line could not be built or timed.
    Failed,
}

/// One evaluation of a candidate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// 0-based count of the evaluation in the run.
    pub index: usize,
    /// Node offsets (m).
    pub w: Vec<f64>,
    /// Lap time (s) where Algorithm 1 gave one.
    pub lap_time_s: Option<f64>,
    /// How it ended.
    pub status: EvalStatus,
    /// The solver's status, where it ran.
    pub solver_status: Option<SolveStatus>,
    /// Distance past the edges less the margin (m), 0 inside.
    pub excursion_m: f64,
    /// Smallest distance of the line to either edge (m, negative: outside),
    /// where the line was built and containment is checked.
    #[serde(default)]
    pub min_edge_distance_m: Option<f64>,
    /// Best feasible lap time so far, this evaluation included (s).
    pub best_lap_time_s: Option<f64>,
    /// Acquisition value that chose this candidate (EI in s; None for random).
    pub acquisition_value: Option<f64>,
    /// Seconds since the run started when the evaluation finished.
    pub wall_time_s: f64,
    /// Why it failed, for `failed`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    /// The search's state right after proposing this candidate, so that a
    /// resumed run takes the stored evaluations without proposing them
    /// again (one GP fit for the whole replay, not one per evaluation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resume: Option<ResumeState>,
    /// The run of a comparison this evaluation belongs to (its `index` then
    /// counts over the comparison's runs); None in a run of its own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run: Option<crate::optimize::trials::RunTag>,
}

/// What a search needs to go on after a stored evaluation as if it had
/// proposed it itself: the position in its random stream and the
/// warm-start hyperparameters of its two GPs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResumeState {
    /// Words of the ChaCha8 stream used so far.
    pub rng_word_pos: u64,
    /// Hyperparameters of the lap-time GP's last fit.
    pub warm: Option<Hyperparameters>,
    /// Hyperparameters of the edge-distance GP's last fit.
    pub warm_c: Option<Hyperparameters>,
    /// Training points of the lap-time GP's last hyperparameter fit (the
    /// models since then extend its factorisation).
    #[serde(default)]
    pub fitted_at: Option<usize>,
    /// Training points of the edge-distance GP's last hyperparameter fit.
    #[serde(default)]
    pub fitted_at_c: Option<usize>,
}

impl Evaluation {
    /// Whether this evaluation may be the racing line.
    pub fn is_feasible(&self) -> bool {
        self.status == EvalStatus::Ok
    }
}

/// Why the run stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The evaluation budget is spent.
    Budget,
    /// The best lap time stopped improving (`patience`).
    Converged,
    /// Cancelled from outside.
    Cancelled,
}

/// The best w after a number of evaluations beyond the initial ones.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeMarker {
    /// Evaluations after the initial ones.
    pub after: usize,
    /// Best feasible offsets at that point (m).
    pub w: Vec<f64>,
    /// Their lap time (s).
    pub lap_time_s: f64,
}

/// The outcome of an optimisation run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OptimizeResult {
    /// Best lap time found, at `options.points` points (s).
    pub lap_time_s: f64,
    /// The same line re-evaluated at the points of `raceline` (s): at
    /// `options.fine_points` for `bo`; for the offset-line methods at least
    /// that many, and as many more as the track needs for the time to be
    /// within [`RESOLUTION_TOLERANCE`] of `lap_time_check_s`.
    pub lap_time_fine_s: f64,
    /// The same line on a grid 4x finer than `raceline`'s (s): how far the
    /// reported time is from the continuous line's. `None` where that grid
    /// would exceed [`MAX_CHECK_POINTS`].
    pub lap_time_check_s: Option<f64>,
    /// Solver status of the fine re-evaluation.
    pub fine_status: SolveStatus,
    /// Best offsets (m).
    pub w: Vec<f64>,
    /// Node indices the offsets belong to.
    pub nodes: Vec<usize>,
    /// Lower and upper offset bounds at the nodes (m).
    pub bounds: [Vec<f64>; 2],
    /// Index of the best evaluation.
    pub best_index: usize,
    /// The racing line at `fine_points` points.
    pub raceline: RacingLine,
    /// How far the fine line stays inside the edges.
    pub containment: Containment,
    /// Every evaluation, in order.
    pub history: Vec<Evaluation>,
    /// Best w after 0, 10, 20, 30, 40 evaluations beyond the initial ones.
    pub node_markers: Vec<NodeMarker>,
    /// Why the run stopped.
    pub stop_reason: StopReason,
    /// Wall time of the run (s), replayed evaluations included.
    pub wall_time_s: f64,
    /// The options of the run.
    pub options: OptimizeOptions,
}

/// Lap time of one candidate with the containment check: the problem that
/// the search solves.
pub struct Evaluator<'a> {
    vehicle: &'a Vehicle,
    edges: TrackEdges,
    space: CandidateSpace,
    options: OptimizeOptions,
    solver: SolverSettings,
}

/// What an evaluation of w found.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// Objective value (lap time, s) where there is one.
    pub lap_time_s: Option<f64>,
    /// How it ended.
    pub status: EvalStatus,
    /// The conic solver's status, where it ran.
    pub solver_status: Option<SolveStatus>,
    /// Distance past the edges less the margin (m), 0 inside.
    pub excursion_m: f64,
    /// Smallest distance to an edge (m), where containment is checked.
    pub min_edge_distance_m: Option<f64>,
    /// Why it failed.
    pub message: Option<String>,
}

/// What the search minimises over the unit box (the argmin "problem").
pub trait Problem {
    /// Number of parameters.
    fn dim(&self) -> usize;
    /// Parameters (offsets, m) of a point of the unit box.
    fn params_of_unit(&self, x: &[f64]) -> Vec<f64>;
    /// Unit-box point of parameters.
    fn unit_of_params(&self, w: &[f64]) -> Vec<f64>;
    /// Evaluates parameters.
    fn evaluate(&self, w: &[f64]) -> Outcome;
    /// Whether outcomes carry a constraint (`min_edge_distance_m` against `margin`).
    fn constrained(&self) -> bool;
    /// The margin the constraint is measured against (m).
    fn margin(&self) -> f64;
    /// A length scale of the constraint, to clip wild values (m).
    fn constraint_scale(&self) -> f64;
    /// A unit-box point likely to be feasible, tried once right after the
    /// initial design when none of it was (default: none).
    fn fallback(&self) -> Option<Vec<f64>> {
        None
    }
}

/// The record of a search: every evaluation, the best feasible one, why it stopped.
#[derive(Clone, Debug, PartialEq)]
pub struct SearchRecord {
    /// Every evaluation, in order.
    pub history: Vec<Evaluation>,
    /// Index and value of the best feasible evaluation.
    pub best: Option<(usize, f64)>,
    /// Why the search stopped.
    pub stop_reason: StopReason,
    /// Wall time, replayed evaluations included (s).
    pub wall_time_s: f64,
}

impl<'a> Evaluator<'a> {
    /// The evaluator of a track, vehicle and options.
    pub fn new(
        track: &'a Track,
        vehicle: &'a Vehicle,
        options: &OptimizeOptions,
    ) -> Result<Evaluator<'a>, OptimizeError> {
        options.validate()?;
        vehicle.validate()?;
        let nodes = default_nodes(track, options.nodes, options.lap_mode());
        // One GP dimension per node: the search is sized for the paper's < 30.
        if nodes.len() > MAX_NODES {
            return Err(CandidateError::Nodes(format!(
                "{} nodes; the search takes at most {MAX_NODES}",
                nodes.len()
            ))
            .into());
        }
        let space = CandidateSpace::new(track, &nodes)?;
        // The center candidate must be buildable in this lap mode (a flying lap
        // needs 3 nodes), or every evaluation would fail.
        space.waypoints(&vec![0.0; space.dim()], options.lap_mode())?;
        Ok(Evaluator {
            vehicle,
            edges: TrackEdges::new(track),
            space,
            options: options.clone(),
            solver: SolverSettings::default(),
        })
    }

    /// The candidate space (nodes, normals, bounds).
    pub fn space(&self) -> &CandidateSpace {
        &self.space
    }

    /// The racing line of w at `points` points, its profile and containment.
    pub fn racing_line(
        &self,
        w: &[f64],
        points: usize,
    ) -> Result<(RacingLine, SpeedProfile, Containment), String> {
        let line = self
            .space
            .line(w, points, self.options.lap_mode())
            .map_err(|e| e.to_string())?;
        let path = line.path();
        let profile = min_lap_time_with(&path, self.vehicle, self.options.lap_mode(), &self.solver)
            .map_err(|e| e.to_string())?;
        let c = self.edges.containment(&path, self.options.margin_m);
        Ok((RacingLine::new(&line, &profile), profile, c))
    }
}

impl Problem for Evaluator<'_> {
    fn dim(&self) -> usize {
        self.space.dim()
    }

    /// Offsets from a point of the unit box.
    fn params_of_unit(&self, x: &[f64]) -> Vec<f64> {
        let (lo, hi) = (self.space.lower(), self.space.upper());
        x.iter()
            .enumerate()
            .map(|(i, xi)| lo[i] + xi.clamp(0.0, 1.0) * (hi[i] - lo[i]))
            .collect()
    }

    /// A point of the unit box from offsets.
    fn unit_of_params(&self, w: &[f64]) -> Vec<f64> {
        let (lo, hi) = (self.space.lower(), self.space.upper());
        w.iter()
            .enumerate()
            .map(|(i, wi)| ((wi - lo[i]) / (hi[i] - lo[i])).clamp(0.0, 1.0))
            .collect()
    }

    fn evaluate(&self, w: &[f64]) -> Outcome {
        let failed = |message: String| Outcome {
            lap_time_s: None,
            status: EvalStatus::Failed,
            solver_status: None,
            excursion_m: 0.0,
            min_edge_distance_m: None,
            message: Some(message),
        };
        let line = match self
            .space
            .line(w, self.options.points, self.options.lap_mode())
        {
            Ok(l) => l,
            Err(e) => return failed(e.to_string()),
        };
        let path = line.path();
        let profile =
            match min_lap_time_with(&path, self.vehicle, self.options.lap_mode(), &self.solver) {
                Ok(p) => p,
                Err(e) => return failed(e.to_string()),
            };
        // The line is checked as it is returned: at the fine resolution, so
        // that the spline cannot leave the track between the coarse points.
        let inside = self.options.containment.then(|| {
            let fine =
                CandidateSpace::resample(&line, self.options.fine_points.max(self.options.points));
            self.edges.containment(&fine.path(), self.options.margin_m)
        });
        let excursion_m = inside.map_or(0.0, |c| c.excursion_m);
        let status = if !profile.status.is_optimal() {
            EvalStatus::SolverNotOptimal
        } else if excursion_m > 0.0 {
            EvalStatus::OffTrack
        } else {
            EvalStatus::Ok
        };
        Outcome {
            lap_time_s: Some(profile.lap_time_s),
            status,
            solver_status: Some(profile.status),
            excursion_m,
            min_edge_distance_m: inside.map(|c| c.min_edge_distance_m),
            message: None,
        }
    }

    fn constrained(&self) -> bool {
        self.options.containment
    }

    fn margin(&self) -> f64 {
        self.options.margin_m
    }

    /// The center candidate (zero offsets): the nodes are placed so that it
    /// stays on the track where it can.
    fn fallback(&self) -> Option<Vec<f64>> {
        self.options
            .containment
            .then(|| self.unit_of_params(&vec![0.0; self.space.dim()]))
    }

    /// Mean half-range of the offsets (m).
    fn constraint_scale(&self) -> f64 {
        let (lo, hi) = (self.space.lower(), self.space.upper());
        lo.iter().zip(hi).map(|(l, h)| 0.5 * (h - l)).sum::<f64>() / lo.len() as f64
    }
}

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

/// Every hyperparameter fit up to this many training points, the paper's
/// budget (10 + 100), where the model's quality decides the line: sparser
/// schedules (every point up to 20 or 50, then every 10 % or 5 % growth)
/// made some of the paper benchmark's means worse.
const REFIT_ALWAYS: usize = 110;
/// Beyond [`REFIT_ALWAYS`], the hyperparameters are fitted again once the
/// training points have grown by this fraction since the last fit; in
/// between, the model keeps them and extends its Cholesky factor by one row
/// per evaluation (`Gp::extended`): about 47 fits per tenfold growth of a
/// longer run.
const REFIT_GROWTH: f64 = 0.05;

/// Whether a model of `n` points needs a new hyperparameter fit, the last
/// one having been made at `fitted_at` points.
fn refit_due(n: usize, fitted_at: usize) -> bool {
    n <= REFIT_ALWAYS
        || n < fitted_at
        || n - fitted_at >= ((fitted_at as f64 * REFIT_GROWTH).ceil() as usize).max(1)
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
                let gp = Gp::fit(xs, ys, settings, self.warm.as_ref())?;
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
        // A GP that cannot be fitted gives a random candidate rather than
        // ending the run.
        let Ok(gp) = self.objective.update(xs, &ys, &self.gp) else {
            return (self.uniform(), None);
        };
        // A constraint GP that cannot be fitted leaves plain EI.
        if self.constrained && self.constraint.update(xs, &cs, &self.gp).is_err() {
            self.constraint.restore(&None, None);
        }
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
        let models = Models {
            objective: gp,
            feasibility: feasibility.as_ref(),
            best: incumbent,
            settings: &self.maximize,
        };
        let p = acquisition::propose(self.strategy, &models, &mut self.rng);
        (p.x, Some(p.value))
    }
}

/// Runs the search. `observer` receives every new evaluation; `cancel` is
/// checked between evaluations; `replay` holds evaluations of an earlier,
/// interrupted run with the same options, which are taken instead of being
/// computed again for as long as they match the candidates this run proposes
/// (the run is deterministic, so they all do), and are not passed to the
/// observer again.
pub fn optimize(
    track: &Track,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    observer: &mut dyn FnMut(&Evaluation),
    cancel: &AtomicBool,
    replay: &[Evaluation],
) -> Result<OptimizeResult, OptimizeError> {
    let strategy = options.acquisition;
    optimize_with(track, vehicle, options, &strategy, observer, cancel, replay)
}

/// [`optimize`] with the candidates of `bo` chosen by `strategy` instead of
/// `options.acquisition` (the offset-line methods do not use it).
pub fn optimize_with(
    track: &Track,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    strategy: &dyn AcquisitionStrategy,
    observer: &mut dyn FnMut(&Evaluation),
    cancel: &AtomicBool,
    replay: &[Evaluation],
) -> Result<OptimizeResult, OptimizeError> {
    if options.uses_offset_lines() {
        return super::methods::run(track, vehicle, options, observer, cancel, replay);
    }
    let eval = Evaluator::new(track, vehicle, options)?;
    let record = search_with(&eval, options, strategy, observer, cancel, replay);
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
    let (raceline, fine, containment) = eval
        .racing_line(&w, options.fine_points)
        .map_err(OptimizeError::FineEvaluation)?;
    let node_markers = node_markers(&history, options.initial);
    let check_points = 4 * options.fine_points;
    let lap_time_check_s = (check_points <= MAX_CHECK_POINTS)
        .then(|| eval.racing_line(&w, check_points).ok())
        .flatten()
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
    })
}

/// Most points of the check of the reported lap time on a 4x finer grid
/// (Algorithm 1 takes about 2 s at 20 000 points here).
pub const MAX_CHECK_POINTS: usize = 40_000;
/// How close the reported lap time of an offset-line method is to the lap
/// time on a 4x finer grid (relative), where the grids stay below
/// [`MAX_CHECK_POINTS`].
pub const RESOLUTION_TOLERANCE: f64 = 1e-3;

/// Best feasible w after 0, 10, 20, 30 and 40 evaluations beyond the initial ones.
fn node_markers(history: &[Evaluation], initial: usize) -> Vec<NodeMarker> {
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

#[cfg(test)]
mod tests;

/// The search loop over any [`Problem`]: `options.initial` uniform draws,
/// then one candidate per iteration from the acquisition, until the budget
/// is spent, `patience` runs out or `cancel` is set. Only `initial`,
/// `iterations`, `seed`, `acquisition`, `patience` and `tolerance_s` of the
/// options are used here. See [`optimize`] for `observer` and `replay`.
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
            let (x, acquisition_value) = if let Some(x) = fallback {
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
