//! Algorithm 1 on the ETHZ center-line candidate at N = 100, 1000, 3000,
//! 10 000, 40 000 path points, standing start and flying lap (the paper's car); and on
//! a Monza line, flying, at N = 200, 1000, 3000 for a plain full-size car,
//! the GT preset without its power limit (drag, downforce, top speed,
//! ellipse, force caps: one convex solve) and the GT preset with it (a
//! sequence of solves, counted).
//!
//! `cargo bench --bench laptime`
//!
//! For instruction counts, one case alone (a warm-up solve, then one solve
//! counted by callgrind through the `measured_solve` toggle):
//! `LAPTIME_CASE=ethz/flying/1000 valgrind --tool=callgrind
//! --toggle-collect='*measured_solve*' target/release/deps/laptime-HASH`
//! (cases: `ethz/{standing,flying}/N`, `monza/{plain,gt_convex,gt_power}/N`;
//! `LAPTIME_REPEAT=k` times k more solves of the case and prints the mean;
//! the solver is the default (the reduced method of
//! `src/laptime/reduced.rs`, its fallbacks the conic methods);
//! `LAPTIME_SOLVER=banded` solves with the banded interior-point method on
//! the conic program, `LAPTIME_SOLVER=crossover` with the reduced method
//! finished by the active-set crossover of `src/laptime/active_set.rs` (the
//! reporting settings), `LAPTIME_SOLVER=windows` with the apex-window method
//! of `src/laptime/windows.rs`, `LAPTIME_SOLVER=clarabel` with Clarabel (the
//! reduced method's starting sweep alone is `reduced::Program::sweep` in
//! callgrind's inclusive counts).
//!
//! `cargo bench --bench laptime -- compare`: Clarabel and the default on
//! every case, a table of lap times, iterations and milliseconds per solve.

use criterion::{BenchmarkId, Criterion};
use raceline::candidate::CandidateSpace;
use raceline::geometry::Point;
use raceline::laptime::{
    min_lap_time, min_lap_time_with, reduced_fallbacks, reduced_warm_misses, LapMode,
    SolverSettings, SpeedProfile,
};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use std::hint::black_box;
use std::time::Duration;

const ETHZ_POINTS: [usize; 5] = [100, 1000, 3000, 10_000, 40_000];
const MONZA_POINTS: [usize; 3] = [200, 1000, 3000];

/// A fixed, feasible, non-trivial line: alternate offsets at half the bound.
fn line(track: &str, n: usize, mode: LapMode) -> Vec<Point> {
    let track = Track::builtin(track).expect("built-in track");
    let space = CandidateSpace::for_track(&track).expect("nodes");
    let w: Vec<f64> = (0..space.dim())
        .map(|i| if i % 2 == 0 { 0.5 } else { -0.5 } * space.upper()[i])
        .collect();
    space.line(&w, n, mode).expect("line").path()
}

/// The Monza vehicles: a plain car, the GT preset without and with its power limit.
fn monza_vehicles() -> Vec<(&'static str, Vehicle)> {
    let gt = Vehicle::preset("gt").expect("preset");
    vec![
        (
            "plain",
            Vehicle::new("car", 1300.0, 1.475, 0.984).expect("valid"),
        ),
        (
            "gt_convex",
            Vehicle {
                power_max: None,
                ..gt.clone()
            },
        ),
        ("gt_power", gt),
    ]
}

fn report(case: &str, p: &SpeedProfile) {
    eprintln!(
        "{case}: lap {:.6} s, {} convex solves, {} iterations, {:?}",
        p.lap_time_s, p.convex_solves, p.iterations, p.status
    );
}

fn algorithm1(c: &mut Criterion) {
    let vehicle = Vehicle::orca();
    let mut group = c.benchmark_group("algorithm1_ethz");
    for mode in [LapMode::Standing, LapMode::Flying] {
        for n in ETHZ_POINTS {
            let path = line("ETHZ", n, mode);
            let p = min_lap_time(&path, &vehicle, mode).expect("solve");
            report(&format!("ETHZ {mode:?} N={n}"), &p);
            group.sample_size(if n >= 10_000 {
                10
            } else if n >= 1000 {
                20
            } else {
                50
            });
            group.bench_with_input(
                BenchmarkId::new(format!("{mode:?}").to_lowercase(), n),
                &path,
                |b, path| b.iter(|| min_lap_time(black_box(path), &vehicle, mode).expect("solve")),
            );
        }
    }
    group.finish();
}

fn vehicle_terms(c: &mut Criterion) {
    let vehicles = monza_vehicles();
    let mut group = c.benchmark_group("algorithm1_monza_flying");
    group.sample_size(10);
    for n in MONZA_POINTS {
        let path = line("Monza", n, LapMode::Flying);
        for (name, vehicle) in &vehicles {
            let p = min_lap_time(&path, vehicle, LapMode::Flying).expect("solve");
            report(&format!("Monza {name} N={n}"), &p);
            group.bench_with_input(BenchmarkId::new(*name, n), &path, |b, path| {
                b.iter(|| min_lap_time(black_box(path), vehicle, LapMode::Flying).expect("solve"))
            });
        }
    }
    group.finish();
}

/// The solver of `LAPTIME_SOLVER` (`reduced` or unset: the default;
/// `banded`, `clarabel`, `crossover`, `windows`).
fn case_settings() -> SolverSettings {
    let default = SolverSettings::default();
    match std::env::var("LAPTIME_SOLVER").unwrap_or_default().as_str() {
        "" | "reduced" => default,
        "banded" => SolverSettings {
            reduced: false,
            ..default
        },
        "clarabel" => SolverSettings::clarabel(default.tolerance),
        "crossover" => SolverSettings::reporting(),
        "windows" => SolverSettings {
            windows: true,
            ..default
        },
        other => panic!(
            "LAPTIME_SOLVER is reduced (the default), banded, clarabel, crossover or windows, got {other}"
        ),
    }
}

/// The solve that callgrind counts (`--toggle-collect='*measured_solve*'`).
#[inline(never)]
fn measured_solve(path: &[Point], vehicle: &Vehicle, mode: LapMode) -> SpeedProfile {
    min_lap_time_with(black_box(path), vehicle, mode, &case_settings()).expect("solve")
}

/// One case of `LAPTIME_CASE`: a warm-up solve (the solver cache filled, as
/// in an optimisation run), then the counted one.
fn single_case(case: &str) {
    let parts: Vec<&str> = case.split('/').collect();
    let [track, kind, n] = parts[..] else {
        panic!("LAPTIME_CASE is track/kind/N, got {case}");
    };
    let n: usize = n.parse().expect("N");
    let (track, vehicle, mode) = match track {
        "ethz" => (
            "ETHZ",
            Vehicle::orca(),
            kind.parse::<LapMode>().expect("standing or flying"),
        ),
        "monza" => {
            let (_, v) = monza_vehicles()
                .into_iter()
                .find(|(name, _)| *name == kind)
                .expect("plain, gt_convex or gt_power");
            ("Monza", v, LapMode::Flying)
        }
        _ => panic!("track is ethz or monza, got {track}"),
    };
    let path = line(track, n, mode);
    min_lap_time_with(&path, &vehicle, mode, &case_settings()).expect("solve");
    report(case, &measured_solve(&path, &vehicle, mode));
    if let Ok(k) = std::env::var("LAPTIME_REPEAT") {
        let k: u32 = k.parse().expect("LAPTIME_REPEAT is a count");
        let t0 = std::time::Instant::now();
        for _ in 0..k {
            black_box(
                min_lap_time_with(black_box(&path), &vehicle, mode, &case_settings())
                    .expect("solve"),
            );
        }
        eprintln!(
            "{case}: {:.3} ms per solve; reduced solves without a warm start or its certificate so far: {}",
            t0.elapsed().as_secs_f64() * 1e3 / k as f64,
            reduced_warm_misses()
        );
    }
}

/// The banded interior-point method against Clarabel on every case: lap
/// times, their relative difference, iterations and milliseconds per solve
/// (the mean of `repeat` solves after a warm-up), and the solves the banded
/// method handed to Clarabel.
fn compare() {
    let repeat: u32 = std::env::var("LAPTIME_REPEAT")
        .ok()
        .and_then(|k| k.parse().ok())
        .unwrap_or(10);
    let default = SolverSettings::default();
    let clarabel = SolverSettings::clarabel(SolverSettings::default().tolerance);
    let mut cases: Vec<(String, Vec<Point>, Vehicle, LapMode)> = Vec::new();
    for mode in [LapMode::Standing, LapMode::Flying] {
        for n in ETHZ_POINTS {
            let name = format!("ETHZ orca {mode:?} N={n}").to_lowercase();
            cases.push((name, line("ETHZ", n, mode), Vehicle::orca(), mode));
        }
    }
    for n in MONZA_POINTS {
        let path = line("Monza", n, LapMode::Flying);
        for (name, vehicle) in monza_vehicles() {
            let case = format!("Monza {name} flying N={n}");
            cases.push((case, path.clone(), vehicle, LapMode::Flying));
        }
    }
    println!("| case | lap, Clarabel (s) | lap, default (s) | relative difference | iterations Clarabel / default | ms per solve Clarabel / default | speed-up | reduced fallbacks / warm misses |");
    println!("|---|---|---|---|---|---|---|---|");
    for (name, path, vehicle, mode) in &cases {
        let timed = |settings: &SolverSettings| {
            let p = min_lap_time_with(path, vehicle, *mode, settings).expect("solve");
            let t0 = std::time::Instant::now();
            for _ in 0..repeat {
                black_box(
                    min_lap_time_with(black_box(path), vehicle, *mode, settings).expect("solve"),
                );
            }
            (p, t0.elapsed().as_secs_f64() * 1e3 / f64::from(repeat))
        };
        let (pc, tc) = timed(&clarabel);
        let before = (reduced_fallbacks(), reduced_warm_misses());
        let (pb, tb) = timed(&default);
        let fallbacks = reduced_fallbacks() - before.0;
        let misses = reduced_warm_misses() - before.1;
        println!(
            "| {name} | {:.7} | {:.7} | {:.1e} | {} / {} | {tc:.2} / {tb:.2} | {:.1}x | {fallbacks} / {misses} |",
            pc.lap_time_s,
            pb.lap_time_s,
            (pb.lap_time_s - pc.lap_time_s).abs() / pc.lap_time_s,
            pc.iterations,
            pb.iterations,
            tc / tb,
        );
    }
}

fn main() {
    if let Ok(case) = std::env::var("LAPTIME_CASE") {
        single_case(&case);
        return;
    }
    if std::env::args().any(|a| a == "compare") {
        compare();
        return;
    }
    let mut c = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    algorithm1(&mut c);
    vehicle_terms(&mut c);
    c.final_summary();
}
