//! Finding the racing line: one entry ([`Optimization`], its
//! [`OptimizeOptions`] and the [`OptimizeResult`] with the [`RacingLine`]
//! handed out) over two kinds of optimiser, each in its own directory:
//!
//! - [`bayesopt`]: **the paper's Algorithm 2**, Bayesian optimisation over
//!   the node offsets w (`method: bo`), with uniform random search as the
//!   baseline. Reference: A. Jain and M. Morari, "Computing the racing line
//!   using Bayesian optimization", IEEE CDC 2020.
//! - [`offset_line`]: **the offset-line methods** on the B-spline offsets of
//!   [`crate::offset`]: minimum curvature, minimum time by projected L-BFGS
//!   ([`bounded`]) with the exact gradient of Algorithm 1, `auto` and the
//!   standing start's combination with `bo`, and the starts of
//!   `--effort high`.
//!
//! The files here, bottom up: `method` (which optimiser), `options` (what a
//! run takes, its defaults and checks), `error`, `line` (the racing line
//! handed out), `result` (what a run records and returns), [`bounded`] (the box-constrained minimiser both kinds use);
//! then the two directories; on top `run` (the [`Optimization`] builder and
//! the dispatch) and `trials` (comparisons of arms x seeds:
//! [`Comparison`], [`run_comparison`]). No file imports from a file above it.

pub mod bayesopt;
pub mod bounded;
mod error;
mod line;
mod method;
pub mod offset_line;
mod options;
mod result;
mod run;
mod trials;

pub use bayesopt::acquisition::{Acquisition, AcquisitionFunction, AcquisitionStrategy, Models};
pub use bayesopt::search::{
    optimize_nodes, search, search_with, Evaluator, Outcome, Problem, SearchRecord,
};
pub use error::{ComparisonError, OptimizeError};
pub use line::{
    CsvExport, CsvLayout, RacingLine, RacingLinePoint, CSV_HEADER, F1TENTH_HEADER, MAX_STEP_POINTS,
    MIN_STEP_M,
};
pub use method::Method;
pub use options::{
    Effort, MarginSource, OptimizeOptions, OptionsError, SearchPlan, BO_ITERATIONS,
    OFFSET_ITERATIONS,
};
pub use result::{
    EvalStatus, Evaluation, NodeMarker, OptimizeResult, ReportedLap, ResumeState, RunTag,
    SearchReport, SearchSpace, StartReport, StopReason, MAX_CHECK_POINTS, RESOLUTION_TOLERANCE,
};
pub use run::{check, optimize, optimize_with, Optimization};
pub use trials::{
    mean_ci95, run_comparison, run_comparison_resumable, run_trials, Arm, Comparison,
    ComparisonOutcome, ComparisonRun, ConvergenceBand, TrialRun, TrialsReport,
    COMPARISON_CSV_HEADER, MAX_ARMS, MAX_TRIALS,
};
