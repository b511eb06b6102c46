//! Persistence of jobs, their progress events and results in an embedded
//! SQLite file (WAL mode, one connection behind a mutex). Every method blocks:
//! async handlers call it through `spawn_blocking`, workers call it directly.
//!
//! Writes that fail because the database is locked, full or cannot be
//! written are retried with backoff for up to the store's write budget; the
//! store remembers whether its last write failed (readiness), and refuses
//! every write once the file at its path is no longer the file it opened
//! (deleted or replaced while the server runs).

use rusqlite::{params, Connection, ErrorCode, OptionalExtension};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};
use uuid::Uuid;

/// Where a job is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum JobStatus {
    /// Waiting for a worker (also after a restart interrupted it).
    Queued,
    /// A worker is evaluating candidates.
    Running,
    /// Finished with a result.
    Done,
    /// Ended with an error (no feasible line, time limit, internal error).
    Failed,
    /// Cancelled by a client.
    Cancelled,
}

impl JobStatus {
    /// Every status, in life order.
    pub const ALL: [JobStatus; 5] = [
        JobStatus::Queued,
        JobStatus::Running,
        JobStatus::Done,
        JobStatus::Failed,
        JobStatus::Cancelled,
    ];

    /// The lowercase name used in JSON, the database and query strings.
    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Done => "done",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
        }
    }

    /// The status of a name, if it is one.
    pub fn parse(s: &str) -> Option<JobStatus> {
        JobStatus::ALL.into_iter().find(|j| j.as_str() == s)
    }

    /// Whether the job has ended for good.
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            JobStatus::Done | JobStatus::Failed | JobStatus::Cancelled
        )
    }
}

/// One job as stored.
#[derive(Clone, Debug)]
pub struct JobRow {
    /// The job's id.
    pub id: Uuid,
    /// Status.
    pub status: JobStatus,
    /// Track name.
    pub track: String,
    /// Vehicle name.
    pub vehicle: String,
    /// The resolved request `{track, vehicle, options}` as JSON.
    pub request: String,
    /// Evaluations the job will make at most.
    pub total: u64,
    /// Submission time (Unix seconds).
    pub created_at: f64,
    /// First start (Unix seconds).
    pub started_at: Option<f64>,
    /// End (Unix seconds).
    pub finished_at: Option<f64>,
    /// Evaluations stored so far.
    pub evaluations: u64,
    /// Best feasible lap time so far (s).
    pub best_lap_time_s: Option<f64>,
    /// Error code of a failed job.
    pub error_code: Option<String>,
    /// Error message of a failed job.
    pub error_message: Option<String>,
    /// Times a worker started the job (more than 1 after a restart).
    pub attempts: u64,
    /// Whether a result is stored.
    pub has_result: bool,
}

/// A new job to insert.
pub struct NewJob<'a> {
    /// Its id.
    pub id: Uuid,
    /// Track name.
    pub track: &'a str,
    /// Vehicle name.
    pub vehicle: &'a str,
    /// The resolved request as JSON.
    pub request: &'a str,
    /// Evaluation budget.
    pub total: u64,
}

/// Whether the database takes writes, as the last write found it.
#[derive(Clone, Debug, PartialEq)]
pub struct StoreHealth {
    /// The last write (or probe) succeeded.
    pub writable: bool,
    /// Why it did not, when it did not.
    pub error: Option<String>,
    /// The result of `PRAGMA quick_check` at start: `ok`, or the problems found.
    pub quick_check: String,
}

/// The database.
pub struct Store {
    conn: Mutex<Connection>,
    /// A second connection for reads (WAL: they never wait for the writer,
    /// even while a failing write is retried); None in memory.
    read_conn: Option<Mutex<Connection>>,
    /// The file and its identity (device, inode) when it was opened; None in memory.
    file: Option<(PathBuf, (u64, u64))>,
    /// How long a failing write is retried before it is given up (s).
    write_budget: Duration,
    health: Mutex<StoreHealth>,
}

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS jobs (
    num INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    status TEXT NOT NULL,
    track TEXT NOT NULL,
    vehicle TEXT NOT NULL,
    request TEXT NOT NULL,
    total INTEGER NOT NULL,
    created_at REAL NOT NULL,
    started_at REAL,
    finished_at REAL,
    evaluations INTEGER NOT NULL DEFAULT 0,
    best_lap_time_s REAL,
    error_code TEXT,
    error_message TEXT,
    attempts INTEGER NOT NULL DEFAULT 0,
    result TEXT
);
CREATE INDEX IF NOT EXISTS jobs_by_status ON jobs(status, num);
CREATE TABLE IF NOT EXISTS events (
    job_id TEXT NOT NULL,
    seq INTEGER NOT NULL,
    data TEXT NOT NULL,
    PRIMARY KEY (job_id, seq)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS probe (id INTEGER PRIMARY KEY, at REAL NOT NULL);
";

const JOB_COLUMNS: &str = "id, status, track, vehicle, request, total, created_at, started_at, \
    finished_at, evaluations, best_lap_time_s, error_code, error_message, attempts, \
    result IS NOT NULL";

/// Seconds since the Unix epoch.
pub fn now_unix() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

fn row_to_job(r: &rusqlite::Row<'_>) -> rusqlite::Result<JobRow> {
    let id: String = r.get(0)?;
    let status: String = r.get(1)?;
    Ok(JobRow {
        id: Uuid::parse_str(&id).unwrap_or_default(),
        status: JobStatus::parse(&status).unwrap_or(JobStatus::Failed),
        track: r.get(2)?,
        vehicle: r.get(3)?,
        request: r.get(4)?,
        total: r.get::<_, i64>(5)? as u64,
        created_at: r.get(6)?,
        started_at: r.get(7)?,
        finished_at: r.get(8)?,
        evaluations: r.get::<_, i64>(9)? as u64,
        best_lap_time_s: r.get(10)?,
        error_code: r.get(11)?,
        error_message: r.get(12)?,
        attempts: r.get::<_, i64>(13)? as u64,
        has_result: r.get(14)?,
    })
}

type DbResult<T> = Result<T, String>;

fn db<T>(r: rusqlite::Result<T>) -> DbResult<T> {
    r.map_err(|e| format!("database: {e}"))
}

/// Whether a failed statement may succeed when tried again: the database
/// is locked by another connection, full, or its file cannot be written now.
fn is_transient(e: &rusqlite::Error) -> bool {
    matches!(
        e.sqlite_error_code(),
        Some(
            ErrorCode::DatabaseBusy
                | ErrorCode::DatabaseLocked
                | ErrorCode::DiskFull
                | ErrorCode::SystemIoFailure
                | ErrorCode::CannotOpen
                | ErrorCode::ReadOnly
        )
    )
}

#[cfg(unix)]
fn identity(path: &Path) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}

#[cfg(not(unix))]
fn identity(path: &Path) -> Option<(u64, u64)> {
    std::fs::metadata(path).ok().map(|_| (0, 0))
}

impl Store {
    /// Opens (or creates) the database file and its tables; a failing write
    /// is retried for up to `write_budget`.
    pub fn open(path: &Path, write_budget: Duration) -> DbResult<Store> {
        let conn = db(Connection::open(path))?;
        let reader = db(Connection::open(path))?;
        let id = identity(path).ok_or_else(|| {
            format!(
                "database: {} does not exist after opening it",
                path.display()
            )
        })?;
        let store = Store::init(conn, Some((path.to_path_buf(), id)), write_budget)?;
        db(reader.busy_timeout(Duration::from_millis(500)))?;
        Ok(Store {
            read_conn: Some(Mutex::new(reader)),
            ..store
        })
    }

    /// A database in memory (tests).
    pub fn in_memory() -> DbResult<Store> {
        Store::init(
            db(Connection::open_in_memory())?,
            None,
            Duration::from_secs(1),
        )
    }

    fn init(
        conn: Connection,
        file: Option<(PathBuf, (u64, u64))>,
        write_budget: Duration,
    ) -> DbResult<Store> {
        // Each try waits a little for a lock; `write` retries with backoff.
        db(conn.busy_timeout(write_budget.min(Duration::from_millis(500))))?;
        // WAL: readers do not block the writer; NORMAL sync is durable across
        // a process kill (only an OS crash may lose the last transactions).
        db(conn.pragma_update(None, "journal_mode", "WAL"))?;
        db(conn.pragma_update(None, "synchronous", "NORMAL"))?;
        // Page-level damage shows here at start rather than row by row later.
        let quick_check = match conn.prepare("PRAGMA quick_check(20)").and_then(|mut st| {
            st.query_map([], |r| r.get::<_, String>(0))
                .and_then(|r| r.collect::<rusqlite::Result<Vec<_>>>())
        }) {
            Ok(problems) => problems.join("; "),
            Err(e) => format!("the check could not run: {e}"),
        };
        db(conn.execute_batch(SCHEMA))?;
        Ok(Store {
            conn: Mutex::new(conn),
            read_conn: None,
            file,
            write_budget,
            health: Mutex::new(StoreHealth {
                writable: true,
                error: None,
                quick_check,
            }),
        })
    }

    fn conn(&self) -> std::sync::MutexGuard<'_, Connection> {
        // A panic while holding the lock leaves the connection usable: SQLite
        // rolls back an unfinished transaction itself.
        self.conn.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn reader(&self) -> std::sync::MutexGuard<'_, Connection> {
        match &self.read_conn {
            Some(r) => r.lock().unwrap_or_else(|e| e.into_inner()),
            None => self.conn(),
        }
    }

    /// Whether the database takes writes, and what the start-up check found.
    pub fn health(&self) -> StoreHealth {
        self.health
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    fn set_health(&self, error: Option<String>) {
        let mut h = self.health.lock().unwrap_or_else(|e| e.into_inner());
        if h.error != error {
            match &error {
                Some(e) => tracing::error!(error = %e, "the database cannot be written"),
                None => tracing::info!("the database takes writes again"),
            }
        }
        h.writable = error.is_none();
        h.error = error;
    }

    /// The path no longer names the file that was opened: writes would go to
    /// a file that is gone at the next start.
    fn replaced(&self) -> Option<String> {
        let (path, id) = self.file.as_ref()?;
        match identity(path) {
            Some(now) if now == *id => None,
            Some(_) => Some(format!(
                "the database file {} was replaced while the server ran; writes are refused until a restart",
                path.display()
            )),
            None => Some(format!(
                "the database file {} was deleted while the server ran; writes are refused until a restart",
                path.display()
            )),
        }
    }

    /// Runs a write, retrying transient failures with backoff (10 ms doubling
    /// to 1 s) for up to the write budget. Once the store knows it cannot
    /// write, an impatient caller (a client's request) gets one try only.
    fn write<T>(
        &self,
        patient: bool,
        mut f: impl FnMut(&mut Connection) -> rusqlite::Result<T>,
    ) -> DbResult<T> {
        if let Some(e) = self.replaced() {
            self.set_health(Some(e.clone()));
            return Err(e);
        }
        let budget = if patient || self.health().writable {
            self.write_budget
        } else {
            Duration::ZERO
        };
        let start = Instant::now();
        let mut pause = Duration::from_millis(10);
        loop {
            let outcome = f(&mut self.conn());
            match outcome {
                Ok(v) => {
                    if !self.health().writable {
                        self.set_health(None);
                    }
                    return Ok(v);
                }
                Err(e) if is_transient(&e) && start.elapsed() + pause <= budget => {
                    tracing::warn!(error = %e, "database write failed; retrying");
                    std::thread::sleep(pause);
                    pause = (pause * 2).min(Duration::from_secs(1));
                }
                Err(e) => {
                    let message = format!("database: {e}");
                    if is_transient(&e) {
                        self.set_health(Some(message.clone()));
                    }
                    return Err(message);
                }
            }
        }
    }

    /// Tries one small write: whether the database takes writes now.
    pub fn probe(&self) -> DbResult<()> {
        self.write(false, |c| {
            c.execute(
                "INSERT INTO probe (id, at) VALUES (1, ?1) \
                 ON CONFLICT (id) DO UPDATE SET at = excluded.at",
                params![now_unix()],
            )
        })
        .map(|_| ())
    }

    /// Inserts a queued job.
    pub fn insert_job(&self, job: &NewJob<'_>) -> DbResult<()> {
        let created = now_unix();
        self.write(false, |c| {
            c.execute(
                "INSERT INTO jobs (id, status, track, vehicle, request, total, created_at) \
                 VALUES (?1, 'queued', ?2, ?3, ?4, ?5, ?6)",
                params![
                    job.id.to_string(),
                    job.track,
                    job.vehicle,
                    job.request,
                    job.total as i64,
                    created
                ],
            )
        })
        .map(|_| ())
    }

    /// One job, without its result.
    pub fn job(&self, id: Uuid) -> DbResult<Option<JobRow>> {
        let conn = self.reader();
        db(conn
            .query_row(
                &format!("SELECT {JOB_COLUMNS} FROM jobs WHERE id = ?1"),
                params![id.to_string()],
                row_to_job,
            )
            .optional())
    }

    /// The stored result JSON of a job.
    pub fn result(&self, id: Uuid) -> DbResult<Option<String>> {
        let conn = self.reader();
        db(conn
            .query_row(
                "SELECT result FROM jobs WHERE id = ?1",
                params![id.to_string()],
                |r| r.get::<_, Option<String>>(0),
            )
            .optional())
        .map(Option::flatten)
    }

    /// Jobs newest first, optionally of one status, and how many match in all.
    pub fn list(
        &self,
        status: Option<JobStatus>,
        limit: u64,
        offset: u64,
    ) -> DbResult<(Vec<JobRow>, u64)> {
        let conn = self.reader();
        let status = status.map(|s| s.as_str());
        let mut stmt = db(conn.prepare_cached(&format!(
            "SELECT {JOB_COLUMNS} FROM jobs WHERE (?1 IS NULL OR status = ?1) \
             ORDER BY num DESC LIMIT ?2 OFFSET ?3"
        )))?;
        let rows = db(stmt
            .query_map(params![status, limit as i64, offset as i64], row_to_job)
            .and_then(|r| r.collect::<rusqlite::Result<Vec<_>>>()))?;
        let total: i64 = db(conn.query_row(
            "SELECT COUNT(*) FROM jobs WHERE (?1 IS NULL OR status = ?1)",
            params![status],
            |r| r.get(0),
        ))?;
        Ok((rows, total as u64))
    }

    /// Marks a queued job running; false when it is no longer queued (cancelled).
    pub fn claim(&self, id: Uuid) -> DbResult<bool> {
        let started = now_unix();
        self.write(true, |c| {
            c.execute(
                "UPDATE jobs SET status = 'running', started_at = COALESCE(started_at, ?2), \
                 attempts = attempts + 1 WHERE id = ?1 AND status = 'queued'",
                params![id.to_string(), started],
            )
        })
        .map(|n| n == 1)
    }

    /// Cancels a job that is still queued; false when it is not queued.
    pub fn cancel_queued(&self, id: Uuid) -> DbResult<bool> {
        let finished = now_unix();
        self.write(false, |c| {
            c.execute(
                "UPDATE jobs SET status = 'cancelled', finished_at = ?2 \
                 WHERE id = ?1 AND status = 'queued'",
                params![id.to_string(), finished],
            )
        })
        .map(|n| n == 1)
    }

    /// Stores a progress event and the job's progress in one transaction.
    /// An event already stored (same job and sequence number) is kept as it is.
    pub fn append_event(
        &self,
        id: Uuid,
        seq: u64,
        data: &str,
        best_lap_time_s: Option<f64>,
    ) -> DbResult<()> {
        self.write(true, |c| {
            let tx = c.transaction()?;
            tx.execute(
                "INSERT INTO events (job_id, seq, data) VALUES (?1, ?2, ?3) \
                 ON CONFLICT (job_id, seq) DO UPDATE SET data = excluded.data",
                params![id.to_string(), seq as i64, data],
            )?;
            tx.execute(
                "UPDATE jobs SET evaluations = MAX(evaluations, ?2), best_lap_time_s = ?3 WHERE id = ?1",
                params![id.to_string(), (seq + 1) as i64, best_lap_time_s],
            )?;
            tx.commit()
        })
    }

    /// Drops the events from `from` on and sets the evaluation count to it.
    pub fn truncate_events(&self, id: Uuid, from: u64) -> DbResult<()> {
        let from = i64::try_from(from).unwrap_or(i64::MAX);
        self.write(true, |c| {
            let tx = c.transaction()?;
            tx.execute(
                "DELETE FROM events WHERE job_id = ?1 AND seq >= ?2",
                params![id.to_string(), from],
            )?;
            tx.execute(
                "UPDATE jobs SET evaluations = MIN(evaluations, ?2) WHERE id = ?1",
                params![id.to_string(), from],
            )?;
            tx.commit()
        })
    }

    /// Events with sequence numbers above `after` (all when None), in order, at most `limit`.
    pub fn events_after(
        &self,
        id: Uuid,
        after: Option<u64>,
        limit: u64,
    ) -> DbResult<Vec<(u64, String)>> {
        let conn = self.reader();
        let mut stmt = db(conn.prepare_cached(
            "SELECT seq, data FROM events WHERE job_id = ?1 AND seq > ?2 ORDER BY seq LIMIT ?3",
        ))?;
        let after = after.map_or(-1, |a| i64::try_from(a).unwrap_or(i64::MAX));
        db(stmt
            .query_map(params![id.to_string(), after, limit as i64], |r| {
                Ok((r.get::<_, i64>(0)? as u64, r.get::<_, String>(1)?))
            })
            .and_then(|r| r.collect()))
    }

    /// Records the end of a job.
    pub fn finish(
        &self,
        id: Uuid,
        status: JobStatus,
        result: Option<&str>,
        error: Option<(&str, &str)>,
    ) -> DbResult<()> {
        let finished = now_unix();
        self.write(true, |c| {
            c.execute(
                "UPDATE jobs SET status = ?2, result = ?3, error_code = ?4, error_message = ?5, \
                 finished_at = ?6 WHERE id = ?1",
                params![
                    id.to_string(),
                    status.as_str(),
                    result,
                    error.map(|e| e.0),
                    error.map(|e| e.1),
                    finished
                ],
            )
        })
        .map(|_| ())
    }

    /// Puts a running job back in the queue (it was interrupted by a shutdown).
    pub fn requeue(&self, id: Uuid) -> DbResult<()> {
        self.write(true, |c| {
            c.execute(
                "UPDATE jobs SET status = 'queued' WHERE id = ?1 AND status = 'running'",
                params![id.to_string()],
            )
        })
        .map(|_| ())
    }

    /// After a restart: running jobs were interrupted and go back to the queue;
    /// returns every queued job, oldest first.
    pub fn recover(&self) -> DbResult<Vec<Uuid>> {
        self.write(true, |c| {
            c.execute(
                "UPDATE jobs SET status = 'queued' WHERE status = 'running'",
                [],
            )
        })?;
        let conn = self.reader();
        let mut stmt =
            db(conn.prepare("SELECT id FROM jobs WHERE status = 'queued' ORDER BY num"))?;
        let ids = db(stmt
            .query_map([], |r| r.get::<_, String>(0))
            .and_then(|r| r.collect::<rusqlite::Result<Vec<_>>>()))?;
        Ok(ids.iter().filter_map(|s| Uuid::parse_str(s).ok()).collect())
    }

    /// Number of jobs in every status.
    pub fn count_by_status(&self) -> DbResult<Vec<(JobStatus, u64)>> {
        let conn = self.reader();
        let mut stmt =
            db(conn.prepare_cached("SELECT status, COUNT(*) FROM jobs GROUP BY status"))?;
        let rows = db(stmt
            .query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, i64>(1)?)))
            .and_then(|r| r.collect::<rusqlite::Result<Vec<_>>>()))?;
        Ok(JobStatus::ALL
            .into_iter()
            .map(|s| {
                let n = rows
                    .iter()
                    .find(|(name, _)| name == s.as_str())
                    .map(|r| r.1)
                    .unwrap_or(0);
                (s, n as u64)
            })
            .collect())
    }

    /// Whether the database answers.
    pub fn ping(&self) -> DbResult<()> {
        db(self.reader().query_row("SELECT 1", [], |_| Ok(())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job(store: &Store) -> Uuid {
        let id = Uuid::new_v4();
        store
            .insert_job(&NewJob {
                id,
                track: "UCB",
                vehicle: "F110",
                request: "{}",
                total: 3,
            })
            .expect("insert");
        id
    }

    #[test]
    fn events_are_stored_once_and_read_in_order() {
        let store = Store::in_memory().expect("db");
        let id = job(&store);
        for seq in [0, 1, 1, 2] {
            store
                .append_event(id, seq, &format!("e{seq}"), Some(1.0))
                .expect("append");
        }
        let all = store.events_after(id, None, 100).expect("events");
        assert_eq!(
            all,
            vec![(0, "e0".into()), (1, "e1".into()), (2, "e2".into())]
        );
        assert_eq!(
            store.events_after(id, Some(1), 100).expect("events").len(),
            1
        );
        assert_eq!(store.job(id).expect("job").expect("row").evaluations, 3);
        // A recomputed evaluation (a replay that diverged) replaces the stored one.
        store
            .append_event(id, 1, "e1-new", Some(1.0))
            .expect("append");
        let all = store.events_after(id, None, 100).expect("events");
        assert_eq!(all.len(), 3);
        assert_eq!(all[1], (1, "e1-new".into()));
        // A resumed attempt that recomputes from event 1 drops what came after.
        store.truncate_events(id, 1).expect("truncate");
        assert_eq!(
            store.events_after(id, None, 100).expect("events"),
            vec![(0, "e0".into())]
        );
        assert_eq!(store.job(id).expect("job").expect("row").evaluations, 1);
    }

    #[test]
    fn a_cancelled_queued_job_cannot_be_claimed() {
        let store = Store::in_memory().expect("db");
        let id = job(&store);
        assert!(store.cancel_queued(id).expect("cancel"));
        assert!(!store.claim(id).expect("claim"));
        assert_eq!(
            store.job(id).expect("job").expect("row").status,
            JobStatus::Cancelled
        );
    }

    #[test]
    fn recovery_requeues_running_jobs_oldest_first() {
        let store = Store::in_memory().expect("db");
        let a = job(&store);
        let b = job(&store);
        assert!(store.claim(b).expect("claim"));
        assert_eq!(store.recover().expect("recover"), vec![a, b]);
    }
}
