//! Fixture of the black-box HTTP tests: the real `raceline serve` on a free
//! loopback port with a temporary database (or the server at `RACELINE_URL`),
//! a Server-Sent Events reader, and a validator for the JSON-Schema subset
//! that `openapi.yaml` uses.

#![allow(dead_code)]

use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Small, fast options: random search, 3 + 5 evaluations, a coarse fine line.
pub fn small_options(seed: u64) -> Value {
    json!({"acquisition": "random", "initial": 3, "iterations": 5, "seed": seed, "fine_points": 200})
}

/// A running server under test.
pub struct Server {
    /// Base URL, `http://127.0.0.1:port`.
    pub url: String,
    child: Option<Child>,
    /// The directory of the database and the log (own servers only).
    pub dir: Option<PathBuf>,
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
    /// The server at `RACELINE_URL`, or a new one with default flags.
    pub fn shared() -> Server {
        match external() {
            Some(url) => Server {
                url,
                child: None,
                dir: None,
            },
            None => Server::spawn(&temp_dir(), &["--workers", "2"], &[]),
        }
    }

    /// A new server of our own (None when testing an external server, whose
    /// flags we cannot choose).
    pub fn own(args: &[&str], env: &[(&str, &str)]) -> Option<Server> {
        if external().is_some() {
            eprintln!("skipped: needs a server with its own flags (RACELINE_URL is set)");
            return None;
        }
        Some(Server::spawn(&temp_dir(), args, env))
    }

    /// Starts `raceline serve` on a free port with the database in `dir`.
    pub fn spawn(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Server {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(dir.join("server.log"))
            .expect("log file");
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_raceline"));
        cmd.arg("serve")
            .args(["--addr", "127.0.0.1:0", "--db"])
            .arg(dir.join("raceline.db"))
            .args(args)
            .env_remove("RACELINE_TOKEN")
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(Stdio::from(log));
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
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .to_string();
        Server {
            url,
            child: Some(child),
            dir: Some(dir.to_path_buf()),
        }
    }

    /// Kills the process with SIGKILL, as a crash would.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Sends SIGTERM and waits for the process to exit (at most `timeout`).
    pub fn terminate(&mut self, timeout: Duration) -> bool {
        let Some(mut c) = self.child.take() else {
            return false;
        };
        let _ = Command::new("kill")
            .args(["-TERM", &c.id().to_string()])
            .status();
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Ok(Some(status)) = c.try_wait() {
                return status.success();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = c.kill();
        let _ = c.wait();
        false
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
    assert_eq!(r.status().as_u16(), 202, "submit answered {:?}", r.text());
    let v: Value = r.json().expect("json");
    v["id"].as_str().expect("id").to_string()
}

/// GET as JSON, asserting the status.
pub fn get_json(s: &Server, path: &str, status: u16) -> Value {
    let r = client().get(s.at(path)).send().expect("get");
    assert_eq!(r.status().as_u16(), status, "GET {path}");
    r.json().expect("json")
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

fn resolve<'a>(root: &'a Value, schema: &'a Value) -> &'a Value {
    match schema.get("$ref").and_then(Value::as_str) {
        Some(r) => {
            let ptr = r.strip_prefix('#').expect("local $ref");
            resolve(
                root,
                root.pointer(ptr)
                    .unwrap_or_else(|| panic!("dangling $ref {r}")),
            )
        }
        None => schema,
    }
}

/// Validates `value` against `schema` (type, properties, required,
/// additionalProperties: false, items, enum, nullable, $ref, oneOf).
pub fn validate(root: &Value, schema: &Value, value: &Value, at: &str) -> Result<(), String> {
    let schema = resolve(root, schema);
    if value.is_null() && schema.get("nullable") == Some(&Value::Bool(true)) {
        return Ok(());
    }
    if let Some(alts) = schema.get("oneOf").and_then(Value::as_array) {
        let ok = alts
            .iter()
            .filter(|s| validate(root, s, value, at).is_ok())
            .count();
        if ok != 1 {
            return Err(format!(
                "{at}: matches {ok} of the oneOf alternatives: {value}"
            ));
        }
    }
    if let Some(t) = schema.get("type").and_then(Value::as_str) {
        let fits = match t {
            "object" => value.is_object(),
            "array" => value.is_array(),
            "string" => value.is_string(),
            "number" => value.is_number(),
            "integer" => value.is_i64() || value.is_u64(),
            "boolean" => value.is_boolean(),
            other => return Err(format!("{at}: unsupported type {other}")),
        };
        if !fits {
            return Err(format!("{at}: expected {t}, got {value}"));
        }
    }
    if let Some(e) = schema.get("enum").and_then(Value::as_array) {
        if !e.contains(value) {
            return Err(format!("{at}: {value} is not one of {e:?}"));
        }
    }
    if let Some(obj) = value.as_object() {
        let props = schema.get("properties").and_then(Value::as_object);
        if let Some(req) = schema.get("required").and_then(Value::as_array) {
            for r in req.iter().filter_map(Value::as_str) {
                if !obj.contains_key(r) {
                    return Err(format!("{at}: missing required `{r}`"));
                }
            }
        }
        for (k, v) in obj {
            match props.and_then(|p| p.get(k)) {
                Some(s) => validate(root, s, v, &format!("{at}.{k}"))?,
                None if schema.get("additionalProperties") == Some(&Value::Bool(false)) => {
                    return Err(format!("{at}: property `{k}` is not in the schema"))
                }
                None => {}
            }
        }
    }
    if let (Some(items), Some(arr)) = (schema.get("items"), value.as_array()) {
        for (i, v) in arr.iter().enumerate() {
            validate(root, items, v, &format!("{at}[{i}]"))?;
        }
    }
    Ok(())
}

/// Validates a response body against the spec's schema for this path
/// template, method, status and `application/json`.
pub fn check_response(spec: &Value, path: &str, method: &str, status: u16, body: &Value) {
    let op = &spec["paths"][path][method];
    assert!(op.is_object(), "{method} {path} is not in openapi.yaml");
    let resp = resolve(spec, &op["responses"][status.to_string()]);
    assert!(
        resp.is_object(),
        "{method} {path} has no {status} response in openapi.yaml"
    );
    let schema = &resp["content"]["application/json"]["schema"];
    assert!(
        schema.is_object(),
        "{method} {path} {status}: no JSON schema"
    );
    if let Err(e) = validate(spec, schema, body, "$") {
        panic!("{method} {path} {status} does not match openapi.yaml: {e}");
    }
}

/// Validates a value against a named component schema.
pub fn check_schema(spec: &Value, name: &str, value: &Value) {
    let schema = json!({"$ref": format!("#/components/schemas/{name}")});
    if let Err(e) = validate(spec, &schema, value, name) {
        panic!("{name} does not match openapi.yaml: {e}");
    }
}
