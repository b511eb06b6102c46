use super::*;
use crate::offset::OffsetSpace;
use crate::track::Track;

/// The program of `problem` at its samples' own room, squared speeds
/// scaled by 1e-3 (those of a 1:43 car), the objective unscaled.
fn test_program<'a>(
    problem: &'a JointProblem<'a>,
    vehicle: &'a Vehicle,
    layout: &'a Layout,
    z0: &'a [f64],
) -> Program<'a> {
    let room = problem
        .samples
        .iter()
        .chain(problem.room_samples)
        .map(|x| x.room)
        .collect();
    Program {
        problem,
        vehicle,
        layout,
        z0,
        room,
        beta: 1e-3,
        t0: 1.0,
        tangent: None,
        top_speed: None,
    }
}

/// A space's joint program at 4 samples a control value (with
/// `room_rows`, room rows at 8 more), from the centre line (clamped), its
/// held control values the space's.
struct Sampled {
    samples: Vec<JointSample>,
    extra: Vec<JointSample>,
    fixed: Vec<bool>,
    z0: Vec<f64>,
    mode: LapMode,
    width_m: f64,
}

impl Sampled {
    fn new(space: &OffsetSpace, room_rows: bool) -> Sampled {
        Sampled {
            samples: space.joint_samples(&space.grid(4 * space.dim())),
            extra: if room_rows {
                space.joint_samples(&space.grid(8 * space.dim()))
            } else {
                Vec::new()
            },
            fixed: space.held_controls(),
            z0: space.clamp(&vec![0.0; space.dim()]),
            mode: space.mode(),
            width_m: space.frame().mean_width(),
        }
    }

    fn problem(&self) -> JointProblem<'_> {
        JointProblem {
            samples: &self.samples,
            controls: self.z0.len(),
            fixed: &self.fixed,
            mode: self.mode,
            width_m: self.width_m,
            room_samples: &self.extra,
            inside_m: 0.0,
        }
    }
}

/// A point with every variable moved a little off the start (control
/// values near 0, squared speeds near 1).
fn wobbled(layout: &Layout) -> Vec<f64> {
    let nz = layout.zvar.iter().flatten().count();
    (0..layout.nx)
        .map(|v| 0.05 * ((v as f64) * 0.7).sin() + if v < nz { 0.0 } else { 1.0 })
        .collect()
}

fn lap(problem: &JointProblem, vehicle: &Vehicle, z: &[f64]) -> f64 {
    let p = min_lap_time(&line_points(problem, z), vehicle, problem.mode).unwrap();
    assert!(p.status.is_optimal());
    p.lap_time_s
}

/// With every control value held the program is Algorithm 1's on that
/// line: the same lap time from another method (the conic program).
#[test]
fn a_held_line_gets_algorithm_1s_lap_time() {
    let vehicle = Vehicle::preset("f110").unwrap();
    for mode in [LapMode::Flying, LapMode::Standing] {
        let track = Track::builtin("UCB").unwrap();
        let space = OffsetSpace::new(&track, mode, None, 0.0).unwrap();
        let mut sampled = Sampled::new(&space, false);
        sampled.fixed = vec![true; space.dim()];
        let (problem, z) = (sampled.problem(), &sampled.z0);
        let line = min_time_line(&problem, &vehicle, z, 200, &|| false).unwrap();
        let reference = lap(&problem, &vehicle, z);
        assert!(line.converged, "{mode:?}");
        assert!(
            (line.lap_time_s / reference - 1.0).abs() < 1e-6,
            "{mode:?}: {} against Algorithm 1's {reference}",
            line.lap_time_s
        );
        assert_eq!(&line.z, z);
    }
}

/// With the offsets free the line gets faster than its start, its lap time
/// is Algorithm 1's on the returned line (an optimum of the joint program
/// has the optimal speeds of its line) and it stays in the room.
#[test]
fn the_free_line_is_faster_inside_the_room_and_its_time_is_algorithm_1s() {
    let vehicle = Vehicle::preset("f110").unwrap();
    for mode in [LapMode::Flying, LapMode::Standing] {
        let track = Track::builtin("UCB").unwrap();
        let space = OffsetSpace::new(&track, mode, None, 0.0).unwrap();
        let sampled = Sampled::new(&space, false);
        let (problem, z0, s, fixed) = (
            sampled.problem(),
            &sampled.z0,
            &sampled.samples,
            &sampled.fixed,
        );
        let start = lap(&problem, &vehicle, z0);
        let line = min_time_line(&problem, &vehicle, z0, 300, &|| false).unwrap();
        let retimed = lap(&problem, &vehicle, &line.z);
        assert!(
            retimed < 0.97 * start,
            "{mode:?}: {retimed} from {start} in {} iterations",
            line.iterations
        );
        assert!(
            (line.lap_time_s / retimed - 1.0).abs() < 1e-5,
            "{mode:?}: the program's {} against Algorithm 1's {retimed} ({} iterations, converged {})",
            line.lap_time_s,
            line.iterations,
            line.converged
        );
        let w = space.frame().mean_width();
        for (k, d) in offsets(s, &line.z).enumerate() {
            let (lo, hi) = s[k].room;
            assert!(
                d <= hi + 2e-6 * w && d >= lo - 2e-6 * w,
                "sample {k}: {d} outside {lo}..{hi}"
            );
        }
        for (m, f) in fixed.iter().enumerate() {
            if *f {
                assert_eq!(line.z[m], z0[m]);
            }
        }
    }
}

/// The rows' gradients and Hessians and the objective's gradient are those
/// of their values (central differences of the value-only evaluation), on
/// a line with free control values and room rows, standing and flying.
#[test]
fn the_programs_derivatives_are_those_of_its_values() {
    let vehicle = Vehicle::preset("orca").unwrap();
    for mode in [LapMode::Flying, LapMode::Standing] {
        let track = Track::builtin("ETHZ").unwrap();
        let space = OffsetSpace::new(&track, mode, Some(40), 0.0).unwrap();
        let sampled = Sampled::new(&space, true);
        let (problem, z0) = (sampled.problem(), &sampled.z0);
        let path0 = line_points(&problem, z0);
        let der = PathDerivatives::new(&path0, mode).unwrap();
        let layout = Layout::new(&problem, &der);
        let program = test_program(&problem, &vehicle, &layout, z0);
        let x = wobbled(&layout);
        let e = program.evaluate(&x, true).unwrap();
        let h = 1e-6;
        let at = |v: usize, step: f64| {
            let mut y = x.clone();
            y[v] += step;
            program.evaluate(&y, false).unwrap()
        };
        let second_at = |v: usize, step: f64| {
            let mut y = x.clone();
            y[v] += step;
            program.evaluate(&y, true).unwrap()
        };
        let mut checked = 0;
        for v in (0..layout.nx).step_by(7) {
            let (p, m) = (at(v, h), at(v, -h));
            let fd = (p.f - m.f) / (2.0 * h);
            assert!(
                (fd - e.grad[v]).abs() <= 1e-5 * (1.0 + fd.abs()),
                "objective d/dx{v}: {} vs {fd}",
                e.grad[v]
            );
            let (ps, ms) = (second_at(v, h), second_at(v, -h));
            for (i, r) in e.rows.iter().enumerate() {
                let fd = (p.rows.c[i] - m.rows.c[i]) / (2.0 * h);
                let g = r.vars.iter().position(|&u| u == v).map_or(0.0, |a| r.g[a]);
                assert!(
                    (fd - g).abs() <= 1e-5 * (1.0 + fd.abs()),
                    "{mode:?} row {i} d/dx{v}: {g} vs {fd}"
                );
                if let Some(a) = r.vars.iter().position(|&u| u == v) {
                    let nv = r.vars.len();
                    let (rp, rm) = (
                        ps.rows.iter().nth(i).unwrap(),
                        ms.rows.iter().nth(i).unwrap(),
                    );
                    for b in 0..nv {
                        let fd2 = (rp.g[b] - rm.g[b]) / (2.0 * h);
                        let hv = if r.h.is_empty() { 0.0 } else { r.h[b * nv + a] };
                        assert!(
                            (fd2 - hv).abs() <= 1e-4 * (1.0 + fd2.abs()),
                            "{mode:?} row {i} d2/dx{v}dx{}: {hv} vs {fd2}",
                            r.vars[b]
                        );
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 1000, "{checked} Hessian entries checked");
    }
}

/// A stop asked for ends the program at once, with no line.
#[test]
fn a_stop_ends_the_program_without_a_line() {
    let vehicle = Vehicle::preset("f110").unwrap();
    let track = Track::builtin("UCB").unwrap();
    let space = OffsetSpace::new(&track, LapMode::Flying, None, 0.0).unwrap();
    let sampled = Sampled::new(&space, false);
    let (problem, z0) = (sampled.problem(), &sampled.z0);
    let asked = std::cell::Cell::new(0);
    let stop = || {
        asked.set(asked.get() + 1);
        asked.get() > 3
    };
    assert!(min_time_line(&problem, &vehicle, z0, 300, &stop).is_none());
    assert_eq!(asked.get(), 4);
}

/// The dense matrix of [`Program::assemble`]'s terms, built from the rows
/// directly (no envelope, no ordering): H_f + sum lambda_i H_i + lambda_i /
/// s_i g_i g_i^T.
fn dense_newton_matrix(
    eval: &Evaluation,
    lambda: &[f64],
    slack: &[f64],
    nx: usize,
) -> Vec<Vec<f64>> {
    let mut m = vec![vec![0.0; nx]; nx];
    for &(a, b, v) in &eval.hess {
        m[a][b] += v;
    }
    for ((r, &l), &s) in eval.rows.iter().zip(lambda).zip(slack) {
        let nv = r.vars.len();
        for a in 0..nv {
            for b in 0..nv {
                let h = if r.h.is_empty() { 0.0 } else { r.h[a * nv + b] };
                m[r.vars[a]][r.vars[b]] += l * h + l / s * r.g[a] * r.g[b];
            }
        }
    }
    m
}

/// Gaussian elimination with partial pivoting.
fn dense_solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..n {
            let f = a[r][c] / a[c][c];
            if f != 0.0 {
                let (top, bottom) = a.split_at_mut(r);
                for (x, y) in bottom[0][c..].iter_mut().zip(&top[c][c..]) {
                    *x -= f * y;
                }
                b[r] -= f * b[c];
            }
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x
}

/// The Newton step through the envelope's ordering, its rows' first
/// columns and the closed lap's border is the dense matrix's: standing and
/// flying, on uniform knots and on a space with a third of its spans split
/// (control values at two spacings), every coupling of every row inside
/// the envelope (one outside would be lost or land on another entry).
#[test]
fn the_envelope_newton_step_is_the_dense_one() {
    let vehicle = Vehicle::preset("orca").unwrap();
    let track = Track::builtin("ETHZ").unwrap();
    for mode in [LapMode::Flying, LapMode::Standing] {
        let coarse = OffsetSpace::new(&track, mode, Some(40), 0.0).unwrap();
        let grid = coarse.grid(4 * coarse.dim());
        let weight: Vec<f64> = (0..grid.len())
            .map(|k| if k < grid.len() / 3 { 1.0 } else { 0.0 })
            .collect();
        let split = coarse
            .split_where(&grid, &weight, coarse.dim() / 3)
            .unwrap();
        for space in [coarse.clone(), split] {
            let sampled = Sampled::new(&space, true);
            let (problem, z0) = (sampled.problem(), &sampled.z0);
            let der = PathDerivatives::new(&line_points(&problem, z0), mode).unwrap();
            let layout = Layout::new(&problem, &der);
            if mode == LapMode::Flying {
                assert!(
                    layout.border > 0 && layout.border < 20,
                    "border {}",
                    layout.border
                );
            } else {
                assert_eq!(layout.border, 0);
            }
            let program = test_program(&problem, &vehicle, &layout, z0);
            let x = wobbled(&layout);
            let eval = program.evaluate(&x, true).unwrap();
            let rows = eval.rows.len();
            let lambda: Vec<f64> = (0..rows)
                .map(|i| 0.5 + 0.4 * (i as f64 * 0.3).sin())
                .collect();
            let slack: Vec<f64> = (0..rows)
                .map(|i| 1.0 + 0.5 * (i as f64 * 0.11).cos())
                .collect();
            let mut matrix = BorderedEnvelope::new(layout.first.clone(), layout.border);
            program.assemble(&eval, &lambda, &slack, &mut matrix);
            matrix.shift_diagonal(1e-3);
            assert!(matrix.factor(), "{mode:?}: not positive definite");
            let rhs: Vec<f64> = (0..layout.nx).map(|v| (v as f64 * 0.37).cos()).collect();
            let mut p = vec![0.0; layout.nx];
            for v in 0..layout.nx {
                p[layout.pos[v]] = rhs[v];
            }
            matrix.solve(&mut p);
            let mut dense = dense_newton_matrix(&eval, &lambda, &slack, layout.nx);
            for (v, row) in dense.iter_mut().enumerate() {
                row[v] += 1e-3;
            }
            let reference = dense_solve(dense, rhs);
            let scale = reference.iter().fold(0.0f64, |m, r| m.max(r.abs()));
            for v in 0..layout.nx {
                assert!(
                    (p[layout.pos[v]] - reference[v]).abs() <= 1e-8 * scale,
                    "{mode:?}, {} control values, variable {v}: {} vs {}",
                    space.dim(),
                    p[layout.pos[v]],
                    reference[v]
                );
            }
        }
    }
}

/// A start outside the room (the centre line moved towards one edge past
/// it) ends inside it, `inside_m` in, faster than the centre line: the
/// slacks let the rows start violated.
#[test]
fn a_start_outside_the_room_ends_inside_it() {
    let vehicle = Vehicle::preset("f110").unwrap();
    let track = Track::builtin("UCB").unwrap();
    for mode in [LapMode::Flying, LapMode::Standing] {
        let space = OffsetSpace::new(&track, mode, None, 0.0).unwrap();
        let sampled = Sampled::new(&space, false);
        let (s, fixed, w) = (&sampled.samples, &sampled.fixed, sampled.width_m);
        let centre = &sampled.z0;
        // Moved by 0.6 of the mean width: outside at most samples.
        let z0: Vec<f64> = centre
            .iter()
            .zip(fixed)
            .map(|(z, f)| if *f { *z } else { z + 0.6 * w })
            .collect();
        let outside = offsets(s, &z0)
            .zip(s)
            .filter(|(d, x)| *d > x.room.1)
            .count();
        assert!(
            outside > s.len() / 2,
            "{mode:?}: {outside} of {} outside",
            s.len()
        );
        let inside_m = 1e-3 * w;
        let problem = JointProblem {
            inside_m,
            ..sampled.problem()
        };
        let line = min_time_line(&problem, &vehicle, &z0, 300, &|| false).unwrap();
        assert!(line.converged, "{mode:?}: {} iterations", line.iterations);
        for (k, d) in offsets(s, &line.z).enumerate() {
            let (lo, hi) = s[k].room;
            assert!(
                d <= hi - inside_m + 1e-6 * w && d >= lo + inside_m - 1e-6 * w,
                "{mode:?} sample {k}: {d} outside {lo}..{hi} less {inside_m}"
            );
        }
        let retimed = lap(&problem, &vehicle, &line.z);
        let centre_lap = lap(&problem, &vehicle, centre);
        assert!(
            retimed < 0.97 * centre_lap,
            "{mode:?}: {retimed} against the centre line's {centre_lap}"
        );
    }
}

/// From the centre line the program converges within the joint polish's
/// iterations on the paper's tracks, flying and standing, to a line whose
/// lap time is Algorithm 1's on it (40-53 iterations). With the residual
/// |c + s| capped at 1e4 x max(theta0, 1e-4) (1 where the start violates
/// no row, summed over tens of thousands of rows) ETHZ's flying lap sat at
/// the cap with steps of 1e-2 and had not converged after 200 iterations;
/// IPOPT's cap, 1e4 x max(1, theta0), lets it take full steps.
#[test]
fn the_program_converges_from_the_centre_line_on_the_paper_tracks() {
    let vehicle = Vehicle::preset("orca").unwrap();
    for name in ["ETHZ", "ETHZMobil"] {
        let track = Track::builtin(name).unwrap();
        for mode in [LapMode::Flying, LapMode::Standing] {
            let space = OffsetSpace::new(&track, mode, None, 0.0).unwrap();
            let sampled = Sampled::new(&space, true);
            let problem = JointProblem {
                inside_m: 1e-3 * sampled.width_m,
                ..sampled.problem()
            };
            let line = min_time_line(&problem, &vehicle, &sampled.z0, 200, &|| false).unwrap();
            let retimed = lap(&problem, &vehicle, &line.z);
            assert!(
                line.converged,
                "{name} {mode:?}: {} iterations, {} s",
                line.iterations, line.lap_time_s
            );
            assert!(
                (line.lap_time_s / retimed - 1.0).abs() < 1e-5,
                "{name} {mode:?}: the program's {} against Algorithm 1's {retimed}",
                line.lap_time_s
            );
        }
    }
}
