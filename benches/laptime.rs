//! Algorithm 1 on the ETHZ center-line candidate at N = 100, 200, 400, 1000
//! path points, standing start and flying lap.
//!
//! `cargo bench --bench laptime`

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use raceline::candidate::CandidateSpace;
use raceline::laptime::{min_lap_time, LapMode};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use std::hint::black_box;

fn algorithm1(c: &mut Criterion) {
    let track = Track::builtin("ETHZ").expect("built-in track");
    let space = CandidateSpace::for_track(&track).expect("nodes");
    let vehicle = Vehicle::orca();
    // A fixed, feasible, non-trivial line: alternate offsets at half the bound.
    let w: Vec<f64> = (0..space.dim())
        .map(|i| if i % 2 == 0 { 0.5 } else { -0.5 } * space.upper()[i])
        .collect();
    let mut group = c.benchmark_group("algorithm1_ethz");
    for mode in [LapMode::Standing, LapMode::Flying] {
        for n in [100usize, 200, 400, 1000] {
            let path = space.line(&w, n, mode).expect("line").path();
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

criterion_group!(benches, algorithm1);
criterion_main!(benches);
