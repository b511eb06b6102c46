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

/// A connection on which the answers that hyper makes itself, without the
/// application (a request it cannot parse: a garbage request line, a NUL
/// in a header, a duplicate `Content-Length`, a `Transfer-Encoding` it does
/// not know, too many headers), get the JSON error body of every other
/// answer instead of an empty one. Such an answer is recognised as what no
/// route sends: a 4xx or 5xx head without `content-type` and with
/// `content-length: 0`, written alone.
struct JsonErrors<S> {
    inner: S,
    /// The replacement being written, how much of it is written, and how
    /// many bytes of the caller's buffer it stands for.
    pending: Option<(Vec<u8>, usize, usize)>,
}

impl<S> JsonErrors<S> {
    fn new(inner: S) -> JsonErrors<S> {
        JsonErrors {
            inner,
            pending: None,
        }
    }
}

/// The JSON answer that replaces hyper's empty one, when `buf` is one.
fn json_error_answer(buf: &[u8]) -> Option<Vec<u8>> {
    let text = std::str::from_utf8(buf).ok()?;
    let head = text.strip_suffix("\r\n\r\n")?;
    if head.contains("\r\n\r\n") {
        return None;
    }
    let mut lines = head.split("\r\n");
    let status_line = lines.next()?;
    let mut parts = status_line.splitn(3, ' ');
    let (version, code, reason) = (parts.next()?, parts.next()?, parts.next().unwrap_or(""));
    let status: u16 = code.parse().ok()?;
    if !version.starts_with("HTTP/1.") || !(400..600).contains(&status) {
        return None;
    }
    let headers: Vec<(String, &str)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim()))
        .collect();
    let empty = headers
        .iter()
        .any(|(k, v)| k == "content-length" && *v == "0");
    if !empty || headers.iter().any(|(k, _)| k == "content-type") {
        return None;
    }
    let message = match status {
        431 => "the request has too many header fields, or one too large".to_string(),
        414 => "the request line is too long".to_string(),
        505 => "this server speaks HTTP/1.1 (and 1.0)".to_string(),
        s if s >= 500 => format!("the request could not be served ({status} {reason})"),
        _ => "the request is not valid HTTP/1.1 (its request line or header fields cannot be read)"
            .to_string(),
    };
    let code = match status {
        414 => "uri_too_long",
        s if s >= 500 => "internal",
        _ => "bad_request",
    };
    let body =
        serde_json::json!({"error": {"code": code, "message": message, "field": null}}).to_string();
    let mut out = format!("{status_line}\r\n");
    for (k, v) in &headers {
        if k != "content-length" {
            out.push_str(&format!("{k}: {v}\r\n"));
        }
    }
    out.push_str(&format!(
        "content-type: application/json\r\ncontent-length: {}\r\n\r\n{body}",
        body.len()
    ));
    Some(out.into_bytes())
}

impl<S: tokio::io::AsyncRead + Unpin> tokio::io::AsyncRead for JsonErrors<S> {
    fn poll_read(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
        buf: &mut tokio::io::ReadBuf<'_>,
    ) -> std::task::Poll<std::io::Result<()>> {
        std::pin::Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<S: tokio::io::AsyncWrite + Unpin> JsonErrors<S> {
    /// Writes what is left of the replacement; the caller's bytes it stood
    /// for once it is all written.
    fn poll_pending(
        &mut self,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<std::io::Result<Option<usize>>> {
        use std::task::Poll;
        while let Some((bytes, written, stands_for)) = &mut self.pending {
            if *written == bytes.len() {
                let n = *stands_for;
                self.pending = None;
                return Poll::Ready(Ok(Some(n)));
            }
            match std::pin::Pin::new(&mut self.inner).poll_write(cx, &bytes[*written..]) {
                Poll::Ready(Ok(0)) => {
                    return Poll::Ready(Err(std::io::ErrorKind::WriteZero.into()))
                }
                Poll::Ready(Ok(n)) => *written += n,
                Poll::Ready(Err(e)) => return Poll::Ready(Err(e)),
                Poll::Pending => return Poll::Pending,
            }
        }
        Poll::Ready(Ok(None))
    }
}

impl<S: tokio::io::AsyncWrite + Unpin> tokio::io::AsyncWrite for JsonErrors<S> {
    fn poll_write(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
        buf: &[u8],
    ) -> std::task::Poll<std::io::Result<usize>> {
        use std::task::Poll;
        if self.pending.is_none() {
            match json_error_answer(buf) {
                Some(answer) => self.pending = Some((answer, 0, buf.len())),
                None => return std::pin::Pin::new(&mut self.inner).poll_write(cx, buf),
            }
        }
        match self.poll_pending(cx) {
            Poll::Ready(Ok(Some(n))) => Poll::Ready(Ok(n)),
            Poll::Ready(Ok(None)) => Poll::Ready(Ok(0)),
            Poll::Ready(Err(e)) => Poll::Ready(Err(e)),
            Poll::Pending => Poll::Pending,
        }
    }

    fn poll_flush(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<std::io::Result<()>> {
        if let std::task::Poll::Ready(Err(e)) = self.poll_pending(cx) {
            return std::task::Poll::Ready(Err(e));
        }
        if self.pending.is_some() {
            return std::task::Poll::Pending;
        }
        std::pin::Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<std::io::Result<()>> {
        if let std::task::Poll::Ready(Err(e)) = self.poll_pending(cx) {
            return std::task::Poll::Ready(Err(e));
        }
        if self.pending.is_some() {
            return std::task::Poll::Pending;
        }
        std::pin::Pin::new(&mut self.inner).poll_shutdown(cx)
    }

    // Not vectored: hyper then writes a head and its (empty) body as one
    // buffer, which is how an answer of its own is recognised.
    fn is_write_vectored(&self) -> bool {
        false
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
            let conn = builder.serve_connection(TokioIo::new(JsonErrors::new(stream)), service);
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

#[cfg(test)]
mod tests {
    use super::json_error_answer;

    #[test]
    fn only_hypers_own_empty_error_answers_get_a_json_body() {
        let hyper = b"HTTP/1.1 431 Request Header Fields Too Large\r\nconnection: close\r\ncontent-length: 0\r\ndate: Mon, 21 Dec 2026 15:29:51 GMT\r\n\r\n";
        let out = String::from_utf8(json_error_answer(hyper).expect("replaced")).expect("utf-8");
        let (head, body) = out.split_once("\r\n\r\n").expect("head and body");
        assert!(head.starts_with("HTTP/1.1 431 "), "{head}");
        assert!(
            head.contains("connection: close") && head.contains("content-type: application/json")
        );
        assert!(
            head.contains(&format!("content-length: {}", body.len())),
            "{head}"
        );
        let v: serde_json::Value = serde_json::from_str(body).expect("json");
        assert_eq!(v["error"]["code"], "bad_request");
        // An application's answers are left alone: with a type, with a
        // body, a success, or more than a head.
        for other in [
            &b"HTTP/1.1 400 Bad Request\r\ncontent-type: application/json\r\ncontent-length: 0\r\n\r\n"[..],
            b"HTTP/1.1 400 Bad Request\r\ncontent-length: 2\r\n\r\n",
            b"HTTP/1.1 204 No Content\r\ncontent-length: 0\r\n\r\n",
            b"HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n\r\nHTTP/1.1 200 OK\r\n\r\n",
            b"data: {}\n\n",
        ] {
            assert_eq!(json_error_answer(other), None, "{}", String::from_utf8_lossy(other));
        }
    }
}
