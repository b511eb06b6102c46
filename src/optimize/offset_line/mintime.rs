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

/// A quadratic penalty on the line's excursion out of the room at dense
/// samples: weight * sum_i e_i^2 / 2, e_i the distance of sample i outside
/// the room (zero inside).
#[derive(Clone, Debug)]
pub struct RoomPenalty {
    grid: OffsetGrid,
    room: Vec<(f64, f64)>,
    weight: f64,
}

impl RoomPenalty {
    /// The penalty of `space`'s room at the samples of `grid` (a grid of
    /// `space`), scaled so that a mean squared excursion over the samples
    /// of one (mean track width)^2 costs `relative` / 2 times the lap time
    /// `lap_s`.
    pub fn new(space: &OffsetSpace, grid: OffsetGrid, lap_s: f64, relative: f64) -> RoomPenalty {
        let room = space.room_at(&grid);
        let w = space.frame().mean_width();
        let weight = relative * lap_s / (w * w * grid.len() as f64);
        RoomPenalty { grid, room, weight }
    }

    /// The penalty at z and its gradient (added to `grad`).
    pub fn add(&self, z: &[f64], grad: &mut [f64]) -> f64 {
        let mut total = 0.0;
        for (b, &(lo, hi)) in self.grid.basis.iter().zip(&self.room) {
            let d: f64 = (0..4).map(|j| b.weight[j] * z[b.index[j]]).sum();
            let e = if d > hi {
                d - hi
            } else if d < lo {
                d - lo
            } else {
                continue;
            };
            total += 0.5 * self.weight * e * e;
            for j in 0..4 {
                grad[b.index[j]] += self.weight * e * b.weight[j];
            }
        }
        total
    }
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
    min_time_penalised(space, grid, vehicle, z0, iterations, None, observer)
}

/// [`min_time`] of the lap time plus `penalty` (where given).
pub fn min_time_penalised(
    space: &OffsetSpace,
    grid: &OffsetGrid,
    vehicle: &Vehicle,
    z0: &[f64],
    iterations: usize,
    penalty: Option<&RoomPenalty>,
    observer: &mut dyn FnMut(usize, &[f64], f64) -> bool,
) -> BoxMinimum {
    // The default solver (the reduced method) at the descent's tolerance.
    let settings = SolverSettings {
        tolerance: DESCENT_TOLERANCE,
        ..SolverSettings::default()
    };
    minimize_box_observed(
        |z| {
            let (t, mut g) = lap_time_and_gradient(space, grid, vehicle, &settings, z)?;
            let p = penalty.map_or(0.0, |p| p.add(z, &mut g));
            Some((t + p, g))
        },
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laptime::LapMode;
    use crate::track::Track;

    #[test]
    fn the_room_penalty_is_zero_inside_and_its_gradient_matches_finite_differences_outside() {
        let track = Track::builtin("UCB").unwrap();
        let space = OffsetSpace::new(&track, LapMode::Flying, None, 0.05).unwrap();
        let n = space.dim();
        let grid = space.grid(40 * n);
        let penalty = RoomPenalty::new(&space, grid, 4.0, 1e3);
        // Inside the convex-hull bounds: the line is in the room everywhere.
        let inside: Vec<f64> = (0..n)
            .map(|m| 0.5 * (space.lower()[m] + space.upper()[m]))
            .collect();
        let mut g = vec![0.0; n];
        assert_eq!(penalty.add(&inside, &mut g), 0.0);
        assert!(g.iter().all(|&x| x == 0.0));
        // Far out to the left on one part of the lap, to the right on
        // another: positive, and the gradient is that of the value.
        let z: Vec<f64> = (0..n)
            .map(|m| {
                if m < n / 2 {
                    space.upper()[m] + 0.2
                } else {
                    space.lower()[m] - 0.1
                }
            })
            .collect();
        let mut g = vec![0.0; n];
        let p = penalty.add(&z, &mut g);
        assert!(p > 0.0);
        for m in [0, n / 4, n / 2 + 1, n - 1] {
            let h = 1e-6;
            let mut plus = z.clone();
            plus[m] += h;
            let mut minus = z.clone();
            minus[m] -= h;
            let mut scratch = vec![0.0; n];
            let fd =
                (penalty.add(&plus, &mut scratch) - penalty.add(&minus, &mut scratch)) / (2.0 * h);
            assert!(
                (fd - g[m]).abs() <= 1e-6 * (1.0 + g[m].abs()),
                "control {m}: {} against {fd}",
                g[m]
            );
            // Pushing a control value outward costs more.
            assert!(
                if m < n / 2 { g[m] > 0.0 } else { g[m] < 0.0 },
                "control {m}: {}",
                g[m]
            );
        }
    }
}
