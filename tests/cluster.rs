//! Black-box tests of a cluster: API nodes (`raceline serve --workers 0`)
//! and worker processes (`raceline worker`) on one real PostgreSQL (a
//! private server of this test binary, see `api_support/postgres.rs`).
//! Worker and node kills, stale workers, cancels and queue limits across
//! processes; results checked against the library's uninterrupted run.

mod api_support;

use api_support::*;
use raceline::vehicle::Vehicle;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

fn job_of(options: &Value) -> Value {
    json!({"track": "UCB", "vehicle": "f110", "options": options})
}

/// The sequence numbers of a stream's evaluation events, in order.
fn seqs(evs: &[SseEvent]) -> Vec<u64> {
    events_of(evs)
        .iter()
        .map(|e| e["seq"].as_u64().expect("seq"))
        .collect()
}

fn attempts(s: &Server, id: &str) -> u64 {
    get_json(s, &format!("/v1/jobs/{id}"), 200)["attempts"]
        .as_u64()
        .unwrap_or(0)
}

fn wait_attempts(s: &Server, id: &str, n: u64, timeout: Duration) {
    let deadline = Instant::now() + timeout;
    while attempts(s, id) < n {
        assert!(Instant::now() < deadline, "job {id} not claimed {n} times");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The last evaluation id a stream delivered.
fn last_id(evs: &[SseEvent]) -> Option<u64> {
    evs.iter()
        .filter(|e| e.event == "evaluation")
        .filter_map(|e| e.id.as_deref()?.parse().ok())
        .next_back()
}

/// Submits `body` to a cluster of one API node and one worker (1 s leases),
/// starts a second worker and kills the first with SIGKILL after `after`
/// evaluations, and waits for the job to end: `done`, taken over once.
/// Returns the cluster, the job id, the job, and a follower that connected
/// before the kill.
fn kill_the_worker_mid_job(
    body: &Value,
    after: u64,
) -> (
    Cluster,
    String,
    Value,
    std::thread::JoinHandle<Vec<SseEvent>>,
) {
    let mut cluster = Cluster::start(1, 1, &[], &["--lease-seconds", "1"]);
    let id = submit(&cluster.api[0], body);
    let follower = follow_in_background(&cluster.api[0], &id);
    wait_evaluations(&cluster.api[0], &id, after, Duration::from_secs(60));
    cluster.add_worker(&["--lease-seconds", "1"]);
    cluster.workers[0].kill();
    let job = wait_terminal(&cluster.api[0], &id, Duration::from_secs(180));
    assert_eq!(job["status"], "done", "{job}\n{}", cluster.logs());
    assert_eq!(job["attempts"], 2, "killed mid-job, taken over once");
    (cluster, id, job, follower)
}

#[test]
fn a_job_submitted_to_one_api_node_runs_on_a_worker_and_streams_on_the_other() {
    let cluster = Cluster::start(2, 2, &[], &[]);
    let (a, b) = (&cluster.api[0], &cluster.api[1]);
    let options = small_options(11);
    let id = submit(a, &job_of(&options));
    let evs = follow(b, &id, None);
    assert_eq!(seqs(&evs), (0..8).collect::<Vec<u64>>(), "{evs:?}");
    assert_eq!(evs.last().map(|e| e.event.as_str()), Some("done"));
    let job = get_json(a, &format!("/v1/jobs/{id}"), 200);
    assert_eq!(job["status"], "done", "{job}");
    assert_eq!(job["attempts"], 1);
    assert_same_result(&job, &library_result("UCB", Vehicle::f110(), &options));
    // Both nodes serve the same line.
    let line_a = get_json(a, &format!("/v1/jobs/{id}/raceline"), 200);
    let line_b = get_json(b, &format!("/v1/jobs/{id}/raceline"), 200);
    assert_eq!(line_a, line_b);
    // A reconnect after the end gets 204 on either node.
    let r = client()
        .get(b.at(&format!("/v1/jobs/{id}/events")))
        .header("Last-Event-ID", "8")
        .send()
        .expect("events");
    assert_eq!(r.status().as_u16(), 204);
    // An API node runs no jobs and says so.
    let health = get_json(a, "/healthz", 200);
    assert_eq!(health["workers"], 0);
    assert_eq!(health["status"], "ok", "{health}");
}

#[test]
fn a_killed_worker_loses_its_lease_and_another_ends_the_job_with_the_uninterrupted_result() {
    // EI proposals depend on every stored lap time through the GP fits:
    // the second worker must re-propose exactly what the first stored.
    let options = json!({"method": "bo", "acquisition": "ei", "initial": 5, "iterations": 60, "seed": 4, "fine_points": 200});
    let (cluster, id, job, follower) = kill_the_worker_mid_job(&job_of(&options), 15);
    let api = &cluster.api[0];
    assert!(cluster.workers[1].log().contains("resuming job"));
    assert_same_result(&job, &library_result("UCB", Vehicle::f110(), &options));
    // The follower, connected before the kill, saw every event exactly once.
    let followed = follower.join().expect("follower");
    assert_eq!(seqs(&followed), (0..65).collect::<Vec<u64>>());
    assert_eq!(followed.last().map(|e| e.event.as_str()), Some("done"));
    // What was stored before the kill was replayed, not recomputed.
    let replayed = events_of(&follow(api, &id, None));
    assert_eq!(replayed, events_of(&followed));
}

#[test]
fn a_stale_worker_that_comes_back_after_its_lease_writes_nothing_over_the_new_owner() {
    let mut cluster = Cluster::start(1, 1, &[], &["--lease-seconds", "1"]);
    let options = json!({"method": "bo", "acquisition": "random", "initial": 3, "iterations": 300, "seed": 5, "points": 2000, "fine_points": 2000});
    let id = submit(&cluster.api[0], &job_of(&options));
    wait_evaluations(&cluster.api[0], &id, 20, Duration::from_secs(60));
    cluster.workers[0].signal("STOP");
    cluster.add_worker(&["--lease-seconds", "1"]);
    wait_attempts(&cluster.api[0], &id, 2, Duration::from_secs(60));
    // The first worker wakes up believing it still runs the job.
    cluster.workers[0].signal("CONT");
    let api = &cluster.api[0];
    let job = wait_terminal(api, &id, Duration::from_secs(180));
    assert_eq!(job["status"], "done", "{job}\n{}", cluster.logs());
    assert_eq!(job["attempts"], 2);
    assert_same_result(&job, &library_result("UCB", Vehicle::f110(), &options));
    let evs = follow(api, &id, None);
    assert_eq!(seqs(&evs), (0..303).collect::<Vec<u64>>());
    let stale = cluster.workers[0].log();
    assert!(
        stale.contains("lost the lease") || stale.contains("taken over"),
        "the stale worker noticed: {stale}"
    );
}

#[test]
fn a_cancel_sent_to_one_api_node_stops_the_job_on_its_worker() {
    let cluster = Cluster::start(2, 1, &[], &[]);
    let (a, b) = (&cluster.api[0], &cluster.api[1]);
    let id = submit(a, &long_job(3));
    let follower = follow_in_background(a, &id);
    wait_evaluations(a, &id, 5, Duration::from_secs(60));
    let r = client()
        .delete(b.at(&format!("/v1/jobs/{id}")))
        .send()
        .expect("cancel");
    let (status, text) = checked("delete", &format!("/v1/jobs/{id}"), r);
    assert_eq!(status, 202, "{text}");
    let job = wait_terminal(a, &id, Duration::from_secs(30));
    assert_eq!(job["status"], "cancelled", "{job}");
    let evaluations = job["progress"]["evaluations"].as_u64().expect("count");
    assert!(evaluations < 903, "stopped early: {job}");
    let evs = follower.join().expect("follower");
    assert_eq!(evs.last().map(|e| e.event.as_str()), Some("cancelled"));
    assert_eq!(seqs(&evs), (0..evaluations).collect::<Vec<u64>>());
}

#[test]
fn a_client_of_a_killed_api_node_resumes_on_the_other_with_last_event_id() {
    use std::io::{BufRead, Read};
    let mut cluster = Cluster::start(2, 1, &[], &[]);
    let options = json!({"method": "bo", "acquisition": "random", "initial": 3, "iterations": 900, "seed": 8, "points": 2000, "fine_points": 2000});
    let id = submit(&cluster.api[0], &job_of(&options));
    let r = client()
        .get(cluster.api[0].at(&format!("/v1/jobs/{id}/events")))
        .send()
        .expect("events");
    assert_eq!(r.status().as_u16(), 200);
    // Read 30 whole evaluation events, then the node dies under the client.
    let mut stream = std::io::BufReader::new(r);
    let (mut text, mut seen) = (String::new(), 0);
    loop {
        let mut line = String::new();
        assert!(
            stream.read_line(&mut line).expect("stream") > 0,
            "ended early: {text}"
        );
        seen += usize::from(line == "event: evaluation\n");
        let blank = line == "\n";
        text.push_str(&line);
        if blank && seen >= 30 {
            break;
        }
    }
    cluster.api[0].kill();
    let _ = stream.read_to_string(&mut text);
    let before = read_sse(text.as_bytes());
    assert!(
        before.iter().all(|e| e.event == "evaluation"),
        "no final event from the killed node"
    );
    let last = last_id(&before);
    assert!(last.is_some_and(|l| l >= 29), "streamed before the kill");
    let rest = follow(&cluster.api[1], &id, last);
    let mut all = seqs(&before);
    all.extend(seqs(&rest));
    assert_eq!(
        all,
        (0..903).collect::<Vec<u64>>(),
        "nothing missed, nothing twice"
    );
    assert_eq!(rest.last().map(|e| e.event.as_str()), Some("done"));
    let job = get_json(&cluster.api[1], &format!("/v1/jobs/{id}"), 200);
    assert_same_result(&job, &library_result("UCB", Vehicle::f110(), &options));
}

#[test]
fn the_queue_limit_and_depth_hold_across_api_nodes_and_queued_jobs_wait_for_a_worker() {
    let mut cluster = Cluster::start(2, 0, &["--queue", "2"], &[]);
    let body = |seed| job_of(&small_options(seed));
    let first = submit(&cluster.api[0], &body(1));
    let second = submit(&cluster.api[1], &body(2));
    let r = client()
        .post(cluster.api[1].at("/v1/jobs"))
        .json(&body(3))
        .send()
        .expect("post");
    assert!(r.headers().get("retry-after").is_some());
    let (status, text) = checked("post", "/v1/jobs", r);
    assert_eq!(status, 429, "the other node's job counts: {text}");
    for node in &cluster.api {
        let r = client().get(node.at("/metrics")).send().expect("metrics");
        let text = r.text().expect("text");
        assert!(
            text.lines().any(|l| l == "raceline_queue_depth 2"),
            "{text}"
        );
    }
    // Without workers nothing runs; a worker that joins takes both.
    cluster.add_worker(&[]);
    for id in [&first, &second] {
        let job = wait_terminal(&cluster.api[0], id, Duration::from_secs(60));
        assert_eq!(job["status"], "done", "{job}");
    }
    let metrics = client()
        .get(cluster.api[1].at("/metrics"))
        .send()
        .expect("metrics")
        .text()
        .expect("text");
    assert!(
        metrics.contains("raceline_jobs{status=\"done\"} 2"),
        "{metrics}"
    );
}

#[test]
fn a_worker_refuses_an_sqlite_file_and_serve_refuses_a_bad_database_url() {
    let dir = temp_dir();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_raceline"))
        .args(["worker", "--db"])
        .arg(dir.join("x.db"))
        .output()
        .expect("run worker");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("postgres://"));
    let url = postgres::postgres().url("no_such_database");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_raceline"))
        .args(["serve", "--addr", "127.0.0.1:0", "--db", &url])
        .output()
        .expect("run serve");
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("no_such_database"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

mod store {
    //! The PostgreSQL store itself, under concurrent claims and stale writers.

    use super::api_support::postgres::postgres;
    use super::api_support::{library_result, small_options};
    use raceline::optimize::Evaluation;
    use raceline::service::job::{JobEnd, JobStatus, NewJob};
    use raceline::service::store::{JobStore, PgStore, StoreError};
    use raceline::vehicle::Vehicle;
    use std::collections::HashSet;
    use std::sync::{Arc, Mutex};
    use std::time::Duration;
    use uuid::Uuid;

    const LEASE: Duration = Duration::from_secs(30);

    fn store() -> PgStore {
        PgStore::open(&postgres().fresh_database(), Duration::from_secs(5)).expect("open")
    }

    /// A queued job of the small options, stored as the API stores one.
    fn insert(store: &PgStore) -> Uuid {
        let (id, request) = (Uuid::new_v4(), super::job_of(&small_options(1)).to_string());
        let job = NewJob {
            id,
            track: "UCB",
            vehicle: "F110",
            request: &request,
            total: 8,
        };
        store.insert_job(&job).expect("insert");
        id
    }

    /// Real evaluations (with their search state) of a small run.
    fn evaluations() -> Vec<Evaluation> {
        library_result("UCB", Vehicle::f110(), &small_options(1)).history
    }

    #[test]
    fn concurrent_claims_take_every_job_exactly_once() {
        let store = Arc::new(store());
        let jobs: HashSet<Uuid> = (0..40).map(|_| insert(&store)).collect();
        let claimed = Arc::new(Mutex::new(Vec::new()));
        let threads: Vec<_> = (0..6)
            .map(|t| {
                let (store, claimed) = (Arc::clone(&store), Arc::clone(&claimed));
                std::thread::spawn(move || {
                    while let Some(c) = store.claim_next(&format!("w{t}"), LEASE).expect("claim") {
                        claimed.lock().expect("lock").push(c);
                    }
                })
            })
            .collect();
        for t in threads {
            t.join().expect("thread");
        }
        let claimed = claimed.lock().expect("lock");
        assert_eq!(claimed.len(), 40, "each job once");
        assert_eq!(claimed.iter().map(|c| c.id).collect::<HashSet<_>>(), jobs);
        assert!(claimed.iter().all(|c| c.attempt == 1));
        assert_eq!(store.queue_depth().expect("depth"), 0);
    }

    #[test]
    fn an_expired_lease_is_taken_over_and_the_stale_attempt_writes_nothing() {
        let store = store();
        let id = insert(&store);
        let short = Duration::from_millis(300);
        let history = evaluations();
        let first = store.claim_next("a", short).expect("claim").expect("job");
        store
            .append_evaluation(&first, &history[0])
            .expect("append");
        // Within the lease nobody else gets it.
        assert_eq!(store.claim_next("b", LEASE).expect("claim"), None);
        std::thread::sleep(Duration::from_millis(600));
        let second = store
            .claim_next("b", LEASE)
            .expect("claim")
            .expect("taken over");
        assert_eq!((second.id, second.attempt), (id, 2));
        assert_eq!(
            store.append_evaluation(&first, &history[1]),
            Err(StoreError::LeaseLost { id, attempt: 1 })
        );
        assert!(matches!(
            store.heartbeat(&first, LEASE),
            Err(StoreError::LeaseLost { .. })
        ));
        let end = JobEnd {
            status: JobStatus::Done,
            result: Some("{}".into()),
            error: None,
            best_lap_time_s: None,
        };
        assert!(store.finish(id, 1, &end).is_err());
        let stored = store.evaluations_after(id, None, 100).expect("evaluations");
        assert_eq!(
            stored,
            history[..1],
            "read back as it was, search state included"
        );
        assert!(store.request_cancel(id).expect("cancel request"));
        assert!(
            store.heartbeat(&second, LEASE).expect("beat"),
            "the cancel reaches the owner"
        );
        store.finish(id, 2, &end).expect("the owner finishes");
        let row = store.job(id).expect("job").expect("row");
        assert_eq!(
            (row.status, row.attempts, row.evaluations),
            (JobStatus::Done, 2, 1)
        );
    }

    #[test]
    fn opening_a_migrated_database_again_changes_nothing() {
        let url = postgres().fresh_database();
        let first = PgStore::open(&url, Duration::from_secs(5)).expect("open");
        let id = insert(&first);
        let again = PgStore::open(&url, Duration::from_secs(5)).expect("reopen");
        assert_eq!(again.job(id).expect("job").map(|r| r.id), Some(id));
        let mut c = ::postgres::Client::connect(&url, ::postgres::NoTls).expect("connect");
        let versions: Vec<i64> = c
            .query(
                "SELECT version FROM schema_migrations ORDER BY version",
                &[],
            )
            .expect("versions")
            .iter()
            .map(|r| r.get(0))
            .collect();
        assert_eq!(versions, vec![1]);
    }
}

#[test]
fn a_comparison_whose_worker_is_killed_ends_on_another_with_the_librarys_report() {
    let body = json!({
        "track": "UCB", "vehicle": "f110",
        "options": {"trials": 2, "initial": 5, "iterations": 30, "seed": 21, "fine_points": 200},
        "arms": [{"options": {"acquisition": "ei"}}, {"options": {"acquisition": "random"}}],
    });
    // Killed in the second run (EI, seed 22).
    let (cluster, id, _, follower) = kill_the_worker_mid_job(&body, 50);
    let api = &cluster.api[0];
    let base = raceline::optimize::OptimizeOptions {
        method: raceline::optimize::Method::Bo,
        initial: 5,
        iterations: Some(30),
        seed: 21,
        fine_points: 200,
        ..Default::default()
    }
    // The server's margin: the F1TENTH car's width.
    .margin_for(&Vehicle::f110());
    let comparison = raceline::optimize::Comparison {
        trials: 2,
        arms: serde_json::from_value(body["arms"].clone()).expect("arms"),
    };
    let expected = raceline::optimize::run_comparison(
        &raceline::track::Track::builtin("UCB").expect("UCB"),
        &Vehicle::f110(),
        &base,
        &comparison,
        Some(1),
        &|_, _| {},
    )
    .expect("library comparison");
    let served = get_json(api, &format!("/v1/jobs/{id}/comparison"), 200);
    assert_eq!(
        without_wall_times(served),
        without_wall_times(serde_json::to_value(&expected).expect("report"))
    );
    // The follower, connected before the kill, saw every event exactly once.
    let followed = follower.join().expect("follower");
    assert_eq!(seqs(&followed), (0..140).collect::<Vec<u64>>());
}

/// The value of an unlabelled metric in a Prometheus text.
fn metric(text: &str, name: &str) -> u64 {
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
        .unwrap_or_else(|| panic!("no {name} in {text}"))
}

#[test]
fn each_worker_serves_metrics_of_its_own_and_the_queue_depth_of_the_database() {
    let mut cluster = Cluster::start(1, 0, &[], &[]);
    for _ in 0..2 {
        cluster.add_worker(&["--metrics-addr", "127.0.0.1:0"]);
    }
    let api = &cluster.api[0];
    let ids: Vec<String> = (0..3)
        .map(|k| submit(api, &job_of(&small_options(40 + k))))
        .collect();
    for id in &ids {
        let job = wait_terminal(api, id, Duration::from_secs(60));
        assert_eq!(job["status"], "done", "{job}");
    }
    let texts: Vec<String> = cluster
        .workers
        .iter()
        .map(|w| {
            let url = w
                .metrics
                .as_deref()
                .expect("a metrics URL on the first line");
            let r = client().get(url).send().expect("worker metrics");
            assert_eq!(r.status().as_u16(), 200);
            r.text().expect("text")
        })
        .collect();
    // Every evaluation was made by one worker or the other, none by the API node.
    let made: u64 = texts
        .iter()
        .map(|t| metric(t, "raceline_evaluations_total"))
        .sum();
    assert_eq!(made, 3 * 8, "{texts:?}");
    let node = client()
        .get(api.at("/metrics"))
        .send()
        .expect("metrics")
        .text()
        .expect("text");
    assert_eq!(metric(&node, "raceline_evaluations_total"), 0);
    for t in &texts {
        assert_eq!(metric(t, "raceline_workers"), 1);
        assert_eq!(metric(t, "raceline_jobs_running"), 0);
        assert_eq!(metric(t, "raceline_queue_depth"), 0);
        assert!(t.contains("raceline_jobs{status=\"done\"} 3"), "{t}");
        assert_eq!(
            metric(t, "raceline_evaluation_seconds_count"),
            metric(t, "raceline_evaluations_total")
        );
    }
    // Both workers busy with a long job each, a third job waits: every
    // worker reads the queue depth from the database and its own running job.
    let long: Vec<String> = (0..2).map(|k| submit(api, &long_job(60 + k))).collect();
    for id in &long {
        wait_evaluations(api, id, 1, Duration::from_secs(30));
    }
    let queued = submit(api, &job_of(&small_options(50)));
    for w in &cluster.workers {
        let url = w.metrics.as_deref().expect("url");
        let text = client()
            .get(url)
            .send()
            .expect("metrics")
            .text()
            .expect("text");
        assert_eq!(metric(&text, "raceline_queue_depth"), 1, "{text}");
        assert_eq!(metric(&text, "raceline_jobs_running"), 1, "{text}");
    }
    for id in &long {
        let r = client()
            .delete(api.at(&format!("/v1/jobs/{id}")))
            .send()
            .expect("cancel");
        assert_eq!(r.status().as_u16(), 202);
    }
    let job = wait_terminal(api, &queued, Duration::from_secs(60));
    assert_eq!(job["status"], "done");
    let url = cluster.workers[0].metrics.clone().expect("url");
    let health: Value = client()
        .get(url.replace("/metrics", "/healthz"))
        .send()
        .expect("healthz")
        .json()
        .expect("json");
    assert_eq!(health["status"], "ok");
    assert_eq!(health["workers"], 1);
}
