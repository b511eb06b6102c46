//! The search loop: a random initial design, then one candidate per
//! iteration from the acquisition, until the budget is spent, the best lap
//! time stops improving or the run is cancelled.
//!
//! `record`: what a run records and returns; `evaluator`: the problem
//! (Algorithm 1 on a candidate of the paper's space); `driver`: the loop.

mod driver;
mod evaluator;
mod record;
#[cfg(test)]
mod tests;

pub use driver::{optimize, optimize_with, search, search_with};
pub use evaluator::{Evaluator, Outcome, Problem, SearchRecord};
pub use record::{
    EvalStatus, Evaluation, NodeMarker, OptimizeResult, ReportedLap, ResumeState, StopReason,
    MAX_CHECK_POINTS, RESOLUTION_TOLERANCE,
};
