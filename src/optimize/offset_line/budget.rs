//! The budgets of an offset-line run: its minimum-curvature QPs, coarse
//! levels and tightenings (how many evaluations it records besides its
//! descent), and the default descent of `auto` on a standing start. A leaf,
//! so that the options' defaults can name them.

/// QPs of the minimum-curvature line.
pub const MINCURV_ITERATIONS: usize = 20;

/// Evaluations an offset-line run records besides its descent iterations
/// at most: the start, the minimum-curvature QPs, the rebased start, the
/// start of every coarse-to-fine level and of the polish and each of their
/// restarts after a tightening of the bounds (and on a standing start the
/// paper's line carried into the frame), and the joint polish's line.
pub const RECORDS_BESIDE_DESCENT: usize =
    1 + MINCURV_ITERATIONS + 2 + (COARSE_LEVELS + 2) * (TIGHTEN_ROUNDS + 2) + 1;

/// Levels of the coarse-to-fine descent below the final control count.
pub const COARSE_LEVELS: usize = 2;

/// Descents after a tightening of the bounds before the bounds go back
/// to the convex hull where the line is still outside.
pub const TIGHTEN_ROUNDS: usize = 6;

/// Descent iterations of `auto` on a standing start by default, after the
/// paper's search, at least: the default budget is
/// [`STANDING_DESCENT_POINT_SOLVES`] path points of Algorithm 1 over the
/// iterations, between this and [`STANDING_POLISH_MAX_ITERATIONS`]
/// ([`standing_descent_iterations`]).
pub const STANDING_POLISH_ITERATIONS: usize = 125;

/// Descent iterations of `auto` on a standing start by default, at most.
pub const STANDING_POLISH_MAX_ITERATIONS: usize = 270;

/// The default descent budget of `auto` on a standing start in path points
/// solved (iterations times the descent's points): a descent iteration
/// costs about its Algorithm 1 solve, linear in the points, so that a track
/// with few control values gets more iterations in the same time (ETHZ's
/// 816 points 125 iterations, ETHZMobil's 632 points 161, UCB's 272
/// points 270, the most). A third of the budget before the joint polish
/// ([`crate::laptime::min_time_line`]), which ends at the same lines from the shorter
/// descents (ETHZ 6.3858 s after 375 iterations, 6.3860 after 150).
pub const STANDING_DESCENT_POINT_SOLVES: usize = 102_000;

/// The default descent iterations of `auto` on a standing start for a
/// descent on `points` path points.
pub fn standing_descent_iterations(points: usize) -> usize {
    (STANDING_DESCENT_POINT_SOLVES / points.max(1))
        .clamp(STANDING_POLISH_ITERATIONS, STANDING_POLISH_MAX_ITERATIONS)
}
