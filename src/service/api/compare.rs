//! `/v1/compare?a=&b=&sectors=`: two finished jobs' lines on the same track
//! compared along its center line (JSON, or `/v1/compare.svg`), and
//! `/v1/defaults`: the options a job runs with when it gives none.

use super::plots::{load, optimize_result, render_permit, svg_reply};
use super::{blocking, job_id};
use crate::compare::{compare_lines, LineComparison};
use crate::optimize::{Method, OptimizeOptions, OptimizeResult};
use crate::service::error::ApiError;
use crate::service::job::JobSpec;
use crate::service::AppState;
use axum::extract::{Query, State};
use axum::response::Response;
use axum::Json;
use serde_json::{json, Value};
use std::collections::HashMap;
use std::sync::Arc;
use uuid::Uuid;

fn bad_param(field: &str, message: impl Into<String>) -> ApiError {
    ApiError::BadRequest {
        field: field.into(),
        message: message.into(),
    }
}

/// The query: the two job ids and the sector boundaries (m), if given.
fn parse_query(q: &HashMap<String, String>) -> Result<(Uuid, Uuid, Option<Vec<f64>>), ApiError> {
    if let Some(k) = q
        .keys()
        .find(|k| !["a", "b", "sectors"].contains(&k.as_str()))
    {
        return Err(bad_param(
            k,
            format!("unknown query parameter `{k}` (a, b, sectors)"),
        ));
    }
    let id = |name: &str| -> Result<Uuid, ApiError> {
        let s = q
            .get(name)
            .ok_or_else(|| bad_param(name, "missing: the id of a finished job"))?;
        Uuid::parse_str(s).map_err(|_| bad_param(name, format!("`{s}` is not a job id")))
    };
    let sectors = match q.get("sectors").map(|s| s.trim()) {
        None | Some("") => None,
        Some(s) => Some(
            s.split(',')
                .map(|d| d.trim().parse::<f64>())
                .collect::<Result<Vec<_>, _>>()
                .map_err(|_| {
                    bad_param(
                        "sectors",
                        "must be distances along the center line (m), comma-separated",
                    )
                })?,
        ),
    };
    Ok((id("a")?, id("b")?, sectors))
}

/// One side of a comparison: its spec and result.
struct Side {
    id: Uuid,
    spec: JobSpec,
    result: OptimizeResult,
}

fn side(st: &AppState, id: Uuid, field: &str) -> Result<Side, ApiError> {
    let id = job_id(&id.to_string())?;
    let (row, spec, result) = load(st, id)?;
    let Some(result) = result else {
        return Err(ApiError::Conflict(format!(
            "job {id} (`{field}`) is {}: only finished jobs have a line to compare",
            row.status.as_str()
        )));
    };
    Ok(Side {
        id,
        spec,
        result: optimize_result(result)?,
    })
}

fn method_name(m: Method) -> String {
    serde_json::to_value(m)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// Both jobs, checked to be on one track, and their comparison.
fn compared(
    st: &AppState,
    q: &HashMap<String, String>,
) -> Result<(Side, Side, LineComparison), ApiError> {
    let (a, b, sectors) = parse_query(q)?;
    let (a, b) = (side(st, a, "a")?, side(st, b, "b")?);
    let (ta, tb) = (&a.spec.track, &b.spec.track);
    if ta.center_line != tb.center_line
        || ta.width_left != tb.width_left
        || ta.width_right != tb.width_right
    {
        return Err(ApiError::invalid(
            "b",
            format!(
                "job {} is on track `{}` and job {} on `{}`: lines compare only on the same track",
                a.id, ta.name, b.id, tb.name
            ),
        ));
    }
    let c = compare_lines(
        ta,
        &a.result.raceline,
        &b.result.raceline,
        sectors.as_deref(),
    )
    .map_err(|e| match e {
        crate::compare::CompareError::Sectors(m) => bad_param("sectors", m),
        other => ApiError::internal(other),
    })?;
    Ok((a, b, c))
}

fn side_json(s: &Side) -> Value {
    let o = &s.result.options;
    let line = &s.result.raceline;
    json!({
        "id": s.id,
        "track": s.spec.track.name,
        "vehicle": s.spec.vehicle.name,
        "method": method_name(o.method),
        "acquisition": o.acquisition,
        "margin_m": o.margin_m,
        "mode": line.mode,
        "lap_time_s": line.lap_time_s,
        "length_m": line.length_m,
        "line": line.points.iter().map(|p| [p.x_m, p.y_m]).collect::<Vec<_>>(),
    })
}

/// `GET /v1/compare?a=&b=&sectors=`.
pub async fn compare(
    State(st): State<Arc<AppState>>,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Json<Value>, ApiError> {
    blocking(move || {
        let _permit = render_permit(&st)?;
        let (a, b, c) = compared(&st, &q)?;
        let mut v = serde_json::to_value(&c).map_err(ApiError::internal)?;
        v["track"] = json!(a.spec.track.name);
        v["a"] = side_json(&a);
        v["b"] = side_json(&b);
        let mut svg = format!("/v1/compare.svg?a={}&b={}", a.id, b.id);
        if let Some(s) = q.get("sectors") {
            svg.push_str(&format!("&sectors={s}"));
        }
        v["links"] = json!({
            "svg": svg,
            "a": format!("/v1/jobs/{}", a.id),
            "b": format!("/v1/jobs/{}", b.id),
        });
        Ok(Json(v))
    })
    .await
}

/// `GET /v1/compare.svg?a=&b=&sectors=`.
pub async fn compare_svg(
    State(st): State<Arc<AppState>>,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Response, ApiError> {
    let svg = blocking(move || {
        let _permit = render_permit(&st)?;
        let (a, b, c) = compared(&st, &q)?;
        let name = |s: &Side| {
            format!(
                "{} {}",
                &s.id.to_string()[..8],
                method_name(s.result.options.method)
            )
        };
        let title = format!("{}: {} against {}", a.spec.track.name, name(&b), name(&a));
        crate::plot::compare_svg(
            &c,
            (&format!("a {}", name(&a)), &format!("b {}", name(&b))),
            &title,
        )
        .map_err(ApiError::internal)
    })
    .await?;
    Ok(svg_reply(svg))
}

/// `GET /v1/defaults`: per method, the options a job runs with where it
/// gives none (the form's placeholders); `margin_m` comes from the car.
pub async fn defaults() -> Json<Value> {
    let per_method: serde_json::Map<String, Value> =
        [Method::Bo, Method::Auto, Method::Mincurv, Method::Mintime]
            .into_iter()
            .map(|method| {
                let o = OptimizeOptions {
                    method,
                    ..OptimizeOptions::default()
                };
                let mut v = serde_json::to_value(o.resolved()).unwrap_or_default();
                v["iterations"] = json!(o.iteration_budget());
                v["evaluations"] = json!(o.evaluation_budget());
                (method_name(method), v)
            })
            .collect();
    Json(json!({
        "method": method_name(OptimizeOptions::default().method),
        "methods": per_method,
    }))
}
