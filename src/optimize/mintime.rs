//! The minimum-time line: the offsets that minimise Algorithm 1's lap time,
//! by projected L-BFGS on the box of the control values with the exact
//! gradient of the lap time (one conic solve per evaluation, see
//! [`crate::laptime::min_lap_time_with_gradient`]). The bounds are the
//! containment, so every iterate is a line inside the track.
//!
//! Reference: R. H. Byrd, P. Lu, J. Nocedal and C. Zhu, "A limited memory
//! algorithm for bound constrained optimization", SIAM J. Sci. Comput. 16(5),
//! 1995; T. Lipp and S. Boyd (2014) for the lap time.

use super::bounded::{minimize_box_observed, BoxMinimum};
use super::mincurv::curvature_scales;
use crate::laptime::{min_lap_time_with_gradient, SolverSettings};
use crate::offset::{OffsetGrid, OffsetSpace};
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
        tolerance: 1e-7,
        ..SolverSettings::default()
    };
    // Diagonal preconditioning, x = c z: a control value in a corner (a
    // metre or two from its neighbours) bends the line far more than one on
    // a straight, and L-BFGS's scalar initial Hessian cannot see that. c^2
    // follows the curvature objective's Gauss-Newton diagonal.
    let diag = curvature_scales(space, grid, z0);
    let mean = diag.iter().sum::<f64>() / diag.len() as f64;
    let c: Vec<f64> = diag
        .iter()
        .map(|d| (d.max(1e-6 * mean) / mean).sqrt().powf(PRECONDITION_POWER))
        .collect();
    let scale = |z: &[f64]| -> Vec<f64> { z.iter().zip(&c).map(|(a, b)| a * b).collect() };
    let unscale = |x: &[f64]| -> Vec<f64> { x.iter().zip(&c).map(|(a, b)| a / b).collect() };
    let mut result = minimize_box_observed(
        |x| {
            let z = unscale(x);
            lap_time_and_gradient(space, grid, vehicle, &settings, &z)
                .map(|(t, g)| (t, g.iter().zip(&c).map(|(a, b)| a / b).collect()))
        },
        &scale(z0),
        &scale(space.lower()),
        &scale(space.upper()),
        iterations,
        LBFGS_MEMORY,
        &mut |i, x, t| observer(i, &unscale(x), t),
    );
    result.x = unscale(&result.x)
        .iter()
        .enumerate()
        .map(|(i, v)| v.clamp(space.lower()[i], space.upper()[i]))
        .collect();
    result
}

/// L-BFGS correction pairs: hundreds of coupled offsets need more than the
/// GP fits' 8.
const LBFGS_MEMORY: usize = 30;

/// Exponent of the preconditioner (0: none, 1: the full Gauss-Newton diagonal).
const PRECONDITION_POWER: f64 = 0.0;
