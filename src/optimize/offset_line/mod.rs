//! The optimisation methods on offset lines (any track, any layout): the
//! minimum-curvature line ([`mincurv`], after Heilmeier et al. 2020), the
//! minimum-time line by projected L-BFGS with the exact gradient of
//! Algorithm 1 ([`mintime`]), and `auto` (the first, then the second from
//! it, coarse to fine; on a standing start from the paper's line too), with
//! the starts of `--effort high` ([`global`]).
//!
//! Each method reports one evaluation per iteration to the observer, honours
//! the cancel flag, and is deterministic, so that a resumed run (replaying
//! the evaluations stored by an interrupted one) ends with the uninterrupted
//! result. The files, in the order a run meets them: [`run`](self) (the
//! dispatch), `sampling` (samples per control value, the lap on a grid),
//! `continuation` (coarse to fine), `contain` (the line kept in the room),
//! `record` (the observer and the result), `standing` (`auto` on a standing
//! start and `bo` on offset lines), `budget` (the evaluation budgets the
//! options name).
//!
//! Reference: A. Heilmeier et al., "Minimum curvature trajectory planning and
//! control for an autonomous race car", Vehicle System Dynamics 58(10), 2020;
//! T. Lipp and S. Boyd, "Minimum-time speed optimisation over a fixed path",
//! IJC 87(6), 2014 (the gradient through the speed program's duals).

pub mod budget;
mod contain;
mod continuation;
pub mod global;
mod joint;
pub mod mincurv;
pub mod mintime;
mod record;
mod run;
mod sampling;
mod standing;
mod starts;

pub use budget::{
    standing_descent_iterations, STANDING_DESCENT_POINT_SOLVES, STANDING_POLISH_ITERATIONS,
    STANDING_POLISH_MAX_ITERATIONS,
};
pub use continuation::POLISH_SAMPLES_PER_CONTROL;
pub(crate) use run::run;
pub use sampling::SAMPLES_PER_CONTROL;
pub use standing::BO_OFFSET_MIN_CONTROLS;
pub(crate) use standing::{run_bo, run_standing_auto};
