//! `/` and `/dashboard/{file}`: the web dashboard, its assets compiled into
//! the binary (the page fetches nothing from elsewhere). The plotting library
//! in `web/vendor/` comes from the npm registry at the versions of
//! `web/package-lock.json`; `scripts/build-dashboard.sh` rebuilds it.

use crate::service::error::ApiError;
use axum::extract::Path;
use axum::http::header;
use axum::response::{IntoResponse, Response};

/// One compiled-in file: name under `/dashboard/`, media type, content.
struct Asset {
    name: &'static str,
    media_type: &'static str,
    body: &'static str,
}

/// A script under `/dashboard/`.
const fn script(name: &'static str, body: &'static str) -> Asset {
    Asset {
        name,
        media_type: "text/javascript; charset=utf-8",
        body,
    }
}

const ASSETS: &[Asset] = &[
    script("app.js", include_str!("../../../web/app.js")),
    script("d3.min.js", include_str!("../../../web/vendor/d3.min.js")),
    script(
        "plot.umd.min.js",
        include_str!("../../../web/vendor/plot.umd.min.js"),
    ),
    Asset {
        name: "style.css",
        media_type: "text/css; charset=utf-8",
        body: include_str!("../../../web/style.css"),
    },
];

fn respond(media_type: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, media_type),
            (header::CACHE_CONTROL, "no-cache"),
            (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
        ],
        body,
    )
        .into_response()
}

/// `GET /`: the dashboard page.
pub async fn index() -> Response {
    respond(
        "text/html; charset=utf-8",
        include_str!("../../../web/index.html"),
    )
}

/// `GET /dashboard/{file}`: a script or style sheet of the page.
pub async fn asset(Path(file): Path<String>) -> Result<Response, ApiError> {
    ASSETS
        .iter()
        .find(|a| a.name == file)
        .map(|a| respond(a.media_type, a.body))
        .ok_or_else(|| ApiError::NotFound(format!("no dashboard file `{file}`")))
}
