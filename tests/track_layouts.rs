//! Layouts beyond the built-in circuits: a figure-eight whose center line
//! crosses itself (a bridge), a track given by sparse points, a hairpin;
//! and tracks too small or degenerate to race on, refused with a message
//! naming the point, by the library, the CLI (exit 2) and the HTTP API
//! (422).

mod api_support;
mod layouts;

use api_support::{checked, client, submit, wait_terminal, Server};
use raceline::geometry::{Point, Spline2};
use raceline::laptime::LapMode;
use raceline::offset::TrackRegion;
use raceline::optimize::{optimize, Method, OptimizeOptions, OptimizeResult};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use serde_json::{json, Value};
use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

fn data_file(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn layout(name: &str) -> Track {
    Track::load(&data_file(&format!("{name}.json"))).expect("a valid layout")
}

fn line_of(track: &Track, method: Method, margin_m: f64) -> OptimizeResult {
    let options = OptimizeOptions {
        method,
        lap: Some(LapMode::Flying),
        iterations: Some(30),
        margin_m,
        ..OptimizeOptions::default()
    };
    optimize(
        track,
        &Vehicle::preset("gt").expect("the GT preset"),
        &options,
        &mut |_| {},
        &AtomicBool::new(false),
        &[],
    )
    .expect("a line")
}

/// The returned line re-sampled ten times as densely (a closed spline).
fn dense_line(result: &OptimizeResult) -> Vec<Point> {
    let points: Vec<Point> = result
        .raceline
        .points
        .iter()
        .map(|p| [p.x_m, p.y_m])
        .collect();
    Spline2::periodic(&points)
        .resample_closed(10 * points.len())
        .iter()
        .map(|p| p.pos)
        .collect()
}

/// A track JSON with the given center line and constant width.
fn inline_track(center_line: &[Point], width: f64) -> Value {
    json!({"name": "inline", "center_line": center_line, "width": width})
}

/// A circle of `n` points and radius r (m).
fn circle(r: f64, n: usize) -> Vec<Point> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            [r * a.cos(), r * a.sin()]
        })
        .collect()
}

#[test]
fn the_layout_files_are_what_the_generator_makes() {
    for (name, track) in layouts::all() {
        let text = serde_json::to_string(&track).unwrap() + "\n";
        let path = data_file(name);
        if std::env::var_os("RACELINE_WRITE_LAYOUTS").is_some() {
            std::fs::write(&path, &text).unwrap();
        }
        let stored = std::fs::read_to_string(&path).unwrap();
        assert!(stored == text, "{name} differs from the generator's");
    }
}

#[test]
fn auto_and_mincurv_keep_the_margin_on_every_layout_checked_along_the_sections() {
    let margin = 1.0;
    for name in ["figure_eight", "sparse", "hairpin"] {
        let track = layout(name);
        // The independent check: brute force against the edges of each
        // point's own section, the edges splines through the file's edge
        // points (8 points per point).
        let region = TrackRegion::of_track(&track, 8);
        for method in [Method::Mincurv, Method::Auto] {
            let result = line_of(&track, method, margin);
            let dense = dense_line(&result);
            let d = region.min_edge_distance_along(&dense);
            // To a tenth of a metre, as on the built-in circuits
            // (tests/offset_methods.rs): the file gives the edges at its
            // points only.
            assert!(
                d > margin - 0.1,
                "{name} {method:?}: {d} m from the edge, margin {margin} m"
            );
            assert!(result.containment.min_edge_distance_m >= margin - 1e-9);
            if name == "figure_eight" {
                // Against the whole edges the line at the crossing is
                // next to the other level's edges (or inside them): the
                // check along the sections is what tells it is inside.
                assert!(region.min_edge_distance(&dense) < margin - 0.1);
            }
        }
    }
}

#[test]
fn degenerate_tracks_are_refused_naming_the_point_and_real_layouts_are_not() {
    let collinear = Track::from_json_str(
        &inline_track(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], 1.0).to_string(),
    )
    .unwrap_err();
    assert_eq!(collinear.field(), "center_line[0]", "{collinear}");
    assert!(
        collinear.to_string().contains("doubles back"),
        "{collinear}"
    );
    // A 50 m wide track on a 1 m circle: both edges fold over.
    let folded =
        Track::from_json_str(&inline_track(&circle(1.0, 40), 50.0).to_string()).unwrap_err();
    assert_eq!(folded.field(), "widths[0]", "{folded}");
    assert!(folded.to_string().contains("folds over"), "{folded}");
    // The same circle 1.6 m wide is a track (its edges 0.2 m and 1.8 m
    // from the center), as are four points of a square and the layouts.
    assert!(Track::from_json_str(&inline_track(&circle(1.0, 40), 1.6).to_string()).is_ok());
    let square = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]];
    assert!(Track::from_json_str(&inline_track(&square, 10.0).to_string()).is_ok());
    assert_eq!(Track::builtins().len(), 9);
}

fn raceline(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_raceline"))
        .args(args)
        .output()
        .expect("run raceline");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_cli_refuses_a_degenerate_track_with_status_2_and_runs_a_four_point_one() {
    let dir = std::env::temp_dir().join(format!("raceline-layouts-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let collinear = dir.join("collinear.json");
    std::fs::write(
        &collinear,
        inline_track(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], 1.0).to_string(),
    )
    .unwrap();
    let (code, err) = raceline(&[
        "optimize",
        "--track",
        collinear.to_str().unwrap(),
        "--vehicle",
        "gt",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("doubles back at point 0"), "{err}");
    // Four points (fewer than the smoothing spline's 8 controls) panicked
    // with "min > max".
    let square = dir.join("square.json");
    let points = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]];
    std::fs::write(&square, inline_track(&points, 10.0).to_string()).unwrap();
    let out = dir.join("square-line.json");
    let (code, err) = raceline(&[
        "optimize",
        "--track",
        square.to_str().unwrap(),
        "--vehicle",
        "gt",
        "--iterations",
        "10",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let result: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(result["lap_time_s"].as_f64().unwrap() > 0.0);
}

#[test]
fn the_http_api_refuses_a_degenerate_track_with_422_and_finishes_a_four_point_one() {
    let s = Server::shared();
    for (track, field) in [
        (
            inline_track(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], 1.0),
            "track.center_line[0]",
        ),
        (inline_track(&circle(1.0, 40), 50.0), "track.widths[0]"),
    ] {
        let r = client()
            .post(s.at("/v1/jobs"))
            .json(&json!({"track": track, "vehicle": "gt"}))
            .send()
            .expect("submit");
        let (status, text) = checked("post", "/v1/jobs", r);
        assert_eq!(status, 422, "{text}");
        let v: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["error"]["field"], field, "{v}");
    }
    let square = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]];
    let id = submit(
        &s,
        &json!({"track": inline_track(&square, 10.0), "vehicle": "gt",
                "options": {"iterations": 10, "fine_points": 200}}),
    );
    let job = wait_terminal(&s, &id, Duration::from_secs(120));
    assert_eq!(job["status"], "done", "{job}");
}
