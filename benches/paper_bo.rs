//! Algorithm 2 with the paper's settings on the paper's three tracks: 10
//! initial + 100 iterations, 5 seeds, EI / NEI / random search, lines kept on
//! the track. Prints the table of the README and writes
//! `docs/bench/paper_bo.json`, `docs/convergence_<track>.svg` (our mean best
//! lap against evaluations beside the paper's) and `docs/raceline_ETHZ.svg`.
//!
//! `cargo bench --bench paper_bo` (about a minute on 2 cores; runs are
//! sequential, so the wall time per run is that of one run alone).
//!
//! `cargo bench --bench paper_bo -- scaling [ei|nei] [evaluations...]`
//! instead times single runs on ETHZ at growing budgets (default 110, 300,
//! 1000 evaluations, EI, seed 0): seconds per run, per iteration over the
//! last ten, the best lap and the process's peak resident memory; with
//! `seeds=N` each budget runs with seeds 0..N and prints their mean best lap.
//!
//! `cargo bench --bench paper_bo -- standing [low|normal|high]` runs `auto`
//! on the paper's standing start instead, at each effort (all three by
//! default, then written to `docs/bench/standing.json`).

use raceline::optimize::{
    run_trials, Acquisition, ConvergenceBand, Effort, Method, Optimization, OptimizeOptions,
};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::Path;

/// Seeds per track and acquisition of the paper table (the paper's 5);
/// `PAPER_BO_SEEDS=N` runs N instead and then writes nothing to `docs/`
/// (a wider comparison of two versions' means).
const TRIALS: usize = 5;

/// The seeds of this run: `PAPER_BO_SEEDS`, else [`TRIALS`].
fn trials() -> usize {
    std::env::var("PAPER_BO_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&n| n > 0)
        .unwrap_or(TRIALS)
}

fn paper_curves() -> Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/paper_bo_convergence.json"
    ))
    .expect("paper curves");
    serde_json::from_str(&text).expect("JSON")
}

fn name(a: Acquisition) -> &'static str {
    match a {
        Acquisition::Ei => "EI",
        Acquisition::Nei => "NEI",
        Acquisition::Random => "random",
    }
}

/// A line chart of best lap against evaluations: ours (solid, with the 95 %
/// band) and the paper's (dashed).
fn convergence_svg(track: &str, bands: &[ConvergenceBand], paper: &Value) -> String {
    let (w, h, left, right, top, bottom) = (640.0, 400.0, 60.0, 20.0, 30.0, 45.0);
    let mut all: Vec<f64> = Vec::new();
    for b in bands {
        all.extend(b.lower.iter().chain(&b.upper).flatten());
    }
    for k in ["EI", "NEI", "random"] {
        if let Some(c) = paper[k]["best_mean_curve"].as_array() {
            all.extend(c.iter().filter_map(Value::as_f64));
        }
    }
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let n = 100.0;
    let x = |i: f64| left + (w - left - right) * i / n;
    let y = |v: f64| top + (h - top - bottom) * (hi - v) / (hi - lo);
    let colours = [("EI", "#1f77b4"), ("NEI", "#2ca02c"), ("random", "#d62728")];
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/><text x="{}" y="18" text-anchor="middle" font-size="13">{track}: best lap vs evaluations (solid: ours, 5 seeds, 95 % band; dashed: paper)</text>"#,
        w / 2.0
    );
    for k in 0..=5 {
        let v = lo + (hi - lo) * k as f64 / 5.0;
        let (x2, yy, tx, ty) = (w - right, y(v), left - 5.0, y(v) + 4.0);
        let _ = write!(
            s,
            r##"<line x1="{left}" x2="{x2}" y1="{yy}" y2="{yy}" stroke="#ddd"/><text x="{tx}" y="{ty}" text-anchor="end">{v:.2}</text>"##
        );
    }
    for i in (0..=100).step_by(20) {
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{i}</text>"#,
            x(i as f64),
            h - bottom + 16.0
        );
    }
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">evaluations</text><text x="14" y="{}" transform="rotate(-90 14 {})" text-anchor="middle">best lap time (s)</text>"#,
        (w + left) / 2.0,
        h - 8.0,
        h / 2.0,
        h / 2.0
    );
    for b in bands {
        let colour = colours
            .iter()
            .find(|c| c.0 == name(b.acquisition))
            .map_or("black", |c| c.1);
        let pts = |v: &[Option<f64>]| -> Vec<(f64, f64)> {
            v.iter()
                .enumerate()
                .filter_map(|(i, m)| m.map(|m| (x(i as f64), y(m))))
                .collect()
        };
        let upper = pts(&b.upper);
        let mut lower = pts(&b.lower);
        lower.reverse();
        let poly: Vec<String> = upper
            .iter()
            .chain(&lower)
            .map(|(a, c)| format!("{a:.1},{c:.1}"))
            .collect();
        let _ = write!(
            s,
            r#"<polygon points="{}" fill="{colour}" fill-opacity="0.15"/>"#,
            poly.join(" ")
        );
        let line: Vec<String> = pts(&b.mean)
            .iter()
            .map(|(a, c)| format!("{a:.1},{c:.1}"))
            .collect();
        let _ = write!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="2"/>"#,
            line.join(" ")
        );
        if let Some(c) = paper[name(b.acquisition)]["best_mean_curve"].as_array() {
            let line: Vec<String> = c
                .iter()
                .enumerate()
                .filter_map(|(i, v)| {
                    v.as_f64()
                        .map(|v| format!("{:.1},{:.1}", x(i as f64), y(v)))
                })
                .collect();
            let _ = write!(
                s,
                r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="1.5" stroke-dasharray="5,4"/>"#,
                line.join(" ")
            );
        }
    }
    for (k, (label, colour)) in colours.iter().enumerate() {
        let yy = top + 15.0 + 16.0 * k as f64;
        let _ = write!(
            s,
            r#"<line x1="{}" x2="{}" y1="{yy}" y2="{yy}" stroke="{colour}" stroke-width="2"/><text x="{}" y="{}">{label}</text>"#,
            w - 150.0,
            w - 125.0,
            w - 120.0,
            yy + 4.0
        );
    }
    s.push_str("</svg>\n");
    s
}

/// The track edges and a racing line coloured by speed.
fn raceline_svg(track: &Track, line: &raceline::optimize::RacingLine, title: &str) -> String {
    let center = track.center_polyline();
    let mut left = Vec::new();
    let mut right = Vec::new();
    for (i, &th) in center.arc_lengths().iter().enumerate() {
        let nrm = center.left_normal(th, 1e-3);
        let p = track.center_line[i];
        left.push([
            p[0] + track.width_left[i] * nrm[0],
            p[1] + track.width_left[i] * nrm[1],
        ]);
        right.push([
            p[0] - track.width_right[i] * nrm[0],
            p[1] - track.width_right[i] * nrm[1],
        ]);
    }
    let all: Vec<[f64; 2]> = left.iter().chain(&right).copied().collect();
    let (x0, x1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p[0]), a.1.max(p[0]))
    });
    let (y0, y1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p[1]), a.1.max(p[1]))
    });
    let scale = 700.0 / (x1 - x0).max(y1 - y0);
    let (w, h) = ((x1 - x0) * scale + 40.0, (y1 - y0) * scale + 70.0);
    let tx = |p: [f64; 2]| (20.0 + (p[0] - x0) * scale, 50.0 + (y1 - p[1]) * scale);
    let path = |pts: &[[f64; 2]]| -> String {
        pts.iter()
            .map(|&p| {
                let (a, b) = tx(p);
                format!("{a:.1},{b:.1}")
            })
            .collect::<Vec<_>>()
            .join(" ")
    };
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" font-family="sans-serif" font-size="13"><rect width="100%" height="100%" fill="white"/><text x="20" y="22">{title}</text>"#
    );
    for e in [&left, &right] {
        let _ = write!(
            s,
            r##"<polygon points="{}" fill="none" stroke="#444" stroke-width="1.5"/>"##,
            path(e)
        );
    }
    let vmax = line.points.iter().map(|p| p.speed_mps).fold(0.0, f64::max);
    let vmin = line
        .points
        .iter()
        .map(|p| p.speed_mps)
        .skip(5)
        .fold(f64::INFINITY, f64::min);
    for seg in line.points.windows(2) {
        let f = ((seg[0].speed_mps - vmin) / (vmax - vmin)).clamp(0.0, 1.0);
        let (r, g, b) = (
            (255.0 * f) as u8,
            (60.0 + 80.0 * (1.0 - f)) as u8,
            (255.0 * (1.0 - f)) as u8,
        );
        let (a, c) = tx([seg[0].x_m, seg[0].y_m]);
        let (d, e) = tx([seg[1].x_m, seg[1].y_m]);
        let _ = write!(
            s,
            r#"<line x1="{a:.1}" y1="{c:.1}" x2="{d:.1}" y2="{e:.1}" stroke="rgb({r},{g},{b})" stroke-width="3"/>"#
        );
    }
    let _ = write!(
        s,
        r#"<text x="20" y="40">speed: blue {vmin:.2} m/s to red {vmax:.2} m/s</text></svg>"#
    );
    s.push('\n');
    s
}

/// Peak resident memory of this process so far (MiB), from /proc.
fn peak_memory_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// The budget-scaling table (see the crate docs).
fn scaling(args: &[String]) {
    let acquisition = if args.iter().any(|a| a == "nei") {
        Acquisition::Nei
    } else {
        Acquisition::Ei
    };
    // `seeds=N`: each budget with seeds 0..N, and their mean best lap.
    let seeds: u64 = args
        .iter()
        .find_map(|a| a.strip_prefix("seeds=")?.parse().ok())
        .unwrap_or(1);
    let mut budgets: Vec<usize> = args.iter().filter_map(|a| a.parse().ok()).collect();
    if budgets.is_empty() {
        budgets = vec![110, 300, 1000];
    }
    let track = Track::builtin("ETHZ").expect("track");
    let vehicle = Vehicle::orca();
    println!("| evaluations | acquisition | seconds per run | seconds per iteration (last 10) | best lap (s) | peak memory so far (MiB) |");
    println!("|---|---|---|---|---|---|");
    for total in budgets {
        let mut laps = Vec::new();
        for seed in 0..seeds {
            let options = OptimizeOptions {
                method: Method::Bo,
                acquisition,
                iterations: Some(total.saturating_sub(10)),
                seed,
                ..OptimizeOptions::default()
            };
            let r = Optimization::new(&track, &vehicle, &options)
                .run()
                .expect("run");
            let h = &r.history;
            let tail = h.len().min(11);
            let per_iteration = (h[h.len() - 1].wall_time_s - h[h.len() - tail].wall_time_s)
                / (tail - 1).max(1) as f64;
            println!(
                "| {total} | {} | {:.2} | {:.4} | {:.6} | {:.0} |",
                name(acquisition),
                r.wall_time_s,
                per_iteration,
                r.lap_time_s,
                peak_memory_mib().unwrap_or(f64::NAN)
            );
            laps.push(r.lap_time_s);
        }
        if seeds > 1 {
            let mean = laps.iter().sum::<f64>() / laps.len() as f64;
            println!("mean best lap of {total} evaluations over seeds 0..{seeds}: {mean:.6}");
        }
    }
}

/// `auto` on the paper's standing start (the paper's cars, margin 0, every
/// other option at its default) on the three tracks at each effort given
/// (default all three): the lap time at the check resolution, the CPU-bound
/// wall time and the search's starts. Writes `docs/bench/standing.json`
/// when run with all three efforts.
fn standing(args: &[String]) {
    let mut efforts: Vec<Effort> = args.iter().filter_map(|a| a.parse().ok()).collect();
    let write = efforts.is_empty();
    if write {
        efforts = vec![Effort::Low, Effort::Normal, Effort::High];
    }
    println!("| track | effort | lap at the check resolution (s) | wall time (s) | evaluations | starts (lap after its coarse descent, s) | winner |");
    println!("|---|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    for (track_name, vehicle) in [
        ("ETHZ", Vehicle::orca()),
        ("ETHZMobil", Vehicle::orca()),
        ("UCB", Vehicle::f110()),
    ] {
        let track = Track::builtin(track_name).expect("track");
        for &effort in &efforts {
            let options = OptimizeOptions {
                method: Method::Auto,
                lap: Some(raceline::laptime::LapMode::Standing),
                effort,
                ..OptimizeOptions::default()
            };
            let r = Optimization::new(&track, &vehicle, &options)
                .run()
                .expect("a line");
            let lap = r.lap_time().lap_time_s;
            let starts = r.search.as_ref().map_or(String::new(), |s| {
                s.starts
                    .iter()
                    .map(|t| format!("{} {:.4}", t.label, t.lap_time_s.unwrap_or(f64::NAN)))
                    .collect::<Vec<_>>()
                    .join(", ")
            });
            let winner = r.search.as_ref().map_or("", |s| s.winner.as_str());
            println!(
                "| {track_name} | {effort:?} | {lap:.4} | {:.1} | {} | {starts} | {winner} |",
                r.wall_time_s,
                r.history.len()
            );
            rows.push(json!({
                "track": track_name, "effort": effort, "lap_time_s": lap,
                "wall_time_s": r.wall_time_s, "evaluations": r.history.len(), "search": r.search,
            }));
        }
    }
    if write {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/bench/standing.json");
        std::fs::write(
            &path,
            serde_json::to_string_pretty(&json!({ "rows": rows })).unwrap(),
        )
        .expect("docs/bench/standing.json");
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "scaling") {
        scaling(&args);
        return;
    }
    if args.iter().any(|a| a == "standing") {
        standing(&args);
        return;
    }
    let trials = trials();
    let write_docs = trials == TRIALS;
    if !write_docs {
        println!("{trials} seeds (PAPER_BO_SEEDS): docs/ is left as it is");
    }
    let docs = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs");
    std::fs::create_dir_all(docs.join("bench")).expect("docs dir");
    let paper = paper_curves();
    let mut report = Vec::new();
    println!(
        "| track | method | mean best lap (s) | 95 % band (s) | lap_time_fine_s (s) | min edge distance (mm) | wall time per run (s) | paper's mean (s) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (track_name, vehicle) in [
        ("ETHZ", Vehicle::orca()),
        ("ETHZMobil", Vehicle::orca()),
        ("UCB", Vehicle::f110()),
    ] {
        let track = Track::builtin(track_name).expect("track");
        let options = OptimizeOptions {
            method: Method::Bo,
            ..OptimizeOptions::default()
        };
        let acqs = [Acquisition::Ei, Acquisition::Nei, Acquisition::Random];
        let r = run_trials(
            &track,
            &vehicle,
            &options,
            &acqs,
            trials,
            Some(1),
            &|_, _| {},
        )
        .expect("trials");
        for b in &r.bands {
            let paper_mean = paper["tracks"][track_name][name(b.acquisition)]["final_best_mean"]
                .as_f64()
                .unwrap_or(f64::NAN);
            let min_edge = b
                .runs
                .iter()
                .map(|r| r.min_edge_distance_m)
                .fold(f64::INFINITY, f64::min);
            println!(
                "| {track_name} | {} | {:.3} | ±{:.3} | {:.3} | {:.1} | {:.2} | {paper_mean:.2} |",
                name(b.acquisition),
                b.final_mean_s,
                b.final_ci95_s,
                b.final_fine_mean_s,
                1e3 * min_edge,
                b.mean_wall_time_s
            );
        }
        if !write_docs {
            continue;
        }
        let svg = convergence_svg(track_name, &r.bands, &paper["tracks"][track_name]);
        std::fs::write(docs.join(format!("convergence_{track_name}.svg")), svg).expect("write svg");
        report.push(json!({"track": track_name, "report": r}));
        if track_name == "ETHZ" {
            let best = Optimization::new(&track, &vehicle, &options)
                .run()
                .expect("run");
            let title = format!(
                "ETHZ, ORCA 1:43, EI seed 0: {:.3} s ({:.3} s at 1000 points), {:.1} mm to the edge",
                best.lap_time_s,
                best.lap_time_fine_s,
                1e3 * best.containment.min_edge_distance_m
            );
            std::fs::write(
                docs.join("raceline_ETHZ.svg"),
                raceline_svg(&track, &best.raceline, &title),
            )
            .expect("write svg");
        }
    }
    if !write_docs {
        return;
    }
    std::fs::write(
        docs.join("bench/paper_bo.json"),
        serde_json::to_string_pretty(&report).expect("JSON"),
    )
    .expect("write report");
}
