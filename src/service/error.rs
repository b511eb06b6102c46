//! The one error type of the HTTP layer: every handler returns it, and it
//! becomes a status code with a JSON body `{"error": {"code", "message", "field"}}`.

use super::store::StoreError;
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde_json::json;

/// What went wrong with a request, as the client sees it.
#[derive(Debug, Clone, PartialEq)]
pub enum ApiError {
    /// The body is not JSON at all (400).
    MalformedJson(String),
    /// A query parameter or header cannot be read (400).
    BadRequest {
        /// The parameter.
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// The JSON is well-formed but a field is missing, unknown, of the wrong
    /// type or out of range, or the track or vehicle is invalid (422).
    Invalid {
        /// JSON path of the field (`options.initial`, `track.center_line[3]`).
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// No bearer token, or the wrong one (401).
    Unauthorized,
    /// No such job, track or vehicle (404).
    NotFound(String),
    /// No such route (404).
    NoRoute,
    /// The route exists but not with this method (405).
    MethodNotAllowed,
    /// The resource exists but is not in a state that allows this (409).
    Conflict(String),
    /// The body is larger than the server accepts (413).
    PayloadTooLarge(usize),
    /// The representation asked for in `Accept` is not offered (406).
    NotAcceptable(String),
    /// The body was not received in time (408).
    BodyTimeout(u64),
    /// The URI is longer than the server reads (414).
    UriTooLong(usize),
    /// The body is not `application/json` (415).
    UnsupportedMediaType(String),
    /// Too many requests of this kind at once; retry after the given seconds (429).
    Overloaded(u64),
    /// The job queue is full; retry after the given seconds (429).
    QueueFull(u64),
    /// The server is shutting down, or the database does not take writes (503).
    Unavailable(String),
    /// A bug or a storage failure (500); the detail is logged, not sent.
    Internal(String),
}

impl ApiError {
    /// A 422 error naming the field.
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError::Invalid {
            field: field.into(),
            message: message.into(),
        }
    }

    /// The database failed: the store is unavailable for now (503 with
    /// `Retry-After`); the detail is logged, and sent without paths.
    pub fn storage(e: impl std::fmt::Display) -> ApiError {
        let detail = e.to_string();
        tracing::warn!(%detail, "request refused: the database is unavailable");
        ApiError::Unavailable(format!("the database is unavailable: {detail}"))
    }

    /// An internal error from anything displayable.
    pub fn internal(e: impl std::fmt::Display) -> ApiError {
        ApiError::Internal(e.to_string())
    }

    /// The HTTP status code.
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::MalformedJson(_) | ApiError::BadRequest { .. } => StatusCode::BAD_REQUEST,
            ApiError::Invalid { .. } => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::NotFound(_) | ApiError::NoRoute => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::PayloadTooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::NotAcceptable(_) => StatusCode::NOT_ACCEPTABLE,
            ApiError::BodyTimeout(_) => StatusCode::REQUEST_TIMEOUT,
            ApiError::UriTooLong(_) => StatusCode::URI_TOO_LONG,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::QueueFull(_) | ApiError::Overloaded(_) => StatusCode::TOO_MANY_REQUESTS,
            ApiError::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// The machine-readable code of the body.
    pub fn code(&self) -> &'static str {
        match self {
            ApiError::MalformedJson(_) => "malformed_json",
            ApiError::BadRequest { .. } => "bad_request",
            ApiError::Invalid { .. } => "invalid",
            ApiError::Unauthorized => "unauthorized",
            ApiError::NotFound(_) => "not_found",
            ApiError::NoRoute => "no_route",
            ApiError::MethodNotAllowed => "method_not_allowed",
            ApiError::Conflict(_) => "conflict",
            ApiError::PayloadTooLarge(_) => "payload_too_large",
            ApiError::NotAcceptable(_) => "not_acceptable",
            ApiError::BodyTimeout(_) => "timeout",
            ApiError::UriTooLong(_) => "uri_too_long",
            ApiError::UnsupportedMediaType(_) => "unsupported_media_type",
            ApiError::QueueFull(_) => "queue_full",
            ApiError::Overloaded(_) => "overloaded",
            ApiError::Unavailable(_) => "unavailable",
            ApiError::Internal(_) => "internal",
        }
    }

    fn message(&self) -> String {
        match self {
            ApiError::MalformedJson(m) => format!("the body is not valid JSON: {m}"),
            ApiError::BadRequest { message, .. } | ApiError::Invalid { message, .. } => {
                message.clone()
            }
            ApiError::Unauthorized => {
                "a bearer token is required: `Authorization: Bearer <token>`".into()
            }
            ApiError::NotFound(m) | ApiError::Conflict(m) | ApiError::Unavailable(m) => m.clone(),
            ApiError::NotAcceptable(m) | ApiError::UnsupportedMediaType(m) => m.clone(),
            ApiError::BodyTimeout(s) => format!("the body did not arrive within {s} s"),
            ApiError::UriTooLong(limit) => {
                format!("the URI is longer than this server's limit of {limit} bytes")
            }
            ApiError::Overloaded(s) => {
                format!("too many requests of this kind at once; retry in {s} s")
            }
            ApiError::NoRoute => "no such route".into(),
            ApiError::MethodNotAllowed => "this route does not take this method".into(),
            ApiError::PayloadTooLarge(limit) => {
                format!("the body is larger than this server's limit of {limit} bytes")
            }
            ApiError::QueueFull(s) => format!("the job queue is full; retry in {s} s"),
            ApiError::Internal(_) => "internal error".into(),
        }
    }

    fn field(&self) -> Option<&str> {
        match self {
            ApiError::BadRequest { field, .. } | ApiError::Invalid { field, .. }
                if !field.is_empty() =>
            {
                Some(field.as_str())
            }
            _ => None,
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(detail) = &self {
            tracing::error!(%detail, "internal error");
        }
        let body = json!({"error": {
            "code": self.code(),
            "message": self.message(),
            "field": self.field(),
        }});
        let mut resp = (self.status(), axum::Json(body)).into_response();
        match &self {
            ApiError::QueueFull(s) | ApiError::Overloaded(s) => {
                resp.headers_mut()
                    .insert(header::RETRY_AFTER, HeaderValue::from(*s));
            }
            ApiError::Unavailable(_) => {
                resp.headers_mut()
                    .insert(header::RETRY_AFTER, HeaderValue::from(5u64));
            }
            ApiError::Unauthorized => {
                resp.headers_mut()
                    .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            }
            _ => {}
        }
        resp
    }
}

impl std::fmt::Display for ApiError {
    /// The message a client gets; for an internal error, the logged detail.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ApiError::Internal(detail) => write!(f, "internal error: {detail}"),
            other => f.write_str(&other.message()),
        }
    }
}

impl std::error::Error for ApiError {}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> ApiError {
        ApiError::storage(e)
    }
}
