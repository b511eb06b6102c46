//! Algorithm 1 and the candidate-line construction against the paper's own
//! code: every case of `tests/data/alg1.json` (copied from the paper's Python
//! code results, see `tests/data/README.md`).

use raceline::candidate::CandidateSpace;
use raceline::laptime::{min_lap_time, LapMode};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use serde_json::Value;

fn cases() -> Vec<Value> {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/alg1.json"))
            .unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    v["cases"].as_array().unwrap().clone()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn vehicle(name: &str) -> Vehicle {
    Vehicle::preset(name).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn every_reference_path_reproduces_the_papers_lap_time() {
    let (mut worst_ecos, mut worst_clarabel) = (0.0f64, 0.0f64);
    for case in cases() {
        let track = Track::builtin(case["track"].as_str().unwrap()).unwrap();
        let path = case_path(&case, &track);
        let p = min_lap_time(
            &path,
            &vehicle(case["vehicle"].as_str().unwrap()),
            LapMode::Standing,
        )
        .unwrap();
        let ecos = case["lap_time_s"].as_f64().unwrap();
        let clarabel = case["lap_time_clarabel_s"].as_f64().unwrap();
        worst_ecos = worst_ecos.max(rel(p.lap_time_s, ecos));
        worst_clarabel = worst_clarabel.max(rel(p.lap_time_s, clarabel));
        assert!(p.status.is_optimal(), "{}: {:?}", case["id"], p.status);
        assert!(
            rel(p.lap_time_s, ecos) < 5e-4,
            "{}: {} vs ECOS {ecos}",
            case["id"],
            p.lap_time_s
        );
        assert!(
            rel(p.lap_time_s, clarabel) < 5e-4,
            "{}: {} vs Clarabel {clarabel}",
            case["id"],
            p.lap_time_s
        );
    }
    println!(
        "worst relative deviation: {worst_ecos:.2e} from ECOS, {worst_clarabel:.2e} from Clarabel"
    );
}

#[test]
fn candidate_lines_built_from_w_match_the_papers_paths_and_times() {
    for case in cases().into_iter().filter(|c| c["kind"] == "candidate") {
        let track = Track::builtin(case["track"].as_str().unwrap()).unwrap();
        let nodes: Vec<usize> = case["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_u64().unwrap() as usize)
            .collect();
        assert_eq!(nodes, track.nodes, "{}", case["id"]);
        let space = CandidateSpace::new(&track, &nodes).unwrap();
        let line = space
            .line(&floats(&case["w"]), 100, LapMode::Standing)
            .unwrap();
        for (k, (x, y)) in floats(&case["waypoints_x"])
            .into_iter()
            .zip(floats(&case["waypoints_y"]))
            .enumerate()
        {
            let p = line.waypoints[k];
            assert!(
                (p[0] - x).abs() < 1e-9 && (p[1] - y).abs() < 1e-9,
                "{} waypoint {k}",
                case["id"]
            );
        }
        for (k, (x, y)) in floats(&case["path_x"])
            .into_iter()
            .zip(floats(&case["path_y"]))
            .enumerate()
        {
            let p = line.samples[k].pos;
            assert!(
                (p[0] - x).abs() < 1e-9 && (p[1] - y).abs() < 1e-9,
                "{} path point {k}: {p:?} vs {x},{y}",
                case["id"]
            );
        }
        let p = min_lap_time(
            &line.path(),
            &vehicle(case["vehicle"].as_str().unwrap()),
            LapMode::Standing,
        )
        .unwrap();
        let ecos = case["lap_time_s"].as_f64().unwrap();
        assert!(
            rel(p.lap_time_s, ecos) < 5e-4,
            "{}: {} vs {ecos}",
            case["id"],
            p.lap_time_s
        );
    }
}

/// The path of a reference case.
fn case_path(case: &Value, track: &Track) -> Vec<[f64; 2]> {
    if case["kind"] == "center_line" {
        track.center_line.clone()
    } else {
        floats(&case["path_x"])
            .into_iter()
            .zip(floats(&case["path_y"]))
            .map(|(x, y)| [x, y])
            .collect()
    }
}

/// The conic program's banded method and the default (the reduced method,
/// the conic methods its fallback) against Clarabel, each at 1e-8, on every
/// reference path, standing and flying: lap times, speeds and gradients.
#[test]
fn the_banded_and_default_solvers_agree_with_clarabel_on_every_reference_path() {
    use raceline::laptime::{banded_fallbacks, min_lap_time_with_gradient, SolverSettings};
    let banded = SolverSettings {
        tolerance: 1e-8,
        reduced: false,
        ..SolverSettings::default()
    };
    let default = SolverSettings {
        tolerance: 1e-8,
        ..SolverSettings::default()
    };
    let clarabel = SolverSettings::clarabel(1e-8);
    let before = banded_fallbacks();
    // The gradients' bounds: measured 4.2e-4 (banded) and 6.1e-4 (default;
    // 5.2e-4 before its full last steps, issue 28's ninth session). The
    // worst, UCB's center line standing with the F110 car, is Clarabel's
    // own: against Clarabel at 1e-11 the default's gradient is 2.8e-4 off,
    // Clarabel's at 1e-8 8.4e-4.
    for (name, settings, grad_bound) in [("banded", &banded, 5e-4), ("default", &default, 7e-4)] {
        let (mut worst_time, mut worst_speed, mut worst_grad) = (0.0f64, 0.0f64, 0.0f64);
        for case in cases() {
            let track = Track::builtin(case["track"].as_str().unwrap()).unwrap();
            let path = case_path(&case, &track);
            let veh = vehicle(case["vehicle"].as_str().unwrap());
            for mode in [LapMode::Standing, LapMode::Flying] {
                let (a, ga) = min_lap_time_with_gradient(&path, &veh, mode, settings).unwrap();
                if name == "default" {
                    assert_eq!(
                        a.solver,
                        raceline::laptime::SolverMethod::Reduced,
                        "{} {mode:?}: the default's own method answers",
                        case["track"]
                    );
                }
                let (b, gb) = min_lap_time_with_gradient(&path, &veh, mode, &clarabel).unwrap();
                assert!(a.status.is_optimal() && b.status.is_optimal());
                worst_time = worst_time.max(rel(a.lap_time_s, b.lap_time_s));
                let vmax = b.speed_mps.iter().fold(0.0f64, |m, v| m.max(*v));
                for (va, vb) in a.speed_mps.iter().zip(&b.speed_mps) {
                    worst_speed = worst_speed.max((va - vb).abs() / vmax);
                }
                let gmax = gb
                    .iter()
                    .fold(0.0f64, |m, g| m.max(g[0].abs()).max(g[1].abs()));
                for (x, y) in ga.iter().zip(&gb) {
                    let d = (x[0] - y[0]).abs().max((x[1] - y[1]).abs());
                    worst_grad = worst_grad.max(d / gmax);
                }
            }
        }
        println!(
            "{name} against Clarabel: lap time {worst_time:.1e}, speed {worst_speed:.1e}, \
             gradient {worst_grad:.1e} (relative)"
        );
        assert!(
            worst_time < 1e-8,
            "{name}: lap times differ by {worst_time:e}"
        );
        assert!(
            worst_speed < 1e-5,
            "{name}: speeds differ by {worst_speed:e}"
        );
        // The duals of two solves to 1e-8 differ at that level, and the
        // gradient with them (by 4.2e-4 (banded) and 5.2e-4 (default) of
        // its largest entry on these paths; where they differ, central
        // finite differences side with the banded method to 1e-6 but for
        // kinks of the path, where they side with neither; solved to 1e-10
        // the reduced method's gradient is the conic program's to 1e-6:
        // tests/laptime_properties.rs).
        assert!(
            worst_grad < grad_bound,
            "{name}: gradients differ by {worst_grad:e}"
        );
    }
    assert_eq!(
        banded_fallbacks(),
        before,
        "every solve converged in the banded solver"
    );
}

/// `docs/bench/freepath/NAME.csv` and `.json`: a line of the free-path
/// reference (`scripts/freepath_reference.py`, IPOPT on the program of
/// Algorithm 1 with the line's offsets free) and its report.
fn freepath(name: &str) -> (Vec<[f64; 2]>, Value) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/bench/freepath/");
    let text = std::fs::read_to_string(format!("{dir}{name}.csv")).unwrap();
    let path = raceline::csv::read_path(&text).unwrap().points;
    let report = std::fs::read_to_string(format!("{dir}{name}.json")).unwrap();
    (path, serde_json::from_str(&report).unwrap())
}

#[test]
fn the_free_path_reference_line_timed_by_algorithm_1_gives_the_nlps_lap_time_inside_the_track() {
    // For a fixed path the NLP's program in the speeds is Algorithm 1's
    // (the same finite differences, friction circle and rear-drive cap):
    // IPOPT's optimum over path and speeds, timed again on its own points
    // by our solver, must give the NLP's lap time. A difference means the
    // two programs differ (a stencil, a limit, the course's ends).
    let (path, report) = freepath("ucb_paper");
    assert_eq!(report["course"], "paper");
    assert_eq!(path.len() as u64, report["points"].as_u64().unwrap());
    let track = Track::builtin("UCB").unwrap();
    let profile = min_lap_time(&path, &vehicle("f110"), LapMode::Standing).unwrap();
    assert!(profile.status.is_optimal());
    let nlp = report["nlp_lap_time_s"].as_f64().unwrap();
    assert!(
        rel(profile.lap_time_s, nlp) < 1e-6,
        "Algorithm 1 {} s, the NLP {nlp} s",
        profile.lap_time_s
    );
    // The paper's course: from the center line's start to its first node.
    let dist = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    assert!(dist(path[0], track.center_line[0]) < 1e-6);
    let end = track.center_line[track.nodes[0]];
    assert!(dist(path[path.len() - 1], end) < 1e-6);
    // Inside the edges, by the CLI's check and by brute force against the
    // edges of the track file.
    let inside = raceline::track::containment(&track, &path, 0.0);
    assert!(inside.inside(), "{inside:?}");
    let region = raceline::offset::TrackRegion::of_track(&track, 8);
    assert!(region.min_edge_distance(&path) >= 0.0);
}
