//! The iterations of a run passed to the observer, and the run's result:
//! the best line timed at the check resolution, its edge distance checked.

use super::sampling::samples;
use super::sampling::SAMPLES_PER_CONTROL;
use super::sampling::VERIFY_REFINE;
use crate::optimize::error::OptimizeError;
use crate::optimize::line::RacingLine;
use crate::optimize::options::OptimizeOptions;
use crate::optimize::result::{
    EvalStatus, Evaluation, OptimizeResult, SearchSpace, StopReason, MAX_CHECK_POINTS,
    RESOLUTION_TOLERANCE,
};

use crate::geometry::Point;
use crate::laptime::{min_lap_time, SpeedProfile};
use crate::offset::OffsetSpace;
use crate::track::Containment;
use crate::track::Track;
use crate::vehicle::Vehicle;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
/// Points of the grid the best lap shown during a run is expressed on: the
/// first grid [`finish`] times the best line on (4x the final level's
/// samples, at least `fine_points`), so that the last best shown is close to
/// the run's reported lap time.
pub(super) fn reference_points(space: &OffsetSpace, options: &OptimizeOptions) -> usize {
    (4 * SAMPLES_PER_CONTROL * space.dim()).max(options.fine_points)
}

/// Collects the iterations of a run and passes new ones to the observer.
pub(crate) struct Recorder<'a> {
    pub(crate) history: Vec<Evaluation>,
    /// Index of the first evaluation recorded here in the whole run.
    pub(super) base: usize,
    pub(super) best: Option<(usize, f64, Vec<f64>)>,
    pub(crate) cancelled: bool,
    pub(super) start: Instant,
    /// Evaluations an interrupted run stored: not sent again.
    pub(super) replay: usize,
    pub(super) observer: &'a mut dyn FnMut(&Evaluation),
    pub(super) cancel: &'a AtomicBool,
    /// What the current grid's lap times are short of the reference
    /// grid's (the finish's), measured on the level's first line: added to
    /// the best lap shown, so that levels on different grids show times on
    /// one scale.
    pub(super) shift: f64,
    /// The best lap shown so far (s): never rises.
    pub(super) shown: Option<f64>,
    /// Control values the reported resolution is counted from, where not
    /// the final space's: the joint polish's split space reports at its
    /// parent's (the finish refines while the lap time still changes).
    pub(super) report_controls: Option<usize>,
}

impl Recorder<'_> {
    /// A recorder of a run whose first evaluation is `base` of the whole run.
    pub(super) fn new<'a>(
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
            report_controls: None,
        }
    }

    /// A new grid or frame starts: its lap times compare only among
    /// themselves (the best is reset), and the line it starts from timed
    /// on it (`lap`) and on the reference grid (`reference`) gives the
    /// shift of the best lap shown.
    pub(crate) fn start_level(&mut self, lap: Option<f64>, reference: Option<f64>) {
        self.best = None;
        if let (Some(l), Some(r)) = (lap, reference) {
            self.shift = r - l;
        }
    }

    /// The run's result on `space` (where its best line lives), `converged`
    /// saying whether the last descent ended within its budget.
    pub(super) fn finish(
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
        let points = SAMPLES_PER_CONTROL * self.report_controls.unwrap_or(space.dim());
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
    pub(crate) fn record(&mut self, z: &[f64], lap: Option<f64>, value: Option<f64>) -> bool {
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
pub(super) fn finish(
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
