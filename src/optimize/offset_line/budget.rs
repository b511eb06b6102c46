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
/// paper's line carried into the frame).
pub const RECORDS_BESIDE_DESCENT: usize =
    1 + MINCURV_ITERATIONS + 2 + (COARSE_LEVELS + 2) * (TIGHTEN_ROUNDS + 2);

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
pub const STANDING_POLISH_ITERATIONS: usize = 375;

/// Descent iterations of `auto` on a standing start by default, at most.
pub const STANDING_POLISH_MAX_ITERATIONS: usize = 800;

/// The default descent budget of `auto` on a standing start in path points
/// solved (iterations times the descent's points): a descent iteration
/// costs about its Algorithm 1 solve, linear in the points, so that a track
/// with few control values gets more iterations in the same time (ETHZ's
/// 816 points 375 iterations, ETHZMobil's 632 points 484, UCB's 272
/// points 800, the most). Half as much again as before the descent's
/// solves took the reduced method, in about the time the old budget took
/// (ETHZ 6.4792 s in 6.9 s before, now 6.4656 s in 7.0 s).
pub const STANDING_DESCENT_POINT_SOLVES: usize = 306_000;

/// The default descent iterations of `auto` on a standing start for a
/// descent on `points` path points.
pub fn standing_descent_iterations(points: usize) -> usize {
    (STANDING_DESCENT_POINT_SOLVES / points.max(1))
        .clamp(STANDING_POLISH_ITERATIONS, STANDING_POLISH_MAX_ITERATIONS)
}
