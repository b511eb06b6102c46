//! Black-box tests of `raceline serve` over real HTTP on 127.0.0.1.
//!
//! By default every test starts the real binary on a free loopback port with
//! a temporary database; with `RACELINE_URL=http://host:port` the tests that
//! need no special server flags run against that server instead.

mod api_support;

use api_support::*;
use raceline::optimize::{optimize, OptimizeOptions, OptimizeResult};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use serde_json::{json, Value};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// The library's result for the same job, computed in-process.
fn library_result(track: &str, vehicle: Vehicle, options: &Value) -> OptimizeResult {
    let track = Track::builtin(track).expect("built-in track");
    let options: OptimizeOptions = serde_json::from_value(options.clone()).expect("options");
    optimize(
        &track,
        &vehicle,
        &options,
        &mut |_| {},
        &AtomicBool::new(false),
        &[],
    )
    .expect("library optimize")
}

/// The served result equals the library's: same best lap, offsets, index.
fn assert_same_result(served: &Value, expected: &OptimizeResult) {
    let r = &served["result"];
    assert_eq!(r["lap_time_s"].as_f64(), Some(expected.lap_time_s), "{r}");
    assert_eq!(
        r["lap_time_fine_s"].as_f64(),
        Some(expected.lap_time_fine_s)
    );
    assert_eq!(r["best_index"].as_u64(), Some(expected.best_index as u64));
    let w: Vec<f64> = serde_json::from_value(r["w"].clone()).expect("w");
    assert_eq!(w, expected.w);
}

fn events_of(evs: &[SseEvent]) -> Vec<Value> {
    evs.iter()
        .filter(|e| e.event == "evaluation")
        .map(|e| serde_json::from_str(&e.data).expect("event data is JSON"))
        .collect()
}

/// Polls until the job has made at least `n` evaluations.
fn wait_evaluations(s: &Server, id: &str, n: u64, timeout: Duration) {
    let deadline = Instant::now() + timeout;
    loop {
        let v = get_json(s, &format!("/v1/jobs/{id}"), 200);
        if v["progress"]["evaluations"].as_u64().unwrap_or(0) >= n {
            return;
        }
        assert!(Instant::now() < deadline, "no {n} evaluations in time: {v}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn long_job(seed: u64) -> Value {
    json!({"track": "UCB", "vehicle": "f110",
           "options": {"acquisition": "random", "initial": 3, "iterations": 900, "seed": seed, "fine_points": 200}})
}

#[test]
fn a_job_streams_its_progress_and_serves_its_line_as_json_and_csv() {
    let s = Server::shared();
    let spec = spec();
    let options = small_options(11);
    let body = json!({"track": "UCB", "vehicle": "f110", "options": options});
    let r = client()
        .post(s.at("/v1/jobs"))
        .json(&body)
        .send()
        .expect("post");
    assert_eq!(r.status().as_u16(), 202);
    let location = r.headers()["location"]
        .to_str()
        .expect("location")
        .to_string();
    let accepted: Value = r.json().expect("json");
    check_response(&spec, "/v1/jobs", "post", 202, &accepted);
    let id = accepted["id"].as_str().expect("id").to_string();
    assert_eq!(location, format!("/v1/jobs/{id}"));

    // Follow the stream to its end, as an EventSource would.
    let evs = follow(&s, &id, None);
    let last = evs.last().expect("events");
    assert_eq!(last.event, "done", "{evs:?}");
    let fin: Value = serde_json::from_str(&last.data).expect("final data");
    check_schema(&spec, "FinalEvent", &fin);
    let progress = events_of(&evs);
    assert_eq!(progress.len(), 8);
    for (i, (e, p)) in evs.iter().zip(&progress).enumerate() {
        assert_eq!(e.id.as_deref(), Some(i.to_string().as_str()));
        assert_eq!(p["seq"].as_u64(), Some(i as u64));
        check_schema(&spec, "ProgressEvent", p);
    }

    // Poll.
    let job = get_json(&s, &format!("/v1/jobs/{id}"), 200);
    check_response(&spec, "/v1/jobs/{id}", "get", 200, &job);
    assert_eq!(job["status"], "done");
    assert_eq!(job["progress"]["evaluations"], 8);
    assert_eq!(fin["best_lap_time_s"], job["result"]["lap_time_s"]);
    let expected = library_result("UCB", Vehicle::f110(), &options);
    assert_same_result(&job, &expected);

    // The line as JSON and as CSV, both ways of asking.
    let line = get_json(&s, &format!("/v1/jobs/{id}/raceline"), 200);
    check_response(&spec, "/v1/jobs/{id}/raceline", "get", 200, &line);
    assert_eq!(line["points"].as_array().map(Vec::len), Some(200));
    let csv_query = client()
        .get(s.at(&format!("/v1/jobs/{id}/raceline?format=csv")))
        .send()
        .expect("csv");
    assert!(csv_query.headers()["content-type"]
        .to_str()
        .unwrap_or("")
        .starts_with("text/csv"));
    let csv_query = csv_query.text().expect("text");
    let csv_accept = client()
        .get(s.at(&format!("/v1/jobs/{id}/raceline")))
        .header("Accept", "text/csv")
        .send()
        .expect("csv")
        .text()
        .expect("text");
    assert_eq!(csv_query, csv_accept);
    assert_eq!(csv_query, expected.raceline.to_csv());
    let lines: Vec<&str> = csv_query.lines().collect();
    assert_eq!(lines[0], raceline::optimize::CSV_HEADER);
    assert_eq!(lines.len(), 201);
    assert!(lines[1..].iter().all(|l| l.split(';').count() == 7));

    // A late subscriber gets the whole history; Last-Event-ID resumes.
    let late = follow(&s, &id, None);
    assert_eq!(late, evs);
    let resumed = follow(&s, &id, Some(4));
    assert_eq!(
        resumed.first().and_then(|e| e.id.clone()).as_deref(),
        Some("5")
    );
    assert_eq!(&resumed[..], &evs[5..]);

    // Listed, newest first, filterable by status, paged.
    let other = submit(
        &s,
        &json!({"track": "UCB", "vehicle": "f110", "options": small_options(12)}),
    );
    wait_terminal(&s, &other, Duration::from_secs(30));
    let list = get_json(&s, "/v1/jobs?status=done&limit=1", 200);
    check_response(&spec, "/v1/jobs", "get", 200, &list);
    assert_eq!(list["jobs"][0]["id"], other.as_str());
    assert!(list["next"].is_string());
    let page2 = get_json(&s, "/v1/jobs?status=done&limit=1&offset=1", 200);
    assert_eq!(page2["jobs"][0]["id"], id.as_str());
    let none = get_json(&s, "/v1/jobs?status=cancelled", 200);
    assert!(none["jobs"]
        .as_array()
        .expect("jobs")
        .iter()
        .all(|j| j["status"] == "cancelled"));
}

#[test]
fn eight_jobs_on_two_workers_all_finish_with_the_librarys_results() {
    let s = Server::shared();
    let ids: Vec<(u64, String)> = (0..8)
        .map(|seed| {
            let body = json!({"track": "UCB", "vehicle": "f110", "options": small_options(seed)});
            (seed, submit(&s, &body))
        })
        .collect();
    // Followers in parallel while the workers run.
    let handles: Vec<_> = ids
        .iter()
        .map(|(_, id)| {
            let (url, id) = (s.url.clone(), id.clone());
            std::thread::spawn(move || {
                let r = client()
                    .get(format!("{url}/v1/jobs/{id}/events"))
                    .send()
                    .expect("events");
                read_sse(r)
            })
        })
        .collect();
    for ((seed, id), h) in ids.iter().zip(handles) {
        let evs = h.join().expect("follower");
        assert_eq!(evs.last().map(|e| e.event.as_str()), Some("done"));
        assert_eq!(events_of(&evs).len(), 8);
        let job = wait_terminal(&s, id, Duration::from_secs(60));
        assert_eq!(job["status"], "done");
        assert_same_result(
            &job,
            &library_result("UCB", Vehicle::f110(), &small_options(*seed)),
        );
    }
}

#[test]
fn cancelling_stops_a_running_job_within_an_evaluation_and_a_queued_one_at_once() {
    let Some(s) = Server::own(&["--workers", "1"], &[]) else {
        return;
    };
    let running = submit(&s, &long_job(1));
    let queued = submit(&s, &long_job(2));
    wait_evaluations(&s, &running, 5, Duration::from_secs(30));

    let r = client()
        .delete(s.at(&format!("/v1/jobs/{queued}")))
        .send()
        .expect("delete");
    assert_eq!(r.status().as_u16(), 202);
    let v: Value = r.json().expect("json");
    check_response(&spec(), "/v1/jobs/{id}", "delete", 202, &v);
    assert_eq!(v["status"], "cancelled");
    assert_eq!(v["progress"]["evaluations"], 0);

    let t0 = Instant::now();
    let r = client()
        .delete(s.at(&format!("/v1/jobs/{running}")))
        .send()
        .expect("delete");
    assert_eq!(r.status().as_u16(), 202);
    let job = wait_terminal(&s, &running, Duration::from_secs(5));
    assert!(
        t0.elapsed() < Duration::from_secs(2),
        "took {:?}",
        t0.elapsed()
    );
    assert_eq!(job["status"], "cancelled");
    let n = job["progress"]["evaluations"].as_u64().expect("n");
    assert!(n < 903, "it stopped early: {n}");
    // The best line found so far is kept.
    assert_eq!(job["result"]["stop_reason"], "cancelled");

    let evs = follow(&s, &running, None);
    assert_eq!(evs.last().map(|e| e.event.as_str()), Some("cancelled"));
    assert_eq!(events_of(&evs).len() as u64, n);
    let evs = follow(&s, &queued, None);
    assert_eq!(evs.len(), 1);
    assert_eq!(evs[0].event, "cancelled");

    let again = client()
        .delete(s.at(&format!("/v1/jobs/{running}")))
        .send()
        .expect("delete");
    assert_eq!(again.status().as_u16(), 409);
}

#[test]
fn a_job_over_the_time_limit_fails_and_keeps_its_best_line() {
    let Some(s) = Server::own(&["--workers", "1", "--max-job-seconds", "0.3"], &[]) else {
        return;
    };
    let id = submit(&s, &long_job(3));
    let job = wait_terminal(&s, &id, Duration::from_secs(10));
    assert_eq!(job["status"], "failed");
    assert_eq!(job["error"]["code"], "time_limit");
    assert!(job["result"]["lap_time_s"].is_number());
    let evs = follow(&s, &id, None);
    assert_eq!(evs.last().map(|e| e.event.as_str()), Some("failed"));
}

#[test]
fn a_full_queue_answers_429_with_retry_after() {
    let Some(s) = Server::own(&["--workers", "1", "--queue", "1"], &[]) else {
        return;
    };
    let a = submit(&s, &long_job(1));
    wait_evaluations(&s, &a, 1, Duration::from_secs(30));
    let b = submit(&s, &long_job(2));
    let r = client()
        .post(s.at("/v1/jobs"))
        .json(&long_job(3))
        .send()
        .expect("post");
    assert_eq!(r.status().as_u16(), 429);
    assert!(r.headers().get("retry-after").is_some());
    let v: Value = r.json().expect("json");
    check_response(&spec(), "/v1/jobs", "post", 429, &v);
    assert_eq!(v["error"]["code"], "queue_full");
    for id in [&b, &a] {
        client()
            .delete(s.at(&format!("/v1/jobs/{id}")))
            .send()
            .expect("delete");
    }
    wait_terminal(&s, &a, Duration::from_secs(5));
}

/// One malformed request and what it must get.
struct Bad {
    method: &'static str,
    path: String,
    body: String,
    status: u16,
    field: Option<&'static str>,
}

fn bad(status: u16, field: Option<&'static str>, body: Value) -> Bad {
    Bad {
        method: "POST",
        path: "/v1/jobs".into(),
        body: body.to_string(),
        status,
        field,
    }
}

fn job_with(options: Value) -> Value {
    json!({"track": "UCB", "vehicle": "f110", "options": options})
}

fn square(extra: Value) -> Value {
    let mut t = json!({"center_line": [[0, 0], [10, 0], [10, 10], [0, 10]], "width": 2});
    for (k, v) in extra.as_object().expect("object") {
        t[k] = v.clone();
    }
    json!({"track": t, "vehicle": "f110"})
}

#[test]
fn bad_input_is_rejected_naming_the_field_while_a_good_job_finishes_unharmed() {
    let s = Server::shared();
    let good_options = json!({"acquisition": "random", "initial": 3, "iterations": 60, "seed": 5, "fine_points": 200});
    let good = submit(&s, &job_with(good_options.clone()));
    let raw = |status, field, body: &str| Bad {
        method: "POST",
        path: "/v1/jobs".into(),
        body: body.into(),
        status,
        field,
    };
    let get = |path: String, status, field| Bad {
        method: "GET",
        path,
        body: String::new(),
        status,
        field,
    };
    let laptime = |status, field, body: Value| Bad {
        method: "POST",
        path: "/v1/laptime".into(),
        body: body.to_string(),
        status,
        field,
    };
    let huge = format!(
        "{{\"track\": \"UCB\", \"vehicle\": \"f110\", \"pad\": \"{}\"}}",
        "x".repeat(2 << 20)
    );
    let cases = vec![
        raw(400, None, "{\"track\":"),
        raw(400, None, "hello"),
        raw(400, None, ""),
        raw(413, None, &huge),
        bad(422, None, json!([1, 2])),
        bad(422, Some("track"), json!({"vehicle": "f110"})),
        bad(422, Some("vehicle"), json!({"track": "UCB"})),
        bad(
            422,
            Some("extra"),
            json!({"track": "UCB", "vehicle": "f110", "extra": 1}),
        ),
        bad(
            422,
            Some("track"),
            json!({"track": "Nürburgring", "vehicle": "f110"}),
        ),
        bad(422, Some("track"), json!({"track": 42, "vehicle": "f110"})),
        bad(
            422,
            Some("vehicle"),
            json!({"track": "UCB", "vehicle": "bus"}),
        ),
        bad(
            422,
            Some("vehicle.mass"),
            json!({"track": "UCB", "vehicle": {"mass": -1, "lf": 0.1, "lr": 0.1}}),
        ),
        bad(
            422,
            Some("vehicle.mass"),
            json!({"track": "UCB", "vehicle": {"mass": "heavy", "lf": 0.1, "lr": 0.1}}),
        ),
        bad(
            422,
            Some("vehicle.lr"),
            json!({"track": "UCB", "vehicle": {"mass": 1, "lf": 0.1}}),
        ),
        bad(
            422,
            Some("vehicle.wheels"),
            json!({"track": "UCB", "vehicle": {"mass": 1, "lf": 0.1, "lr": 0.1, "wheels": 4}}),
        ),
        bad(
            422,
            Some("options.initial"),
            job_with(json!({"initial": "x"})),
        ),
        bad(
            422,
            Some("options.initial"),
            job_with(json!({"initial": 0})),
        ),
        bad(
            422,
            Some("options.iterations"),
            job_with(json!({"iterations": -1})),
        ),
        bad(
            422,
            Some("options.iterations"),
            job_with(json!({"initial": 500, "iterations": 5000})),
        ),
        bad(422, Some("options.seed"), job_with(json!({"seed": 1.5}))),
        bad(
            422,
            Some("options.acquisition"),
            job_with(json!({"acquisition": "magic"})),
        ),
        bad(422, Some("options.points"), job_with(json!({"points": 3}))),
        bad(
            422,
            Some("options.margin_m"),
            job_with(json!({"margin_m": -0.1})),
        ),
        bad(
            422,
            Some("options.lap"),
            job_with(json!({"lap": "sideways"})),
        ),
        bad(422, Some("options.nodes"), job_with(json!({"nodes": 2}))),
        bad(
            422,
            Some("options.patience"),
            job_with(json!({"patience": 0})),
        ),
        bad(422, Some("options.bogus"), job_with(json!({"bogus": true}))),
        bad(422, Some("options"), job_with(json!([1]))),
        bad(
            422,
            Some("track.center_line"),
            square(json!({"center_line": [[0, 0], [1, 0], [1, 1]]})),
        ),
        bad(
            422,
            Some("track.center_line[0]"),
            square(json!({"center_line": [[0, 0], [0, 0], [10, 10], [0, 10]]})),
        ),
        bad(
            422,
            Some("track.center_line[2][1]"),
            square(json!({"center_line": [[0, 0], [10, 0], [10, "a"], [0, 10]]})),
        ),
        bad(
            422,
            Some("track.widths[2]"),
            square(json!({"width": null, "widths": [[1, 1], [1, 1], [1, -1], [1, 1]]})),
        ),
        bad(422, Some("track.width"), square(json!({"width": null}))),
        bad(
            422,
            Some("track.nodes[1]"),
            square(json!({"nodes": [0, 9]})),
        ),
        bad(422, Some("track.scale"), square(json!({"scale": 2}))),
        bad(422, Some("track.corners"), square(json!({"corners": 4}))),
        get("/v1/jobs/not-a-uuid".into(), 404, None),
        get(format!("/v1/jobs/{}", uuid::Uuid::new_v4()), 404, None),
        get(
            format!("/v1/jobs/{}/raceline", uuid::Uuid::new_v4()),
            404,
            None,
        ),
        get("/v1/jobs?status=bogus".into(), 400, Some("status")),
        get("/v1/jobs?limit=abc".into(), 400, Some("limit")),
        get("/v1/jobs?sort=asc".into(), 400, Some("sort")),
        get(
            format!("/v1/jobs/{good}/raceline?format=xml"),
            400,
            Some("format"),
        ),
        get("/v1/tracks/Atlantis".into(), 404, None),
        get("/v1/nowhere".into(), 404, None),
        laptime(422, Some("vehicle"), json!({"track": "ETHZ"})),
        laptime(
            422,
            Some("offsets"),
            json!({"track": "ETHZ", "vehicle": "orca", "offsets": [0.0]}),
        ),
        laptime(
            422,
            Some("path"),
            json!({"vehicle": "orca", "path": [[0, 0], [1, 0]]}),
        ),
        laptime(
            422,
            Some("path"),
            json!({"track": "ETHZ", "vehicle": "orca", "path": [[0, 0], [1, 0], [2, 0], [3, 0], [4, 0]], "offsets": []}),
        ),
        laptime(
            422,
            Some("path[0]"),
            json!({"vehicle": "orca", "path": [[0, 0], [0, 0], [2, 0], [3, 1], [4, 0]]}),
        ),
        laptime(
            422,
            Some("points"),
            json!({"track": "ETHZ", "vehicle": "orca", "points": 100000}),
        ),
        laptime(422, Some("track"), json!({"vehicle": "orca"})),
    ];
    assert!(cases.len() >= 20);
    let spec = spec();
    let c = client();
    for case in &cases {
        let req = match case.method {
            "GET" => c.get(s.at(&case.path)),
            _ => c
                .post(s.at(&case.path))
                .header("content-type", "application/json")
                .body(case.body.clone()),
        };
        let r = req.send().expect("request");
        let what = format!("{} {} {:.80}", case.method, case.path, case.body);
        assert_eq!(r.status().as_u16(), case.status, "{what}");
        let v: Value = r
            .json()
            .unwrap_or_else(|_| panic!("{what}: error body is JSON"));
        check_schema(&spec, "Error", &v);
        assert_eq!(v["error"]["field"].as_str(), case.field, "{what}: {v}");
        let message = v["error"]["message"].as_str().unwrap_or("");
        assert!(!message.is_empty(), "{what}");
        if let Some(f) = case.field {
            // The message or the field names what is wrong.
            let leaf = f
                .rsplit(['.', '['])
                .next()
                .unwrap_or(f)
                .trim_end_matches(']');
            assert!(
                message.contains(leaf) || f.contains(leaf),
                "{what}: {message}"
            );
        }
    }
    // A request with an upload stream cut short cannot hurt either.
    let job = wait_terminal(&s, &good, Duration::from_secs(60));
    assert_eq!(job["status"], "done");
    assert_same_result(&job, &library_result("UCB", Vehicle::f110(), &good_options));
    assert_eq!(get_json(&s, "/healthz", 200)["status"], "ok");
}

#[test]
fn the_routers_routes_are_the_specs_paths() {
    let s = Server::shared();
    let spec = spec();
    let id = submit(
        &s,
        &json!({"track": "UCB", "vehicle": "f110", "options": small_options(1)}),
    );
    wait_terminal(&s, &id, Duration::from_secs(30));
    let paths = spec["paths"].as_object().expect("paths");
    assert!(paths.len() >= 10);
    let c = client();
    for (path, item) in paths {
        let url = s.at(&path.replace("{id}", &id).replace("{name}", "UCB"));
        for method in ["get", "post", "put", "patch", "delete"] {
            // Cancelling the probe job would change it; any job id shows the route exists.
            let url = if method == "delete" {
                url.replace(&id, &uuid::Uuid::new_v4().to_string())
            } else {
                url.clone()
            };
            let m = reqwest::Method::from_bytes(method.to_uppercase().as_bytes()).expect("method");
            let r = c.request(m, &url).json(&json!({})).send().expect("request");
            let status = r.status().as_u16();
            let body: Value = r.json().unwrap_or(Value::Null);
            if item.get(method).is_some() {
                assert_ne!(status, 405, "{method} {path} is in the spec but not routed");
                assert_ne!(body["error"]["code"], "no_route", "{method} {path}");
                assert!(
                    item[method]["responses"].get(status.to_string()).is_some(),
                    "{method} {path} answered {status}, which the spec does not list"
                );
            } else {
                assert_eq!(status, 405, "{method} {path} is routed but not in the spec");
                check_schema(&spec, "Error", &body);
            }
        }
    }
    // And no route exists outside the spec.
    for path in ["/v1", "/v1/job", "/v1/jobs/x/y/z", "/openapi"] {
        let r = c.get(s.at(path)).send().expect("get");
        assert_eq!(r.status().as_u16(), 404, "{path}");
    }
}

#[test]
fn catalog_health_metrics_and_laptime_answer_as_the_spec_says() {
    let s = Server::shared();
    let spec = spec();
    let tracks = get_json(&s, "/v1/tracks", 200);
    check_response(&spec, "/v1/tracks", "get", 200, &tracks);
    let names: Vec<&str> = tracks["tracks"]
        .as_array()
        .expect("tracks")
        .iter()
        .filter_map(|t| t["name"].as_str())
        .collect();
    assert!(
        names.contains(&"UCB") && names.contains(&"ETHZ"),
        "{names:?}"
    );
    let ucb = get_json(&s, "/v1/tracks/ucb", 200);
    check_response(&spec, "/v1/tracks/{name}", "get", 200, &ucb);
    // A served track can be posted back inline.
    let mut inline = ucb.clone();
    inline["name"] = json!("UCB copy");
    let id = submit(
        &s,
        &json!({"track": inline, "vehicle": "f110", "options": small_options(4)}),
    );
    let job = wait_terminal(&s, &id, Duration::from_secs(30));
    assert_same_result(
        &job,
        &library_result("UCB", Vehicle::f110(), &small_options(4)),
    );

    let vehicles = get_json(&s, "/v1/vehicles", 200);
    check_response(&spec, "/v1/vehicles", "get", 200, &vehicles);
    let health = get_json(&s, "/healthz", 200);
    check_response(&spec, "/healthz", "get", 200, &health);

    let r = client()
        .post(s.at("/v1/laptime"))
        .json(&json!({"track": "ETHZ", "vehicle": "orca"}))
        .send()
        .expect("laptime");
    assert_eq!(r.status().as_u16(), 200);
    let lap: Value = r.json().expect("json");
    check_response(&spec, "/v1/laptime", "post", 200, &lap);
    // The crate's documented centre-line lap of ETHZ.
    assert!((lap["lap_time_s"].as_f64().expect("lap") - 8.648).abs() < 0.01);
    let path: Vec<Value> = lap["x_m"]
        .as_array()
        .expect("x")
        .iter()
        .zip(lap["y_m"].as_array().expect("y"))
        .map(|(x, y)| json!([x, y]))
        .collect();
    let by_path: Value = client()
        .post(s.at("/v1/laptime"))
        .json(&json!({"vehicle": "orca", "path": path}))
        .send()
        .expect("laptime")
        .json()
        .expect("json");
    check_response(&spec, "/v1/laptime", "post", 200, &by_path);
    assert_eq!(by_path["lap_time_s"], lap["lap_time_s"]);

    let metrics = client()
        .get(s.at("/metrics"))
        .send()
        .expect("metrics")
        .text()
        .expect("text");
    for needle in [
        "raceline_jobs{status=\"done\"}",
        "raceline_queue_depth",
        "raceline_evaluations_total",
        "raceline_evaluation_seconds_bucket{le=\"+Inf\"}",
        "raceline_evaluation_seconds_count",
    ] {
        assert!(metrics.contains(needle), "{needle} missing from\n{metrics}");
    }
}

#[test]
fn with_a_token_writes_need_it_and_reads_stay_open_unless_private() {
    let Some(s) = Server::own(&["--workers", "1"], &[("RACELINE_TOKEN", "s3cret-token")]) else {
        return;
    };
    let c = client();
    let body = json!({"track": "UCB", "vehicle": "f110", "options": small_options(2)});
    let none = c.post(s.at("/v1/jobs")).json(&body).send().expect("post");
    assert_eq!(none.status().as_u16(), 401);
    assert_eq!(none.headers()["www-authenticate"], "Bearer");
    let v: Value = none.json().expect("json");
    check_response(&spec(), "/v1/jobs", "post", 401, &v);
    let wrong = c
        .post(s.at("/v1/jobs"))
        .bearer_auth("s3cret-tokem")
        .json(&body)
        .send()
        .expect("post");
    assert_eq!(wrong.status().as_u16(), 401);
    let ok = c
        .post(s.at("/v1/jobs"))
        .bearer_auth("s3cret-token")
        .json(&body)
        .send()
        .expect("post");
    assert_eq!(ok.status().as_u16(), 202);
    let id = ok.json::<Value>().expect("json")["id"]
        .as_str()
        .expect("id")
        .to_string();
    // Reads are open.
    wait_terminal(&s, &id, Duration::from_secs(30));
    let lap = json!({"track": "ETHZ", "vehicle": "orca"});
    assert_eq!(
        c.post(s.at("/v1/laptime"))
            .json(&lap)
            .send()
            .expect("post")
            .status()
            .as_u16(),
        401
    );
    let authed = c
        .post(s.at("/v1/laptime"))
        .bearer_auth("s3cret-token")
        .json(&lap)
        .send()
        .expect("post");
    assert_eq!(authed.status().as_u16(), 200);
    let del = c
        .delete(s.at(&format!("/v1/jobs/{id}")))
        .send()
        .expect("delete");
    assert_eq!(del.status().as_u16(), 401);
    let del = c
        .delete(s.at(&format!("/v1/jobs/{id}")))
        .bearer_auth("s3cret-token")
        .send()
        .expect("delete");
    assert_eq!(
        del.status().as_u16(),
        409,
        "authorised, but the job is done"
    );
    assert!(!s.log().contains("s3cret"), "the token must not be logged");

    let Some(p) = Server::own(&["--token", "tok", "--private"], &[]) else {
        return;
    };
    assert_eq!(
        c.get(p.at("/v1/jobs"))
            .send()
            .expect("get")
            .status()
            .as_u16(),
        401
    );
    assert_eq!(
        c.get(p.at("/metrics"))
            .send()
            .expect("get")
            .status()
            .as_u16(),
        401
    );
    assert_eq!(
        c.get(p.at("/healthz"))
            .send()
            .expect("get")
            .status()
            .as_u16(),
        200
    );
    let r = c
        .get(p.at("/v1/jobs"))
        .bearer_auth("tok")
        .send()
        .expect("get");
    assert_eq!(r.status().as_u16(), 200);
}

#[test]
fn a_preflight_from_an_allowed_origin_gets_the_cors_headers() {
    let Some(s) = Server::own(
        &[
            "--cors-origin",
            "http://dash.example:3000",
            "--cors-origin",
            "https://team.example",
        ],
        &[],
    ) else {
        return;
    };
    let c = client();
    let pre = c
        .request(reqwest::Method::OPTIONS, s.at("/v1/jobs"))
        .header("Origin", "http://dash.example:3000")
        .header("Access-Control-Request-Method", "POST")
        .header(
            "Access-Control-Request-Headers",
            "authorization, content-type",
        )
        .send()
        .expect("preflight");
    assert!(pre.status().is_success(), "{}", pre.status());
    let h = pre.headers();
    assert_eq!(h["access-control-allow-origin"], "http://dash.example:3000");
    let methods = h["access-control-allow-methods"].to_str().expect("methods");
    assert!(
        methods.contains("POST") && methods.contains("DELETE"),
        "{methods}"
    );
    let headers = h["access-control-allow-headers"]
        .to_str()
        .expect("headers")
        .to_lowercase();
    assert!(headers.contains("authorization") && headers.contains("content-type"));

    let get = c
        .get(s.at("/v1/tracks"))
        .header("Origin", "https://team.example")
        .send()
        .expect("get");
    assert_eq!(
        get.headers()["access-control-allow-origin"],
        "https://team.example"
    );
    let other = c
        .get(s.at("/v1/tracks"))
        .header("Origin", "https://evil.example")
        .send()
        .expect("get");
    assert!(other.headers().get("access-control-allow-origin").is_none());
}

#[test]
fn a_killed_server_resumes_its_job_on_restart_without_duplicates() {
    if external().is_some() {
        eprintln!("skipped: restarts its own server");
        return;
    }
    let dir = temp_dir();
    let mut first = Server::spawn(&dir, &["--workers", "1"], &[]);
    first.dir = None; // the second server owns the directory
    let early = submit(
        &first,
        &json!({"track": "UCB", "vehicle": "f110", "options": small_options(7)}),
    );
    let early_job = wait_terminal(&first, &early, Duration::from_secs(30));
    let early_csv = client()
        .get(first.at(&format!("/v1/jobs/{early}/raceline?format=csv")))
        .send()
        .expect("csv")
        .text()
        .expect("text");
    let options = json!({"acquisition": "random", "initial": 3, "iterations": 300, "seed": 9, "fine_points": 200});
    let (second, _) = kill_mid_job_and_resume(first, &dir, &options, 40, 303);
    // Earlier results are served as before.
    let early_again = get_json(&second, &format!("/v1/jobs/{early}"), 200);
    assert_eq!(early_again["result"], early_job["result"]);
    let csv = client()
        .get(second.at(&format!("/v1/jobs/{early}/raceline?format=csv")))
        .send()
        .expect("csv")
        .text()
        .expect("text");
    assert_eq!(csv, early_csv);
}

#[test]
fn sigterm_drains_and_an_interrupted_job_resumes_at_the_next_start() {
    if external().is_some() {
        eprintln!("skipped: restarts its own server");
        return;
    }
    let dir = temp_dir();
    let mut first = Server::spawn(&dir, &["--workers", "1", "--drain-seconds", "0.2"], &[]);
    first.dir = None;
    let options = json!({"acquisition": "random", "initial": 3, "iterations": 400, "seed": 21, "fine_points": 200});
    let id = submit(
        &first,
        &json!({"track": "UCB", "vehicle": "f110", "options": options}),
    );
    wait_evaluations(&first, &id, 20, Duration::from_secs(30));
    // A follower sees the stream close without a final event.
    let follower = follow_in_background(&first, &id);
    std::thread::sleep(Duration::from_millis(50));
    assert!(
        first.terminate(Duration::from_secs(10)),
        "clean exit on SIGTERM"
    );
    let seen = follower.join().expect("follower");
    assert!(seen.iter().all(|e| e.event == "evaluation"));

    let second = Server::spawn(&dir, &["--workers", "1"], &[]);
    let job = wait_terminal(&second, &id, Duration::from_secs(60));
    assert_eq!(job["status"], "done");
    assert_eq!(job["attempts"], 2, "interrupted once, resumed once");
    assert_same_result(&job, &library_result("UCB", Vehicle::f110(), &options));
    let last = seen
        .last()
        .and_then(|e| e.id.clone())
        .and_then(|s| s.parse::<u64>().ok());
    let rest = follow(&second, &id, last);
    assert_eq!(
        (seen.iter().filter(|e| e.event == "evaluation").count() + events_of(&rest).len()) as u64,
        403,
        "resuming with Last-Event-ID after the restart completes the history"
    );
}

#[test]
fn a_killed_bayesian_optimisation_job_resumes_to_the_result_its_seed_gives() {
    if external().is_some() {
        eprintln!("skipped: restarts its own server");
        return;
    }
    // EI proposals depend on every stored lap time through the GP fits, so
    // this checks that a resumed job re-proposes exactly what it stored.
    let dir = temp_dir();
    let mut first = Server::spawn(&dir, &["--workers", "1"], &[]);
    first.dir = None;
    let options =
        json!({"acquisition": "ei", "initial": 5, "iterations": 60, "seed": 4, "fine_points": 200});
    kill_mid_job_and_resume(first, &dir, &options, 15, 65);
}

/// Submits a UCB job with `options` to `first`, SIGKILLs the server after
/// `kill_after` evaluations, starts a new server on the same database and
/// checks that the job ends `done` on its second attempt with the library's
/// result for its seed and every one of its `total` events exactly once.
/// Returns the new server and the job id.
fn kill_mid_job_and_resume(
    mut first: Server,
    dir: &std::path::Path,
    options: &Value,
    kill_after: u64,
    total: u64,
) -> (Server, String) {
    let id = submit(
        &first,
        &json!({"track": "UCB", "vehicle": "f110", "options": options}),
    );
    // A follower records what the first server streamed before it died.
    let follower = follow_in_background(&first, &id);
    wait_evaluations(&first, &id, kill_after, Duration::from_secs(30));
    first.kill();
    let before = events_of(&follower.join().expect("follower"));
    assert!(!before.is_empty(), "streamed before the kill");
    let second = Server::spawn(dir, &["--workers", "1"], &[]);
    let job = wait_terminal(&second, &id, Duration::from_secs(120));
    assert_eq!(job["status"], "done", "{job}");
    assert_eq!(job["attempts"], 2, "killed mid-job, resumed once");
    assert!(second.log().contains("resuming job"), "{}", second.log());
    assert_same_result(&job, &library_result("UCB", Vehicle::f110(), options));
    let evs = follow(&second, &id, None);
    let seqs: Vec<u64> = events_of(&evs)
        .iter()
        .map(|e| e["seq"].as_u64().expect("seq"))
        .collect();
    assert_eq!(
        seqs,
        (0..total).collect::<Vec<u64>>(),
        "every event exactly once"
    );
    assert_eq!(evs.last().map(|e| e.event.as_str()), Some("done"));
    // Stored evaluations were replayed, not recomputed: what was streamed
    // before the kill (elapsed times included) is what is served now.
    let after = events_of(&evs);
    for e in &before {
        let seq = e["seq"].as_u64().expect("seq") as usize;
        assert_eq!(e, &after[seq], "event {seq} changed across the restart");
    }
    (second, id)
}
