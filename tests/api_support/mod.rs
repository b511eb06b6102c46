//! Fixture of the black-box HTTP tests: the real `raceline serve` on a free
//! loopback port with a temporary database (or the server at `RACELINE_URL`,
//! or with `RACELINE_TEST_STORE=postgres` a cluster of two API nodes and two
//! worker processes on a private PostgreSQL behind a round-robin proxy), a
//! Server-Sent Events reader, and the independent OpenAPI 3 validator
//! (`tests/contract/validate.py`: openapi-core and openapi-schema-validator)
//! that every checked response goes through.

#![allow(dead_code)]

pub mod postgres;
pub use postgres::prerequisites;

use raceline::optimize::{optimize, OptimizeOptions, OptimizeResult};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

/// Small, fast options: random search, 3 + 5 evaluations, a coarse fine line.
pub fn small_options(seed: u64) -> Value {
    json!({"method": "bo", "acquisition": "random", "initial": 3, "iterations": 5, "seed": seed, "fine_points": 200})
}
/// The library's result for the same job, computed in-process.
pub fn library_result(track: &str, vehicle: Vehicle, options: &Value) -> OptimizeResult {
    let options_json = options;
    let track = Track::builtin(track).expect("built-in track");
    let mut options: OptimizeOptions = serde_json::from_value(options.clone()).expect("options");
    if options_margin_absent(options_json) {
        // As the server: the margin from the vehicle's width.
        options = options.margin_for(&vehicle);
    }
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

/// Whether a job's options leave the margin to the server.
fn options_margin_absent(options: &Value) -> bool {
    options.get("margin_m").is_none_or(Value::is_null)
}

/// The served result equals the library's: same best lap, offsets, index.
pub fn assert_same_result(served: &Value, expected: &OptimizeResult) {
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

/// The report without what differs between two runs of the same seeds:
/// wall times.
pub fn without_wall_times(mut report: Value) -> Value {
    report.as_object_mut().map(|o| o.remove("links"));
    for band in report["bands"].as_array_mut().expect("bands") {
        band.as_object_mut()
            .expect("band")
            .remove("mean_wall_time_s");
        for run in band["runs"].as_array_mut().expect("runs") {
            run.as_object_mut().expect("run").remove("wall_time_s");
        }
    }
    report
}

pub fn events_of(evs: &[SseEvent]) -> Vec<Value> {
    evs.iter()
        .filter(|e| e.event == "evaluation")
        .map(|e| serde_json::from_str(&e.data).expect("event data is JSON"))
        .collect()
}

/// Polls until the job has made at least `n` evaluations.
pub fn wait_evaluations(s: &Server, id: &str, n: u64, timeout: Duration) {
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

/// A job that runs until it is cancelled, for any test here: 903 lines of
/// 1000 points chosen by expected improvement (the server's limit is 1000
/// evaluations a job), about 20 s on this machine, most of it the Gaussian
/// process of the later steps (each early step takes milliseconds, so a
/// cancel still lands within an evaluation). Random lines of the same size
/// took 15-30 s until the reduced method made Algorithm 1 faster; then
/// 2.5-3 s, and a job ended before a test on a loaded machine could cancel
/// it.
pub fn long_job(seed: u64) -> Value {
    json!({"track": "UCB", "vehicle": "f110",
           "options": {"method": "bo", "acquisition": "ei", "initial": 3, "iterations": 900, "seed": seed, "points": 1000, "fine_points": 1000}})
}

/// A running server under test.
pub struct Server {
    /// Base URL, `http://127.0.0.1:port`.
    pub url: String,
    child: Option<Child>,
    /// The directory of the database and the log (own servers only).
    pub dir: Option<PathBuf>,
    /// The cluster behind `url`, when the shared server is one.
    cluster: Option<Box<Cluster>>,
}

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// A fresh temporary directory.
pub fn temp_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "raceline-api-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::SeqCst)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// The external server of `RACELINE_URL`, if set.
pub fn external() -> Option<String> {
    std::env::var("RACELINE_URL")
        .ok()
        .map(|u| u.trim_end_matches('/').to_string())
        .filter(|u| !u.is_empty())
}

impl Server {
    /// The server at `RACELINE_URL`; else in the `api_cluster` test binary
    /// (or with `RACELINE_TEST_STORE=postgres`) two API nodes and two worker
    /// processes on PostgreSQL behind a round-robin proxy; else a new server
    /// with default flags on SQLite.
    pub fn shared() -> Server {
        if let Some(url) = external() {
            return Server {
                url,
                child: None,
                dir: None,
                cluster: None,
            };
        }
        let cluster_binary = std::env::current_exe().ok().is_some_and(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("api_cluster"))
        });
        if cluster_binary || std::env::var("RACELINE_TEST_STORE").as_deref() == Ok("postgres") {
            let cluster = Cluster::start(2, 2, &[], &[]);
            return Server {
                url: round_robin(&cluster.api),
                child: None,
                dir: None,
                cluster: Some(Box::new(cluster)),
            };
        }
        Server::spawn(&temp_dir(), &["--workers", "2"], &[])
    }

    /// Whether this server is a cluster (each node has metrics of its own).
    pub fn is_cluster(&self) -> bool {
        self.cluster.is_some()
    }

    /// A new server of our own with these flags (whatever `RACELINE_URL` says).
    pub fn own(args: &[&str], env: &[(&str, &str)]) -> Server {
        Server::spawn(&temp_dir(), args, env)
    }

    /// Starts `raceline serve` on a free port with the database in `dir`.
    pub fn spawn(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Server {
        let db = dir.join("raceline.db");
        Server::spawn_on(&db.to_string_lossy(), dir, args, env)
    }

    /// Starts `raceline serve` on a free port on the store `db`, with its log in `dir`.
    pub fn spawn_on(db: &str, dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Server {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(dir.join("server.log"))
            .expect("log file");
        Server::spawn_logging_to(db, dir, args, env, Stdio::from(log))
    }

    /// Starts `raceline serve` on the store `db` with its standard error
    /// going to `log` (a full device, a pipe nobody reads).
    pub fn spawn_logging_to(
        db: &str,
        dir: &Path,
        args: &[&str],
        env: &[(&str, &str)],
        log: Stdio,
    ) -> Server {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_raceline"));
        cmd.arg("serve")
            .args(["--addr", "127.0.0.1:0", "--db", db])
            .args(args)
            .env_remove("RACELINE_TOKEN")
            .env_remove("RACELINE_DB")
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(log);
        for (k, v) in env {
            cmd.env(k, v);
        }
        let mut child = cmd.spawn().expect("start raceline serve");
        let stdout = child.stdout.take().expect("stdout");
        let mut line = String::new();
        BufReader::new(stdout)
            .read_line(&mut line)
            .expect("read the address line");
        let url = line
            .trim()
            .strip_prefix("raceline listening on ")
            .unwrap_or_else(|| {
                panic!(
                    "unexpected first line {line:?}: {}",
                    std::fs::read_to_string(dir.join("server.log")).unwrap_or_default()
                )
            })
            .to_string();
        Server {
            url,
            child: Some(child),
            dir: Some(dir.to_path_buf()),
            cluster: None,
        }
    }

    /// Kills the process with SIGKILL, as a crash would.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// The process id (own servers).
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// Sends SIGTERM and waits for the process to exit (at most `timeout`):
    /// its exit code, None when it did not exit (then it is killed) or was
    /// killed by a signal.
    pub fn terminate_status(&mut self, timeout: Duration) -> Option<i32> {
        let mut c = self.child.take()?;
        let _ = Command::new("kill")
            .args(["-TERM", &c.id().to_string()])
            .status();
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Ok(Some(status)) = c.try_wait() {
                return status.code();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = c.kill();
        let _ = c.wait();
        None
    }

    /// Sends SIGTERM and waits for the process to exit (at most `timeout`).
    pub fn terminate(&mut self, timeout: Duration) -> bool {
        self.terminate_status(timeout) == Some(0)
    }

    /// The server's log (own servers).
    pub fn log(&self) -> String {
        self.dir
            .as_ref()
            .and_then(|d| std::fs::read_to_string(d.join("server.log")).ok())
            .unwrap_or_default()
    }

    /// `url` + `path`.
    pub fn at(&self, path: &str) -> String {
        format!("{}{path}", self.url)
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.kill();
        if let Some(d) = &self.dir {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

/// A `raceline worker` process under test.
pub struct Worker {
    child: Option<Child>,
    /// The directory of its log.
    pub dir: PathBuf,
    /// Its metrics URL, when started with `--metrics-addr`.
    pub metrics: Option<String>,
}

impl Worker {
    /// Starts `raceline worker` on the store `db`, with its log in `dir`.
    pub fn spawn(db: &str, dir: &Path, args: &[&str]) -> Worker {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(dir.join("worker.log"))
            .expect("log file");
        let mut child = Command::new(env!("CARGO_BIN_EXE_raceline"))
            .args(["worker", "--db", db])
            .args(args)
            .env_remove("RACELINE_DB")
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(Stdio::from(log))
            .spawn()
            .expect("start raceline worker");
        let mut line = String::new();
        BufReader::new(child.stdout.take().expect("stdout"))
            .read_line(&mut line)
            .expect("read the first line");
        assert!(
            line.starts_with("raceline worker running"),
            "unexpected first line {line:?}: {}",
            std::fs::read_to_string(dir.join("worker.log")).unwrap_or_default()
        );
        let metrics = line
            .split_once("; metrics at ")
            .map(|(_, url)| url.trim().to_string());
        Worker {
            child: Some(child),
            dir: dir.to_path_buf(),
            metrics,
        }
    }

    /// Kills the process with SIGKILL, as a crash would.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Sends a signal (`STOP`, `CONT`, `TERM`) to the process.
    pub fn signal(&self, name: &str) {
        if let Some(c) = &self.child {
            let ok = Command::new("kill")
                .args([&format!("-{name}"), &c.id().to_string()])
                .status()
                .map(|s| s.success())
                .unwrap_or(false);
            assert!(ok, "kill -{name} failed");
        }
    }

    /// The worker's log.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.join("worker.log")).unwrap_or_default()
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.kill();
    }
}

/// API nodes (`serve --workers 0`) and worker processes on one private
/// PostgreSQL database.
pub struct Cluster {
    /// The database URL.
    pub db: String,
    /// The API nodes.
    pub api: Vec<Server>,
    /// The worker processes.
    pub workers: Vec<Worker>,
    /// Where the logs go.
    pub dir: PathBuf,
}

impl Cluster {
    /// `api` API nodes with `api_args` and `workers` worker processes (one
    /// thread each) with `worker_args`, on a fresh database.
    pub fn start(api: usize, workers: usize, api_args: &[&str], worker_args: &[&str]) -> Cluster {
        let db = postgres::postgres().fresh_database();
        let dir = temp_dir();
        let mut cluster = Cluster {
            db,
            api: Vec::new(),
            workers: Vec::new(),
            dir,
        };
        for _ in 0..api {
            cluster.add_api(api_args);
        }
        for _ in 0..workers {
            cluster.add_worker(worker_args);
        }
        cluster
    }

    /// Starts one more API node.
    pub fn add_api(&mut self, args: &[&str]) -> &Server {
        let dir = self.dir.join(format!("api{}", self.api.len()));
        std::fs::create_dir_all(&dir).expect("node dir");
        let mut all = vec!["--workers", "0"];
        all.extend_from_slice(args);
        self.api.push(Server::spawn_on(&self.db, &dir, &all, &[]));
        self.api.last().expect("node")
    }

    /// Starts one more worker process (one worker thread unless `args` say).
    pub fn add_worker(&mut self, args: &[&str]) -> &Worker {
        let dir = self.dir.join(format!("worker{}", self.workers.len()));
        std::fs::create_dir_all(&dir).expect("worker dir");
        let mut all = vec!["--workers", "1"];
        all.extend_from_slice(args);
        self.workers.push(Worker::spawn(&self.db, &dir, &all));
        self.workers.last().expect("worker")
    }

    /// Every node's and worker's log, for failure messages.
    pub fn logs(&self) -> String {
        let mut out = String::new();
        for (i, s) in self.api.iter().enumerate() {
            out.push_str(&format!("--- api {i}\n{}", s.log()));
        }
        for (i, w) in self.workers.iter().enumerate() {
            out.push_str(&format!("--- worker {i}\n{}", w.log()));
        }
        out
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        self.workers.clear();
        self.api.clear();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A TCP proxy on a free loopback port that hands each connection to the
/// next of `nodes` that accepts it (round robin; a dead node is skipped).
pub fn round_robin(nodes: &[Server]) -> String {
    let backends: Vec<String> = nodes
        .iter()
        .map(|s| s.url.trim_start_matches("http://").to_string())
        .collect();
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("proxy port");
    let url = format!("http://{}", listener.local_addr().expect("addr"));
    std::thread::spawn(move || {
        for (next, conn) in listener.incoming().enumerate() {
            let Ok(client) = conn else { continue };
            let upstream = (0..backends.len()).find_map(|k| {
                std::net::TcpStream::connect(&backends[(next + k) % backends.len()]).ok()
            });
            if let Some(upstream) = upstream {
                pipe(client, upstream);
            }
        }
    });
    url
}

/// Copies bytes both ways between two connections until each side closes.
fn pipe(a: std::net::TcpStream, b: std::net::TcpStream) {
    let (Ok(mut a2), Ok(mut b2)) = (a.try_clone(), b.try_clone()) else {
        return;
    };
    let (mut a, mut b) = (a, b);
    std::thread::spawn(move || {
        let _ = std::io::copy(&mut a, &mut b);
        let _ = b.shutdown(std::net::Shutdown::Write);
    });
    std::thread::spawn(move || {
        let _ = std::io::copy(&mut b2, &mut a2);
        let _ = a2.shutdown(std::net::Shutdown::Write);
    });
}

/// A blocking client with a bounded timeout.
pub fn client() -> reqwest::blocking::Client {
    reqwest::blocking::Client::builder()
        .timeout(Duration::from_secs(60))
        .build()
        .expect("client")
}

/// Submits a job; returns its id.
pub fn submit(s: &Server, body: &Value) -> String {
    let r = client()
        .post(s.at("/v1/jobs"))
        .json(body)
        .send()
        .expect("submit");
    let (got, text) = checked("post", "/v1/jobs", r);
    assert_eq!(got, 202, "submit answered {text}");
    let v: Value = serde_json::from_str(&text).expect("json");
    v["id"].as_str().expect("id").to_string()
}

/// GET as JSON, asserting the status; the response is validated.
pub fn get_json(s: &Server, path: &str, status: u16) -> Value {
    let r = client().get(s.at(path)).send().expect("get");
    let (got, text) = checked("get", path, r);
    assert_eq!(got, status, "GET {path}: {text}");
    serde_json::from_str(&text).expect("json")
}

/// GET as text: status, content type and body; the response is validated.
pub fn get_text(s: &Server, path: &str) -> (u16, String, String) {
    let r = client().get(s.at(path)).send().expect("get");
    let ct = r
        .headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    let (status, body) = checked("get", path, r);
    (status, ct, body)
}

/// Sends raw bytes on a new connection and reads the answer to its end:
/// status, content type and body (for requests no client library sends).
pub fn raw_exchange(s: &Server, request: &[u8]) -> (u16, String, String) {
    use std::io::{Read, Write};
    let addr = s.url.trim_start_matches("http://");
    let mut c = std::net::TcpStream::connect(addr).expect("connect");
    c.set_read_timeout(Some(Duration::from_secs(30)))
        .expect("timeout");
    // The server may answer before it has read all: a failed write is fine.
    let _ = c.write_all(request);
    let mut raw = Vec::new();
    let _ = c.read_to_end(&mut raw);
    let text = String::from_utf8_lossy(&raw).into_owned();
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no status line in {head:.200}"));
    let content_type = head
        .lines()
        .find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.eq_ignore_ascii_case("content-type")
                .then(|| v.trim().to_string())
        })
        .unwrap_or_default();
    (status, content_type, body.to_string())
}

/// Reads a response and validates it against `openapi.yaml` (the operation
/// of `method` and `path`, which may carry a query); returns status and body.
pub fn checked(method: &str, path: &str, r: reqwest::blocking::Response) -> (u16, String) {
    let status = r.status().as_u16();
    let content_type = r
        .headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    let text = r.text().expect("response body");
    check_reply(method, path, status, &content_type, &text);
    (status, text)
}

/// Polls a job until it is in a terminal state (at most `timeout`).
pub fn wait_terminal(s: &Server, id: &str, timeout: Duration) -> Value {
    let deadline = Instant::now() + timeout;
    loop {
        let v = get_json(s, &format!("/v1/jobs/{id}"), 200);
        if ["done", "failed", "cancelled"].contains(&v["status"].as_str().unwrap_or("")) {
            return v;
        }
        assert!(
            Instant::now() < deadline,
            "job {id} did not end in {timeout:?}: {v}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// One Server-Sent Event.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SseEvent {
    /// `id:` field.
    pub id: Option<String>,
    /// `event:` field (default `message`).
    pub event: String,
    /// `data:` lines joined by newlines.
    pub data: String,
}

/// Reads an event stream to its end as a client would (comments skipped,
/// multi-line data joined).
pub fn read_sse(reader: impl std::io::Read) -> Vec<SseEvent> {
    let mut out = Vec::new();
    let mut cur = SseEvent::default();
    let mut data: Vec<String> = Vec::new();
    for line in BufReader::new(reader).lines() {
        let Ok(line) = line else { break };
        if line.is_empty() {
            if !data.is_empty() {
                cur.data = data.join("\n");
                if cur.event.is_empty() {
                    cur.event = "message".into();
                }
                out.push(std::mem::take(&mut cur));
            }
            data.clear();
            cur = SseEvent::default();
            continue;
        }
        if line.starts_with(':') {
            continue;
        }
        let (field, value) = match line.split_once(':') {
            Some((f, v)) => (f, v.strip_prefix(' ').unwrap_or(v)),
            None => (line.as_str(), ""),
        };
        match field {
            "id" => cur.id = Some(value.to_string()),
            "event" => cur.event = value.to_string(),
            "data" => data.push(value.to_string()),
            _ => {}
        }
    }
    out
}

/// Follows a job's event stream on a thread until the stream closes (the
/// job ends or the server goes away).
pub fn follow_in_background(s: &Server, id: &str) -> std::thread::JoinHandle<Vec<SseEvent>> {
    let url = s.at(&format!("/v1/jobs/{id}/events"));
    std::thread::spawn(move || read_sse(client().get(url).send().expect("events")))
}

/// Follows a job's event stream to its end.
pub fn follow(s: &Server, id: &str, last_event_id: Option<u64>) -> Vec<SseEvent> {
    let mut req = client()
        .get(s.at(&format!("/v1/jobs/{id}/events")))
        .header("Accept", "text/event-stream");
    if let Some(l) = last_event_id {
        req = req.header("Last-Event-ID", l.to_string());
    }
    let r = req.send().expect("events");
    assert_eq!(r.status().as_u16(), 200);
    assert!(r
        .headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .starts_with("text/event-stream"));
    read_sse(r)
}

/// `openapi.yaml` as JSON.
pub fn spec() -> Value {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml"))
        .expect("openapi.yaml");
    serde_yaml::from_str(&text).expect("openapi.yaml parses")
}

/// The Python that has the contract tools: `RACELINE_PYTHON`, else the
/// environment that `scripts/setup-tests.sh` makes (`target/contract-venv`;
/// [`prerequisites::ensure`] runs it first).
pub fn python() -> PathBuf {
    prerequisites::ensure();
    if let Some(p) = std::env::var_os("RACELINE_PYTHON") {
        return PathBuf::from(p);
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("target/contract-venv/bin/python")
}

/// The external validator process, started once per test binary.
struct Validator {
    _child: Child,
    input: ChildStdin,
    output: BufReader<ChildStdout>,
}

fn validator() -> &'static Mutex<Validator> {
    static V: OnceLock<Mutex<Validator>> = OnceLock::new();
    V.get_or_init(|| {
        let root = env!("CARGO_MANIFEST_DIR");
        let mut child = Command::new(python())
            .arg(format!("{root}/tests/contract/validate.py"))
            .arg(format!("{root}/openapi.yaml"))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("start tests/contract/validate.py");
        let input = child.stdin.take().expect("stdin");
        let output = BufReader::new(child.stdout.take().expect("stdout"));
        Mutex::new(Validator {
            _child: child,
            input,
            output,
        })
    })
}

/// Asks the external validator; panics with its answer when it is not `ok`.
fn ask(question: &Value, what: &str) {
    use std::io::Write;
    let mut v = validator().lock().unwrap_or_else(|e| e.into_inner());
    let sent = writeln!(v.input, "{question}").and_then(|_| v.input.flush());
    let mut answer = String::new();
    let read = sent.and_then(|_| v.output.read_line(&mut answer));
    if read.is_err() || answer.is_empty() {
        panic!(
            "the OpenAPI validator (tests/contract/validate.py, run by {}) did not answer: \
             its packages are tests/contract/requirements.txt, which scripts/setup-tests.sh \
             installs into target/contract-venv",
            python().display()
        );
    }
    let answer = answer.trim_end();
    assert_eq!(answer, "ok", "{what} does not match openapi.yaml: {answer}");
}

/// Validates a response as received: status, content type and body against
/// the operation of `method` and `path` (a query is split off).
pub fn check_reply(method: &str, path: &str, status: u16, content_type: &str, body: &str) {
    let (path, query) = path.split_once('?').unwrap_or((path, ""));
    let args: serde_json::Map<String, Value> = query
        .split('&')
        .filter_map(|kv| kv.split_once('='))
        .map(|(k, v)| (k.to_string(), Value::String(v.to_string())))
        .collect();
    ask(
        &json!({"response": {
            "method": method, "path": path, "query": args, "status": status,
            "content_type": content_type, "body": body,
        }}),
        &format!("{method} {path} {status}"),
    );
}

/// Validates a JSON response body of this path, method and status.
pub fn check_response(path: &str, method: &str, status: u16, body: &Value) {
    check_reply(method, path, status, "application/json", &body.to_string());
}

/// Validates a value against a named component schema.
pub fn check_schema(name: &str, value: &Value) {
    ask(&json!({"schema": name, "value": value}), name);
}
