//! Load benchmark of `raceline serve`: throughput in evaluations per second
//! and jobs per minute with 1, 2 and 8 concurrent clients. Each client
//! submits a job, follows its event stream to the final event, and repeats.
//!
//! `cargo bench --bench load` starts the real binary on a free loopback port
//! with a temporary database and `--workers 2`; with `RACELINE_URL` it loads
//! that server instead. `LOADBENCH_JOBS` (default 24) jobs per level,
//! `LOADBENCH_ITERATIONS` (default 47, plus 3 initial) evaluations per job.
//!
//! Then (unless `LOADBENCH_CLUSTER=0` or `RACELINE_URL` is set) the same
//! load from 8 clients on one process on SQLite with 1, 2 and 4 worker
//! threads, and on a cluster: one API node (`--workers 0`) and 1, 2 and 4
//! `raceline worker` processes (one thread each) on a private PostgreSQL
//! (the system's server binaries, as in the tests).

#[path = "../tests/api_support/postgres.rs"]
#[allow(dead_code)]
mod pg;

use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Starts `raceline` with `args`; returns it and its first stdout line.
fn spawn(args: &[&str]) -> (Child, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_raceline"))
        .args(args)
        .env("RUST_LOG", "warn")
        .env_remove("RACELINE_DB")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start raceline");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("first line");
    (child, line)
}

/// `raceline serve` on `db` with `workers` worker threads; its URL.
fn serve(db: &str, workers: usize) -> (String, Child) {
    let workers = workers.to_string();
    let (child, line) = spawn(&[
        "serve",
        "--addr",
        "127.0.0.1:0",
        "--workers",
        &workers,
        "--queue",
        "256",
        "--db",
        db,
    ]);
    let url = line
        .trim()
        .strip_prefix("raceline listening on ")
        .expect("address")
        .to_string();
    (url, child)
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir =
        std::env::temp_dir().join(format!("raceline-loadbench-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn stop(mut children: Vec<Child>) {
    for c in &mut children {
        let _ = c.kill();
        let _ = c.wait();
    }
}

fn start_server() -> (String, Option<Child>, Option<std::path::PathBuf>) {
    if let Ok(url) = std::env::var("RACELINE_URL") {
        return (url.trim_end_matches('/').to_string(), None, None);
    }
    let dir = temp_dir("sqlite");
    let (url, child) = serve(&dir.join("raceline.db").to_string_lossy(), 2);
    (url, Some(child), Some(dir))
}

/// Submits one job and follows its stream to the end; returns the evaluations seen.
fn run_job(client: &reqwest::blocking::Client, url: &str, seed: u64, iterations: usize) -> usize {
    let body = json!({"track": "UCB", "vehicle": "f110", "options": {
        "acquisition": "random", "initial": 3, "iterations": iterations, "seed": seed, "fine_points": 200}});
    let r = client
        .post(format!("{url}/v1/jobs"))
        .json(&body)
        .send()
        .expect("submit");
    assert_eq!(r.status().as_u16(), 202, "submit");
    let id = r.json::<Value>().expect("json")["id"]
        .as_str()
        .expect("id")
        .to_string();
    let stream = client
        .get(format!("{url}/v1/jobs/{id}/events"))
        .send()
        .expect("events");
    let mut evaluations = 0;
    let mut done = false;
    for line in BufReader::new(stream).lines() {
        let line = line.expect("stream");
        if line == "event: evaluation" {
            evaluations += 1;
        } else if line == "event: done" {
            done = true;
        }
    }
    assert!(done, "job {id} did not end with `done`");
    evaluations
}

/// What one level of load measured.
struct Level {
    jobs: usize,
    wall_s: f64,
    evaluations: usize,
    job_s: f64,
}

impl Level {
    fn print(&self, what: &str) {
        println!(
            "{:>8} {:>6} {:>8.2} {:>11.1} {:>10.1} {:>12.3}",
            what,
            self.jobs,
            self.wall_s,
            self.evaluations as f64 / self.wall_s,
            self.jobs as f64 / self.wall_s * 60.0,
            self.job_s / self.jobs as f64
        );
    }
}

/// `jobs` jobs from `clients` concurrent clients.
fn level(
    client: &reqwest::blocking::Client,
    url: &str,
    clients: usize,
    jobs: usize,
    iterations: usize,
) -> Level {
    let next = Arc::new(AtomicUsize::new(0));
    let start = Instant::now();
    let handles: Vec<_> = (0..clients)
        .map(|_| {
            let (next, url, client) = (Arc::clone(&next), url.to_string(), client.clone());
            std::thread::spawn(move || {
                let (mut evals, mut job_time) = (0usize, 0.0f64);
                loop {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    if k >= jobs {
                        return (evals, job_time);
                    }
                    let t = Instant::now();
                    evals += run_job(&client, &url, k as u64, iterations);
                    job_time += t.elapsed().as_secs_f64();
                }
            })
        })
        .collect();
    let (mut evaluations, mut job_s) = (0usize, 0.0f64);
    for h in handles {
        let (e, t) = h.join().expect("client thread");
        evaluations += e;
        job_s += t;
    }
    Level {
        jobs,
        wall_s: start.elapsed().as_secs_f64(),
        evaluations,
        job_s,
    }
}

/// 8 clients on one SQLite process with 1, 2, 4 worker threads, then on
/// one API node with 1, 2, 4 worker processes on PostgreSQL.
fn cluster_levels(client: &reqwest::blocking::Client, jobs: usize, iterations: usize) {
    const CLIENTS: usize = 8;
    println!("\n{CLIENTS} clients; one process on SQLite, then one API node and worker processes on PostgreSQL");
    println!(
        "{:>8} {:>6} {:>8} {:>11} {:>10} {:>12}",
        "workers", "jobs", "wall_s", "evals/s", "jobs/min", "mean_job_s"
    );
    for workers in [1usize, 2, 4] {
        let dir = temp_dir(&format!("sqlite-{workers}"));
        let (url, child) = serve(&dir.join("raceline.db").to_string_lossy(), workers);
        run_job(client, &url, 999, 5);
        level(client, &url, CLIENTS, jobs, iterations).print(&format!("sqlite {workers}t"));
        stop(vec![child]);
        let _ = std::fs::remove_dir_all(dir);
    }
    let pg = pg::postgres();
    for workers in [1usize, 2, 4] {
        let db = pg.fresh_database();
        let (url, api) = serve(&db, 0);
        let mut children = vec![api];
        for _ in 0..workers {
            let (w, line) = spawn(&["worker", "--db", &db, "--workers", "1"]);
            assert!(line.starts_with("raceline worker running"), "{line}");
            children.push(w);
        }
        run_job(client, &url, 999, 5);
        level(client, &url, CLIENTS, jobs, iterations).print(&format!("pg {workers}p"));
        stop(children);
    }
}

fn main() {
    let jobs_per_level = env_usize("LOADBENCH_JOBS", 24);
    let iterations = env_usize("LOADBENCH_ITERATIONS", 47);
    let (url, mut child, dir) = start_server();
    let client = reqwest::blocking::Client::builder()
        .timeout(Duration::from_secs(600))
        .build()
        .expect("client");
    // Warm-up.
    run_job(&client, &url, 999, 5);
    println!(
        "raceline load benchmark: {url}, {jobs_per_level} jobs per level, {} evaluations per job (UCB, f110, random)",
        iterations + 3
    );
    println!(
        "{:>8} {:>6} {:>8} {:>11} {:>10} {:>12}",
        "clients", "jobs", "wall_s", "evals/s", "jobs/min", "mean_job_s"
    );
    for clients in [1usize, 2, 8] {
        level(&client, &url, clients, jobs_per_level, iterations).print(&clients.to_string());
    }
    if let Some(c) = child.take() {
        stop(vec![c]);
    }
    if std::env::var("RACELINE_URL").is_err()
        && std::env::var("LOADBENCH_CLUSTER").as_deref() != Ok("0")
    {
        cluster_levels(&client, jobs_per_level, iterations);
    }
    if let Some(c) = child.as_mut() {
        let _ = c.kill();
        let _ = c.wait();
    }
    if let Some(d) = dir {
        let _ = std::fs::remove_dir_all(d);
    }
}
