//! Finding the racing line: one entry ([`Optimization`], its
//! [`OptimizeOptions`] and the [`OptimizeResult`] with the [`RacingLine`]
//! handed out) over two kinds of optimiser.
//!
//! - **The paper's Algorithm 2**, Bayesian optimisation over the node
//!   offsets w with uniform random search as the baseline (`method: bo`):
//!   the *problem* ([`search::Evaluator`]: w -> lap time with Algorithm 1 and
//!   the containment check), the *solver* ([`acquisition`] over the Gaussian
//!   process of [`gp`]: which w to try next), the *executor*
//!   ([`search::optimize`]: initial design, loop, termination, replay of
//!   stored evaluations) and the *observer* (a callback that receives every
//!   evaluation), after argmin's split. Reference: A. Jain and M. Morari,
//!   "Computing the racing line using Bayesian optimization", IEEE CDC 2020,
//!   section IV-C.
//! - **The offset-line methods** on the B-spline offsets of
//!   [`crate::offset`]: minimum curvature ([`mincurv`], after Heilmeier et
//!   al. 2020), minimum time by projected L-BFGS ([`bounded`]) with the
//!   exact gradient of Algorithm 1 ([`mintime`]), `auto` and the standing
//!   start's combination with `bo` ([`methods`]), and the starts of
//!   `--effort high` ([`global`]).
//!
//! Beside them: comparisons of arms x seeds ([`Comparison`], [`run_comparison`]) and the special
//! functions the acquisition needs ([`special`]).

pub mod acquisition;
pub mod bounded;
mod error;
pub mod global;
pub mod gp;
mod line;
pub mod methods;
pub mod mincurv;
pub mod mintime;
mod options;
mod run;
pub mod search;
pub mod special;
mod trials;

pub use acquisition::{Acquisition, AcquisitionFunction, AcquisitionStrategy, Models};
pub use error::OptimizeError;
pub use global::{SearchReport, StartReport};
pub use line::{
    CsvExport, CsvLayout, RacingLine, RacingLinePoint, CSV_HEADER, F1TENTH_HEADER, MAX_STEP_POINTS,
    MIN_STEP_M,
};
pub use methods::Method;
pub use options::{
    check, Effort, MarginSource, OptimizeOptions, OptionsError, SearchPlan, BO_ITERATIONS,
    OFFSET_ITERATIONS,
};
pub use run::Optimization;
pub use search::{
    optimize, optimize_with, search, search_with, EvalStatus, Evaluation, Evaluator, NodeMarker,
    OptimizeResult, Outcome, Problem, ReportedLap, SearchRecord, SearchSpace, StopReason,
};
pub use trials::{
    mean_ci95, run_comparison, run_comparison_resumable, run_trials, Arm, Comparison,
    ComparisonError, ComparisonOutcome, ComparisonRun, ConvergenceBand, RunTag, TrialRun,
    TrialsReport, COMPARISON_CSV_HEADER, MAX_ARMS, MAX_TRIALS,
};
