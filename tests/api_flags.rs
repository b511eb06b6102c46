//! Black-box tests that need servers of their own: special flags (token,
//! CORS, small queues, time limits, storage faults), restarts and kills.
//! They always start the real binary on a free loopback port with a
//! temporary database; `RACELINE_URL` does not apply to them.

mod api_support;

use api_support::*;
use raceline::vehicle::Vehicle;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

#[test]
fn cancelling_stops_a_running_job_within_an_evaluation_and_a_queued_one_at_once() {
    let s = Server::own(&["--workers", "1"], &[]);
    let running = submit(&s, &long_job(1));
    let queued = submit(&s, &long_job(2));
    wait_evaluations(&s, &running, 5, Duration::from_secs(30));

    let r = client()
        .delete(s.at(&format!("/v1/jobs/{queued}")))
        .send()
        .expect("delete");
    assert_eq!(r.status().as_u16(), 202);
    let v: Value = r.json().expect("json");
    check_response("/v1/jobs/{id}", "delete", 202, &v);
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
    let s = Server::own(&["--workers", "1", "--max-job-seconds", "0.3"], &[]);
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
    let s = Server::own(&["--workers", "1", "--queue", "1"], &[]);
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
    check_response("/v1/jobs", "post", 429, &v);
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
#[test]
fn with_a_token_writes_need_it_and_reads_stay_open_unless_private() {
    let s = Server::own(&["--workers", "1"], &[("RACELINE_TOKEN", "s3cret-token")]);
    let c = client();
    let body = json!({"track": "UCB", "vehicle": "f110", "options": small_options(2)});
    let none = c.post(s.at("/v1/jobs")).json(&body).send().expect("post");
    assert_eq!(none.status().as_u16(), 401);
    assert_eq!(none.headers()["www-authenticate"], "Bearer");
    let v: Value = none.json().expect("json");
    check_response("/v1/jobs", "post", 401, &v);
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

    let p = Server::own(&["--token", "tok", "--private"], &[]);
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
fn the_bearer_scheme_is_case_insensitive_and_the_token_is_not() {
    // RFC 9110, section 11.1: the scheme's name is case-insensitive.
    let p = Server::own(&["--token", "tok", "--private"], &[]);
    let c = client();
    let status = |auth: &str| {
        c.get(p.at("/v1/jobs"))
            .header("Authorization", auth)
            .send()
            .expect("get")
            .status()
            .as_u16()
    };
    for auth in ["Bearer tok", "bearer tok", "BEARER tok", "bEaReR  tok"] {
        assert_eq!(status(auth), 200, "{auth}");
    }
    for auth in ["Bearer TOK", "bearer to", "Basic tok", "tok", "Bearertok"] {
        assert_eq!(status(auth), 401, "{auth}");
    }
}

#[test]
fn a_preflight_from_an_allowed_origin_gets_the_cors_headers() {
    let s = Server::own(
        &[
            "--cors-origin",
            "http://dash.example:3000",
            "--cors-origin",
            "https://team.example",
        ],
        &[],
    );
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
    let options = json!({"method": "bo", "acquisition": "random", "initial": 3, "iterations": 300, "seed": 9, "points": 2000, "fine_points": 2000});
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
    let dir = temp_dir();
    let mut first = Server::spawn(&dir, &["--workers", "1", "--drain-seconds", "0.2"], &[]);
    first.dir = None;
    let options = json!({"method": "bo", "acquisition": "random", "initial": 3, "iterations": 400, "seed": 21, "points": 2000, "fine_points": 2000});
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
    // EI proposals depend on every stored lap time through the GP fits, so
    // this checks that a resumed job re-proposes exactly what it stored.
    let dir = temp_dir();
    let mut first = Server::spawn(&dir, &["--workers", "1"], &[]);
    first.dir = None;
    let options = json!({"method": "bo", "acquisition": "ei", "initial": 5, "iterations": 60, "seed": 4, "fine_points": 200});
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

/// Polls a job until its status is `status` (at most `timeout`).
fn wait_status(s: &Server, id: &str, status: &str, timeout: Duration) -> Value {
    let deadline = Instant::now() + timeout;
    loop {
        let v = get_json(s, &format!("/v1/jobs/{id}"), 200);
        if v["status"] == status {
            return v;
        }
        assert!(Instant::now() < deadline, "job {id} is not {status}: {v}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// GET that returns status, `Retry-After` and the JSON body, validated.
fn probe(s: &Server, path: &str) -> (u16, Option<String>, Value) {
    let r = client().get(s.at(path)).send().expect("get");
    let retry = r
        .headers()
        .get("retry-after")
        .and_then(|v| v.to_str().ok())
        .map(str::to_string);
    let (status, text) = checked("get", path, r);
    (status, retry, serde_json::from_str(&text).expect("json"))
}

#[test]
fn a_locked_database_fails_the_running_job_visibly_answers_503_and_recovers() {
    let dir = temp_dir();
    let mut s = Server::spawn(&dir, &["--workers", "1", "--db-retry-seconds", "1"], &[]);
    let id = submit(&s, &long_job(31));
    wait_evaluations(&s, &id, 5, Duration::from_secs(30));
    let follower = follow_in_background(&s, &id);
    // Another process takes the write lock and keeps it.
    let locker = rusqlite::Connection::open(dir.join("raceline.db")).expect("open");
    locker
        .execute_batch("BEGIN EXCLUSIVE")
        .expect("take the write lock");
    let job = wait_status(&s, &id, "failed", Duration::from_secs(30));
    assert_eq!(job["error"]["code"], "storage", "{job}");
    // The stream ends with the final event, not silently.
    let evs = follower.join().expect("follower");
    let fin = evs.last().expect("events");
    assert_eq!(fin.event, "failed", "{evs:?}");
    let data: Value = serde_json::from_str(&fin.data).expect("json");
    assert_eq!(data["error"]["code"], "storage");
    // Readiness says so; liveness answers, degraded; writes get 503.
    let (status, retry, body) = probe(&s, "/readyz");
    assert_eq!(status, 503, "{body}");
    assert!(retry.is_some());
    assert!(
        body["error"]["message"]
            .as_str()
            .unwrap_or("")
            .contains("database"),
        "{body}"
    );
    let (status, _, health) = probe(&s, "/healthz");
    assert_eq!(status, 200);
    assert_eq!(health["status"], "degraded");
    assert_eq!(health["database"]["writable"], false);
    assert_eq!(health["database"]["unstored_job_ends"], 1);
    let r = client()
        .post(s.at("/v1/jobs"))
        .json(&json!({"track": "UCB", "vehicle": "f110", "options": small_options(3)}))
        .send()
        .expect("post");
    assert!(r.headers().get("retry-after").is_some());
    let (status, text) = checked("post", "/v1/jobs", r);
    assert_eq!(status, 503, "{text}");
    assert!(text.contains("unavailable"), "{text}");
    // The lock goes: the server takes writes again and stores the job's end.
    locker.execute_batch("ROLLBACK").expect("release");
    drop(locker);
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let (status, _, health) = probe(&s, "/readyz");
        if status == 200 && health["database"]["unstored_job_ends"] == 0 {
            break;
        }
        assert!(Instant::now() < deadline, "not ready again: {health}");
        std::thread::sleep(Duration::from_millis(100));
    }
    let next = submit(
        &s,
        &json!({"track": "UCB", "vehicle": "f110", "options": small_options(3)}),
    );
    assert_eq!(
        wait_terminal(&s, &next, Duration::from_secs(30))["status"],
        "done"
    );
    // The failure was stored: a restart serves it, and does not rerun the job.
    assert!(s.terminate(Duration::from_secs(20)));
    let again = Server::spawn(&dir, &["--workers", "1"], &[]);
    let job = get_json(&again, &format!("/v1/jobs/{id}"), 200);
    assert_eq!(job["status"], "failed");
    assert_eq!(job["error"]["code"], "storage");
    assert_eq!(job["attempts"], 1);
}

#[test]
fn a_deleted_database_file_is_detected_and_writes_are_refused() {
    let dir = temp_dir();
    let s = Server::spawn(&dir, &["--workers", "1"], &[]);
    let before = submit(
        &s,
        &json!({"track": "UCB", "vehicle": "f110", "options": small_options(4)}),
    );
    wait_terminal(&s, &before, Duration::from_secs(30));
    for name in ["raceline.db", "raceline.db-wal", "raceline.db-shm"] {
        let _ = std::fs::remove_file(dir.join(name));
    }
    let r = client()
        .post(s.at("/v1/jobs"))
        .json(&json!({"track": "UCB", "vehicle": "f110", "options": small_options(5)}))
        .send()
        .expect("post");
    let (status, text) = checked("post", "/v1/jobs", r);
    assert_eq!(status, 503, "{text}");
    assert!(text.contains("deleted"), "{text}");
    let (status, _, body) = probe(&s, "/readyz");
    assert_eq!(status, 503);
    assert!(
        body["error"]["message"]
            .as_str()
            .unwrap_or("")
            .contains("deleted"),
        "{body}"
    );
    assert_eq!(probe(&s, "/healthz").2["status"], "degraded");
    assert!(s.log().contains("was deleted"), "{}", s.log());
}

#[test]
fn a_damaged_database_is_reported_at_start() {
    let dir = temp_dir();
    let mut s = Server::spawn(&dir, &["--workers", "2"], &[]);
    let ids: Vec<String> = (0..4)
        .map(|i| {
            submit(
                &s,
                &json!({"track": "UCB", "vehicle": "f110", "options": small_options(40 + i)}),
            )
        })
        .collect();
    for id in &ids {
        wait_terminal(&s, id, Duration::from_secs(30));
    }
    assert_eq!(probe(&s, "/healthz").2["database"]["quick_check"], "ok");
    assert!(s.terminate(Duration::from_secs(20)));
    // Everything into the main file, then damage the evaluations table's root page.
    let db = dir.join("raceline.db");
    let root: i64 = {
        let c = rusqlite::Connection::open(&db).expect("open");
        c.execute_batch("PRAGMA wal_checkpoint(TRUNCATE)")
            .expect("checkpoint");
        c.query_row(
            "SELECT rootpage FROM sqlite_master WHERE name = 'evaluations'",
            [],
            |r| r.get(0),
        )
        .expect("root page")
    };
    let mut bytes = std::fs::read(&db).expect("read db");
    let at = (root as usize - 1) * 4096;
    assert!(
        bytes.len() > at + 4096,
        "the evaluations table has a page of its own"
    );
    for b in &mut bytes[at..at + 64] {
        *b = 0xA5;
    }
    std::fs::write(&db, bytes).expect("write db");
    let again = Server::spawn(&dir, &["--workers", "1"], &[]);
    let (_, _, health) = probe(&again, "/healthz");
    let check = health["database"]["quick_check"].as_str().unwrap_or("ok");
    assert_ne!(check, "ok", "{health}");
    assert_eq!(health["status"], "degraded");
    let (status, _, body) = probe(&again, "/readyz");
    assert_eq!(status, 503);
    assert!(body["error"]["message"]
        .as_str()
        .unwrap_or("")
        .contains("quick_check"));
    assert!(again.log().contains("quick_check"), "{}", again.log());
}

#[test]
fn idle_and_slow_connections_are_closed_and_past_the_cap_the_probes_still_answer() {
    use std::io::{Read, Write};
    use std::net::TcpStream;
    let s = Server::own(
        &[
            "--workers",
            "1",
            "--header-timeout-seconds",
            "1",
            "--max-connections",
            "4",
        ],
        &[],
    );
    let addr = s.url.trim_start_matches("http://").to_string();
    // Four idle connections take every full slot.
    let idle: Vec<TcpStream> = (0..4)
        .map(|_| TcpStream::connect(&addr).expect("connect"))
        .collect();
    std::thread::sleep(Duration::from_millis(200));
    let (status, _, health) = probe(&s, "/healthz");
    assert_eq!(status, 200, "{health}");
    let r = client().get(s.at("/v1/tracks")).send().expect("get");
    assert_eq!(r.headers()["connection"], "close");
    assert!(r.headers().get("retry-after").is_some());
    let (status, text) = checked("get", "/v1/tracks", r);
    assert_eq!(status, 503, "{text}");
    // The idle ones are closed after the header timeout ...
    for mut c in idle {
        c.set_read_timeout(Some(Duration::from_secs(10)))
            .expect("timeout");
        let mut buf = [0u8; 256];
        let n = c.read(&mut buf).unwrap_or(0);
        let head = String::from_utf8_lossy(&buf[..n]);
        assert!(n == 0 || head.starts_with("HTTP/1.1 408"), "{head}");
    }
    // ... and so is a client that sends its headers too slowly.
    let mut slow = TcpStream::connect(&addr).expect("connect");
    slow.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    slow.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
        .expect("write");
    let started = Instant::now();
    let mut closed = false;
    while started.elapsed() < Duration::from_secs(8) {
        std::thread::sleep(Duration::from_millis(300));
        if slow.write_all(b"X").is_err() {
            closed = true;
            break;
        }
    }
    let mut buf = [0u8; 256];
    let n = slow.read(&mut buf).unwrap_or(0);
    assert!(closed || n == 0 || buf.starts_with(b"HTTP/1.1 408"));
    // With the slots free again, everything answers.
    assert_eq!(
        get_json(&s, "/v1/tracks", 200)["tracks"]
            .as_array()
            .map(|t| !t.is_empty()),
        Some(true)
    );
}

#[test]
fn laptime_computations_beyond_one_per_worker_get_429() {
    let s = Server::own(&["--workers", "1"], &[]);
    let body = json!({"track": "ETHZ", "vehicle": "orca", "points": 2000});
    let start = std::sync::Arc::new(std::sync::Barrier::new(6));
    let url = s.at("/v1/laptime");
    let answers: Vec<(u16, bool)> = (0..6)
        .map(|_| {
            let (start, url, body) = (std::sync::Arc::clone(&start), url.clone(), body.clone());
            std::thread::spawn(move || {
                let c = client();
                start.wait();
                let r = c.post(url).json(&body).send().expect("post");
                let retry = r.headers().get("retry-after").is_some();
                let (status, _) = checked("post", "/v1/laptime", r);
                (status, retry)
            })
        })
        .collect::<Vec<_>>()
        .into_iter()
        .map(|t| t.join().expect("thread"))
        .collect();
    assert!(
        answers
            .iter()
            .all(|(st, retry)| *st == 200 || (*st == 429 && *retry)),
        "{answers:?}"
    );
    assert!(answers.iter().any(|a| a.0 == 200), "{answers:?}");
    assert!(answers.iter().any(|a| a.0 == 429), "{answers:?}");
}

#[test]
fn a_body_that_does_not_arrive_in_time_gets_408_with_a_json_error() {
    let s = Server::own(&["--workers", "1", "--body-timeout-seconds", "1"], &[]);
    // Headers promise 100 bytes; 10 come, then nothing.
    let request = b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\ncontent-type: application/json\r\ncontent-length: 100\r\n\r\n{\"track\": ";
    let (status, content_type, body) = raw_exchange(&s, request);
    check_reply("post", "/v1/jobs", status, &content_type, &body);
    assert_eq!(status, 408, "{body}");
    let v: Value = serde_json::from_str(&body).expect("json");
    assert_eq!(v["error"]["code"], "timeout");
    assert_eq!(get_json(&s, "/v1/jobs", 200)["total"], 0);
}
