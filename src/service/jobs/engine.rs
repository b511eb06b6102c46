//! The job engine: a bounded queue in the store, the live jobs of this
//! process (cancellation flags, the broadcast of progress events to
//! subscribers), and what the API asks of it: submit, look up, list,
//! cancel, subscribe, shut down.

use crate::optimize::Evaluation;
use crate::service::job::{JobEnd, JobRow, JobSpec, JobStatus, NewJob};
use crate::service::store::{JobStore, StoreError};
use serde_json::json;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::broadcast;
use uuid::Uuid;

/// What the engine refuses, or could not do.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// The process is shutting down and takes no new jobs.
    #[error("the server is shutting down")]
    ShuttingDown,
    /// The queue is full; retry after the given seconds.
    #[error("the job queue is full; retry in {0} s")]
    QueueFull(u64),
    /// No such job.
    #[error("no job {0}")]
    NotFound(Uuid),
    /// The job has ended; it cannot be cancelled.
    #[error("job {id} has already ended ({status})")]
    Ended {
        /// The job.
        id: Uuid,
        /// How it ended.
        status: JobStatus,
    },
    /// The store failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// What a live subscriber of a job receives.
#[derive(Clone, Debug)]
pub enum Signal {
    /// A new progress event, as stored.
    Event {
        /// Sequence number (the evaluation's index).
        seq: u64,
        /// The event JSON.
        data: Arc<str>,
    },
    /// The job ended with this status.
    End(JobStatus),
}

/// Why a job's cancel flag was raised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub(super) enum Interrupt {
    None = 0,
    Cancel = 1,
    TimeLimit = 2,
    Shutdown = 3,
    Storage = 4,
    /// Another worker took the job over: this one stops and writes nothing.
    LeaseLost = 5,
}

/// The live side of a queued or running job.
pub struct JobHandle {
    pub(super) cancel: AtomicBool,
    pub(super) reason: AtomicU8,
    pub(super) events: broadcast::Sender<Signal>,
}

impl JobHandle {
    pub(super) fn new() -> JobHandle {
        JobHandle {
            cancel: AtomicBool::new(false),
            reason: AtomicU8::new(Interrupt::None as u8),
            events: broadcast::channel(1024).0,
        }
    }

    /// Raises the cancel flag, keeping the first reason given; except that a
    /// client's cancel wins over a shutdown, so that a job cancelled while the
    /// server drains is not resumed at the next start.
    pub(super) fn interrupt(&self, reason: Interrupt) {
        if reason == Interrupt::LeaseLost {
            self.reason.store(reason as u8, Ordering::SeqCst);
        } else if reason == Interrupt::Cancel {
            let _ = self.reason.compare_exchange(
                Interrupt::Shutdown as u8,
                reason as u8,
                Ordering::SeqCst,
                Ordering::SeqCst,
            );
        }
        let _ = self.reason.compare_exchange(
            Interrupt::None as u8,
            reason as u8,
            Ordering::SeqCst,
            Ordering::SeqCst,
        );
        self.cancel.store(true, Ordering::SeqCst);
    }

    pub(super) fn reason(&self) -> Interrupt {
        match self.reason.load(Ordering::SeqCst) {
            1 => Interrupt::Cancel,
            2 => Interrupt::TimeLimit,
            3 => Interrupt::Shutdown,
            4 => Interrupt::Storage,
            5 => Interrupt::LeaseLost,
            _ => Interrupt::None,
        }
    }
}

/// Upper bounds of the evaluation latency histogram (s).
pub const LATENCY_BUCKETS_S: [f64; 12] = [
    0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0,
];

/// Counters for `/metrics`, since the process started.
#[derive(Default)]
pub struct Metrics {
    /// Evaluations made (replayed ones not counted).
    pub evaluations: AtomicU64,
    /// Cumulative histogram counts per bucket of [`LATENCY_BUCKETS_S`].
    pub latency_buckets: [AtomicU64; 12],
    /// Sum of evaluation latencies (microseconds).
    pub latency_sum_us: AtomicU64,
    /// Jobs accepted.
    pub jobs_submitted: AtomicU64,
    /// Submissions refused because the queue was full.
    pub jobs_rejected: AtomicU64,
}

impl Metrics {
    pub(super) fn observe_latency(&self, seconds: f64) {
        self.evaluations.fetch_add(1, Ordering::Relaxed);
        self.latency_sum_us
            .fetch_add((seconds * 1e6) as u64, Ordering::Relaxed);
        for (i, b) in LATENCY_BUCKETS_S.iter().enumerate() {
            if seconds <= *b {
                self.latency_buckets[i].fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// Server-side bounds on every job.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Largest `initial + iterations`.
    pub max_evaluations: usize,
    /// Wall time after which a job is stopped (s).
    pub max_job_seconds: f64,
    /// How long a worker's claim on a job holds without a heartbeat; a
    /// job whose worker died is taken over after it.
    pub lease: Duration,
}

/// The end of a job that the database did not take (it could not be
/// written): served from memory, and stored once the database takes writes.
#[derive(Clone, Debug)]
pub(super) struct UnstoredEnd {
    pub(super) attempt: u64,
    pub(super) end: JobEnd,
    pub(super) finished_at: f64,
    /// Its worker is storing it: the store keeper leaves it alone (both
    /// would write it, and the second find it no longer the attempt's).
    pub(super) storing: bool,
}

/// A stored job as it ended, when its end is still in memory.
pub(super) fn overlay(mut row: JobRow, end: Option<&UnstoredEnd>) -> JobRow {
    if let Some(end) = end {
        row.status = end.end.status;
        row.finished_at = Some(end.finished_at);
        row.error_code = end.end.error.as_ref().map(|e| e.0.clone());
        row.error_message = end.end.error.as_ref().map(|e| e.1.clone());
        row.has_result = end.end.result.is_some();
        if let Some(best) = end.end.best_lap_time_s {
            row.best_lap_time_s = Some(best);
        }
    }
    row
}

/// Queue, workers and live jobs.
pub struct Engine {
    pub(super) store: Arc<dyn JobStore>,
    /// Bumped on every submission; idle workers wait for a change (or poll).
    pub(super) submissions: Mutex<u64>,
    pub(super) available: Condvar,
    /// Slots taken by submissions that are being stored.
    pub(super) reserved: Mutex<usize>,
    pub(super) capacity: usize,
    pub(super) handles: Mutex<HashMap<Uuid, Arc<JobHandle>>>,
    pub(super) unstored: Mutex<HashMap<Uuid, UnstoredEnd>>,
    pub(super) stopping: AtomicBool,
    pub(super) running: AtomicUsize,
    pub(super) workers: usize,
    /// Who this process's workers are in the store's leases.
    pub(super) owner: String,
    /// Bounds on every job.
    pub limits: Limits,
    /// Counters for `/metrics`.
    pub metrics: Metrics,
}

pub(super) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The name of this process in leases: host and process id.
pub(super) fn process_name() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|| "localhost".into());
    format!("{host}:{}", std::process::id())
}

impl Engine {
    /// An engine over `store` with a queue of `capacity` jobs and `workers`
    /// worker threads (0: this process only takes and serves jobs).
    pub fn new(
        store: Arc<dyn JobStore>,
        capacity: usize,
        workers: usize,
        limits: Limits,
    ) -> Engine {
        Engine {
            store,
            submissions: Mutex::new(0),
            available: Condvar::new(),
            reserved: Mutex::new(0),
            capacity,
            handles: Mutex::new(HashMap::new()),
            unstored: Mutex::new(HashMap::new()),
            stopping: AtomicBool::new(false),
            running: AtomicUsize::new(0),
            workers,
            owner: process_name(),
            limits,
            metrics: Metrics::default(),
        }
    }

    /// The store.
    pub fn store(&self) -> &dyn JobStore {
        &*self.store
    }

    /// Jobs waiting for a worker, in the store (of every node).
    pub fn queue_depth(&self) -> Result<u64, StoreError> {
        self.store.queue_depth()
    }

    /// Jobs being run by this process right now.
    pub fn running(&self) -> usize {
        self.running.load(Ordering::SeqCst)
    }

    /// Worker threads of this process.
    pub fn workers(&self) -> usize {
        self.workers
    }

    /// Whether a shutdown has begun.
    pub fn is_stopping(&self) -> bool {
        self.stopping.load(Ordering::SeqCst)
    }

    /// One job as clients see it: as stored, or as it ended when the
    /// database could not take its end.
    pub fn job(&self, id: Uuid) -> Result<Option<JobRow>, StoreError> {
        // The ends in memory are read before the database: an end leaves
        // memory only once it is stored, so one of the two has it.
        let end = lock(&self.unstored).get(&id).cloned();
        let row = self.store.job(id)?;
        Ok(row.map(|r| overlay(r, end.as_ref())))
    }

    /// One job as clients see it, or [`EngineError::NotFound`].
    pub fn job_found(&self, id: Uuid) -> Result<JobRow, EngineError> {
        self.job(id)?.ok_or(EngineError::NotFound(id))
    }

    /// Jobs newest first as clients see them, and how many match in all.
    pub fn list(
        &self,
        status: Option<JobStatus>,
        limit: u64,
        offset: u64,
    ) -> Result<(Vec<JobRow>, u64), StoreError> {
        let ends = lock(&self.unstored).clone();
        let (rows, total) = self.store.list(status, limit, offset)?;
        Ok((
            rows.into_iter()
                .map(|r| {
                    let end = ends.get(&r.id);
                    overlay(r, end)
                })
                .collect(),
            total,
        ))
    }

    /// A job's result JSON: from memory while its end is not stored yet,
    /// else from the database.
    pub fn result(&self, id: Uuid) -> Result<Option<String>, StoreError> {
        let end = lock(&self.unstored).get(&id).map(|e| e.end.result.clone());
        match end {
            Some(result) => Ok(result),
            None => self.store.result(id),
        }
    }

    /// The stored evaluations of a job after `after`, as progress events
    /// `(seq, JSON)`, at most `limit`.
    pub fn events_after(
        &self,
        id: Uuid,
        after: Option<u64>,
        limit: u64,
    ) -> Result<Vec<(u64, String)>, StoreError> {
        Ok(self
            .store
            .evaluations_after(id, after, limit)?
            .iter()
            .map(|e| (e.index as u64, event_json(e)))
            .collect())
    }

    /// Jobs whose end is waiting for the database.
    pub fn unstored_ends(&self) -> usize {
        lock(&self.unstored).len()
    }

    /// Re-queues the jobs a previous process left running (a store of its
    /// own; a shared one leaves them to their leases); returns the jobs queued.
    pub fn recover(&self) -> Result<u64, StoreError> {
        let queued = self.store.recover()?;
        self.wake_workers();
        Ok(queued)
    }

    pub(super) fn wake_workers(&self) {
        *lock(&self.submissions) += 1;
        self.available.notify_all();
    }

    /// Stores and enqueues a validated job (blocking: call off the async threads).
    pub fn submit(&self, spec: &JobSpec) -> Result<Uuid, EngineError> {
        if self.is_stopping() {
            return Err(EngineError::ShuttingDown);
        }
        let queued = self.store.queue_depth()? as usize;
        {
            let mut reserved = lock(&self.reserved);
            if queued + *reserved >= self.capacity {
                self.metrics.jobs_rejected.fetch_add(1, Ordering::Relaxed);
                // A rough wait: one job's turn per worker.
                return Err(EngineError::QueueFull(
                    (2 * queued / self.workers.max(1)).clamp(1, 60) as u64,
                ));
            }
            *reserved += 1;
        }
        let id = Uuid::new_v4();
        // Live subscribers of this process follow through the handle; on a
        // shared store the job may run anywhere, and followers read the store.
        if !self.store.is_shared() {
            lock(&self.handles).insert(id, Arc::new(JobHandle::new()));
        }
        let request = spec.to_stored();
        let inserted = self.store.insert_job(&NewJob {
            id,
            track: &spec.track.name,
            vehicle: &spec.vehicle.name,
            request: &request,
            total: spec.evaluation_budget() as u64,
        });
        *lock(&self.reserved) -= 1;
        if let Err(e) = inserted {
            lock(&self.handles).remove(&id);
            return Err(e.into());
        }
        self.metrics.jobs_submitted.fetch_add(1, Ordering::Relaxed);
        self.wake_workers();
        Ok(id)
    }

    /// Cancels a queued job at once, or stops a running one before its next
    /// evaluation: by its flag when it runs in this process, else by a
    /// request in the store that its worker's heartbeat reads. Returns the
    /// status after the call.
    pub fn cancel(&self, id: Uuid) -> Result<JobStatus, EngineError> {
        let row = self.job_found(id)?;
        if row.status.is_terminal() {
            return Err(EngineError::Ended {
                id,
                status: row.status,
            });
        }
        if row.status == JobStatus::Running && self.interrupt_local(id) {
            // The flag needs no write: a running job stops even while the
            // database is unavailable.
            return Ok(JobStatus::Running);
        }
        if self.store.cancel_queued(id)? {
            if let Some(h) = lock(&self.handles).remove(&id) {
                let _ = h.events.send(Signal::End(JobStatus::Cancelled));
            }
            return Ok(JobStatus::Cancelled);
        }
        // Claimed in the meantime, by this process or another.
        if self.interrupt_local(id) || self.store.request_cancel(id)? {
            return Ok(JobStatus::Running);
        }
        // Neither queued nor running: requeued by a shutdown in the meantime,
        // or ended.
        if self.store.cancel_queued(id)? {
            return Ok(JobStatus::Cancelled);
        }
        Ok(self.job_found(id)?.status)
    }

    /// Raises the cancel flag of a job of this process; false when it has none.
    pub(super) fn interrupt_local(&self, id: Uuid) -> bool {
        match lock(&self.handles).get(&id) {
            Some(h) => {
                h.interrupt(Interrupt::Cancel);
                true
            }
            None => false,
        }
    }

    /// A receiver of the job's live signals; None when the job is not live
    /// in this process (ended, unknown, or on a shared store, where
    /// followers read the store).
    pub fn subscribe(&self, id: Uuid) -> Option<broadcast::Receiver<Signal>> {
        if self.store.is_shared() {
            return None;
        }
        lock(&self.handles).get(&id).map(|h| h.events.subscribe())
    }

    /// Stops claiming queued jobs; running ones go on.
    pub fn begin_shutdown(&self) {
        self.stopping.store(true, Ordering::SeqCst);
        self.wake_workers();
    }

    /// Interrupts every running job; they go back to the queue in the
    /// database and resume from their stored evaluations (at the next start,
    /// or on another worker of a shared store).
    pub fn interrupt_running(&self) {
        for h in lock(&self.handles).values() {
            h.interrupt(Interrupt::Shutdown);
        }
    }

    /// Shuts down: stops claiming, lets running jobs finish for up to
    /// `within`, then interrupts them (they go back to the queue).
    pub fn drain(&self, within: Duration) {
        self.begin_shutdown();
        let deadline = Instant::now() + within;
        while self.running() > 0 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(50));
        }
        if self.running() > 0 {
            tracing::info!(
                running = self.running(),
                "interrupting running jobs; they resume from their stored evaluations"
            );
            self.interrupt_running();
        }
    }
}

/// The progress event of one evaluation, as stored and streamed; in a
/// comparison it names the arm, trial and seed of its run.
pub fn event_json(e: &Evaluation) -> String {
    let mut v = json!({
        "seq": e.index,
        "evaluation": e,
        "lap_time_s": e.lap_time_s,
        "best_lap_time_s": e.best_lap_time_s,
        "elapsed_s": e.wall_time_s,
    });
    if let Some(run) = &e.run {
        v["arm"] = json!(run.arm);
        v["trial"] = json!(run.trial);
        v["seed"] = json!(run.seed);
    }
    v.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_clients_cancel_wins_over_a_shutdown_but_not_over_a_time_limit() {
        let h = JobHandle::new();
        h.interrupt(Interrupt::Shutdown);
        h.interrupt(Interrupt::Cancel);
        assert_eq!(h.reason(), Interrupt::Cancel);
        assert!(h.cancel.load(Ordering::SeqCst));
        let h = JobHandle::new();
        h.interrupt(Interrupt::Cancel);
        h.interrupt(Interrupt::Shutdown);
        assert_eq!(h.reason(), Interrupt::Cancel);
        let h = JobHandle::new();
        h.interrupt(Interrupt::TimeLimit);
        h.interrupt(Interrupt::Cancel);
        assert_eq!(h.reason(), Interrupt::TimeLimit);
    }
}
