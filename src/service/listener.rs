//! The accept loop: a header-read timeout on every connection (it is also
//! the idle timeout of a kept-alive one), a cap on open connections, and
//! load shedding past the cap that keeps `/healthz` and `/readyz` answering.
//!
//! Past `max_connections`, up to `shed_connections` more are served by the
//! shedding service (503 with `Retry-After` and `Connection: close`, the
//! probes as usual) with a header timeout of 0.5 s, so that idle ones free
//! their slot soon; past those, a new connection is closed at once, so that
//! the process never runs out of file descriptors.

use super::error::ApiError;
use axum::extract::Request;
use axum::http::{header, HeaderValue};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::Semaphore;
use tokio::time::Instant;

/// Header timeout of a connection past the cap.
const SHED_HEADER_TIMEOUT: Duration = Duration::from_millis(500);

/// Bounds on connections.
#[derive(Clone, Copy, Debug)]
pub struct ConnectionLimits {
    /// Time a client has to send a request's headers, from the connection's
    /// start or the end of its previous response.
    pub header_timeout: Duration,
    /// Connections served in full.
    pub max_connections: usize,
    /// Connections beyond those that get 503 (and the probes); more are closed.
    pub shed_connections: usize,
    /// Longest request line read from a new connection before it is answered
    /// 414 (bytes).
    pub max_request_line: usize,
}

impl ConnectionLimits {
    /// The default cap for a process that may open `files` descriptors: a
    /// margin for the database, the log and the listener, at most 1024.
    pub fn default_max_connections(files: u64) -> usize {
        let usable = files.saturating_sub(64) * 3 / 4;
        usable.clamp(8, 1024) as usize
    }
}

/// The soft limit on open files of this process (Linux; 1024 elsewhere).
pub fn open_files_limit() -> u64 {
    std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("Max open files"))
                .and_then(|l| l.split_whitespace().nth(3))
                .and_then(|n| n.parse().ok())
        })
        .unwrap_or(1024)
}

/// What the first bytes of a new connection say.
enum Opening {
    /// A request line of acceptable length (or not HTTP/1 at all): serve it.
    Serve,
    /// A request line longer than the limit.
    TooLong,
    /// Nothing complete within the header timeout, or the client left.
    Close,
}

/// Looks at a new connection's request line without consuming it. hyper
/// answers an over-long URI with an empty 414; this gives the JSON error.
async fn opening(stream: &TcpStream, limit: usize, deadline: Instant) -> Opening {
    let mut buf = vec![0u8; limit + 1];
    let mut pause = Duration::from_millis(2);
    loop {
        let n = match tokio::time::timeout_at(deadline, stream.peek(&mut buf)).await {
            Ok(Ok(n)) => n,
            _ => return Opening::Close,
        };
        if n == 0 {
            return Opening::Close;
        }
        if buf[..n].contains(&b'\n') {
            return Opening::Serve;
        }
        if n > limit {
            return Opening::TooLong;
        }
        // A partial line: wait for more (peeking again at once would spin).
        if tokio::time::timeout_at(deadline, tokio::time::sleep(pause))
            .await
            .is_err()
        {
            return Opening::Close;
        }
        pause = (pause * 2).min(Duration::from_millis(200));
    }
}

/// Answers 414 with the JSON error on a raw connection and closes it after
/// reading on a little, so that the client sees the answer, not a reset.
async fn refuse_request_line(mut stream: TcpStream, uri_limit: usize) {
    let resp = ApiError::UriTooLong(uri_limit).into_response();
    let body = axum::body::to_bytes(resp.into_body(), 4096)
        .await
        .unwrap_or_default();
    let head = format!(
        "HTTP/1.1 414 URI Too Long\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n",
        body.len()
    );
    let _ = stream.write_all(head.as_bytes()).await;
    let _ = stream.write_all(&body).await;
    let _ = stream.shutdown().await;
    let mut sink = vec![0u8; 16 * 1024];
    let deadline = Instant::now() + Duration::from_secs(2);
    let mut drained = 0usize;
    while drained < 1 << 20 {
        match tokio::time::timeout_at(deadline, stream.read(&mut sink)).await {
            Ok(Ok(n)) if n > 0 => drained += n,
            _ => break,
        }
    }
}

/// Past the connection cap: the probes answer, everything else gets 503.
async fn shed(req: Request, next: Next) -> Response {
    let mut resp = if matches!(req.uri().path(), "/healthz" | "/readyz") {
        next.run(req).await
    } else {
        ApiError::Unavailable("the server has too many open connections; retry later".into())
            .into_response()
    };
    resp.headers_mut()
        .insert(header::CONNECTION, HeaderValue::from_static("close"));
    resp
}

/// Serves `app` on `listener` until `shutdown` completes, then waits up to
/// `grace` for open connections to finish.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    limits: ConnectionLimits,
    shutdown: impl Future<Output = ()>,
    grace: Duration,
) {
    let shedding = app.clone().layer(middleware::from_fn(shed));
    let served = Arc::new(Semaphore::new(limits.max_connections));
    let shed_slots = Arc::new(Semaphore::new(limits.shed_connections));
    let graceful = GracefulShutdown::new();
    let uri_limit = super::api::MAX_URI_BYTES;
    tokio::pin!(shutdown);
    let mut refused_logged = Instant::now() - Duration::from_secs(60);
    loop {
        let (stream, _peer) = tokio::select! {
            _ = &mut shutdown => break,
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // Out of descriptors, most likely: wait for some to close.
                    if refused_logged.elapsed() > Duration::from_secs(10) {
                        tracing::warn!(error = %e, "cannot accept a connection");
                        refused_logged = Instant::now();
                    }
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        let (permit, full) = match Arc::clone(&served).try_acquire_owned() {
            Ok(p) => (p, false),
            Err(_) => match Arc::clone(&shed_slots).try_acquire_owned() {
                Ok(p) => (p, true),
                Err(_) => {
                    drop(stream);
                    continue;
                }
            },
        };
        let _ = stream.set_nodelay(true);
        // A shed connection must ask at once: idle ones give their slot
        // back quickly, so that a probe finds one.
        let header_timeout = if full {
            limits.header_timeout.min(SHED_HEADER_TIMEOUT)
        } else {
            limits.header_timeout
        };
        let service = TowerToHyperService::new(if full { shedding.clone() } else { app.clone() });
        let mut builder = hyper::server::conn::http1::Builder::new();
        builder
            .timer(TokioTimer::new())
            .header_read_timeout(header_timeout)
            .keep_alive(!full);
        let watcher = graceful.watcher();
        let max_line = limits.max_request_line;
        tokio::spawn(async move {
            let _permit = permit;
            match opening(&stream, max_line, Instant::now() + header_timeout).await {
                Opening::Serve => {}
                Opening::TooLong => return refuse_request_line(stream, uri_limit).await,
                Opening::Close => return,
            }
            let conn = builder.serve_connection(TokioIo::new(stream), service);
            if let Err(e) = watcher.watch(conn).await {
                tracing::debug!(error = %e, "connection ended with an error");
            }
        });
    }
    drop(listener);
    if tokio::time::timeout(grace, graceful.shutdown())
        .await
        .is_err()
    {
        tracing::info!("connections still open after the grace period; closing them");
    }
}
