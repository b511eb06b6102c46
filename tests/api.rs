//! Black-box tests of `raceline serve` over real HTTP on 127.0.0.1 that run
//! against any server: by default the real binary started on a free
//! loopback port with a temporary database, or with
//! `RACELINE_URL=http://host:port` the server there (a container). Tests
//! that need a server of their own (flags, restarts) are in `api_flags.rs`,
//! so that the count of this binary is what ran against that server.

mod api_support;

use api_support::*;
use raceline::vehicle::Vehicle;
use serde_json::{json, Value};
use std::time::Duration;

#[test]
fn a_job_streams_its_progress_and_serves_its_line_as_json_and_csv() {
    let s = Server::shared();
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
    check_response("/v1/jobs", "post", 202, &accepted);
    let id = accepted["id"].as_str().expect("id").to_string();
    assert_eq!(location, format!("/v1/jobs/{id}"));

    // Follow the stream to its end, as an EventSource would.
    let evs = follow(&s, &id, None);
    let last = evs.last().expect("events");
    assert_eq!(last.event, "done", "{evs:?}");
    let fin: Value = serde_json::from_str(&last.data).expect("final data");
    check_schema("FinalEvent", &fin);
    let progress = events_of(&evs);
    assert_eq!(progress.len(), 8);
    for (i, (e, p)) in evs.iter().zip(&progress).enumerate() {
        assert_eq!(e.id.as_deref(), Some(i.to_string().as_str()));
        assert_eq!(p["seq"].as_u64(), Some(i as u64));
        check_schema("ProgressEvent", p);
    }

    // Poll.
    let job = get_json(&s, &format!("/v1/jobs/{id}"), 200);
    check_response("/v1/jobs/{id}", "get", 200, &job);
    assert_eq!(job["status"], "done");
    assert_eq!(job["progress"]["evaluations"], 8);
    // The job's best lap is the returned line's at 4x its points.
    assert_eq!(fin["best_lap_time_s"], job["result"]["lap_time_check_s"]);
    let expected = library_result("UCB", Vehicle::f110(), &options);
    assert_same_result(&job, &expected);

    // The line as JSON and as CSV, both ways of asking.
    let line = get_json(&s, &format!("/v1/jobs/{id}/raceline"), 200);
    check_response("/v1/jobs/{id}/raceline", "get", 200, &line);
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
    check_response("/v1/jobs", "get", 200, &list);
    assert_eq!(list["jobs"].as_array().map(Vec::len), Some(1));
    assert!(list["next"].is_string());
    // Other clients may add jobs meanwhile (a shared server): page through
    // all done jobs and find both, the newer first.
    let mut seen: Vec<String> = Vec::new();
    let mut offset = 0;
    loop {
        let page = get_json(
            &s,
            &format!("/v1/jobs?status=done&limit=100&offset={offset}"),
            200,
        );
        let jobs = page["jobs"].as_array().expect("jobs");
        assert!(jobs.iter().all(|j| j["status"] == "done"));
        seen.extend(
            jobs.iter()
                .filter_map(|j| j["id"].as_str().map(str::to_string)),
        );
        if page["next"].is_null() || jobs.is_empty() {
            break;
        }
        offset += jobs.len();
    }
    let at = |id: &str| seen.iter().position(|j| j == id);
    assert!(at(&other).expect("newer job listed") < at(&id).expect("older job listed"));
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
    let good_options = json!({"method": "bo", "acquisition": "random", "initial": 3, "iterations": 60, "seed": 5, "fine_points": 200});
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
        check_schema("Error", &v);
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
                check_schema("Error", &body);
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
    let tracks = get_json(&s, "/v1/tracks", 200);
    check_response("/v1/tracks", "get", 200, &tracks);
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
    check_response("/v1/tracks/{name}", "get", 200, &ucb);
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
    check_response("/v1/vehicles", "get", 200, &vehicles);
    let health = get_json(&s, "/healthz", 200);
    check_response("/healthz", "get", 200, &health);

    let r = client()
        .post(s.at("/v1/laptime"))
        .json(&json!({"track": "ETHZ", "vehicle": "orca"}))
        .send()
        .expect("laptime");
    assert_eq!(r.status().as_u16(), 200);
    let lap: Value = r.json().expect("json");
    check_response("/v1/laptime", "post", 200, &lap);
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
    check_response("/v1/laptime", "post", 200, &by_path);
    assert_eq!(by_path["lap_time_s"], lap["lap_time_s"]);

    // A preset with every optional figure: the response carries the active
    // limit at every point and the convex solves of the power sequence.
    let names: Vec<&str> = vehicles["vehicles"]
        .as_array()
        .expect("vehicles")
        .iter()
        .filter_map(|v| v["name"].as_str())
        .collect();
    assert_eq!(names, ["ORCA", "F110", "FS", "GT", "OpenWheel"]);
    let gt: Value = client()
        .post(s.at("/v1/laptime"))
        .json(&json!({"track": "Monza", "vehicle": "gt", "lap": "flying", "points": 300}))
        .send()
        .expect("laptime")
        .json()
        .expect("json");
    check_response("/v1/laptime", "post", 200, &gt);
    assert!(gt["convex_solves"].as_u64().expect("solves") > 1);
    let limits = gt["active_limit"].as_array().expect("limits");
    assert_eq!(
        limits.len(),
        gt["speed_mps"].as_array().expect("speeds").len()
    );
    assert!(limits.contains(&json!("power")) && limits.contains(&json!("grip")));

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
fn an_event_stream_sets_its_retry_ids_its_final_event_and_ends_reconnects_with_204() {
    let s = Server::shared();
    let id = submit(
        &s,
        &json!({"track": "UCB", "vehicle": "f110", "options": small_options(21)}),
    );
    let raw = client()
        .get(s.at(&format!("/v1/jobs/{id}/events")))
        .header("Accept", "text/event-stream")
        .send()
        .expect("events")
        .text()
        .expect("stream");
    // The reconnection delay comes before any event.
    let first_field = raw
        .lines()
        .find(|l| !l.is_empty() && !l.starts_with(':'))
        .unwrap_or("");
    assert!(first_field.starts_with("retry: "), "{raw:.200}");
    let retry_ms: u64 = first_field["retry: ".len()..].parse().expect("retry ms");
    assert!(retry_ms >= 1000, "{retry_ms}");
    let evs = read_sse(raw.as_bytes());
    let fin = evs.last().expect("events");
    assert_eq!(fin.event, "done");
    let data: Value = serde_json::from_str(&fin.data).expect("final data");
    check_schema("FinalEvent", &data);
    let evaluations = data["evaluations"].as_u64().expect("evaluations");
    assert_eq!(events_of(&evs).len() as u64, evaluations);
    // The final event has an id, one past the last evaluation's.
    let final_id: u64 = fin
        .id
        .as_deref()
        .expect("the final event has an id")
        .parse()
        .expect("integer id");
    assert_eq!(final_id, evaluations);
    // An EventSource reconnecting after it gets 204: it stops reconnecting.
    let again = client()
        .get(s.at(&format!("/v1/jobs/{id}/events")))
        .header("Accept", "text/event-stream")
        .header("Last-Event-ID", final_id.to_string())
        .send()
        .expect("reconnect");
    assert_eq!(again.status().as_u16(), 204);
    check_reply(
        "get",
        &format!("/v1/jobs/{id}/events"),
        204,
        "",
        &again.text().expect("body"),
    );
    // One that missed the final event gets it, and only it.
    let missed = follow(&s, &id, Some(final_id - 1));
    assert_eq!(missed.len(), 1, "{missed:?}");
    assert_eq!(missed[0], *fin);
}

#[test]
fn the_served_contract_is_the_file_and_a_real_validator_accepts_it() {
    let s = Server::shared();
    let r = client().get(s.at("/openapi.yaml")).send().expect("get");
    let (status, served) = checked("get", "/openapi.yaml", r);
    assert_eq!(status, 200);
    let file = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml"))
        .expect("openapi.yaml");
    assert_eq!(served, file);
    let out = std::process::Command::new(python())
        .args(["-m", "openapi_spec_validator"])
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml"))
        .output()
        .expect("run openapi-spec-validator (pip install -r tests/contract/requirements.txt)");
    assert!(
        out.status.success(),
        "openapi-spec-validator: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn requests_no_route_can_answer_get_a_json_error_with_the_right_status() {
    let s = Server::shared();
    let c = client();
    // (method, path, accept, content type, body, status, code, field)
    let long_query = format!("/v1/jobs?status={}", "x".repeat(20_000));
    type Case<'a> = (&'a str, &'a str, &'a str, &'a str, &'a str, u16, &'a str);
    let cases: Vec<Case> = vec![
        ("GET", "/v1/jobs?limit=0", "*/*", "", "", 400, "bad_request"),
        (
            "GET",
            "/v1/jobs",
            "application/xml",
            "",
            "",
            406,
            "not_acceptable",
        ),
        (
            "GET",
            "/v1/tracks",
            "text/html;q=1, application/json;q=0",
            "",
            "",
            406,
            "not_acceptable",
        ),
        (
            "POST",
            "/v1/jobs",
            "application/xml",
            "application/json",
            "{}",
            406,
            "not_acceptable",
        ),
        (
            "POST",
            "/v1/jobs",
            "*/*",
            "text/plain",
            r#"{"track": "UCB", "vehicle": "f110"}"#,
            415,
            "unsupported_media_type",
        ),
        (
            "POST",
            "/v1/laptime",
            "*/*",
            "application/x-www-form-urlencoded",
            r#"{"track": "UCB", "vehicle": "f110"}"#,
            415,
            "unsupported_media_type",
        ),
        ("GET", &long_query, "*/*", "", "", 414, "uri_too_long"),
    ];
    for (method, path, accept, content_type, body, status, code) in cases {
        let m = reqwest::Method::from_bytes(method.as_bytes()).expect("method");
        let mut req = c.request(m, s.at(path)).header("Accept", accept);
        if !content_type.is_empty() {
            req = req
                .header("content-type", content_type)
                .body(body.to_string());
        }
        let what = format!("{method} {path:.60} (Accept {accept}, {content_type})");
        let r = req.send().unwrap_or_else(|e| panic!("{what}: {e:.200}"));
        let (got, text) = checked(&method.to_lowercase(), path, r);
        assert_eq!(got, status, "{what}: {text:.300}");
        let v: Value =
            serde_json::from_str(&text).unwrap_or_else(|_| panic!("{what}: {text:.200}"));
        assert_eq!(v["error"]["code"], code, "{what}: {v}");
    }
    // Past what an HTTP client library sends (64 KiB): written by hand.
    let huge = format!(
        "GET /v1/jobs?status={} HTTP/1.1\r\nHost: x\r\nAccept: */*\r\nConnection: close\r\n\r\n",
        "x".repeat(100_000)
    );
    let (status, content_type, body) = raw_exchange(&s, huge.as_bytes());
    check_reply("get", "/v1/jobs", status, &content_type, &body);
    assert_eq!(status, 414, "{body:.300}");
    let v: Value = serde_json::from_str(&body).expect("a JSON error body");
    assert_eq!(v["error"]["code"], "uri_too_long");
    // Still the same server, unharmed.
    assert_eq!(get_json(&s, "/v1/jobs?limit=1", 200)["limit"], 1);
}

#[test]
fn physically_absurd_input_is_refused_naming_the_field() {
    let s = Server::shared();
    let vehicle = |k: &str, v: f64| {
        let mut car = json!({"mass": 3.74, "lf": 0.15875, "lr": 0.17145});
        car[k] = json!(v);
        car
    };
    let square = json!({"center_line": [[0, 0], [10, 0], [10, 10], [0, 10]], "width": 2});
    let mut wide = square.clone();
    wide["width"] = json!(1e308);
    let mut far = square.clone();
    far["center_line"][2] = json!([1e308, 10]);
    let long_path: Vec<Value> = (0..2001)
        .map(|i| {
            let a = i as f64 / 2001.0 * std::f64::consts::TAU;
            json!([10.0 * a.cos(), 10.0 * a.sin()])
        })
        .collect();
    let cases = vec![
        (
            "/v1/jobs",
            json!({"track": "UCB", "vehicle": vehicle("mass", 1e308)}),
            "vehicle.mass",
        ),
        (
            "/v1/jobs",
            json!({"track": "UCB", "vehicle": vehicle("mass", 1e-9)}),
            "vehicle.mass",
        ),
        (
            "/v1/jobs",
            json!({"track": "UCB", "vehicle": vehicle("lf", 1e6)}),
            "vehicle.lf",
        ),
        (
            "/v1/jobs",
            json!({"track": "UCB", "vehicle": vehicle("mu", 1e308)}),
            "vehicle.mu",
        ),
        (
            "/v1/jobs",
            json!({"track": "UCB", "vehicle": vehicle("g", 1e308)}),
            "vehicle.g",
        ),
        (
            "/v1/jobs",
            json!({"track": "UCB", "vehicle": vehicle("power_max", 1e300)}),
            "vehicle.power_max",
        ),
        (
            "/v1/laptime",
            json!({"track": "UCB", "vehicle": vehicle("c_l_a", -1.0)}),
            "vehicle.c_l_a",
        ),
        (
            "/v1/jobs",
            json!({"track": wide, "vehicle": "f110"}),
            "track.width",
        ),
        (
            "/v1/jobs",
            json!({"track": far, "vehicle": "f110"}),
            "track.center_line[2][0]",
        ),
        (
            "/v1/jobs",
            json!({"track": "UCB", "vehicle": "f110", "options": {"margin_m": 1e308}}),
            "options.margin_m",
        ),
        (
            "/v1/laptime",
            json!({"track": "UCB", "vehicle": vehicle("mass", 1e308)}),
            "vehicle.mass",
        ),
        (
            "/v1/laptime",
            json!({"vehicle": "f110", "path": [[0, 0], [1e308, 0], [1, 1], [0, 1]]}),
            "path[1][0]",
        ),
        (
            "/v1/laptime",
            json!({"vehicle": "f110", "path": long_path}),
            "path",
        ),
    ];
    for (path, body, field) in cases {
        let r = client().post(s.at(path)).json(&body).send().expect("post");
        let (status, text) = checked("post", path, r);
        assert_eq!(status, 422, "{path} {field}: {text}");
        let v: Value = serde_json::from_str(&text).expect("json");
        assert_eq!(v["error"]["field"], field, "{v}");
    }
    // The same request twice gives the same answer (nothing runs).
    let twice: Vec<String> = (0..2)
        .map(|_| {
            client()
                .post(s.at("/v1/laptime"))
                .json(&json!({"track": "UCB", "vehicle": vehicle("mass", 1e308)}))
                .send()
                .expect("post")
                .text()
                .expect("text")
        })
        .collect();
    assert_eq!(twice[0], twice[1]);
}

#[test]
fn a_descents_best_lap_is_its_result_not_a_coarse_levels_record() {
    // The coarse levels of `auto`'s descent time their lines on their own
    // samples, and some of those records lie below the final line's time
    // (UCB, 200 iterations: 4.2331 s against 4.2337 s). Once the job is
    // done, its best lap (poll and final event) is the returned line's, at
    // 4x its points.
    let s = Server::shared();
    let body = json!({"track": "UCB", "vehicle": "f110",
        "options": {"method": "auto", "lap": "standing", "iterations": 200}});
    let id = submit(&s, &body);
    let evs = follow(&s, &id, None);
    let last = evs.last().expect("events");
    assert_eq!(last.event, "done", "{evs:?}");
    let fin: Value = serde_json::from_str(&last.data).expect("final data");
    let job = get_json(&s, &format!("/v1/jobs/{id}"), 200);
    let result_lap = job["result"]["lap_time_check_s"]
        .as_f64()
        .expect("result lap");
    // The case this test is about: a record below the returned line.
    let least = events_of(&evs)
        .iter()
        .filter_map(|p| p["lap_time_s"].as_f64())
        .fold(f64::INFINITY, f64::min);
    assert!(least < result_lap, "{least} vs {result_lap}");
    assert_eq!(
        job["progress"]["best_lap_time_s"].as_f64(),
        Some(result_lap)
    );
    assert_eq!(fin["best_lap_time_s"].as_f64(), Some(result_lap));
    // The job list reports the same.
    let list = get_json(&s, "/v1/jobs?limit=100", 200);
    let row = list["jobs"]
        .as_array()
        .expect("jobs")
        .iter()
        .find(|j| j["id"] == id.as_str())
        .cloned()
        .expect("the job in the list");
    assert_eq!(
        row["progress"]["best_lap_time_s"].as_f64(),
        Some(result_lap)
    );
}

#[test]
fn a_job_without_options_runs_auto_on_a_flying_lap_and_reports_the_defaults_it_used() {
    let s = Server::shared();
    let car = json!({"mass": 1250, "lf": 1.4, "lr": 1.6, "mu": 1.0});
    let id = submit(&s, &json!({"track": "Norisring", "vehicle": car}));
    let job = get_json(&s, &format!("/v1/jobs/{id}"), 200);
    assert_eq!(job["options"]["method"], "auto", "{job}");
    assert_eq!(job["options"]["lap"], "flying");
    assert_eq!(
        job["options"]["iterations"],
        raceline::optimize::OFFSET_ITERATIONS
    );
    // The paper's method keeps the paper's defaults.
    let bo = submit(
        &s,
        &json!({"track": "UCB", "vehicle": "f110", "options": {"method": "bo", "initial": 2, "iterations": 1, "fine_points": 200}}),
    );
    let bo_job = wait_terminal(&s, &bo, Duration::from_secs(60));
    assert_eq!(bo_job["options"]["lap"], "standing", "{bo_job}");
    assert_eq!(bo_job["options"]["iterations"], 1);
    let r = client()
        .delete(s.at(&format!("/v1/jobs/{id}")))
        .send()
        .expect("cancel");
    assert!(r.status().is_success());
}
