//! Persistence of jobs, their evaluations and results behind one trait,
//! [`JobStore`], with two implementations: [`SqliteStore`] (an embedded
//! file, the default; one process owns it) and [`PgStore`] (PostgreSQL,
//! shared by any number of API nodes and worker processes).
//!
//! Every method blocks: async handlers call it through `spawn_blocking`,
//! workers call it directly. A worker's writes to a job carry its
//! [`Claim`]: the attempt number is a fencing token, so that a worker whose
//! lease was taken over cannot write over the new owner.
//!
//! Evaluations are stored as evaluations (their own table, one row each);
//! the progress events of the HTTP layer are derived from them.

mod postgres;
mod sqlite;

pub use self::postgres::PgStore;
pub use self::sqlite::SqliteStore;

use super::job::{JobEnd, JobRow, JobStatus, NewJob};
use crate::optimize::Evaluation;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use uuid::Uuid;

/// What went wrong in the store.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StoreError {
    /// The database failed the statement (locked, full, unreachable, ...).
    #[error("database: {0}")]
    Database(String),
    /// The store refuses writes for good (its file was deleted or replaced).
    #[error("{0}")]
    Refused(String),
    /// The worker's attempt no longer owns the job: its lease was taken
    /// over by another worker, or the job was ended or requeued.
    #[error("job {id}: attempt {attempt} no longer holds the job")]
    LeaseLost {
        /// The job.
        id: Uuid,
        /// The stale attempt.
        attempt: u64,
    },
    /// A stored evaluation does not read back as one.
    #[error("job {id}: stored evaluation {index} does not decode: {message}")]
    Corrupt {
        /// The job.
        id: Uuid,
        /// The evaluation's index.
        index: u64,
        /// The decoder's complaint.
        message: String,
    },
    /// The database's schema is newer than this program knows.
    #[error("the database's schema version {found} is newer than this raceline's {known}")]
    NewerSchema {
        /// The version in the database.
        found: i64,
        /// The newest version this program has.
        known: i64,
    },
}

/// A worker's hold on a job: the job and the attempt that claimed it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Claim {
    /// The job.
    pub id: Uuid,
    /// The attempt number the claim set (the fencing token).
    pub attempt: u64,
}

/// Whether the database takes writes, as the last write found it.
#[derive(Clone, Debug, PartialEq)]
pub struct StoreHealth {
    /// The last write (or probe) succeeded.
    pub writable: bool,
    /// Why it did not, when it did not.
    pub error: Option<String>,
    /// The start-up check: `ok`, or the problems found (SQLite's
    /// `PRAGMA quick_check`; PostgreSQL checks its own pages).
    pub quick_check: String,
}

/// How long after its last failed write a store is still reported as not
/// taking writes, however many writes succeed in between: a full disk lets
/// some writes through (a probe that fits in the WAL file) while others
/// fail, and readiness should not flap with them.
const SETTLE: Duration = Duration::from_secs(2);

/// The longest a call from a thread that is not a worker's (an HTTP
/// request) waits for a database that cannot be reached, while the store
/// takes writes; once it does not, such a call is tried once. Workers wait
/// for the whole write budget (`--db-retry-seconds`).
pub const CLIENT_WAIT: Duration = Duration::from_secs(1);

thread_local! {
    /// This thread runs jobs (or keeps the store): see [`mark_patient_thread`].
    static PATIENT: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Marks the calling thread as one of the engine's (a worker, a lease or
/// store keeper): its store calls wait out an outage for the whole write
/// budget, so that a job outlives a database restart shorter than it.
pub fn mark_patient_thread() {
    PATIENT.with(|p| p.set(true));
}

/// How long a store call of this thread may retry: the whole `budget` on
/// the engine's threads; else [`CLIENT_WAIT`] at most while the store takes
/// writes, and one try while it does not.
fn caller_budget(budget: Duration, writable: bool) -> Duration {
    if PATIENT.with(|p| p.get()) {
        budget
    } else if writable {
        budget.min(CLIENT_WAIT)
    } else {
        Duration::ZERO
    }
}

/// The health a store keeps: set by every write, read by the probes.
struct HealthCell(Mutex<(StoreHealth, Option<std::time::Instant>)>);

impl HealthCell {
    fn new(quick_check: String) -> HealthCell {
        HealthCell(Mutex::new((
            StoreHealth {
                writable: true,
                error: None,
                quick_check,
            },
            None,
        )))
    }

    fn get(&self) -> StoreHealth {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).0.clone()
    }

    /// Records the outcome of a write (or of one try of it): None when it
    /// succeeded. A failure counts at once; a success only [`SETTLE`] after
    /// the last failure. A change is logged.
    fn set(&self, error: Option<String>) {
        let mut guard = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let (h, last_failure) = &mut *guard;
        match error {
            Some(e) => {
                *last_failure = Some(std::time::Instant::now());
                if h.error.as_ref() != Some(&e) {
                    tracing::error!(error = %e, "the database cannot be written");
                }
                h.writable = false;
                h.error = Some(e);
            }
            None => {
                if h.writable || last_failure.is_some_and(|t| t.elapsed() < SETTLE) {
                    return;
                }
                tracing::info!("the database takes writes again");
                h.writable = true;
                h.error = None;
            }
        }
    }
}

/// The job store: jobs, their evaluations and results.
pub trait JobStore: Send + Sync {
    /// Where the data lives, for logs (a path, or host and database without
    /// the password).
    fn describe(&self) -> String;
    /// Whether other processes share this store (leases, cancel requests
    /// and progress travel through the database).
    fn is_shared(&self) -> bool;
    /// Whether the database takes writes, and what the start-up check found.
    fn health(&self) -> StoreHealth;
    /// Tries one small write: whether the database takes writes now.
    fn probe(&self) -> Result<(), StoreError>;
    /// Whether the database answers.
    fn ping(&self) -> Result<(), StoreError>;
    /// Inserts a queued job.
    fn insert_job(&self, job: &NewJob<'_>) -> Result<(), StoreError>;
    /// One job, without its result.
    fn job(&self, id: Uuid) -> Result<Option<JobRow>, StoreError>;
    /// The stored result JSON of a job.
    fn result(&self, id: Uuid) -> Result<Option<String>, StoreError>;
    /// Jobs newest first, optionally of one status, and how many match in all.
    fn list(
        &self,
        status: Option<JobStatus>,
        limit: u64,
        offset: u64,
    ) -> Result<(Vec<JobRow>, u64), StoreError>;
    /// Number of jobs in every status, in [`JobStatus::ALL`] order.
    fn count_by_status(&self) -> Result<Vec<(JobStatus, u64)>, StoreError>;
    /// Jobs waiting for a worker.
    fn queue_depth(&self) -> Result<u64, StoreError> {
        Ok(self
            .count_by_status()?
            .into_iter()
            .find(|(s, _)| *s == JobStatus::Queued)
            .map_or(0, |(_, n)| n))
    }
    /// Takes the oldest queued job (on a shared store also one whose lease
    /// expired) for `owner`, for `lease`; None when there is none.
    fn claim_next(&self, owner: &str, lease: Duration) -> Result<Option<Claim>, StoreError>;
    /// Extends the claim's lease; returns whether a cancel was requested.
    /// [`StoreError::LeaseLost`] when the attempt no longer owns the job.
    fn heartbeat(&self, claim: &Claim, lease: Duration) -> Result<bool, StoreError>;
    /// Cancels a job that is still queued; false when it is not queued.
    fn cancel_queued(&self, id: Uuid) -> Result<bool, StoreError>;
    /// Asks the worker running a job to cancel it; false when it is not running.
    fn request_cancel(&self, id: Uuid) -> Result<bool, StoreError>;
    /// Stores an evaluation and the job's progress in one transaction; one
    /// already stored with the same index is replaced.
    fn append_evaluation(&self, claim: &Claim, e: &Evaluation) -> Result<(), StoreError>;
    /// Drops the evaluations from index `from` on and sets the count to it.
    fn truncate_evaluations(&self, claim: &Claim, from: u64) -> Result<(), StoreError>;
    /// Evaluations with an index above `after` (all when None), in order, at most `limit`.
    fn evaluations_after(
        &self,
        id: Uuid,
        after: Option<u64>,
        limit: u64,
    ) -> Result<Vec<Evaluation>, StoreError>;
    /// Records the end of attempt `attempt` of a job.
    fn finish(&self, id: Uuid, attempt: u64, end: &JobEnd) -> Result<(), StoreError>;
    /// Puts a claimed job back in the queue (a shutdown interrupted it).
    fn requeue(&self, claim: &Claim) -> Result<(), StoreError>;
    /// At the start of the process that owns the store alone: running jobs
    /// were interrupted and go back to the queue; returns the number queued.
    /// A shared store leaves running jobs to their leases.
    fn recover(&self) -> Result<u64, StoreError>;
}

/// Opens the store that `db` names: a `postgres://` or `postgresql://` URL,
/// else an SQLite file path (created if missing). Migrations are applied.
pub fn open(db: &str, write_budget: Duration) -> Result<Arc<dyn JobStore>, StoreError> {
    if db.starts_with("postgres://") || db.starts_with("postgresql://") {
        Ok(Arc::new(PgStore::open(db, write_budget)?))
    } else {
        Ok(Arc::new(SqliteStore::open(
            std::path::Path::new(db),
            write_budget,
        )?))
    }
}

/// Seconds since the Unix epoch.
pub fn now_unix() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// An evaluation as stored: its JSON.
fn encode(e: &Evaluation) -> String {
    serde_json::to_string(e).unwrap_or_default()
}

/// A stored evaluation read back.
fn decode(id: Uuid, index: u64, data: &str) -> Result<Evaluation, StoreError> {
    serde_json::from_str(data).map_err(|e| StoreError::Corrupt {
        id,
        index,
        message: e.to_string(),
    })
}

/// `after` and `limit` of [`JobStore::evaluations_after`] as SQL integers
/// (`after` -1: from the first evaluation).
fn sql_window(after: Option<u64>, limit: u64) -> (i64, i64) {
    (
        after.map_or(-1, |a| i64::try_from(a).unwrap_or(i64::MAX)),
        i64::try_from(limit).unwrap_or(i64::MAX),
    )
}

/// Every status with its count, zero where none came back.
fn counts_in_order(rows: &[(String, i64)]) -> Vec<(JobStatus, u64)> {
    JobStatus::ALL
        .into_iter()
        .map(|s| {
            let n = rows
                .iter()
                .find(|(name, _)| name == s.as_str())
                .map_or(0, |r| r.1);
            (s, n as u64)
        })
        .collect()
}
