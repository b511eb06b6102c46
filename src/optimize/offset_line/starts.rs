//! Where a descent starts: the minimum-curvature line carried into the
//! offset space, the frame rebased on a line, and the global layer's starts.

use super::budget::MINCURV_ITERATIONS;
use super::contain::contain;
use super::contain::CONTAIN_SAMPLES_PER_CONTROL;
use super::contain::MINCURV_EDGE_SLACK_M;
use super::continuation::levels_of;
use super::global;
use super::mincurv;
use super::record::reference_points;
use super::record::Recorder;
use super::sampling::REBASE_SAMPLES_PER_CONTROL;
use super::sampling::SAMPLES_PER_CONTROL;
use crate::optimize::error::OptimizeError;
use crate::optimize::options::OptimizeOptions;
use crate::optimize::result::SearchReport;

use crate::geometry::Point;
use crate::laptime::LapMode;
use crate::offset::{OffsetGrid, OffsetSpace, TrackRegion};
use crate::vehicle::Vehicle;
use std::sync::atomic::{AtomicBool, Ordering};

/// The space that `make` builds on the frame of `space` rebased on its line
/// `z`, sampled at the first of [`REBASE_SAMPLES_PER_CONTROL`] whose space,
/// and every coarse level on it, has room everywhere.
pub(super) fn rebased(
    space: &OffsetSpace,
    z: &[f64],
    make: impl Fn(crate::offset::ReferenceFrame) -> Result<OffsetSpace, crate::offset::OffsetError>,
) -> Result<OffsetSpace, OptimizeError> {
    let mut last = None;
    for samples in REBASE_SAMPLES_PER_CONTROL {
        let line = space.grid(samples * space.dim()).path(z);
        match make(space.frame().rebase(&line)).and_then(|s| levels_of(&s).map(|_| s)) {
            Ok(s) => return Ok(s),
            Err(e) => last = Some(e),
        }
    }
    Err(last.expect("at least one sample count").into())
}

/// The global layer ([`global`]) on `space` from `first` (the frame's
/// reference line) and `extra` starts, at the run's effort: `None` where
/// the effort runs one start only or the run was cancelled before a
/// start was timed; else the report and the winner's control values.
pub(super) fn explore_starts(
    space: &OffsetSpace,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    first: (&str, Vec<f64>),
    extra: Vec<(String, Vec<f64>)>,
    rec: &mut Recorder,
    lap_of: &dyn Fn(&[f64], &OffsetGrid) -> Option<f64>,
) -> Result<Option<(SearchReport, Vec<f64>)>, OptimizeError> {
    let plan = options.effort.search_plan();
    if !plan.search || rec.cancelled {
        return Ok(None);
    }
    let list = global::starts(
        space,
        (first.0.to_string(), first.1),
        extra,
        plan.perturbed,
        plan.spread,
        options.seed,
    );
    match global::explore(
        space,
        vehicle,
        &list,
        plan.iterations,
        plan.explorer.map(|e| (e, options.seed)),
        rec,
        lap_of,
        reference_points(space, options),
    ) {
        Ok(found) => Ok(Some(found)),
        Err(OptimizeError::Cancelled) => Ok(None),
        Err(e) => Err(e),
    }
}

/// Spacing of the points of the minimum-curvature line, in mean track
/// widths: TU Munich's 3 m on their circuits' 12 m. Measured on Spielberg
/// (flying, margin 0.6 m, s at 4x the points): 3 m 103.738 s, 2 m 103.728 s.
pub(super) const MINCURV_SPACING_WIDTHS: f64 = 0.25;
/// Rounds of the minimum-curvature line, each on a reference re-sampled
/// along the last one's line (TU Munich's IQP takes at least 3). Spielberg:
/// 1 round 103.759 s, 3 rounds 103.738 s.
pub(crate) const MINCURV_ROUNDS: usize = 3;
/// Minimum-curvature QPs on the offset space of the pointwise line, each
/// after a tightening of the bounds where the line left the room.
pub(super) const MINCURV_CONTAIN_ROUNDS: usize = 3;

/// `mincurv` on a flying lap: TU Munich's minimum-curvature line
/// ([`mincurv::min_curvature_line`]: one offset per point every
/// [`MINCURV_SPACING_WIDTHS`] track widths, each bounded at its own point),
/// then carried into the offset space on the frame rebased on it and kept
/// inside there: from the zero offsets (the line), in the room beside each
/// control value's peak, minimum-curvature QPs on the control values, the
/// bounds tightened where the line leaves the room, a few times, then
/// [`contain`]. (The points are bounded at the points only, and the room
/// measured along the normals of the previous reference: on Spielberg the
/// line came to 0.32 m of an edge at margin 0.6 m. Its zero offsets in the
/// convex-hull bounds, which would pull it off every apex over four
/// spans, gave 104.110 s, these steps 103.767 s, the points themselves
/// 103.738 s.) `observer` gets the points and the objective after every
/// QP of the points, and returns `false` to stop. Returns the space and
/// the line's control values in it.
pub(super) fn flying_min_curvature(
    space: &OffsetSpace,
    options: &OptimizeOptions,
    cancel: &AtomicBool,
    observer: &mut dyn FnMut(&[Point], f64) -> bool,
) -> Result<(OffsetSpace, Vec<f64>), OptimizeError> {
    let (own, frame) = (space, space.frame());
    let line = mincurv::min_curvature_line(
        frame,
        options.margin_m,
        MINCURV_SPACING_WIDTHS * frame.mean_width(),
        MINCURV_ITERATIONS,
        MINCURV_ROUNDS,
        &mut |_, path, f| observer(path, f),
    )
    .map_err(OptimizeError::Method)?;
    // Where the frame on the points leaves a control value no room (the
    // points come closer than the margin between them at a narrow place:
    // Monza), the QPs run on the track's own offset space from its center
    // line instead.
    let (mut space, z0) = match OffsetSpace::on_frame(
        frame.rebase(&line),
        None,
        LapMode::Flying,
        options.nodes,
        options.margin_m,
    ) {
        Ok(s) => {
            let s = s.relaxed();
            let z0 = s.clamp(&vec![0.0; s.dim()]);
            (s, z0)
        }
        Err(_) => (space.clone(), vec![0.0; space.dim()]),
    };
    let check = space.grid(CONTAIN_SAMPLES_PER_CONTROL * space.dim());
    let grid = space.grid(SAMPLES_PER_CONTROL * space.dim());
    let mut z = z0;
    for _ in 0..MINCURV_CONTAIN_ROUNDS {
        z = mincurv::min_curvature(&space, &grid, &z, MINCURV_ITERATIONS, &mut |_, _, _| {
            !cancel.load(Ordering::Relaxed)
        })
        .map_err(OptimizeError::Method)?;
        if space.tighten(&z, &check, false) == 0 {
            break;
        }
        z = space.clamp(&z);
    }
    let z = contain(&mut space, &check, &z);
    // Checked against the track's own edges by brute force: on a frame
    // rebased on the points the room is measured along normals that can
    // cross at a hairpin (Norisring: 0.011 m from an edge at margin 0.6
    // by this check, 0.6 m by the frame's widths). Such a line gives way
    // to the QPs on the track's own space.
    let region = TrackRegion::from_edge_points(frame.left_edge(), frame.right_edge(), 8);
    if region.min_edge_distance(&check.path(&z)) < options.margin_m - MINCURV_EDGE_SLACK_M {
        let grid = own.grid(SAMPLES_PER_CONTROL * own.dim());
        let zero = vec![0.0; own.dim()];
        let z = mincurv::min_curvature(own, &grid, &zero, MINCURV_ITERATIONS, &mut |_, _, _| {
            !cancel.load(Ordering::Relaxed)
        })
        .map_err(OptimizeError::Method)?;
        return Ok((own.clone(), z));
    }
    Ok((space, z))
}
