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
        let path: Vec<[f64; 2]> = if case["kind"] == "center_line" {
            track.center_line.clone()
        } else {
            floats(&case["path_x"])
                .into_iter()
                .zip(floats(&case["path_y"]))
                .map(|(x, y)| [x, y])
                .collect()
        };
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
