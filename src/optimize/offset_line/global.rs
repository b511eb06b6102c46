//! The global layer over the descent of `auto`: several starting lines,
//! each descended briefly on the coarsest level of the coarse-to-fine
//! descent (few control values, so a descent of a few dozen iterations
//! settles a line's long-wave shape), and the fastest of them handed to
//! the full descent. The starts are the minimum-curvature line (the
//! frame's reference), the track's center line, the shortest path, on a
//! standing start the paper's search's line, and lines perturbed from the
//! minimum-curvature line by a Latin hypercube over the coarse control
//! values (a seeded RNG: the same seed, the same starts). After them the
//! explorer: the paper's Bayesian optimisation over long-wave changes of
//! the fastest start's line, each line it tries descended for a few
//! iterations before its lap time is taken (the Gaussian process models
//! the descended lap time, so the search looks for basins, not points),
//! its best line descended as far as the starts were.
//!
//! The lap times of the starts compare among themselves (one grid); the
//! run's report ([`SearchReport`]) says how many there were, their spread
//! and which one won.
//!
//! References: A. Jain and M. Morari, "Computing the racing line using
//! Bayesian optimization", IEEE CDC 2020 (the search); M. D. McKay,
//! R. J. Beckman and W. J. Conover, "A comparison of three methods for
//! selecting values of input variables in the analysis of output from a
//! computer code", Technometrics 21(2), 1979.

use super::continuation::levels_of;
use super::mintime;
use super::record::Recorder;
use super::sampling::SAMPLES_PER_CONTROL;
use crate::geometry::Point;
use crate::laptime::LapMode;
use crate::laptime::SolveStatus;
use crate::offset::{OffsetGrid, OffsetSpace};
use crate::optimize::bayesopt::acquisition::Acquisition;
use crate::optimize::bayesopt::search::{search_with, OffsetProblem, Outcome, Problem};
use crate::optimize::bounded::minimize_box;
use crate::optimize::error::OptimizeError;
use crate::optimize::method::Method;
use crate::optimize::options::{ExplorerPlan, OptimizeOptions};
use crate::optimize::result::{SearchReport, StartReport};
use crate::vehicle::Vehicle;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::cell::RefCell;

/// The starting lines of a search on `space` (control values of `space`):
/// `first` (the frame's reference, labelled by the caller) and any others
/// the caller has (`extra`), then the center line, the shortest path and
/// `perturbed` Latin-hypercube perturbations of `first` spread over
/// `spread` of each control value's range.
pub(super) fn starts(
    space: &OffsetSpace,
    first: (String, Vec<f64>),
    extra: Vec<(String, Vec<f64>)>,
    perturbed: usize,
    spread: f64,
    seed: u64,
) -> Vec<(String, Vec<f64>)> {
    let grid = space.grid(SAMPLES_PER_CONTROL * space.dim());
    let frame = space.frame();
    let center: Vec<f64> = grid
        .s
        .iter()
        .map(|&s| {
            let (wl, wr) = frame.widths(s);
            0.5 * (wl - wr)
        })
        .collect();
    let z_center = space.fit(&grid, &center);
    let z_short = shortest_path(space, &grid, &first.1);
    let mut out = vec![first.clone()];
    out.extend(extra);
    out.push(("center".to_string(), z_center));
    out.push(("shortest".to_string(), z_short));
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ LHS_SEED_SALT);
    let n = space.dim();
    // Latin hypercube: for every control value a random permutation of
    // the strata, one stratum per start.
    let strata: Vec<Vec<usize>> = (0..n)
        .map(|_| {
            let mut p: Vec<usize> = (0..perturbed).collect();
            for i in (1..p.len()).rev() {
                p.swap(i, rng.random_range(0..=i));
            }
            p
        })
        .collect();
    for k in 0..perturbed {
        let z: Vec<f64> = strata
            .iter()
            .enumerate()
            .map(|(m, stratum)| {
                let u = (stratum[k] as f64 + rng.random::<f64>()) / perturbed as f64;
                let (lo, hi) = (space.lower()[m], space.upper()[m]);
                let z = first.1[m] + spread * (u - 0.5) * (hi - lo);
                z.clamp(lo, hi)
            })
            .collect();
        out.push((format!("lhs-{}", k + 1), z));
    }
    out
}

/// Salt of the Latin hypercube's RNG, so that its stream differs from the
/// paper's search's for the same seed.
const LHS_SEED_SALT: u64 = 0x6c68_735f_7374_6172;

/// The shortest line of `space` (its control values, from z0): the path
/// length's exact gradient pulled back to the control values, minimised
/// over the box by L-BFGS.
fn shortest_path(space: &OffsetSpace, grid: &OffsetGrid, z0: &[f64]) -> Vec<f64> {
    let closed = space.mode() == LapMode::Flying;
    let length = |z: &[f64]| {
        let p = grid.path(z);
        let (value, g) = path_length_gradient(&p, closed);
        Some((value, grid.pull_back(&g, space.dim())))
    };
    minimize_box(
        length,
        z0,
        space.lower(),
        space.upper(),
        SHORTEST_ITERATIONS,
    )
    .x
}

/// L-BFGS iterations of the shortest path (a smooth convex-like problem:
/// it settles in a few dozen).
const SHORTEST_ITERATIONS: usize = 200;

/// The length of a path (closed or open) and its gradient in the points.
fn path_length_gradient(p: &[Point], closed: bool) -> (f64, Vec<Point>) {
    let n = p.len();
    let mut g = vec![[0.0, 0.0]; n];
    let mut length = 0.0;
    let segments = if closed { n } else { n.saturating_sub(1) };
    for i in 0..segments {
        let j = (i + 1) % n;
        let (dx, dy) = (p[j][0] - p[i][0], p[j][1] - p[i][1]);
        let l = dx.hypot(dy).max(1e-12);
        length += l;
        let u = [dx / l, dy / l];
        g[j][0] += u[0];
        g[j][1] += u[1];
        g[i][0] -= u[0];
        g[i][1] -= u[1];
    }
    (length, g)
}

/// Descends every start for `iterations` on the coarsest level of the
/// coarse-to-fine descent on `space` (its convex-hull bounds: every line
/// inside), every iteration recorded in `rec`; returns the report and the
/// winner's line carried into `space`.
#[allow(clippy::too_many_arguments)]
pub(super) fn explore(
    space: &OffsetSpace,
    vehicle: &Vehicle,
    starts: &[(String, Vec<f64>)],
    iterations: usize,
    explorer: Option<(ExplorerPlan, u64)>,
    rec: &mut Recorder,
    lap_of: &dyn Fn(&[f64], &OffsetGrid) -> Option<f64>,
    reference_points: usize,
) -> Result<(SearchReport, Vec<f64>), OptimizeError> {
    let coarse = levels_of(space)?.swap_remove(0);
    let grid = coarse.grid(SAMPLES_PER_CONTROL * coarse.dim());
    let mut reports = Vec::with_capacity(starts.len());
    let mut best: Option<(usize, f64, Vec<f64>)> = None;
    for (k, (label, z)) in starts.iter().enumerate() {
        if rec.cancelled {
            break;
        }
        let z0 = coarse.fit(&grid, &space.offsets_at(z, &grid.s));
        let lap0 = lap_of(&z0, &grid);
        if k == 0 {
            // One grid for every start: the shift of the best lap shown
            // from the first.
            rec.start_level(lap0, lap_of(&z0, &coarse.grid(reference_points)));
        }
        let mut evaluations = 1;
        let mut go_on = rec.record(&z0, lap0, None);
        let (mut x, mut lap) = (z0.clone(), lap0);
        if go_on && lap0.is_some() && iterations > 0 {
            let d = mintime::min_time(&coarse, &grid, vehicle, &z0, iterations, &mut |_, zi, t| {
                evaluations += 1;
                go_on = rec.record(zi, Some(t), None);
                go_on
            });
            if d.value.is_finite() {
                (x, lap) = (d.x, Some(d.value));
            }
        }
        if let Some(t) = lap {
            if best.as_ref().is_none_or(|b| t < b.1) {
                best = Some((k, t, x));
            }
        }
        reports.push(StartReport {
            label: label.clone(),
            initial_lap_time_s: lap0,
            lap_time_s: lap,
            evaluations,
        });
    }
    let Some((k, t_best, x)) = best else {
        return Err(if rec.cancelled {
            OptimizeError::Cancelled
        } else {
            OptimizeError::NoFeasibleLine(rec.history.len())
        });
    };
    let mut winner = (starts[k].0.clone(), t_best, x);
    if let Some((plan, seed)) = explorer.filter(|_| !rec.cancelled) {
        let found = search_coarse(
            &coarse,
            &grid,
            vehicle,
            (&winner.2, winner.1),
            plan,
            seed,
            iterations,
            rec,
        );
        if let Some((report, t, x)) = found {
            reports.push(report);
            if t < winner.1 {
                winner = (EXPLORER_LABEL.to_string(), t, x);
            }
        }
    }
    let (label, _, x) = winner;
    let fine = space.grid(SAMPLES_PER_CONTROL * space.dim());
    let z = space.fit(&fine, &coarse.offsets_at(&x, &fine.s));
    Ok((
        SearchReport {
            starts: reports,
            winner: label,
            controls: coarse.dim(),
            points: grid.len(),
        },
        z,
    ))
}

/// The label of the explorer's line in the search's report.
pub const EXPLORER_LABEL: &str = "explorer";

/// A descent's iterates (line, lap time), its best line and lap time.
type Iterates = (Vec<(Vec<f64>, f64)>, Vec<f64>, Option<f64>);

/// Lines of the paper-style offset search around a reference line, each
/// descended for a few iterations: the objective of the explorer is the
/// lap time a short descent reaches from a line, so that the search looks
/// for basins, not for points.
struct DescendedLines<'a> {
    lines: OffsetProblem<'a>,
    vehicle: &'a Vehicle,
    grid: OffsetGrid,
    descent: usize,
    /// The last evaluation's descent: its iterates with their lap times,
    /// its best line and lap time (the observer records them).
    last: RefCell<Iterates>,
}

impl Problem for DescendedLines<'_> {
    fn dim(&self) -> usize {
        self.lines.dim()
    }

    fn params_of_unit(&self, x: &[f64]) -> Vec<f64> {
        self.lines.params_of_unit(x)
    }

    fn unit_of_params(&self, w: &[f64]) -> Vec<f64> {
        self.lines.unit_of_params(w)
    }

    fn evaluate(&self, w: &[f64]) -> Outcome {
        let z = self.lines.controls(w);
        let space = self.lines.space();
        let mut iterates = Vec::new();
        let d = mintime::min_time(
            space,
            &self.grid,
            self.vehicle,
            &z,
            self.descent,
            &mut |_, zi, t| {
                iterates.push((zi.to_vec(), t));
                true
            },
        );
        let lap = d.value.is_finite().then_some(d.value);
        *self.last.borrow_mut() = (iterates, d.x, lap);
        Outcome::unconstrained(lap, lap.map(|_| SolveStatus::Optimal))
    }

    /// The coarse level's convex-hull bounds hold every line inside.
    fn constrained(&self) -> bool {
        false
    }

    fn margin(&self) -> f64 {
        self.lines.margin()
    }

    fn constraint_scale(&self) -> f64 {
        self.lines.constraint_scale()
    }

    /// The reference line itself first.
    fn start(&self) -> Option<Vec<f64>> {
        self.lines.start()
    }
}

/// The explorer ([`ExplorerPlan`]): the paper's search (expected
/// improvement on a Gaussian process, [`search_with`]) over
/// `plan.coordinates` long-wave changes of the line of the coarse level
/// `coarse` in `reference` (its control values and lap time on `grid`),
/// every coordinate reaching a quarter of the mean track width either
/// side, each line descended for `plan.descent` iterations on `grid`
/// before its lap time is taken; the best descended line is descended on
/// to `iterations` in all, as the other starts were. Every descent's
/// iterations are recorded in `rec` (the report's `evaluations` counts
/// them). Returns the explorer's report, lap time and line (`None` where
/// no line was timed or the run was cancelled).
#[allow(clippy::too_many_arguments)]
fn search_coarse(
    coarse: &OffsetSpace,
    grid: &OffsetGrid,
    vehicle: &Vehicle,
    reference: (&[f64], f64),
    plan: ExplorerPlan,
    seed: u64,
    iterations: usize,
    rec: &mut Recorder,
) -> Option<(StartReport, f64, Vec<f64>)> {
    let dims = plan.coordinates.clamp(4, coarse.dim());
    let problem = DescendedLines {
        lines: OffsetProblem::new(
            vehicle,
            coarse.clone(),
            reference.0.to_vec(),
            dims,
            grid.len(),
            grid.len(),
        ),
        vehicle,
        grid: grid.clone(),
        descent: plan.descent,
        last: RefCell::new((Vec::new(), Vec::new(), None)),
    };
    let options = OptimizeOptions {
        method: Method::Bo,
        acquisition: Acquisition::Ei,
        initial: plan.initial,
        iterations: Some(plan.iterations),
        seed: seed ^ EXPLORER_SEED_SALT,
        ..OptimizeOptions::default()
    };
    let cancel = rec.cancel;
    let mut evaluations = 0;
    let mut best: Option<(f64, Vec<f64>)> = None;
    search_with(
        &problem,
        &options,
        &options.acquisition,
        &mut |_| {
            let (iterates, x, lap) = problem.last.take();
            evaluations += iterates.len();
            for (zi, t) in &iterates {
                rec.record(zi, Some(*t), None);
            }
            if let Some(t) = lap {
                if best.as_ref().is_none_or(|b| t < b.0) {
                    best = Some((t, x));
                }
            }
        },
        cancel,
        &[],
    );
    let (mut lap, mut x) = best?;
    let more = iterations.saturating_sub(plan.descent);
    if more > 0 && !rec.cancelled {
        let d = mintime::min_time(coarse, grid, vehicle, &x, more, &mut |_, zi, t| {
            evaluations += 1;
            rec.record(zi, Some(t), None)
        });
        if d.value.is_finite() && d.value < lap {
            (lap, x) = (d.value, d.x);
        }
    }
    Some((
        StartReport {
            label: EXPLORER_LABEL.to_string(),
            initial_lap_time_s: Some(reference.1),
            lap_time_s: Some(lap),
            evaluations,
        },
        lap,
        x,
    ))
}

/// Salt of the explorer's RNG, so that its stream differs from the
/// paper's search's and the Latin hypercube's for the same seed.
const EXPLORER_SEED_SALT: u64 = 0x6578_706c_6f72_6572;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::Track;

    /// A circle of radius r (m), counter-clockwise, half-width w each side.
    fn circle(r: f64, w: f64) -> Track {
        let n = 120;
        let pts: Vec<String> = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                format!("[{}, {}]", r * a.cos(), r * a.sin())
            })
            .collect();
        let widths = vec![format!("[{w}, {w}]"); n];
        Track::from_json_str(&format!(
            r#"{{"name": "circle", "center_line": [{}], "widths": [{}]}}"#,
            pts.join(","),
            widths.join(",")
        ))
        .unwrap()
    }

    #[test]
    fn on_a_circle_the_shortest_start_is_the_inner_edge_and_the_center_start_the_center() {
        let (r, w, margin) = (30.0, 4.0, 0.5);
        let space = OffsetSpace::new(&circle(r, w), LapMode::Flying, None, margin).unwrap();
        let zero = vec![0.0; space.dim()];
        let list = starts(&space, ("mincurv".into(), zero), vec![], 3, 0.5, 7);
        let labels: Vec<&str> = list.iter().map(|s| s.0.as_str()).collect();
        assert_eq!(
            labels,
            ["mincurv", "center", "shortest", "lhs-1", "lhs-2", "lhs-3"]
        );
        let grid = space.grid(4 * space.dim());
        let radii =
            |z: &[f64]| -> Vec<f64> { grid.path(z).iter().map(|p| p[0].hypot(p[1])).collect() };
        for rad in radii(&list[2].1) {
            assert!((rad - (r - w + margin)).abs() < 0.01, "shortest at {rad} m");
        }
        for rad in radii(&list[1].1) {
            assert!((rad - r).abs() < 0.01, "center at {rad} m");
        }
        // Perturbed starts stay in the box and differ from each other.
        for (_, z) in &list[3..] {
            assert!((0..z.len()).all(|m| space.lower()[m] <= z[m] && z[m] <= space.upper()[m]));
        }
        assert_ne!(list[3].1, list[4].1);
    }

    #[test]
    fn the_length_gradient_of_a_path_matches_finite_differences() {
        let p: Vec<Point> = vec![[0.0, 0.0], [1.0, 0.2], [2.0, -0.1], [1.5, 1.0]];
        for closed in [true, false] {
            let (l, g) = path_length_gradient(&p, closed);
            for i in 0..p.len() {
                for c in 0..2 {
                    let mut q = p.clone();
                    q[i][c] += 1e-7;
                    let fd = (path_length_gradient(&q, closed).0 - l) / 1e-7;
                    assert!((fd - g[i][c]).abs() < 1e-5, "{i} {c}: {fd} vs {}", g[i][c]);
                }
            }
        }
    }
}
