//! One run of an offset-line method (`mincurv`, `mintime`, `auto`): the
//! dispatch, the global layer's starts, and the minimum-curvature start
//! carried into the offset space.

use super::budget::MINCURV_ITERATIONS;
use super::contain::Bounds;
use super::continuation::coarse_to_fine;
use super::mincurv;
use super::record::reference_points;
use super::record::Recorder;
use super::sampling::lap_on;
use super::sampling::SAMPLES_PER_CONTROL;
use super::starts::explore_starts;
use super::starts::flying_min_curvature;
use super::starts::rebased;
use crate::optimize::error::OptimizeError;
use crate::optimize::method::Method;
use crate::optimize::options::OptimizeOptions;
use crate::optimize::result::{Evaluation, OptimizeResult};

use crate::laptime::{min_lap_time, LapMode};
use crate::offset::{OffsetGrid, OffsetSpace};
use crate::track::Track;
use crate::vehicle::Vehicle;
use std::sync::atomic::AtomicBool;
use std::time::Instant;
/// One run of an offset-line method.
pub(crate) fn run(
    track: &Track,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    observer: &mut dyn FnMut(&Evaluation),
    cancel: &AtomicBool,
    replay: &[Evaluation],
) -> Result<OptimizeResult, OptimizeError> {
    options.validate()?;
    vehicle.validate()?;
    let start = Instant::now();
    let space = OffsetSpace::new(track, options.lap_mode(), options.nodes, options.margin_m)?;
    let points = SAMPLES_PER_CONTROL * space.dim();
    let grid = space.grid(points);
    let zero = vec![0.0; space.dim()];
    let mut rec = Recorder::new(0, start, replay.len(), observer, cancel);
    let lap_of = |z: &[f64], g: &OffsetGrid| lap_on(g, z, vehicle, options.lap_mode());
    let reference = reference_points(&space, options);
    let mut z = zero.clone();
    let zero_lap = lap_of(&z, &grid);
    rec.start_level(zero_lap, lap_of(&z, &space.grid(reference)));
    let go_on = rec.record(&z, zero_lap, None);
    if go_on && options.method == Method::Mincurv && options.lap_mode() == LapMode::Flying {
        let (space, z) = flying_min_curvature(&space, options, cancel, &mut |path, f| {
            let lap = min_lap_time(path, vehicle, LapMode::Flying)
                .ok()
                .filter(|p| p.status.is_optimal())
                .map(|p| p.lap_time_s);
            rec.record(&[], lap, Some(f))
        })?;
        let grid = space.grid(SAMPLES_PER_CONTROL * space.dim());
        let lap = lap_of(&z, &grid);
        rec.start_level(
            lap,
            lap_of(&z, &space.grid(reference_points(&space, options))),
        );
        rec.record(&z, lap, None);
        return rec.finish(track, vehicle, options, &space, true);
    }
    if go_on && matches!(options.method, Method::Mincurv | Method::Auto) {
        z = mincurv::min_curvature(&space, &grid, &z, MINCURV_ITERATIONS, &mut |_, zi, f| {
            rec.record(zi, lap_of(zi, &grid), Some(f))
        })
        .map_err(OptimizeError::Method)?;
    }
    // `auto` on a flying lap: minimum time on a frame whose reference is
    // the minimum-curvature line, so that the offsets, and their bounds'
    // slack, are small where the line runs. (A standing course is open: it
    // keeps the frame of the track.)
    let mut final_space = None;
    let mut descent_converged = true;
    let mut search = None;
    if !rec.cancelled && matches!(options.method, Method::Mintime | Method::Auto) {
        let (space2, z_start) =
            if options.method == Method::Auto && options.lap_mode() == LapMode::Flying {
                let s2 = rebased(&space, &z, |frame| {
                    OffsetSpace::on_frame(
                        frame,
                        None,
                        LapMode::Flying,
                        options.nodes,
                        options.margin_m,
                    )
                })?;
                let z2: Vec<f64> = (0..s2.dim())
                    .map(|i| 0.0f64.clamp(s2.lower()[i], s2.upper()[i]))
                    .collect();
                // The best line so far lives in the first frame: the new
                // frame's iterations compete only among themselves.
                let lap2 = lap_of(&z2, &s2.grid(SAMPLES_PER_CONTROL * s2.dim()));
                rec.start_level(lap2, lap_of(&z2, &s2.grid(reference)));
                rec.record(&z2, lap2, None);
                let z2 = match explore_starts(
                    &s2,
                    vehicle,
                    options,
                    ("mincurv", z2.clone()),
                    vec![],
                    &mut rec,
                    &lap_of,
                )? {
                    Some((report, z)) => {
                        search = Some(report);
                        z
                    }
                    None => z2,
                };
                (s2, z2)
            } else {
                (space.clone(), z.clone())
            };
        let (converged, level) = coarse_to_fine(
            &space2,
            vehicle,
            options,
            &z_start,
            &mut rec,
            &lap_of,
            Bounds::Hull,
        )?;
        descent_converged = converged;
        final_space = Some(level);
    }
    let space = final_space.unwrap_or(space);
    let result = rec.finish(track, vehicle, options, &space, descent_converged)?;
    Ok(OptimizeResult { search, ..result })
}
