//! Properties every speed profile must have, on paths of every kind: the
//! paper's tracks with random offsets, a full-size circuit, sharp polylines
//! and long straights.

use raceline::candidate::CandidateSpace;
use raceline::geometry::Point;
use raceline::laptime::{
    active_set_fallbacks, min_lap_time, min_lap_time_with, min_lap_time_with_gradient,
    window_fallbacks, LapMode, LaptimeError, SolverMethod, SolverSettings, SpeedProfile,
};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Uniform offsets within the bounds of every node.
fn random_offsets(cs: &CandidateSpace, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..cs.dim())
        .map(|i| rng.random_range(cs.lower()[i]..cs.upper()[i]))
        .collect()
}

fn paths() -> Vec<(String, Vec<Point>, Vehicle, LapMode)> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut out = Vec::new();
    for (name, veh) in [
        ("ETHZ", Vehicle::orca()),
        ("ETHZMobil", Vehicle::orca()),
        ("UCB", Vehicle::f110()),
    ] {
        let t = Track::builtin(name).unwrap();
        let cs = CandidateSpace::for_track(&t).unwrap();
        for k in 0..3 {
            let w = random_offsets(&cs, &mut rng);
            for mode in [LapMode::Standing, LapMode::Flying] {
                let n = [100, 250, 60][k];
                out.push((
                    format!("{name}-{k}-{mode:?}"),
                    cs.line(&w, n, mode).unwrap().path(),
                    veh.clone(),
                    mode,
                ));
            }
        }
    }
    let monza = Track::builtin("Monza").unwrap();
    let racecar = Vehicle::new("car", 750.0, 1.6, 1.4).unwrap();
    out.push((
        "Monza-center".into(),
        monza.center_line.clone(),
        racecar.clone(),
        LapMode::Standing,
    ));
    let cs = CandidateSpace::for_track(&monza).unwrap();
    out.push((
        "Monza-flying".into(),
        cs.line(&vec![0.0; cs.dim()], 300, LapMode::Flying)
            .unwrap()
            .path(),
        racecar.clone(),
        LapMode::Flying,
    ));
    // A square polyline with sharp corners, 1 km straight, then a tight turn.
    let mut square = Vec::new();
    for c in 0..4 {
        for k in 0..25 {
            let f = k as f64 / 25.0;
            square.push(match c {
                0 => [10.0 * f, 0.0],
                1 => [10.0, 10.0 * f],
                2 => [10.0 - 10.0 * f, 10.0],
                _ => [0.0, 10.0 - 10.0 * f],
            });
        }
    }
    out.push((
        "square-standing".into(),
        square.clone(),
        Vehicle::f110(),
        LapMode::Standing,
    ));
    out.push((
        "square-flying".into(),
        square,
        Vehicle::f110(),
        LapMode::Flying,
    ));
    let mut long: Vec<Point> = (0..90).map(|i| [1000.0 * i as f64 / 89.0, 0.0]).collect();
    long.extend((1..=10).map(|i| {
        let a = std::f64::consts::PI * i as f64 / 10.0;
        [1000.0 + 20.0 * a.sin(), 20.0 - 20.0 * a.cos()]
    }));
    out.push(("straight-hairpin".into(), long, racecar, LapMode::Standing));
    out
}

fn check(name: &str, p: &SpeedProfile, v: &Vehicle) {
    assert!(p.status.is_optimal(), "{name}: {:?}", p.status);
    let fmax = v.max_force();
    let tol = 1e-5;
    for j in 0..p.segment_time_s.len() {
        // Friction limit: v^2 |kappa| <= mu g at every segment midpoint.
        let lat = p.segment_speed_mps[j].powi(2) * p.segment_curvature_radpm[j].abs();
        assert!(
            lat <= v.mu * v.g * (1.0 + tol) + 1e-9,
            "{name} segment {j}: {lat} m/s^2"
        );
        // Friction circle and drive cap.
        let f = p.force_long_n[j].hypot(p.force_lat_n[j]);
        assert!(
            f <= fmax * (1.0 + tol),
            "{name} segment {j}: |F| = {f} > {fmax}"
        );
        assert!(
            p.force_long_n[j] <= v.max_drive_force() * (1.0 + tol),
            "{name} segment {j}"
        );
        assert!(p.segment_time_s[j] > 0.0);
    }
    // The lap time is the sum of the segment times, and the last time stamp.
    let sum: f64 = p.segment_time_s.iter().sum();
    assert!((sum - p.lap_time_s).abs() < 1e-9 * p.lap_time_s, "{name}");
    assert!((p.time_s.last().unwrap() - p.lap_time_s).abs() < 1e-9 * p.lap_time_s);
    assert!(p.speed_mps.iter().all(|s| s.is_finite() && *s >= 0.0));
    if p.mode == LapMode::Standing {
        assert_eq!(p.speed_mps[0], 0.0, "{name}: standing start");
    } else {
        // Flying: the lap ends at the speed it started with.
        assert!(p.speed_mps[0] > 0.0);
    }
}

#[test]
fn profiles_respect_the_friction_circle_the_drive_cap_and_add_up() {
    for (name, path, v, mode) in paths() {
        let p = min_lap_time(&path, &v, mode).unwrap();
        check(&name, &p, &v);
    }
}

#[test]
fn more_grip_never_makes_a_lap_slower() {
    for (name, path, v, mode) in paths().into_iter().step_by(3) {
        let base = min_lap_time(&path, &v, mode).unwrap().lap_time_s;
        let grippy = Vehicle {
            mu: 1.3,
            ..v.clone()
        };
        let faster = min_lap_time(&path, &grippy, mode).unwrap().lap_time_s;
        assert!(faster <= base * (1.0 + 1e-7), "{name}: {faster} > {base}");
        // Scaling mu by k scales every force limit, so all speeds by sqrt(k):
        // the lap time by 1/sqrt(k) exactly (a similarity of the program).
        assert!(
            (faster - base / 1.3f64.sqrt()).abs() < 1e-5 * base,
            "{name}"
        );
    }
}

#[test]
fn flying_lap_beats_a_standing_lap_on_the_same_closed_line() {
    // A flying lap never starts from zero: on the same closed line it is faster
    // than a standing lap on that line opened at its first point.
    let t = Track::builtin("ETHZ").unwrap();
    let cs = CandidateSpace::for_track(&t).unwrap();
    let line = cs.line(&vec![0.0; cs.dim()], 200, LapMode::Flying).unwrap();
    let mut open = line.path();
    open.push(open[0]);
    let flying = min_lap_time(&line.path(), &Vehicle::orca(), LapMode::Flying).unwrap();
    let standing = min_lap_time(&open, &Vehicle::orca(), LapMode::Standing).unwrap();
    assert!(flying.lap_time_s < standing.lap_time_s);
}

#[test]
fn bad_paths_are_errors_with_a_reason() {
    let v = Vehicle::orca();
    let e = min_lap_time(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], &v, LapMode::Standing).unwrap_err();
    assert_eq!(e, LaptimeError::TooFewPoints { needed: 4, got: 3 });
    let mut p: Vec<Point> = (0..10).map(|i| [i as f64, 0.0]).collect();
    p[4][1] = f64::NAN;
    assert_eq!(
        min_lap_time(&p, &v, LapMode::Standing).unwrap_err(),
        LaptimeError::NonFinite(4)
    );
    p[4] = p[3];
    let e = min_lap_time(&p, &v, LapMode::Standing).unwrap_err();
    assert_eq!(e, LaptimeError::ZeroLengthSegment(3, 4));
    assert!(e.to_string().contains("coincide"));
    let bad = Vehicle { mass: -1.0, ..v };
    let q: Vec<Point> = (0..10).map(|i| [i as f64, 0.0]).collect();
    assert!(matches!(
        min_lap_time(&q, &bad, LapMode::Standing),
        Err(LaptimeError::Vehicle(_))
    ));
}

#[test]
fn speeds_converge_to_the_friction_limit_of_the_splines_own_curvature() {
    // An independent curvature: the candidate spline's analytic one at each
    // point (the program only sees finite differences of the points). The
    // discretisation lets a coarse profile exceed it in tight corners (up to
    // 4x at the paper's 100 points on random ETHZ lines); with the points
    // refined it must converge to the friction limit.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for (name, veh) in [
        ("ETHZ", Vehicle::orca()),
        ("ETHZMobil", Vehicle::orca()),
        ("UCB", Vehicle::f110()),
    ] {
        let t = Track::builtin(name).unwrap();
        let cs = CandidateSpace::for_track(&t).unwrap();
        for _ in 0..3 {
            let w = random_offsets(&cs, &mut rng);
            let worst = |n: usize| {
                let line = cs.line(&w, n, LapMode::Standing).unwrap();
                let p = min_lap_time(&line.path(), &veh, LapMode::Standing).unwrap();
                (1..n - 1)
                    .map(|j| {
                        p.speed_mps[j].powi(2) * line.samples[j].curvature().abs()
                            / (veh.mu * veh.g)
                    })
                    .fold(0.0, f64::max)
            };
            let (coarse, fine) = (worst(100), worst(2000));
            assert!(
                fine <= 1.01,
                "{name}: v^2 kappa reaches {fine} of mu g at 2000 points"
            );
            assert!(
                fine <= coarse + 1e-9,
                "{name}: {fine} at 2000 points vs {coarse} at 100"
            );
            // And the profile does use the grip: some point is near the limit.
            assert!(fine > 0.95, "{name}: {fine}");
        }
    }
}

/// The reduced method, alone and finished by the active-set crossover (the
/// reporting settings), against the conic program's banded interior-point
/// method solved tightly, on every built-in track's candidate line at a
/// third of the bounds, every preset car (drag, downforce, ellipse, top
/// speed, force caps, power's tangent sequence), standing and flying: the
/// same lap time (the reduced method at 1e-10 and the crossover: the exact
/// optimum to 1e-9) and the same exact gradient.
#[test]
fn the_reduced_solver_matches_the_conic_program_on_every_track_car_and_lap() {
    let conic = SolverSettings {
        reduced: false,
        tolerance: 1e-10,
        ..SolverSettings::default()
    };
    // Tight, as the crossover: the method's own optimum (at the settings'
    // default 1e-7 it stops, like the banded method, within that).
    let reduced = SolverSettings {
        reduced: true,
        tolerance: 1e-10,
        ..SolverSettings::default()
    };
    let crossover = SolverSettings::reporting();
    let windows = SolverSettings {
        windows: true,
        ..SolverSettings::default()
    };
    let (mut cases, fallbacks_before) = (0, active_set_fallbacks());
    let window_fallbacks_before = window_fallbacks();
    for track in Track::builtins() {
        let cs = CandidateSpace::for_track(&track).unwrap();
        let w: Vec<f64> = (0..cs.dim())
            .map(|i| 0.3 * cs.upper()[i] * ((i as f64) * 0.7).sin())
            .collect();
        for veh in Vehicle::presets() {
            for (mode, n) in [(LapMode::Standing, 100), (LapMode::Flying, 160)] {
                let path = cs.line(&w, n, mode).unwrap().path();
                let (slow, g_slow) = min_lap_time_with_gradient(&path, &veh, mode, &conic).unwrap();
                for (solver, settings, lap_tolerance) in [
                    ("reduced", &reduced, 1e-9),
                    ("crossover", &crossover, 1e-9),
                    ("windows", &windows, 1e-9),
                ] {
                    let case = format!("{} {} {mode:?} N={n} {solver}", track.name, veh.name);
                    let (fast, g_fast) =
                        min_lap_time_with_gradient(&path, &veh, mode, settings).unwrap();
                    assert!(fast.status.is_optimal(), "{case}: {:?}", fast.status);
                    let rel = (fast.lap_time_s - slow.lap_time_s).abs() / slow.lap_time_s;
                    assert!(
                        rel <= lap_tolerance,
                        "{case}: lap {} vs {}",
                        fast.lap_time_s,
                        slow.lap_time_s
                    );
                    assert_eq!(
                        fast.convex_solves, slow.convex_solves,
                        "{case}: power sequence"
                    );
                    let scale = g_slow.iter().map(|g| g[0].hypot(g[1])).fold(0.0, f64::max);
                    let worst = g_fast
                        .iter()
                        .zip(&g_slow)
                        .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
                        .fold(0.0, f64::max);
                    assert!(
                        worst <= GRADIENT_TOLERANCE * scale,
                        "{case}: gradient off by {worst} of {scale}"
                    );
                }
                cases += 1;
            }
        }
    }
    // The crossover certifies nearly every convex solve itself (the conic
    // methods take over where it does not, so the asserts above hold either
    // way); no other test of this binary uses it.
    let window_fallbacks = window_fallbacks() - window_fallbacks_before;
    eprintln!("apex-window fallbacks: {window_fallbacks} over {cases} cases");
    let fallbacks = active_set_fallbacks() - fallbacks_before;
    eprintln!("crossover fallbacks: {fallbacks} over {cases} cases");
    assert!(
        fallbacks * 20 <= cases,
        "{fallbacks} fallbacks in {cases} cases"
    );
}

/// Largest difference of the two gradients at any point, relative to the
/// largest gradient.
const GRADIENT_TOLERANCE: f64 = 5e-4;

/// A random smooth closed curve: a circle of radius 20-400 m bent by three
/// random Fourier modes, n points.
fn random_loop(rng: &mut ChaCha8Rng, n: usize) -> Vec<Point> {
    let r = rng.random_range(20.0..400.0);
    let modes: Vec<(f64, f64, f64)> = (2..5)
        .map(|k| {
            (
                k as f64,
                rng.random_range(0.0..0.25 / k as f64),
                rng.random_range(0.0..std::f64::consts::TAU),
            )
        })
        .collect();
    (0..n)
        .map(|i| {
            let t = std::f64::consts::TAU * i as f64 / n as f64;
            let rho = r
                * (1.0
                    + modes
                        .iter()
                        .map(|(k, a, p)| a * (k * t + p).sin())
                        .sum::<f64>());
            [rho * t.cos(), rho * t.sin()]
        })
        .collect()
}

/// The default solver (the reduced method, the conic methods where its
/// certificate fails) against Clarabel alone on random smooth laps, random
/// point counts (20-4000) and every preset car with random mass and axle
/// distances, standing and flying: the same answer (an error for both, or
/// lap times within 1e-7 relative at a tolerance of 1e-8).
#[test]
fn the_default_solver_agrees_with_clarabel_on_random_laps_and_cars() {
    let default = SolverSettings {
        tolerance: 1e-8,
        ..SolverSettings::default()
    };
    let clarabel = SolverSettings::clarabel(1e-8);
    let cases: usize = std::env::var("RANDOM_LAPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(40);
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let presets = ["orca", "f110", "gt", "fs"];
    let (mut worst, mut reduced, mut solved) = (0.0f64, 0, 0);
    for case in 0..cases {
        let n = rng.random_range(20..4000);
        let path = random_loop(&mut rng, n);
        let base = Vehicle::preset(presets[case % presets.len()]).unwrap();
        let scale = rng.random_range(0.5..2.0);
        let vehicle = Vehicle {
            mass: base.mass * scale,
            lf: base.lf * rng.random_range(0.6..1.6),
            lr: base.lr * rng.random_range(0.6..1.6),
            ..base
        };
        let mode = if case % 2 == 0 {
            LapMode::Flying
        } else {
            LapMode::Standing
        };
        let a = min_lap_time_with(&path, &vehicle, mode, &default);
        let b = min_lap_time_with(&path, &vehicle, mode, &clarabel);
        match (a, b) {
            (Ok(a), Ok(b)) => {
                assert!(
                    a.status.is_optimal() && b.status.is_optimal(),
                    "case {case}"
                );
                solved += 1;
                reduced += usize::from(a.solver == SolverMethod::Reduced);
                let d = (a.lap_time_s - b.lap_time_s).abs() / b.lap_time_s;
                worst = worst.max(d);
                assert!(
                    d < 1e-7,
                    "case {case} ({} N={n} {mode:?}): {} against Clarabel's {}",
                    vehicle.name,
                    a.lap_time_s,
                    b.lap_time_s
                );
            }
            (Err(_), Err(_)) => {}
            (a, b) => panic!(
                "case {case}: {:?} against Clarabel's {:?}",
                a.map(|p| p.lap_time_s),
                b.map(|p| p.lap_time_s)
            ),
        }
    }
    println!(
        "{cases} random laps: worst relative difference {worst:.1e}, {reduced} of {solved} by the reduced method"
    );
    // The default's own method answers (a fallback on every solve would
    // pass the comparison above).
    assert!(
        10 * reduced >= 9 * solved,
        "{reduced} of {solved} solves by the reduced method"
    );
}
