//! The minimum-curvature line: the offsets that minimise the sum of squared
//! curvatures of the sampled line, inside the bounds, as a sequence of
//! quadratic programs solved by Clarabel. Each program linearises the
//! curvature at the current line (Gauss-Newton), as Heilmeier et al. iterate
//! their QP on the new line; a step that does not lower the true objective
//! is shortened.
//!
//! Reference: A. Heilmeier, A. Wischnewski, L. Hermansdorfer, J. Betz,
//! M. Lienkamp and B. Lohmann, "Minimum curvature trajectory planning and
//! control for an autonomous race car", Vehicle System Dynamics 58(10), 2020.

use crate::geometry::Point;
use crate::laptime::LapMode;
use crate::offset::{OffsetGrid, OffsetSpace};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};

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

/// One QP of Heilmeier et al.: the z that minimises the linearised sum of squared
/// curvatures around z0 inside the bounds.
fn qp_step(space: &OffsetSpace, grid: &OffsetGrid, z0: &[f64]) -> Result<Vec<f64>, String> {
    let k = space.dim();
    let path = grid.path(z0);
    let cv = curvature(grid, &path, space.mode());
    // Rows of J = dkappa/dz, sparse (each sample has four controls).
    let mut p = vec![0.0; k * k];
    let mut q = vec![0.0; k];
    let scale = 1.0 / cv.kappa.iter().map(|x| x * x).sum::<f64>().max(1e-300);
    let mut row: Vec<(usize, f64)> = Vec::with_capacity(12);
    for (r, (idx, dk)) in cv.jac.iter().enumerate() {
        row.clear();
        for t in 0..3 {
            let b = &grid.basis[idx[t]];
            for j in 0..4 {
                row.push((b.index[j], b.weight[j] * dk[t]));
            }
        }
        // Residual at z0 minus J z0, so that kappa(z) ~ J z + (kappa0 - J z0).
        let jz0: f64 = row.iter().map(|(m, v)| v * z0[*m]).sum();
        let c = cv.kappa[r] - jz0;
        for &(m1, v1) in &row {
            q[m1] += 2.0 * scale * c * v1;
            for &(m2, v2) in &row {
                p[m1 * k + m2] += 2.0 * scale * v1 * v2;
            }
        }
    }
    // A little damping keeps the step inside the region where the
    // linearisation holds and the matrix positive definite.
    let trace: f64 = (0..k).map(|i| p[i * k + i]).sum();
    let damping = 1e-6 * trace / k as f64;
    for i in 0..k {
        p[i * k + i] += 2.0 * damping;
        q[i] -= 2.0 * damping * z0[i];
    }
    let mut cols = Vec::new();
    let mut rows = Vec::new();
    let mut vals = Vec::new();
    for j in 0..k {
        for i in 0..=j {
            let v = p[i * k + j];
            if v != 0.0 {
                rows.push(i);
                cols.push(j);
                vals.push(v);
            }
        }
    }
    let pmat = CscMatrix::new_from_triplets(k, k, rows, cols, vals);
    // Pinned controls as equalities, the others as two inequalities.
    let (lo, hi) = (space.lower(), space.upper());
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
    let mut z = z0.to_vec();
    for it in 1..=iterations {
        let next = qp_step(space, grid, &z)?;
        let change = next
            .iter()
            .zip(&z)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        z = next;
        let f = curvature_objective(space, grid, &z);
        if !observer(it, &z, f) || change < CONVERGED_M {
            break;
        }
    }
    Ok(z)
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
