//! The exact gradient of Algorithm 1's lap time with respect to every path
//! point, from one solve.
//!
//! The conic program is `min q'x s.t. A(P) x + s = h, s in K`; only the force
//! rows of A depend on the path P (through S'_j and S''_j), q and h do not.
//! By the envelope theorem the derivative of the optimal value is
//! `z' (dA/dP x - dh/dP)` with z the dual solution, so the lap time's
//! gradient costs one pass over the segments after the solve: the rows of
//! [`super::dynamics`] are evaluated in dual numbers for their derivatives
//! with respect to S'_j and S''_j (every term of the car, drag, downforce,
//! ellipse, force caps, top speed, is covered), then the chain rule runs
//! through the finite-difference stencils to the points.
//!
//! With a power limit the lap time is that of the last convex solve of the
//! sequence, and the gradient is that solve's with its tangent points
//! b_mid^k held: at a converged sequence the tangent touches the power curve
//! at b^k, so this is the gradient of the power-limited program's
//! Lagrangian; off convergence it is accurate to the sequence's tolerance.
//!
//! Reference: A. V. Fiacco, *Introduction to Sensitivity and Stability
//! Analysis in Nonlinear Programming* (1983), ch. 2 (envelope theorem for
//! convex programs); T. Lipp and S. Boyd (2014) for the program itself.

use super::derivatives::second_difference_stencil;
use super::dynamics::{self, Dual, Segment};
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
    // Lap time = 2 d / sqrt(beta) * optimal value; a row s = h - A x of the
    // program is a form in x = b~ = b / beta: z' (dA x - dh).
    let k = 2.0 * d / sol.beta.sqrt();
    let b = |p: usize| sol.b[p % sol.b.len()];
    let nlin = sol.linear_rows;
    let ellipse = nlin * nseg + sol.top_speed_rows;
    let mut rows = Vec::with_capacity(nlin);
    let mut grad = vec![[0.0, 0.0]; n];
    // Top-speed rows c(s_p) b_p <= 1 of the free points: s_p is a weighted
    // mean of the |S'_j| either side, d|S'_j|/dS'_j the unit tangent.
    let mut top_speed_d1 = vec![[0.0, 0.0]; nseg];
    if let (Some(vmax), true) = (vehicle.v_max, sol.top_speed_rows > 0) {
        let first_free = sol.b.len() - sol.top_speed_rows;
        for (i, p) in (first_free..sol.b.len()).enumerate() {
            let scale = der.point_scale(p);
            let dc_ds = 2.0 * scale / (vmax * vmax);
            for (j, w) in der.point_segments(p) {
                let c = k * sol.z[nlin * nseg + i] * dc_ds * w * sol.b[p];
                top_speed_d1[j][0] += c * der.tangent[j][0];
                top_speed_d1[j][1] += c * der.tangent[j][1];
            }
        }
    }
    for j in 0..nseg {
        // The rows are in b~ = b / beta.
        let (b0, b1) = (b(j) / sol.beta, b(j + 1) / sol.beta);
        let seg = Segment {
            d1: [Dual::var(der.d1[j][0], 0), Dual::var(der.d1[j][1], 1)],
            d2: [Dual::var(der.d2[j][0], 2), Dual::var(der.d2[j][1], 3)],
            d,
        };
        let f = dynamics::forces(vehicle, &seg);
        let tangent = sol.power_tangent.as_ref().map(|t| t[j]);
        dynamics::linear_rows(vehicle, &f, sol.beta, tangent, &mut rows);
        // d(lap time)/d(S'_x, S'_y, S''_x, S''_y) of segment j.
        let mut g = [0.0; 4];
        let mut add_row = |weight: f64, value: Dual| {
            for (gk, dk) in g.iter_mut().zip(value.d) {
                *gk += k * weight * dk;
            }
        };
        for (i, row) in rows.iter().enumerate() {
            // Linear rows: A = +coefficients, h = rhs.
            add_row(sol.z[nlin * j + i], row.form.at(b0, b1) - row.rhs);
        }
        // Ellipse rows: s = (1 + normal, long, lat) = h - A x.
        let e = dynamics::ellipse_row(vehicle, &f, sol.beta);
        let r = ellipse + 3 * j;
        add_row(-sol.z[r], e.normal.at(b0, b1));
        add_row(-sol.z[r + 1], e.long.at(b0, b1));
        add_row(-sol.z[r + 2], e.lat.at(b0, b1));
        let g1 = [g[0] + top_speed_d1[j][0], g[1] + top_speed_d1[j][1]];
        let g2 = [g[2], g[3]];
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
    use crate::laptime::{min_lap_time_with, ActiveLimit};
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
        // The conic program's lap times: the reference.
        let settings = SolverSettings {
            tolerance: 1e-11,
            power_tolerance: 1e-12,
            max_power_iterations: 200,
            reduced: false,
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
        check_with_tolerance(path, veh, mode, h, (2e-4, 1e-3));
    }

    /// The gradient against central differences at eight points:
    /// |fd - exact| <= tol.0 * max |gradient| + tol.1 * |fd|.
    fn check_with_tolerance(path: &[Point], veh: &Vehicle, mode: LapMode, h: f64, tol: (f64, f64)) {
        // The conic program's gradient (the reduced method's is checked
        // by check_solver's callers and tests/laptime_properties.rs).
        let settings = SolverSettings {
            tolerance: 1e-11,
            power_tolerance: 1e-12,
            max_power_iterations: 200,
            reduced: false,
            ..SolverSettings::default()
        };
        check_solver(path, veh, mode, h, tol, &settings);
    }

    /// The gradient of a solve with `settings` against central differences
    /// of the conic program's lap times (at 1e-11).
    fn check_solver(
        path: &[Point],
        veh: &Vehicle,
        mode: LapMode,
        h: f64,
        tol: (f64, f64),
        settings: &SolverSettings,
    ) {
        let (_, grad) = min_lap_time_with_gradient(path, veh, mode, settings).unwrap();
        let scale = grad.iter().map(|g| g[0].hypot(g[1])).fold(0.0f64, f64::max);
        assert!(scale > 0.0);
        let n = path.len();
        for i in [1, 2, n / 5, n / 3, n / 2, 2 * n / 3, n - 3, n - 2] {
            for (c, exact) in grad[i].iter().enumerate() {
                let fd = finite_difference(path, veh, mode, i, c, h);
                assert!(
                    (fd - exact).abs() <= tol.0 * scale + tol.1 * fd.abs(),
                    "point {i} coord {c}: exact {exact} vs finite difference {fd} (scale {scale})"
                );
            }
        }
    }

    /// Lines on the paper's tracks (ETHZ with the ORCA car, UCB with the
    /// F1TENTH car) at 120 points, standing and flying, with offsets at 0.4
    /// of the bounds, and the finite-difference step for each.
    fn paper_track_lines() -> Vec<(Vec<Point>, Vehicle, LapMode, f64)> {
        let mut lines = Vec::new();
        for (name, veh) in [("ETHZ", Vehicle::orca()), ("UCB", Vehicle::f110())] {
            let track = Track::builtin(name).unwrap();
            let space = CandidateSpace::for_track(&track).unwrap();
            let w: Vec<f64> = (0..space.dim())
                .map(|i| 0.4 * space.upper()[i] * ((i as f64) * 1.3).sin())
                .collect();
            for mode in [LapMode::Standing, LapMode::Flying] {
                let path = space.line(&w, 120, mode).unwrap().path();
                lines.push((path, veh.clone(), mode, 1e-6 * track.length()));
            }
        }
        lines
    }

    #[test]
    fn lap_time_gradient_matches_finite_differences_on_the_paper_tracks() {
        for (path, veh, mode, h) in paper_track_lines() {
            check_against_finite_differences(&path, &veh, mode, h);
        }
    }

    #[test]
    fn the_crossover_solvers_gradient_matches_finite_differences_on_the_paper_tracks() {
        // The reporting settings: the reduced method finished by the
        // active-set crossover, whose multipliers are those of its active
        // set (a vertex of the multiplier set where that is not unique).
        let settings = SolverSettings::reporting();
        for (path, veh, mode, h) in paper_track_lines() {
            check_solver(&path, &veh, mode, h, (2e-4, 1e-3), &settings);
        }
    }

    /// A line on Monza at `n` points with offsets at a third of the bounds.
    fn monza_line(n: usize, mode: LapMode) -> (Vec<Point>, f64) {
        let track = Track::builtin("Monza").unwrap();
        let space = CandidateSpace::for_track(&track).unwrap();
        let w: Vec<f64> = (0..space.dim())
            .map(|i| 0.3 * space.upper()[i] * ((i as f64) * 0.7).sin())
            .collect();
        (space.line(&w, n, mode).unwrap().path(), track.length())
    }

    #[test]
    fn gradient_is_exact_for_drag_downforce_top_speed_ellipse_and_force_caps() {
        // The GT preset without its power limit: every row is convex.
        let gt = Vehicle {
            power_max: None,
            ..Vehicle::preset("gt").unwrap()
        };
        for mode in [LapMode::Standing, LapMode::Flying] {
            let (path, length) = monza_line(240, mode);
            // The line meets every one of the new limits somewhere.
            let p = min_lap_time_with(&path, &gt, mode, &SolverSettings::default()).unwrap();
            for limit in [
                ActiveLimit::TopSpeed,
                ActiveLimit::Drive,
                ActiveLimit::Brake,
                ActiveLimit::Grip,
            ] {
                assert!(p.active_limit.contains(&limit), "{mode:?}: no {limit:?}");
            }
            check_against_finite_differences(&path, &gt, mode, 1e-6 * length);
        }
    }

    #[test]
    fn gradient_is_exact_for_the_friction_diamond() {
        // The GT preset without its power limit, on the diamond: its four
        // linear rows per segment replace the ellipse as the grip limit.
        let gt = Vehicle {
            power_max: None,
            combined_grip: crate::vehicle::CombinedGrip::Diamond,
            ..Vehicle::preset("gt").unwrap()
        };
        for mode in [LapMode::Standing, LapMode::Flying] {
            let (path, length) = monza_line(240, mode);
            let p = min_lap_time_with(&path, &gt, mode, &SolverSettings::default()).unwrap();
            assert!(p.active_limit.contains(&ActiveLimit::Diamond), "{mode:?}");
            check_against_finite_differences(&path, &gt, mode, 1e-6 * length);
        }
    }

    #[test]
    fn with_power_the_last_solves_gradient_matches_the_sequences_finite_differences() {
        // The tangent points are held in the gradient; the finite
        // differences re-run the whole sequence (to 1e-12). At convergence
        // both agree to first order, up to the sequence's residual.
        let gt = Vehicle::preset("gt").unwrap();
        let (path, length) = monza_line(240, LapMode::Flying);
        let p = min_lap_time_with(&path, &gt, LapMode::Flying, &SolverSettings::default()).unwrap();
        assert!(p.active_limit.contains(&ActiveLimit::Power));
        check_with_tolerance(&path, &gt, LapMode::Flying, 1e-5 * length, (2e-3, 1e-2));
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
