//! The optimisation methods on offset lines (any track): the
//! minimum-curvature line, the minimum-time line by exact-gradient descent,
//! and `auto` (the first, then the second from it). Each reports one
//! evaluation per iteration to the observer, honours the cancel flag, and is
//! deterministic, so that a resumed run (replaying the evaluations stored by
//! an interrupted one) ends with the uninterrupted result.

use super::acquisition::AcquisitionStrategy;
use super::global::{self, SearchReport, StartReport};
use super::line::RacingLine;
use super::search::{
    EvalStatus, Evaluation, OffsetProblem, OptimizeResult, SearchRecord, SearchSpace, StopReason,
    MAX_CHECK_POINTS, RESOLUTION_TOLERANCE,
};
use super::{mincurv, mintime, OptimizeError, OptimizeOptions};
use crate::geometry::{Point, SplinePoint};
use crate::laptime::{min_lap_time, LapMode, SpeedProfile};
use crate::offset::{OffsetGrid, OffsetSpace, TrackRegion};
use crate::track::Containment;
use crate::track::Track;
use crate::vehicle::Vehicle;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// How the racing line is found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The paper's Algorithm 2: Bayesian optimisation of the node offsets.
    #[default]
    Bo,
    /// The minimum-curvature line on offset lines (a sequence of QPs).
    Mincurv,
    /// The minimum-time line on offset lines by projected L-BFGS with the
    /// exact gradient of the lap time, from the center line.
    Mintime,
    /// Minimum curvature, then minimum time from that line (flying laps);
    /// for a standing start `bo`, then minimum time from the faster of its
    /// line and the minimum-curvature line, keeping the faster result.
    Auto,
}

impl std::str::FromStr for Method {
    type Err = String;

    fn from_str(s: &str) -> Result<Method, String> {
        match s.to_ascii_lowercase().as_str() {
            "bo" => Ok(Method::Bo),
            "mincurv" => Ok(Method::Mincurv),
            "mintime" => Ok(Method::Mintime),
            "auto" => Ok(Method::Auto),
            _ => Err(format!(
                "method must be one of bo, mincurv, mintime, auto; got `{s}`"
            )),
        }
    }
}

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
const REBASE_SAMPLES_PER_CONTROL: [usize; 2] = [1, 2];
/// QPs of the minimum-curvature line.
pub(super) const MINCURV_ITERATIONS: usize = 20;
/// Evaluations an offset-line run records besides its descent iterations
/// at most: the start, the minimum-curvature QPs, the rebased start, the
/// start of every coarse-to-fine level and of the polish and each of their
/// restarts after a tightening of the bounds (and on a standing start the
/// paper's line carried into the frame).
pub(super) const RECORDS_BESIDE_DESCENT: usize =
    1 + MINCURV_ITERATIONS + 2 + (COARSE_LEVELS + 2) * (TIGHTEN_ROUNDS + 2);
/// Verification points per returned point for the edge distance.
const VERIFY_REFINE: usize = 10;

/// The path of `grid` with the derivatives of its points by finite
/// differences (for headings and curvatures of the output).
fn samples(path: &[Point], mode: LapMode) -> Vec<SplinePoint> {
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
fn lap_on(grid: &OffsetGrid, z: &[f64], vehicle: &Vehicle, mode: LapMode) -> Option<f64> {
    min_lap_time(&grid.path(z), vehicle, mode)
        .ok()
        .filter(|p| p.status.is_optimal())
        .map(|p| p.lap_time_s)
}

/// One run of an offset-line method.
pub(super) fn run(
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

/// The global layer ([`global`]) on `space` from `first` (the frame's
/// reference line) and `extra` starts, at the run's effort: `None` where
/// the effort runs one start only or the run was cancelled before a
/// start was timed; else the report and the winner's control values.
fn explore_starts(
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
const MINCURV_SPACING_WIDTHS: f64 = 0.25;
/// Rounds of the minimum-curvature line, each on a reference re-sampled
/// along the last one's line (TU Munich's IQP takes at least 3). Spielberg:
/// 1 round 103.759 s, 3 rounds 103.738 s.
pub(super) const MINCURV_ROUNDS: usize = 3;
/// Minimum-curvature QPs on the offset space of the pointwise line, each
/// after a tightening of the bounds where the line left the room.
const MINCURV_CONTAIN_ROUNDS: usize = 3;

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
fn flying_min_curvature(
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

/// How much closer than the margin the brute-force check of the
/// minimum-curvature line may find it (m): the interpolation of the edges
/// between the file's points (tests/offset_methods.rs uses 0.1 m).
const MINCURV_EDGE_SLACK_M: f64 = 0.05;

/// How the descents bound the control values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Bounds {
    /// The convex-hull bounds of the space: every line inside.
    Hull,
    /// Each level relaxed ([`OffsetSpace::relaxed`]), its bounds tightened
    /// after every descent where the best line leaves the room
    /// ([`contained_descent`]).
    Tightened,
}

/// Iterations a descent keeps, at most, for the descents after its
/// bounds are tightened.
const TIGHTEN_RESERVE: usize = 25;
/// Descents after a tightening of the bounds before the bounds go back
/// to the convex hull where the line is still outside.
const TIGHTEN_ROUNDS: usize = 6;
/// Samples per control value at which a descent's line is checked
/// against the room (those of the returned line's edge check).
const CONTAIN_SAMPLES_PER_CONTROL: usize = VERIFY_REFINE * 4 * SAMPLES_PER_CONTROL;
/// Tightenings by which [`contain`] brings a line inside before it takes
/// the convex-hull bounds.
const CONTAIN_PASSES: usize = 8;

/// The line z on `level` brought inside the room at the check samples:
/// the bounds tightened where it is outside and z clamped into them, a few
/// times, then (where it is still outside) the convex-hull bounds, under
/// which it cannot leave the room.
fn contain(level: &mut OffsetSpace, check: &OffsetGrid, z: &[f64]) -> Vec<f64> {
    let mut z = z.to_vec();
    for pass in 0.. {
        if level.tighten(&z, check, pass >= CONTAIN_PASSES) == 0 {
            break;
        }
        let clamped = level.clamp(&z);
        if clamped == z {
            break;
        }
        z = clamped;
    }
    z
}

/// Minimum time on `level` from z0 for at most `budget` iterations; with
/// [`Bounds::Tightened`], after each descent whose best line leaves the
/// room at the check samples the bounds are tightened there and the
/// descent goes on from that line clamped into them (its iterations
/// recorded, the best line reset: a line outside is no result), and after
/// [`TIGHTEN_ROUNDS`] the convex-hull bounds take over where it is still
/// outside. Returns the best line's control values (or the last
/// iterate's), the iterations and whether the last descent converged.
#[allow(clippy::too_many_arguments)]
fn contained_descent(
    level: &mut OffsetSpace,
    grid: &OffsetGrid,
    vehicle: &Vehicle,
    z0: &[f64],
    budget: usize,
    bounds: Bounds,
    rec: &mut Recorder,
    lap_of: &dyn Fn(&[f64], &OffsetGrid) -> Option<f64>,
) -> (Vec<f64>, usize, bool) {
    let mut z = z0.to_vec();
    let mut used = 0;
    let check = (bounds == Bounds::Tightened)
        .then(|| level.grid(CONTAIN_SAMPLES_PER_CONTROL * level.dim()));
    // The best line known to be inside.
    let mut inside: Option<(usize, f64, Vec<f64>)> = None;
    let mut round = 0;
    let mut was_inside = false;
    loop {
        // The first descent takes the budget but a reserve for the
        // descents after a tightening, each of those half of what is left,
        // the last (or one from a line inside) all of it.
        let left = budget - used;
        let share = match (&check, round) {
            (None, _) => left,
            (Some(_), 0) => left - (left / 4).min(TIGHTEN_RESERVE),
            (Some(_), r) if r >= TIGHTEN_ROUNDS || was_inside => left,
            (Some(_), _) => left.div_ceil(2),
        };
        let descent = mintime::min_time(level, grid, vehicle, &z, share, &mut |_, zi, t| {
            rec.record(zi, Some(t), None)
        });
        used += descent.iterations;
        let converged = descent.iterations < share;
        let Some(check) = &check else {
            return (descent.x, used, converged);
        };
        let best = rec.best.as_ref().map_or(descent.x.clone(), |b| b.2.clone());
        let last = round >= TIGHTEN_ROUNDS || used >= budget || rec.cancelled;
        let n_out = level.tighten(&best, check, false);
        if n_out == 0 {
            if converged || last {
                return (best, used, converged);
            }
            // Inside, with iterations left: on from it.
            inside = rec.best.clone();
            was_inside = true;
            z = best;
            round += 1;
            continue;
        }
        if last {
            // Outside at the end: the best line that was inside, or this
            // one brought inside by the convex hull's bounds (evaluated
            // unless the run was cancelled).
            if let Some(b) = inside {
                let x = b.2.clone();
                rec.best = Some(b);
                return (x, used, converged);
            }
            z = contain(level, check, &best);
            rec.best = None;
            // No evaluation after a cancel: no line of this descent then.
            if !rec.cancelled {
                rec.record(&z, lap_of(&z, grid), None);
            }
            return (z, used, converged);
        }
        // Outside: on from the line clamped into the tightened bounds (a
        // line outside is no result).
        was_inside = false;
        z = level.clamp(&best);
        rec.best = None;
        if !rec.record(&z, lap_of(&z, grid), None) {
            return (z, used, converged);
        }
        round += 1;
    }
}

/// Levels of the coarse-to-fine descent below the final control count.
const COARSE_LEVELS: usize = 2;
/// Fewest control values of a coarse level.
const COARSEST_CONTROLS: usize = 24;
/// Share of the iteration budget that each coarse level may use.
const COARSE_BUDGET_SHARE: f64 = 0.25;
/// Share of the iteration budget of the polish on the denser grid, taken
/// from the final level's. Measured on the six circuits (`cargo bench
/// --bench circuits`, ours / TUM at 4M points): without a polish mean
/// 0.9944, Hockenheim 1.0022; a third (150 of 450) 0.9929; a half 0.9925,
/// every circuit faster than TUM's line.
const POLISH_BUDGET_SHARE: f64 = 0.5;
/// Path samples per control value of the polish (twice the descent's).
pub const POLISH_SAMPLES_PER_CONTROL: usize = 2 * SAMPLES_PER_CONTROL;

/// The levels of the coarse-to-fine descent on `space`: the same frame
/// with a half, a quarter, ... of the control values (down to
/// [`COARSEST_CONTROLS`]), coarsest first, then `space` itself.
pub(super) fn levels_of(
    space: &OffsetSpace,
) -> Result<Vec<OffsetSpace>, crate::offset::OffsetError> {
    let course_extra = space.course_m() - space.frame().length();
    let first_node =
        (space.mode() == LapMode::Standing && course_extra > 0.0).then_some(course_extra);
    let mut counts = vec![space.dim()];
    while counts.len() <= COARSE_LEVELS && counts[counts.len() - 1] / 2 >= COARSEST_CONTROLS {
        counts.push(counts[counts.len() - 1] / 2);
    }
    let mut levels = Vec::new();
    for &c in counts.iter().skip(1).rev() {
        levels.push(OffsetSpace::on_frame_with_ends(
            space.frame().clone(),
            first_node,
            space.mode(),
            Some(c),
            space.margin_m(),
            space.ends(),
        )?);
    }
    levels.push(space.clone());
    Ok(levels)
}

/// Minimum time on `space` from `z_start`, coarse to fine: first on the
/// same frame with a half, a quarter, ... of the control values (few, wide
/// B-splines: the long-wave shape of the line converges in few iterations,
/// where the fine space's hundreds of coupled offsets are badly
/// conditioned), each level starting from the previous level's line fitted
/// into it. Every level samples the line at the same arc lengths as the
/// final one, so that all iterations' lap times compare. Then a polish of
/// the final space's control values on twice the samples
/// ([`POLISH_SAMPLES_PER_CONTROL`]), whose best line is the run's. Returns
/// whether the last descent converged within its budget; the best line is
/// left in `rec` as control values of `space`.
fn coarse_to_fine(
    space: &OffsetSpace,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    z_start: &[f64],
    rec: &mut Recorder,
    lap_of: &dyn Fn(&[f64], &OffsetGrid) -> Option<f64>,
    bounds: Bounds,
) -> Result<(bool, OffsetSpace), OptimizeError> {
    let points = SAMPLES_PER_CONTROL * space.dim();
    let reference = reference_points(space, options);
    let mut levels = levels_of(space)?;
    if bounds == Bounds::Tightened {
        levels = levels.iter().map(OffsetSpace::relaxed).collect();
    }
    let final_grid = space.grid(points);
    let polish = (options.iteration_budget() as f64 * POLISH_BUDGET_SHARE) as usize;
    // The line so far: its level and control values.
    let mut line: (usize, Vec<f64>) = (levels.len() - 1, z_start.to_vec());
    let mut used = 0;
    let mut converged = true;
    let last = levels.len() - 1;
    for k in 0..levels.len() {
        if rec.cancelled || used >= options.iteration_budget() {
            break;
        }
        // A coarse level on its own samples (fewer, and its lap times only
        // compare among themselves), the final level on the run's.
        let grid = if k == last {
            levels[k].grid(points)
        } else {
            levels[k].grid(SAMPLES_PER_CONTROL * levels[k].dim())
        };
        let mut z0 = levels[k].fit(&grid, &levels[line.0].offsets_at(&line.1, &grid.s));
        if k == last {
            // The line the run started from, where no coarse level improved
            // on it (the fit of a coarse line is then exact or nearly so).
            let start_lap = lap_of(z_start, &grid);
            let fit_lap = lap_of(&z0, &grid);
            if start_lap.is_some_and(|a| fit_lap.is_none_or(|b| a < b)) {
                z0 = levels[k].clamp(z_start);
            }
        }
        // Lap times on different grids do not compare: the best line is
        // the best of the level that ran last, from its start on.
        let lap0 = lap_of(&z0, &grid);
        rec.start_level(lap0, lap_of(&z0, &levels[k].grid(reference)));
        if !rec.record(&z0, lap0, None) {
            break;
        }
        let budget = if k == last {
            (options.iteration_budget() - used).saturating_sub(polish)
        } else {
            ((options.iteration_budget() as f64 * COARSE_BUDGET_SHARE) as usize)
                .min(options.iteration_budget() - used)
        };
        let (x, iterations, done) = contained_descent(
            &mut levels[k],
            &grid,
            vehicle,
            &z0,
            budget,
            bounds,
            rec,
            lap_of,
        );
        used += iterations;
        converged = done;
        line = (k, x);
    }
    let mut space = levels.pop().expect("the final level");
    // A best line from a coarse level, carried into the final space.
    if let Some(best) = rec.best.as_mut() {
        if best.2.len() != space.dim() {
            let coarse = levels
                .iter()
                .find(|l| l.dim() == best.2.len())
                .expect("the best line's level");
            best.2 = space.fit(&final_grid, &coarse.offsets_at(&best.2, &final_grid.s));
            if bounds == Bounds::Tightened {
                let check = space.grid(CONTAIN_SAMPLES_PER_CONTROL * space.dim());
                best.2 = contain(&mut space, &check, &best.2);
            }
        }
    }
    // The polish: the same control values, the line sampled twice as
    // densely. The coarser grid is optimistic where the line bends fast
    // (hairpins), and a descent on it exploits that; on the denser grid the
    // lap times are within 0.03-0.2 % of a 4x finer grid's on the circuits
    // (0.2-0.8 % on the coarser one), and the best line is the best of this
    // level (its times do not compare with the coarser grid's).
    if !rec.cancelled && polish > 0 {
        if let Some(coarse_best) = rec.best.clone() {
            let grid = space.grid(POLISH_SAMPLES_PER_CONTROL * space.dim());
            let lap0 = lap_of(&coarse_best.2, &grid);
            rec.start_level(lap0, lap_of(&coarse_best.2, &space.grid(reference)));
            let go_on = rec.record(&coarse_best.2, lap0, None);
            if go_on {
                let (_, _, done) = contained_descent(
                    &mut space,
                    &grid,
                    vehicle,
                    &coarse_best.2,
                    polish,
                    bounds,
                    rec,
                    lap_of,
                );
                converged = done;
            }
            if rec.best.is_none() {
                // No line could be timed on the denser grid: keep the coarse one.
                rec.best = Some(coarse_best);
            }
        }
    }
    Ok((converged, space))
}

/// Points of the grid the best lap shown during a run is expressed on: the
/// first grid [`finish`] times the best line on (4x the final level's
/// samples, at least `fine_points`), so that the last best shown is close to
/// the run's reported lap time.
fn reference_points(space: &OffsetSpace, options: &OptimizeOptions) -> usize {
    (4 * SAMPLES_PER_CONTROL * space.dim()).max(options.fine_points)
}

/// Collects the iterations of a run and passes new ones to the observer.
pub(super) struct Recorder<'a> {
    pub(super) history: Vec<Evaluation>,
    /// Index of the first evaluation recorded here in the whole run.
    base: usize,
    best: Option<(usize, f64, Vec<f64>)>,
    pub(super) cancelled: bool,
    start: Instant,
    /// Evaluations an interrupted run stored: not sent again.
    replay: usize,
    observer: &'a mut dyn FnMut(&Evaluation),
    cancel: &'a AtomicBool,
    /// What the current grid's lap times are short of the reference
    /// grid's (the finish's), measured on the level's first line: added to
    /// the best lap shown, so that levels on different grids show times on
    /// one scale.
    shift: f64,
    /// The best lap shown so far (s): never rises.
    shown: Option<f64>,
}

impl Recorder<'_> {
    /// A recorder of a run whose first evaluation is `base` of the whole run.
    fn new<'a>(
        base: usize,
        start: Instant,
        replay: usize,
        observer: &'a mut dyn FnMut(&Evaluation),
        cancel: &'a AtomicBool,
    ) -> Recorder<'a> {
        Recorder {
            history: Vec::new(),
            base,
            best: None,
            cancelled: false,
            start,
            replay,
            observer,
            cancel,
            shift: 0.0,
            shown: None,
        }
    }

    /// A new grid or frame starts: its lap times compare only among
    /// themselves (the best is reset), and the line it starts from timed
    /// on it (`lap`) and on the reference grid (`reference`) gives the
    /// shift of the best lap shown.
    pub(super) fn start_level(&mut self, lap: Option<f64>, reference: Option<f64>) {
        self.best = None;
        if let (Some(l), Some(r)) = (lap, reference) {
            self.shift = r - l;
        }
    }

    /// The run's result on `space` (where its best line lives), `converged`
    /// saying whether the last descent ended within its budget.
    fn finish(
        self,
        track: &Track,
        vehicle: &Vehicle,
        options: &OptimizeOptions,
        space: &OffsetSpace,
        converged: bool,
    ) -> Result<OptimizeResult, OptimizeError> {
        let stop_reason = if self.cancelled {
            StopReason::Cancelled
        } else if converged {
            StopReason::Converged
        } else {
            StopReason::Budget
        };
        let points = SAMPLES_PER_CONTROL * space.dim();
        finish(
            track,
            vehicle,
            options,
            space,
            self.history,
            self.best,
            stop_reason,
            self.start,
            points,
        )
    }

    /// Records an iteration; returns whether to go on.
    pub(super) fn record(&mut self, z: &[f64], lap: Option<f64>, value: Option<f64>) -> bool {
        let index = self.base + self.history.len();
        if let Some(t) = lap {
            if self.best.as_ref().is_none_or(|b| t < b.1) {
                self.best = Some((index, t, z.to_vec()));
            }
            let shown = t + self.shift;
            if self.shown.is_none_or(|b| shown < b) {
                self.shown = Some(shown);
            }
        }
        let e = Evaluation {
            index,
            w: Vec::new(),
            lap_time_s: lap,
            status: if lap.is_some() {
                EvalStatus::Ok
            } else {
                EvalStatus::Failed
            },
            solver_status: None,
            excursion_m: 0.0,
            min_edge_distance_m: None,
            best_lap_time_s: self.shown,
            acquisition_value: value,
            wall_time_s: self.start.elapsed().as_secs_f64(),
            message: None,
            resume: None,
            run: None,
        };
        if index >= self.replay {
            (self.observer)(&e);
        }
        self.history.push(e);
        if self.cancel.load(Ordering::Relaxed) {
            self.cancelled = true;
            return false;
        }
        true
    }
}

/// The result of a run: the best line at `points` and at 4x the points,
/// with its edge distance checked independently at 10x.
#[allow(clippy::too_many_arguments)]
fn finish(
    track: &Track,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    space: &OffsetSpace,
    history: Vec<Evaluation>,
    best: Option<(usize, f64, Vec<f64>)>,
    stop_reason: StopReason,
    start: Instant,
    points: usize,
) -> Result<OptimizeResult, OptimizeError> {
    let Some((best_index, lap_time_s, z)) = best else {
        return Err(if stop_reason == StopReason::Cancelled {
            OptimizeError::Cancelled
        } else {
            OptimizeError::NoFeasibleLine(history.len())
        });
    };
    // The reported resolution: 4x the optimised points (or fine_points), and
    // 4x more while the lap time on a grid 4x finer still differs by more
    // than the tolerance.
    let solve = |n: usize| -> Result<(Vec<Point>, SpeedProfile), OptimizeError> {
        let path = space.grid(n).path(&z);
        let profile = min_lap_time(&path, vehicle, options.lap_mode())
            .map_err(|e| OptimizeError::Method(format!("the fine re-evaluation failed: {e}")))?;
        Ok((path, profile))
    };
    let mut fine_points = (4 * points).max(options.fine_points);
    let (mut fine_path, mut fine) = solve(fine_points)?;
    let mut check = None;
    while 4 * fine_points <= MAX_CHECK_POINTS {
        let (path, profile) = solve(4 * fine_points)?;
        let converged = profile.status.is_optimal()
            && (fine.lap_time_s - profile.lap_time_s).abs()
                <= RESOLUTION_TOLERANCE * profile.lap_time_s;
        if converged || 16 * fine_points > MAX_CHECK_POINTS {
            check = profile.status.is_optimal().then_some(profile.lap_time_s);
            break;
        }
        fine_points *= 4;
        (fine_path, fine) = (path, profile);
    }
    // In the frame the edge distance is exact: the room beside d(s) at 10x
    // the returned points (the tests and the circuits benchmark check it
    // again by brute force against the edges of the track file).
    let verify = space.grid(VERIFY_REFINE * fine_points);
    let frame = space.frame();
    let (mut worst, mut min_d) = (0, f64::INFINITY);
    for (i, (d, s)) in verify.offsets(&z).iter().zip(&verify.s).enumerate() {
        let (wl, wr) = frame.widths(*s);
        let room = (wl - d).min(wr + d);
        if room < min_d {
            min_d = room;
            worst = i / VERIFY_REFINE;
        }
    }
    let containment = Containment {
        excursion_m: (options.margin_m - min_d).max(0.0),
        min_edge_distance_m: min_d,
        worst_point: worst,
    };
    let raceline = RacingLine::from_samples(&samples(&fine_path, options.lap_mode()), &fine);
    let center = track.center_polyline();
    let theta = center.arc_lengths().to_vec();
    let nodes = space
        .control_positions()
        .iter()
        .map(|s| {
            let s = s % track.length();
            theta.partition_point(|&t| t <= s).saturating_sub(1)
        })
        .collect();
    Ok(OptimizeResult {
        lap_time_s,
        lap_time_fine_s: fine.lap_time_s,
        lap_time_check_s: check,
        fine_status: fine.status,
        w: z,
        nodes,
        bounds: [space.lower().to_vec(), space.upper().to_vec()],
        best_index,
        raceline,
        containment,
        history,
        node_markers: Vec::new(),
        stop_reason,
        wall_time_s: start.elapsed().as_secs_f64(),
        options: options.clone(),
        search_space: SearchSpace::Offsets,
        search: None,
    })
}

/// The standing course of `track` on the frame rebased on the line `z` of
/// the flying space `flying`: from the track's start to its first node
/// (the paper's course), both on the track's center line, located in the
/// new frame.
fn standing_space_on(
    flying: &OffsetSpace,
    z: &[f64],
    track: &Track,
    options: &OptimizeOptions,
) -> Result<OffsetSpace, OptimizeError> {
    let own = flying.frame();
    rebased(flying, z, |frame| {
        let (frame, first, ends) = crate::offset::standing_course(track, &frame, own);
        OffsetSpace::on_frame_with_ends(
            frame,
            first,
            LapMode::Standing,
            options.nodes,
            options.margin_m,
            ends,
        )
    })
}

/// The space that `make` builds on the frame of `space` rebased on its line
/// `z`, sampled at the first of [`REBASE_SAMPLES_PER_CONTROL`] whose space,
/// and every coarse level on it, has room everywhere.
fn rebased(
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

/// Descent iterations of `auto` on a standing start by default, after the
/// paper's search, at least: the default budget is
/// [`STANDING_DESCENT_POINT_SOLVES`] path points of Algorithm 1 over the
/// iterations, between this and [`STANDING_POLISH_MAX_ITERATIONS`]
/// ([`standing_descent_iterations`]).
pub const STANDING_POLISH_ITERATIONS: usize = 250;

/// Descent iterations of `auto` on a standing start by default, at most.
pub const STANDING_POLISH_MAX_ITERATIONS: usize = 800;

/// The default descent budget of `auto` on a standing start in path points
/// solved (iterations times the descent's points): a descent iteration
/// costs about its Algorithm 1 solve, linear in the points, so that a track
/// with few control values gets more iterations in the same time (ETHZ's
/// 816 points 250 iterations, ETHZMobil's 632 points 322, UCB's 272
/// points 750).
pub const STANDING_DESCENT_POINT_SOLVES: usize = 204_000;

/// The default descent iterations of `auto` on a standing start for a
/// descent on `points` path points.
pub fn standing_descent_iterations(points: usize) -> usize {
    (STANDING_DESCENT_POINT_SOLVES / points.max(1))
        .clamp(STANDING_POLISH_ITERATIONS, STANDING_POLISH_MAX_ITERATIONS)
}

/// `auto` on a standing start: the paper's Bayesian optimisation (its
/// nodes and budget), then minimum time on offset lines from its best line
/// (carried into the track's frame), coarse to fine as on a flying lap; the
/// run's line is the faster of the two at the check resolution. Where the
/// paper's search finds no line on the track (full-size circuits, whose
/// nodes a cubic spline cannot follow), the descent starts from the
/// minimum-curvature line instead. The evaluations are the search's, then
/// the descent's, in one history.
pub(super) fn run_standing_auto(
    track: &Track,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    strategy: &dyn AcquisitionStrategy,
    observer: &mut dyn FnMut(&Evaluation),
    cancel: &AtomicBool,
    replay: &[Evaluation],
) -> Result<OptimizeResult, OptimizeError> {
    options.validate()?;
    vehicle.validate()?;
    let start = Instant::now();
    let bo_options = OptimizeOptions {
        method: Method::Bo,
        iterations: Some(super::BO_ITERATIONS),
        nodes: None,
        lap: Some(LapMode::Standing),
        ..options.clone()
    };
    // The search's evaluations: those it replays (the stored evaluations
    // with node offsets) and those it sends.
    let mut searched = replay.iter().filter(|e| !e.w.is_empty()).count();
    let bo = super::search::optimize_with(
        track,
        vehicle,
        &bo_options,
        strategy,
        &mut |e| {
            searched = searched.max(e.index + 1);
            observer(e)
        },
        cancel,
        replay,
    );
    let bo = match bo {
        Ok(r) => Some(r),
        Err(OptimizeError::Cancelled) => return Err(OptimizeError::Cancelled),
        // No line of the paper's construction on this track: the descent
        // alone.
        Err(_) => None,
    };
    if let Some(r) = &bo {
        searched = r.history.len();
    }
    if let Some(r) = bo
        .as_ref()
        .filter(|r| r.stop_reason == StopReason::Cancelled)
    {
        return Ok(OptimizeResult {
            options: options.clone(),
            ..r.clone()
        });
    }
    let lap_of = |z: &[f64], g: &OffsetGrid| lap_on(g, z, vehicle, LapMode::Standing);
    // The frame of the descent: rebased on the (flying) minimum-curvature
    // line, as `auto` on a flying lap does. On the track's own frame the
    // paper's tracks' lines cut their tight corners near the reference's
    // center of curvature, where offsets fold (ETHZMobil: the search's line
    // at 4.455 s is 6.5 s once its offsets are taken into the bounds).
    let flying = OffsetSpace::new(track, LapMode::Flying, options.nodes, options.margin_m)?;
    let flying_grid = flying.grid(SAMPLES_PER_CONTROL * flying.dim());
    let mut rec = Recorder::new(searched, start, replay.len(), observer, cancel);
    let zero = vec![0.0; flying.dim()];
    let mut curv = zero.clone();
    if rec.record(&zero, lap_of(&zero, &flying_grid), None) {
        curv = mincurv::min_curvature(
            &flying,
            &flying_grid,
            &zero,
            MINCURV_ITERATIONS,
            &mut |_, zi, f| rec.record(zi, lap_of(zi, &flying_grid), Some(f)),
        )
        .map_err(OptimizeError::Method)?;
    }
    // (Where the frame leaves no room, e.g. a margin the minimum-curvature
    // line already touches, the search's line stands.)
    let space = match (rec.cancelled, bo.is_some()) {
        (true, _) => None,
        (false, true) => standing_space_on(&flying, &curv, track, options).ok(),
        (false, false) => Some(standing_space_on(&flying, &curv, track, options)?),
    };
    let mut converged = true;
    let mut descended = None;
    let mut search = None;
    // The descent's budget: `iterations`, or by default the iterations
    // that solve STANDING_DESCENT_POINT_SOLVES path points.
    let mut descent_options = options.clone();
    if let Some(space) = &space {
        let grid = space.grid(SAMPLES_PER_CONTROL * space.dim());
        descent_options.iterations = Some(options.iterations.unwrap_or_else(|| {
            let n = standing_descent_iterations(grid.s.len());
            (n as f64 * options.effort.descent_scale()).round() as usize
        }));
        // Its start: the minimum-curvature line itself, or the search's
        // line carried into the frame, whichever is faster.
        let z_curv: Vec<f64> = (0..space.dim())
            .map(|m| 0.0f64.clamp(space.lower()[m], space.upper()[m]))
            .collect();
        let mut z = z_curv;
        let z_lap = lap_of(&z, &grid);
        rec.start_level(
            z_lap,
            lap_of(&z, &space.grid(reference_points(space, options))),
        );
        let mut go_on = rec.record(&z, z_lap, None);
        let mut extra = Vec::new();
        let start = |label: &str, lap| StartReport {
            label: label.to_string(),
            initial_lap_time_s: lap,
            lap_time_s: lap,
            evaluations: 1,
        };
        if let (true, Some(r)) = (go_on, &bo) {
            let line: Vec<Point> = r.raceline.points.iter().map(|p| [p.x_m, p.y_m]).collect();
            let z_bo = space.fit(&grid, &space.offsets_of_line(&line, &grid.s));
            let bo_lap = lap_of(&z_bo, &grid);
            go_on = rec.record(&z_bo, bo_lap, None);
            let bo_wins = bo_lap.is_some_and(|b| z_lap.is_none_or(|c| b < c));
            if bo_wins {
                z = z_bo.clone();
            }
            // The two starts of the descent, timed on its grid.
            search = Some(SearchReport {
                starts: vec![start("mincurv", z_lap), start("bo", bo_lap)],
                winner: if bo_wins { "bo" } else { "mincurv" }.to_string(),
                controls: space.dim(),
                points: grid.len(),
            });
            extra.push(("bo".to_string(), z_bo));
        }
        if go_on {
            let first = space.clamp(&vec![0.0; space.dim()]);
            if let Some((report, zw)) = explore_starts(
                space,
                vehicle,
                options,
                ("mincurv", first),
                extra,
                &mut rec,
                &lap_of,
            )? {
                search = Some(report);
                z = zw;
            }
            go_on = !rec.cancelled;
        }
        if go_on {
            let (done, level) = coarse_to_fine(
                space,
                vehicle,
                &descent_options,
                &z,
                &mut rec,
                &lap_of,
                Bounds::Tightened,
            )?;
            converged = done;
            descended = Some(level);
        }
    }
    let space = descended.or(space);
    let Some(space) = space else {
        // No descent (cancelled before it, or no frame): the search's line.
        let mut bo = bo.ok_or(OptimizeError::Cancelled)?;
        if rec.cancelled {
            bo.stop_reason = StopReason::Cancelled;
        }
        bo.history.extend(rec.history);
        bo.options = options.clone();
        return Ok(bo);
    };
    // The run reports the descent's budget it used.
    let descent = rec
        .finish(track, vehicle, &descent_options, &space, converged)
        .map(|r| OptimizeResult { search, ..r });
    let Some(mut bo) = bo else {
        return descent;
    };
    let mut descent = match descent {
        Ok(d) => d,
        Err(OptimizeError::Cancelled | OptimizeError::NoFeasibleLine(_)) => {
            return Ok(OptimizeResult {
                options: descent_options,
                ..bo
            })
        }
        Err(e) => return Err(e),
    };
    // Both lines timed where their lap times have converged.
    let converged_lap = |r: &OptimizeResult| r.lap_time_check_s.unwrap_or(r.lap_time_fine_s);
    let mut history = std::mem::take(&mut bo.history);
    history.append(&mut descent.history);
    let stop_reason = descent.stop_reason;
    let search = descent.search.clone();
    let line = if converged_lap(&descent) < converged_lap(&bo) {
        descent
    } else {
        OptimizeResult { stop_reason, ..bo }
    };
    Ok(OptimizeResult {
        history,
        wall_time_s: start.elapsed().as_secs_f64(),
        options: descent_options,
        search,
        ..line
    })
}

/// The paper's search (Algorithm 2, its budget and acquisition) on offset
/// lines, for a track where the node construction has no line on the track
/// (a full-size circuit): `nodes` coordinates (by default one per 0.6 rad
/// of turning, at least [`BO_OFFSET_MIN_CONTROLS`]) spread by a coarse
/// cubic B-spline over the control values of the minimum-curvature line's
/// offset space ([`OffsetProblem`]), each within
/// [`super::search::OFFSET_SEARCH_REACH_WIDTHS`] track widths. The first
/// evaluation is the minimum-curvature line itself (on the track), so the
/// search always has a line and returns one at least as fast on its grid;
/// the edge distance is the search's constraint as in the paper's space.
/// The minimum-curvature QPs are not evaluations: the history is the
/// search's alone (a resumed run computes them again, deterministically).
/// The result's `w` are the line's control values in that space.
pub(super) fn run_bo_on_offsets(
    track: &Track,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    strategy: &dyn AcquisitionStrategy,
    observer: &mut dyn FnMut(&Evaluation),
    cancel: &AtomicBool,
    replay: &[Evaluation],
) -> Result<OptimizeResult, OptimizeError> {
    let start = Instant::now();
    let flying = OffsetSpace::new(track, LapMode::Flying, None, options.margin_m)?;
    let go_on = |_: &[f64], _: f64| !cancel.load(Ordering::Relaxed);
    let controls = options
        .nodes
        .unwrap_or_else(|| crate::candidate::default_node_count(track).max(BO_OFFSET_MIN_CONTROLS));
    // The reference: on a flying lap `mincurv`'s line in its space, on a
    // standing start the minimum-curvature line of the track's offset lines
    // carried into the standing course's frame (as `auto`'s).
    let (space, reference) = match options.lap_mode() {
        LapMode::Flying => {
            flying_min_curvature(&flying, options, cancel, &mut |_, _| go_on(&[], 0.0))?
        }
        LapMode::Standing => {
            let grid = flying.grid(SAMPLES_PER_CONTROL * flying.dim());
            let zero = vec![0.0; flying.dim()];
            let curv = mincurv::min_curvature(
                &flying,
                &grid,
                &zero,
                MINCURV_ITERATIONS,
                &mut |_, z, f| go_on(z, f),
            )
            .map_err(OptimizeError::Method)?;
            let space = standing_space_on(&flying, &curv, track, options)?;
            let z = space.clamp(&vec![0.0; space.dim()]);
            (space, z)
        }
    };
    let points = SAMPLES_PER_CONTROL * space.dim();
    let problem = OffsetProblem::new(
        vehicle,
        space,
        reference,
        controls,
        points,
        VERIFY_REFINE * points,
    );
    let SearchRecord {
        history,
        best,
        stop_reason,
        ..
    } = super::search::search_with(&problem, options, strategy, observer, cancel, replay);
    let best = best.map(|(i, t)| (i, t, problem.controls(&history[i].w)));
    let markers = super::search::node_markers(&history, options.initial);
    let result = finish(
        track,
        vehicle,
        options,
        problem.space(),
        history,
        best,
        stop_reason,
        start,
        points,
    )?;
    Ok(OptimizeResult {
        node_markers: markers,
        ..result
    })
}

/// Fewest control values of `bo` on offset lines.
pub const BO_OFFSET_MIN_CONTROLS: usize = 12;
