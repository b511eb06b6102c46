//! The problem of the paper's search on offset lines, for tracks where the
//! paper's node construction has no line on the track: a line of an offset
//! space z = z_ref + E w, where z_ref is a line of the space inside the
//! track (the minimum-curvature line) and E spreads the few search
//! coordinates w over the space's control values by a coarse cubic
//! B-spline (so that w is a smooth long-wave change of the line), the
//! result taken into the space's bounds; its lap time by Algorithm 1, its
//! distance to the edges the search's constraint.

use super::evaluator::{Outcome, Problem};
use crate::laptime::{min_lap_time, LapMode};
use crate::offset::{Basis, CubicBSpline, OffsetGrid, OffsetSpace};
use crate::optimize::result::EvalStatus;
use crate::vehicle::Vehicle;

/// Reach of every search coordinate from the reference line on either
/// side, in mean track widths: the search looks for a faster line near the
/// minimum-curvature one (a box across the whole track makes nearly every
/// random line of a circuit leave it somewhere).
pub const OFFSET_SEARCH_REACH_WIDTHS: f64 = 0.25;

/// How far past the margin a line may come and still count as inside (m):
/// the rounding of the bounds' arithmetic.
const CONTAINMENT_TOLERANCE_M: f64 = 1e-6;

/// Lap time and edge distance of changes of a line by few coordinates.
pub struct OffsetProblem<'a> {
    vehicle: &'a Vehicle,
    space: OffsetSpace,
    reference: Vec<f64>,
    /// The coarse basis at every control value of the space.
    spread: Vec<Basis>,
    dims: usize,
    reach: f64,
    /// The samples timed by Algorithm 1.
    grid: OffsetGrid,
    /// The samples where the edge distance is measured (denser).
    check: OffsetGrid,
}

impl<'a> OffsetProblem<'a> {
    /// The search over `dims` coordinates around the line `reference` of
    /// `space` (inside its bounds), timed at `points` samples, the edge
    /// distance measured at `check_points`.
    pub fn new(
        vehicle: &'a Vehicle,
        space: OffsetSpace,
        reference: Vec<f64>,
        dims: usize,
        points: usize,
        check_points: usize,
    ) -> OffsetProblem<'a> {
        let n = space.dim();
        let (coarse, fine_spans) = match space.mode() {
            LapMode::Flying => (CubicBSpline::periodic(dims), n as f64),
            LapMode::Standing => (CubicBSpline::clamped(dims), (n - 3) as f64),
        };
        // Control value m of the space sits at u = m (periodic) or at its
        // Greville-like position m - 1 (clamped), on `fine_spans` spans.
        let spread = (0..n)
            .map(|m| {
                let u = match space.mode() {
                    LapMode::Flying => m as f64,
                    LapMode::Standing => (m as f64 - 1.0).clamp(0.0, fine_spans),
                };
                coarse.basis(u / fine_spans * coarse.spans() as f64)
            })
            .collect();
        OffsetProblem {
            vehicle,
            reach: OFFSET_SEARCH_REACH_WIDTHS * space.frame().mean_width(),
            grid: space.grid(points),
            check: space.grid(check_points),
            space,
            reference,
            spread,
            dims,
        }
    }

    /// The space of the lines.
    pub fn space(&self) -> &OffsetSpace {
        &self.space
    }

    /// The control values of the line of search coordinates w.
    pub fn controls(&self, w: &[f64]) -> Vec<f64> {
        let z: Vec<f64> = self
            .reference
            .iter()
            .zip(&self.spread)
            .map(|(r, b)| r + (0..4).map(|j| b.weight[j] * w[b.index[j]]).sum::<f64>())
            .collect();
        self.space.clamp(&z)
    }

    /// The smallest distance of the line of control values z to an edge at
    /// the check samples (m), measured in the frame.
    pub fn min_edge_distance(&self, z: &[f64]) -> f64 {
        let frame = self.space.frame();
        self.check
            .offsets(z)
            .iter()
            .zip(&self.check.s)
            .map(|(d, &s)| {
                let (wl, wr) = frame.widths(s);
                (wl - d).min(wr + d)
            })
            .fold(f64::INFINITY, f64::min)
    }
}

impl Problem for OffsetProblem<'_> {
    fn dim(&self) -> usize {
        self.dims
    }

    fn params_of_unit(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .map(|xi| self.reach * (2.0 * xi.clamp(0.0, 1.0) - 1.0))
            .collect()
    }

    fn unit_of_params(&self, w: &[f64]) -> Vec<f64> {
        w.iter()
            .map(|wi| (0.5 * (wi / self.reach + 1.0)).clamp(0.0, 1.0))
            .collect()
    }

    fn evaluate(&self, w: &[f64]) -> Outcome {
        let z = self.controls(w);
        let edge = self.min_edge_distance(&z);
        let excursion_m = (self.space.margin_m() - edge).max(0.0);
        match min_lap_time(&self.grid.path(&z), self.vehicle, self.space.mode()) {
            Ok(p) => Outcome {
                lap_time_s: Some(p.lap_time_s),
                status: if !p.status.is_optimal() {
                    EvalStatus::SolverNotOptimal
                } else if excursion_m > CONTAINMENT_TOLERANCE_M {
                    EvalStatus::OffTrack
                } else {
                    EvalStatus::Ok
                },
                solver_status: Some(p.status),
                excursion_m,
                min_edge_distance_m: Some(edge),
                message: None,
            },
            Err(e) => Outcome {
                lap_time_s: None,
                status: EvalStatus::Failed,
                solver_status: None,
                excursion_m,
                min_edge_distance_m: Some(edge),
                message: Some(e.to_string()),
            },
        }
    }

    fn constrained(&self) -> bool {
        true
    }

    fn margin(&self) -> f64 {
        self.space.margin_m()
    }

    fn constraint_scale(&self) -> f64 {
        self.reach
    }

    /// The reference line itself (w = 0), inside by construction.
    fn start(&self) -> Option<Vec<f64>> {
        Some(vec![0.5; self.dims])
    }
}
