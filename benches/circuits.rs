//! The racing line of the six built-in full-size circuits against TU Munich's
//! minimum-curvature line (the line teams use today): `method = auto`
//! (minimum curvature, then minimum time with the exact gradient), flying
//! lap, margin 0.6 m, a 1250 kg car, the default 900 L-BFGS iterations. Both
//! lines are timed by Algorithm 1 on the returned line's M points and on 4M;
//! the edge distance is checked independently (brute force, 10x the
//! returned points, against the edges made from the track file alone).
//!
//! Then `method = mincurv` (TU Munich's method, item 5 of issue 25) against
//! the same TUM line at its own 4M points, and with `CIRCUITS_BO=1` the
//! paper's `bo` (EI, seed 0, flying), which searches offset lines around
//! the minimum-curvature line on these circuits.
//!
//! `cargo bench --bench circuits` (about eight minutes on 2 cores; `CIRCUITS_ITERATIONS=k` for another budget, `CIRCUITS_EFFORT=low|normal|high` for another effort). Prints the
//! README's table and writes `docs/bench/circuits.json`.

use raceline::geometry::{Point, Spline2};
use raceline::laptime::{min_lap_time, LapMode};
use raceline::offset::TrackRegion;
use raceline::optimize::offset_line::POLISH_SAMPLES_PER_CONTROL;
use raceline::optimize::{Method, Optimization, OptimizeOptions};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use serde_json::json;

const CIRCUITS: [&str; 6] = [
    "Monza",
    "Silverstone",
    "Spielberg",
    "Hockenheim",
    "Norisring",
    "BrandsHatch",
];

/// The TUM line of a circuit (`tracks/tumftm/racelines/`).
fn tum_line(name: &str) -> Vec<Point> {
    let path = format!(
        "{}/tracks/tumftm/racelines/{name}_mincurv.csv",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(path).expect("TUM line");
    raceline::csv::read_path(&text).expect("TUM line").points
}

/// Re-samples a closed path to n points along a periodic chord-length spline.
fn resample(points: &[Point], n: usize) -> Vec<Point> {
    Spline2::periodic(points)
        .resample_closed(n)
        .iter()
        .map(|p| p.pos)
        .collect()
}

fn main() {
    let car = Vehicle::new("car", 1250.0, 1.4, 1.6).expect("a valid car");
    // The defaults (method auto, flying lap, 450 iterations) and the margin.
    let options = OptimizeOptions {
        margin_m: 0.6,
        iterations: std::env::var("CIRCUITS_ITERATIONS")
            .ok()
            .and_then(|v| v.parse().ok()),
        effort: std::env::var("CIRCUITS_EFFORT")
            .ok()
            .map(|v| v.parse().expect("CIRCUITS_EFFORT: low, normal or high"))
            .unwrap_or_default(),
        ..OptimizeOptions::default()
    };
    println!("| circuit | ours at N (s) | ours at M (s) | ours at 4M (s) | TUM at M (s) | TUM at 4M (s) | ours / TUM (4M) | closest to an edge (m) | points N / M | wall time (s) |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    let mut ratios = Vec::new();
    // `cargo bench --bench circuits -- Monza Norisring`: only those.
    let only: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    for name in CIRCUITS {
        if !only.is_empty() && !only.iter().any(|o| o.eq_ignore_ascii_case(name)) {
            continue;
        }
        let track = Track::builtin(name).expect("built-in circuit");
        let result = Optimization::new(&track, &car, &options)
            .run()
            .expect("a line");
        // N: the points of the final descent (the polish); M: the returned
        // line's (16 per control value, or more where the time on 4M still
        // differs by more than 0.1 %).
        let m = result.raceline.points.len();
        let n = POLISH_SAMPLES_PER_CONTROL * result.nodes.len();
        let line: Vec<Point> = result
            .raceline
            .points
            .iter()
            .map(|p| [p.x_m, p.y_m])
            .collect();
        let edge = TrackRegion::of_track(&track, 8).min_edge_distance(&resample(&line, 10 * m));
        let tum = tum_line(name);
        let tum_time = |k: usize| {
            min_lap_time(&resample(&tum, k), &car, LapMode::Flying)
                .expect("TUM line timed")
                .lap_time_s
        };
        let (tum_m, tum_4m) = (tum_time(m), tum_time(4 * m));
        let ours_4m = result.lap_time_check_s.expect("the 4x check");
        let ratio = ours_4m / tum_4m;
        ratios.push(ratio);
        println!(
            "| {name} | {:.3} | {:.3} | {ours_4m:.3} | {tum_m:.3} | {tum_4m:.3} | {ratio:.4} | {edge:.3} | {n} / {m} | {:.1} |",
            result.lap_time_s, result.lap_time_fine_s, result.wall_time_s
        );
        rows.push(json!({
            "circuit": name, "lap_time_s": result.lap_time_s, "lap_time_fine_s": result.lap_time_fine_s,
            "lap_time_check_s": ours_4m, "tum_s": tum_m, "tum_4x_s": tum_4m, "ratio_4x": ratio,
            "min_edge_distance_m": edge, "points": n, "fine_points": m,
            "iterations": result.history.len(), "wall_time_s": result.wall_time_s,
            "search": result.search,
        }));
    }
    let mut mincurv_ratios = Vec::new();
    println!("\n| circuit | mincurv at 4M (s) | TUM at 4M (s) | mincurv / TUM | closest to an edge (m) | bo at 4M (s) | bo searched |");
    println!("|---|---|---|---|---|---|---|");
    for row in rows.iter_mut() {
        let name = row["circuit"].as_str().expect("a name").to_string();
        let track = Track::builtin(&name).expect("built-in circuit");
        let timed = |method: Method| {
            let o = OptimizeOptions {
                method,
                lap: Some(LapMode::Flying),
                ..options.clone()
            };
            Optimization::new(&track, &car, &o).run().expect("a line")
        };
        let mc = timed(Method::Mincurv);
        let m = mc.raceline.points.len();
        let line: Vec<Point> = mc.raceline.points.iter().map(|p| [p.x_m, p.y_m]).collect();
        let edge = TrackRegion::of_track(&track, 8).min_edge_distance(&resample(&line, 10 * m));
        let tum = min_lap_time(&resample(&tum_line(&name), 4 * m), &car, LapMode::Flying)
            .expect("TUM line timed")
            .lap_time_s;
        let ours = mc.lap_time_check_s.expect("the 4x check");
        mincurv_ratios.push(ours / tum);
        let bo = (std::env::var("CIRCUITS_BO").is_ok()).then(|| timed(Method::Bo));
        let bo_4m = bo.as_ref().and_then(|r| r.lap_time_check_s);
        let bo_space = bo.as_ref().map(|r| r.search_space);
        println!(
            "| {name} | {ours:.3} | {tum:.3} | {:.4} | {edge:.3} | {} | {} |",
            ours / tum,
            bo_4m.map_or("-".into(), |t| format!("{t:.3}")),
            bo_space.map_or("-".into(), |s| format!("{s:?}").to_lowercase()),
        );
        row["mincurv_check_s"] = json!(ours);
        row["mincurv_tum_4x_s"] = json!(tum);
        row["mincurv_ratio_4x"] = json!(ours / tum);
        row["mincurv_min_edge_distance_m"] = json!(edge);
        row["mincurv_wall_time_s"] = json!(mc.wall_time_s);
        if let Some(r) = &bo {
            row["bo_check_s"] = json!(r.lap_time_check_s);
            row["bo_search_space"] = json!(r.search_space);
            row["bo_wall_time_s"] = json!(r.wall_time_s);
        }
    }
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    println!(
        "\nmean ours / TUM at 4M points: {mean:.4} ({:+.2} %); reduced solves whose warm start missed: {}; solves the reduced method gave to the conic methods: {}, the banded method to Clarabel: {}",
        100.0 * (mean - 1.0),
        raceline::laptime::reduced_warm_misses(),
        raceline::laptime::reduced_fallbacks(),
        raceline::laptime::banded_fallbacks()
    );
    let mincurv_mean = mincurv_ratios.iter().sum::<f64>() / mincurv_ratios.len() as f64;
    println!("mean mincurv / TUM at 4M points: {mincurv_mean:.4}");
    let out = json!({"car": car, "margin_m": 0.6, "iterations": options.iteration_budget(), "rows": rows, "mean_ratio_4x": mean, "mincurv_mean_ratio_4x": mincurv_mean});
    if !only.is_empty() {
        return;
    }
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/bench/circuits.json");
    std::fs::write(path, serde_json::to_string_pretty(&out).expect("JSON")).expect("write");
}
