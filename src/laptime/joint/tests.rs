use super::*;
use crate::offset::{OffsetGrid, OffsetSpace};
use crate::track::Track;

fn samples(space: &OffsetSpace, grid: &OffsetGrid) -> Vec<JointSample> {
    let room = space.room_at(grid);
    grid.frame
        .iter()
        .zip(&grid.basis)
        .zip(room)
        .map(|((f, b), room)| JointSample {
            pos: f.pos,
            normal: f.normal,
            index: b.index,
            weight: b.weight,
            room,
        })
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
        let grid = space.grid(4 * space.dim());
        let s = samples(&space, &grid);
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
        let line = min_time_line(&problem, &vehicle, &z, 200).unwrap();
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
        let s = samples(&space, &grid);
        let z0 = space.clamp(&vec![0.0; space.dim()]);
        let fixed: Vec<bool> = (0..space.dim())
            .map(|m| space.upper()[m] - space.lower()[m] < 1e-12)
            .collect();
        let problem = JointProblem {
            samples: &s,
            controls: space.dim(),
            fixed: &fixed,
            mode,
            width_m: space.frame().mean_width(),
            room_samples: &[],
        };
        let start = lap(&problem, &vehicle, &z0);
        let line = min_time_line(&problem, &vehicle, &z0, 300).unwrap();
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
        for (k, d) in offsets(&problem, &line.z).enumerate() {
            let (lo, hi) = s[k].room;
            assert!(d <= hi + 2e-6 * w && d >= lo - 2e-6 * w, "sample {k}: {d} outside {lo}..{hi}");
        }
        for (m, f) in fixed.iter().enumerate() {
            if *f {
                assert_eq!(line.z[m], z0[m]);
            }
        }
        eprintln!("{mode:?}: {start} -> {retimed} ({} iterations)", line.iterations);
    }
}
