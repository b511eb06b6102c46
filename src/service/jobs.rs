//! The job engine: a bounded queue, worker threads that run the optimiser
//! off the async runtime, cancellation flags, and the broadcast of progress
//! events to live subscribers.

use super::error::ApiError;
use super::input::JobSpec;
use super::store::{JobRow, JobStatus, NewJob, Store};
use crate::optimize::{Evaluation, Optimization, OptimizeError, OptimizeResult};
use serde_json::json;
use std::collections::{HashMap, VecDeque};
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::broadcast;
use uuid::Uuid;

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
enum Interrupt {
    None = 0,
    Cancel = 1,
    TimeLimit = 2,
    Shutdown = 3,
    Storage = 4,
}

/// The live side of a queued or running job.
pub struct JobHandle {
    cancel: AtomicBool,
    reason: AtomicU8,
    events: broadcast::Sender<Signal>,
}

impl JobHandle {
    fn new() -> JobHandle {
        JobHandle {
            cancel: AtomicBool::new(false),
            reason: AtomicU8::new(Interrupt::None as u8),
            events: broadcast::channel(1024).0,
        }
    }

    /// Raises the cancel flag, keeping the first reason given; except that a
    /// client's cancel wins over a shutdown, so that a job cancelled while the
    /// server drains is not resumed at the next start.
    fn interrupt(&self, reason: Interrupt) {
        if reason == Interrupt::Cancel {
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

    fn reason(&self) -> Interrupt {
        match self.reason.load(Ordering::SeqCst) {
            1 => Interrupt::Cancel,
            2 => Interrupt::TimeLimit,
            3 => Interrupt::Shutdown,
            4 => Interrupt::Storage,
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
    fn observe_latency(&self, seconds: f64) {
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
}

#[derive(Default)]
struct Queue {
    ids: VecDeque<Uuid>,
    /// Slots taken by submissions that are being stored.
    reserved: usize,
}

/// The end of a job that the database did not take (it could not be
/// written): served from memory, and stored once the database takes writes.
#[derive(Clone, Debug)]
struct UnstoredEnd {
    status: JobStatus,
    result: Option<String>,
    error: Option<(String, String)>,
    finished_at: f64,
}

/// A stored job as it ended, when its end is still in memory.
fn overlay(mut row: JobRow, end: Option<&UnstoredEnd>) -> JobRow {
    if let Some(end) = end {
        row.status = end.status;
        row.finished_at = Some(end.finished_at);
        row.error_code = end.error.as_ref().map(|e| e.0.clone());
        row.error_message = end.error.as_ref().map(|e| e.1.clone());
        row.has_result = end.result.is_some();
    }
    row
}

/// Queue, workers and live jobs.
pub struct Engine {
    store: Arc<Store>,
    queue: Mutex<Queue>,
    available: Condvar,
    capacity: usize,
    handles: Mutex<HashMap<Uuid, Arc<JobHandle>>>,
    unstored: Mutex<HashMap<Uuid, UnstoredEnd>>,
    stopping: AtomicBool,
    running: AtomicUsize,
    workers: usize,
    /// Bounds on every job.
    pub limits: Limits,
    /// Counters for `/metrics`.
    pub metrics: Metrics,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Engine {
    /// An engine over `store` with a queue of `capacity` jobs.
    pub fn new(store: Arc<Store>, capacity: usize, workers: usize, limits: Limits) -> Engine {
        Engine {
            store,
            queue: Mutex::new(Queue::default()),
            available: Condvar::new(),
            capacity,
            handles: Mutex::new(HashMap::new()),
            unstored: Mutex::new(HashMap::new()),
            stopping: AtomicBool::new(false),
            running: AtomicUsize::new(0),
            workers,
            limits,
            metrics: Metrics::default(),
        }
    }

    /// The database.
    pub fn store(&self) -> &Store {
        &self.store
    }

    /// Jobs waiting in the queue.
    pub fn queue_depth(&self) -> usize {
        lock(&self.queue).ids.len()
    }

    /// Jobs being run right now.
    pub fn running(&self) -> usize {
        self.running.load(Ordering::SeqCst)
    }

    /// Worker threads.
    pub fn workers(&self) -> usize {
        self.workers
    }

    /// Whether a shutdown has begun.
    pub fn is_stopping(&self) -> bool {
        self.stopping.load(Ordering::SeqCst)
    }

    /// One job as clients see it: as stored, or as it ended when the
    /// database could not take its end.
    pub fn job(&self, id: Uuid) -> Result<Option<JobRow>, String> {
        // The ends in memory are read before the database: an end leaves
        // memory only once it is stored, so one of the two has it.
        let end = lock(&self.unstored).get(&id).cloned();
        let row = self.store.job(id)?;
        Ok(row.map(|r| overlay(r, end.as_ref())))
    }

    /// Jobs newest first as clients see them, and how many match in all.
    pub fn list(
        &self,
        status: Option<JobStatus>,
        limit: u64,
        offset: u64,
    ) -> Result<(Vec<JobRow>, u64), String> {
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
    pub fn result(&self, id: Uuid) -> Result<Option<String>, String> {
        let end = lock(&self.unstored).get(&id).map(|e| e.result.clone());
        match end {
            Some(result) => Ok(result),
            None => self.store.result(id),
        }
    }

    /// Jobs whose end is waiting for the database.
    pub fn unstored_ends(&self) -> usize {
        lock(&self.unstored).len()
    }

    /// Starts the thread that watches the database while it cannot be
    /// written: it probes it, and stores the ends of jobs kept in memory
    /// once it takes writes again. It stops after a shutdown.
    pub fn start_store_keeper(self: &Arc<Self>) -> std::thread::JoinHandle<()> {
        let engine = Arc::clone(self);
        std::thread::Builder::new()
            .name("raceline-store-keeper".into())
            .spawn(move || loop {
                let stopping = engine.is_stopping();
                if !engine.store.health().writable {
                    let _ = engine.store.probe();
                }
                if engine.store.health().writable {
                    engine.store_unstored_ends();
                }
                if stopping {
                    return;
                }
                std::thread::sleep(Duration::from_millis(250));
            })
            .expect("spawning the store keeper thread")
    }

    fn store_unstored_ends(&self) {
        let pending: Vec<(Uuid, UnstoredEnd)> = lock(&self.unstored)
            .iter()
            .map(|(id, e)| (*id, e.clone()))
            .collect();
        for (id, end) in pending {
            let error = end.error.as_ref().map(|(c, m)| (c.as_str(), m.as_str()));
            if self
                .store
                .finish(id, end.status, end.result.as_deref(), error)
                .is_ok()
            {
                tracing::info!(%id, status = end.status.as_str(), "stored the end of a job kept in memory");
                lock(&self.unstored).remove(&id);
            }
        }
    }

    /// Ends a job: its end is served from memory at once (followers get
    /// their final event without waiting for the database), then stored;
    /// when the database does not take it, it stays in memory until it does.
    fn record_end(
        &self,
        id: Uuid,
        handle: &JobHandle,
        status: JobStatus,
        result: Option<String>,
        error: Option<(String, String)>,
    ) {
        lock(&self.unstored).insert(
            id,
            UnstoredEnd {
                status,
                result: result.clone(),
                error: error.clone(),
                finished_at: super::store::now_unix(),
            },
        );
        self.end(id, handle, status);
        let error_ref = error.as_ref().map(|(c, m)| (c.as_str(), m.as_str()));
        match self.store.finish(id, status, result.as_deref(), error_ref) {
            Ok(()) => {
                lock(&self.unstored).remove(&id);
            }
            Err(e) => {
                tracing::error!(%id, error = %e, "cannot store the end of a job; kept in memory until the database takes writes");
                // A storage failure is what the client sees when the job
                // had no error of its own.
                if let Some(end) = lock(&self.unstored).get_mut(&id) {
                    if end.status == JobStatus::Failed && end.error.is_none() {
                        end.error = Some(("storage".to_string(), e));
                    }
                }
            }
        }
    }

    /// Starts the worker threads.
    pub fn start_workers(self: &Arc<Self>) -> Vec<std::thread::JoinHandle<()>> {
        (0..self.workers)
            .map(|i| {
                let engine = Arc::clone(self);
                std::thread::Builder::new()
                    .name(format!("raceline-worker-{i}"))
                    .spawn(move || {
                        while let Some(id) = engine.next_job() {
                            engine.run(id);
                        }
                    })
                    .expect("spawning a worker thread")
            })
            .collect()
    }

    /// Re-queues the jobs a previous process left queued or running.
    pub fn recover(&self) -> Result<usize, String> {
        let ids = self.store.recover()?;
        let mut q = lock(&self.queue);
        let mut handles = lock(&self.handles);
        for id in &ids {
            handles.insert(*id, Arc::new(JobHandle::new()));
            q.ids.push_back(*id);
        }
        drop(handles);
        drop(q);
        self.available.notify_all();
        Ok(ids.len())
    }

    /// Stores and enqueues a validated job (blocking: call off the async threads).
    pub fn submit(&self, spec: &JobSpec) -> Result<Uuid, ApiError> {
        if self.is_stopping() {
            return Err(ApiError::Unavailable("the server is shutting down".into()));
        }
        {
            let mut q = lock(&self.queue);
            if q.ids.len() + q.reserved >= self.capacity {
                self.metrics.jobs_rejected.fetch_add(1, Ordering::Relaxed);
                // A rough wait: one job's turn per worker.
                return Err(ApiError::QueueFull(
                    (2 * q.ids.len() / self.workers.max(1)).clamp(1, 60) as u64,
                ));
            }
            q.reserved += 1;
        }
        let id = Uuid::new_v4();
        lock(&self.handles).insert(id, Arc::new(JobHandle::new()));
        let request = spec.to_stored();
        let inserted = self.store.insert_job(&NewJob {
            id,
            track: &spec.track.name,
            vehicle: &spec.vehicle.name,
            request: &request,
            total: spec.options.evaluation_budget() as u64,
        });
        let mut q = lock(&self.queue);
        q.reserved -= 1;
        if let Err(e) = inserted {
            lock(&self.handles).remove(&id);
            return Err(ApiError::storage(e));
        }
        q.ids.push_back(id);
        drop(q);
        self.metrics.jobs_submitted.fetch_add(1, Ordering::Relaxed);
        self.available.notify_one();
        Ok(id)
    }

    /// Cancels a queued job at once, or raises a running job's cancel flag
    /// (it stops before its next evaluation). Returns the status after the call.
    pub fn cancel(&self, id: Uuid) -> Result<JobStatus, ApiError> {
        let row = self
            .job(id)
            .map_err(ApiError::storage)?
            .ok_or_else(|| ApiError::NotFound(format!("no job {id}")))?;
        if row.status.is_terminal() {
            return Err(ApiError::Conflict(format!(
                "job {id} has already ended ({})",
                row.status.as_str()
            )));
        }
        if row.status == JobStatus::Running {
            // The flag needs no write: a running job stops even while the
            // database is unavailable.
            if let Some(h) = lock(&self.handles).get(&id) {
                h.interrupt(Interrupt::Cancel);
                return Ok(JobStatus::Running);
            }
        }
        if self.store.cancel_queued(id).map_err(ApiError::storage)? {
            lock(&self.queue).ids.retain(|j| *j != id);
            if let Some(h) = lock(&self.handles).remove(&id) {
                let _ = h.events.send(Signal::End(JobStatus::Cancelled));
            }
            return Ok(JobStatus::Cancelled);
        }
        if let Some(h) = lock(&self.handles).get(&id) {
            h.interrupt(Interrupt::Cancel);
            return Ok(JobStatus::Running);
        }
        // No live handle: the job was requeued by a shutdown in the meantime.
        if self.store.cancel_queued(id).map_err(ApiError::storage)? {
            lock(&self.queue).ids.retain(|j| *j != id);
            return Ok(JobStatus::Cancelled);
        }
        Ok(JobStatus::Running)
    }

    /// A receiver of the job's live signals; None when the job is not live
    /// (ended, or unknown).
    pub fn subscribe(&self, id: Uuid) -> Option<broadcast::Receiver<Signal>> {
        lock(&self.handles).get(&id).map(|h| h.events.subscribe())
    }

    /// Stops handing out queued jobs; running ones go on.
    pub fn begin_shutdown(&self) {
        self.stopping.store(true, Ordering::SeqCst);
        self.available.notify_all();
    }

    /// Interrupts every running job; they go back to the queue in the
    /// database and resume from their stored evaluations at the next start.
    pub fn interrupt_running(&self) {
        for h in lock(&self.handles).values() {
            h.interrupt(Interrupt::Shutdown);
        }
    }

    fn next_job(&self) -> Option<Uuid> {
        let mut q = lock(&self.queue);
        loop {
            if self.is_stopping() {
                return None;
            }
            if let Some(id) = q.ids.pop_front() {
                return Some(id);
            }
            q = self
                .available
                .wait_timeout(q, Duration::from_secs(1))
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    fn handle(&self, id: Uuid) -> Arc<JobHandle> {
        Arc::clone(
            lock(&self.handles)
                .entry(id)
                .or_insert_with(|| Arc::new(JobHandle::new())),
        )
    }

    fn end(&self, id: Uuid, handle: &JobHandle, status: JobStatus) {
        let _ = handle.events.send(Signal::End(status));
        lock(&self.handles).remove(&id);
    }

    /// Runs one job to its end on the calling (worker) thread.
    fn run(&self, id: Uuid) {
        match self.store.claim(id) {
            Ok(true) => {}
            Ok(false) => return, // cancelled while queued
            Err(e) => {
                // End the job rather than leave it and its followers waiting.
                tracing::error!(%id, error = %e, "cannot claim job");
                let message = format!("the job could not be started: {e}");
                let handle = self.handle(id);
                self.record_end(
                    id,
                    &handle,
                    JobStatus::Failed,
                    None,
                    Some(("storage".into(), message)),
                );
                return;
            }
        }
        self.running.fetch_add(1, Ordering::SeqCst);
        let handle = self.handle(id);
        let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| self.execute(id, &handle)));
        let (status, result, error) = match outcome {
            Ok(Ok(Finished::Requeue)) => {
                tracing::info!(%id, "job interrupted by shutdown; it resumes at the next start");
                // Dropping the handle closes live streams without a final event.
                lock(&self.handles).remove(&id);
                self.running.fetch_sub(1, Ordering::SeqCst);
                return;
            }
            Ok(Ok(Finished::Ended {
                status,
                result,
                error,
            })) => (status, result, error),
            Ok(Err(message)) => (
                JobStatus::Failed,
                None,
                Some(("internal".to_string(), message)),
            ),
            Err(_) => (
                JobStatus::Failed,
                None,
                Some(("internal".to_string(), "the job panicked".to_string())),
            ),
        };
        let result_json = result.and_then(|r| serde_json::to_string(&r).ok());
        tracing::info!(%id, status = status.as_str(), "job ended");
        self.record_end(id, &handle, status, result_json, error);
        self.running.fetch_sub(1, Ordering::SeqCst);
    }

    fn execute(&self, id: Uuid, handle: &JobHandle) -> Result<Finished, String> {
        let row = self
            .store
            .job(id)?
            .ok_or_else(|| format!("job {id} vanished"))?;
        let spec = JobSpec::from_stored(&row.request)?;
        let replay: Vec<Evaluation> = self
            .store
            .events_after(id, None, u64::MAX >> 1)?
            .into_iter()
            .filter_map(|(_, data)| {
                let v: serde_json::Value = serde_json::from_str(&data).ok()?;
                serde_json::from_value(v.get("evaluation")?.clone()).ok()
            })
            .collect();
        if !replay.is_empty() {
            tracing::info!(%id, evaluations = replay.len(), "resuming job from stored evaluations");
        }
        let max_seconds = self.limits.max_job_seconds;
        let mut last = Instant::now();
        let mut first_new = true;
        let mut storage_failure: Option<String> = None;
        let mut observer = |e: &Evaluation| {
            if std::mem::take(&mut first_new) {
                // Events past the first recomputed one are from an earlier
                // attempt whose replay diverged (or that ran further): drop them.
                if let Err(err) = self.store.truncate_events(id, e.index as u64) {
                    tracing::error!(%id, error = %err, "cannot drop stale events; stopping the job");
                    storage_failure.get_or_insert(err);
                    handle.interrupt(Interrupt::Storage);
                }
            }
            let now = Instant::now();
            self.metrics
                .observe_latency(now.duration_since(last).as_secs_f64());
            last = now;
            let seq = e.index as u64;
            let data: Arc<str> = event_json(e).into();
            match self.store.append_event(id, seq, &data, e.best_lap_time_s) {
                Ok(()) => {
                    let _ = handle.events.send(Signal::Event { seq, data });
                }
                Err(err) => {
                    tracing::error!(%id, error = %err, "cannot store an event; stopping the job");
                    storage_failure.get_or_insert(err);
                    handle.interrupt(Interrupt::Storage);
                }
            }
            if e.wall_time_s > max_seconds {
                handle.interrupt(Interrupt::TimeLimit);
            }
        };
        let outcome = Optimization::new(&spec.track, &spec.vehicle, &spec.options)
            .observer(&mut observer)
            .cancel_on(&handle.cancel)
            .resume_from(&replay)
            .run();
        let reason = {
            // Requeued under the handles lock: a client's cancel either gets
            // the lock first (and wins over the shutdown) or finds the job
            // queued in the database afterwards (and cancels it there).
            let _handles = lock(&self.handles);
            let reason = handle.reason();
            if reason == Interrupt::Shutdown {
                if let Err(e) = self.store.requeue(id) {
                    tracing::error!(%id, error = %e, "cannot requeue job");
                }
                return Ok(Finished::Requeue);
            }
            reason
        };
        let limit_error = || {
            (
                "time_limit".to_string(),
                format!("the job ran longer than this server's limit of {max_seconds} s"),
            )
        };
        let storage_error = || {
            (
                "storage".to_string(),
                format!(
                    "events could not be stored: {}",
                    storage_failure.as_deref().unwrap_or("the database failed")
                ),
            )
        };
        Ok(match (outcome, reason) {
            (Ok(r), Interrupt::None) => Finished::done(r),
            (Ok(r), Interrupt::Cancel) => Finished::ended(JobStatus::Cancelled, Some(r), None),
            (Ok(r), Interrupt::TimeLimit) => {
                Finished::ended(JobStatus::Failed, Some(r), Some(limit_error()))
            }
            (Ok(r), _) => Finished::ended(JobStatus::Failed, Some(r), Some(storage_error())),
            (Err(OptimizeError::Cancelled), Interrupt::TimeLimit) => {
                Finished::ended(JobStatus::Failed, None, Some(limit_error()))
            }
            (Err(OptimizeError::Cancelled), Interrupt::Storage) => {
                Finished::ended(JobStatus::Failed, None, Some(storage_error()))
            }
            (Err(OptimizeError::Cancelled), _) => Finished::ended(JobStatus::Cancelled, None, None),
            (Err(e @ OptimizeError::NoFeasibleLine(_)), _) => Finished::ended(
                JobStatus::Failed,
                None,
                Some(("no_feasible_line".into(), e.to_string())),
            ),
            (Err(e), _) => Finished::ended(
                JobStatus::Failed,
                None,
                Some(("invalid_job".into(), e.to_string())),
            ),
        })
    }
}

/// How a run ended, for the worker to record.
enum Finished {
    Ended {
        status: JobStatus,
        result: Option<Box<OptimizeResult>>,
        error: Option<(String, String)>,
    },
    Requeue,
}

impl Finished {
    fn done(r: OptimizeResult) -> Finished {
        Finished::ended(JobStatus::Done, Some(r), None)
    }

    fn ended(
        status: JobStatus,
        result: Option<OptimizeResult>,
        error: Option<(String, String)>,
    ) -> Finished {
        Finished::Ended {
            status,
            result: result.map(Box::new),
            error,
        }
    }
}

/// The progress event of one evaluation, as stored and streamed.
pub fn event_json(e: &Evaluation) -> String {
    json!({
        "seq": e.index,
        "evaluation": e,
        "lap_time_s": e.lap_time_s,
        "best_lap_time_s": e.best_lap_time_s,
        "elapsed_s": e.wall_time_s,
    })
    .to_string()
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
