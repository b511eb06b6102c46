//! The plots and the geometry of a job over HTTP, and `raceline optimize
//! --plot`: real SVG (parsed by an XML parser) with the job's series in it,
//! the geometry against the track and the job's events, 404 and 409 where
//! there is nothing to draw. Every response goes through the OpenAPI
//! validator.

mod api_support;

use api_support::*;
use serde_json::{json, Value};
use std::time::Duration;

/// A run with enough iterations for all five node markers; random search
/// keeps it fast, `points` 137 makes its lines easy to tell from the edges.
fn markers_job() -> Value {
    json!({"track": "UCB", "vehicle": "f110",
           "options": {"method": "bo", "acquisition": "random", "initial": 4, "iterations": 42, "seed": 3,
                       "points": 137, "fine_points": 300, "margin_m": 0.0}})
}

/// The point counts of every `<polyline>` of an SVG document.
fn polylines(doc: &roxmltree::Document) -> Vec<Vec<(f64, f64)>> {
    doc.descendants()
        .filter(|n| n.has_tag_name("polyline"))
        .map(|n| {
            n.attribute("points")
                .unwrap_or("")
                .split_whitespace()
                .map(|p| {
                    let (x, y) = p.split_once(',').expect("x,y");
                    (x.parse().expect("x"), y.parse().expect("y"))
                })
                .collect()
        })
        .collect()
}

fn texts<'a>(doc: &'a roxmltree::Document) -> Vec<(Option<f64>, &'a str)> {
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| {
            (
                n.attribute("x").and_then(|x| x.parse().ok()),
                n.text().unwrap_or("").trim(),
            )
        })
        .collect()
}

/// The integer `key` of every object of an array.
fn integers(array: &Value, key: &str) -> Vec<u64> {
    array
        .as_array()
        .expect("an array")
        .iter()
        .map(|o| o[key].as_u64().expect(key))
        .collect()
}

fn svg_of(s: &Server, id: &str, name: &str) -> String {
    let (status, ct, body) = get_text(s, &format!("/v1/jobs/{id}/plots/{name}.svg"));
    assert_eq!(status, 200, "{name}: {body}");
    assert_eq!(ct, "image/svg+xml");
    body
}

#[test]
fn plots_are_svg_documents_with_the_series_of_the_job() {
    let s = Server::shared();
    let id = submit(&s, &markers_job());
    let job = wait_terminal(&s, &id, Duration::from_secs(60));
    assert_eq!(job["status"], "done", "{job}");
    let line = get_json(&s, &format!("/v1/jobs/{id}/raceline"), 200);
    let n_line = line["points"].as_array().expect("points").len();
    let events = events_of(&follow(&s, &id, None));
    let n = events.len();
    assert_eq!(n, 46);

    // The racing line: one polyline through every point of the served line.
    let text = svg_of(&s, &id, "line");
    let doc = roxmltree::Document::parse(&text).expect("line.svg is XML");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    let lines = polylines(&doc);
    assert!(
        lines.iter().any(|p| p.len() == n_line),
        "no polyline of {n_line} points"
    );
    // At sub-pixel precision: one affine map per axis takes every point of
    // the served line to its pixel within the 1/100 px it is written to.
    let px = lines.iter().find(|p| p.len() == n_line).expect("the line");
    let pts = line["points"].as_array().expect("points");
    let data = |i: usize, k: &str| pts[i][k].as_f64().expect("coordinate");
    let (far, _) = (1..n_line)
        .map(|i| {
            (
                i,
                (data(i, "x_m") - data(0, "x_m"))
                    .abs()
                    .min((data(i, "y_m") - data(0, "y_m")).abs()),
            )
        })
        .fold((1, 0.0), |best, c| if c.1 > best.1 { c } else { best });
    let sx = (px[far].0 - px[0].0) / (data(far, "x_m") - data(0, "x_m"));
    let sy = (px[far].1 - px[0].1) / (data(far, "y_m") - data(0, "y_m"));
    for (i, (x, y)) in px.iter().enumerate() {
        let ex = px[0].0 + sx * (data(i, "x_m") - data(0, "x_m"));
        let ey = px[0].1 + sy * (data(i, "y_m") - data(0, "y_m"));
        assert!(
            (x - ex).abs() < 0.02 && (y - ey).abs() < 0.02,
            "point {i}: ({x}, {y}) against ({ex}, {ey})"
        );
    }
    assert!(px.iter().any(|p| p.0.fract() != 0.0), "whole pixels only");
    assert!(
        texts(&doc).iter().any(|t| t.1 == "speed (m/s)"),
        "colour bar"
    );
    assert!(texts(&doc).iter().any(|t| t.1 == "start"));

    // Convergence: a dot per timed evaluation (and two in the legend), the
    // best-so-far line, x counting evaluations from 1 with the initial ones.
    let text = svg_of(&s, &id, "convergence");
    let doc = roxmltree::Document::parse(&text).expect("convergence.svg is XML");
    let timed = events
        .iter()
        .filter(|e| e["evaluation"]["lap_time_s"].is_number())
        .count();
    let circles = doc
        .descendants()
        .filter(|n| n.has_tag_name("circle"))
        .count();
    assert_eq!(circles, timed + 2);
    let labels = texts(&doc);
    assert!(labels
        .iter()
        .any(|t| t.1.starts_with("evaluation (1 = first initial line")));
    let best: Vec<usize> = events
        .iter()
        .filter(|e| e["best_lap_time_s"].is_number())
        .map(|e| e["seq"].as_u64().expect("seq") as usize + 1)
        .collect();
    let curve = polylines(&doc)
        .into_iter()
        .find(|p| p.len() == best.len())
        .expect("the best-so-far polyline");
    // Pixel -> evaluation from two tick labels of the x axis.
    let ticks: Vec<(f64, f64)> = labels
        .iter()
        .filter_map(|(x, t)| Some((x.expect("x"), t.parse::<f64>().ok()?)))
        .filter(|(_, v)| v.fract() == 0.0 && *v >= 10.0)
        .collect();
    let (a, b) = (ticks[0], ticks[1]);
    let evaluation_at = |px: f64| a.1 + (px - a.0) * (b.1 - a.1) / (b.0 - a.0);
    assert!((evaluation_at(curve[0].0) - best[0] as f64).abs() < 0.5);
    assert!((evaluation_at(curve[curve.len() - 1].0) - n as f64).abs() < 0.5);

    // Speed: speed, longitudinal and lateral acceleration at every point.
    let text = svg_of(&s, &id, "speed");
    let doc = roxmltree::Document::parse(&text).expect("speed.svg is XML");
    let full = polylines(&doc).iter().filter(|p| p.len() == n_line).count();
    assert!(full >= 3, "{full} polylines of {n_line} points");

    // GG: the car's envelope and a dot per point (plus one in the legend).
    let text = svg_of(&s, &id, "gg");
    let doc = roxmltree::Document::parse(&text).expect("gg.svg is XML");
    assert!(polylines(&doc)
        .iter()
        .any(|p| p.len() == raceline::plot::GG_ENVELOPE_POINTS + 2));
    let dots = doc
        .descendants()
        .filter(|n| n.has_tag_name("circle"))
        .count();
    assert_eq!(dots, n_line + 1);

    // The paper's figure: one line of `points` points per node marker.
    let text = svg_of(&s, &id, "iterations");
    let doc = roxmltree::Document::parse(&text).expect("iterations.svg is XML");
    let its = polylines(&doc).iter().filter(|p| p.len() == 137).count();
    assert_eq!(its, 5);
}

#[test]
fn geometry_gives_the_edges_the_nodes_and_the_lines_after_0_to_40_iterations() {
    let s = Server::shared();
    let id = submit(&s, &markers_job());
    wait_terminal(&s, &id, Duration::from_secs(60));
    let g = get_json(&s, &format!("/v1/jobs/{id}/geometry"), 200);
    let track = get_json(&s, "/v1/tracks/UCB", 200);
    let center = track["center_line"].as_array().expect("center line");
    let widths = track["widths"].as_array();
    let width = track["width"].as_f64();
    assert_eq!(g["left_edge"].as_array().map(Vec::len), Some(center.len()));
    assert_eq!(g["right_edge"].as_array().map(Vec::len), Some(center.len()));
    let xy = |v: &Value| (v[0].as_f64().expect("x"), v[1].as_f64().expect("y"));
    for (i, c) in center.iter().enumerate() {
        let (wl, wr) = match (widths, width) {
            (Some(w), _) => (w[i][0].as_f64().expect("l"), w[i][1].as_f64().expect("r")),
            (None, Some(w)) => (w, w),
            _ => panic!("track without widths: {track}"),
        };
        let (cx, cy) = xy(c);
        let (lx, ly) = xy(&g["left_edge"][i]);
        let (rx, ry) = xy(&g["right_edge"][i]);
        assert!(((lx - cx).hypot(ly - cy) - wl).abs() < 1e-9);
        assert!(((rx - cx).hypot(ry - cy) - wr).abs() < 1e-9);
        // Left of the direction of travel: the cross product is positive.
        let (nx, ny) = xy(&center[(i + 1) % center.len()]);
        assert!(
            (nx - cx) * (ly - cy) - (ny - cy) * (lx - cx) > 0.0,
            "point {i}"
        );
    }
    let job = get_json(&s, &format!("/v1/jobs/{id}"), 200);
    let nodes = job["result"]["nodes"].as_array().expect("nodes");
    let got = integers(&g["nodes"], "index");
    let want: Vec<u64> = nodes.iter().map(|n| n.as_u64().expect("node")).collect();
    assert_eq!(got, want);
    // Each iteration's lap time is the best of the events up to it.
    let events = events_of(&follow(&s, &id, None));
    assert_eq!(integers(&g["iterations"], "after"), [0, 10, 20, 30, 40]);
    for it in g["iterations"].as_array().expect("iterations") {
        let evaluations = it["evaluations"].as_u64().expect("evaluations") as usize;
        assert_eq!(
            evaluations,
            4 + it["after"].as_u64().expect("after") as usize
        );
        assert_eq!(
            it["lap_time_s"].as_f64(),
            events[evaluations - 1]["best_lap_time_s"].as_f64()
        );
        assert_eq!(it["line"].as_array().map(Vec::len), Some(137));
        assert_eq!(
            it["node_points"].as_array().map(Vec::len),
            Some(nodes.len())
        );
    }
    // Links are relative for the server's own page, absolute for a page on
    // another origin (they would resolve against that page's origin).
    let own = format!("/v1/jobs/{id}/plots/line.svg");
    assert_eq!(g["links"]["plots"]["line"].as_str(), Some(own.as_str()));
    let path = format!("/v1/jobs/{id}/geometry");
    let r = client()
        .get(s.at(&path))
        .header("Origin", "http://dash.example")
        .send()
        .expect("geometry");
    let (status, body) = checked("get", &path, r);
    assert_eq!(status, 200);
    let g: Value = serde_json::from_str(&body).expect("json");
    let line = g["links"]["plots"]["line"].as_str().expect("link");
    assert_eq!(line, s.at(&own));
    let r = client()
        .get(line)
        .send()
        .expect("plot by its absolute link");
    assert_eq!(r.status().as_u16(), 200);
}

#[test]
fn an_offset_line_job_has_edges_but_no_node_markers() {
    let s = Server::shared();
    let id = submit(
        &s,
        &json!({"track": "UCB", "vehicle": "f110",
                "options": {"method": "mincurv", "lap": "flying", "fine_points": 300}}),
    );
    let job = wait_terminal(&s, &id, Duration::from_secs(60));
    assert_eq!(job["status"], "done", "{job}");
    let g = get_json(&s, &format!("/v1/jobs/{id}/geometry"), 200);
    assert_eq!(g["nodes"], json!([]));
    assert_eq!(g["iterations"], json!([]));
    // No iterations plot: not linked, and asked for, a 404 that says why.
    assert!(g["links"]["plots"]["line"].is_string());
    assert!(g["links"]["plots"].get("iterations").is_none(), "{g}");
    let r = client()
        .get(s.at(&format!("/v1/jobs/{id}/plots/iterations.svg")))
        .send()
        .expect("iterations.svg");
    assert_eq!(r.status().as_u16(), 404);
    assert!(r.text().expect("body").contains("no node markers"));
    roxmltree::Document::parse(&svg_of(&s, &id, "line")).expect("line.svg is XML");
}

#[test]
fn plots_of_unknown_jobs_or_names_are_404_and_of_running_jobs_409() {
    let s = Server::shared();
    let unknown = "0b6f8a1e-0000-4000-8000-000000000000";
    for path in [
        format!("/v1/jobs/{unknown}/plots/line.svg"),
        format!("/v1/jobs/{unknown}/geometry"),
        "/v1/jobs/nope/geometry".to_string(),
    ] {
        let (status, _, body) = get_text(&s, &path);
        assert_eq!(status, 404, "{path}: {body}");
    }
    let id = submit(&s, &long_job(5));
    wait_evaluations(&s, &id, 1, Duration::from_secs(30));
    let (status, _, body) = get_text(&s, &format!("/v1/jobs/{id}/plots/bogus.svg"));
    assert_eq!(status, 404);
    assert!(body.contains("line.svg"), "{body}");
    let (status, _, body) = get_text(&s, &format!("/v1/jobs/{id}/plots/convergence.svg"));
    assert_eq!(status, 409, "{body}");
    let v: Value = serde_json::from_str(&body).expect("json");
    assert_eq!(v["error"]["code"], "conflict");
    // A running job already has its geometry: edges and the nodes to move.
    let g = get_json(&s, &format!("/v1/jobs/{id}/geometry"), 200);
    assert_eq!(g["status"], "running");
    assert!(!g["nodes"].as_array().expect("nodes").is_empty());
    assert_eq!(g["iterations"], json!([]));
    let r = client()
        .delete(s.at(&format!("/v1/jobs/{id}")))
        .send()
        .expect("cancel");
    assert_eq!(r.status().as_u16(), 202);
}

#[test]
fn optimize_writes_the_plots_into_the_plot_folder() {
    let dir = temp_dir().join("plots");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_raceline"))
        .args(["optimize", "--track", "ucb", "--vehicle", "f110"])
        .args([
            "--acquisition",
            "random",
            "--initial",
            "3",
            "--iterations",
            "12",
        ])
        .args(["--fine-points", "200", "--plot"])
        .arg(&dir)
        .output()
        .expect("raceline optimize");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for name in ["line", "convergence", "speed", "gg"] {
        let text = std::fs::read_to_string(dir.join(format!("{name}.svg"))).expect(name);
        let doc = roxmltree::Document::parse(&text).expect("an SVG document");
        assert_eq!(doc.root_element().tag_name().name(), "svg", "{name}");
    }
    // The default method (auto) moves an offset line: no node markers, so
    // no paper's figure of them.
    assert!(!dir.join("iterations.svg").exists());
    // A file where the folder should be: a message, exit code 2.
    let file = dir.join("line.svg");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_raceline"))
        .args(["optimize", "--track", "ucb", "--vehicle", "f110", "--plot"])
        .arg(&file)
        .output()
        .expect("raceline optimize");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--plot"));
}
