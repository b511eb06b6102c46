//! Two lines compared over HTTP (`/v1/compare`, `/v1/compare.svg`) against
//! the real server, checked against truths that need no reference values:
//! a line compared with itself has no delta anywhere; the delta at the end
//! of the lap is the difference of the lines' lap times (each from its own
//! `/raceline`); each line's sectors sum to its lap time. And `/v1/defaults`
//! against the options a job stores when it gives none.

mod api_support;

use api_support::*;
use serde_json::{json, Value};
use std::time::Duration;

/// A finished job on `track` of the paper's search, 3 + `iterations`
/// evaluations with `seed`: a second or so.
fn finished(s: &Server, track: &str, seed: u64, iterations: u64) -> String {
    let id = submit(
        s,
        &json!({"track": track, "vehicle": "f110", "options": {"method": "bo", "acquisition": "random",
               "initial": 3, "iterations": iterations, "seed": seed, "points": 60, "fine_points": 200, "margin_m": 0.0}}),
    );
    let job = wait_terminal(s, &id, Duration::from_secs(60));
    assert_eq!(job["status"], "done", "{job}");
    id
}

/// A finished job on an uploaded circle of radius 20 m: another track.
fn on_a_circle(s: &Server) -> String {
    let csv: String = (0..40)
        .map(|i| {
            let a = std::f64::consts::TAU * f64::from(i) / 40.0;
            format!("{:.4},{:.4},3,3\n", 20.0 * a.cos(), 20.0 * a.sin())
        })
        .collect();
    let id = submit(
        s,
        &json!({"track": {"name": "circle", "csv": csv}, "vehicle": "f110", "options": {"method": "bo",
               "acquisition": "random", "initial": 3, "iterations": 0, "points": 60, "fine_points": 200, "margin_m": 0.0}}),
    );
    let job = wait_terminal(s, &id, Duration::from_secs(60));
    assert_eq!(job["status"], "done", "{job}");
    id
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

fn lap_time(s: &Server, id: &str) -> f64 {
    get_json(s, &format!("/v1/jobs/{id}/raceline"), 200)["lap_time_s"]
        .as_f64()
        .expect("lap time")
}

#[test]
fn a_line_compared_with_itself_has_no_delta_and_its_sectors_sum_to_its_lap() {
    let s = Server::shared();
    let id = finished(&s, "UCB", 1, 2);
    let c = get_json(&s, &format!("/v1/compare?a={id}&b={id}"), 200);
    let delta = numbers(&c["delta_s"]);
    assert_eq!(delta.len(), numbers(&c["distance_m"]).len());
    assert!(delta.iter().all(|d| *d == 0.0), "{delta:?}");
    let lap = lap_time(&s, &id);
    assert_eq!(c["lap_time_a_s"].as_f64(), Some(lap));
    let sectors = c["sectors"].as_array().expect("sectors");
    assert_eq!(sectors.len(), 3, "equal thirds by default");
    let sum: f64 = sectors
        .iter()
        .map(|x| x["a_s"].as_f64().expect("a_s"))
        .sum();
    assert!((sum - lap).abs() < 1e-9, "{sum} against {lap}");
    let length = c["track_length_m"].as_f64().expect("length");
    assert!((sectors[1]["from_m"].as_f64().expect("from") - length / 3.0).abs() < 1e-9);
    assert_eq!(c["a"]["line"], c["b"]["line"]);
}

#[test]
fn the_delta_of_two_lines_ends_at_their_lap_time_difference() {
    let s = Server::shared();
    let (a, b) = (finished(&s, "UCB", 2, 0), finished(&s, "UCB", 5, 3));
    let path = format!("/v1/compare?a={a}&b={b}&sectors=4,9.5");
    let c = get_json(&s, &path, 200);
    let (lap_a, lap_b) = (lap_time(&s, &a), lap_time(&s, &b));
    assert_ne!(lap_a, lap_b, "two different lines");
    let delta = numbers(&c["delta_s"]);
    assert_eq!(delta[0], 0.0);
    let end = delta[delta.len() - 1];
    assert!(
        (end - (lap_b - lap_a)).abs() < 1e-9,
        "{end} against {}",
        lap_b - lap_a
    );
    // The user's sectors: three of them, each line's summing to its lap.
    let sectors = c["sectors"].as_array().expect("sectors");
    let bounds: Vec<f64> = sectors
        .iter()
        .map(|x| x["from_m"].as_f64().expect("from"))
        .collect();
    assert_eq!(bounds, [0.0, 4.0, 9.5]);
    for (key, lap) in [("a_s", lap_a), ("b_s", lap_b)] {
        let sum: f64 = sectors.iter().map(|x| x[key].as_f64().expect(key)).sum();
        assert!((sum - lap).abs() < 1e-9, "{key}: {sum} against {lap}");
    }
    // The sectors' deltas add up to the delta at the end, and the first
    // one is the cumulative delta where it ends (read off the axis).
    let sum: f64 = sectors
        .iter()
        .map(|x| x["delta_s"].as_f64().expect("delta"))
        .sum();
    assert!((sum - end).abs() < 1e-9);
    let d = numbers(&c["distance_m"]);
    let k = d.iter().position(|x| *x >= 4.0).expect("inside");
    let f = (4.0 - d[k - 1]) / (d[k] - d[k - 1]);
    let at4 = delta[k - 1] + f * (delta[k] - delta[k - 1]);
    let first = sectors[0]["delta_s"].as_f64().expect("delta");
    assert!((first - at4).abs() < 5e-3, "{first} against {at4}");
    // The speeds are the lines' own: within each line's range.
    for (key, id) in [("speed_a_mps", &a), ("speed_b_mps", &b)] {
        let line = get_json(&s, &format!("/v1/jobs/{id}/raceline"), 200);
        let v: Vec<f64> = line["points"]
            .as_array()
            .expect("points")
            .iter()
            .map(|p| p["speed_mps"].as_f64().expect("v"))
            .collect();
        let (lo, hi) = v
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), x| (l.min(*x), h.max(*x)));
        assert!(
            numbers(&c[key])
                .iter()
                .all(|x| *x >= lo - 1e-9 && *x <= hi + 1e-9),
            "{key}"
        );
    }
    // The SVG of the same: a document with both lines' lap times.
    let (status, ct, svg) = get_text(&s, &format!("/v1/compare.svg?a={a}&b={b}&sectors=4,9.5"));
    assert_eq!((status, ct.as_str()), (200, "image/svg+xml"), "{svg}");
    let doc = roxmltree::Document::parse(&svg).expect("compare.svg is XML");
    let text: String = doc.descendants().filter_map(|n| n.text()).collect();
    assert!(
        text.contains(&format!("{lap_a:.3} s")) && text.contains(&format!("{lap_b:.3} s")),
        "{text}"
    );
    assert!(text.contains("S3:"), "sector labels");
}

#[test]
fn lines_of_different_tracks_unknown_jobs_and_bad_sectors_are_refused_naming_the_field() {
    let s = Server::shared();
    let ucb = finished(&s, "UCB", 3, 0);
    let other = on_a_circle(&s);
    let refused = |path: &str, status: u16, field: &str| {
        let v = get_json(&s, path, status);
        assert_eq!(v["error"]["field"], field, "{path}: {v}");
    };
    refused(&format!("/v1/compare?a={ucb}&b={other}"), 422, "b");
    refused(&format!("/v1/compare?a={ucb}"), 400, "b");
    refused(&format!("/v1/compare?a=nope&b={ucb}"), 400, "a");
    refused(
        &format!("/v1/compare?a={ucb}&b={ucb}&sectors=9,4"),
        400,
        "sectors",
    );
    refused(
        &format!("/v1/compare?a={ucb}&b={ucb}&sectors=1e9"),
        400,
        "sectors",
    );
    refused(&format!("/v1/compare?a={ucb}&b={ucb}&laps=2"), 400, "laps");
    let unknown = uuid_like();
    let v = get_json(&s, &format!("/v1/compare?a={ucb}&b={unknown}"), 404);
    assert!(
        v["error"]["message"]
            .as_str()
            .is_some_and(|m| m.contains(&unknown)),
        "{v}"
    );
}

fn uuid_like() -> String {
    "00000000-0000-4000-8000-000000000000".to_string()
}

#[test]
fn the_defaults_are_the_options_a_job_stores_when_it_gives_none() {
    let s = Server::shared();
    let d = get_json(&s, "/v1/defaults", 200);
    for method in ["bo", "mincurv"] {
        let id = submit(
            &s,
            &json!({"track": "UCB", "vehicle": "f110", "options": {"method": method}}),
        );
        let job = get_json(&s, &format!("/v1/jobs/{id}"), 200);
        let _ = client().delete(s.at(&format!("/v1/jobs/{id}"))).send();
        let shown = &d["methods"][method];
        for k in [
            "initial",
            "iterations",
            "seed",
            "points",
            "fine_points",
            "lap",
            "tolerance_s",
        ] {
            assert_eq!(shown[k], job["options"][k], "{method}.{k}: {d}");
        }
        assert_eq!(shown["evaluations"], job["progress"]["total"], "{method}");
    }
    assert_eq!(d["method"], "auto");
}
