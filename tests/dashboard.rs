//! The dashboard in a real browser: headless Chromium (Debian's `chromium`,
//! driven by playwright-core from `tests/browser/`) loads `/` from the real
//! server, submits a job through the form, watches the convergence chart
//! while it runs and checks the finished views against the job's JSON, with
//! no console errors. Screenshots go to `target/dashboard-artifacts/`.
//!
//! Needs `/usr/bin/chromium` (or `CHROMIUM`), `node` and
//! `tests/browser/node_modules`: `scripts/setup-tests.sh` installs them
//! (`prerequisites::ensure`, before the first page). Without them the tests
//! fail, saying what is missing.

mod api_support;

use api_support::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn artifacts() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/dashboard-artifacts");
    std::fs::create_dir_all(&dir).expect("artifacts folder");
    dir
}

/// Runs `tests/browser/dashboard.mjs` against `url`; returns what it saw,
/// after checking that the page showed no error and logged none.
fn drive(url: &str, scenario: &str, token: Option<&str>) -> Value {
    drive_with(url, scenario, token, &[])
}

/// [`drive`] with `env` set for the browser script.
fn drive_with(url: &str, scenario: &str, token: Option<&str>, env: &[(&str, &str)]) -> Value {
    let report = drive_page(url, scenario, token, env);
    assert_eq!(
        report["console_errors"],
        Value::Array(vec![]),
        "console errors"
    );
    assert!(report["error_shown"].is_null(), "{}", report["error_shown"]);
    report
}

/// Runs `tests/browser/dashboard.mjs` against `url`; returns what it saw.
fn drive_page(url: &str, scenario: &str, token: Option<&str>, env: &[(&str, &str)]) -> Value {
    prerequisites::ensure();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    assert!(
        Path::new(&chromium).exists(),
        "{chromium} is missing: install Debian's chromium (`apt-get install -y chromium`, as scripts/setup-tests.sh does) or set CHROMIUM"
    );
    assert!(
        root.join("tests/browser/node_modules/playwright-core")
            .exists(),
        "playwright-core is missing: run `npm ci --prefix tests/browser` (as scripts/setup-tests.sh does)"
    );
    let mut cmd = Command::new("node");
    cmd.arg(root.join("tests/browser/dashboard.mjs"))
        .arg(url)
        .arg(artifacts())
        .arg(scenario)
        .env("CHROMIUM", &chromium)
        .envs(env.iter().copied());
    if let Some(t) = token {
        cmd.arg(t);
    }
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run node (Node.js 20 is needed): {e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "the browser script failed: {}\n{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("the browser script printed no report ({e}): {stdout}"));
    std::fs::write(
        artifacts().join(format!("{scenario}-report.json")),
        serde_json::to_string_pretty(&report).expect("json"),
    )
    .expect("report");
    assert!(
        report["failure"].is_null(),
        "in the browser: {}",
        report["failure"]
    );
    report
}

/// What the finished views must show for `job` (its JSON from the API).
fn assert_views_match(s: &Server, report: &Value, job: &Value, token: Option<&str>) {
    let id = job["id"].as_str().expect("id");
    let result = &job["result"];
    let n = &report["numbers"];
    let shown = |f: &str| -> f64 {
        n[f]["value"]
            .as_str()
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{f} not shown: {n}"))
    };
    // The lap time shown first is the job's best lap: the line at 4x its
    // points; the search's grid's time is shown beside it.
    let lap = job["progress"]["best_lap_time_s"]
        .as_f64()
        .expect("best lap");
    assert_eq!(Some(lap), result["lap_time_check_s"].as_f64());
    assert_eq!(shown("lap_time"), lap);
    assert!(
        n["lap_time"]["text"]
            .as_str()
            .is_some_and(|t| t.starts_with(&format!("{lap:.4} ("))),
        "{n}"
    );
    assert_eq!(
        shown("lap_time_s"),
        result["lap_time_s"].as_f64().expect("lap")
    );
    assert_eq!(
        shown("margin_m"),
        result["options"]["margin_m"].as_f64().expect("margin")
    );
    assert_eq!(
        shown("lap_time_fine_s"),
        result["lap_time_fine_s"].as_f64().expect("fine")
    );
    assert_eq!(
        shown("min_edge_distance_m"),
        result["containment"]["min_edge_distance_m"]
            .as_f64()
            .expect("edge")
    );
    assert_eq!(
        shown("wall_time_s"),
        result["wall_time_s"].as_f64().expect("wall")
    );
    let evaluations = job["progress"]["evaluations"]
        .as_u64()
        .expect("evaluations");
    assert_eq!(shown("evaluations") as u64, evaluations);
    // Convergence: every evaluation, a dot for each one with a lap time.
    assert_eq!(report["convergence_points"].as_u64(), Some(evaluations));
    let mut req = client().get(s.at(&format!("/v1/jobs/{id}/events")));
    if let Some(t) = token {
        req = req.bearer_auth(t);
    }
    let events = events_of(&read_sse(req.send().expect("events")));
    let timed = events
        .iter()
        .filter(|e| e["evaluation"]["lap_time_s"].is_number())
        .count() as u64;
    assert_eq!(report["convergence_circles"].as_u64(), Some(timed));
    assert!(report["convergence_best_paths"].as_u64() >= Some(1));
    assert!(report["convergence_x_label"]
        .as_str()
        .is_some_and(|l| l.starts_with("evaluation")));
    // The track: surface, racing line at every served point, colour bar.
    let mut req = client().get(s.at(&format!("/v1/jobs/{id}/raceline")));
    if let Some(t) = token {
        req = req.bearer_auth(t);
    }
    let line: Value = req.send().expect("raceline").json().expect("json");
    let points = line["points"].as_array().expect("points").len() as u64;
    assert_eq!(report["track_line_points"].as_u64(), Some(points));
    assert!(report["track_line_segments"].as_u64() >= Some(1));
    assert_eq!(report["track_surface"].as_u64(), Some(1));
    assert_eq!(report["colour_bar"], true);
    assert_eq!(report["speed_points"].as_u64(), Some(points));
    assert!(
        report["speed_charts"].as_u64() >= Some(2),
        "speed and accelerations"
    );
    assert_eq!(report["gg_points"].as_u64(), Some(points));
    assert!(
        report["gg_envelopes"].as_u64() >= Some(1),
        "the car's envelope"
    );
    // Every server plot that applies: no iterations plot of an offset line.
    let mut req = client().get(s.at(&format!("/v1/jobs/{id}/geometry")));
    if let Some(t) = token {
        req = req.bearer_auth(t);
    }
    let g: Value = req.send().expect("geometry").json().expect("json");
    let nodes = g["iterations"].as_array().is_some_and(|i| !i.is_empty());
    let plots = if nodes { 5 } else { 4 };
    assert_eq!(report["plot_links"].as_array().map(Vec::len), Some(plots));
    assert_eq!(report["iterations_hidden"], !nodes);
    // A permalink to the view.
    assert_eq!(
        report["search"].as_str(),
        Some(format!("?job={id}").as_str())
    );
    // Zoom and pan move the view; the point under the pointer stays put.
    assert!(
        report["zoom"]["k"].as_f64() > Some(1.0),
        "{}",
        report["zoom"]
    );
    // A drag of (40, 20) px pans by as much.
    let pan = &report["pan"];
    assert!(
        (pan["dx"].as_f64().expect("dx") - 40.0).abs() < 1.0,
        "{pan}"
    );
    assert!(
        (pan["dy"].as_f64().expect("dy") - 20.0).abs() < 1.0,
        "{pan}"
    );
    let drifts = report["zoom_drift_px"].as_array().expect("drifts");
    assert_eq!(drifts.len(), 5);
    for d in drifts {
        assert!(
            d.as_f64().is_some_and(|d| d < 1.0),
            "drift per notch: {drifts:?}"
        );
    }
}

/// A server of its own, the page driven through `scenario`, and the JSON of
/// the job the page submitted.
fn submitted_through_the_page(scenario: &str) -> (Server, Value, Value) {
    let s = Server::own(&["--workers", "1"], &[]);
    let report = drive(&s.url, scenario, None);
    let id = report["job_id"].as_str().expect("job id");
    let job = get_json(&s, &format!("/v1/jobs/{id}"), 200);
    (s, report, job)
}

#[test]
fn the_dashboard_submits_a_ucb_job_follows_it_live_and_shows_what_the_job_json_says() {
    let (s, report, job) = submitted_through_the_page("ucb");
    let id = job["id"].as_str().expect("job id");
    assert_eq!(job["status"], "done");
    assert_eq!(job["track"], "UCB");
    assert_eq!(job["options"]["method"], "bo");
    // The form's defaults are the service's.
    assert_eq!(job["options"]["initial"], 10);
    assert_eq!(job["options"]["iterations"], 100);
    // While it ran, the chart grew: several sizes between none and all.
    let total = job["progress"]["total"].as_u64().expect("total");
    let mut growing: Vec<u64> = report["samples"]
        .as_array()
        .expect("samples")
        .iter()
        .map(|s| s["points"].as_u64().expect("points"))
        .filter(|&p| p > 0 && p < total)
        .collect();
    growing.dedup();
    assert!(
        growing.len() >= 2,
        "the chart did not update live: {growing:?}"
    );
    assert!(growing.windows(2).all(|w| w[0] < w[1]), "{growing:?}");
    assert_views_match(&s, &report, &job, None);
    // The paper's figure: one line per node marker the run reached.
    let g = get_json(&s, &format!("/v1/jobs/{id}/geometry"), 200);
    assert_eq!(report["iteration_lines"].as_u64(), Some(5));
    assert_eq!(
        g["iterations"].as_array().map(Vec::len),
        Some(5),
        "{}",
        g["iterations"]
    );
}

#[test]
fn the_dashboard_draws_a_full_size_circuit_found_by_method_auto() {
    let (s, report, job) = submitted_through_the_page("circuit");
    assert_eq!(job["status"], "done", "{job}");
    assert_eq!(job["track"], "Spielberg");
    // Uploaded as TUM CSV, read by the page: the built-in track's points and
    // widths (the edges lie at its widths from its center line).
    let id = job["id"].as_str().expect("id");
    let g = get_json(&s, &format!("/v1/jobs/{id}/geometry"), 200);
    let builtin = get_json(&s, "/v1/tracks/Spielberg", 200);
    assert_eq!(g["center_line"], builtin["center_line"]);
    let widths = builtin["widths"].as_array().expect("widths");
    for (i, c) in g["center_line"]
        .as_array()
        .expect("points")
        .iter()
        .enumerate()
    {
        let at = |v: &Value| (v[0].as_f64().expect("x"), v[1].as_f64().expect("y"));
        let (cx, cy) = at(c);
        let (lx, ly) = at(&g["left_edge"][i]);
        let left = widths[i][0].as_f64().expect("left");
        assert!(((lx - cx).hypot(ly - cy) - left).abs() < 1e-9, "point {i}");
    }
    assert_eq!(job["options"]["method"], "auto");
    assert_eq!(job["options"]["lap"], "flying");
    assert_eq!(job["options"]["margin_m"], 0.6);
    assert_views_match(&s, &report, &job, None);
    // No node markers for an offset-line method: no paper's figure, and
    // no dashed end of random initial lines it never had.
    assert_eq!(report["iteration_lines"].as_u64(), Some(0));
    let caption = report["convergence_caption"].as_str().expect("caption");
    assert!(caption.contains("no random initial lines"), "{caption}");
}

#[test]
fn the_dashboard_streams_from_a_private_server_with_the_token() {
    let token = "dashboard-test-token";
    let s = Server::own(&["--private", "--token", token, "--workers", "1"], &[]);
    // The page loads without the token; the data does not.
    let r = client().get(s.at("/")).send().expect("page");
    assert_eq!(r.status().as_u16(), 200);
    let r = client().get(s.at("/v1/jobs")).send().expect("jobs");
    assert_eq!(r.status().as_u16(), 401);
    let report = drive(&s.url, "private", Some(token));
    let id = report["job_id"].as_str().expect("job id");
    let job: Value = client()
        .get(s.at(&format!("/v1/jobs/{id}")))
        .bearer_auth(token)
        .send()
        .expect("job")
        .json()
        .expect("json");
    assert_eq!(job["status"], "done");
    assert_eq!(job["progress"]["evaluations"], 8);
    assert_views_match(&s, &report, &job, Some(token));
}

#[test]
fn the_page_and_its_assets_come_from_the_binary_and_fetch_nothing_elsewhere() {
    let s = Server::shared();
    let r = client().get(s.at("/")).send().expect("page");
    let (status, page) = checked("get", "/", r);
    assert_eq!(status, 200);
    // Every script and style sheet the page names is served by the server.
    let mut named = 0;
    for part in page.split(['"', '\'']) {
        if let Some(file) = part.strip_prefix("/dashboard/") {
            let r = client().get(s.at(part)).send().expect("asset");
            let (status, body) = checked("get", part, r);
            assert_eq!(status, 200, "{file}");
            assert!(!body.is_empty(), "{file}");
            named += 1;
        }
    }
    assert_eq!(named, 4, "{page}");
    assert!(
        !page.contains("http://") && !page.contains("https://"),
        "{page}"
    );
    let r = client()
        .get(s.at("/dashboard/nope.js"))
        .send()
        .expect("asset");
    let (status, body) = checked("get", "/dashboard/nope.js", r);
    assert_eq!(status, 404);
    assert!(body.contains("nope.js"), "{body}");
}

#[test]
fn the_dashboard_submits_trials_as_one_comparison_job_and_draws_each_arm_from_its_report() {
    let s = Server::own(&["--workers", "2"], &[]);
    let report = drive(&s.url, "trials", None);
    let c = &report["compare"];
    let id = c["job_id"].as_str().expect("the comparison job");
    assert_eq!(
        get_json(&s, "/v1/jobs", 200)["total"],
        1,
        "one job, not six"
    );
    let job = get_json(&s, &format!("/v1/jobs/{id}"), 200);
    assert_eq!(job["status"], "done", "{job}");
    assert_eq!(job["comparison"]["trials"], 2);
    assert_eq!(c["search"].as_str(), Some(format!("?job={id}").as_str()));
    // Titled by its arms, not by one run's method.
    let title = c["title"].as_str().expect("title");
    assert!(
        title.contains("ei vs nei vs random over 2 seeds"),
        "{title}"
    );
    assert!(!title.contains("bo (ei)"), "{title}");
    // One band and one mean per arm, never runs joined; each arm's best line.
    assert_eq!(c["arms"].as_u64(), Some(3));
    assert_eq!(c["band_paths"].as_u64(), Some(3));
    assert_eq!(c["mean_paths"].as_u64(), Some(3));
    assert_eq!(c["arm_lines"].as_u64(), Some(3));
    // The table is the server's report, arm by arm.
    let arms = get_json(&s, &format!("/v1/jobs/{id}/arms"), 200);
    let rows = c["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 3);
    for (row, arm) in rows.iter().zip(arms["arms"].as_array().expect("arms")) {
        let cell = |k: usize| row[k].as_str().expect("cell").to_string();
        assert_eq!(cell(0), arm["name"].as_str().expect("name"));
        assert_eq!(cell(1), "2");
        let f = |v: &Value, d: usize| format!("{:.*}", d, v.as_f64().expect("number"));
        assert_eq!(cell(2), f(&arm["final_mean_s"], 4));
        assert_eq!(cell(3), format!("±{}", f(&arm["final_ci95_s"], 4)));
        assert_eq!(cell(4), f(&arm["best"]["lap_time_s"], 4));
        assert_eq!(cell(5), arm["best"]["seed"].to_string());
    }
}

#[test]
fn the_gg_diagram_of_the_gt_car_reaches_past_mu_g_and_the_page_works_at_390_px() {
    let (s, report, job) = submitted_through_the_page("gt");
    assert_eq!(job["status"], "done", "{job}");
    assert_eq!(job["vehicle"], "GT");
    assert_views_match(&s, &report, &job, None);
    // The placeholders are the server's defaults for bo.
    let d = get_json(&s, "/v1/defaults", 200);
    for k in ["initial", "iterations", "seed", "points", "tolerance_s"] {
        assert_eq!(
            report["placeholders"][k].as_str(),
            Some(d["methods"]["bo"][k].to_string().as_str()),
            "{k}"
        );
    }
    // The envelope at the line's top speed: downforce takes it past mu g,
    // as far as the server's envelope goes.
    let id = job["id"].as_str().expect("id");
    let g = get_json(&s, &format!("/v1/jobs/{id}/geometry"), 200);
    let reach = g["gg"]["envelopes"]
        .as_array()
        .expect("envelopes")
        .iter()
        .flat_map(|e| {
            e["points"]
                .as_array()
                .expect("points")
                .iter()
                .map(|p| p[0].as_f64().expect("lat").abs())
        })
        .fold(0.0, f64::max);
    let gg = &report["gg"];
    assert_eq!(gg["envelopes"].as_u64(), Some(4));
    let mu_g = gg["mu_g"].as_f64().expect("mu g");
    assert!((mu_g - 1.5 * 9.81).abs() < 1e-9, "{gg}");
    assert!(gg["reach"].as_f64().expect("reach") > 1.2 * mu_g, "{gg}");
    assert!((gg["reach"].as_f64().expect("reach") - reach).abs() < 1e-9);
    assert!(
        gg["point_colours"].as_u64() > Some(10),
        "points coloured by speed: {gg}"
    );
    // The speed plot: a band per run of one limit, the server's braking points.
    let sp = &report["speed"];
    assert!(sp["limit_bands"].as_u64() >= Some(2), "{sp}");
    assert_eq!(sp["band_rects"], sp["limit_bands"]);
    let brakes = g["braking_points"]
        .as_array()
        .expect("braking points")
        .len() as u64;
    assert!(brakes >= 1, "Spielberg has braking zones");
    assert_eq!(sp["braking_points"].as_u64(), Some(brakes));
    assert_eq!(sp["braking_marks"].as_u64(), Some(brakes));
    // At 390 px: no horizontal scroll, every figure drawn inside the page.
    let phone = &report["phone"];
    assert_eq!(phone["inner_width"].as_u64(), Some(390));
    assert!(phone["scroll_width"].as_u64() <= Some(390), "{phone}");
    assert!(phone["form_right"].as_f64() <= Some(390.0), "{phone}");
    let figures = phone["figures"].as_array().expect("figures");
    // Track, convergence, speed, GG (this short run recorded no line after
    // some iterations: no paper's figure).
    assert_eq!(figures.len(), 4, "{phone}");
    for f in figures {
        assert!(f["svgs"].as_u64() >= Some(1), "{f}");
        assert!(f["marks"].as_u64() > Some(10), "{f}");
        assert!(f["widest"].as_f64() <= Some(390.0), "{f}");
    }
}

/// A finished bo job of 3 + `iterations` random evaluations on UCB, or on
/// an uploaded circle of radius 20 m named `track`.
fn small_job(s: &Server, track: &str, seed: u64, iterations: u64) -> String {
    let body = if track == "UCB" {
        serde_json::json!({"track": track, "vehicle": "f110", "options": {"method": "bo", "acquisition": "random",
            "initial": 3, "iterations": iterations, "seed": seed, "points": 60, "fine_points": 200, "margin_m": 0.0}})
    } else {
        // Another track: an uploaded circle of radius 20 m.
        let csv: String = (0..40)
            .map(|i| {
                let a = std::f64::consts::TAU * f64::from(i) / 40.0;
                format!("{:.4},{:.4},3,3\n", 20.0 * a.cos(), 20.0 * a.sin())
            })
            .collect();
        serde_json::json!({"track": {"name": track, "csv": csv}, "vehicle": "f110", "options": {"method": "bo",
            "acquisition": "random", "initial": 3, "iterations": 0, "points": 60, "fine_points": 200, "margin_m": 0.0}})
    };
    let id = submit(s, &body);
    let job = wait_terminal(s, &id, std::time::Duration::from_secs(60));
    assert_eq!(job["status"], "done", "{job}");
    id
}

#[test]
fn two_checked_lines_of_one_track_are_compared_with_their_delta_and_of_two_tracks_refused() {
    let s = Server::own(&["--workers", "2"], &[]);
    let (a, b, c) = (
        small_job(&s, "UCB", 2, 0),
        small_job(&s, "UCB", 5, 3),
        small_job(&s, "circle", 1, 0),
    );
    let ids = format!("{a},{b},{c}");
    let report = drive_with(&s.url, "lines", None, &[("RACELINE_LINES", &ids)]);
    let refused = report["refused"].as_str().expect("why not");
    assert!(
        refused.contains("different tracks") && refused.contains("circle"),
        "{refused}"
    );
    assert_eq!(report["refused_view_shown"], false);
    let l = &report["lines"];
    assert_eq!(l["search"].as_str(), Some(format!("?a={a}&b={b}").as_str()));
    let compared = get_json(&s, &format!("/v1/compare?a={a}&b={b}"), 200);
    let delta = compared["delta_s"].as_array().expect("delta");
    assert_eq!(l["delta_points"].as_u64(), Some(delta.len() as u64));
    assert_eq!(l["delta_end"].as_f64(), delta[delta.len() - 1].as_f64());
    assert_eq!(l["delta_paths"].as_u64(), Some(1));
    assert_eq!(l["line_paths"].as_u64(), Some(2), "both lines on the track");
    assert_eq!(l["speed_paths"].as_u64(), Some(2), "both speed traces");
    let rows = l["sectors"].as_array().expect("sectors");
    assert_eq!(rows.len(), 3, "thirds by default");
    for (row, sector) in rows
        .iter()
        .zip(compared["sectors"].as_array().expect("sectors"))
    {
        assert_eq!(
            row[5]
                .as_str()
                .map(|t| t.trim_start_matches('+').to_string()),
            Some(format!("{:.3}", sector["delta_s"].as_f64().expect("delta")))
        );
    }
    assert!(l["svg_link"]
        .as_str()
        .is_some_and(|h| h.starts_with("/v1/compare.svg?")));
    // The user's sectors: in the table and the permalink.
    let rows = report["user_sectors"].as_array().expect("user sectors");
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[1][1].as_str(), Some("4.0"));
    assert_eq!(rows[2][1].as_str(), Some("9.5"));
    assert!(
        report["user_search"]
            .as_str()
            .is_some_and(|q| q.ends_with("&sectors=4%2C9.5")),
        "{}",
        report["user_search"]
    );
}

#[test]
fn a_rejected_upload_clears_the_file_blocks_submit_and_runs_no_track() {
    let s = Server::own(&["--workers", "1"], &[]);
    let report = drive_page(&s.url, "upload", None, &[]);
    assert!(report["failure"].is_null(), "{}", report["failure"]);
    let client_side = &report["client_refused"];
    assert_eq!(client_side["file"], "", "{client_side}");
    assert_eq!(client_side["files"], 0);
    assert_eq!(client_side["submit_disabled"], true);
    assert!(
        client_side["info"]
            .as_str()
            .is_some_and(|t| t.contains("rejected") && t.contains("3 columns")),
        "{client_side}"
    );
    assert_eq!(client_side["jobs_added"], 0);
    let server_side = &report["server_refused"];
    assert_eq!(server_side["file"], "", "{server_side}");
    assert_eq!(server_side["submit_disabled"], true);
    assert!(
        server_side["error"]
            .as_str()
            .is_some_and(|e| e.starts_with("422")),
        "{server_side}"
    );
    assert_eq!(server_side["jobs_added"], 0);
    assert_eq!(report["picked_again"]["submit_disabled"], false);
    assert_eq!(get_json(&s, "/v1/jobs", 200)["total"], 0);
    // The browser logs the refused request, and nothing else.
    let errors = report["console_errors"].as_array().expect("console errors");
    assert!(
        errors
            .iter()
            .all(|e| e.as_str().is_some_and(|e| e.contains("422"))),
        "{errors:?}"
    );
}

#[test]
fn the_dashboard_shows_the_error_that_names_a_bad_field_and_submits_nothing() {
    let s = Server::own(&["--workers", "1"], &[]);
    let report = drive_page(&s.url, "invalid", None, &[]);
    let shown = report["error_shown"].as_str().expect("an error is shown");
    assert!(shown.starts_with("422 invalid"), "{shown}");
    assert!(shown.contains("(field: options.iterations)"), "{shown}");
    // The browser logs the refused request, and nothing else.
    let errors = report["console_errors"].as_array().expect("console errors");
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].as_str().is_some_and(|e| e.contains("422")),
        "{errors:?}"
    );
    assert_eq!(report["jobs_listed"].as_u64(), Some(0));
    assert_eq!(get_json(&s, "/v1/jobs", 200)["total"], 0);
}
