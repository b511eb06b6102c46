//! The minimum-curvature line: the offsets that minimise the sum of squared
//! curvatures of the sampled line, inside the bounds, as a sequence of
//! quadratic programs solved by Clarabel. Each program linearises the
//! curvature at the current line (Gauss-Newton with S' held, Heilmeier et
//! al.'s model), as they iterate their QP on the new line.
//!
//! Two forms: on the control values of an offset space ([`min_curvature`],
//! the start of `auto`), and TU Munich's own ([`min_curvature_line`],
//! `mincurv` on a flying lap): one offset per point a fraction of a track
//! width apart, each bounded at its own point, the reference re-sampled
//! along the new line between rounds. The first, with a few hundred
//! B-spline control values each bounded by the narrowest room over its
//! four spans, was 3-6 % slower than TUM's published lines on the six
//! circuits (Spielberg 108.74 s against 104.20 s, its integral of kappa^2
//! 0.243 against 0.232 1/m): too few control values, and bounds that hold
//! every apex off the edge; 600 control values still left 1.5-3 %.
//!
//! Reference: A. Heilmeier, A. Wischnewski, L. Hermansdorfer, J. Betz,
//! M. Lienkamp and B. Lohmann, "Minimum curvature trajectory planning and
//! control for an autonomous race car", Vehicle System Dynamics 58(10), 2020.

use crate::geometry::Point;
use crate::laptime::LapMode;
use crate::offset::{Basis, FramePoint, OffsetGrid, OffsetSpace, ReferenceFrame};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
use std::collections::BTreeMap;

/// Curvature of the sampled line at every point where it is defined (1/m),
/// with its derivative with respect to the lateral offsets of the point and
/// its two neighbours.
struct Curvature {
    /// Curvature times the square root of the sample's share of the line's
    /// arc length, so that the sum of squares is the integral of kappa^2 ds.
    kappa: Vec<f64>,
    /// (sample index of the previous, this and the next point, derivatives).
    jac: Vec<([usize; 3], [f64; 3])>,
}

fn curvature(grid: &OffsetGrid, path: &[Point], mode: LapMode) -> Curvature {
    let n = path.len();
    let range: Vec<usize> = match mode {
        LapMode::Flying => (0..n).collect(),
        LapMode::Standing => (1..n - 1).collect(),
    };
    let mut kappa = Vec::with_capacity(range.len());
    let mut jac = Vec::with_capacity(range.len());
    for i in range {
        let (im, ip) = ((i + n - 1) % n, (i + 1) % n);
        let (a, b, c) = (path[im], path[i], path[ip]);
        let d1 = [(c[0] - a[0]) / 2.0, (c[1] - a[1]) / 2.0];
        let d2 = [c[0] - 2.0 * b[0] + a[0], c[1] - 2.0 * b[1] + a[1]];
        let l2 = d1[0] * d1[0] + d1[1] * d1[1];
        let l = l2.sqrt();
        let l3 = l2 * l;
        let cross = d1[0] * d2[1] - d1[1] * d2[0];
        // The sample's share of the line's arc length (held fixed in the
        // linearisation): the integral of kappa^2 along the line itself, so
        // that a wide, long way round a bend is not cheaper than it is.
        let dist = |p: Point, q: Point| (p[0] - q[0]).hypot(p[1] - q[1]);
        let w = (0.5 * (dist(a, b) + dist(b, c))).sqrt();
        let k = w * cross / l3;
        // Heilmeier et al.'s model: S' held at the current line, so kappa
        // is linear in S'' (and the offsets); only dk/dS'' is kept.
        let dk1 = [0.0, 0.0];
        let dk2 = [-w * d1[1] / l3, w * d1[0] / l3];
        // S' = (P+ - P-)/2, S'' = P+ - 2P + P-; dP/dd = n.
        let along = |c1: f64, c2: f64, j: usize| {
            let nv = grid.frame[j].normal;
            (c1 * dk1[0] + c2 * dk2[0]) * nv[0] + (c1 * dk1[1] + c2 * dk2[1]) * nv[1]
        };
        kappa.push(k);
        jac.push((
            [im, i, ip],
            [
                along(-0.5, 1.0, im),
                along(0.0, -2.0, i),
                along(0.5, 1.0, ip),
            ],
        ));
    }
    Curvature { kappa, jac }
}

/// The integral of the squared curvature along the line of z (1/m).
pub fn curvature_objective(space: &OffsetSpace, grid: &OffsetGrid, z: &[f64]) -> f64 {
    let path = grid.path(z);
    curvature(grid, &path, space.mode())
        .kappa
        .iter()
        .map(|k| k * k)
        .sum()
}

/// Largest change of an offset (m) below which the iteration has converged.
const CONVERGED_M: f64 = 1e-3;

/// The bounds of a minimum-curvature problem: of the control values of an
/// offset space, or of the offsets at the points of a pointwise grid.
struct Bounds<'a> {
    lower: &'a [f64],
    upper: &'a [f64],
    mode: LapMode,
}

impl<'a> Bounds<'a> {
    fn of(space: &'a OffsetSpace) -> Bounds<'a> {
        Bounds {
            lower: space.lower(),
            upper: space.upper(),
            mode: space.mode(),
        }
    }
}

/// One QP of Heilmeier et al.: the z that minimises the linearised sum of squared
/// curvatures around z0 inside the bounds.
fn qp_step(bounds: &Bounds, grid: &OffsetGrid, z0: &[f64]) -> Result<Vec<f64>, String> {
    let k = bounds.lower.len();
    let path = grid.path(z0);
    let cv = curvature(grid, &path, bounds.mode);
    // J = dkappa/dz is sparse (each sample has four controls): the upper
    // triangle of J'J, keyed (column, row), summed in the order of the rows.
    let mut p: BTreeMap<(usize, usize), f64> = BTreeMap::new();
    let mut q = vec![0.0; k];
    let scale = 1.0 / cv.kappa.iter().map(|x| x * x).sum::<f64>().max(1e-300);
    let mut row: Vec<(usize, f64)> = Vec::with_capacity(12);
    for (r, (idx, dk)) in cv.jac.iter().enumerate() {
        row.clear();
        for t in 0..3 {
            let b = &grid.basis[idx[t]];
            for j in 0..4 {
                if b.weight[j] != 0.0 {
                    row.push((b.index[j], b.weight[j] * dk[t]));
                }
            }
        }
        // Residual at z0 minus J z0, so that kappa(z) ~ J z + (kappa0 - J z0).
        let jz0: f64 = row.iter().map(|(m, v)| v * z0[*m]).sum();
        let c = cv.kappa[r] - jz0;
        for &(m1, v1) in &row {
            q[m1] += 2.0 * scale * c * v1;
            for &(m2, v2) in &row {
                if m1 <= m2 {
                    *p.entry((m2, m1)).or_insert(0.0) += 2.0 * scale * v1 * v2;
                }
            }
        }
    }
    // A little damping keeps the step inside the region where the
    // linearisation holds and the matrix positive definite.
    let trace: f64 = (0..k).map(|i| p.get(&(i, i)).copied().unwrap_or(0.0)).sum();
    let damping = 1e-6 * trace / k as f64;
    for i in 0..k {
        *p.entry((i, i)).or_insert(0.0) += 2.0 * damping;
        q[i] -= 2.0 * damping * z0[i];
    }
    let mut cols = Vec::new();
    let mut rows = Vec::new();
    let mut vals = Vec::new();
    for (&(j, i), &v) in &p {
        if v != 0.0 {
            rows.push(i);
            cols.push(j);
            vals.push(v);
        }
    }
    let pmat = CscMatrix::new_from_triplets(k, k, rows, cols, vals);
    // Pinned controls as equalities, the others as two inequalities.
    let (lo, hi) = (bounds.lower, bounds.upper);
    let pinned: Vec<usize> = (0..k).filter(|&i| hi[i] - lo[i] <= 1e-12).collect();
    let free: Vec<usize> = (0..k).filter(|&i| hi[i] - lo[i] > 1e-12).collect();
    let nrows = pinned.len() + 2 * free.len();
    let (mut ar, mut ac, mut av) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = vec![0.0; nrows];
    for (r, &i) in pinned.iter().enumerate() {
        ar.push(r);
        ac.push(i);
        av.push(1.0);
        b[r] = lo[i];
    }
    let base = pinned.len();
    for (r, &i) in free.iter().enumerate() {
        ar.push(base + 2 * r);
        ac.push(i);
        av.push(1.0);
        b[base + 2 * r] = hi[i];
        ar.push(base + 2 * r + 1);
        ac.push(i);
        av.push(-1.0);
        b[base + 2 * r + 1] = -lo[i];
    }
    let amat = CscMatrix::new_from_triplets(nrows, k, ar, ac, av);
    let mut cones = Vec::new();
    if !pinned.is_empty() {
        cones.push(SupportedConeT::ZeroConeT(pinned.len()));
    }
    cones.push(SupportedConeT::NonnegativeConeT(2 * free.len()));
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .build()
        .map_err(|e| format!("{e:?}"))?;
    let mut solver = DefaultSolver::new(&pmat, &q, &amat, &b, &cones, settings)
        .map_err(|e| format!("minimum-curvature QP setup failed: {e:?}"))?;
    solver.solve();
    use clarabel::solver::SolverStatus;
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        other => return Err(format!("minimum-curvature QP ended with {other:?}")),
    }
    // Clip the solver's tolerance away so that the bounds hold exactly.
    Ok(solver
        .solution
        .x
        .iter()
        .enumerate()
        .map(|(i, v)| v.clamp(lo[i], hi[i]))
        .collect())
}

/// The minimum-curvature line from z0: up to `iterations` QPs, each
/// linearised at the line the previous one gave, until no offset moves by
/// more than a millimetre.
/// `observer` gets the iteration, z and the objective after each step and
/// returns `false` to stop.
pub fn min_curvature(
    space: &OffsetSpace,
    grid: &OffsetGrid,
    z0: &[f64],
    iterations: usize,
    observer: &mut dyn FnMut(usize, &[f64], f64) -> bool,
) -> Result<Vec<f64>, String> {
    iterate(&Bounds::of(space), grid, z0, iterations, observer)
}

fn iterate(
    bounds: &Bounds,
    grid: &OffsetGrid,
    z0: &[f64],
    iterations: usize,
    observer: &mut dyn FnMut(usize, &[f64], f64) -> bool,
) -> Result<Vec<f64>, String> {
    let mut z = z0.to_vec();
    for it in 1..=iterations {
        let next = qp_step(bounds, grid, &z)?;
        let change = next
            .iter()
            .zip(&z)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        z = next;
        let f = curvature(grid, &grid.path(&z), bounds.mode)
            .kappa
            .iter()
            .map(|k| k * k)
            .sum();
        if !observer(it, &z, f) || change < CONVERGED_M {
            break;
        }
    }
    Ok(z)
}

/// Fraction of the radius of curvature the pointwise line may move towards
/// the center of a bend of the reference (as the offset spaces' bound).
const POINTWISE_MAX_FOLD: f64 = 0.5;

/// The samples of `frame` every `spacing_m` (at most) with one offset of
/// their own each, and their bounds: the edges less `margin_m`.
fn pointwise_grid(
    frame: &ReferenceFrame,
    margin_m: f64,
    spacing_m: f64,
) -> Result<(OffsetGrid, Vec<f64>, Vec<f64>), String> {
    let length = frame.length();
    let n = ((length / spacing_m).ceil() as usize).max(8);
    let s: Vec<f64> = (0..n).map(|i| i as f64 * length / n as f64).collect();
    let points: Vec<FramePoint> = s.iter().map(|&si| frame.at(si)).collect();
    let basis = (0..n)
        .map(|i| Basis {
            index: [i; 4],
            weight: [1.0, 0.0, 0.0, 0.0],
        })
        .collect();
    let (mut lower, mut upper) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for (&si, f) in s.iter().zip(&points) {
        let (wl, wr) = frame.widths(si);
        let (mut lo, mut hi) = (-(wr - margin_m), wl - margin_m);
        if f.curvature > 0.0 {
            hi = hi.min(POINTWISE_MAX_FOLD / f.curvature);
        } else if f.curvature < 0.0 {
            lo = lo.max(POINTWISE_MAX_FOLD / f.curvature);
        }
        if lo > hi {
            return Err(format!(
                "the track is narrower than twice the margin ({margin_m} m) near s = {si:.1} m"
            ));
        }
        lower.push(lo);
        upper.push(hi);
    }
    let grid = OffsetGrid {
        s,
        frame: points,
        basis,
    };
    Ok((grid, lower, upper))
}

/// TU Munich's minimum-curvature line of a closed track: the offsets of
/// points every `spacing_m` along the reference, each bounded by the edges
/// less the margin at its own point, that minimise the integral of the
/// squared curvature of the line through them (Gauss-Newton QPs as in
/// [`min_curvature`], up to `iterations` each); then `rounds - 1` times the
/// same again on a reference re-sampled along the new line, with its own
/// normals (their "IQP"), so that the linearisation holds where the line
/// runs. Returns the line's points. `observer` as in [`min_curvature`],
/// with the points of the line (the iterations counted over all rounds).
pub fn min_curvature_line(
    frame: &ReferenceFrame,
    margin_m: f64,
    spacing_m: f64,
    iterations: usize,
    rounds: usize,
    observer: &mut dyn FnMut(usize, &[Point], f64) -> bool,
) -> Result<Vec<Point>, String> {
    let mut frame = frame.clone();
    let mut line = Vec::new();
    let mut done = 0;
    for round in 0..rounds.max(1) {
        let (grid, lower, upper) = pointwise_grid(&frame, margin_m, spacing_m)?;
        let bounds = Bounds {
            lower: &lower,
            upper: &upper,
            mode: LapMode::Flying,
        };
        let z0: Vec<f64> = (0..lower.len())
            .map(|i| 0.0f64.clamp(lower[i], upper[i]))
            .collect();
        let (mut go_on, base) = (true, done);
        let z = iterate(&bounds, &grid, &z0, iterations, &mut |it, z, f| {
            done = base + it;
            go_on = observer(done, &grid.path(z), f);
            go_on
        })?;
        line = grid.path(&z);
        if !go_on || round + 1 == rounds {
            break;
        }
        frame = frame.rebase(&line);
    }
    Ok(line)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::offset::TrackRegion;
    use crate::track::Track;

    #[test]
    fn minimum_curvature_line_bends_less_than_the_center_line_and_stays_inside() {
        // Full-size circuits, where Heilmeier's linearisation holds (on the
        // 1:43 tracks, bends tight for their width, its line is the better
        // start for minimum time but not of least exact curvature).
        for name in ["Spielberg", "BrandsHatch"] {
            let track = Track::builtin(name).unwrap();
            let margin = 0.6;
            let space = OffsetSpace::new(&track, LapMode::Flying, None, margin).unwrap();
            let grid = space.grid(800);
            let zero = vec![0.0; space.dim()];
            let z = min_curvature(&space, &grid, &zero, 8, &mut |_, _, _| true).unwrap();
            let before = curvature_objective(&space, &grid, &zero);
            let after = curvature_objective(&space, &grid, &z);
            // The center line is the zero offsets, a feasible point: the
            // QPs must bend the line clearly less.
            assert!(after < 0.8 * before, "{name}: {after} vs {before}");
            // Checked independently at 10x the points against the track's
            // edges (through the file's edge points; see tests/offset_methods.rs
            // for the slack of their interpolation).
            let fine = space.grid(8000).path(&z);
            let f = space.frame();
            let region = TrackRegion::from_edge_points(f.left_edge(), f.right_edge(), 8);
            let d = region.min_edge_distance(&fine);
            let slack = if margin > 0.1 { 0.1 } else { 0.005 };
            assert!(d > 0.0 && d > margin - slack, "{name}: {d} m from the edge");
        }
    }
}
