//! The coarse-to-fine descent: levels of fewer control values, each
//! started from the last one's line, then a polish on denser samples.

use super::budget::COARSE_LEVELS;
use super::contain::contain;
use super::contain::contained_descent;
use super::contain::Bounds;
use super::contain::CONTAIN_SAMPLES_PER_CONTROL;
use super::joint::joint_polish;
use super::record::reference_points;
use super::record::Recorder;
use super::sampling::SAMPLES_PER_CONTROL;
use crate::optimize::error::OptimizeError;
use crate::optimize::options::{Effort, OptimizeOptions};

use crate::laptime::{min_lap_time_with_gradient, LapMode, SolverSettings};
use crate::offset::{OffsetGrid, OffsetSpace};
use crate::vehicle::Vehicle;
/// Fewest control values of a coarse level.
pub(super) const COARSEST_CONTROLS: usize = 24;
/// Share of the iteration budget that each coarse level may use.
pub(super) const COARSE_BUDGET_SHARE: f64 = 0.25;
/// Share of the iteration budget of the polish on the denser grid, taken
/// from the final level's. Measured on the six circuits (`cargo bench
/// --bench circuits`, ours / TUM at 4M points): without a polish mean
/// 0.9944, Hockenheim 1.0022; a third (150 of 450) 0.9929; a half 0.9925,
/// every circuit faster than TUM's line.
pub(super) const POLISH_BUDGET_SHARE: f64 = 0.5;
/// Samples of the joint polish per sample of the polish.
const JOINT_SAMPLES_SCALE: usize = 2;
/// Path samples per control value of the polish (twice the descent's).
pub const POLISH_SAMPLES_PER_CONTROL: usize = 2 * SAMPLES_PER_CONTROL;

/// The levels of the coarse-to-fine descent on `space`: the same frame
/// with a half, a quarter, ... of the control values (down to
/// [`COARSEST_CONTROLS`]), coarsest first, then `space` itself.
pub(crate) fn levels_of(
    space: &OffsetSpace,
) -> Result<Vec<OffsetSpace>, crate::offset::OffsetError> {
    let mut counts = vec![space.dim()];
    while counts.len() <= COARSE_LEVELS && counts[counts.len() - 1] / 2 >= COARSEST_CONTROLS {
        counts.push(counts[counts.len() - 1] / 2);
    }
    let mut levels = Vec::new();
    for &c in counts.iter().skip(1).rev() {
        levels.push(level_with(space, c)?);
    }
    levels.push(space.clone());
    Ok(levels)
}

/// The space on `space`'s frame, course and ends with `controls` control
/// values.
fn level_with(
    space: &OffsetSpace,
    controls: usize,
) -> Result<OffsetSpace, crate::offset::OffsetError> {
    let course_extra = space.course_m() - space.frame().length();
    let first_node =
        (space.mode() == LapMode::Standing && course_extra > 0.0).then_some(course_extra);
    OffsetSpace::on_frame_with_ends(
        space.frame().clone(),
        first_node,
        space.mode(),
        Some(controls),
        space.margin_m(),
        space.ends(),
    )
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
pub(super) fn coarse_to_fine(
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
    match bounds {
        Bounds::Hull => {}
        Bounds::Tightened => levels = levels.iter().map(OffsetSpace::relaxed).collect(),
        Bounds::Room => levels = levels.iter().map(OffsetSpace::loosened).collect(),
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
            if bounds != Bounds::Hull {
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
    // At `--effort normal` and `high` half the polish's budget is the finer
    // polish's ([`fine_polish`]; `low` keeps the whole polish).
    let fine_share = if options.effort != Effort::Low {
        polish / 2
    } else {
        0
    };
    if !rec.cancelled && polish > 0 {
        if let Some(coarse_best) = rec.best.clone() {
            let grid = space.grid(POLISH_SAMPLES_PER_CONTROL * space.dim());
            let lap0 = lap_of(&coarse_best.2, &grid);
            rec.start_level(lap0, lap_of(&coarse_best.2, &space.grid(reference)));
            let go_on = rec.record(&coarse_best.2, lap0, None);
            if go_on {
                let (_, iterations, done) = contained_descent(
                    &mut space,
                    &grid,
                    vehicle,
                    &coarse_best.2,
                    polish - fine_share,
                    bounds,
                    rec,
                    lap_of,
                );
                used += iterations;
                converged = done;
            }
            if rec.best.is_none() {
                // No line could be timed on the denser grid: keep the coarse one.
                rec.best = Some(coarse_best);
            }
        }
    }
    // The finer polish: the budget the descents left (the finer polish's
    // share and what the others did not use).
    let fine_budget = options.iteration_budget().saturating_sub(used);
    if fine_share > 0 && !rec.cancelled && fine_budget > 0 {
        if let Some(fine) = fine_polish(&space, vehicle, options, fine_budget, rec, lap_of)? {
            let points = JOINT_SAMPLES_SCALE * POLISH_SAMPLES_PER_CONTROL * space.dim();
            return Ok((
                converged,
                joint_polish(fine, points, vehicle, options, rec, lap_of),
            ));
        }
    }
    let points = JOINT_SAMPLES_SCALE * POLISH_SAMPLES_PER_CONTROL * space.dim();
    let space = if options.effort != Effort::Low {
        joint_polish(space, points, vehicle, options, rec, lap_of)
    } else {
        space
    };
    Ok((converged, space))
}

/// The last polish (`--effort normal` and `high`): the best line carried
/// into twice the control values on the same frame, on loose bounds
/// ([`OffsetSpace::loosened`]: a control value may pass the room at its
/// own peak) with the line's excursion out of the room at the check
/// samples penalised and the bounds tightened where it still leaves it
/// ([`Bounds::Room`], also on a flying lap), so that the line can reach the
/// edges at the apexes that the hull bounds of wide B-splines keep it off;
/// `budget` iterations (what the run's budget has left) on the same
/// samples as the polish, so each costs what a polish iteration does. Its
/// line is the run's (the finer space returned) only where it is faster
/// than the polished line at the reference resolution; otherwise `rec`
/// keeps the polished line and None is returned. Measured with `raceline
/// optimize` at the defaults (s at the check resolution), before -> with
/// it: UCB standing 4.2299 -> 4.2128, ETHZ 6.4908 -> 6.4792, ETHZMobil
/// 4.3311 -> 4.3057, Norisring (flying, 1250 kg, margin 0.6) 58.5111 ->
/// 58.4897; with the peak bounds ([`OffsetSpace::relaxed`], no penalty)
/// instead 4.2129, 6.4792, 4.3073, 58.4904.
fn fine_polish(
    space: &OffsetSpace,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    budget: usize,
    rec: &mut Recorder,
    lap_of: &dyn Fn(&[f64], &OffsetGrid) -> Option<f64>,
) -> Result<Option<OffsetSpace>, OptimizeError> {
    let Some(polished) = rec.best.clone() else {
        return Ok(None);
    };
    let reference = reference_points(space, options);
    let Some(before) = lap_of(&polished.2, &space.grid(reference)) else {
        return Ok(None);
    };
    // Twice the control values, at most as many as a space takes (a long
    // circuit's polish may have more than half of them already).
    let dim = (2 * space.dim()).min(crate::offset::MAX_CONTROLS);
    if dim <= space.dim() {
        return Ok(None);
    }
    let mut fine = if 2 * space.dim() > crate::offset::MAX_CONTROLS {
        // Where twice the control values would pass the most a space
        // takes, the knot spans whose samples carry the largest lap-time
        // gradient are split, as many as the cap leaves (knot insertion:
        // the polished line is carried over exactly, which the fit into a
        // uniform space of other than twice the values does not do).
        let polish_grid = space.grid(POLISH_SAMPLES_PER_CONTROL * space.dim());
        let weight = gradient_weight(space, &polish_grid, vehicle, &polished.2);
        space
            .split_where(&polish_grid, &weight, dim - space.dim())?
            .loosened()
    } else {
        level_with(space, dim)?.loosened()
    };
    let grid = fine.grid(POLISH_SAMPLES_PER_CONTROL * space.dim());
    let check = fine.grid(CONTAIN_SAMPLES_PER_CONTROL * fine.dim());
    let z0 = fine.fit(&grid, &space.offsets_at(&polished.2, &grid.s));
    let z0 = contain(&mut fine, &check, &z0);
    let lap0 = lap_of(&z0, &grid);
    rec.start_level(lap0, lap_of(&z0, &fine.grid(reference)));
    if rec.record(&z0, lap0, None) {
        contained_descent(
            &mut fine,
            &grid,
            vehicle,
            &z0,
            budget,
            Bounds::Room,
            rec,
            lap_of,
        );
    }
    let after = rec
        .best
        .as_ref()
        .filter(|b| b.2.len() == fine.dim())
        .and_then(|b| lap_of(&b.2, &fine.grid(reference)));
    if after.is_some_and(|a| a < before) {
        return Ok(Some(fine));
    }
    rec.best = Some(polished);
    Ok(None)
}

/// The size of the lap time's gradient at every sample of `grid` (a grid
/// of `space`) for its line z: |dT/dP . n|, the lap time's change per metre
/// the sample moves across the track (zero at every sample where the line
/// cannot be timed).
pub(super) fn gradient_weight(
    space: &OffsetSpace,
    grid: &OffsetGrid,
    vehicle: &Vehicle,
    z: &[f64],
) -> Vec<f64> {
    let path = grid.path(z);
    match min_lap_time_with_gradient(&path, vehicle, space.mode(), &SolverSettings::default()) {
        Ok((profile, g)) if profile.status.is_optimal() => grid.across(&g).map(f64::abs).collect(),
        _ => vec![0.0; grid.len()],
    }
}
