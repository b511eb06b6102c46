//! `raceline worker`: worker threads on a shared store, without HTTP. Any
//! number of worker processes and API nodes (`raceline serve --workers 0`)
//! share one PostgreSQL database.

use super::api::health::{exposition, metrics_reply};
use super::jobs::{Engine, Limits};
use super::{open_store, positive_secs};
use clap::Args;
use std::io::Write;
use std::sync::Arc;
use std::time::Duration;

/// Options of `raceline worker`.
#[derive(Args, Debug, Clone)]
pub struct WorkerArgs {
    /// The shared job store, `postgres://user@host/db`.
    #[arg(long, env = "RACELINE_DB")]
    pub db: String,
    /// Worker threads running jobs (default: the number of cores).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Wall time after which a job is stopped and marked failed (s).
    #[arg(long, default_value_t = 600.0)]
    pub max_job_seconds: f64,
    /// How long a claim on a job holds without a heartbeat; another worker
    /// takes over a job after it (s).
    #[arg(long, default_value_t = 10.0)]
    pub lease_seconds: f64,
    /// On SIGTERM, time to let running jobs finish before they are
    /// interrupted (they go back to the queue) (s).
    #[arg(long, default_value_t = 10.0)]
    pub drain_seconds: f64,
    /// How long a database call that cannot reach the database is retried (s).
    #[arg(long, default_value_t = 10.0)]
    pub db_retry_seconds: f64,
    /// Serve this worker's own metrics (`GET /metrics`, Prometheus text:
    /// its evaluations and their latency, running jobs, worker threads, and
    /// the queue depth from the database) and `GET /healthz` on this
    /// address, e.g. `0.0.0.0:9100` (port 0: any free port; default: none).
    #[arg(long)]
    pub metrics_addr: Option<std::net::SocketAddr>,
}

/// Runs workers on the shared store until SIGTERM or Ctrl-C.
pub fn work(args: WorkerArgs) -> Result<(), String> {
    let workers = args
        .workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if workers == 0 {
        return Err("--workers must be at least 1".into());
    }
    let max_job_seconds = positive_secs(args.max_job_seconds, "--max-job-seconds")?;
    let lease = positive_secs(args.lease_seconds, "--lease-seconds")?;
    let drain = Duration::from_secs_f64(args.drain_seconds.clamp(0.0, 3600.0));
    let retry = Duration::from_secs_f64(args.db_retry_seconds.clamp(0.0, 3600.0));
    let store = open_store(&args.db, retry)?;
    if !store.is_shared() {
        return Err(
            "raceline worker needs a shared store, --db postgres://user@host/db \
             (an SQLite file belongs to the one `raceline serve` that opens it)"
                .into(),
        );
    }
    let described = store.describe();
    let engine = Arc::new(Engine::new(
        store,
        1,
        workers,
        Limits {
            max_evaluations: usize::MAX,
            max_job_seconds: max_job_seconds.as_secs_f64(),
            lease,
        },
    ));
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the signal handler: {e}"))?;
    let metrics = match args.metrics_addr {
        None => None,
        Some(addr) => {
            let listener = runtime
                .block_on(tokio::net::TcpListener::bind(addr))
                .map_err(|e| format!("--metrics-addr {addr}: cannot listen: {e}"))?;
            let bound = listener
                .local_addr()
                .map_err(|e| format!("--metrics-addr {addr}: {e}"))?;
            Some((listener, bound))
        }
    };
    let mut threads = engine.start_workers();
    threads.push(engine.start_store_keeper());
    // The first line on stdout says the workers run (and where their
    // metrics are), for scripts and tests.
    // (Not println!: a closed standard output must not stop the workers.)
    let mut out = std::io::stdout();
    let _ = match &metrics {
        Some((_, bound)) => writeln!(
            out,
            "raceline worker running {workers} workers on {described}; metrics at http://{bound}/metrics"
        ),
        None => writeln!(out, "raceline worker running {workers} workers on {described}"),
    };
    let _ = out.flush();
    tracing::info!(workers, db = %described, "working");
    runtime.block_on(async {
        match metrics {
            None => super::shutdown_signal().await,
            Some((listener, _)) => {
                let served = axum::serve(listener, metrics_router(Arc::clone(&engine)))
                    .with_graceful_shutdown(super::shutdown_signal())
                    .await;
                if let Err(e) = served {
                    tracing::error!(error = %e, "the metrics server failed");
                }
            }
        }
    });
    tracing::info!("shutting down: no new jobs, draining running ones");
    engine.drain(drain);
    for t in threads {
        let _ = t.join();
    }
    tracing::info!("stopped");
    Ok(())
}

/// `GET /metrics` and `GET /healthz` of a worker process.
fn metrics_router(engine: Arc<Engine>) -> axum::Router {
    use axum::extract::State;
    use axum::http::StatusCode;
    use axum::response::IntoResponse;
    async fn metrics(State(engine): State<Arc<Engine>>) -> axum::response::Response {
        match tokio::task::spawn_blocking(move || exposition(&engine)).await {
            Ok(Ok(text)) => metrics_reply(text).into_response(),
            Ok(Err(e)) => (
                StatusCode::SERVICE_UNAVAILABLE,
                format!("database unavailable: {e}\n"),
            )
                .into_response(),
            Err(e) => (StatusCode::INTERNAL_SERVER_ERROR, format!("{e}\n")).into_response(),
        }
    }
    /// 200 `ok` while the database answers (one try, no retries) and
    /// takes writes and the log can be written, 200 `degraded` when it
    /// answers but does not take writes or the log fails, 503 when it does
    /// not answer.
    async fn healthz(State(engine): State<Arc<Engine>>) -> axum::response::Response {
        let pinging = Arc::clone(&engine);
        let reached = tokio::task::spawn_blocking(move || pinging.store().ping())
            .await
            .unwrap_or_else(|e| Err(super::StoreError::Database(e.to_string())));
        let log = super::logging::health();
        let db = engine.store().health();
        let (code, status) = match &reached {
            Err(_) => (StatusCode::SERVICE_UNAVAILABLE, "unavailable"),
            Ok(()) if !db.writable || !log.writable => (StatusCode::OK, "degraded"),
            Ok(()) => (StatusCode::OK, "ok"),
        };
        let body = serde_json::json!({
            "status": status,
            "workers": engine.workers(),
            "running": engine.running(),
            "database": {
                "reachable": reached.is_ok(),
                "writable": db.writable && reached.is_ok(),
                "error": reached.err().map(|e| e.to_string()).or(db.error),
            },
            "log": super::api::health::log_json(&log),
        });
        (code, axum::Json(body)).into_response()
    }
    axum::Router::new()
        .route("/metrics", axum::routing::get(metrics))
        .route("/healthz", axum::routing::get(healthz))
        .with_state(engine)
}
