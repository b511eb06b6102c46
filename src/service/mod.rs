//! The HTTP service: `raceline serve` and `raceline worker`. Teams submit a
//! track and a vehicle, workers run the optimiser off the async runtime,
//! evaluations are stored (in an embedded SQLite file, or in PostgreSQL
//! shared by many API nodes and worker processes) and streamed as
//! Server-Sent Events.
//!
//! - [`api`]: the axum router, one module per resource.
//! - [`job`]: a job's status and record.
//! - [`jobs`]: queue, workers, leases, cancellation, progress broadcast.
//! - [`store`]: jobs, evaluations and results in SQLite or PostgreSQL.
//! - [`worker`]: `raceline worker`, workers without HTTP.
//! - [`input`]: size-limited JSON bodies and field-naming validation.
//! - [`listener`]: the accept loop with its timeouts and connection cap.
//! - [`logging`]: the log, which drops (and counts) what it cannot write.
//! - [`error`]: the one HTTP error type.

pub mod api;
pub mod error;
pub mod input;
pub mod job;
pub mod jobs;
pub mod listener;
pub mod logging;
pub mod store;
pub mod worker;

pub use error::ApiError;
pub use job::JobStatus;
pub use jobs::{Engine, EngineError, Limits};
pub use store::{JobStore, StoreError};
pub use worker::WorkerArgs;

use clap::Args;
use std::io::Write;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Options of `raceline serve`.
#[derive(Args, Debug, Clone)]
pub struct ServeArgs {
    /// Address to listen on (port 0: any free port, printed at start).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// Worker threads running jobs (default: the number of cores; 0: this
    /// node only takes and serves jobs, `raceline worker` processes run them).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Jobs that may wait in the queue; more are refused with 429.
    #[arg(long, default_value_t = 64)]
    pub queue: usize,
    /// The job store: an SQLite file (created if missing), or a PostgreSQL
    /// URL `postgres://user@host/db` shared by a cluster.
    #[arg(long, env = "RACELINE_DB", default_value = "raceline.db")]
    pub db: String,
    /// Largest `initial + iterations` a job may ask for.
    #[arg(long, default_value_t = 1000)]
    pub max_evaluations: usize,
    /// Wall time after which a job is stopped and marked failed (s).
    #[arg(long, default_value_t = 600.0)]
    pub max_job_seconds: f64,
    /// Largest request body (bytes).
    #[arg(long, default_value_t = 1 << 20)]
    pub max_body_bytes: usize,
    /// Origin allowed by CORS (repeatable; `*` for any).
    #[arg(long = "cors-origin")]
    pub cors_origins: Vec<String>,
    /// Bearer token required for submitting, cancelling and laptime calls
    /// (default: the RACELINE_TOKEN environment variable; none: open).
    #[arg(long)]
    pub token: Option<String>,
    /// With a token: require it for reads too (all but /healthz).
    #[arg(long)]
    pub private: bool,
    /// On SIGTERM, time to let running jobs finish before they are
    /// interrupted (they resume at the next start) (s).
    #[arg(long, default_value_t = 10.0)]
    pub drain_seconds: f64,
    /// Interval of SSE keep-alive comments (s).
    #[arg(long, default_value_t = 15.0)]
    pub keep_alive_seconds: f64,
    /// Time a client has to send a request's headers, and the longest a
    /// kept-alive connection may sit idle (s).
    #[arg(long, default_value_t = 10.0)]
    pub header_timeout_seconds: f64,
    /// Time a client has to send a request's body (s).
    #[arg(long, default_value_t = 30.0)]
    pub body_timeout_seconds: f64,
    /// Open connections served in full (default: from the open-files limit,
    /// at most 1024); a few more get 503 and the probes, more are closed.
    #[arg(long)]
    pub max_connections: Option<usize>,
    /// How long a database write that fails (locked, disk full) is retried
    /// before the job fails or the request gets 503 (s).
    #[arg(long, default_value_t = 10.0)]
    pub db_retry_seconds: f64,
    /// On a shared store: how long a worker's claim on a job holds without
    /// a heartbeat; another worker takes over a job after it (s).
    #[arg(long, default_value_t = 10.0)]
    pub lease_seconds: f64,
}

/// Settings the handlers read.
#[derive(Clone, Debug)]
pub struct Config {
    /// Largest request body (bytes).
    pub max_body_bytes: usize,
    /// The bearer token, if any.
    pub token: Option<String>,
    /// Whether reads need the token too.
    pub private: bool,
    /// SSE keep-alive interval.
    pub keep_alive: Duration,
    /// CORS origins.
    pub cors_origins: Vec<String>,
    /// Time a request body may take to arrive.
    pub body_timeout: Duration,
}

/// Shared state of every handler.
pub struct AppState {
    /// The job engine.
    pub engine: Arc<Engine>,
    /// Settings.
    pub config: Config,
    /// Turns true when the server shuts down (live streams close).
    pub shutdown: tokio::sync::watch::Receiver<bool>,
    /// Process start.
    pub started: Instant,
    /// Bounds concurrent synchronous laptime computations.
    pub laptime_permits: tokio::sync::Semaphore,
    /// Bounds concurrent geometries and plots (one per core).
    pub render_permits: tokio::sync::Semaphore,
}

fn positive_secs(s: f64, flag: &str) -> Result<Duration, String> {
    if s.is_finite() && s > 0.0 {
        Ok(Duration::from_secs_f64(s))
    } else {
        Err(format!("{flag} must be a positive number of seconds"))
    }
}

/// Opens the store of `--db`, logging what its start-up check found.
fn open_store(db: &str, retry: Duration) -> Result<Arc<dyn JobStore>, String> {
    let store = store::open(db, retry).map_err(|e| e.to_string())?;
    let health = store.health();
    if health.quick_check == "ok" {
        tracing::info!(db = %store.describe(), "database check: ok");
    } else {
        tracing::error!(db = %store.describe(), problems = %health.quick_check,
            "database check (PRAGMA quick_check) found damage; /readyz answers 503");
    }
    Ok(store)
}

/// Runs the server until SIGTERM or Ctrl-C. It logs through `tracing`; the
/// `raceline` binary installs the subscriber that writes the logs.
pub fn serve(args: ServeArgs) -> Result<(), String> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the async runtime: {e}"))?
        .block_on(run(args))
}

async fn run(args: ServeArgs) -> Result<(), String> {
    let workers = args
        .workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if args.queue == 0 {
        return Err("--queue must be at least 1".into());
    }
    if args.max_evaluations == 0 {
        return Err("--max-evaluations must be at least 1".into());
    }
    positive_secs(args.max_job_seconds, "--max-job-seconds")?;
    let lease = positive_secs(args.lease_seconds, "--lease-seconds")?;
    let keep_alive = positive_secs(args.keep_alive_seconds, "--keep-alive-seconds")?;
    let drain = Duration::from_secs_f64(args.drain_seconds.clamp(0.0, 3600.0));
    let token = args
        .token
        .clone()
        .or_else(|| std::env::var("RACELINE_TOKEN").ok())
        .filter(|t| !t.is_empty());
    if args.private && token.is_none() {
        return Err("--private needs a token (--token or RACELINE_TOKEN)".into());
    }
    let header_timeout = positive_secs(args.header_timeout_seconds, "--header-timeout-seconds")?;
    let body_timeout = positive_secs(args.body_timeout_seconds, "--body-timeout-seconds")?;
    let db_retry = Duration::from_secs_f64(args.db_retry_seconds.clamp(0.0, 3600.0));
    let files = listener::open_files_limit();
    let max_connections = args
        .max_connections
        .unwrap_or_else(|| listener::ConnectionLimits::default_max_connections(files));
    if max_connections == 0 {
        return Err("--max-connections must be at least 1".into());
    }
    let limits = listener::ConnectionLimits {
        header_timeout,
        max_connections,
        shed_connections: (max_connections / 8).clamp(4, 64),
        max_request_line: api::MAX_URI_BYTES + 64,
    };
    if (limits.max_connections + limits.shed_connections + 32) as u64 > files {
        tracing::warn!(
            files,
            max_connections,
            "--max-connections is close to the open-files limit (ulimit -n)"
        );
    }
    // The stores block (PostgreSQL's client runs a runtime of its own): off
    // the async threads, as every store call.
    let db = args.db.clone();
    let store = tokio::task::spawn_blocking(move || open_store(&db, db_retry))
        .await
        .map_err(|e| e.to_string())??;
    let described = store.describe();
    let engine = Arc::new(Engine::new(
        store,
        args.queue,
        workers,
        Limits {
            max_evaluations: args.max_evaluations,
            max_job_seconds: args.max_job_seconds,
            lease,
        },
    ));
    let recovering = Arc::clone(&engine);
    let recovered = tokio::task::spawn_blocking(move || recovering.recover())
        .await
        .map_err(|e| e.to_string())?
        .map_err(|e| e.to_string())?;
    let mut worker_threads = engine.start_workers();
    worker_threads.push(engine.start_store_keeper());
    let (shutdown_tx, shutdown_rx) = tokio::sync::watch::channel(false);
    let state = Arc::new(AppState {
        engine: Arc::clone(&engine),
        config: Config {
            max_body_bytes: args.max_body_bytes,
            token,
            private: args.private,
            keep_alive,
            cors_origins: args.cors_origins.clone(),
            body_timeout,
        },
        shutdown: shutdown_rx,
        started: Instant::now(),
        laptime_permits: tokio::sync::Semaphore::new(workers.max(1)),
        render_permits: tokio::sync::Semaphore::new(
            std::thread::available_parallelism().map_or(1, |n| n.get()),
        ),
    });
    let app = api::router(Arc::clone(&state))?;
    let listener = tokio::net::TcpListener::bind(args.addr)
        .await
        .map_err(|e| format!("cannot listen on {}: {e}", args.addr))?;
    let local = listener.local_addr().map_err(|e| e.to_string())?;
    // The first line on stdout is the address, for scripts and tests.
    // Not println!: a closed standard output must not stop the server.
    let _ = writeln!(std::io::stdout(), "raceline listening on http://{local}");
    tracing::info!(%local, workers, queue = args.queue, db = %described, recovered,
        auth = state.config.token.is_some(), max_connections, "serving");

    let drain_engine = Arc::clone(&engine);
    let shutdown = async move {
        shutdown_signal().await;
        tracing::info!("shutting down: no new jobs, draining running ones");
        let _ = tokio::task::spawn_blocking(move || drain_engine.drain(drain)).await;
        let _ = shutdown_tx.send(true);
        // Keep the sender alive until streams have seen the change.
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    listener::serve(listener, app, limits, shutdown, Duration::from_secs(5)).await;
    engine.begin_shutdown();
    engine.interrupt_running();
    tokio::task::spawn_blocking(move || {
        for w in worker_threads {
            let _ = w.join();
        }
    })
    .await
    .map_err(|e| e.to_string())?;
    tracing::info!("stopped");
    Ok(())
}

/// Waits for SIGTERM or Ctrl-C.
pub(crate) async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}
