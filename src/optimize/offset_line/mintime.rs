//! The minimum-time line: the offsets that minimise Algorithm 1's lap time,
//! by projected L-BFGS on the box of the control values with the exact
//! gradient of the lap time (one conic solve per evaluation, see
//! [`crate::laptime::min_lap_time_with_gradient`]). The bounds are the
//! containment, so every iterate is a line inside the track.
//!
//! Reference: R. H. Byrd, P. Lu, J. Nocedal and C. Zhu, "A limited memory
//! algorithm for bound constrained optimization", SIAM J. Sci. Comput. 16(5),
//! 1995; T. Lipp and S. Boyd (2014) for the lap time.

use crate::laptime::{min_lap_time_with_gradient, SolverSettings};
use crate::offset::{OffsetGrid, OffsetSpace};
use crate::optimize::bounded::{minimize_box_observed, BoxMinimum};
use crate::vehicle::Vehicle;

/// The lap time of the line of z on `grid` and its gradient with respect to
/// z, or `None` where the solver did not reach an optimum.
pub fn lap_time_and_gradient(
    space: &OffsetSpace,
    grid: &OffsetGrid,
    vehicle: &Vehicle,
    settings: &SolverSettings,
    z: &[f64],
) -> Option<(f64, Vec<f64>)> {
    let path = grid.path(z);
    let (profile, g) = min_lap_time_with_gradient(&path, vehicle, space.mode(), settings).ok()?;
    if !profile.status.is_optimal() {
        return None;
    }
    Some((profile.lap_time_s, grid.pull_back(&g, space.dim())))
}

/// Minimises the lap time from z0 for at most `iterations` L-BFGS
/// iterations; `observer` gets the iteration, z and the lap time after each
/// and returns `false` to stop.
pub fn min_time(
    space: &OffsetSpace,
    grid: &OffsetGrid,
    vehicle: &Vehicle,
    z0: &[f64],
    iterations: usize,
    observer: &mut dyn FnMut(usize, &[f64], f64) -> bool,
) -> BoxMinimum {
    let settings = SolverSettings {
        tolerance: DESCENT_TOLERANCE,
        ..SolverSettings::default()
    };
    minimize_box_observed(
        |z| lap_time_and_gradient(space, grid, vehicle, &settings, z),
        z0,
        space.lower(),
        space.upper(),
        iterations,
        LBFGS_MEMORY,
        observer,
    )
}

/// Tolerance of the conic solves of the descent: the lap times of
/// successive iterates differ by far more than 1e-6 of a lap, and a 1e-7
/// solve takes about one interior-point iteration more. Measured on
/// Monza and Spielberg (`cargo bench --bench circuits`): 10-12 % fewer
/// interior-point iterations a run (Monza 18 156 to 16 312), the lines
/// within 1e-4 of the 1e-7 ones at 4x the points (0.9932 to 0.9933,
/// 0.9967 to 0.9968 of TUM's). The returned line is re-timed at the
/// default tolerance.
const DESCENT_TOLERANCE: f64 = 1e-6;

/// L-BFGS correction pairs: hundreds of coupled offsets need more than the
/// GP fits' 8.
const LBFGS_MEMORY: usize = 30;
