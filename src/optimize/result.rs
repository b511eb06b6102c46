//! What a run records and returns: every evaluation, the state a resumed
//! run needs, why it stopped, its result.

use crate::laptime::SolveStatus;
use crate::optimize::bayesopt::gp::Hyperparameters;
use crate::optimize::line::RacingLine;
use crate::optimize::options::OptimizeOptions;
use crate::track::Containment;
use serde::{Deserialize, Serialize};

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
    pub run: Option<RunTag>,
}

/// What a search needs to go on after a stored evaluation as if it had
/// proposed it itself: the position in its random stream, the
/// warm-start hyperparameters of its two GPs and when each was last fitted
/// (between fits a model is the last fit's, extended by the new points).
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

/// The space a run searched: what its `w` are.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SearchSpace {
    /// The paper's construction: lateral offsets at the track's nodes,
    /// joined by a cubic spline (`bo` where that has a line on the track).
    #[default]
    Nodes,
    /// Offset lines: control values of a cubic B-spline of the lateral
    /// offset from a reference curve (the track's smoothed center line, or
    /// the minimum-curvature line for `auto` and for `bo` on a track whose
    /// node construction has no line on the track).
    Offsets,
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
    /// Best lap time found (s), on the grid the search optimised: at
    /// `options.points` points for `bo`; for the offset-line methods on the
    /// last descent's (8 samples per control value after a polish, 4 without).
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
    /// The space the run searched (`w` are its coordinates); results
    /// stored before the field existed read as `nodes`.
    #[serde(default)]
    pub search_space: SearchSpace,
    /// The starts of `auto`'s global layer, their lap times and the
    /// winner ([`SearchReport`]); absent where the run
    /// had one start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub search: Option<SearchReport>,
}

/// The lap time a run reports first: on the finest grid it was timed at.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ReportedLap {
    /// Lap time of the returned line (s): at `points`.
    pub lap_time_s: f64,
    /// Points of the grid it was timed on.
    pub points: usize,
    /// Whether the grid of a quarter of the points gave a time within
    /// [`RESOLUTION_TOLERANCE`] of it.
    pub converged: bool,
}

impl OptimizeResult {
    /// The lap time to show first (the CLI's summary, a job's best lap):
    /// `lap_time_check_s`, the returned line on a grid 4x finer than its
    /// own, where there is one, else `lap_time_fine_s`. `lap_time_s` (the
    /// search's grid) and `lap_time_fine_s` stay as diagnostics.
    pub fn lap_time(&self) -> ReportedLap {
        let fine_points = self.raceline.points.len();
        match self.lap_time_check_s {
            Some(t) => ReportedLap {
                lap_time_s: t,
                points: 4 * fine_points,
                converged: (self.lap_time_fine_s - t).abs() <= RESOLUTION_TOLERANCE * t,
            },
            None => ReportedLap {
                lap_time_s: self.lap_time_fine_s,
                points: fine_points,
                converged: false,
            },
        }
    }
}

/// Most points of the check of the reported lap time on a 4x finer grid
/// (a solve takes 0.2-2 s at 80 000 points here, 2 s where the reduced
/// method falls back to the banded one): 4x the
/// largest `fine_points`, and on the circuits room for the returned line
/// at 16 000-20 000 points where 5 000 are not within 0.1 % of 4x
/// (Hockenheim, 0.104 % with a cap of 40 000).
pub const MAX_CHECK_POINTS: usize = 80_000;
/// How close the reported lap time of an offset-line method is to the lap
/// time on a 4x finer grid (relative), where the grids stay below
/// [`MAX_CHECK_POINTS`].
pub const RESOLUTION_TOLERANCE: f64 = 1e-3;

/// Which run of a comparison an evaluation belongs to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunTag {
    /// The arm's name.
    pub arm: String,
    /// The trial (seed `base.seed + trial`).
    pub trial: usize,
    /// The run's seed.
    pub seed: u64,
    /// The evaluation's index within its run.
    pub index: usize,
}

/// How the search went: every start, its lap time after its short descent,
/// and the winner. `None` in a result where the run had one start only.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchReport {
    /// The starts in the order they ran.
    pub starts: Vec<StartReport>,
    /// The label of the start the full descent went on from.
    pub winner: String,
    /// Control values of the level the starts were descended on.
    pub controls: usize,
    /// Path points of that level's grid (the starts' lap times are on it).
    pub points: usize,
}

/// One start of the search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StartReport {
    /// What the start is: `mincurv`, `center`, `shortest`, `bo`, `lhs-1`, ...,
    /// `explorer` (the global layer's Bayesian optimisation).
    pub label: String,
    /// Lap time of the start itself on the search's grid (s), `None` where
    /// Algorithm 1 found no optimum.
    pub initial_lap_time_s: Option<f64>,
    /// Lap time after its short descent on the search's grid (s).
    pub lap_time_s: Option<f64>,
    /// Evaluations it took (its start and its descent's iterations).
    pub evaluations: usize,
}
