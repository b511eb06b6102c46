//! The joint polish: the run's best line and its speeds as one nonlinear
//! program ([`crate::laptime::min_time_line`]), Newton's method where the
//! descent on the lap time alone converges slowly (the hairpins' offsets);
//! its line kept where it is faster at the reference resolution.

use super::contain::contain;
use super::contain::CONTAIN_SAMPLES_PER_CONTROL;
use super::record::reference_points;
use super::record::Recorder;
use crate::laptime::{min_time_line, JointProblem};
use crate::offset::{OffsetGrid, OffsetSpace};
use crate::optimize::options::OptimizeOptions;
use crate::vehicle::Vehicle;
use std::sync::atomic::Ordering;

/// Newton iterations of the joint polish at most.
pub const JOINT_ITERATIONS: usize = 150;

/// Samples of the room per sample of the dynamics: held at the dynamics'
/// samples alone the line leaves the room between them, and the
/// containment that brings it back costs much of the gain (ETHZ 6.366 s ->
/// 6.401 at 2, 6.330 -> 6.361 at 4, on the samples); the check samples'
/// density (40) made the program ten times slower.
const ROOM_SAMPLES_PER_SAMPLE: usize = 2;

/// The joint polish of the best line in `rec` (control values of `space`)
/// on `points` samples: the line of the joint program, brought into the
/// room at the check samples, becomes the best (and its space, loosened
/// and tightened there, the run's) where it is faster than the best line
/// at the reference resolution; otherwise `rec` and `space` stay. Records
/// the joint line (one evaluation).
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
    let mut level = space.loosened();
    let grid = level.grid(points);
    let samples = level.joint_samples(&grid);
    let room_samples = level.joint_samples(&level.grid(ROOM_SAMPLES_PER_SAMPLE * points));
    let fixed = level.held_controls();
    let problem = JointProblem {
        samples: &samples,
        controls: level.dim(),
        fixed: &fixed,
        mode: level.mode(),
        width_m: level.frame().mean_width(),
        room_samples: &room_samples,
    };
    let cancel = rec.cancel;
    let stop = || cancel.load(Ordering::Relaxed);
    let Some(line) = min_time_line(&problem, vehicle, &best.2, JOINT_ITERATIONS, &stop) else {
        rec.cancelled |= stop();
        return space;
    };
    let check = level.grid(CONTAIN_SAMPLES_PER_CONTROL * level.dim());
    let z = contain(&mut level, &check, &line.z);
    let after = lap_of(&z, &level.grid(reference_points(&level, options)));
    if after.is_some_and(|a| a < before) {
        let lap = lap_of(&z, &grid);
        rec.start_level(lap, after);
        if rec.record(&z, lap, None) && rec.best.is_some() {
            return level;
        }
        rec.best = Some(best);
    }
    space
}
