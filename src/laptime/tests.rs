use super::*;

fn straight(len: f64, n: usize) -> Vec<Point> {
    (0..n)
        .map(|i| [len * i as f64 / (n - 1) as f64, 0.0])
        .collect()
}

#[test]
fn straight_from_standstill_takes_the_constant_acceleration_time() {
    for veh in [Vehicle::orca(), Vehicle::f110()] {
        for len in [1.0, 25.0, 1000.0] {
            let p = min_lap_time(&straight(len, 100), &veh, LapMode::Standing).unwrap();
            let exact = (2.0 * len / veh.max_acceleration()).sqrt();
            assert!(p.status.is_optimal());
            assert!(
                (p.lap_time_s - exact).abs() < 1e-3 * exact,
                "{} vs {exact}",
                p.lap_time_s
            );
        }
    }
}

#[test]
fn circle_flying_lap_runs_at_friction_limit_speed() {
    for r in [0.5, 3.0, 200.0] {
        let n = 100;
        let path: Vec<Point> = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        let veh = Vehicle::f110();
        let p = min_lap_time(&path, &veh, LapMode::Flying).unwrap();
        let v = (veh.mu * veh.g * r).sqrt();
        for s in &p.speed_mps {
            assert!((s - v).abs() < 1e-3 * v, "speed {s} vs {v}");
        }
        let t = std::f64::consts::TAU * r / v;
        assert!(
            (p.lap_time_s - t).abs() < 1e-3 * t,
            "{} vs {t}",
            p.lap_time_s
        );
    }
}

#[test]
fn a_reused_solver_gives_the_same_profile_as_a_fresh_one() {
    use crate::candidate::CandidateSpace;
    use crate::track::Track;
    // Clarabel's solver is the one reused (the banded and reduced methods
    // keep nothing between solves).
    let reused = SolverSettings::clarabel(1e-7);
    let fresh = SolverSettings {
        reuse_solver: false,
        ..reused.clone()
    };
    // Alternate tracks and vehicles of the same size so that each solve
    // reuses a solver set up for different data.
    for _ in 0..2 {
        for (name, veh) in [
            ("ETHZ", Vehicle::orca()),
            ("UCB", Vehicle::f110()),
            ("ETHZMobil", Vehicle::orca()),
        ] {
            let t = Track::builtin(name).unwrap();
            let cs = CandidateSpace::for_track(&t).unwrap();
            let path = cs
                .line(&vec![0.0; cs.dim()], 100, LapMode::Standing)
                .unwrap()
                .path();
            let a = min_lap_time_with(&path, &veh, LapMode::Standing, &reused).unwrap();
            let b = min_lap_time_with(&path, &veh, LapMode::Standing, &fresh).unwrap();
            assert!(
                (a.lap_time_s - b.lap_time_s).abs() < 1e-9 * b.lap_time_s,
                "{name}"
            );
            assert_eq!(a.status, b.status);
        }
    }
}

/// The largest difference of two gradients at any point, relative to the
/// largest of `reference`.
fn gradient_difference(gradient: &[Point], reference: &[Point]) -> f64 {
    let norm = reference
        .iter()
        .map(|g| g[0].hypot(g[1]))
        .fold(0.0, f64::max);
    gradient
        .iter()
        .zip(reference)
        .map(|(x, y)| (x[0] - y[0]).hypot(x[1] - y[1]) / norm)
        .fold(0.0, f64::max)
}

/// Both solves optimal, their lap times within 1e-8 relative.
fn assert_same_optimal_lap(a: &SpeedProfile, b: &SpeedProfile, case: &str) {
    assert!(a.status.is_optimal() && b.status.is_optimal(), "{case}");
    let rel = (a.lap_time_s - b.lap_time_s).abs() / b.lap_time_s;
    assert!(rel < 1e-8, "{case}: {} vs {}", a.lap_time_s, b.lap_time_s);
}

#[test]
fn scaling_the_standing_start_leaves_the_lap_time_and_its_gradient_unchanged() {
    use crate::candidate::CandidateSpace;
    use crate::track::Track;
    // The conic program's scales (the reduced method has none).
    let tight = SolverSettings {
        tolerance: 1e-10,
        reduced: false,
        ..SolverSettings::default()
    };
    let one_scale = SolverSettings {
        scale_standing_start: false,
        ..tight.clone()
    };
    for (name, veh) in [("ETHZ", Vehicle::orca()), ("UCB", Vehicle::f110())] {
        let t = Track::builtin(name).unwrap();
        let cs = CandidateSpace::for_track(&t).unwrap();
        let w: Vec<f64> = (0..cs.dim())
            .map(|i| 0.3 * cs.upper()[i] * (i as f64).sin())
            .collect();
        for n in [100, 1000] {
            let path = cs.line(&w, n, LapMode::Standing).unwrap().path();
            let (a, ga) =
                min_lap_time_with_gradient(&path, &veh, LapMode::Standing, &tight).unwrap();
            let (b, gb) =
                min_lap_time_with_gradient(&path, &veh, LapMode::Standing, &one_scale).unwrap();
            assert_same_optimal_lap(&a, &b, &format!("{name} N={n}"));
            // Half the gradient's own check against finite differences
            // (sensitivity.rs, 2e-4 of the largest component): the duals
            // of the two solves at 1e-10 agree to a few 1e-5 on these paths.
            let worst = gradient_difference(&ga, &gb);
            assert!(
                worst < 1e-4,
                "{name} N={n}: gradients differ by {worst:e} of the largest"
            );
        }
    }
}

#[test]
fn scaling_the_standing_start_leaves_every_presets_lap_time_unchanged_on_random_lines() {
    use crate::candidate::CandidateSpace;
    use crate::track::Track;
    use rand::{Rng, SeedableRng};
    let tight = SolverSettings {
        tolerance: 1e-10,
        power_tolerance: 1e-12,
        max_power_iterations: 200,
        reduced: false,
        ..SolverSettings::default()
    };
    let one_scale = SolverSettings {
        scale_standing_start: false,
        ..tight.clone()
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
    for veh in Vehicle::presets() {
        // The paper's cars on their small track, the full-size ones on Monza.
        let track = if veh.mass < 10.0 { "ETHZ" } else { "Monza" };
        let cs = CandidateSpace::for_track(&Track::builtin(track).unwrap()).unwrap();
        for n in [150, 600] {
            let w: Vec<f64> = (0..cs.dim())
                .map(|i| rng.random_range(-0.8..0.8) * cs.upper()[i])
                .collect();
            let path = cs.line(&w, n, LapMode::Standing).unwrap().path();
            let a = min_lap_time_with(&path, &veh, LapMode::Standing, &tight).unwrap();
            let b = min_lap_time_with(&path, &veh, LapMode::Standing, &one_scale).unwrap();
            assert_same_optimal_lap(&a, &b, &format!("{} N={n}", veh.name));
        }
    }
}

/// The reduced method on the kind of path the offset-line descent meets
/// (a smooth offset line of a circuit at 1000-2700 points, a full-size car
/// without a top speed, flying; a paper track standing): it certifies its
/// own answer (no fallback to the conic methods, which hid a start that
/// stalled at N >= 568 on such laps), and that answer is Clarabel's optimum
/// of the conic program, solved tightly and independently, with the same
/// gradient.
#[test]
fn the_reduced_method_certifies_the_descents_paths_with_clarabels_optimum() {
    use crate::candidate::CandidateSpace;
    use crate::track::Track;
    let clarabel = SolverSettings::clarabel(1e-9);
    let car = Vehicle::new("car", 1250.0, 1.4, 1.6).unwrap();
    for (name, veh, mode, n) in [
        ("Monza", car.clone(), LapMode::Flying, 1200),
        ("Monza", car.clone(), LapMode::Flying, 2700),
        ("Spielberg", car, LapMode::Flying, 2000),
        ("ETHZ", Vehicle::orca(), LapMode::Standing, 1600),
        ("UCB", Vehicle::f110(), LapMode::Standing, 550),
    ] {
        let track = Track::builtin(name).unwrap();
        let cs = CandidateSpace::for_track(&track).unwrap();
        let w: Vec<f64> = (0..cs.dim())
            .map(|i| 0.4 * cs.upper()[i] * ((i as f64) * 0.37).sin())
            .collect();
        let path = cs.line(&w, n, mode).unwrap().path();
        let case = format!("{name} {mode:?} N={n}");
        assert_reduced_matches(&path, &veh, mode, &clarabel, &case);
    }
}

/// The reduced method at 1e-10 and at the descent's 1e-6 on `path`: no
/// fallback, Clarabel's lap time (`clarabel`, solved tightly) to 1e-8 and
/// 2e-6 relative, and at 1e-10 its gradient to 5e-4 of the largest.
fn assert_reduced_matches(
    path: &[Point],
    veh: &Vehicle,
    mode: LapMode,
    clarabel: &SolverSettings,
    case: &str,
) {
    let (slow, g_slow) = min_lap_time_with_gradient(path, veh, mode, clarabel).unwrap();
    for (tolerance, lap_tolerance) in [(1e-10, 1e-8), (1e-6, 2e-6)] {
        let reduced = SolverSettings {
            reduced: true,
            tolerance,
            ..SolverSettings::default()
        };
        let der = PathDerivatives::new(path, mode).unwrap();
        let sol = socp::solve(&der, veh, &reduced).unwrap();
        assert_eq!(
            sol.fallbacks, 0,
            "{case} at {tolerance}: the reduced method fell back"
        );
        let (fast, g_fast) = min_lap_time_with_gradient(path, veh, mode, &reduced).unwrap();
        assert!(fast.status.is_optimal(), "{case}: {:?}", fast.status);
        let rel = (fast.lap_time_s - slow.lap_time_s).abs() / slow.lap_time_s;
        assert!(
            rel < lap_tolerance,
            "{case} at {tolerance}: lap {} vs Clarabel's {}",
            fast.lap_time_s,
            slow.lap_time_s
        );
        if tolerance < 1e-8 {
            let worst = gradient_difference(&g_fast, &g_slow);
            assert!(
                worst < 5e-4,
                "{case}: gradients differ by {worst:e} of the largest"
            );
        }
    }
}

/// A path the offset-line descent met: an L-BFGS iterate of the polish of
/// Norisring at 1136 points, flying, the 1250 kg car of the circuits
/// benchmark (`tests/data/norisring_descent_1136.csv`). Before the start's
/// gap floor (`reduced::START_GAP`) every such solve fell back to the
/// conic methods; now the reduced method certifies it, with Clarabel's lap
/// time and gradient.
#[test]
fn the_reduced_method_certifies_a_norisring_descent_iterate() {
    let text = include_str!("../../tests/data/norisring_descent_1136.csv");
    let path: Vec<Point> = text
        .lines()
        .skip(1)
        .map(|l| {
            let (x, y) = l.split_once(',').unwrap();
            [x.parse().unwrap(), y.parse().unwrap()]
        })
        .collect();
    assert_eq!(path.len(), 1136);
    let car = Vehicle::new("car", 1250.0, 1.4, 1.6).unwrap();
    let clarabel = SolverSettings::clarabel(1e-9);
    assert_reduced_matches(&path, &car, LapMode::Flying, &clarabel, "Norisring N=1136");
}

/// The profile names the method that answered: the default's reduced
/// method where it certifies, the banded method and Clarabel where the
/// methods before them are off, each with no fallback and the same lap
/// time (ETHZ's center line, standing and flying).
#[test]
fn the_profile_names_the_method_that_answered() {
    let track = crate::track::Track::builtin("ETHZ").unwrap();
    let vehicle = Vehicle::orca();
    for mode in [LapMode::Standing, LapMode::Flying] {
        let settings = [
            (SolverSettings::default(), SolverMethod::Reduced),
            (
                SolverSettings {
                    reduced: false,
                    ..SolverSettings::default()
                },
                SolverMethod::Banded,
            ),
            (SolverSettings::clarabel(1e-7), SolverMethod::Clarabel),
        ];
        let mut laps = Vec::new();
        for (s, method) in settings {
            let p = min_lap_time_with(&track.center_line, &vehicle, mode, &s).unwrap();
            assert_eq!(p.solver, method, "{mode:?}");
            assert_eq!(p.solver_fallbacks, 0, "{mode:?} {method:?}");
            laps.push(p.lap_time_s);
        }
        for t in &laps {
            assert!((t / laps[2] - 1.0).abs() < 1e-7, "{mode:?}: {laps:?}");
        }
    }
}
