//! Algorithm 1 on the ETHZ center-line candidate at N = 100, 200, 400, 1000
//! path points, standing start and flying lap (the paper's car); and on a
//! Monza line, flying, for a plain full-size car, the GT preset without its
//! power limit (drag, downforce, top speed, ellipse, force caps: one convex
//! solve) and the GT preset with it (a sequence of solves, counted).
//!
//! `cargo bench --bench laptime`

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use raceline::candidate::CandidateSpace;
use raceline::geometry::Point;
use raceline::laptime::{min_lap_time, LapMode};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use std::hint::black_box;

/// A fixed, feasible, non-trivial line: alternate offsets at half the bound.
fn line(track: &str, n: usize, mode: LapMode) -> Vec<Point> {
    let track = Track::builtin(track).expect("built-in track");
    let space = CandidateSpace::for_track(&track).expect("nodes");
    let w: Vec<f64> = (0..space.dim())
        .map(|i| if i % 2 == 0 { 0.5 } else { -0.5 } * space.upper()[i])
        .collect();
    space.line(&w, n, mode).expect("line").path()
}

fn algorithm1(c: &mut Criterion) {
    let vehicle = Vehicle::orca();
    let mut group = c.benchmark_group("algorithm1_ethz");
    for mode in [LapMode::Standing, LapMode::Flying] {
        for n in [100usize, 200, 400, 1000] {
            let path = line("ETHZ", n, mode);
            let p = min_lap_time(&path, &vehicle, mode).expect("solve");
            eprintln!(
                "{mode:?} N={n}: lap {:.4} s, {} iterations, {:?}",
                p.lap_time_s, p.iterations, p.status
            );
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
    let gt = Vehicle::preset("gt").expect("preset");
    let vehicles = [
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
    ];
    let mut group = c.benchmark_group("algorithm1_monza_flying");
    group.sample_size(20);
    for n in [200usize, 1000] {
        let path = line("Monza", n, LapMode::Flying);
        for (name, vehicle) in &vehicles {
            let p = min_lap_time(&path, vehicle, LapMode::Flying).expect("solve");
            eprintln!(
                "Monza {name} N={n}: lap {:.3} s, {} convex solves, {} iterations, {:?}",
                p.lap_time_s, p.convex_solves, p.iterations, p.status
            );
            group.bench_with_input(BenchmarkId::new(*name, n), &path, |b, path| {
                b.iter(|| min_lap_time(black_box(path), vehicle, LapMode::Flying).expect("solve"))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, algorithm1, vehicle_terms);
criterion_main!(benches);
