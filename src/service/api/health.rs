//! `GET /healthz` (liveness), `GET /readyz` (readiness: the database takes
//! writes), `GET /openapi.yaml` (the contract) and `GET /metrics`
//! (Prometheus text format).

use super::blocking;
use crate::service::error::ApiError;
use crate::service::job::JobStatus;
use crate::service::jobs::{Engine, LATENCY_BUCKETS_S};
use crate::service::logging;
use crate::service::store::StoreError;
use crate::service::AppState;
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use axum::Json;
use serde_json::{json, Value};
use std::fmt::Write;
use std::sync::atomic::Ordering;
use std::sync::Arc;

/// The state of the process and its database.
async fn health(st: &Arc<AppState>) -> Result<Value, ApiError> {
    let engine = Arc::clone(&st.engine);
    let queue_depth = blocking(move || {
        engine
            .store()
            .ping()
            .and_then(|()| engine.queue_depth())
            .map_err(|e| ApiError::Unavailable(format!("database unavailable: {e}")))
    })
    .await?;
    let db = st.engine.store().health();
    let log = logging::health();
    let status = if st.engine.is_stopping() {
        "stopping"
    } else if !db.writable || db.quick_check != "ok" || !log.writable {
        "degraded"
    } else {
        "ok"
    };
    Ok(json!({
        "status": status,
        "version": env!("CARGO_PKG_VERSION"),
        "uptime_s": st.started.elapsed().as_secs_f64(),
        "workers": st.engine.workers(),
        "running": st.engine.running(),
        "queue_depth": queue_depth,
        "database": {
            "writable": db.writable,
            "error": db.error,
            "quick_check": db.quick_check,
            "unstored_job_ends": st.engine.unstored_ends(),
        },
        "log": log_json(&log),
    }))
}

/// The log's part of a health answer.
pub(crate) fn log_json(log: &logging::LogHealth) -> Value {
    json!({"writable": log.writable, "dropped_lines": log.dropped_lines})
}

/// Liveness: the process answers and its database can be read; the body
/// says whether the database takes writes (`degraded` when not).
pub async fn healthz(State(st): State<Arc<AppState>>) -> Result<Json<Value>, ApiError> {
    health(&st).await.map(Json)
}

/// Readiness: 200 while the server takes jobs, 503 with `Retry-After` while
/// it shuts down or its database does not take writes (or failed its
/// start-up check).
pub async fn readyz(State(st): State<Arc<AppState>>) -> Result<Json<Value>, ApiError> {
    let v = health(&st).await?;
    let db = &v["database"];
    if st.engine.is_stopping() {
        return Err(ApiError::Unavailable("the server is shutting down".into()));
    }
    if db["writable"] != json!(true) {
        return Err(ApiError::Unavailable(format!(
            "the database does not take writes: {}",
            db["error"].as_str().unwrap_or("unknown error")
        )));
    }
    if db["quick_check"] != json!("ok") {
        return Err(ApiError::Unavailable(format!(
            "the database failed its start-up check (PRAGMA quick_check): {}",
            db["quick_check"].as_str().unwrap_or("")
        )));
    }
    Ok(Json(v))
}

/// The contract, `openapi.yaml`, as compiled into this binary.
pub async fn openapi() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "application/yaml")],
        include_str!("../../../openapi.yaml"),
    )
}

/// Counters and gauges in the Prometheus text exposition format.
pub async fn metrics(State(st): State<Arc<AppState>>) -> Result<impl IntoResponse, ApiError> {
    let engine = Arc::clone(&st.engine);
    let text = blocking(move || Ok(exposition(&engine)?)).await?;
    Ok(metrics_reply(text))
}

/// A `/metrics` answer.
pub(crate) fn metrics_reply(text: String) -> impl IntoResponse {
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        text,
    )
}

/// The metrics of `engine`'s process in the Prometheus text format: jobs by
/// status and the queue depth from the database (of every node), this
/// process's running jobs, worker threads, evaluations and their latency.
/// Blocking: it reads the store.
pub(crate) fn exposition(engine: &Engine) -> Result<String, StoreError> {
    let counts = engine.store().count_by_status()?;
    let queue_depth = counts
        .iter()
        .find(|(s, _)| *s == JobStatus::Queued)
        .map_or(0, |(_, n)| *n);
    let m = &engine.metrics;
    let log = logging::health();
    let mut out = String::new();
    let _ = writeln!(out, "# HELP raceline_jobs Jobs in the database by status.");
    let _ = writeln!(out, "# TYPE raceline_jobs gauge");
    for (status, n) in counts {
        let _ = writeln!(out, "raceline_jobs{{status=\"{}\"}} {n}", status.as_str());
    }
    let gauges = [
        (
            "raceline_queue_depth",
            "Jobs waiting for a worker (in the database, of every node).",
            queue_depth,
        ),
        (
            "raceline_jobs_running",
            "Jobs being run by this process.",
            engine.running() as u64,
        ),
        (
            "raceline_workers",
            "Worker threads of this process.",
            engine.workers() as u64,
        ),
        (
            "raceline_log_writable",
            "1 when the last log line was written, 0 when it failed.",
            u64::from(log.writable),
        ),
    ];
    for (name, help, v) in gauges {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} gauge\n{name} {v}");
    }
    let counters = [
        (
            "raceline_evaluations_total",
            "Candidate evaluations made by this process.",
            m.evaluations.load(Ordering::Relaxed),
        ),
        (
            "raceline_jobs_submitted_total",
            "Jobs accepted by this process.",
            m.jobs_submitted.load(Ordering::Relaxed),
        ),
        (
            "raceline_jobs_rejected_total",
            "Submissions refused because the queue was full.",
            m.jobs_rejected.load(Ordering::Relaxed),
        ),
        (
            "raceline_log_lines_dropped_total",
            "Log lines dropped: the log could not be written, or its queue was full.",
            log.dropped_lines,
        ),
    ];
    for (name, help, v) in counters {
        let _ = writeln!(
            out,
            "# HELP {name} {help}\n# TYPE {name} counter\n{name} {v}"
        );
    }
    let name = "raceline_evaluation_seconds";
    let _ = writeln!(out, "# HELP {name} Wall time of one candidate evaluation.");
    let _ = writeln!(out, "# TYPE {name} histogram");
    for (i, b) in LATENCY_BUCKETS_S.iter().enumerate() {
        let n = m.latency_buckets[i].load(Ordering::Relaxed);
        let _ = writeln!(out, "{name}_bucket{{le=\"{b}\"}} {n}");
    }
    let count = m.evaluations.load(Ordering::Relaxed);
    let _ = writeln!(out, "{name}_bucket{{le=\"+Inf\"}} {count}");
    let sum = m.latency_sum_us.load(Ordering::Relaxed) as f64 / 1e6;
    let _ = writeln!(out, "{name}_sum {sum}\n{name}_count {count}");
    Ok(out)
}
