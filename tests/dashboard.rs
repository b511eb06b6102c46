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
    let report = drive_page(url, scenario, token);
    assert_eq!(
        report["console_errors"],
        Value::Array(vec![]),
        "console errors"
    );
    assert!(report["error_shown"].is_null(), "{}", report["error_shown"]);
    report
}

/// Runs `tests/browser/dashboard.mjs` against `url`; returns what it saw.
fn drive_page(url: &str, scenario: &str, token: Option<&str>) -> Value {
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
        .env("CHROMIUM", &chromium);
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
    assert_eq!(report["gg_circle"].as_u64(), Some(1));
    assert_eq!(report["plot_links"].as_array().map(Vec::len), Some(5));
    // Zoom and pan move the view.
    assert!(
        report["zoom"]["k"].as_f64() > Some(1.0),
        "{}",
        report["zoom"]
    );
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
    // No node markers for an offset-line method: the view says so.
    assert_eq!(report["iteration_lines"].as_u64(), Some(0));
    assert!(report["iterations_note"]
        .as_str()
        .is_some_and(|t| t.contains("no node markers")));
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
fn the_dashboard_compares_trials_with_the_mean_best_lap_and_its_95_band_per_method() {
    let s = Server::own(&["--workers", "2"], &[]);
    let report = drive(&s.url, "trials", None);
    let c = &report["compare"];
    let ids: Vec<&str> = c["ids"]
        .as_array()
        .expect("ids")
        .iter()
        .map(|v| v.as_str().expect("id"))
        .collect();
    assert_eq!(ids.len(), 6, "2 seeds for each of 3 methods: {c}");
    assert_eq!(c["methods"].as_u64(), Some(3));
    assert_eq!(c["band_paths"].as_u64(), Some(3), "one band per method");
    let jobs: Vec<Value> = ids
        .iter()
        .map(|id| get_json(&s, &format!("/v1/jobs/{id}"), 200))
        .collect();
    for row in c["rows"].as_array().expect("rows") {
        let method = row[0].as_str().expect("method");
        let laps: Vec<f64> = jobs
            .iter()
            .filter(|j| j["options"]["acquisition"] == method)
            .map(|j| j["result"]["lap_time_s"].as_f64().expect("lap"))
            .collect();
        assert_eq!(laps.len(), 2, "{method}");
        assert_eq!(row[1].as_str(), Some("2"));
        let mean = laps.iter().sum::<f64>() / 2.0;
        let sd = ((laps[0] - mean).powi(2) + (laps[1] - mean).powi(2)).sqrt();
        // The two-sided 95 % Student t quantile of one degree of freedom.
        let half = 12.706 * sd / 2f64.sqrt();
        assert_eq!(
            row[2].as_str(),
            Some(format!("{mean:.4}").as_str()),
            "{method}"
        );
        assert_eq!(
            row[3].as_str(),
            Some(format!("±{half:.4}").as_str()),
            "{method}"
        );
    }
}

#[test]
fn the_dashboard_shows_the_error_that_names_a_bad_field_and_submits_nothing() {
    let s = Server::own(&["--workers", "1"], &[]);
    let report = drive_page(&s.url, "invalid", None);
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
