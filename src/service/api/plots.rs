//! `/v1/jobs/{id}/geometry` and `/v1/jobs/{id}/plots/{name}.svg`: what a
//! client draws a job with (edges, node markers, the lines after 0..40
//! iterations), and the same drawn server-side as SVG.

use super::{blocking, job_id};
use crate::optimize::{OptimizeResult, TrialsReport};
use crate::plot::{PlotKind, TrackGeometry};
use crate::service::error::ApiError;
use crate::service::job::JobRow;
use crate::service::job::JobSpec;
use crate::service::AppState;
use axum::extract::{Path, State};
use axum::http::{header, HeaderMap};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::{json, Value};
use std::sync::Arc;
use uuid::Uuid;

/// The job's row, its stored request and its result JSON where it has one.
pub(super) fn load(st: &AppState, id: Uuid) -> Result<(JobRow, JobSpec, Option<Value>), ApiError> {
    let row = st.engine.job_found(id)?;
    let spec = JobSpec::from_stored(&row.request).map_err(ApiError::internal)?;
    let result = match st.engine.result(id)? {
        Some(text) => Some(serde_json::from_str(&text).map_err(ApiError::internal)?),
        None => None,
    };
    Ok((row, spec, result))
}

/// One of the permits of concurrent geometries and plots, or 429.
pub(super) fn render_permit(st: &AppState) -> Result<tokio::sync::SemaphorePermit<'_>, ApiError> {
    st.render_permits
        .try_acquire()
        .map_err(|_| ApiError::Overloaded(1))
}

/// A stored result as the optimiser's (a comparison's extra keys are ignored).
pub(super) fn optimize_result(v: Value) -> Result<OptimizeResult, ApiError> {
    serde_json::from_value(v).map_err(ApiError::internal)
}

/// `GET /v1/jobs/{id}/geometry`: the edges, the start, the node markers and
/// (once the job has a result) the best lines after 0, 10, 20, 30, 40
/// iterations, the vehicle, and links to the plots.
pub async fn geometry(
    State(st): State<Arc<AppState>>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Json<Value>, ApiError> {
    let id = job_id(&id)?;
    let base = cross_origin_base(&headers);
    blocking(move || {
        // Taken on the blocking thread: held while the work runs, also
        // when the client has left.
        let _permit = render_permit(&st)?;
        let (row, spec, result) = load(&st, id)?;
        let result = result.map(optimize_result).transpose()?;
        let g = match &result {
            Some(r) => TrackGeometry::of_result(&spec.track, r),
            None => TrackGeometry::of_job(&spec.track, &spec.options),
        };
        let mut v = serde_json::to_value(&g).map_err(ApiError::internal)?;
        // The GG diagram's envelopes at a few of the line's speeds.
        if let Some(r) = &result {
            let (envelopes, (lo, hi)) = crate::plot::gg_envelopes(&spec.vehicle, &r.raceline);
            v["gg"] = json!({"speed_range_mps": [lo, hi], "envelopes": envelopes});
            let line = &r.raceline;
            v["braking_points"] = json!(crate::plot::braking_points(line)
                .into_iter()
                .map(|i| json!({"index": i, "s_m": line.points[i].s_m, "speed_mps": line.points[i].speed_mps}))
                .collect::<Vec<_>>());
        }
        v["id"] = json!(id);
        v["status"] = json!(row.status.as_str());
        v["vehicle"] = serde_json::to_value(&spec.vehicle).map_err(ApiError::internal)?;
        v["links"] = json!({
            "self": format!("{base}/v1/jobs/{id}/geometry"),
            "job": format!("{base}/v1/jobs/{id}"),
            "plots": PlotKind::ALL
                .iter()
                .filter(|k| result.as_ref().is_none_or(|r| k.applies_to(r)) && (**k != PlotKind::Iterations || !g.iterations.is_empty()))
                .map(|k| (k.name().to_string(), json!(format!("{base}/v1/jobs/{id}/plots/{}.svg", k.name()))))
                .collect::<serde_json::Map<_, _>>(),
        });
        Ok(Json(v))
    })
    .await
}

/// The origin to put before links for a page on another origin (an
/// `Origin` header that is not this server's: its links would resolve
/// against the page's origin), else nothing (links relative to the server).
/// The scheme is `X-Forwarded-Proto`'s where a proxy sets it.
fn cross_origin_base(headers: &HeaderMap) -> String {
    let text = |name: &str| headers.get(name).and_then(|v| v.to_str().ok());
    let (Some(origin), Some(host)) = (text("origin"), text("host")) else {
        return String::new();
    };
    let scheme = text("x-forwarded-proto").unwrap_or("http");
    let own = format!("{scheme}://{host}");
    if origin.trim_end_matches('/') == own
        || !host
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || ".-:[]".contains(c))
    {
        String::new()
    } else {
        own
    }
}

/// `GET /v1/jobs/{id}/plots/{name}.svg`: one plot of a job with a result
/// (409 before it has one).
pub async fn plot(
    State(st): State<Arc<AppState>>,
    Path((id, file)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let id = job_id(&id)?;
    let kind = file
        .strip_suffix(".svg")
        .and_then(PlotKind::parse)
        .ok_or_else(|| {
            let names: Vec<String> = PlotKind::ALL
                .iter()
                .map(|k| format!("{}.svg", k.name()))
                .collect();
            ApiError::NotFound(format!("no plot `{file}` (plots: {})", names.join(", ")))
        })?;
    let svg = blocking(move || {
        let _permit = render_permit(&st)?;
        let (row, spec, result) = load(&st, id)?;
        let Some(mut result) = result else {
            let why = if row.status.is_terminal() {
                format!("job {id} ended ({}) without a result", row.status.as_str())
            } else {
                format!(
                    "job {id} is {}; its plots are ready when it has a result",
                    row.status.as_str()
                )
            };
            return Err(ApiError::Conflict(why));
        };
        // A comparison's convergence is its bands: per arm the mean best
        // lap over its seeds and the 95 % band.
        if kind == PlotKind::Convergence && spec.comparison.is_some() {
            let report: TrialsReport =
                serde_json::from_value(result["comparison"].take()).map_err(ApiError::internal)?;
            return crate::plot::convergence_bands_svg(&report).map_err(ApiError::internal);
        }
        let result = optimize_result(result)?;
        if !kind.applies_to(&result) {
            return Err(ApiError::NotFound(format!(
                "job {id} (method `{}`) has no node markers after some iterations, so no {file}: an offset-line method has no nodes, and a paper's search records its best line after 0, 10, 20, ... iterations; its line is line.svg",
                serde_json::to_value(result.options.method).unwrap_or_default().as_str().unwrap_or("?")
            )));
        }
        kind.render(&spec.track, &spec.vehicle, &result)
            .map_err(ApiError::internal)
    })
    .await?;
    Ok(svg_reply(svg))
}

/// An SVG document as a reply.
pub(super) fn svg_reply(svg: String) -> Response {
    (
        [
            (header::CONTENT_TYPE, "image/svg+xml"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        svg,
    )
        .into_response()
}
