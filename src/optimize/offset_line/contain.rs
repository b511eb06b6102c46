//! Keeping a descent's line inside the room: bounds tightened where the
//! line leaves it, and the convex-hull bounds as the last resort.

use super::budget::TIGHTEN_ROUNDS;
use super::mintime;
use super::record::Recorder;
use super::sampling::SAMPLES_PER_CONTROL;
use super::sampling::VERIFY_REFINE;

use crate::offset::{OffsetGrid, OffsetSpace};
use crate::vehicle::Vehicle;
/// How much closer than the margin the brute-force check of the
/// minimum-curvature line may find it (m): the interpolation of the edges
/// between the file's points (tests/offset_methods.rs uses 0.1 m).
pub(super) const MINCURV_EDGE_SLACK_M: f64 = 0.05;

/// How the descents bound the control values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Bounds {
    /// The convex-hull bounds of the space: every line inside.
    Hull,
    /// Each level relaxed ([`OffsetSpace::relaxed`]), its bounds tightened
    /// after every descent where the best line leaves the room
    /// ([`contained_descent`]).
    Tightened,
    /// Each level loosened ([`OffsetSpace::loosened`]), the line's
    /// excursion out of the room at the check samples penalised in the
    /// objective ([`mintime::RoomPenalty`], weight
    /// [`ROOM_PENALTY_WEIGHT`]) and the bounds tightened after every
    /// descent as for [`Bounds::Tightened`]: the line's offsets, not the
    /// control values, held to the room.
    Room,
}

/// Weight of the penalty on the line's excursion out of the room in a
/// descent on [`Bounds::Room`] ([`mintime::RoomPenalty::new`]: a line 1 %
/// of the mean track width outside at every sample costs 5 lap times, so
/// the descent's lines leave the room by little, which the tightening then
/// takes back). Measured with
/// `raceline optimize` (the finer polish on loose bounds, s at the check
/// resolution): 1e5 UCB 4.2128, 1e6 4.2128; on the main descent too, 1e3
/// UCB 4.2300, 1e5 4.2274.
pub(super) const ROOM_PENALTY_WEIGHT: f64 = 1e5;

/// Iterations a descent keeps, at most, for the descents after its
/// bounds are tightened.
pub(super) const TIGHTEN_RESERVE: usize = 25;
/// Samples per control value at which a descent's line is checked
/// against the room (those of the returned line's edge check).
pub(super) const CONTAIN_SAMPLES_PER_CONTROL: usize = VERIFY_REFINE * 4 * SAMPLES_PER_CONTROL;
/// Tightenings by which [`contain`] brings a line inside before it takes
/// the convex-hull bounds.
pub(super) const CONTAIN_PASSES: usize = 8;

/// The line z on `level` brought inside the room at the check samples:
/// the bounds tightened where it is outside and z clamped into them, a few
/// times, then (where it is still outside) the convex-hull bounds, under
/// which it cannot leave the room.
pub(super) fn contain(level: &mut OffsetSpace, check: &OffsetGrid, z: &[f64]) -> Vec<f64> {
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
pub(super) fn contained_descent(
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
    let check =
        (bounds != Bounds::Hull).then(|| level.grid(CONTAIN_SAMPLES_PER_CONTROL * level.dim()));
    let penalty = match (&check, bounds) {
        (Some(c), Bounds::Room) => lap_of(z0, grid)
            .map(|t| mintime::RoomPenalty::new(level, c.clone(), t, ROOM_PENALTY_WEIGHT)),
        _ => None,
    };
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
        let descent = mintime::min_time_penalised(
            level,
            grid,
            vehicle,
            &z,
            share,
            penalty.as_ref(),
            // (With a penalty, the lap time plus it: the same inside the
            // room, and a line outside is no result after the check below.)
            &mut |_, zi, t| rec.record(zi, Some(t), None),
        );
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
