//! The log of `raceline serve` and `raceline worker`: `tracing` events as
//! text lines on standard error, written by a thread of their own.
//!
//! A thread that logs never waits for standard error and never fails
//! because of it: each formatted line goes into a bounded queue
//! ([`QUEUE_LINES`]) that one writer thread empties. A line that finds the
//! queue full (standard error is slow or blocked: a pipe nobody reads) or
//! that the writer cannot write (a full disk, a closed descriptor) is
//! dropped and counted; `/healthz` and `/metrics` say how many, and whether
//! the last write succeeded. (tracing-subscriber's own writer reports a
//! failed write with `eprintln!`, which panics when standard error fails:
//! the thread that logged died with it.)

use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::sync::OnceLock;

/// Lines that may wait for the writer thread; more are dropped.
pub const QUEUE_LINES: usize = 4096;

/// Lines dropped since the process started.
static DROPPED: AtomicU64 = AtomicU64::new(0);
/// Lines written since the process started.
static WRITTEN: AtomicU64 = AtomicU64::new(0);
/// The last write to the log failed.
static FAILING: AtomicBool = AtomicBool::new(false);

/// The state of the log, for `/healthz` and `/metrics`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LogHealth {
    /// Whether the last line written reached the log.
    pub writable: bool,
    /// Lines dropped since the start: the log could not be written, or its
    /// queue was full.
    pub dropped_lines: u64,
    /// Lines written since the start.
    pub written_lines: u64,
}

/// The state of this process's log.
pub fn health() -> LogHealth {
    LogHealth {
        writable: !FAILING.load(Ordering::Relaxed),
        dropped_lines: DROPPED.load(Ordering::Relaxed),
        written_lines: WRITTEN.load(Ordering::Relaxed),
    }
}

/// The sending side of the log's queue: what each event is written to.
#[derive(Clone)]
pub struct LogQueue(SyncSender<Vec<u8>>);

impl Write for LogQueue {
    /// Queues the line (tracing-subscriber writes each event in one call);
    /// it never fails and never waits.
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self.0.try_send(buf.to_vec()) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                DROPPED.fetch_add(1, Ordering::Relaxed);
            }
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Starts the thread that writes queued lines to `out`; the queue's sender.
pub fn spawn_writer<W: Write + Send + 'static>(mut out: W, capacity: usize) -> LogQueue {
    let (tx, rx) = sync_channel::<Vec<u8>>(capacity);
    let spawned = std::thread::Builder::new()
        .name("raceline-log".into())
        .spawn(move || {
            for line in rx {
                match out.write_all(&line).and_then(|()| out.flush()) {
                    Ok(()) => {
                        WRITTEN.fetch_add(1, Ordering::Relaxed);
                        FAILING.store(false, Ordering::Relaxed);
                    }
                    Err(_) => {
                        DROPPED.fetch_add(1, Ordering::Relaxed);
                        FAILING.store(true, Ordering::Relaxed);
                    }
                }
            }
        });
    if spawned.is_err() {
        // No writer: every line is dropped (and counted) at the queue.
        FAILING.store(true, Ordering::Relaxed);
    }
    LogQueue(tx)
}

/// Installs the log of `serve` and `worker`: the level from `RUST_LOG`
/// (default `info`), colours when standard error is a terminal, lines
/// written by the writer thread. A second call changes nothing.
pub fn init() {
    static QUEUE: OnceLock<LogQueue> = OnceLock::new();
    let queue = QUEUE
        .get_or_init(|| spawn_writer(std::io::stderr(), QUEUE_LINES))
        .clone();
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(move || queue.clone())
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .log_internal_errors(false)
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Barrier};

    /// A log that fails every write, as a full disk does.
    struct Full;
    impl Write for Full {
        fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
            Err(std::io::Error::from_raw_os_error(28))
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// A log whose writes wait until the barrier is passed (a pipe nobody reads).
    struct Blocked(Arc<Barrier>);
    impl Write for Blocked {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.wait();
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    // One test: the counters are the process's.
    #[test]
    fn lines_the_log_cannot_take_are_dropped_and_counted_without_waiting() {
        let before = health().dropped_lines;
        let mut full = spawn_writer(Full, 8);
        for _ in 0..5 {
            assert_eq!(full.write(b"line\n").expect("never fails"), 5);
        }
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while health().dropped_lines < before + 5 {
            assert!(std::time::Instant::now() < deadline, "{:?}", health());
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(!health().writable);

        // The writer is stuck on its first line: one more fills the
        // queue of 1, and the 10 after it are dropped at once.
        let barrier = Arc::new(Barrier::new(2));
        let mut blocked = spawn_writer(Blocked(Arc::clone(&barrier)), 1);
        let before = health().dropped_lines;
        blocked.write_all(b"first\n").expect("queued");
        std::thread::sleep(std::time::Duration::from_millis(50));
        blocked.write_all(b"second\n").expect("queued");
        for _ in 0..10 {
            blocked.write_all(b"more\n").expect("dropped, not an error");
        }
        assert_eq!(health().dropped_lines, before + 10);
        barrier.wait();
        barrier.wait();
    }
}
