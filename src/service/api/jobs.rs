//! `/v1/jobs`: submit, list, poll, cancel, follow the events, fetch the line.

use super::{blocking, job_id, rfc3339};
use crate::optimize::{CsvExport, CsvLayout, RacingLine, TrialsReport, MIN_STEP_M};
use crate::service::error::ApiError;
use crate::service::input::JsonBody;
use crate::service::job::JobSpec;
use crate::service::job::{JobRow, JobStatus};
use crate::service::jobs::Signal;
use crate::service::AppState;
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::{json, Value};
use std::collections::HashMap;
use std::convert::Infallible;
use std::sync::Arc;
use tokio::sync::{broadcast, mpsc};
use tokio_stream::wrappers::ReceiverStream;
use uuid::Uuid;

fn links(id: Uuid) -> Value {
    json!({
        "self": format!("/v1/jobs/{id}"),
        "events": format!("/v1/jobs/{id}/events"),
        "raceline": format!("/v1/jobs/{id}/raceline"),
    })
}

/// The JSON of a job; `detail` adds the options and the result summary.
fn job_json(row: &JobRow, detail: Option<Option<Value>>) -> Value {
    let end = row.finished_at;
    let mut v = json!({
        "id": row.id,
        "status": row.status.as_str(),
        "track": row.track,
        "vehicle": row.vehicle,
        "progress": {
            "evaluations": row.evaluations,
            "total": row.total,
            "best_lap_time_s": row.best_lap_time_s,
        },
        "timings": {
            "created_at": rfc3339(row.created_at),
            "started_at": row.started_at.map(rfc3339),
            "finished_at": end.map(rfc3339),
            "queued_s": row.started_at.map(|s| (s - row.created_at).max(0.0)),
            "run_s": row.started_at.map(|s| (end.unwrap_or_else(crate::service::store::now_unix) - s).max(0.0)),
        },
        "attempts": row.attempts,
        "error": row.error_code.as_ref().map(|c| json!({
            "code": c,
            "message": row.error_message.clone().unwrap_or_default(),
        })),
        "links": links(row.id),
    });
    let request = serde_json::from_str::<Value>(&row.request).unwrap_or(Value::Null);
    v["summary"] = summary(&request);
    if let Some(result) = detail {
        v["options"] = request.get("options").cloned().unwrap_or(Value::Null);
        if let Some(c) = request.get("comparison").filter(|c| !c.is_null()) {
            v["comparison"] = c.clone();
            v["links"]["comparison"] = json!(format!("/v1/jobs/{}/comparison", row.id));
            v["links"]["arms"] = json!(format!("/v1/jobs/{}/arms", row.id));
        }
        v["result"] = result.unwrap_or(Value::Null);
    }
    v
}

/// What tells a job from its neighbours in a list: its method (and
/// acquisition), margin, and for a comparison its arms and trials.
fn summary(request: &Value) -> Value {
    let o = &request["options"];
    let c = &request["comparison"];
    let arms = c["arms"].as_array().map(|arms| {
        arms.iter()
            .filter_map(|a| serde_json::from_value::<crate::optimize::Arm>(a.clone()).ok())
            .map(|a| a.label())
            .collect::<Vec<_>>()
    });
    json!({
        "method": o["method"],
        "acquisition": o["acquisition"],
        "margin_m": o["margin_m"],
        "arms": arms,
        "trials": c["trials"],
    })
}

/// The result without the bulky parts served elsewhere (history: the events;
/// raceline: its own route).
fn result_summary(text: &str) -> Result<Value, ApiError> {
    let mut r: Value = serde_json::from_str(text).map_err(ApiError::internal)?;
    if let Some(obj) = r.as_object_mut() {
        obj.remove("history");
        obj.remove("raceline");
        // A comparison's per-arm runs are served under `/arms`.
        obj.remove("arm_results");
    }
    Ok(r)
}

/// `POST /v1/jobs`.
pub async fn submit(
    State(st): State<Arc<AppState>>,
    JsonBody(body): JsonBody,
) -> Result<Response, ApiError> {
    let engine = Arc::clone(&st.engine);
    let id = blocking(move || {
        let spec = JobSpec::from_body(body, engine.limits.max_evaluations)?;
        Ok(engine.submit(&spec)?)
    })
    .await?;
    let location = format!("/v1/jobs/{id}");
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, location)],
        Json(json!({"id": id, "status": "queued", "links": links(id)})),
    )
        .into_response())
}

/// `GET /v1/jobs/{id}`.
pub async fn get(
    State(st): State<Arc<AppState>>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let id = job_id(&id)?;
    let engine = Arc::clone(&st.engine);
    blocking(move || {
        let row = engine.job_found(id)?;
        let result = if row.has_result {
            match engine.result(id)? {
                Some(text) => Some(result_summary(&text)?),
                None => None,
            }
        } else {
            None
        };
        Ok(Json(job_json(&row, Some(result))))
    })
    .await
}

/// `DELETE /v1/jobs/{id}`: 202 with the job; it is `cancelled` at once when it
/// was queued, and within one evaluation when it was running.
pub async fn cancel(
    State(st): State<Arc<AppState>>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let id = job_id(&id)?;
    let engine = Arc::clone(&st.engine);
    blocking(move || {
        engine.cancel(id)?;
        let row = engine.job_found(id)?;
        Ok((StatusCode::ACCEPTED, Json(job_json(&row, None))).into_response())
    })
    .await
}

fn bad_param(field: &str, message: impl Into<String>) -> ApiError {
    ApiError::BadRequest {
        field: field.into(),
        message: message.into(),
    }
}

/// `GET /v1/jobs?status=&limit=&offset=`: newest first.
pub async fn list(
    State(st): State<Arc<AppState>>,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Json<Value>, ApiError> {
    if let Some(k) = q
        .keys()
        .find(|k| !["status", "limit", "offset"].contains(&k.as_str()))
    {
        return Err(bad_param(
            k,
            format!("unknown query parameter `{k}` (status, limit, offset)"),
        ));
    }
    let status = match q.get("status") {
        None => None,
        Some(s) => Some(JobStatus::parse(s).ok_or_else(|| {
            bad_param(
                "status",
                "must be one of queued, running, done, failed, cancelled",
            )
        })?),
    };
    let number = |name: &str, default: u64, min: u64, max: u64| -> Result<u64, ApiError> {
        match q.get(name) {
            None => Ok(default),
            Some(s) => s
                .parse::<u64>()
                .ok()
                .filter(|n| (min..=max).contains(n))
                .ok_or_else(|| bad_param(name, format!("must be an integer from {min} to {max}"))),
        }
    };
    let limit = number("limit", 20, 1, 100)?;
    let offset = number("offset", 0, 0, i64::MAX as u64 / 2)?;
    let engine = Arc::clone(&st.engine);
    let (rows, total) = blocking(move || Ok(engine.list(status, limit, offset)?)).await?;
    let next = (offset + (rows.len() as u64) < total).then(|| {
        let mut url = format!("/v1/jobs?limit={limit}&offset={}", offset + limit);
        if let Some(s) = status {
            url.push_str(&format!("&status={}", s.as_str()));
        }
        url
    });
    Ok(Json(json!({
        "jobs": rows.iter().map(|r| job_json(r, None)).collect::<Vec<_>>(),
        "total": total,
        "limit": limit,
        "offset": offset,
        "next": next,
    })))
}

/// Whether a reply is asked for as CSV: `?format=csv` or `Accept: text/csv`
/// (the query wins).
fn wants_csv(q: &HashMap<String, String>, headers: &HeaderMap) -> Result<bool, ApiError> {
    match q.get("format").map(String::as_str) {
        Some("csv") => Ok(true),
        Some("json") => Ok(false),
        Some(_) => Err(bad_param("format", "must be `json` or `csv`")),
        None => Ok(headers
            .get(header::ACCEPT)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .contains("text/csv")),
    }
}

/// How a racing line is asked for: as JSON (`layout` None), or as CSV by
/// `?format=csv` (or `tum`, the same), `?format=f1tenth` or `Accept:
/// text/csv`; `?step=M` resamples it at a fixed arc-length step (m), either
/// way; `?active_limit=true` adds the limit column to TUM's (the JSON
/// always has it).
fn line_export(
    q: &HashMap<String, String>,
    headers: &HeaderMap,
) -> Result<(Option<CsvLayout>, CsvExport), ApiError> {
    let layout = match q.get("format").map(String::as_str) {
        Some("json") => None,
        Some(f) => Some(f.parse::<CsvLayout>().map_err(|_| {
            bad_param(
                "format",
                "must be `json`, `csv` (= `tum`), `tum` or `f1tenth`",
            )
        })?),
        None => wants_csv(q, headers)?.then_some(CsvLayout::Tum),
    };
    let step_m = match q.get("step") {
        None => None,
        Some(v) => match v.parse::<f64>() {
            Ok(m) if m.is_finite() && m >= MIN_STEP_M => Some(m),
            _ => {
                return Err(bad_param(
                    "step",
                    format!("must be a number of metres of at least {MIN_STEP_M}"),
                ))
            }
        },
    };
    let active_limit = match q.get("active_limit").map(String::as_str) {
        None | Some("false") => false,
        Some("true") => true,
        Some(_) => return Err(bad_param("active_limit", "must be `true` or `false`")),
    };
    if active_limit && layout == Some(CsvLayout::F1tenth) {
        return Err(bad_param(
            "active_limit",
            "is a column of the `tum` layout, not of `f1tenth`",
        ));
    }
    Ok((
        layout,
        CsvExport {
            layout: layout.unwrap_or_default(),
            step_m,
            active_limit,
        },
    ))
}

/// The stored result of `row`'s job, parsed; 409 while it has none.
fn stored_result(st: &AppState, row: &JobRow, what: &str) -> Result<Value, ApiError> {
    let id = row.id;
    let Some(text) = st.engine.result(id)? else {
        return Err(ApiError::Conflict(if row.status.is_terminal() {
            format!("job {id} ended ({}) without {what}", row.status.as_str())
        } else {
            format!(
                "job {id} is {}; {what} is ready when it is done",
                row.status.as_str()
            )
        }));
    };
    serde_json::from_str(&text).map_err(ApiError::internal)
}

/// A comparison job's result and its arms' names (from its report); 404
/// for a job of one run.
fn comparison_result(st: &AppState, id: Uuid) -> Result<(Value, Vec<String>), ApiError> {
    let row = st.engine.job_found(id)?;
    let request: Value = serde_json::from_str(&row.request).map_err(ApiError::internal)?;
    if request.get("comparison").is_none_or(Value::is_null) {
        return Err(ApiError::NotFound(format!(
            "job {id} is a single run, not a comparison (submit one with `options.trials`)"
        )));
    }
    let v = stored_result(st, &row, "the comparison")?;
    let names = v["comparison"]["bands"]
        .as_array()
        .map(|bands| {
            bands
                .iter()
                .filter_map(|b| b["arm"].as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default();
    Ok((v, names))
}

/// A racing line as JSON, or as CSV named after `name`, at `export`'s step.
fn line_reply(
    line: Value,
    (layout, export): (Option<CsvLayout>, CsvExport),
    name: &str,
) -> Result<Response, ApiError> {
    if layout.is_none() && export.step_m.is_none() {
        return Ok(Json(line).into_response());
    }
    let line: RacingLine = serde_json::from_value(line).map_err(ApiError::internal)?;
    if layout.is_none() {
        let stepped = line.resampled(export.step_m.unwrap_or_default());
        return Ok(Json(stepped).into_response());
    }
    Ok(csv_reply(line.to_csv_with(&export), name))
}

/// A CSV download named `name`.csv.
fn csv_reply(text: String, name: &str) -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{name}.csv\""),
            ),
        ],
        text,
    )
        .into_response()
}

/// `GET /v1/jobs/{id}/raceline`: JSON, or CSV with `Accept: text/csv` or
/// `?format=csv`; of a comparison, the best line over all arms and seeds.
pub async fn raceline(
    State(st): State<Arc<AppState>>,
    Path(id): Path<String>,
    Query(q): Query<HashMap<String, String>>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let id = job_id(&id)?;
    let csv = line_export(&q, &headers)?;
    let line = blocking(move || {
        let row = st.engine.job_found(id)?;
        let mut r = stored_result(&st, &row, "the racing line")?;
        Ok(r["raceline"].take())
    })
    .await?;
    line_reply(line, csv, &format!("raceline-{id}"))
}

/// `GET /v1/jobs/{id}/comparison`: a comparison job's report (per arm the
/// mean best lap against evaluations with its 95 % band, the runs, the best
/// seed), or with `?format=csv` / `Accept: text/csv` its table, one row per arm.
pub async fn comparison(
    State(st): State<Arc<AppState>>,
    Path(id): Path<String>,
    Query(q): Query<HashMap<String, String>>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let id = job_id(&id)?;
    let csv = wants_csv(&q, &headers)?;
    let mut report = blocking(move || {
        let (mut v, _) = comparison_result(&st, id)?;
        Ok(v["comparison"].take())
    })
    .await?;
    if !csv {
        report["links"] = json!({
            "job": format!("/v1/jobs/{id}"),
            "arms": format!("/v1/jobs/{id}/arms"),
            "convergence": format!("/v1/jobs/{id}/plots/convergence.svg"),
        });
        return Ok(Json(report).into_response());
    }
    let report: TrialsReport = serde_json::from_value(report).map_err(ApiError::internal)?;
    Ok(csv_reply(report.to_csv(), &format!("comparison-{id}")))
}

/// `GET /v1/jobs/{id}/arms`: a comparison job's arms, each with its best run
/// (seed, lap times, edge distance) and the link to its line.
pub async fn arms(
    State(st): State<Arc<AppState>>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let id = job_id(&id)?;
    blocking(move || {
        let (v, names) = comparison_result(&st, id)?;
        let arms: Vec<Value> = names
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let band = &v["comparison"]["bands"][i];
                let best = &v["arm_results"][i];
                json!({
                    "name": name,
                    "options": band["options"],
                    "trials": band["runs"].as_array().map_or(0, Vec::len),
                    "final_mean_s": band["final_mean_s"],
                    "final_ci95_s": band["final_ci95_s"],
                    "best": {
                        "seed": band["best_seed"],
                        "lap_time_s": best["lap_time_s"],
                        "lap_time_fine_s": best["lap_time_fine_s"],
                        "min_edge_distance_m": best["containment"]["min_edge_distance_m"],
                    },
                    "links": {"raceline": format!("/v1/jobs/{id}/arms/{name}/raceline")},
                })
            })
            .collect();
        Ok(Json(json!({"id": id, "arms": arms})))
    })
    .await
}

/// `GET /v1/jobs/{id}/arms/{arm}/raceline`: the best line of one arm over
/// its seeds, as `/raceline` serves a job's.
pub async fn arm_raceline(
    State(st): State<Arc<AppState>>,
    Path((id, arm)): Path<(String, String)>,
    Query(q): Query<HashMap<String, String>>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let id = job_id(&id)?;
    let csv = line_export(&q, &headers)?;
    let name = arm.clone();
    let line = blocking(move || {
        let (mut v, names) = comparison_result(&st, id)?;
        let i = names.iter().position(|n| *n == arm).ok_or_else(|| {
            ApiError::NotFound(format!(
                "job {id} has no arm `{arm}` (arms: {})",
                names.join(", ")
            ))
        })?;
        Ok(v["arm_results"][i]["raceline"].take())
    })
    .await?;
    line_reply(line, csv, &format!("raceline-{id}-{name}"))
}

type SseTx = mpsc::Sender<Result<Event, Infallible>>;

/// How long an EventSource waits before it reconnects (sent as `retry:`).
const RECONNECT_DELAY: std::time::Duration = std::time::Duration::from_secs(3);

/// The id of a job's final event: one past its last evaluation's.
fn final_event_id(row: &JobRow) -> u64 {
    row.evaluations
}

/// `GET /v1/jobs/{id}/events`: the stored events, then the live ones, then a
/// final `done`, `failed` or `cancelled` event; `Last-Event-ID` resumes. A
/// reconnect after the final event gets 204, which ends EventSource's
/// reconnecting.
pub async fn events(
    State(st): State<Arc<AppState>>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let id = job_id(&id)?;
    let last = match headers.get("last-event-id") {
        None => None,
        Some(v) => Some(
            v.to_str()
                .ok()
                .and_then(|s| s.trim().parse::<u64>().ok())
                .filter(|&n| i64::try_from(n).is_ok())
                .ok_or_else(|| bad_param("Last-Event-ID", "must be an event id (an integer)"))?,
        ),
    };
    // Subscribe before reading the history, so that nothing falls between.
    let live = st.engine.subscribe(id);
    let engine = Arc::clone(&st.engine);
    let row = blocking(move || Ok(engine.job_found(id)?)).await?;
    if row.status.is_terminal() && last.is_some_and(|l| l >= final_event_id(&row)) {
        return Ok(StatusCode::NO_CONTENT.into_response());
    }
    let (tx, rx) = mpsc::channel(64);
    // The reconnection delay goes first, before any history.
    let _ = tx.send(Ok(Event::default().retry(RECONNECT_DELAY))).await;
    tokio::spawn(stream_job(Arc::clone(&st), id, last, live, tx));
    Ok(Sse::new(ReceiverStream::new(rx))
        .keep_alive(KeepAlive::new().interval(st.config.keep_alive))
        .into_response())
}

/// Stored evaluations sent per read of the store.
const EVENT_BATCH: u64 = 500;

/// How often a follower without a live subscription (the job runs on
/// another node, or has not started) reads the store for new evaluations.
const FOLLOW_POLL: std::time::Duration = std::time::Duration::from_millis(100);

/// Sends stored events after `last`; returns the new last id, or None when
/// the client is gone.
async fn catch_up(
    st: &Arc<AppState>,
    id: Uuid,
    mut last: Option<u64>,
    tx: &SseTx,
) -> Option<Option<u64>> {
    loop {
        let engine = Arc::clone(&st.engine);
        let batch = blocking(move || Ok(engine.events_after(id, last, EVENT_BATCH)?))
            .await
            .ok()?;
        let n = batch.len() as u64;
        for (seq, data) in batch {
            let ev = Event::default()
                .id(seq.to_string())
                .event("evaluation")
                .data(data);
            tx.send(Ok(ev)).await.ok()?;
            last = Some(seq);
        }
        if n < EVENT_BATCH {
            return Some(last);
        }
    }
}

async fn stream_job(
    st: Arc<AppState>,
    id: Uuid,
    last: Option<u64>,
    live: Option<broadcast::Receiver<Signal>>,
    tx: SseTx,
) {
    let mut shutdown = st.shutdown.clone();
    let Some(mut last) = catch_up(&st, id, last, &tx).await else {
        return;
    };
    let followed_live = live.is_some();
    if let Some(mut rx) = live {
        loop {
            tokio::select! {
                _ = tx.closed() => return,
                _ = shutdown.changed() => return,
                msg = rx.recv() => match msg {
                    Ok(Signal::Event { seq, data }) => {
                        if last.is_none_or(|l| seq > l) {
                            let ev = Event::default().id(seq.to_string()).event("evaluation").data(&*data);
                            if tx.send(Ok(ev)).await.is_err() {
                                return;
                            }
                            last = Some(seq);
                        }
                    }
                    Ok(Signal::End(_)) | Err(broadcast::error::RecvError::Closed) => break,
                    Err(broadcast::error::RecvError::Lagged(_)) => {
                        match catch_up(&st, id, last, &tx).await {
                            Some(l) => last = l,
                            None => return,
                        }
                    }
                }
            }
        }
    }
    // Without a live subscription the store is followed: the job runs on
    // another node's worker (a shared store), or has not started yet.
    let row = loop {
        let engine = Arc::clone(&st.engine);
        let Ok(Some(row)) = blocking(move || Ok(engine.job(id)?)).await else {
            return;
        };
        // Read after the status: every evaluation of an ended job is in.
        match catch_up(&st, id, last, &tx).await {
            Some(l) => last = l,
            None => return,
        }
        if row.status.is_terminal() {
            break row;
        }
        if followed_live {
            // Interrupted by a shutdown: the client reconnects with Last-Event-ID.
            return;
        }
        tokio::select! {
            _ = tx.closed() => return,
            _ = shutdown.changed() => return,
            _ = tokio::time::sleep(FOLLOW_POLL) => {}
        }
    };
    let data = json!({
        "status": row.status.as_str(),
        "evaluations": row.evaluations,
        "best_lap_time_s": row.best_lap_time_s,
        "error": row.error_code.as_ref().map(|c| json!({
            "code": c,
            "message": row.error_message.clone().unwrap_or_default(),
        })),
        "links": links(id),
    });
    let _ = tx
        .send(Ok(Event::default()
            .id(final_event_id(&row).to_string())
            .event(row.status.as_str())
            .data(data.to_string())))
        .await;
}

/// The query of a `.csv` route: CSV, whatever the `Accept` header says (a
/// line's `format=f1tenth`, `step` and `active_limit` kept).
fn as_csv(Query(mut q): Query<HashMap<String, String>>) -> Query<HashMap<String, String>> {
    if q.get("format").is_none_or(|f| f == "json") {
        q.insert("format".to_string(), "csv".to_string());
    }
    Query(q)
}

/// `GET /v1/jobs/{id}/raceline.csv`: the racing line as CSV, as
/// `?format=csv`; an operation of one media type, which clients generated
/// from the contract read (they parse an operation's first type).
pub async fn raceline_csv(
    st: State<Arc<AppState>>,
    id: Path<String>,
    q: Query<HashMap<String, String>>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    raceline(st, id, as_csv(q), headers).await
}

/// `GET /v1/jobs/{id}/comparison.csv`: a comparison's table, as `?format=csv`.
pub async fn comparison_csv(
    st: State<Arc<AppState>>,
    id: Path<String>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    comparison(st, id, as_csv(Query(HashMap::new())), headers).await
}

/// `GET /v1/jobs/{id}/arms/{arm}/raceline.csv`: an arm's line, as `?format=csv`.
pub async fn arm_raceline_csv(
    st: State<Arc<AppState>>,
    path: Path<(String, String)>,
    q: Query<HashMap<String, String>>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    arm_raceline(st, path, as_csv(q), headers).await
}
