//! How this process's worker threads run jobs: claim one from the store,
//! keep its lease by a heartbeat, run the optimiser off the async runtime
//! with a cancel flag, record its end (or keep it in memory while the store
//! takes no writes, and store it later), and the JSON of what they store.

use super::engine::{event_json, lock, Engine, Interrupt, JobHandle, Signal, UnstoredEnd};
use crate::optimize::{
    run_comparison_resumable, ComparisonOutcome, Evaluation, Optimization, OptimizeError,
};
use crate::service::job::{JobEnd, JobSpec, JobStatus};
use crate::service::store::{mark_patient_thread, now_unix, Claim, StoreError};
use crate::vehicle::plausibility;
use serde_json::json;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::Ordering;
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};
use uuid::Uuid;

impl Engine {
    /// Starts the thread that watches the database while it cannot be
    /// written: it probes it, and stores the ends of jobs kept in memory
    /// once it takes writes again. It stops after a shutdown.
    pub fn start_store_keeper(self: &Arc<Self>) -> std::thread::JoinHandle<()> {
        let engine = Arc::clone(self);
        std::thread::Builder::new()
            .name("raceline-store-keeper".into())
            .spawn(move || loop {
                mark_patient_thread();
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

    pub(super) fn store_unstored_ends(&self) {
        let pending: Vec<(Uuid, UnstoredEnd)> = lock(&self.unstored)
            .iter()
            .filter(|(_, e)| !e.storing)
            .map(|(id, e)| (*id, e.clone()))
            .collect();
        for (id, end) in pending {
            match self.store.finish(id, end.attempt, &end.end) {
                Ok(()) => {
                    tracing::info!(%id, status = end.end.status.as_str(), "stored the end of a job kept in memory");
                    lock(&self.unstored).remove(&id);
                }
                Err(e @ StoreError::LeaseLost { .. }) => {
                    tracing::warn!(%id, error = %e, "the end kept in memory is no longer this worker's to store");
                    lock(&self.unstored).remove(&id);
                }
                Err(_) => {}
            }
        }
    }

    /// Ends a job: its end is served from memory at once (followers get
    /// their final event without waiting for the database), then stored;
    /// when the database does not take it, it stays in memory until it does.
    pub(super) fn record_end(&self, claim: &Claim, handle: &JobHandle, end: JobEnd) {
        let id = claim.id;
        let status = end.status;
        lock(&self.unstored).insert(
            id,
            UnstoredEnd {
                attempt: claim.attempt,
                end: end.clone(),
                finished_at: now_unix(),
                storing: true,
            },
        );
        self.end(id, handle, status);
        match self.store.finish(id, claim.attempt, &end) {
            Ok(()) => {
                lock(&self.unstored).remove(&id);
            }
            Err(e @ StoreError::LeaseLost { .. }) => {
                tracing::warn!(%id, error = %e, "the job was taken over; its end here is not stored");
                lock(&self.unstored).remove(&id);
            }
            Err(e) => {
                tracing::error!(%id, error = %e, "cannot store the end of a job; kept in memory until the database takes writes");
                // A storage failure is what the client sees when the job
                // had no error of its own.
                if let Some(kept) = lock(&self.unstored).get_mut(&id) {
                    kept.storing = false;
                    if kept.end.status == JobStatus::Failed && kept.end.error.is_none() {
                        kept.end.error = Some(("storage".to_string(), e.to_string()));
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
                        mark_patient_thread();
                        while let Some(claim) = engine.next_job() {
                            engine.run(claim);
                        }
                    })
                    .expect("spawning a worker thread")
            })
            .collect()
    }

    /// Waits for a job and claims it; None once a shutdown has begun.
    pub(super) fn next_job(&self) -> Option<Claim> {
        // A shared store gets jobs from other nodes (and leases expire)
        // without a submission here: poll it.
        let poll = if self.store.is_shared() {
            Duration::from_millis(200)
        } else {
            Duration::from_secs(1)
        };
        loop {
            let seen = *lock(&self.submissions);
            if self.is_stopping() {
                return None;
            }
            match self.store.claim_next(&self.owner, self.limits.lease) {
                Ok(Some(claim)) => return Some(claim),
                Ok(None) => {}
                Err(e) => tracing::warn!(error = %e, "cannot claim a job"),
            }
            let guard = lock(&self.submissions);
            if *guard == seen {
                let _ = self.available.wait_timeout(guard, poll);
            }
        }
    }

    pub(super) fn handle(&self, id: Uuid) -> Arc<JobHandle> {
        Arc::clone(
            lock(&self.handles)
                .entry(id)
                .or_insert_with(|| Arc::new(JobHandle::new())),
        )
    }

    pub(super) fn end(&self, id: Uuid, handle: &JobHandle, status: JobStatus) {
        let _ = handle.events.send(Signal::End(status));
        lock(&self.handles).remove(&id);
    }

    /// Keeps the claim's lease while the job runs (until `stop` hangs up),
    /// and raises the job's flag when a cancel is requested or the lease is lost.
    pub(super) fn keep_lease(&self, claim: &Claim, handle: &JobHandle, stop: mpsc::Receiver<()>) {
        let beat = (self.limits.lease / 4).min(Duration::from_millis(250));
        loop {
            match self.store.heartbeat(claim, self.limits.lease) {
                Ok(true) => handle.interrupt(Interrupt::Cancel),
                Ok(false) => {}
                Err(e @ StoreError::LeaseLost { .. }) => {
                    tracing::warn!(id = %claim.id, error = %e, "lost the lease; stopping the job");
                    handle.interrupt(Interrupt::LeaseLost);
                    return;
                }
                Err(e) => tracing::warn!(id = %claim.id, error = %e, "heartbeat failed"),
            }
            if let Err(mpsc::RecvTimeoutError::Disconnected) | Ok(()) = stop.recv_timeout(beat) {
                return;
            }
        }
    }

    /// Runs one claimed job to its end on the calling (worker) thread.
    pub(super) fn run(&self, claim: Claim) {
        let id = claim.id;
        self.running.fetch_add(1, Ordering::SeqCst);
        let handle = self.handle(id);
        let outcome = std::thread::scope(|scope| {
            let (stop, stopped) = mpsc::channel::<()>();
            if self.store.is_shared() {
                let (claim, handle) = (&claim, &*handle);
                let keeper = std::thread::Builder::new()
                    .name("raceline-lease".into())
                    .spawn_scoped(scope, move || {
                        mark_patient_thread();
                        self.keep_lease(claim, handle, stopped)
                    });
                if let Err(e) = keeper {
                    // Without a heartbeat the lease runs out and another
                    // worker takes the job over: this one then stops.
                    tracing::error!(%id, error = %e, "cannot start the lease keeper");
                }
            }
            let outcome =
                std::panic::catch_unwind(AssertUnwindSafe(|| self.execute(&claim, &handle)));
            drop(stop);
            outcome
        });
        let (status, result, error, best_lap_time_s) = match outcome {
            Ok(Ok(Finished::Requeue)) => {
                tracing::info!(%id, "job interrupted by shutdown; it resumes from its stored evaluations");
                // Dropping the handle closes live streams without a final event.
                lock(&self.handles).remove(&id);
                self.running.fetch_sub(1, Ordering::SeqCst);
                return;
            }
            Ok(Ok(Finished::Abandoned)) => {
                tracing::warn!(%id, attempt = claim.attempt, "job taken over by another worker; this attempt stops");
                lock(&self.handles).remove(&id);
                self.running.fetch_sub(1, Ordering::SeqCst);
                return;
            }
            Ok(Ok(Finished::Ended {
                status,
                result,
                error,
                best_lap_time_s,
            })) => (status, result, error, best_lap_time_s),
            Ok(Err(message)) => (
                JobStatus::Failed,
                None,
                Some(("internal".to_string(), message)),
                None,
            ),
            Err(_) => (
                JobStatus::Failed,
                None,
                Some(("internal".to_string(), "the job panicked".to_string())),
                None,
            ),
        };
        tracing::info!(%id, status = status.as_str(), "job ended");
        self.record_end(
            &claim,
            &handle,
            JobEnd {
                status,
                result,
                error,
                best_lap_time_s,
            },
        );
        self.running.fetch_sub(1, Ordering::SeqCst);
    }

    pub(super) fn execute(&self, claim: &Claim, handle: &JobHandle) -> Result<Finished, String> {
        let id = claim.id;
        let row = self
            .store
            .job(id)
            .map_err(|e| e.to_string())?
            .ok_or_else(|| format!("job {id} vanished"))?;
        let spec = JobSpec::from_stored(&row.request)?;
        let replay = self
            .store
            .evaluations_after(id, None, u64::MAX >> 1)
            .map_err(|e| e.to_string())?;
        if !replay.is_empty() {
            tracing::info!(%id, attempt = claim.attempt, evaluations = replay.len(), "resuming job from stored evaluations");
        }
        let max_seconds = self.limits.max_job_seconds;
        let mut last = Instant::now();
        let mut first_new = true;
        let mut storage_failure: Option<StoreError> = None;
        let failed = |err: StoreError, failure: &mut Option<StoreError>| {
            if matches!(err, StoreError::LeaseLost { .. }) {
                handle.interrupt(Interrupt::LeaseLost);
            } else {
                tracing::error!(%id, error = %err, "cannot store an evaluation; stopping the job");
                handle.interrupt(Interrupt::Storage);
            }
            failure.get_or_insert(err);
        };
        let mut observer = |e: &Evaluation| {
            if std::mem::take(&mut first_new) {
                // Evaluations past the first recomputed one are from an earlier
                // attempt whose replay diverged (or that ran further): drop them.
                if let Err(err) = self.store.truncate_evaluations(claim, e.index as u64) {
                    failed(err, &mut storage_failure);
                }
            }
            let now = Instant::now();
            self.metrics
                .observe_latency(now.duration_since(last).as_secs_f64());
            last = now;
            match self.store.append_evaluation(claim, e) {
                Ok(()) => {
                    let data: Arc<str> = event_json(e).into();
                    let seq = e.index as u64;
                    let _ = handle.events.send(Signal::Event { seq, data });
                }
                Err(err) => failed(err, &mut storage_failure),
            }
            if e.wall_time_s > max_seconds {
                handle.interrupt(Interrupt::TimeLimit);
            }
        };
        let outcome = match &spec.comparison {
            None => Optimization::new(&spec.track, &spec.vehicle, &spec.options)
                .observer(&mut observer)
                .cancel_on(&handle.cancel)
                .resume_from(&replay)
                .run()
                .map(|r| {
                    let mut v = serde_json::to_value(&r)?;
                    v["warnings"] = json!(plausibility(&spec.vehicle, &spec.track));
                    serde_json::to_string(&v).map(|json| (json, r.lap_time().lap_time_s))
                }),
            Some(c) => run_comparison_resumable(
                &spec.track,
                &spec.vehicle,
                &spec.options,
                c,
                &mut observer,
                &handle.cancel,
                &replay,
            )
            .map(|o| {
                let best = o.best[o.overall_best()].lap_time_s;
                comparison_json(&o).map(|json| (json, best))
            }),
        };
        let reason = {
            // Requeued under the handles lock: a client's cancel either gets
            // the lock first (and wins over the shutdown) or finds the job
            // queued in the database afterwards (and cancels it there).
            let _handles = lock(&self.handles);
            let reason = handle.reason();
            if reason == Interrupt::LeaseLost {
                return Ok(Finished::Abandoned);
            }
            if reason == Interrupt::Shutdown {
                if let Err(e) = self.store.requeue(claim) {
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
                    "evaluations could not be stored: {}",
                    storage_failure
                        .as_ref()
                        .map_or("the database failed".to_string(), |e| e.to_string())
                ),
            )
        };
        // Why the run stopped decides the status; the run gives the line
        // it had (none when it was stopped before a feasible one).
        let (status, error) = match reason {
            Interrupt::None => (JobStatus::Done, None),
            Interrupt::Cancel => (JobStatus::Cancelled, None),
            Interrupt::TimeLimit => (JobStatus::Failed, Some(limit_error())),
            _ => (JobStatus::Failed, Some(storage_error())),
        };
        Ok(match outcome {
            Ok(Ok(r)) => Finished::ended(status, Some(r), error),
            Ok(Err(e)) => return Err(format!("the result does not serialise: {e}")),
            // A run stopped for no recorded reason still counts as cancelled.
            Err(OptimizeError::Cancelled) if status == JobStatus::Done => {
                Finished::ended(JobStatus::Cancelled, None, None)
            }
            Err(OptimizeError::Cancelled) => Finished::ended(status, None, error),
            Err(e) => {
                let code = match e {
                    OptimizeError::NoFeasibleLine(_) => "no_feasible_line",
                    _ => "invalid_job",
                };
                Finished::ended(JobStatus::Failed, None, Some((code.into(), e.to_string())))
            }
        })
    }
}

/// How a run ended, for the worker to record.
pub(super) enum Finished {
    Ended {
        status: JobStatus,
        /// The result JSON.
        result: Option<String>,
        error: Option<(String, String)>,
        /// The result line's lap time.
        best_lap_time_s: Option<f64>,
    },
    /// Interrupted by a shutdown and back in the queue.
    Requeue,
    /// Taken over by another worker: nothing more to write.
    Abandoned,
}

impl Finished {
    pub(super) fn ended(
        status: JobStatus,
        result: Option<(String, f64)>,
        error: Option<(String, String)>,
    ) -> Finished {
        let (result, best_lap_time_s) = result.map_or((None, None), |(r, b)| (Some(r), Some(b)));
        Finished::Ended {
            status,
            result,
            error,
            best_lap_time_s,
        }
    }
}

/// The stored result of a comparison job: the fastest arm's best run (so
/// that the routes of a job's line serve the best line over all arms and
/// seeds), the report under `comparison`, and each arm's best run under
/// `arm_results`, in the arms' order.
pub fn comparison_json(o: &ComparisonOutcome) -> Result<String, serde_json::Error> {
    let mut v = serde_json::to_value(&o.best[o.overall_best()])?;
    v["comparison"] = serde_json::to_value(&o.report)?;
    v["arm_results"] = serde_json::to_value(&o.best)?;
    serde_json::to_string(&v)
}
