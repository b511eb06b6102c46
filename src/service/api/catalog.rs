//! `GET /v1/tracks`, `GET /v1/tracks/{name}`, `GET /v1/vehicles`: the built-in
//! tracks and vehicles.

use crate::candidate::default_nodes;
use crate::laptime::LapMode;
use crate::service::error::ApiError;
use crate::track::Track;
use crate::vehicle::Vehicle;
use axum::extract::Path;
use axum::Json;
use serde_json::{json, Value};

/// Summaries of the built-in tracks, computed once (placing the nodes of the
/// tracks that come without them takes a few tens of milliseconds each), off
/// the async threads.
pub async fn tracks() -> Json<Value> {
    static SUMMARIES: std::sync::OnceLock<Value> = std::sync::OnceLock::new();
    if let Some(v) = SUMMARIES.get() {
        return Json(v.clone());
    }
    match tokio::task::spawn_blocking(track_summaries).await {
        Ok(v) => Json(SUMMARIES.get_or_init(|| v).clone()),
        // Not cached: the next request tries again.
        Err(_) => Json(json!({"tracks": []})),
    }
}

fn track_summaries() -> Value {
    let list: Vec<Value> = Track::builtins()
        .iter()
        .map(|t| {
            json!({
                "name": t.name,
                "length_m": t.length(),
                "points": t.center_line.len(),
                "nodes": default_nodes(t, None, LapMode::Standing).len(),
                "nodes_placed": t.nodes.is_empty(),
                "source": t.source,
                "links": {"self": format!("/v1/tracks/{}", t.name)},
            })
        })
        .collect();
    json!({ "tracks": list })
}

/// One built-in track in the inline track format (it can be posted back).
pub async fn track(Path(name): Path<String>) -> Result<Json<Value>, ApiError> {
    let t = Track::builtin(&name).ok_or_else(|| ApiError::NotFound(format!("no track {name}")))?;
    let widths: Vec<[f64; 2]> = t
        .width_left
        .iter()
        .zip(&t.width_right)
        .map(|(l, r)| [*l, *r])
        .collect();
    Ok(Json(json!({
        "name": t.name,
        "closed": true,
        "center_line": t.center_line,
        "widths": widths,
        "nodes": t.nodes,
        "scale": t.scale,
        "source": t.source,
    })))
}

/// The built-in vehicles.
pub async fn vehicles() -> Json<Value> {
    Json(json!({ "vehicles": Vehicle::presets() }))
}
