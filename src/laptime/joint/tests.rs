use super::*;
use crate::offset::OffsetSpace;
use crate::track::Track;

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
        let grid = space.grid(4 * space.dim());
        let s = space.joint_samples(&grid);
        let z = space.clamp(&vec![0.0; space.dim()]);
        let fixed = vec![true; space.dim()];
        let problem = JointProblem {
            samples: &s,
            controls: space.dim(),
            fixed: &fixed,
            mode,
            width_m: space.frame().mean_width(),
            room_samples: &[],
        };
        let line = min_time_line(&problem, &vehicle, &z, 200, &|| false).unwrap();
        let reference = lap(&problem, &vehicle, &z);
        assert!(line.converged, "{mode:?}");
        assert!(
            (line.lap_time_s / reference - 1.0).abs() < 1e-6,
            "{mode:?}: {} against Algorithm 1's {reference}",
            line.lap_time_s
        );
        assert_eq!(line.z, z);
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
        let grid = space.grid(4 * space.dim());
        let s = space.joint_samples(&grid);
        let z0 = space.clamp(&vec![0.0; space.dim()]);
        let fixed = space.held_controls();
        let problem = JointProblem {
            samples: &s,
            controls: space.dim(),
            fixed: &fixed,
            mode,
            width_m: space.frame().mean_width(),
            room_samples: &[],
        };
        let start = lap(&problem, &vehicle, &z0);
        let line = min_time_line(&problem, &vehicle, &z0, 300, &|| false).unwrap();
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
        for (k, d) in offsets(&s, &line.z).enumerate() {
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
        let grid = space.grid(4 * space.dim());
        let s = space.joint_samples(&grid);
        let extra_grid = space.grid(8 * space.dim());
        let extra = space.joint_samples(&extra_grid);
        let z0 = space.clamp(&vec![0.0; space.dim()]);
        let fixed = space.held_controls();
        let problem = JointProblem {
            samples: &s,
            controls: space.dim(),
            fixed: &fixed,
            mode,
            width_m: space.frame().mean_width(),
            room_samples: &extra,
        };
        let path0 = line_points(&problem, &z0);
        let der = PathDerivatives::new(&path0, mode).unwrap();
        let layout = Layout::new(&problem, &der);
        let room: Vec<(f64, f64)> = s.iter().chain(&extra).map(|x| x.room).collect();
        let program = Program {
            problem: &problem,
            vehicle: &vehicle,
            layout: &layout,
            z0: &z0,
            room,
            beta: 1e-3,
            t0: 1.0,
            tangent: None,
            top_speed: None,
        };
        // A point with every variable moved a little off the start.
        let x: Vec<f64> = (0..layout.nx)
            .map(|v| {
                let wobble = 0.05 * ((v as f64) * 0.7).sin();
                if v < layout.nx - layout.bvar.iter().flatten().count() {
                    wobble
                } else {
                    1.0 + wobble
                }
            })
            .collect();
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
    let grid = space.grid(4 * space.dim());
    let s = space.joint_samples(&grid);
    let z0 = space.clamp(&vec![0.0; space.dim()]);
    let fixed = vec![false; space.dim()];
    let problem = JointProblem {
        samples: &s,
        controls: space.dim(),
        fixed: &fixed,
        mode: LapMode::Flying,
        width_m: space.frame().mean_width(),
        room_samples: &[],
    };
    let asked = std::cell::Cell::new(0);
    let stop = || {
        asked.set(asked.get() + 1);
        asked.get() > 3
    };
    assert!(min_time_line(&problem, &vehicle, &z0, 300, &stop).is_none());
    assert_eq!(asked.get(), 4);
}
