//! The axum router: one module per resource, bearer-token access control and
//! CORS around them.

mod catalog;
mod compare;
mod dashboard;
pub(crate) mod health;
mod jobs;
mod laptime;
mod plots;

use super::error::ApiError;
use super::jobs::EngineError;
use super::AppState;
use axum::extract::{Request, State};
use axum::http::{header, HeaderName, HeaderValue, Method};
use axum::middleware::{self, Next};
use axum::response::Response;
use axum::routing::{get, post};
use axum::Router;
use std::sync::Arc;
use subtle::ConstantTimeEq;
use tower_http::cors::{AllowOrigin, CorsLayer};
use uuid::Uuid;

/// The application: every route of `openapi.yaml`.
pub fn router(state: Arc<AppState>) -> Result<Router, String> {
    let cors = cors_layer(&state.config.cors_origins)?;
    let app = Router::new()
        .route("/healthz", get(health::healthz))
        .route("/readyz", get(health::readyz))
        .route("/metrics", get(health::metrics))
        .route("/openapi.yaml", get(health::openapi))
        .route("/v1/jobs", get(jobs::list).post(jobs::submit))
        .route("/v1/jobs/{id}", get(jobs::get).delete(jobs::cancel))
        .route("/v1/jobs/{id}/events", get(jobs::events))
        .route("/v1/jobs/{id}/raceline", get(jobs::raceline))
        .route("/v1/jobs/{id}/raceline.csv", get(jobs::raceline_csv))
        .route("/v1/jobs/{id}/comparison", get(jobs::comparison))
        .route("/v1/jobs/{id}/comparison.csv", get(jobs::comparison_csv))
        .route("/v1/jobs/{id}/arms", get(jobs::arms))
        .route("/v1/jobs/{id}/arms/{arm}/raceline", get(jobs::arm_raceline))
        .route(
            "/v1/jobs/{id}/arms/{arm}/raceline.csv",
            get(jobs::arm_raceline_csv),
        )
        .route("/v1/jobs/{id}/geometry", get(plots::geometry))
        .route("/v1/jobs/{id}/plots/{plot}", get(plots::plot))
        .route("/", get(dashboard::index))
        .route("/dashboard/{file}", get(dashboard::asset))
        .route("/v1/laptime", post(laptime::laptime))
        .route("/v1/compare", get(compare::compare))
        .route("/v1/compare.svg", get(compare::compare_svg))
        .route("/v1/defaults", get(compare::defaults))
        .route("/v1/tracks", get(catalog::tracks))
        .route("/v1/tracks/{name}", get(catalog::track))
        .route("/v1/vehicles", get(catalog::vehicles))
        .fallback(|| async { ApiError::NoRoute })
        .method_not_allowed_fallback(|| async { ApiError::MethodNotAllowed })
        .layer(middleware::from_fn_with_state(
            Arc::clone(&state),
            authorize,
        ))
        .layer(middleware::from_fn(check_request))
        .with_state(state);
    Ok(match cors {
        Some(c) => app.layer(c),
        None => app,
    })
}

/// CORS for the given origins (`*`: any); none: no CORS headers at all.
fn cors_layer(origins: &[String]) -> Result<Option<CorsLayer>, String> {
    if origins.is_empty() {
        return Ok(None);
    }
    let allow = if origins.iter().any(|o| o == "*") {
        AllowOrigin::any()
    } else {
        let list = origins
            .iter()
            .map(|o| {
                HeaderValue::from_str(o.trim_end_matches('/'))
                    .map_err(|_| format!("--cors-origin `{o}` is not a valid origin"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        AllowOrigin::list(list)
    };
    Ok(Some(
        CorsLayer::new()
            .allow_origin(allow)
            .allow_methods([Method::GET, Method::POST, Method::DELETE, Method::OPTIONS])
            .allow_headers([
                header::AUTHORIZATION,
                header::CONTENT_TYPE,
                header::ACCEPT,
                HeaderName::from_static("last-event-id"),
            ])
            .expose_headers([header::LOCATION, header::RETRY_AFTER])
            .max_age(std::time::Duration::from_secs(600)),
    ))
}

/// Longest URI (path and query) a request may have (bytes).
pub const MAX_URI_BYTES: usize = 8 * 1024;

/// Media types of a route's successful answer.
fn offered(path: &str) -> &'static [&'static str] {
    if path == "/metrics" {
        &["text/plain"]
    } else if path == "/openapi.yaml" {
        &["application/yaml", "text/yaml"]
    } else if path.ends_with("/events") {
        &["text/event-stream"]
    } else if path.ends_with("/raceline") {
        &["application/json", "text/csv"]
    } else if path.ends_with(".csv") {
        &["text/csv"]
    } else if path.contains("/plots/") || path.ends_with(".svg") {
        &["image/svg+xml"]
    } else if path == "/" {
        &["text/html"]
    } else if path.starts_with("/dashboard/") {
        if path.ends_with(".css") {
            &["text/css"]
        } else {
            &["text/javascript"]
        }
    } else {
        &["application/json"]
    }
}

/// Whether an `Accept` header admits one of the `offered` types (a media
/// range with `q=0` admits nothing).
fn acceptable(accept: &str, offered: &[&str]) -> bool {
    accept.split(',').any(|range| {
        let mut parts = range.split(';');
        let media = parts.next().unwrap_or("").trim().to_ascii_lowercase();
        let refused = parts.any(|p| {
            p.trim()
                .strip_prefix("q=")
                .and_then(|q| q.trim().parse::<f32>().ok())
                .is_some_and(|q| q <= 0.0)
        });
        if refused || media.is_empty() {
            return false;
        }
        media == "*/*"
            || offered.iter().any(|o| {
                media == *o
                    || media
                        .strip_suffix("/*")
                        .is_some_and(|t| o.split('/').next() == Some(t))
            })
    })
}

/// Refuses what no route can answer before it reaches one: a URI over
/// [`MAX_URI_BYTES`] (414), an `Accept` header that admits none of the
/// route's media types (406).
async fn check_request(req: Request, next: Next) -> Response {
    use axum::response::IntoResponse;
    let uri_len = req.uri().path_and_query().map_or(0, |pq| pq.as_str().len());
    if uri_len > MAX_URI_BYTES {
        return ApiError::UriTooLong(MAX_URI_BYTES).into_response();
    }
    if req.method() != Method::OPTIONS {
        let accept = req
            .headers()
            .get_all(header::ACCEPT)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .collect::<Vec<_>>()
            .join(",");
        let types = offered(req.uri().path());
        if !accept.trim().is_empty() && !acceptable(&accept, types) {
            return ApiError::NotAcceptable(format!(
                "this route answers in {}; `Accept: {accept}` admits none of them",
                types.join(", ")
            ))
            .into_response();
        }
    }
    next.run(req).await
}

/// Writes (POST, DELETE) need the token when one is set; reads too with
/// `--private`, except `/healthz`, `/readyz` and the dashboard's page and
/// assets (they hold no data; the page asks for the token and sends it).
/// The comparison takes the same time wherever the tokens differ.
async fn authorize(State(state): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    if let Some(token) = &state.config.token {
        let write = !matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
        let path = req.uri().path();
        let open = matches!(path, "/healthz" | "/readyz" | "/") || path.starts_with("/dashboard/");
        let needs = write || (state.config.private && !open);
        if needs {
            let given = req
                .headers()
                .get(header::AUTHORIZATION)
                .and_then(|v| v.to_str().ok())
                .and_then(bearer_token)
                .unwrap_or("");
            let ok: bool = given.as_bytes().ct_eq(token.as_bytes()).into();
            if !ok {
                return axum::response::IntoResponse::into_response(ApiError::Unauthorized);
            }
        }
    }
    next.run(req).await
}

/// The token of an `Authorization: Bearer <token>` value; the scheme's
/// name is case-insensitive (RFC 9110, section 11.1).
fn bearer_token(value: &str) -> Option<&str> {
    let (scheme, token) = value.trim_start().split_once(' ')?;
    scheme
        .eq_ignore_ascii_case("bearer")
        .then_some(token.trim())
}

/// Runs blocking work (database, optimiser) off the async threads.
pub(crate) async fn blocking<T, F>(f: F) -> Result<T, ApiError>
where
    T: Send + 'static,
    F: FnOnce() -> Result<T, ApiError> + Send + 'static,
{
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ApiError::internal(format!("blocking task failed: {e}")))?
}

/// A job id from the path; anything that is not a uuid names no job (404).
pub(crate) fn job_id(s: &str) -> Result<Uuid, ApiError> {
    Uuid::parse_str(s).map_err(|_| ApiError::NotFound(format!("no job {s}")))
}

/// Unix seconds as RFC 3339 UTC with milliseconds.
pub(crate) fn rfc3339(unix_s: f64) -> String {
    let ms_total = (unix_s * 1000.0).round() as i64;
    let (secs, ms) = (ms_total.div_euclid(1000), ms_total.rem_euclid(1000));
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Days to civil date (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{ms:03}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// The job engine's errors as the client sees them, converted here at the
/// edge (the engine knows nothing of HTTP).
impl From<EngineError> for ApiError {
    fn from(e: EngineError) -> ApiError {
        match e {
            EngineError::ShuttingDown => ApiError::Unavailable(e.to_string()),
            EngineError::QueueFull(retry_s) => ApiError::QueueFull(retry_s),
            EngineError::NotFound(_) => ApiError::NotFound(e.to_string()),
            EngineError::Ended { .. } => ApiError::Conflict(e.to_string()),
            EngineError::Store(e) => ApiError::storage(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{acceptable, bearer_token, rfc3339};

    #[test]
    fn the_bearer_scheme_is_read_in_any_case_and_others_are_not_bearer() {
        for v in ["Bearer tok", "bearer tok", "BEARER  tok ", "bEaReR tok"] {
            assert_eq!(bearer_token(v), Some("tok"), "{v}");
        }
        assert_eq!(bearer_token("Basic dG9rOg=="), None);
        assert_eq!(bearer_token("Bearertok"), None);
        assert_eq!(bearer_token("tok"), None);
    }

    #[test]
    fn accept_headers_admit_what_browsers_and_clients_send() {
        let json = &["application/json"];
        assert!(acceptable("*/*", json));
        assert!(acceptable("application/*;q=0.9", json));
        assert!(acceptable("text/html, application/json;q=0.5", json));
        assert!(!acceptable("application/xml", json));
        assert!(!acceptable("application/json;q=0", json));
        assert!(acceptable("text/event-stream", &["text/event-stream"]));
        assert!(!acceptable("text/*", json));
    }

    #[test]
    fn timestamps_are_rfc3339_utc() {
        assert_eq!(rfc3339(0.0), "1970-01-01T00:00:00.000Z");
        assert_eq!(rfc3339(1_700_000_000.25), "2023-11-14T22:13:20.250Z");
        assert_eq!(rfc3339(951_782_400.0), "2000-02-29T00:00:00.000Z");
    }
}
