//! `auto` on a standing start: the paper's Bayesian optimisation, then the
//! descent on offset lines from its best line; and `bo` on offset lines.

use super::budget::standing_descent_iterations;
use super::budget::MINCURV_ITERATIONS;
use super::contain::Bounds;
use super::continuation::coarse_to_fine;
use super::mincurv;
use super::record::finish;
use super::record::reference_points;
use super::record::Recorder;
use super::sampling::lap_on;
use super::sampling::SAMPLES_PER_CONTROL;
use super::sampling::VERIFY_REFINE;
use super::starts::explore_starts;
use super::starts::flying_min_curvature;
use super::starts::rebased;
use crate::optimize::bayesopt::acquisition::AcquisitionStrategy;
use crate::optimize::bayesopt::search::{optimize_nodes, Evaluator};
use crate::optimize::bayesopt::search::{OffsetProblem, SearchRecord};
use crate::optimize::error::OptimizeError;
use crate::optimize::method::Method;
use crate::optimize::options::{OptimizeOptions, BO_ITERATIONS};
use crate::optimize::result::{Evaluation, OptimizeResult, StopReason};
use crate::optimize::result::{SearchReport, StartReport};

use crate::geometry::Point;
use crate::laptime::LapMode;
use crate::offset::{OffsetGrid, OffsetSpace};
use crate::track::Track;
use crate::vehicle::Vehicle;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
/// The standing course of `track` on the frame rebased on the line `z` of
/// the flying space `flying`: from the track's start to its first node
/// (the paper's course), both on the track's center line, located in the
/// new frame.
pub(super) fn standing_space_on(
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

/// `auto` on a standing start: the paper's Bayesian optimisation (its
/// nodes and budget), then minimum time on offset lines from its best line
/// (carried into the track's frame), coarse to fine as on a flying lap; the
/// run's line is the faster of the two at the check resolution. Where the
/// paper's search finds no line on the track (full-size circuits, whose
/// nodes a cubic spline cannot follow), the descent starts from the
/// minimum-curvature line instead. The evaluations are the search's, then
/// the descent's, in one history.
pub(crate) fn run_standing_auto(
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
        iterations: Some(BO_ITERATIONS),
        nodes: None,
        lap: Some(LapMode::Standing),
        ..options.clone()
    };
    // The search's evaluations: those it replays (the stored evaluations
    // with node offsets) and those it sends.
    let mut searched = replay.iter().filter(|e| !e.w.is_empty()).count();
    let bo = run_bo(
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
/// [`crate::optimize::bayesopt::search::OFFSET_SEARCH_REACH_WIDTHS`] track widths. The first
/// evaluation is the minimum-curvature line itself (on the track), so the
/// search always has a line and returns one at least as fast on its grid;
/// the edge distance is the search's constraint as in the paper's space.
/// The minimum-curvature QPs are not evaluations: the history is the
/// search's alone (a resumed run computes them again, deterministically).
/// The result's `w` are the line's control values in that space.
pub(crate) fn run_bo_on_offsets(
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
    } = crate::optimize::bayesopt::search::search_with(
        &problem, options, strategy, observer, cancel, replay,
    );
    let best = best.map(|(i, t)| (i, t, problem.controls(&history[i].w)));
    let markers = crate::optimize::bayesopt::search::node_markers(&history, options.initial);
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

/// `bo`: the paper's search on the track's nodes
/// ([`optimize_nodes`]), or, on a track without the paper's nodes whose
/// center candidate leaves it (a full-size circuit: 40 nodes of a cubic
/// spline cannot follow it), which has no line of the construction to
/// start from, the search on offset lines around the minimum-curvature line
/// ([`run_bo_on_offsets`]).
pub(crate) fn run_bo(
    track: &Track,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    strategy: &dyn AcquisitionStrategy,
    observer: &mut dyn FnMut(&Evaluation),
    cancel: &AtomicBool,
    replay: &[Evaluation],
) -> Result<OptimizeResult, OptimizeError> {
    let eval = Evaluator::new(track, vehicle, options)?;
    if track.nodes.is_empty() && options.containment && !eval.center_on_track() {
        return run_bo_on_offsets(track, vehicle, options, strategy, observer, cancel, replay);
    }
    optimize_nodes(&eval, options, strategy, observer, cancel, replay)
}
