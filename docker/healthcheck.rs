//! The image's health check: `raceline-healthcheck [ADDR]` asks
//! `GET /healthz` of `ADDR` (`127.0.0.1:8080` unless given, a worker's
//! `--metrics-addr` for a worker) and exits 0 on `200`, 1 otherwise. The
//! image has no shell and no curl (it is `FROM scratch`), so this is a
//! program of its own: the standard library only, built by `rustc` alone
//! (docker/rootfs.sh), not a target of the crate.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::process::ExitCode;
use std::time::Duration;

const TIMEOUT: Duration = Duration::from_secs(3);

fn status_of(addr: SocketAddr, host: &str) -> Result<u16, String> {
    let mut stream =
        TcpStream::connect_timeout(&addr, TIMEOUT).map_err(|e| format!("connect {addr}: {e}"))?;
    stream
        .set_read_timeout(Some(TIMEOUT))
        .and_then(|()| stream.set_write_timeout(Some(TIMEOUT)))
        .map_err(|e| format!("timeouts: {e}"))?;
    let request = format!("GET /healthz HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n");
    stream
        .write_all(request.as_bytes())
        .map_err(|e| format!("send: {e}"))?;
    let mut head = Vec::new();
    let mut buf = [0u8; 512];
    while !head.windows(2).any(|w| w == b"\r\n") {
        let n = stream.read(&mut buf).map_err(|e| format!("read: {e}"))?;
        if n == 0 || head.len() > 4096 {
            break;
        }
        head.extend_from_slice(&buf[..n]);
    }
    let line = String::from_utf8_lossy(&head);
    line.split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| format!("no HTTP status line: {:?}", line.lines().next()))
}

fn main() -> ExitCode {
    let target = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "127.0.0.1:8080".into());
    let addr = match target.to_socket_addrs().map(|mut a| a.next()) {
        Ok(Some(a)) => a,
        _ => {
            eprintln!("raceline-healthcheck: {target:?} is no HOST:PORT");
            return ExitCode::from(2);
        }
    };
    match status_of(addr, &target) {
        Ok(200) => ExitCode::SUCCESS,
        Ok(code) => {
            eprintln!("raceline-healthcheck: GET http://{target}/healthz: {code}");
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("raceline-healthcheck: GET http://{target}/healthz: {e}");
            ExitCode::FAILURE
        }
    }
}
