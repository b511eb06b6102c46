//! The shared store: PostgreSQL, for any number of API nodes and worker
//! processes on any machines.
//!
//! Workers claim jobs with `SELECT ... FOR UPDATE SKIP LOCKED` (two workers
//! never take the same job, and none waits for another's claim) and hold
//! them by a lease that a heartbeat extends. A job whose lease expired (its
//! worker died) is claimed again, with the next attempt number; every write
//! of a worker names its attempt, so that a worker that comes back after
//! losing its lease writes nothing over the new owner. Leases are timed by
//! the database's clock, so that the machines' clocks need not agree.

use super::{
    caller_budget, counts_in_order, decode, encode, now_unix, sql_window, Claim, HealthCell,
    JobStore, StoreError, StoreHealth,
};
use crate::optimize::Evaluation;
use crate::service::job::{JobEnd, JobRow, JobStatus, NewJob};
use postgres::{Client, NoTls, Row, Transaction};
use std::sync::Mutex;
use std::time::{Duration, Instant};
use uuid::Uuid;

/// The schema's versions, applied in order and recorded in `schema_migrations`.
const MIGRATIONS: [&str; 1] = ["
CREATE TABLE jobs (
    num BIGSERIAL PRIMARY KEY,
    id UUID NOT NULL UNIQUE,
    status TEXT NOT NULL,
    track TEXT NOT NULL,
    vehicle TEXT NOT NULL,
    request TEXT NOT NULL,
    total BIGINT NOT NULL,
    created_at DOUBLE PRECISION NOT NULL,
    started_at DOUBLE PRECISION,
    finished_at DOUBLE PRECISION,
    evaluations BIGINT NOT NULL DEFAULT 0,
    best_lap_time_s DOUBLE PRECISION,
    error_code TEXT,
    error_message TEXT,
    attempts BIGINT NOT NULL DEFAULT 0,
    result TEXT,
    lease_owner TEXT,
    lease_expires_at DOUBLE PRECISION,
    cancel_requested BOOLEAN NOT NULL DEFAULT FALSE
);
CREATE INDEX jobs_by_status ON jobs (status, num);
CREATE TABLE evaluations (
    job_id UUID NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    idx BIGINT NOT NULL,
    lap_time_s DOUBLE PRECISION,
    best_lap_time_s DOUBLE PRECISION,
    data TEXT NOT NULL,
    PRIMARY KEY (job_id, idx)
);
CREATE TABLE probe (id INTEGER PRIMARY KEY, at DOUBLE PRECISION NOT NULL);
"];

/// Serialises the migrations of nodes that start together.
const MIGRATION_LOCK: i64 = 0x7261_6365_6c69_6e65; // "raceline"

/// The database clock in Unix seconds.
const DB_NOW: &str = "EXTRACT(EPOCH FROM clock_timestamp())::float8";

const JOB_COLUMNS: &str = "id, status, track, vehicle, request, total, created_at, started_at, \
    finished_at, evaluations, best_lap_time_s, error_code, error_message, attempts, \
    result IS NOT NULL";

/// The condition of a fenced write: the job is the attempt's and running.
const OWNED: &str = "id = $1 AND attempts = $2 AND status = 'running'";

fn row_to_job(r: &Row) -> JobRow {
    let status: String = r.get(1);
    JobRow {
        id: r.get(0),
        status: JobStatus::parse(&status).unwrap_or(JobStatus::Failed),
        track: r.get(2),
        vehicle: r.get(3),
        request: r.get(4),
        total: r.get::<_, i64>(5) as u64,
        created_at: r.get(6),
        started_at: r.get(7),
        finished_at: r.get(8),
        evaluations: r.get::<_, i64>(9) as u64,
        best_lap_time_s: r.get(10),
        error_code: r.get(11),
        error_message: r.get(12),
        attempts: r.get::<_, i64>(13) as u64,
        has_result: r.get(14),
    }
}

/// The error's text: the server's severity, SQL state and message when it
/// sent one.
fn describe(e: &postgres::Error) -> String {
    match e.as_db_error() {
        Some(d) => format!("{} {}: {}", d.severity(), d.code().code(), d.message()),
        None => e.to_string(),
    }
}

fn db(e: postgres::Error) -> StoreError {
    StoreError::Database(describe(&e))
}

/// Whether a call that failed may succeed when tried again: the connection
/// failed (no SQL state), the server went away or is starting or stopping
/// (class 08; 57P01 terminated by an administrator, as `pg_ctl restart -m
/// fast` does; 57P02 crash shutdown; 57P03 cannot connect now), it has no
/// connection slot free (53300), or the transaction lost a race that a
/// retry wins (40001 serialization failure, 40P01 deadlock).
fn is_transient(e: &postgres::Error) -> bool {
    match e.code() {
        None => true,
        Some(state) => {
            let code = state.code();
            code.starts_with("08")
                || matches!(
                    code,
                    "57P01" | "57P02" | "57P03" | "53300" | "40001" | "40P01"
                )
        }
    }
}

/// How long opening a connection may take unless the URL says
/// (`connect_timeout`): a health check answers within about this.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(1);

/// A new connection. A worker that stalls inside a transaction (stopped,
/// swapped out) loses it after a few seconds, so that the job's row lock
/// does not keep the job from the worker that takes it over.
fn connect(url: &str) -> Result<Client, postgres::Error> {
    let mut config: postgres::Config = url.parse()?;
    if config.get_connect_timeout().is_none() {
        config.connect_timeout(CONNECT_TIMEOUT);
    }
    let mut c = config.connect(NoTls)?;
    c.batch_execute("SET idle_in_transaction_session_timeout = '5s'")?;
    Ok(c)
}

/// A PostgreSQL database shared by the cluster.
pub struct PgStore {
    url: String,
    /// Idle connections; a call takes one (or opens one) and gives it back.
    idle: Mutex<Vec<Client>>,
    /// How long a call is retried while the database cannot be reached.
    write_budget: Duration,
    health: HealthCell,
}

impl PgStore {
    /// Connects to `url` (`postgres://user[:password]@host[:port]/db`) and
    /// applies the migrations the database has not had yet.
    pub fn open(url: &str, write_budget: Duration) -> Result<PgStore, StoreError> {
        let store = PgStore {
            url: url.to_string(),
            idle: Mutex::new(Vec::new()),
            write_budget,
            health: HealthCell::new("ok".into()),
        };
        store
            .call_within(write_budget, |c| {
                let mut tx = c.transaction()?;
                tx.execute("SELECT pg_advisory_xact_lock($1)", &[&MIGRATION_LOCK])?;
                tx.batch_execute(
                    "CREATE TABLE IF NOT EXISTS schema_migrations (\
                 version BIGINT PRIMARY KEY, applied_at TIMESTAMPTZ NOT NULL DEFAULT now())",
                )?;
                let found: i64 = tx
                    .query_one(
                        "SELECT COALESCE(MAX(version), 0) FROM schema_migrations",
                        &[],
                    )?
                    .get(0);
                tx.commit()?;
                Ok(found)
            })
            .and_then(|found| {
                let known = MIGRATIONS.len() as i64;
                if found > known {
                    return Err(StoreError::NewerSchema { found, known });
                }
                Ok(())
            })?;
        store.call_within(write_budget, |c| {
            let mut tx = c.transaction()?;
            tx.execute("SELECT pg_advisory_xact_lock($1)", &[&MIGRATION_LOCK])?;
            let found: i64 = tx
                .query_one(
                    "SELECT COALESCE(MAX(version), 0) FROM schema_migrations",
                    &[],
                )?
                .get(0);
            for (i, sql) in MIGRATIONS.iter().enumerate().skip(found as usize) {
                tx.batch_execute(sql)?;
                let version = i as i64 + 1;
                tx.execute(
                    "INSERT INTO schema_migrations (version) VALUES ($1)",
                    &[&version],
                )?;
                tracing::info!(version, "applied database migration");
            }
            tx.commit()
        })?;
        Ok(store)
    }

    /// Runs `f` on a connection of the pool; while the database cannot be
    /// reached (or the connection broke, or the server is restarting), tries
    /// again with backoff for as long as the calling thread may wait
    /// ([`caller_budget`]). A statement the database refused is not retried.
    fn call<T>(
        &self,
        f: impl FnMut(&mut Client) -> Result<T, postgres::Error>,
    ) -> Result<T, StoreError> {
        let budget = caller_budget(self.write_budget, self.health.get().writable);
        self.call_within(budget, f)
    }

    /// [`PgStore::call`] with the retries bounded by `budget`.
    fn call_within<T>(
        &self,
        budget: Duration,
        mut f: impl FnMut(&mut Client) -> Result<T, postgres::Error>,
    ) -> Result<T, StoreError> {
        let start = Instant::now();
        let mut pause = Duration::from_millis(10);
        loop {
            let pooled = self.idle.lock().unwrap_or_else(|e| e.into_inner()).pop();
            let (client, was_pooled) = match pooled {
                Some(c) if !c.is_closed() => (Ok(c), true),
                _ => (connect(&self.url), false),
            };
            let mut broke = false;
            let outcome = client.and_then(|mut c| {
                let r = f(&mut c);
                if c.is_closed() {
                    broke = true;
                } else {
                    self.idle.lock().unwrap_or_else(|e| e.into_inner()).push(c);
                }
                r
            });
            match outcome {
                Ok(v) => {
                    self.health.set(None);
                    return Ok(v);
                }
                // An idle connection that the server closed (it restarted):
                // at once on another one, the pool shrinks at each.
                Err(e) if was_pooled && broke && is_transient(&e) => {}
                Err(e) if is_transient(&e) => {
                    self.health.set(Some(format!("database: {}", describe(&e))));
                    if start.elapsed() + pause > budget {
                        return Err(db(e));
                    }
                    tracing::warn!(error = %e, "database call failed; retrying");
                    std::thread::sleep(pause);
                    pause = (pause * 2).min(Duration::from_secs(1));
                }
                Err(e) => return Err(db(e)),
            }
        }
    }

    /// A write that only the claim's attempt may make: `f` says whether the
    /// job was still the attempt's.
    fn fenced(
        &self,
        claim: &Claim,
        mut f: impl FnMut(&mut Transaction<'_>) -> Result<bool, postgres::Error>,
    ) -> Result<(), StoreError> {
        let owned = self.call(|c| {
            let mut tx = c.transaction()?;
            let owned = f(&mut tx)?;
            if owned {
                tx.commit()?;
            }
            Ok(owned)
        })?;
        if owned {
            Ok(())
        } else {
            Err(StoreError::LeaseLost {
                id: claim.id,
                attempt: claim.attempt,
            })
        }
    }
}

impl Drop for PgStore {
    /// Closes the idle connections on a thread of its own: a connection
    /// runs a runtime of its own to close, which panics on a thread of the
    /// server's async runtime ("Cannot start a runtime from within a
    /// runtime"), where the last handle of the store may go.
    fn drop(&mut self) {
        let idle = std::mem::take(self.idle.get_mut().unwrap_or_else(|e| e.into_inner()));
        if idle.is_empty() {
            return;
        }
        match std::thread::Builder::new()
            .name("raceline-pg-close".into())
            .spawn(move || drop(idle))
        {
            Ok(t) => {
                let _ = t.join();
            }
            Err(e) => tracing::warn!(error = %e, "cannot close the database connections"),
        }
    }
}

impl JobStore for PgStore {
    fn describe(&self) -> String {
        match self.url.parse::<postgres::Config>() {
            Ok(c) => format!(
                "postgres {:?} database {}",
                c.get_hosts(),
                c.get_dbname().unwrap_or("(default)")
            ),
            Err(_) => "postgres".into(),
        }
    }

    fn is_shared(&self) -> bool {
        true
    }

    fn health(&self) -> StoreHealth {
        self.health.get()
    }

    fn probe(&self) -> Result<(), StoreError> {
        // One try: the probes say how the database is now.
        self.call_within(Duration::ZERO, |c| {
            c.execute(
                "INSERT INTO probe (id, at) VALUES (1, $1) ON CONFLICT (id) DO UPDATE SET at = excluded.at",
                &[&now_unix()],
            )
        })
        .map(|_| ())
    }

    fn ping(&self) -> Result<(), StoreError> {
        self.call_within(Duration::ZERO, |c| c.simple_query("SELECT 1"))
            .map(|_| ())
    }

    fn insert_job(&self, job: &NewJob<'_>) -> Result<(), StoreError> {
        let created = now_unix();
        let total = job.total as i64;
        self.call(|c| {
            c.execute(
                "INSERT INTO jobs (id, status, track, vehicle, request, total, created_at) \
                 VALUES ($1, 'queued', $2, $3, $4, $5, $6)",
                &[
                    &job.id,
                    &job.track,
                    &job.vehicle,
                    &job.request,
                    &total,
                    &created,
                ],
            )
        })
        .map(|_| ())
    }

    fn job(&self, id: Uuid) -> Result<Option<JobRow>, StoreError> {
        self.call(|c| {
            c.query_opt(
                &format!("SELECT {JOB_COLUMNS} FROM jobs WHERE id = $1"),
                &[&id],
            )
        })
        .map(|r| r.as_ref().map(row_to_job))
    }

    fn result(&self, id: Uuid) -> Result<Option<String>, StoreError> {
        self.call(|c| c.query_opt("SELECT result FROM jobs WHERE id = $1", &[&id]))
            .map(|r| r.and_then(|r| r.get::<_, Option<String>>(0)))
    }

    fn list(
        &self,
        status: Option<JobStatus>,
        limit: u64,
        offset: u64,
    ) -> Result<(Vec<JobRow>, u64), StoreError> {
        let status = status.map(|s| s.as_str());
        let (limit, offset) = (limit as i64, offset as i64);
        self.call(|c| {
            let rows = c.query(
                &format!(
                    "SELECT {JOB_COLUMNS} FROM jobs WHERE ($1::text IS NULL OR status = $1) \
                     ORDER BY num DESC LIMIT $2 OFFSET $3"
                ),
                &[&status, &limit, &offset],
            )?;
            let total: i64 = c
                .query_one(
                    "SELECT COUNT(*) FROM jobs WHERE ($1::text IS NULL OR status = $1)",
                    &[&status],
                )?
                .get(0);
            Ok((rows.iter().map(row_to_job).collect(), total as u64))
        })
    }

    fn count_by_status(&self) -> Result<Vec<(JobStatus, u64)>, StoreError> {
        let rows =
            self.call(|c| c.query("SELECT status, COUNT(*) FROM jobs GROUP BY status", &[]))?;
        let rows: Vec<(String, i64)> = rows.iter().map(|r| (r.get(0), r.get(1))).collect();
        Ok(counts_in_order(&rows))
    }

    fn claim_next(&self, owner: &str, lease: Duration) -> Result<Option<Claim>, StoreError> {
        let lease_s = lease.as_secs_f64();
        let now = now_unix();
        let row = self.call(|c| {
            c.query_opt(
                &format!(
                    "WITH next AS (
                        SELECT num FROM jobs
                        WHERE status = 'queued' OR (status = 'running' AND lease_expires_at < {DB_NOW})
                        ORDER BY num LIMIT 1
                        FOR UPDATE SKIP LOCKED)
                     UPDATE jobs SET status = 'running', started_at = COALESCE(started_at, $1),
                        attempts = attempts + 1, lease_owner = $2, lease_expires_at = {DB_NOW} + $3
                     FROM next WHERE jobs.num = next.num
                     RETURNING jobs.id, jobs.attempts"
                ),
                &[&now, &owner, &lease_s],
            )
        })?;
        Ok(row.map(|r| Claim {
            id: r.get(0),
            attempt: r.get::<_, i64>(1) as u64,
        }))
    }

    fn heartbeat(&self, claim: &Claim, lease: Duration) -> Result<bool, StoreError> {
        let (attempt, lease_s) = (claim.attempt as i64, lease.as_secs_f64());
        let row = self.call(|c| {
            c.query_opt(
                &format!(
                    "UPDATE jobs SET lease_expires_at = {DB_NOW} + $3 WHERE {OWNED} \
                     RETURNING cancel_requested"
                ),
                &[&claim.id, &attempt, &lease_s],
            )
        })?;
        row.map(|r| r.get::<_, bool>(0))
            .ok_or(StoreError::LeaseLost {
                id: claim.id,
                attempt: claim.attempt,
            })
    }

    fn cancel_queued(&self, id: Uuid) -> Result<bool, StoreError> {
        let finished = now_unix();
        self.call(|c| {
            c.execute(
                "UPDATE jobs SET status = 'cancelled', finished_at = $2 \
                 WHERE id = $1 AND status = 'queued'",
                &[&id, &finished],
            )
        })
        .map(|n| n == 1)
    }

    fn request_cancel(&self, id: Uuid) -> Result<bool, StoreError> {
        self.call(|c| {
            c.execute(
                "UPDATE jobs SET cancel_requested = TRUE WHERE id = $1 AND status = 'running'",
                &[&id],
            )
        })
        .map(|n| n == 1)
    }

    fn append_evaluation(&self, claim: &Claim, e: &Evaluation) -> Result<(), StoreError> {
        let data = encode(e);
        let (attempt, count, index) = (claim.attempt as i64, e.index as i64 + 1, e.index as i64);
        self.fenced(claim, |tx| {
            // The update takes the job's row lock: a claim of the job waits
            // for this transaction, and after it this attempt owns nothing.
            let owned = tx.execute(
                &format!(
                    "UPDATE jobs SET evaluations = GREATEST(evaluations, $3), \
                     best_lap_time_s = LEAST(best_lap_time_s, $4) WHERE {OWNED}"
                ),
                &[&claim.id, &attempt, &count, &e.best_lap_time_s],
            )? == 1;
            if owned {
                tx.execute(
                    "INSERT INTO evaluations (job_id, idx, lap_time_s, best_lap_time_s, data) \
                     VALUES ($1, $2, $3, $4, $5) ON CONFLICT (job_id, idx) DO UPDATE SET \
                     lap_time_s = excluded.lap_time_s, best_lap_time_s = excluded.best_lap_time_s, \
                     data = excluded.data",
                    &[&claim.id, &index, &e.lap_time_s, &e.best_lap_time_s, &data],
                )?;
            }
            Ok(owned)
        })
    }

    fn truncate_evaluations(&self, claim: &Claim, from: u64) -> Result<(), StoreError> {
        let (attempt, from) = (
            claim.attempt as i64,
            i64::try_from(from).unwrap_or(i64::MAX),
        );
        self.fenced(claim, |tx| {
            let owned = tx.execute(
                &format!(
                    "UPDATE jobs SET evaluations = LEAST(evaluations, $3), best_lap_time_s = \
                     (SELECT MIN(best_lap_time_s) FROM evaluations WHERE job_id = $1 AND idx < $3) \
                     WHERE {OWNED}"
                ),
                &[&claim.id, &attempt, &from],
            )? == 1;
            if owned {
                tx.execute(
                    "DELETE FROM evaluations WHERE job_id = $1 AND idx >= $2",
                    &[&claim.id, &from],
                )?;
            }
            Ok(owned)
        })
    }

    fn evaluations_after(
        &self,
        id: Uuid,
        after: Option<u64>,
        limit: u64,
    ) -> Result<Vec<Evaluation>, StoreError> {
        let (after, limit) = sql_window(after, limit);
        let rows = self.call(|c| {
            c.query(
                "SELECT idx, data FROM evaluations WHERE job_id = $1 AND idx > $2 ORDER BY idx LIMIT $3",
                &[&id, &after, &limit],
            )
        })?;
        rows.iter()
            .map(|r| decode(id, r.get::<_, i64>(0) as u64, r.get(1)))
            .collect()
    }

    fn finish(&self, id: Uuid, attempt: u64, end: &JobEnd) -> Result<(), StoreError> {
        let finished = now_unix();
        let attempt_i = attempt as i64;
        let (code, message) = (
            end.error.as_ref().map(|e| e.0.as_str()),
            end.error.as_ref().map(|e| e.1.as_str()),
        );
        let n = self.call(|c| {
            c.execute(
                "UPDATE jobs SET status = $3, result = $4, error_code = $5, error_message = $6, \
                 finished_at = $7, lease_owner = NULL, \
                 best_lap_time_s = COALESCE($8, best_lap_time_s) \
                 WHERE id = $1 AND attempts = $2 AND status IN ('queued', 'running')",
                &[
                    &id,
                    &attempt_i,
                    &end.status.as_str(),
                    &end.result,
                    &code,
                    &message,
                    &finished,
                    &end.best_lap_time_s,
                ],
            )
        })?;
        if n == 1 {
            Ok(())
        } else {
            Err(StoreError::LeaseLost { id, attempt })
        }
    }

    fn requeue(&self, claim: &Claim) -> Result<(), StoreError> {
        let attempt = claim.attempt as i64;
        self.fenced(claim, |tx| {
            Ok(tx.execute(
                &format!("UPDATE jobs SET status = 'queued', lease_owner = NULL WHERE {OWNED}"),
                &[&claim.id, &attempt],
            )? == 1)
        })
    }

    fn recover(&self) -> Result<u64, StoreError> {
        // Running jobs belong to their workers' leases: nothing to do at the
        // start of one node.
        self.queue_depth()
    }
}
