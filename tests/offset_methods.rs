//! The offset-line methods (`mincurv`, `mintime`, `auto`) as a user runs
//! them: analytic cases, an independent containment check, the gradient
//! against finite differences, determinism and resumption, and the CLI.

use raceline::geometry::{Point, Spline2};
use raceline::laptime::{min_lap_time, LapMode, SolverSettings};
use raceline::offset::{OffsetSpace, TrackRegion};
use raceline::optimize::offset_line::mintime::lap_time_and_gradient;
use raceline::optimize::{
    offset_line, optimize, run_comparison, Arm, Comparison, Effort, Evaluation, Method,
    OptimizeOptions, OptimizeResult, SearchSpace, StopReason, OFFSET_ITERATIONS,
};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};

fn car() -> Vehicle {
    Vehicle::new("car", 1250.0, 1.4, 1.6).expect("a valid car")
}

fn options(method: Method, iterations: usize, margin_m: f64) -> OptimizeOptions {
    OptimizeOptions {
        method,
        lap: Some(LapMode::Flying),
        iterations: Some(iterations),
        margin_m,
        ..OptimizeOptions::default()
    }
}

/// A circular track of radius r (m), counter-clockwise, half-width w each side.
fn circle_track(r: f64, w: f64) -> Track {
    let n = 200;
    let pts: Vec<String> = (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            format!("[{}, {}]", r * a.cos(), r * a.sin())
        })
        .collect();
    let widths = vec![format!("[{w}, {w}]"); n];
    Track::from_json_str(&format!(
        r#"{{"name": "circle", "center_line": [{}], "widths": [{}]}}"#,
        pts.join(","),
        widths.join(",")
    ))
    .expect("a valid circle")
}

/// An uninterrupted run of `options` with no observer.
fn line_of(track: &Track, veh: &Vehicle, options: &OptimizeOptions) -> OptimizeResult {
    optimize(
        track,
        veh,
        options,
        &mut |_| {},
        &AtomicBool::new(false),
        &[],
    )
    .expect("a line")
}

fn line_points(result: &OptimizeResult) -> Vec<Point> {
    result
        .raceline
        .points
        .iter()
        .map(|p| [p.x_m, p.y_m])
        .collect()
}

/// `raceline optimize --track T --vehicle V`.
fn optimize_command(track: &str, vehicle: &str) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_raceline"));
    c.args(["optimize", "--track", track, "--vehicle", vehicle]);
    c
}

/// Runs a command, asserting that it succeeds.
fn succeeds(cmd: &mut Command) {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Algorithm 1's standing lap on the open line re-sampled at n points by
/// a natural spline.
fn standing_lap_at(line: &[Point], n: usize, veh: &Vehicle) -> f64 {
    let path: Vec<Point> = Spline2::natural(line)
        .resample_open(n)
        .iter()
        .map(|p| p.pos)
        .collect();
    min_lap_time(&path, veh, LapMode::Standing)
        .unwrap()
        .lap_time_s
}

/// The closed line re-sampled ten times as densely.
fn densified(points: &[Point]) -> Vec<Point> {
    Spline2::periodic(points)
        .resample_closed(10 * points.len())
        .iter()
        .map(|p| p.pos)
        .collect()
}

#[test]
fn on_a_circle_the_minimum_time_line_is_the_inner_edge_at_the_margin() {
    // A flying lap of a circle at the friction limit takes 2 pi sqrt(r / (mu g)):
    // the smallest radius wins, the inner edge less the margin.
    let (r, w, margin) = (60.0, 6.0, 0.5);
    let track = circle_track(r, w);
    let result = line_of(&track, &car(), &options(Method::Mintime, 200, margin));
    // The descent ends converged, inside its budget. (Its evaluations
    // follow the budget rather than a fixed count: 196-199 at 200 over the
    // sessions, 405 at 400 in issue 28's ninth; so this bound moves with
    // the solves' last digits.)
    assert_eq!(result.stop_reason, StopReason::Converged);
    assert!(
        result.history.len() < 200,
        "{} iterations",
        result.history.len()
    );
    let inner = r - (w - margin);
    for p in line_points(&result) {
        let radius = p[0].hypot(p[1]);
        assert!(
            (radius - inner).abs() < 0.02,
            "radius {radius} m, inner edge at the margin {inner} m"
        );
    }
    let exact = std::f64::consts::TAU * (inner / 9.81).sqrt();
    assert!(
        (result.lap_time_fine_s - exact).abs() < 2e-3 * exact,
        "{} s vs {exact} s",
        result.lap_time_fine_s
    );
}

#[test]
fn returned_lines_stay_inside_the_edges_checked_by_brute_force_at_ten_times_the_points() {
    for (name, margin, veh) in [("Norisring", 0.6, car()), ("ETHZ", 0.02, Vehicle::orca())] {
        let track = Track::builtin(name).unwrap();
        let result = line_of(&track, &veh, &options(Method::Auto, 40, margin));
        let dense = densified(&line_points(&result));
        // The file gives the edges at its points only (5 m apart on the
        // circuits): between them a polygon and a spline through the edge
        // points differ by up to a few centimetres in tight corners, so the
        // margin is checked to a tenth of a metre (a hundredth on the
        // small track), and being on the track exactly, against both.
        let slack = if margin > 0.1 { 0.1 } else { 0.005 };
        for refine in [1, 8] {
            let d = TrackRegion::of_track(&track, refine).min_edge_distance(&dense);
            assert!(
                d > 0.0 && d > margin - slack,
                "{name}: {d} m from the edge, margin {margin} m"
            );
        }
        // The result's own figure is exact in its frame.
        assert!(result.containment.min_edge_distance_m >= margin - 1e-9);
    }
}

#[test]
fn minimum_time_beats_minimum_curvature_which_beats_the_center_line() {
    let track = Track::builtin("Spielberg").unwrap();
    let run = |method| line_of(&track, &car(), &options(method, 60, 0.6));
    let mincurv = run(Method::Mincurv);
    // The descent's default budget: mincurv now follows TU Munich's method
    // and is within 0.05 % of auto's line on this circuit.
    let auto = line_of(&track, &car(), &options(Method::Auto, 600, 0.6));
    let center = mincurv.history[0].lap_time_s.unwrap();
    assert!(
        mincurv.lap_time_s < center,
        "{} vs {center}",
        mincurv.lap_time_s
    );
    // Both at the resolution they report (their grids differ).
    let (a, m) = (auto.lap_time().lap_time_s, mincurv.lap_time().lap_time_s);
    assert!(a < m, "auto {a} s, mincurv {m} s");
    // The lap time never rises along the minimum-time iterations.
    let times: Vec<f64> = auto
        .history
        .iter()
        .rev()
        .take(20)
        .filter_map(|e| e.lap_time_s)
        .collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1] + 1e-9));
}

#[test]
fn lap_time_gradient_in_the_offsets_matches_finite_differences() {
    for (name, veh, margin) in [("Norisring", car(), 0.6), ("UCB", Vehicle::f110(), 0.0)] {
        let track = Track::builtin(name).unwrap();
        let space = OffsetSpace::new(&track, LapMode::Flying, None, margin).unwrap();
        let grid = space.grid(4 * space.dim());
        let settings = SolverSettings {
            tolerance: 1e-9,
            ..SolverSettings::default()
        };
        // A line off the center, inside the bounds.
        let z: Vec<f64> = (0..space.dim())
            .map(|i| 0.3 * space.upper()[i].min(-space.lower()[i]) * (0.7 * i as f64).sin())
            .collect();
        let (_, g) = lap_time_and_gradient(&space, &grid, &veh, &settings, &z).unwrap();
        let scale = g.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let h = 1e-3 * track.length() / space.dim() as f64;
        for m in [1, space.dim() / 3, space.dim() / 2, space.dim() - 2] {
            let mut zp = z.clone();
            zp[m] += h;
            let up = lap_time_and_gradient(&space, &grid, &veh, &settings, &zp)
                .unwrap()
                .0;
            zp[m] -= 2.0 * h;
            let down = lap_time_and_gradient(&space, &grid, &veh, &settings, &zp)
                .unwrap()
                .0;
            let fd = (up - down) / (2.0 * h);
            // Where the program's active set changes at z the lap time has a
            // kink; the exact gradient is then one of its one-sided slopes.
            let f0 = lap_time_and_gradient(&space, &grid, &veh, &settings, &z)
                .unwrap()
                .0;
            let (fwd, bwd) = ((up - f0) / h, (f0 - down) / h);
            let tol = 1e-3 * scale;
            let between = g[m] >= fwd.min(bwd) - tol && g[m] <= fwd.max(bwd) + tol;
            assert!(
                (fd - g[m]).abs() <= tol || (between && (fwd - bwd).abs() > tol),
                "{name} control {m}: exact {} vs finite differences {fd} ({bwd} .. {fwd})",
                g[m]
            );
        }
    }
}

#[test]
fn offset_methods_are_deterministic_and_a_resumed_run_ends_as_the_uninterrupted_one() {
    let track = Track::builtin("UCB").unwrap();
    let veh = Vehicle::f110();
    let opts = options(Method::Auto, 30, 0.02);
    let never = AtomicBool::new(false);
    let mut seen: Vec<Evaluation> = Vec::new();
    let full = optimize(
        &track,
        &veh,
        &opts,
        &mut |e| seen.push(e.clone()),
        &never,
        &[],
    )
    .unwrap();
    let again = line_of(&track, &veh, &opts);
    assert_eq!(full.w, again.w);
    assert_eq!(
        full.lap_time_fine_s.to_bits(),
        again.lap_time_fine_s.to_bits()
    );
    assert_eq!(seen.len(), full.history.len());
    // Interrupted after 12 evaluations, then resumed with what was stored.
    resumes_as_uninterrupted(&track, &veh, &opts, 12, &full);
}

/// Interrupts a run of `opts` after `at` evaluations, resumes it from what
/// was stored, and checks that it ends with `full`'s line without sending
/// the stored evaluations again.
fn resumes_as_uninterrupted(
    track: &Track,
    veh: &Vehicle,
    opts: &OptimizeOptions,
    at: usize,
    full: &OptimizeResult,
) {
    let cancel = AtomicBool::new(false);
    let mut stored: Vec<Evaluation> = Vec::new();
    let _ = optimize(
        track,
        veh,
        opts,
        &mut |e| {
            stored.push(e.clone());
            if stored.len() == at {
                cancel.store(true, Ordering::SeqCst);
            }
        },
        &cancel,
        &[],
    );
    assert_eq!(stored.len(), at);
    let mut after: Vec<Evaluation> = Vec::new();
    let resumed = optimize(
        track,
        veh,
        opts,
        &mut |e| after.push(e.clone()),
        &AtomicBool::new(false),
        &stored,
    )
    .unwrap();
    assert_eq!(resumed.w, full.w);
    assert_eq!(resumed.lap_time_s.to_bits(), full.lap_time_s.to_bits());
    // Stored evaluations are not sent again.
    assert_eq!(after.first().map(|e| e.index), Some(at));
    assert_eq!(stored.len() + after.len(), full.history.len());
}

#[test]
fn flying_lap_csv_closes_the_loop_and_the_cli_takes_a_method() {
    let dir = std::env::temp_dir().join(format!("raceline-offset-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("line.csv");
    succeeds(
        optimize_command("ucb", "f110")
            .args(["--method", "auto", "--iterations", "20", "--csv"])
            .arg(&csv),
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(';').map(|c| c.parse().unwrap()).collect())
        .collect();
    let (first, last) = (&rows[0], &rows[rows.len() - 1]);
    assert_eq!((first[1], first[2]), (last[1], last[2]));
    // The closing row sits at the lap length: one more step past the last point.
    let prev = &rows[rows.len() - 2];
    let step = (last[1] - prev[1]).hypot(last[2] - prev[2]);
    assert!((last[0] - prev[0] - step).abs() < 0.05 * step + 1e-6);
    let bad = optimize_command("ucb", "f110")
        .args(["--method", "fastest"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("method"));
    let bad = optimize_command("ucb", "f110")
        .args(["--effort", "extreme"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--effort"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn at_high_effort_auto_descends_the_fastest_of_its_starts_and_reports_them() {
    // UCB flying, 30 iterations after the starts: every start descended on
    // the coarsest level, the winner the fastest of them there, the line
    // inside, and the CLI's summary names the starts.
    let track = Track::builtin("UCB").unwrap();
    let opts = OptimizeOptions {
        effort: Effort::High,
        ..options(Method::Auto, 30, 0.05)
    };
    let r = line_of(&track, &Vehicle::f110(), &opts);
    let search = r.search.as_ref().expect("a search report");
    let labels: Vec<&str> = search.starts.iter().map(|s| s.label.as_str()).collect();
    for l in ["mincurv", "center", "shortest", "lhs-1", "explorer"] {
        assert!(labels.contains(&l), "{labels:?}");
    }
    // The explorer (the paper's search over long-wave changes of the best
    // start's line, each line descended briefly) starts from the fastest
    // other start, ends no slower, and descended every line it tried.
    let explorer = search
        .starts
        .iter()
        .find(|s| s.label == "explorer")
        .unwrap();
    let others = search
        .starts
        .iter()
        .filter(|s| s.label != "explorer")
        .map(|s| s.lap_time_s.unwrap())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(explorer.initial_lap_time_s, Some(others));
    assert!(explorer.lap_time_s.unwrap() <= others);
    let plan = Effort::High.search_plan().explorer.unwrap();
    assert!(explorer.evaluations >= plan.initial + plan.iterations);
    let times: Vec<f64> = search
        .starts
        .iter()
        .map(|s| s.lap_time_s.unwrap())
        .collect();
    let fastest = times.iter().cloned().fold(f64::INFINITY, f64::min);
    let winner = search
        .starts
        .iter()
        .find(|s| s.label == search.winner)
        .unwrap();
    assert_eq!(winner.lap_time_s, Some(fastest));
    // Each short descent only improves its start, and their evaluations
    // are in the run's history, within the budget it announces.
    for s in &search.starts {
        assert!(s.lap_time_s.unwrap() <= s.initial_lap_time_s.unwrap() + 1e-12);
    }
    let explored: usize = search.starts.iter().map(|s| s.evaluations).sum();
    assert!(explored + 30 <= r.history.len());
    assert!(r.history.len() <= opts.evaluation_budget());
    let d = TrackRegion::of_track(&track, 8).min_edge_distance(&densified(&line_points(&r)));
    assert!(d > 0.05 - 0.005, "{d} m from the edge");
    let out = optimize_command("ucb", "f110")
        .args(["--effort", "high", "--iterations", "10"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("search: ") && text.contains("won by "),
        "{text}"
    );
}

#[test]
fn the_reported_lap_time_is_within_a_tenth_of_a_per_cent_of_a_finer_grid() {
    for (name, veh, margin) in [("UCB", Vehicle::f110(), 0.0), ("Spielberg", car(), 0.6)] {
        let track = Track::builtin(name).unwrap();
        let result = line_of(&track, &veh, &options(Method::Auto, 40, margin));
        let check = result.lap_time_check_s.expect("a check on the 4x grid");
        let fine = result.lap_time_fine_s;
        assert!(
            (fine - check).abs() <= 1e-3 * check,
            "{name}: {fine} s reported, {check} s on the 4x grid"
        );
        // Independently: the returned points, through a periodic spline and
        // re-sampled 4x, timed by Algorithm 1.
        let points = line_points(&result);
        let dense: Vec<Point> = Spline2::periodic(&points)
            .resample_closed(4 * points.len())
            .iter()
            .map(|p| p.pos)
            .collect();
        let t = min_lap_time(&dense, &veh, LapMode::Flying).unwrap();
        assert!(
            (t.lap_time_s - fine).abs() <= 2e-3 * fine,
            "{name}: {fine} s reported, {} s on the re-sampled line",
            t.lap_time_s
        );
    }
}

#[test]
fn the_defaults_give_a_flying_racing_line_on_a_full_size_circuit() {
    let dir = std::env::temp_dir().join(format!("raceline-defaults-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (car_file, out_file) = (dir.join("car.json"), dir.join("out.json"));
    std::fs::write(
        &car_file,
        r#"{"mass": 1250, "lf": 1.4, "lr": 1.6, "mu": 1.0}"#,
    )
    .unwrap();
    succeeds(
        Command::new(env!("CARGO_BIN_EXE_raceline"))
            .args(["optimize", "--track", "Norisring", "--vehicle"])
            .arg(&car_file)
            .arg("--out")
            .arg(&out_file),
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_file).unwrap()).unwrap();
    assert_eq!(r["options"]["method"], "auto");
    assert_eq!(r["options"]["lap"], "flying");
    assert_eq!(r["options"]["iterations"], OFFSET_ITERATIONS);
    assert_eq!(r["raceline"]["mode"], "flying");
    // Inside the track by brute force, and faster than the center line.
    let track = Track::builtin("Norisring").unwrap();
    let points: Vec<Point> = r["raceline"]["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| [p["x_m"].as_f64().unwrap(), p["y_m"].as_f64().unwrap()])
        .collect();
    // Margin 0: the line touches the frame's edges, which interpolate the
    // file's edge points (5 m apart) otherwise than the brute-force region
    // does; the two agree to millimetres, so a centimetre is the tolerance.
    let d = TrackRegion::of_track(&track, 8).min_edge_distance(&densified(&points));
    assert!(d > -0.01, "{d} m from the edge");
    let center = track.center_line.clone();
    let vehicle = Vehicle::new("car", 1250.0, 1.4, 1.6).unwrap();
    let center_time = min_lap_time(&center, &vehicle, LapMode::Flying)
        .unwrap()
        .lap_time_s;
    let ours = r["lap_time_fine_s"].as_f64().unwrap();
    assert!(
        ours < 0.97 * center_time,
        "{ours} s vs center {center_time} s"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn auto_on_a_standing_start_keeps_the_faster_of_the_search_and_the_descent_and_resumes() {
    // ETHZ, standing: the paper's search (110 evaluations), then 40
    // descent iterations from its line on the frame of the minimum-
    // curvature line.
    let track = Track::builtin("ETHZ").unwrap();
    let veh = Vehicle::orca();
    let opts = OptimizeOptions {
        method: Method::Auto,
        lap: Some(LapMode::Standing),
        iterations: Some(40),
        margin_m: 0.02,
        ..OptimizeOptions::default()
    };
    let bo = line_of(
        &track,
        &veh,
        &OptimizeOptions {
            method: Method::Bo,
            iterations: None,
            ..opts.clone()
        },
    );
    let never = AtomicBool::new(false);
    let mut seen: Vec<Evaluation> = Vec::new();
    let full = optimize(
        &track,
        &veh,
        &opts,
        &mut |e| seen.push(e.clone()),
        &never,
        &[],
    )
    .unwrap();
    // One history: the search's 110 evaluations, then the descent's, in order.
    assert!(full.history.len() > 110 + 40);
    assert!(full.history.len() <= opts.evaluation_budget());
    assert!(full.history.iter().enumerate().all(|(i, e)| e.index == i));
    assert!(full.history[..110].iter().all(|e| !e.w.is_empty()));
    assert!(full.history[110..].iter().all(|e| e.w.is_empty()));
    assert_eq!(seen.len(), full.history.len());
    // The search's line is the same as a run of `bo` alone, and the line
    // returned is timed independently here at a finer grid: faster than
    // the search's line, inside the track, a standing lap.
    assert_eq!(
        full.history[109].best_lap_time_s,
        bo.history[109].best_lap_time_s
    );
    let timed = |r: &OptimizeResult| {
        let pts = line_points(r);
        standing_lap_at(&pts, 4 * pts.len(), &veh)
    };
    let (ours, search) = (timed(&full), timed(&bo));
    assert!(
        ours < 0.99 * search,
        "auto {ours} s against the search's {search} s"
    );
    assert_eq!(full.raceline.mode, LapMode::Standing);
    // Inside the edges less the margin, checked by brute force as above
    // (on the open course).
    let pts = line_points(&full);
    let dense: Vec<Point> = Spline2::natural(&pts)
        .resample_open(10 * pts.len())
        .iter()
        .map(|p| p.pos)
        .collect();
    for refine in [1, 8] {
        let d = TrackRegion::of_track(&track, refine).min_edge_distance(&dense);
        assert!(d > 0.015, "{d} m from the edge, margin 0.02 m");
    }
    // The line starts at the track's start, on its center line.
    let first = &full.raceline.points[0];
    let start = track.center_line[0];
    assert!((first.x_m - start[0]).hypot(first.y_m - start[1]) < 1e-3);
    // Interrupted in the descent, resumed from what was stored: the same line.
    resumes_as_uninterrupted(&track, &veh, &opts, 130, &full);
}

#[test]
fn auto_on_a_standing_start_by_default_beats_the_best_known_ucb_line_near_the_free_path_reference()
{
    // UCB with the F1TENTH car (the paper's pairing), every option at its
    // default: the descent's budget follows from the track's points, so
    // UCB's frame of few control values gets more than the floor's 250
    // iterations. The best line known before (issue 7: 4.230 s, standing,
    // 1000 points, found with 10-20k evaluations of the paper's
    // construction) is the bar, timed here on the returned line re-sampled
    // by a spline of this test at 1000 points, inside the track by brute
    // force.
    const BEST_KNOWN_S: f64 = 4.230;
    let track = Track::builtin("UCB").unwrap();
    let veh = Vehicle::f110();
    let opts = OptimizeOptions {
        method: Method::Auto,
        lap: Some(LapMode::Standing),
        ..OptimizeOptions::default()
    };
    let r = line_of(&track, &veh, &opts);
    let descent = r.history.iter().filter(|e| e.w.is_empty()).count();
    assert!(
        descent > 2 * offset_line::STANDING_POLISH_ITERATIONS,
        "{descent}"
    );
    // The result reports the budget it used: the descent's records are its
    // iterations and the starts of its levels.
    let used = r.options.iterations.expect("the budget used");
    assert!(
        used <= descent && descent < used + 60,
        "{used} for {descent}"
    );
    assert!(r.history.len() <= opts.evaluation_budget());
    let pts = line_points(&r);
    let at = |n: usize| -> Vec<Point> {
        Spline2::natural(&pts)
            .resample_open(n)
            .iter()
            .map(|p| p.pos)
            .collect()
    };
    let lap = min_lap_time(&at(1000), &veh, LapMode::Standing)
        .unwrap()
        .lap_time_s;
    assert!(lap <= BEST_KNOWN_S, "{lap} s at 1000 points");
    let d = TrackRegion::of_track(&track, 8).min_edge_distance(&at(10 * pts.len()));
    assert!(d > -1e-3, "{d} m from the edge");
    // Against the free-path reference (`docs/bench/freepath/ucb_paper.csv`:
    // IPOPT's optimum over the line's offsets and the speeds together,
    // `scripts/freepath_reference.py`), both re-sampled by the same spline
    // at 4000 points: the defaults' line within REFERENCE_GAP of it. (The
    // descent on control values bounded by the narrowest room of their
    // support, before the finer polish on loose bounds, was 0.65 % above
    // it at the check resolution.)
    const REFERENCE_GAP: f64 = 0.004;
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/docs/bench/freepath/ucb_paper.csv"
    ))
    .unwrap();
    let reference = raceline::csv::read_path(&text).unwrap().points;
    let (ours, best) = (
        standing_lap_at(&pts, 4000, &veh),
        standing_lap_at(&reference, 4000, &veh),
    );
    eprintln!("ours {ours} s, the reference {best} s at 4000 points");
    assert!(
        ours <= best * (1.0 + REFERENCE_GAP),
        "{ours} s against the reference's {best} s at 4000 points"
    );
}

#[test]
fn the_standing_descent_budget_is_a_fixed_work_between_its_bounds() {
    // Fewer iterations on more points, never fewer than the floor nor more
    // than the cap, and between them iterations x points within one
    // iteration's points of the budget.
    let mut last = usize::MAX;
    for points in (100..20_000).step_by(97) {
        let it = offset_line::standing_descent_iterations(points);
        assert!(it <= last, "{points} points: {it} after {last}");
        assert!((offset_line::STANDING_POLISH_ITERATIONS
            ..=offset_line::STANDING_POLISH_MAX_ITERATIONS)
            .contains(&it));
        if it > offset_line::STANDING_POLISH_ITERATIONS
            && it < offset_line::STANDING_POLISH_MAX_ITERATIONS
        {
            let work = it * points;
            assert!(work <= offset_line::STANDING_DESCENT_POINT_SOLVES);
            assert!(work + points > offset_line::STANDING_DESCENT_POINT_SOLVES);
        }
        last = it;
    }
}

/// TU Munich's minimum-curvature line of a circuit (`tracks/tumftm/racelines/`).
fn tum_line(name: &str) -> Vec<Point> {
    let path = format!(
        "{}/tracks/tumftm/racelines/{name}_mincurv.csv",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(path).expect("TUM line");
    raceline::csv::read_path(&text).expect("TUM line").points
}

/// A closed path re-sampled to n points along a periodic chord-length spline.
fn resampled(points: &[Point], n: usize) -> Vec<Point> {
    Spline2::periodic(points)
        .resample_closed(n)
        .iter()
        .map(|p| p.pos)
        .collect()
}

/// The distance of a result's line to the track file's edges, by brute
/// force at 10x its points.
fn independent_edge_distance(track: &Track, result: &OptimizeResult) -> f64 {
    let line = line_points(result);
    TrackRegion::of_track(track, 8).min_edge_distance(&resampled(&line, 10 * line.len()))
}

#[test]
fn mincurv_is_at_least_as_fast_as_tu_munichs_minimum_curvature_line_on_a_circuit() {
    // Brands Hatch (the circuits benchmark has all six): both lines timed
    // by Algorithm 1, flying, at 4x the returned line's points; ours 0.6 m
    // from the edges (TUM's comes to 0.609 m here). Before TUM's method was
    // implemented, ours was 107.02 s against TUM's 101.30 s.
    let track = Track::builtin("BrandsHatch").unwrap();
    let veh = car();
    let result = line_of(
        &track,
        &veh,
        &options(Method::Mincurv, OFFSET_ITERATIONS, 0.6),
    );
    let m = result.raceline.points.len();
    let tum = min_lap_time(
        &resampled(&tum_line("BrandsHatch"), 4 * m),
        &veh,
        LapMode::Flying,
    )
    .expect("TUM's line timed")
    .lap_time_s;
    let ours = result.lap_time_check_s.expect("the 4x check");
    assert!(ours <= tum, "mincurv {ours} s against TUM's {tum} s");
    let d = independent_edge_distance(&track, &result);
    assert!(d > 0.6 - 0.01, "{d} m from an edge");
}

#[test]
fn bo_on_a_circuit_searches_offset_lines_and_returns_a_line_inside_the_track() {
    // The paper's node construction has no line on a full-size circuit
    // (its center candidate leaves the track): the search runs on offset
    // lines around the minimum-curvature line and says so.
    let track = Track::builtin("BrandsHatch").unwrap();
    let veh = car();
    let opts = OptimizeOptions {
        method: Method::Bo,
        lap: Some(LapMode::Flying),
        iterations: Some(6),
        margin_m: 0.6,
        ..OptimizeOptions::default()
    };
    let result = line_of(&track, &veh, &opts);
    assert_eq!(result.search_space, SearchSpace::Offsets);
    assert_eq!(result.history.len(), opts.initial + 6);
    // Its first evaluation is the minimum-curvature line, on the track.
    assert_eq!(result.history[0].status, raceline::optimize::EvalStatus::Ok);
    let d = independent_edge_distance(&track, &result);
    assert!(d > 0.6 - 0.01, "{d} m from an edge");
    // Faster than the center line, timed the same way.
    let center = min_lap_time(&resampled(&track.center_line, 4000), &veh, LapMode::Flying)
        .unwrap()
        .lap_time_s;
    assert!(
        result.lap_time_fine_s < center,
        "{} s vs center {center} s",
        result.lap_time_fine_s
    );
    // The JSON says which space was searched.
    let json = serde_json::to_value(&result).unwrap();
    assert_eq!(json["search_space"], "offsets");
}

#[test]
fn bo_on_a_paper_track_keeps_the_papers_node_space() {
    let track = Track::builtin("ETHZ").unwrap();
    let veh = Vehicle::orca();
    let opts = OptimizeOptions {
        method: Method::Bo,
        iterations: Some(2),
        ..OptimizeOptions::default()
    };
    let result = line_of(&track, &veh, &opts);
    assert_eq!(result.search_space, SearchSpace::Nodes);
    assert_eq!(result.w.len(), result.nodes.len());
}

#[test]
fn a_comparison_of_the_four_methods_gives_a_line_for_each_on_a_circuit() {
    let track = Track::builtin("BrandsHatch").unwrap();
    let veh = car();
    let base = OptimizeOptions {
        lap: Some(LapMode::Flying),
        margin_m: 0.6,
        iterations: Some(4),
        ..OptimizeOptions::default()
    };
    let arm = |method: &str| Arm {
        name: None,
        options: serde_json::json!({"method": method})
            .as_object()
            .unwrap()
            .clone(),
    };
    let comparison = Comparison {
        trials: 1,
        arms: ["bo", "mincurv", "mintime", "auto"].map(arm).to_vec(),
    };
    let report =
        run_comparison(&track, &veh, &base, &comparison, Some(1), &|_, _| {}).expect("a report");
    assert_eq!(report.bands.len(), 4);
    for band in &report.bands {
        assert!(
            band.failures.is_empty(),
            "{}: {:?}",
            band.arm,
            band.failures
        );
        assert_eq!(band.runs.len(), 1, "{}", band.arm);
        assert!(band.final_mean_s.is_finite() && band.final_mean_s > 0.0);
        assert!(
            band.runs[0].min_edge_distance_m > 0.6 - 0.01,
            "{}",
            band.arm
        );
    }
}

#[test]
fn auto_takes_any_node_count_up_to_the_limit_and_its_finer_polish_stays_within_it() {
    // The finer polish doubles the control values: above half the limit it
    // must stop at the limit, not refuse the run (Hockenheim's defaults
    // once asked for 614 of 600: "the offset line takes between 12 and 600
    // nodes, got 614").
    let track = Track::builtin("UCB").expect("UCB");
    let nodes = raceline::offset::MAX_CONTROLS / 2 + 10;
    let options = OptimizeOptions {
        nodes: Some(nodes),
        ..options(Method::Auto, 10, 0.05)
    };
    let auto = line_of(&track, &Vehicle::f110(), &options);
    let edge = independent_edge_distance(&track, &auto);
    assert!(
        edge >= 0.05 - 1e-3,
        "{edge} m from the edges at a 0.05 m margin"
    );
    // Above half the limit the finer polish splits the knot spans where
    // the gradient is largest, up to the limit: its line (where it won)
    // has exactly the limit's control values, else the polish's.
    let max = raceline::offset::MAX_CONTROLS;
    assert!(
        auto.w.len() == nodes || auto.w.len() == max,
        "{} control values ({nodes} asked, at most {max})",
        auto.w.len()
    );
}
