//! `POST /v1/laptime`: Algorithm 1 on one fixed path, synchronously.

use super::blocking;
use crate::candidate::DEFAULT_POINTS;
use crate::geometry::Point;
use crate::laptime::LapMode;
use crate::request::{LaptimeRequest, PathSource, MIN_POINTS};
use crate::service::error::ApiError;
use crate::service::input::{
    check_points, only_keys, parse_at, resolve_track, resolve_vehicle, JsonBody,
};
use crate::service::AppState;
use axum::extract::State;
use axum::Json;
use serde_json::Value;
use std::sync::Arc;

/// Largest path (points) or re-sampling the server accepts: Algorithm 1's
/// time and memory grow with the number of points (the CLI has no such cap).
pub const MAX_PATH_POINTS: usize = 2000;

/// Lap time of a path given as points (`path`) or as node offsets of a track
/// (`offsets`; none: the center line). At most one computation per worker
/// runs at a time, on the blocking pool; more at once get 429.
pub async fn laptime(
    State(st): State<Arc<AppState>>,
    JsonBody(body): JsonBody,
) -> Result<Json<Value>, ApiError> {
    let Ok(_permit) = st.laptime_permits.try_acquire() else {
        return Err(ApiError::Overloaded(1));
    };
    blocking(move || compute(body)).await.map(Json)
}

fn compute(body: Value) -> Result<Value, ApiError> {
    let Value::Object(obj) = &body else {
        return Err(ApiError::invalid("", "the body must be a JSON object"));
    };
    only_keys(
        obj,
        &[
            "track", "vehicle", "offsets", "path", "points", "lap", "nodes",
        ],
        "",
    )?;
    let vehicle = resolve_vehicle(
        obj.get("vehicle")
            .ok_or_else(|| ApiError::invalid("vehicle", "missing field `vehicle`"))?,
        "vehicle",
    )?;
    let track = match obj.get("track") {
        None => None,
        Some(v) => Some(resolve_track(v, "track")?.0),
    };
    let get = |k: &str| obj.get(k).filter(|v| !v.is_null()).cloned();
    let lap: LapMode = get("lap")
        .map(|v| parse_at(v, "lap"))
        .transpose()?
        .unwrap_or_default();
    let points: usize = get("points")
        .map(|v| parse_at(v, "points"))
        .transpose()?
        .unwrap_or(DEFAULT_POINTS);
    if !(MIN_POINTS..=MAX_PATH_POINTS).contains(&points) {
        return Err(ApiError::invalid(
            "points",
            format!("must be between {MIN_POINTS} and {MAX_PATH_POINTS}, got {points}"),
        ));
    }
    let nodes: Option<usize> = get("nodes").map(|v| parse_at(v, "nodes")).transpose()?;
    let offsets: Option<Vec<f64>> = get("offsets").map(|v| parse_at(v, "offsets")).transpose()?;
    let path_in: Option<Vec<Point>> = get("path").map(|v| parse_at(v, "path")).transpose()?;
    let path = match (path_in, offsets) {
        (Some(_), Some(_)) => {
            return Err(ApiError::invalid(
                "path",
                "give `path` or `offsets`, not both",
            ))
        }
        (Some(p), None) => {
            if p.len() > MAX_PATH_POINTS {
                return Err(ApiError::invalid(
                    "path",
                    format!("at most {MAX_PATH_POINTS} points, got {}", p.len()),
                ));
            }
            check_points(&p, "path")?;
            PathSource::Points(p)
        }
        (None, offsets) => PathSource::Offsets(offsets),
    };
    let request = LaptimeRequest {
        track,
        vehicle,
        path,
        points: Some(points),
        lap,
        nodes,
    };
    let answer = request
        .run()
        .map_err(|e| ApiError::invalid(e.field, e.message))?;
    let report = request.report(&answer);
    let out = serde_json::to_value(&report).map_err(ApiError::internal)?;
    Ok(out)
}
