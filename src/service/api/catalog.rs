//! `GET /v1/tracks`, `GET /v1/tracks/{name}`, `GET /v1/vehicles`: the built-in
//! tracks and vehicles.

use crate::service::error::ApiError;
use crate::track::Track;
use crate::vehicle::Vehicle;
use axum::extract::Path;
use axum::Json;
use serde_json::{json, Value};

/// Summaries of the built-in tracks.
pub async fn tracks() -> Json<Value> {
    let list: Vec<Value> = Track::builtins()
        .iter()
        .map(|t| {
            json!({
                "name": t.name,
                "length_m": t.length(),
                "points": t.center_line.len(),
                "nodes": t.nodes_or_placed(None).len(),
                "nodes_placed": t.nodes.is_empty(),
                "source": t.source,
                "links": {"self": format!("/v1/tracks/{}", t.name)},
            })
        })
        .collect();
    Json(json!({ "tracks": list }))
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
