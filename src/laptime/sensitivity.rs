//! The exact gradient of Algorithm 1's lap time with respect to every path
//! point, from one solve.
//!
//! The conic program is `min q'x s.t. A(P) x + s = h, s in K`; only the force
//! rows of A depend on the path P (through S'_j and S''_j), q and h do not.
//! By the envelope theorem the derivative of the optimal value is
//! `z' (dA/dP) x` with z the dual solution, so the lap time's gradient costs
//! one pass over the segments after the solve: the chain rule runs from the
//! force coefficients (tangential and normal parts of S'', |S'|) through the
//! finite-difference stencils to the points.
//!
//! Reference: A. V. Fiacco, *Introduction to Sensitivity and Stability
//! Analysis in Nonlinear Programming* (1983), ch. 2 (envelope theorem for
//! convex programs); T. Lipp and S. Boyd (2014) for the program itself.

use super::derivatives::second_difference_stencil;
use super::{profile, socp, LapMode, LaptimeError, PathDerivatives, SolverSettings, SpeedProfile};
use crate::geometry::Point;
use crate::vehicle::Vehicle;

/// The minimum lap time on `path` and its gradient with respect to every
/// path point (s/m, one `[d/dx, d/dy]` per point).
pub fn min_lap_time_with_gradient(
    path: &[Point],
    vehicle: &Vehicle,
    mode: LapMode,
    settings: &SolverSettings,
) -> Result<(SpeedProfile, Vec<Point>), LaptimeError> {
    vehicle.validate()?;
    let der = PathDerivatives::new(path, mode)?;
    let sol = socp::solve(&der, vehicle, settings)?;
    let grad = gradient(path.len(), mode, &der, vehicle, &sol);
    Ok((profile(path, &der, vehicle, mode, &sol), grad))
}

/// d(lap time)/d(P_i) from the primal b and the dual z of a solve.
fn gradient(
    n: usize,
    mode: LapMode,
    der: &PathDerivatives,
    vehicle: &Vehicle,
    sol: &socp::Solution,
) -> Vec<Point> {
    let nseg = der.segments();
    let d = der.step();
    // Lap time = 2 d / sqrt(beta) * optimal value; the force rows carry
    // fscale * b~ = m b / F_max.
    let k = 2.0 * d / sol.beta.sqrt();
    let unit = vehicle.mass / vehicle.max_force();
    let b = |p: usize| sol.b[p % sol.b.len()];
    let mut grad = vec![[0.0, 0.0]; n];
    for j in 0..nseg {
        let (b0, b1) = (b(j), b(j + 1));
        // Row weights: drive row j, friction rows (1, F_long, F_lat).
        let z_drive = sol.z[j];
        let z_long = sol.z[nseg + 3 * j + 1];
        let z_lat = sol.z[nseg + 3 * j + 2];
        let g_long = k * unit * (z_drive - z_long);
        let g_lat = -k * unit * z_lat;
        // Coefficients: long = 0.5 tang (b0 + b1) + v (b1 - b0), lat = 0.5 norm (b0 + b1).
        let dt_dtang = 0.5 * g_long * (b0 + b1);
        let dt_dv = g_long * (b1 - b0);
        let dt_dnorm = 0.5 * g_lat * (b0 + b1);
        let s2 = der.d2[j];
        let len = der.speed_scale[j];
        let t = der.tangent[j];
        let nrm = [-t[1], t[0]];
        let tang = t[0] * s2[0] + t[1] * s2[1];
        let norm = t[0] * s2[1] - t[1] * s2[0];
        // d/dS'' and d/dS' of tang = S'.S''/|S'|, norm = S' x S''/|S'|, v = |S'|/(2d).
        let g2 = [
            dt_dtang * t[0] + dt_dnorm * nrm[0],
            dt_dtang * t[1] + dt_dnorm * nrm[1],
        ];
        let g1 = [
            dt_dtang * (s2[0] - tang * t[0]) / len
                + dt_dnorm * (s2[1] - norm * t[0]) / len
                + dt_dv * t[0] / (2.0 * d),
            dt_dtang * (s2[1] - tang * t[1]) / len
                + dt_dnorm * (-s2[0] - norm * t[1]) / len
                + dt_dv * t[1] / (2.0 * d),
        ];
        // S'_j = (P_{j+1} - P_j) / d.
        let add = |grad: &mut Vec<Point>, i: isize, c: f64, g: Point| {
            let i = i.rem_euclid(n as isize) as usize;
            grad[i][0] += c * g[0];
            grad[i][1] += c * g[1];
        };
        let ji = j as isize;
        add(&mut grad, ji, -1.0 / d, g1);
        add(&mut grad, ji + 1, 1.0 / d, g1);
        let (offsets, coeffs, scale) = second_difference_stencil(j, n, mode);
        for (&o, &c) in offsets.iter().zip(coeffs) {
            add(&mut grad, ji + o, c * scale / (d * d), g2);
        }
    }
    grad
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::candidate::CandidateSpace;
    use crate::laptime::min_lap_time_with;
    use crate::track::Track;

    /// Central finite difference of the lap time in one coordinate.
    fn finite_difference(
        path: &[Point],
        veh: &Vehicle,
        mode: LapMode,
        i: usize,
        c: usize,
        h: f64,
    ) -> f64 {
        let settings = SolverSettings {
            tolerance: 1e-11,
            ..SolverSettings::default()
        };
        let mut p = path.to_vec();
        p[i][c] += h;
        let up = min_lap_time_with(&p, veh, mode, &settings)
            .unwrap()
            .lap_time_s;
        p[i][c] -= 2.0 * h;
        let down = min_lap_time_with(&p, veh, mode, &settings)
            .unwrap()
            .lap_time_s;
        (up - down) / (2.0 * h)
    }

    fn check_against_finite_differences(path: &[Point], veh: &Vehicle, mode: LapMode, h: f64) {
        let settings = SolverSettings {
            tolerance: 1e-11,
            ..SolverSettings::default()
        };
        let (_, grad) = min_lap_time_with_gradient(path, veh, mode, &settings).unwrap();
        let scale = grad.iter().map(|g| g[0].hypot(g[1])).fold(0.0f64, f64::max);
        assert!(scale > 0.0);
        let n = path.len();
        for i in [1, 2, n / 5, n / 3, n / 2, 2 * n / 3, n - 3, n - 2] {
            for (c, exact) in grad[i].iter().enumerate() {
                let fd = finite_difference(path, veh, mode, i, c, h);
                assert!(
                    (fd - exact).abs() <= 2e-4 * scale + 1e-3 * fd.abs(),
                    "point {i} coord {c}: exact {exact} vs finite difference {fd} (scale {scale})"
                );
            }
        }
    }

    #[test]
    fn lap_time_gradient_matches_finite_differences_on_the_paper_tracks() {
        for (name, veh) in [("ETHZ", Vehicle::orca()), ("UCB", Vehicle::f110())] {
            let track = Track::builtin(name).unwrap();
            let space = CandidateSpace::for_track(&track).unwrap();
            let w: Vec<f64> = (0..space.dim())
                .map(|i| 0.4 * space.upper()[i] * ((i as f64) * 1.3).sin())
                .collect();
            for mode in [LapMode::Standing, LapMode::Flying] {
                let path = space.line(&w, 120, mode).unwrap().path();
                let h = 1e-6 * track.length();
                check_against_finite_differences(&path, &veh, mode, h);
            }
        }
    }

    #[test]
    fn moving_a_straight_paths_inner_point_sideways_costs_time_to_first_order_zero() {
        // On a straight line every sideways move bends the path: the lap time
        // is at its minimum, so its sideways gradient vanishes, while moving a
        // point along the line changes the spacing only.
        let n = 60;
        let path: Vec<Point> = (0..n).map(|i| [i as f64, 0.0]).collect();
        let (_, grad) = min_lap_time_with_gradient(
            &path,
            &Vehicle::f110(),
            LapMode::Standing,
            &SolverSettings::default(),
        )
        .unwrap();
        for g in &grad {
            assert!(g[1].abs() < 1e-6, "sideways gradient {}", g[1]);
        }
    }
}
