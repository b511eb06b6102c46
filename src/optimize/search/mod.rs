//! The search loop: a random initial design, then one candidate per
//! iteration from the acquisition, until the budget is spent, the best lap
//! time stops improving or the run is cancelled.
//!
//! `record`: what a run records and returns; `evaluator`: the problem
//! (Algorithm 1 on a candidate of the paper's space); `offsets`: the same
//! on offset lines; `driver`: the loop.

mod driver;
mod evaluator;
mod offsets;
mod record;
#[cfg(test)]
mod tests;

pub(crate) use driver::node_markers;
pub use driver::{optimize, optimize_with, search, search_with};
pub use evaluator::{Evaluator, Outcome, Problem, SearchRecord};
pub use offsets::{OffsetProblem, OFFSET_SEARCH_REACH_WIDTHS};
pub use record::{
    EvalStatus, Evaluation, NodeMarker, OptimizeResult, ReportedLap, ResumeState, SearchSpace,
    StopReason, MAX_CHECK_POINTS, RESOLUTION_TOLERANCE,
};
