//! The joint polish: the run's best line and its speeds as one nonlinear
//! program ([`crate::laptime::min_time_line`]), Newton's method where the
//! descent on the lap time alone converges slowly (the hairpins' offsets),
//! on twice the control values where the cap on them leaves room; its line
//! kept where it is faster at the reference resolution.

use super::contain::contain;
use super::contain::CONTAIN_SAMPLES_PER_CONTROL;
use super::continuation::gradient_weight;
use super::record::reference_points;
use super::record::Recorder;
use crate::laptime::{min_time_line, JointProblem};
use crate::offset::{OffsetGrid, OffsetSpace};
use crate::optimize::options::OptimizeOptions;
use crate::vehicle::Vehicle;
use std::sync::atomic::Ordering;

/// Newton iterations of the joint polish at most.
pub const JOINT_ITERATIONS: usize = 200;

/// How far inside the room the joint program holds the line, in mean
/// widths: the first, then (where the line brought into the room at the
/// check samples is no faster than the best) the second. A line held on
/// the edge at the samples is a hair outside between them, and the
/// containment that brings it back moves whole control values, which
/// where they are close bends the line sharply (UCB: the joint line 4.2031
/// s, contained 4.2258). Measured (`raceline optimize`, s at the check
/// resolution) at 2e-4 / 5e-4 / 1e-3 alone: UCB 4.2191 (containment lost
/// the gain: the line kept) / 4.2043 / 4.2049, ETHZMobil 4.3221 (kept) /
/// 4.2456 / 4.2474, Monza 119.9761 / 119.9835 / 119.9956, Norisring
/// 58.5843 (kept) / 57.9236 / 57.9272; but at 5e-4 Norisring at margin 0
/// ends 1.3 cm outside the file's edges by brute force (the frame's edges
/// interpolate the file's points 5 m apart otherwise; 0.7 cm inside the
/// frame's), at 1e-3 inside them.
const INSIDE_WIDTHS: [f64; 2] = [1e-3, 4e-3];

/// Samples of the room per sample of the dynamics: held at the dynamics'
/// samples alone the line leaves the room between them, and the
/// containment that brings it back costs much of the gain (ETHZ 6.366 s ->
/// 6.401 at 2, 6.330 -> 6.361 at 4, on the samples); the check samples'
/// density (40) made the program ten times slower.
const ROOM_SAMPLES_PER_SAMPLE: usize = 2;

/// The joint polish of the best line in `rec` (control values of `space`)
/// on `points` samples (as many more as the control values are, split):
/// the line of the joint program, brought into the room at the check
/// samples, becomes the best (and its space, loosened and tightened there,
/// the run's) where it is faster than the best line at the reference
/// resolution; otherwise `rec` and `space` stay. Records the joint line
/// (one evaluation).
///
/// The program's space has every knot span of `space` split (knot
/// insertion: the best line is the same line in it), as many as
/// [`crate::offset::MAX_CONTROLS`] leaves (those of the largest lap-time
/// gradient first): Newton's method converges on the finer freedom where
/// the descent would not. Measured (`raceline optimize`, paper tracks
/// standing at margin 0, s at the check resolution), on `space` / split:
/// UCB 4.2058 / 4.2049, ETHZ 6.3862 / 6.3805, ETHZMobil 4.2529 / 4.2474;
/// the circuits' spaces are at the cap already.
pub(super) fn joint_polish(
    space: OffsetSpace,
    points: usize,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    rec: &mut Recorder,
    lap_of: &dyn Fn(&[f64], &OffsetGrid) -> Option<f64>,
) -> OffsetSpace {
    let Some(best) = rec.best.clone().filter(|b| b.2.len() == space.dim()) else {
        return space;
    };
    if rec.cancelled {
        return space;
    }
    let reference = space.grid(reference_points(&space, options));
    let Some(before) = lap_of(&best.2, &reference) else {
        return space;
    };
    let (level, z0, points) = match split(&space, points, vehicle, &best.2) {
        Some((finer, z)) => {
            let points = points * finer.dim() / space.dim();
            (finer.loosened(), z, points)
        }
        None => (space.loosened(), best.2.clone(), points),
    };
    let grid = level.grid(points);
    let samples = level.joint_samples(&grid);
    let room_samples = level.joint_samples(&level.grid(ROOM_SAMPLES_PER_SAMPLE * points));
    let fixed = level.held_controls();
    let width_m = level.frame().mean_width();
    let check = level.grid(CONTAIN_SAMPLES_PER_CONTROL * level.dim());
    let cancel = rec.cancel;
    let stop = || cancel.load(Ordering::Relaxed);
    for inside in INSIDE_WIDTHS {
        let problem = JointProblem {
            samples: &samples,
            controls: level.dim(),
            fixed: &fixed,
            mode: level.mode(),
            width_m,
            room_samples: &room_samples,
            inside_m: inside * width_m,
        };
        let Some(line) = min_time_line(&problem, vehicle, &z0, JOINT_ITERATIONS, &stop) else {
            rec.cancelled |= stop();
            return space;
        };
        let mut contained = level.clone();
        let z = contain(&mut contained, &check, &line.z);
        // At the reference resolution of `space`, the best line's.
        let after = lap_of(&z, &contained.grid(reference.len()));
        if after.is_some_and(|a| a < before) {
            let lap = lap_of(&z, &grid);
            rec.start_level(lap, after);
            if rec.record(&z, lap, None) && rec.best.is_some() {
                if contained.dim() != space.dim() {
                    rec.report_controls = Some(space.dim());
                }
                return contained;
            }
            rec.best = Some(best);
            return space;
        }
    }
    space
}

/// `space` with its knot spans split (as many as the cap on control values
/// leaves, those whose samples carry the largest lap-time gradient of z
/// first) and z in it (the same line); None at the cap.
fn split(
    space: &OffsetSpace,
    points: usize,
    vehicle: &Vehicle,
    z: &[f64],
) -> Option<(OffsetSpace, Vec<f64>)> {
    if space.dim() >= crate::offset::MAX_CONTROLS {
        return None;
    }
    let grid = space.grid(points);
    let weight = gradient_weight(space, &grid, vehicle, z);
    let finer = space.split_where(&grid, &weight, space.dim()).ok()?;
    let fine_grid = finer.grid(points);
    let z = finer.fit(&fine_grid, &space.offsets_at(z, &fine_grid.s));
    Some((finer, z))
}
