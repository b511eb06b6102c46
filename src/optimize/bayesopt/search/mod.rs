//! The search loop: a random initial design, then one candidate per
//! iteration from the acquisition, until the budget is spent, the best lap
//! time stops improving or the run is cancelled.
//!
//! `evaluator`: the problem
//! (Algorithm 1 on a candidate of the paper's space); `offsets`: the same
//! on offset lines; `driver`: the loop.

mod driver;
mod evaluator;
mod offsets;
#[cfg(test)]
mod tests;

pub(crate) use driver::node_markers;
pub use driver::{optimize_nodes, search, search_with};
pub use evaluator::{Evaluator, Outcome, Problem, SearchRecord};
pub use offsets::{OffsetProblem, OFFSET_SEARCH_REACH_WIDTHS};
