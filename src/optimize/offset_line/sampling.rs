//! How an offset-line method samples and times a line: the path samples
//! per control value, and the lap time of a line on a grid.

use crate::geometry::{Point, SplinePoint};
use crate::laptime::{min_lap_time, LapMode};
use crate::offset::OffsetGrid;
use crate::vehicle::Vehicle;
/// Path samples per B-spline control value: enough that a line cannot bend
/// between samples more than the B-spline allows (the lap time at 4x the
/// samples stays within a few tenths of a per cent).
pub const SAMPLES_PER_CONTROL: usize = 4;
/// Samples per control value of the minimum-curvature line that becomes the
/// reference of the minimum-time frame (`auto`), in order of preference:
/// the second where the first leaves a control value no room (a reference
/// through so few points can cut a hairpin's inside closer than the
/// margin: Spielberg with 1). A spline through denser samples follows their
/// tiny noise: on ETHZMobil with 8 the reference's curvature swung by
/// 0.5 1/m over 3 mm, which the descent's grid cannot see, so the returned
/// line got slower with every refinement. Measured with `raceline optimize
/// --track T --vehicle orca`, s at 4x the points, with 8 / 2 / 1 samples:
/// flying ETHZMobil 4.372 / 4.326 / 4.283, ETHZ 5.928 / 5.907 / 5.877, UCB
/// 3.653 / 3.652 / 3.618; standing ETHZMobil (300 iterations) 4.483 /
/// 4.402 / 4.359; on the circuits (`cargo bench --bench circuits`, ours /
/// TUM) mean 0.9918 / 0.9898 / 0.9846, Norisring 0.9886 / 0.9826 / 0.9787.
pub(super) const REBASE_SAMPLES_PER_CONTROL: [usize; 2] = [1, 2];
/// Verification points per returned point for the edge distance.
pub(super) const VERIFY_REFINE: usize = 10;

/// The path of `grid` with the derivatives of its points by finite
/// differences (for headings and curvatures of the output).
pub(super) fn samples(path: &[Point], mode: LapMode) -> Vec<SplinePoint> {
    let n = path.len();
    (0..n)
        .map(|i| {
            let (a, c) = match mode {
                LapMode::Flying => (path[(i + n - 1) % n], path[(i + 1) % n]),
                LapMode::Standing => (path[i.saturating_sub(1)], path[(i + 1).min(n - 1)]),
            };
            let b = path[i];
            let span = match mode {
                LapMode::Standing if i == 0 || i == n - 1 => 1.0,
                _ => 2.0,
            };
            let d1 = [(c[0] - a[0]) / span, (c[1] - a[1]) / span];
            let d2 = if span == 2.0 {
                [c[0] - 2.0 * b[0] + a[0], c[1] - 2.0 * b[1] + a[1]]
            } else {
                [0.0, 0.0]
            };
            SplinePoint { pos: b, d1, d2 }
        })
        .collect()
}

/// The lap time of the line of z on `grid`, where Algorithm 1 reaches an
/// optimum.
pub(super) fn lap_on(
    grid: &OffsetGrid,
    z: &[f64],
    vehicle: &Vehicle,
    mode: LapMode,
) -> Option<f64> {
    min_lap_time(&grid.path(z), vehicle, mode)
        .ok()
        .filter(|p| p.status.is_optimal())
        .map(|p| p.lap_time_s)
}
