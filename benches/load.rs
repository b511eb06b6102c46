//! Load benchmark of `raceline serve`: throughput in evaluations per second
//! and jobs per minute with 1, 2 and 8 concurrent clients. Each client
//! submits a job, follows its event stream to the final event, and repeats.
//!
//! `cargo bench --bench load` starts the real binary on a free loopback port
//! with a temporary database and `--workers 2`; with `RACELINE_URL` it loads
//! that server instead. `LOADBENCH_JOBS` (default 24) jobs per level,
//! `LOADBENCH_ITERATIONS` (default 47, plus 3 initial) evaluations per job.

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

fn start_server() -> (String, Option<Child>, Option<std::path::PathBuf>) {
    if let Ok(url) = std::env::var("RACELINE_URL") {
        return (url.trim_end_matches('/').to_string(), None, None);
    }
    let dir = std::env::temp_dir().join(format!("raceline-loadbench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mut child = Command::new(env!("CARGO_BIN_EXE_raceline"))
        .args([
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--workers",
            "2",
            "--queue",
            "256",
        ])
        .arg("--db")
        .arg(dir.join("raceline.db"))
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start raceline serve");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("address line");
    let url = line
        .trim()
        .strip_prefix("raceline listening on ")
        .expect("address")
        .to_string();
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
        let next = Arc::new(AtomicUsize::new(0));
        let start = Instant::now();
        let handles: Vec<_> = (0..clients)
            .map(|_| {
                let (next, url, client) = (Arc::clone(&next), url.clone(), client.clone());
                std::thread::spawn(move || {
                    let (mut evals, mut job_time) = (0usize, 0.0f64);
                    loop {
                        let k = next.fetch_add(1, Ordering::SeqCst);
                        if k >= jobs_per_level {
                            return (evals, job_time);
                        }
                        let t = Instant::now();
                        evals += run_job(&client, &url, k as u64, iterations);
                        job_time += t.elapsed().as_secs_f64();
                    }
                })
            })
            .collect();
        let (mut evals, mut job_time) = (0usize, 0.0f64);
        for h in handles {
            let (e, t) = h.join().expect("client thread");
            evals += e;
            job_time += t;
        }
        let wall = start.elapsed().as_secs_f64();
        println!(
            "{:>8} {:>6} {:>8.2} {:>11.1} {:>10.1} {:>12.3}",
            clients,
            jobs_per_level,
            wall,
            evals as f64 / wall,
            jobs_per_level as f64 / wall * 60.0,
            job_time / jobs_per_level as f64
        );
    }
    if let Some(c) = child.as_mut() {
        let _ = c.kill();
        let _ = c.wait();
    }
    if let Some(d) = dir {
        let _ = std::fs::remove_dir_all(d);
    }
}
