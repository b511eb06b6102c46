//! Black-box tests of the service under faults below HTTP: a log on a full
//! device, a database on a full (small) volume, a PostgreSQL server that is
//! restarted or stopped while jobs run. Each asserts that no thread dies,
//! that health tells the truth within a second, that no job is lost (a job
//! interrupted by an outage shorter than the retry window ends with the
//! uninterrupted result) and that the server does not spin.
//!
//! The volume tests mount a small tmpfs (they need root, as CI runs); the
//! PostgreSQL tests start a server of their own (`OwnPostgres`) that they
//! may stop, as the shared one of the other tests must not be.

mod api_support;

use api_support::postgres::OwnPostgres;
use api_support::*;
use raceline::vehicle::Vehicle;
use serde_json::{json, Value};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn job_of(options: &Value) -> Value {
    json!({"track": "UCB", "vehicle": "f110", "options": options})
}

/// The names of the process's threads (`/proc/<pid>/task/*/comm`).
fn thread_names(pid: u32) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(format!("/proc/{pid}/task"))
        .map(|d| {
            d.filter_map(|t| t.ok())
                .filter_map(|t| std::fs::read_to_string(t.path().join("comm")).ok())
                .map(|n| n.trim().to_string())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

/// CPU time (user + system) the process has used, in seconds.
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("stat");
    // Fields after the command name (which may hold spaces) start at ") ".
    let rest = &stat[stat.rfind(')').expect("comm") + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 =
        fields[11].parse::<f64>().expect("utime") + fields[12].parse::<f64>().expect("stime");
    let hz = Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| {
            String::from_utf8_lossy(&o.stdout)
                .trim()
                .parse::<f64>()
                .ok()
        })
        .unwrap_or(100.0);
    ticks / hz
}

/// A GET that may fail (the server under a fault): status and JSON body,
/// or None when no answer came. Validated against the contract.
fn try_get(s: &Server, path: &str, timeout: Duration) -> Option<(u16, Value)> {
    let r = reqwest::blocking::Client::builder()
        .timeout(timeout)
        .build()
        .expect("client")
        .get(s.at(path))
        .send()
        .ok()?;
    let (status, text) = checked("get", path, r);
    Some((status, serde_json::from_str(&text).unwrap_or(Value::Null)))
}

/// Polls until `ok` holds of `/healthz`'s status and body; the time it took.
fn until_health(s: &Server, within: Duration, ok: impl Fn(u16, &Value) -> bool) -> Duration {
    let start = Instant::now();
    loop {
        if let Some((status, body)) = try_get(s, "/healthz", Duration::from_secs(5)) {
            if ok(status, &body) {
                return start.elapsed();
            }
        }
        assert!(
            start.elapsed() < within,
            "/healthz did not change within {within:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Polls a job (through answers that may be 503) until it ends.
fn wait_end(s: &Server, id: &str, timeout: Duration) -> Value {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some((200, v)) = try_get(s, &format!("/v1/jobs/{id}"), Duration::from_secs(5)) {
            if ["done", "failed", "cancelled"].contains(&v["status"].as_str().unwrap_or("")) {
                return v;
            }
        }
        assert!(
            Instant::now() < deadline,
            "job {id} did not end: {}",
            s.log()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn metric(text: &str, name: &str) -> Option<f64> {
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.trim().parse().ok())
}

// --- the log -------------------------------------------------------------

#[test]
fn a_log_on_a_full_device_drops_its_lines_and_the_workers_and_handlers_go_on() {
    let dir = temp_dir();
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let db = dir.join("raceline.db");
    let s = Server::spawn_logging_to(
        &db.to_string_lossy(),
        &dir,
        &["--workers", "2"],
        &[],
        Stdio::from(full),
    );
    let pid = s.pid().expect("own server");
    let options: Vec<Value> = (0..4).map(|i| small_options(70 + i)).collect();
    let ids: Vec<String> = options.iter().map(|o| submit(&s, &job_of(o))).collect();
    for (id, o) in ids.iter().zip(&options) {
        let job = wait_terminal(&s, id, Duration::from_secs(120));
        assert_eq!(job["status"], "done", "{job}");
        assert_same_result(&job, &library_result("UCB", Vehicle::f110(), o));
    }
    // Both workers are alive after logging every job's start and end.
    let names = thread_names(pid);
    for w in ["raceline-worker", "raceline-log"] {
        assert!(names.iter().any(|n| n.starts_with(w)), "{w}: {names:?}");
    }
    assert_eq!(
        names
            .iter()
            .filter(|n| n.starts_with("raceline-worker"))
            .count(),
        2,
        "{names:?}"
    );
    // Health says the log fails and how much it lost; readiness is not
    // the log's business (jobs still run).
    let health = get_json(&s, "/healthz", 200);
    assert_eq!(health["status"], "degraded", "{health}");
    assert_eq!(health["log"]["writable"], false, "{health}");
    let dropped = health["log"]["dropped_lines"].as_u64().expect("dropped");
    // At least the database check, the start line and each job's end.
    assert!(dropped >= 2 + ids.len() as u64, "{health}");
    get_json(&s, "/readyz", 200);
    let (status, _, text) = get_text(&s, "/metrics");
    assert_eq!(status, 200);
    assert!(
        metric(&text, "raceline_log_lines_dropped_total").unwrap_or(0.0) >= dropped as f64,
        "{text}"
    );
    assert_eq!(metric(&text, "raceline_log_writable"), Some(0.0), "{text}");
}

// --- a full volume under SQLite ------------------------------------------

/// A tmpfs of `size` (e.g. `3m`) mounted on a new directory; unmounted when dropped.
struct SmallVolume {
    dir: PathBuf,
}

impl SmallVolume {
    fn mount(size: &str) -> SmallVolume {
        let dir = temp_dir().join("volume");
        std::fs::create_dir_all(&dir).expect("mount point");
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir)
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        assert!(
            ok,
            "cannot mount a tmpfs on {} (the volume tests need root)",
            dir.display()
        );
        SmallVolume { dir }
    }

    /// Fills what is left of the volume with a file of zeros.
    fn fill(&self) -> PathBuf {
        use std::io::Write;
        let path = self.dir.join("filler");
        let mut f = std::fs::File::create(&path).expect("filler");
        let block = vec![0u8; 4096];
        while f.write_all(&block).is_ok() {}
        let _ = f.sync_all();
        path
    }

    fn available_bytes(&self) -> u64 {
        let out = Command::new("df")
            .args(["--output=avail", "-B1"])
            .arg(&self.dir)
            .output()
            .expect("df");
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .nth(1)
            .and_then(|l| l.trim().parse().ok())
            .unwrap_or(0)
    }
}

impl Drop for SmallVolume {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.dir).status();
    }
}

fn log_dir() -> PathBuf {
    temp_dir()
}

fn count(log: &str, needle: &str) -> usize {
    log.matches(needle).count()
}

#[test]
fn a_full_database_volume_stops_claims_without_spinning_says_so_and_loses_no_job() {
    let volume = SmallVolume::mount("4m");
    let logs = log_dir();
    let db = volume.dir.join("raceline.db");
    let s = Server::spawn_on(&db.to_string_lossy(), &logs, &["--workers", "1"], &[]);
    let pid = s.pid().expect("own server");
    // One job runs; the next one waits in the queue.
    let running = submit(&s, &long_job(21));
    wait_evaluations(&s, &running, 3, Duration::from_secs(60));
    let options = small_options(22);
    let queued = submit(&s, &job_of(&options));
    let filler = volume.fill();
    // The running job is cancelled: its end cannot be stored, the worker
    // takes the next job, whose claim cannot be committed.
    let r = client()
        .delete(s.at(&format!("/v1/jobs/{running}")))
        .send()
        .expect("cancel");
    checked("delete", &format!("/v1/jobs/{running}"), r);
    let honest = until_health(&s, Duration::from_secs(5), |status, h| {
        status == 200 && h["status"] == "degraded" && h["database"]["writable"] == false
    });
    assert!(honest < Duration::from_secs(1), "degraded after {honest:?}");
    let (_, health) = try_get(&s, "/healthz", Duration::from_secs(5)).expect("healthz");
    let why = health["database"]["error"].as_str().unwrap_or("");
    assert!(
        why.contains("full"),
        "the health does not say why: {health}"
    );
    let (status, body) = try_get(&s, "/readyz", Duration::from_secs(5)).expect("readyz");
    assert_eq!(status, 503, "{body}");
    // Held for 4 s: readiness stays 503 and the process does not spin.
    let cpu_before = cpu_seconds(pid);
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(4) {
        let (status, body) = try_get(&s, "/readyz", Duration::from_secs(5)).expect("readyz");
        assert_eq!(status, 503, "ready on a full volume: {body}");
        std::thread::sleep(Duration::from_millis(200));
    }
    let cpu = cpu_seconds(pid) - cpu_before;
    assert!(cpu < 1.0, "{cpu} s of CPU in 4 s on a full volume");
    let log = s.log();
    assert_eq!(count(&log, "taken over by another worker"), 0, "{log}");
    // The volume gets room again: both jobs end as they should.
    std::fs::remove_file(filler).expect("free the volume");
    let job = wait_end(&s, &queued, Duration::from_secs(120));
    assert_eq!(job["status"], "done", "{job}");
    assert_eq!(job["attempts"], 1, "{job}");
    assert_same_result(&job, &library_result("UCB", Vehicle::f110(), &options));
    let ended = wait_end(&s, &running, Duration::from_secs(30));
    assert_eq!(ended["status"], "cancelled", "{ended}\n{}", s.log());
    until_health(&s, Duration::from_secs(10), |status, h| {
        status == 200 && h["status"] == "ok"
    });
}

#[test]
fn a_default_job_is_stored_on_a_volume_of_a_few_mebibytes() {
    // The documented headroom of the SQLite store (docs/http.md): a
    // default job (the paper's 5 + 40 evaluations) needs at most 2 MiB
    // besides its rows, whatever the WAL grows to between checkpoints.
    let volume = SmallVolume::mount("3m");
    let logs = log_dir();
    let db = volume.dir.join("raceline.db");
    let s = Server::spawn_on(&db.to_string_lossy(), &logs, &["--workers", "1"], &[]);
    let options = json!({"fine_points": 1000});
    let id = submit(&s, &job_of(&options));
    let job = wait_end(&s, &id, Duration::from_secs(600));
    assert_eq!(job["status"], "done", "{job}\n{}", s.log());
    assert!(volume.available_bytes() > 0);
    assert_same_result(&job, &library_result("UCB", Vehicle::f110(), &options));
}

// --- PostgreSQL restarts and outages ---------------------------------------

/// Two jobs of the same kind as the probe, on `serve --workers 2`
/// over an own PostgreSQL; `fault` runs once both have stored evaluations;
/// both must end `done` with the library's result.
fn jobs_outlive(fault: impl FnOnce(&OwnPostgres, &Server)) {
    let pg = OwnPostgres::start();
    let logs = log_dir();
    let s = Server::spawn_on(
        &pg.url(),
        &logs,
        &["--workers", "2", "--db-retry-seconds", "10"],
        &[],
    );
    let options: Vec<Value> = (0..2)
        .map(|i| json!({"method": "bo", "acquisition": "ei", "initial": 5, "iterations": 25, "seed": 80 + i, "fine_points": 200}))
        .collect();
    let ids: Vec<String> = options.iter().map(|o| submit(&s, &job_of(o))).collect();
    for id in &ids {
        wait_evaluations(&s, id, 3, Duration::from_secs(60));
    }
    fault(&pg, &s);
    for (id, o) in ids.iter().zip(&options) {
        let job = wait_end(&s, id, Duration::from_secs(240));
        assert_eq!(job["status"], "done", "{job}\n{}", s.log());
        assert_same_result(&job, &library_result("UCB", Vehicle::f110(), o));
    }
    let names = thread_names(s.pid().expect("own server"));
    assert_eq!(
        names
            .iter()
            .filter(|n| n.starts_with("raceline-worker"))
            .count(),
        2,
        "{names:?}"
    );
}

#[test]
fn jobs_outlive_a_fast_postgres_restart() {
    jobs_outlive(|pg, _| pg.restart_fast());
}

#[test]
fn jobs_outlive_a_five_second_postgres_outage_and_health_tells_it_within_a_second() {
    jobs_outlive(|pg, s| {
        pg.stop_fast();
        let down = Instant::now();
        let honest = until_health(s, Duration::from_secs(5), |status, _| status == 503);
        assert!(honest < Duration::from_secs(1), "503 after {honest:?}");
        // Every answer during the outage comes at once, not after retries.
        let asked = Instant::now();
        let (status, _) = try_get(s, "/v1/jobs", Duration::from_secs(10)).expect("an answer");
        assert_eq!(status, 503);
        assert!(
            asked.elapsed() < Duration::from_millis(1500),
            "{:?}",
            asked.elapsed()
        );
        std::thread::sleep(Duration::from_secs(5).saturating_sub(down.elapsed()));
        pg.start_again();
        let back = until_health(s, Duration::from_secs(10), |status, h| {
            status == 200 && h["status"] == "ok"
        });
        assert!(back < Duration::from_secs(4), "ok after {back:?}");
    });
}

#[test]
fn a_worker_process_health_tells_a_postgres_outage_within_a_second() {
    let pg = OwnPostgres::start();
    let dir = log_dir();
    let worker = Worker::spawn(
        &pg.url(),
        &dir,
        &["--workers", "1", "--metrics-addr", "127.0.0.1:0"],
    );
    let url = worker
        .metrics
        .clone()
        .expect("metrics")
        .replace("/metrics", "/healthz");
    let health = || {
        let r = client().get(&url).send().expect("worker healthz");
        (r.status().as_u16(), r.json::<Value>().expect("json"))
    };
    let (status, body) = health();
    assert_eq!(
        (status, body["status"].as_str()),
        (200, Some("ok")),
        "{body}"
    );
    pg.stop_fast();
    let start = Instant::now();
    loop {
        let (status, body) = health();
        if status == 503 {
            assert_eq!(body["database"]["reachable"], false, "{body}");
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(1),
            "still {status} {body}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    pg.start_again();
    let start = Instant::now();
    while health().0 != 200 {
        assert!(start.elapsed() < Duration::from_secs(5), "{}", worker.log());
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn an_api_node_on_postgres_exits_zero_on_sigterm_also_after_a_restart_of_the_database() {
    let pg = OwnPostgres::start();
    let logs = log_dir();
    let mut api = Server::spawn_on(&pg.url(), &logs, &["--workers", "0"], &[]);
    get_json(&api, "/healthz", 200);
    submit(&api, &job_of(&small_options(90)));
    assert_eq!(
        api.terminate_status(Duration::from_secs(20)),
        Some(0),
        "{}",
        api.log()
    );

    let logs = log_dir();
    let mut node = Server::spawn_on(&pg.url(), &logs, &["--workers", "1"], &[]);
    let id = submit(&node, &job_of(&small_options(91)));
    assert_eq!(
        wait_end(&node, &id, Duration::from_secs(60))["status"],
        "done"
    );
    pg.restart_fast();
    until_health(&node, Duration::from_secs(10), |status, _| status == 200);
    assert_eq!(
        node.terminate_status(Duration::from_secs(20)),
        Some(0),
        "{}",
        node.log()
    );
}

// --- a healthy server ------------------------------------------------------

#[test]
fn a_healthy_server_warns_of_no_lost_job_end() {
    // Large results take a while to store: the store keeper used to race
    // the worker for the end it was storing, and lose.
    let s = Server::own(&["--workers", "2"], &[]);
    let ids: Vec<String> = (0..8)
        .map(|i| {
            submit(
                &s,
                &job_of(&json!({"method": "bo", "acquisition": "random", "initial": 2, "iterations": 1, "seed": 100 + i, "fine_points": 20000})),
            )
        })
        .collect();
    for id in &ids {
        assert_eq!(
            wait_terminal(&s, id, Duration::from_secs(300))["status"],
            "done"
        );
    }
    let log = s.log();
    assert_eq!(count(&log, "no longer this worker's"), 0, "{log}");
    assert_eq!(count(&log, "WARN"), 0, "{log}");
}

// --- work bounded by the input -------------------------------------------

/// A circle of `n` points, radius 200 m, 10 m wide.
fn circle_track(n: usize) -> Value {
    let points: Vec<[f64; 2]> = (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            [200.0 * a.cos(), 200.0 * a.sin()]
        })
        .collect();
    json!({"name": "circle", "center_line": points, "width": 10.0})
}

#[test]
fn a_track_past_the_point_limit_is_refused_and_one_at_it_draws_in_bounded_time() {
    let s = Server::own(&["--workers", "0", "--max-body-bytes", "8000000"], &[]);
    let pid = s.pid().expect("own server");
    let too_big =
        json!({"track": circle_track(100_000), "vehicle": "f110", "options": small_options(1)});
    let r = client()
        .post(s.at("/v1/jobs"))
        .json(&too_big)
        .send()
        .expect("post");
    let (status, text) = checked("post", "/v1/jobs", r);
    assert_eq!(status, 422, "{text}");
    let v: Value = serde_json::from_str(&text).expect("json");
    assert_eq!(v["error"]["field"], "track.center_line", "{v}");
    assert!(text.contains("10000"), "{text}");
    // At the limit: the geometry's cost grows as n log n, not n².
    let at_limit =
        json!({"track": circle_track(10_000), "vehicle": "f110", "options": small_options(1)});
    let id = submit(&s, &at_limit);
    let before = cpu_seconds(pid);
    let g = get_json(&s, &format!("/v1/jobs/{id}/geometry"), 200);
    let cpu = cpu_seconds(pid) - before;
    // The edges lie at the half widths (5 m) from the center line.
    let (center, left, right) = (&g["center_line"], &g["left_edge"], &g["right_edge"]);
    assert_eq!(left.as_array().map(Vec::len), Some(10_000));
    for i in (0..10_000).step_by(997) {
        let c = [
            center[i][0].as_f64().expect("x"),
            center[i][1].as_f64().expect("y"),
        ];
        for e in [&left[i], &right[i]] {
            let d = (e[0].as_f64().expect("x") - c[0]).hypot(e[1].as_f64().expect("y") - c[1]);
            assert!((d - 5.0).abs() < 1e-6, "point {i}: {d}");
        }
    }
    // 0.03 s of CPU here; the O(n²) edges took 0.9 s (scripts/reliability.py big_track).
    assert!(cpu < 0.2, "{cpu} s of CPU for one geometry");
}

/// The validator's complaint about `value` as the component schema `name`, if any.
fn schema_refuses(name: &str, value: &Value) -> bool {
    std::panic::catch_unwind(|| check_schema(name, value)).is_err()
}

#[test]
fn what_the_server_refuses_the_contract_refuses_too() {
    let s = Server::own(&["--workers", "1"], &[]);
    // A standing lap's path needs 4 points.
    let three = json!({"vehicle": "f110", "path": [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]});
    let r = client()
        .post(s.at("/v1/laptime"))
        .json(&three)
        .send()
        .expect("post");
    let (status, text) = checked("post", "/v1/laptime", r);
    assert_eq!(status, 422, "{text}");
    assert!(schema_refuses("LaptimeRequest", &three));
    // Numbers past what the server parses.
    let r = client()
        .get(s.at("/v1/jobs?offset=4611686018427387904"))
        .send()
        .expect("get");
    assert_eq!(r.status().as_u16(), 400);
    let spec = spec();
    let offset = spec["paths"]["/v1/jobs"]["get"]["parameters"]
        .as_array()
        .expect("parameters")
        .iter()
        .find(|p| p["name"] == "offset")
        .expect("offset")
        .clone();
    assert_eq!(
        offset["schema"]["maximum"].as_u64(),
        Some(4611686018427387903)
    );
    let id = submit(&s, &job_of(&small_options(5)));
    wait_terminal(&s, &id, Duration::from_secs(60));
    for (last, status) in [("9223372036854775807", 204), ("9223372036854775808", 400)] {
        let r = client()
            .get(s.at(&format!("/v1/jobs/{id}/events")))
            .header("Last-Event-ID", last)
            .send()
            .expect("events");
        assert_eq!(r.status().as_u16(), status, "{last}");
    }
    let header = spec["paths"]["/v1/jobs/{id}/events"]["get"]["parameters"]
        .as_array()
        .expect("parameters")
        .iter()
        .find(|p| p["name"] == "Last-Event-ID")
        .expect("Last-Event-ID")
        .clone();
    assert_eq!(
        header["schema"]["maximum"].as_u64(),
        Some(9223372036854775807)
    );
}

#[test]
fn requests_that_cannot_be_parsed_get_the_json_error_envelope() {
    let s = Server::own(&["--workers", "1"], &[]);
    let many: String = (0..2000).map(|i| format!("X-H{i}: a\r\n")).collect();
    let cases: Vec<(&str, Vec<u8>, u16)> = vec![
        (
            "duplicate Content-Length",
            b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Length: 1\r\nContent-Length: 2\r\n\r\n{}".to_vec(),
            400,
        ),
        (
            "Transfer-Encoding: gzip",
            b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: gzip\r\n\r\n".to_vec(),
            400,
        ),
        ("a garbage request line", b"GARBAGE\r\n\r\n".to_vec(), 400),
        (
            "a NUL in a header",
            b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-A: a\0b\r\n\r\n".to_vec(),
            400,
        ),
        (
            "2,000 headers",
            format!("GET /healthz HTTP/1.1\r\nHost: x\r\n{many}\r\n").into_bytes(),
            431,
        ),
    ];
    for (what, request, status) in cases {
        let (got, content_type, body) = raw_exchange(&s, &request);
        assert_eq!(got, status, "{what}: {body}");
        assert_eq!(content_type, "application/json", "{what}");
        let v: Value = serde_json::from_str(&body).unwrap_or_else(|_| panic!("{what}: {body:?}"));
        check_schema("Error", &v);
        assert!(
            !v["error"]["message"].as_str().unwrap_or("").is_empty(),
            "{what}: {v}"
        );
    }
    // The server answers normally afterwards.
    get_json(&s, "/healthz", 200);
}

#[test]
fn a_full_volume_takes_no_claim_even_where_the_wal_still_has_room() {
    use raceline::service::job::NewJob;
    use raceline::service::store::{JobStore, SqliteStore};
    let volume = SmallVolume::mount("4m");
    let store = SqliteStore::open(&volume.dir.join("raceline.db"), Duration::from_secs(1))
        .expect("open the store");
    // Jobs of 8 KiB requests: more than the 64 pages after which a commit
    // checkpoints the WAL, whose file then keeps its size for the next
    // commits (room for a claim whatever the volume has left).
    let request = format!("{{\"pad\": \"{}\"}}", "x".repeat(8 << 10));
    for _ in 0..40 {
        let job = NewJob {
            id: uuid::Uuid::new_v4(),
            track: "UCB",
            vehicle: "f110",
            request: &request,
            total: 8,
        };
        store.insert_job(&job).expect("insert");
    }
    let filler = volume.fill();
    let refused = store.claim_next("test", Duration::from_secs(10));
    assert!(refused.is_err(), "claimed on a full volume: {refused:?}");
    let health = store.health();
    assert!(!health.writable, "{health:?}");
    assert!(
        health.error.as_deref().unwrap_or("").contains("full"),
        "{health:?}"
    );
    std::fs::remove_file(filler).expect("free the volume");
    let claim = store
        .claim_next("test", Duration::from_secs(10))
        .expect("a claim once the volume has room")
        .expect("a queued job");
    assert_eq!(claim.attempt, 1);
}
