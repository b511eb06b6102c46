//! The embedded store: an SQLite file (WAL mode, one writing connection
//! behind a mutex, one for reads) that one process owns.
//!
//! Writes that fail because the database is locked, full or cannot be
//! written are retried with backoff for up to the store's write budget; the
//! store remembers whether its last write failed (readiness), and refuses
//! every write once the file at its path is no longer the file it opened
//! (deleted or replaced while the server runs).

use super::{
    counts_in_order, decode, encode, now_unix, sql_window, Claim, HealthCell, JobStore, StoreError,
    StoreHealth,
};
use crate::optimize::Evaluation;
use crate::service::job::{JobEnd, JobRow, JobStatus, NewJob};
use rusqlite::{params, Connection, ErrorCode, OptionalExtension};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};
use uuid::Uuid;

/// The database.
pub struct SqliteStore {
    conn: Mutex<Connection>,
    /// A second connection for reads (WAL: they never wait for the writer,
    /// even while a failing write is retried); None in memory.
    read_conn: Option<Mutex<Connection>>,
    /// The file and its identity (device, inode) when it was opened; None in memory.
    file: Option<(PathBuf, (u64, u64))>,
    /// How long a failing write is retried before it is given up (s).
    write_budget: Duration,
    health: HealthCell,
}

/// Pages in the WAL after which a commit checkpoints it.
pub const WAL_CHECKPOINT_PAGES: i64 = 64;

/// The free space the store needs besides its rows (bytes): the WAL's size
/// at most, to which it is cut back after each checkpoint.
pub const WAL_HEADROOM_BYTES: i64 = 1 << 20;

/// Below this many bytes free on the database's volume the store counts as
/// full: it takes no new job (a claim that commits into the WAL's slack
/// would start a job whose evaluations cannot be stored) and says so in its
/// health, whether or not a small write still fits.
pub const MIN_FREE_BYTES: u64 = 64 << 10;

/// The schema's versions, applied in order; `PRAGMA user_version` counts
/// those applied.
const MIGRATIONS: [&str; 2] = [
    // 1: the schema of the versions before migrations (hence IF NOT EXISTS:
    // their files have it already).
    "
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
",
    // 2: evaluations in a table of their own (the events of earlier versions
    // carried them; they move here and the events go); leases and cancel
    // requests.
    "
CREATE TABLE evaluations (
    job_id TEXT NOT NULL,
    idx INTEGER NOT NULL,
    lap_time_s REAL,
    best_lap_time_s REAL,
    data TEXT NOT NULL,
    PRIMARY KEY (job_id, idx)
) WITHOUT ROWID;
INSERT INTO evaluations (job_id, idx, lap_time_s, best_lap_time_s, data)
    SELECT job_id, seq, json_extract(data, '$.lap_time_s'), json_extract(data, '$.best_lap_time_s'),
           json_extract(data, '$.evaluation')
    FROM events WHERE json_extract(data, '$.evaluation') IS NOT NULL;
DROP TABLE events;
ALTER TABLE jobs ADD COLUMN lease_owner TEXT;
ALTER TABLE jobs ADD COLUMN lease_expires_at REAL;
ALTER TABLE jobs ADD COLUMN cancel_requested INTEGER NOT NULL DEFAULT 0;
",
];

const JOB_COLUMNS: &str = "id, status, track, vehicle, request, total, created_at, started_at, \
    finished_at, evaluations, best_lap_time_s, error_code, error_message, attempts, \
    result IS NOT NULL";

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

type DbResult<T> = Result<T, StoreError>;

fn db<T>(r: rusqlite::Result<T>) -> DbResult<T> {
    r.map_err(|e| StoreError::Database(e.to_string()))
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

/// Bytes free to an unprivileged writer on the volume that holds `path`;
/// None when it cannot be told.
#[cfg(unix)]
fn free_bytes(path: &Path) -> Option<u64> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty())?;
    let s = rustix::fs::statvfs(dir).ok()?;
    Some(s.f_bavail.saturating_mul(s.f_frsize))
}

#[cfg(not(unix))]
fn free_bytes(_path: &Path) -> Option<u64> {
    None
}

#[cfg(not(unix))]
fn identity(path: &Path) -> Option<(u64, u64)> {
    std::fs::metadata(path).ok().map(|_| (0, 0))
}

/// Applies the migrations the file has not had yet, each in a transaction.
fn migrate(conn: &mut Connection) -> DbResult<()> {
    let known = MIGRATIONS.len() as i64;
    let found: i64 = db(conn.query_row("PRAGMA user_version", [], |r| r.get(0)))?;
    if found > known {
        return Err(StoreError::NewerSchema { found, known });
    }
    for (version, sql) in MIGRATIONS.iter().enumerate().skip(found as usize) {
        let tx = db(conn.transaction())?;
        db(tx.execute_batch(sql))?;
        db(tx.pragma_update(None, "user_version", version as i64 + 1))?;
        db(tx.commit())?;
        tracing::info!(version = version + 1, "applied database migration");
    }
    Ok(())
}

impl SqliteStore {
    /// Opens (or creates) the database file and its tables; a failing write
    /// is retried for up to `write_budget`.
    pub fn open(path: &Path, write_budget: Duration) -> DbResult<SqliteStore> {
        let conn = db(Connection::open(path))?;
        let reader = db(Connection::open(path))?;
        let id = identity(path).ok_or_else(|| {
            StoreError::Database(format!(
                "{} does not exist after opening it",
                path.display()
            ))
        })?;
        let store = SqliteStore::init(conn, Some((path.to_path_buf(), id)), write_budget)?;
        db(reader.busy_timeout(Duration::from_millis(500)))?;
        Ok(SqliteStore {
            read_conn: Some(Mutex::new(reader)),
            ..store
        })
    }

    /// A database in memory (tests).
    #[cfg(test)]
    pub(crate) fn in_memory() -> DbResult<SqliteStore> {
        SqliteStore::init(
            db(Connection::open_in_memory())?,
            None,
            Duration::from_secs(1),
        )
    }

    fn init(
        mut conn: Connection,
        file: Option<(PathBuf, (u64, u64))>,
        write_budget: Duration,
    ) -> DbResult<SqliteStore> {
        // Each try waits a little for a lock; `write` retries with backoff.
        db(conn.busy_timeout(write_budget.min(Duration::from_millis(500))))?;
        // WAL: readers do not block the writer; NORMAL sync is durable across
        // a process kill (only an OS crash may lose the last transactions).
        db(conn.pragma_update(None, "journal_mode", "WAL"))?;
        db(conn.pragma_update(None, "synchronous", "NORMAL"))?;
        // A small WAL: checkpointed every 64 pages (256 KiB, SQLite's
        // default is 1000 pages, 4 MiB) and cut back to 1 MiB after, so that
        // the file needs a stated, small headroom ([`WAL_HEADROOM_BYTES`])
        // besides its rows, not 4 MiB before the first checkpoint.
        db(conn.pragma_update(None, "wal_autocheckpoint", WAL_CHECKPOINT_PAGES))?;
        db(conn.pragma_update(None, "journal_size_limit", WAL_HEADROOM_BYTES))?;
        // Page-level damage shows here at start rather than row by row later.
        let quick_check = match conn.prepare("PRAGMA quick_check(20)").and_then(|mut st| {
            st.query_map([], |r| r.get::<_, String>(0))
                .and_then(|r| r.collect::<rusqlite::Result<Vec<_>>>())
        }) {
            Ok(problems) => problems.join("; "),
            Err(e) => format!("the check could not run: {e}"),
        };
        migrate(&mut conn)?;
        Ok(SqliteStore {
            conn: Mutex::new(conn),
            read_conn: None,
            file,
            write_budget,
            health: HealthCell::new(quick_check),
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

    /// The volume is full (less than [`MIN_FREE_BYTES`] free): records it in
    /// the health (as a failed write would) and says why.
    fn volume_full(&self) -> Option<String> {
        let (path, _) = self.file.as_ref()?;
        let free = free_bytes(path)?;
        if free >= MIN_FREE_BYTES {
            return None;
        }
        let e = format!(
            "the volume of the database file {} is full ({free} bytes free, at least {MIN_FREE_BYTES} needed); no job is started until it has room",
            path.display()
        );
        self.health.set(Some(e.clone()));
        Some(e)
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
            self.health.set(Some(e.clone()));
            return Err(StoreError::Refused(e));
        }
        let budget = if patient || self.health.get().writable {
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
                    self.health.set(None);
                    return Ok(v);
                }
                Err(e) if is_transient(&e) => {
                    // Readiness says so from the first failed try on, not
                    // only once the budget is spent.
                    let error = StoreError::Database(e.to_string());
                    self.health.set(Some(error.to_string()));
                    if start.elapsed() + pause > budget {
                        return Err(error);
                    }
                    tracing::warn!(error = %e, "database write failed; retrying");
                    std::thread::sleep(pause);
                    pause = (pause * 2).min(Duration::from_secs(1));
                }
                Err(e) => return Err(StoreError::Database(e.to_string())),
            }
        }
    }

    /// A write that only the claim's attempt may make: `f` says whether the
    /// job was still the attempt's.
    fn fenced(
        &self,
        claim: &Claim,
        f: impl FnMut(&mut Connection) -> rusqlite::Result<bool>,
    ) -> DbResult<()> {
        if self.write(true, f)? {
            Ok(())
        } else {
            Err(StoreError::LeaseLost {
                id: claim.id,
                attempt: claim.attempt,
            })
        }
    }
}

/// The condition of a fenced write: the job is the attempt's and running.
const OWNED: &str = "id = ?1 AND attempts = ?2 AND status = 'running'";

impl JobStore for SqliteStore {
    fn describe(&self) -> String {
        self.file.as_ref().map_or_else(
            || "sqlite (in memory)".to_string(),
            |(p, _)| format!("sqlite {}", p.display()),
        )
    }

    fn is_shared(&self) -> bool {
        false
    }

    fn health(&self) -> StoreHealth {
        self.volume_full();
        self.health.get()
    }

    fn probe(&self) -> DbResult<()> {
        if let Some(e) = self.volume_full() {
            return Err(StoreError::Refused(e));
        }
        self.write(false, |c| {
            c.execute(
                "INSERT INTO probe (id, at) VALUES (1, ?1) \
                 ON CONFLICT (id) DO UPDATE SET at = excluded.at",
                params![now_unix()],
            )
        })
        .map(|_| ())
    }

    fn ping(&self) -> DbResult<()> {
        db(self.reader().query_row("SELECT 1", [], |_| Ok(())))
    }

    fn insert_job(&self, job: &NewJob<'_>) -> DbResult<()> {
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

    fn job(&self, id: Uuid) -> DbResult<Option<JobRow>> {
        let conn = self.reader();
        db(conn
            .query_row(
                &format!("SELECT {JOB_COLUMNS} FROM jobs WHERE id = ?1"),
                params![id.to_string()],
                row_to_job,
            )
            .optional())
    }

    fn result(&self, id: Uuid) -> DbResult<Option<String>> {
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

    fn list(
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

    fn count_by_status(&self) -> DbResult<Vec<(JobStatus, u64)>> {
        let conn = self.reader();
        let mut stmt =
            db(conn.prepare_cached("SELECT status, COUNT(*) FROM jobs GROUP BY status"))?;
        let rows = db(stmt
            .query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, i64>(1)?)))
            .and_then(|r| r.collect::<rusqlite::Result<Vec<_>>>()))?;
        Ok(counts_in_order(&rows))
    }

    fn claim_next(&self, owner: &str, lease: Duration) -> DbResult<Option<Claim>> {
        // One process owns the file: a running job is never another's to
        // take over, so only queued jobs are claimed.
        let now = now_unix();
        // In a transaction: an autocommit `UPDATE ... RETURNING` hands out
        // its row before its commit, whose failure (a full disk) would go
        // unseen and leave the job queued under a claim. On a full volume no
        // job is claimed, even when the claim would fit in the WAL.
        if let Some(e) = self.volume_full() {
            return Err(StoreError::Refused(e));
        }
        let claimed = self.write(true, |c| {
            let tx = c.transaction()?;
            let row = tx
                .query_row(
                    "UPDATE jobs SET status = 'running', started_at = COALESCE(started_at, ?1), \
                     attempts = attempts + 1, lease_owner = ?2, lease_expires_at = ?3 \
                     WHERE num = (SELECT num FROM jobs WHERE status = 'queued' ORDER BY num LIMIT 1) \
                     RETURNING id, attempts",
                    params![now, owner, now + lease.as_secs_f64()],
                    |r| Ok((r.get::<_, String>(0)?, r.get::<_, i64>(1)?)),
                )
                .optional()?;
            tx.commit()?;
            Ok(row)
        })?;
        Ok(claimed.and_then(|(id, attempt)| {
            Some(Claim {
                id: Uuid::parse_str(&id).ok()?,
                attempt: attempt as u64,
            })
        }))
    }

    fn heartbeat(&self, claim: &Claim, lease: Duration) -> DbResult<bool> {
        let cancel = self.write(true, |c| {
            // In a transaction, as a claim: the commit's failure is seen.
            let tx = c.transaction()?;
            let row = tx
                .query_row(
                    &format!("UPDATE jobs SET lease_expires_at = ?3 WHERE {OWNED} RETURNING cancel_requested"),
                    params![
                        claim.id.to_string(),
                        claim.attempt as i64,
                        now_unix() + lease.as_secs_f64()
                    ],
                    |r| r.get::<_, bool>(0),
                )
                .optional()?;
            tx.commit()?;
            Ok(row)
        })?;
        cancel.ok_or(StoreError::LeaseLost {
            id: claim.id,
            attempt: claim.attempt,
        })
    }

    fn cancel_queued(&self, id: Uuid) -> DbResult<bool> {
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

    fn request_cancel(&self, id: Uuid) -> DbResult<bool> {
        self.write(false, |c| {
            c.execute(
                "UPDATE jobs SET cancel_requested = 1 WHERE id = ?1 AND status = 'running'",
                params![id.to_string()],
            )
        })
        .map(|n| n == 1)
    }

    fn append_evaluation(&self, claim: &Claim, e: &Evaluation) -> DbResult<()> {
        let data = encode(e);
        self.fenced(claim, |c| {
            let tx = c.transaction()?;
            let owned = tx.execute(
                &format!(
                    "UPDATE jobs SET evaluations = MAX(evaluations, ?3), best_lap_time_s = \
                     COALESCE(MIN(best_lap_time_s, ?4), best_lap_time_s, ?4) WHERE {OWNED}"
                ),
                params![
                    claim.id.to_string(),
                    claim.attempt as i64,
                    (e.index + 1) as i64,
                    e.best_lap_time_s
                ],
            )? == 1;
            if owned {
                tx.execute(
                    "INSERT INTO evaluations (job_id, idx, lap_time_s, best_lap_time_s, data) \
                     VALUES (?1, ?2, ?3, ?4, ?5) ON CONFLICT (job_id, idx) DO UPDATE SET \
                     lap_time_s = excluded.lap_time_s, best_lap_time_s = excluded.best_lap_time_s, \
                     data = excluded.data",
                    params![
                        claim.id.to_string(),
                        e.index as i64,
                        e.lap_time_s,
                        e.best_lap_time_s,
                        data
                    ],
                )?;
                tx.commit()?;
            }
            Ok(owned)
        })
    }

    fn truncate_evaluations(&self, claim: &Claim, from: u64) -> DbResult<()> {
        let from = i64::try_from(from).unwrap_or(i64::MAX);
        self.fenced(claim, |c| {
            let tx = c.transaction()?;
            let owned = tx.execute(
                &format!(
                    "UPDATE jobs SET evaluations = MIN(evaluations, ?3), best_lap_time_s = \
                     (SELECT MIN(best_lap_time_s) FROM evaluations WHERE job_id = ?1 AND idx < ?3) \
                     WHERE {OWNED}"
                ),
                params![claim.id.to_string(), claim.attempt as i64, from],
            )? == 1;
            if owned {
                tx.execute(
                    "DELETE FROM evaluations WHERE job_id = ?1 AND idx >= ?2",
                    params![claim.id.to_string(), from],
                )?;
                tx.commit()?;
            }
            Ok(owned)
        })
    }

    fn evaluations_after(
        &self,
        id: Uuid,
        after: Option<u64>,
        limit: u64,
    ) -> DbResult<Vec<Evaluation>> {
        let conn = self.reader();
        let mut stmt = db(conn.prepare_cached(
            "SELECT idx, data FROM evaluations WHERE job_id = ?1 AND idx > ?2 ORDER BY idx LIMIT ?3",
        ))?;
        let (after, limit) = sql_window(after, limit);
        let rows = db(stmt
            .query_map(params![id.to_string(), after, limit], |r| {
                Ok((r.get::<_, i64>(0)? as u64, r.get::<_, String>(1)?))
            })
            .and_then(|r| r.collect::<rusqlite::Result<Vec<_>>>()))?;
        rows.iter()
            .map(|(index, data)| decode(id, *index, data))
            .collect()
    }

    fn finish(&self, id: Uuid, attempt: u64, end: &JobEnd) -> DbResult<()> {
        let finished = now_unix();
        let error = end.error.as_ref();
        let owned = self.write(true, |c| {
            c.execute(
                "UPDATE jobs SET status = ?3, result = ?4, error_code = ?5, error_message = ?6, \
                 finished_at = ?7, lease_owner = NULL, \
                 best_lap_time_s = COALESCE(?8, best_lap_time_s) WHERE id = ?1 AND attempts = ?2 \
                 AND status IN ('queued', 'running')",
                params![
                    id.to_string(),
                    attempt as i64,
                    end.status.as_str(),
                    end.result,
                    error.map(|e| &e.0),
                    error.map(|e| &e.1),
                    finished,
                    end.best_lap_time_s
                ],
            )
        })? == 1;
        if owned {
            Ok(())
        } else {
            Err(StoreError::LeaseLost { id, attempt })
        }
    }

    fn requeue(&self, claim: &Claim) -> DbResult<()> {
        self.fenced(claim, |c| {
            Ok(c.execute(
                &format!("UPDATE jobs SET status = 'queued', lease_owner = NULL WHERE {OWNED}"),
                params![claim.id.to_string(), claim.attempt as i64],
            )? == 1)
        })
    }

    fn recover(&self) -> DbResult<u64> {
        self.write(true, |c| {
            c.execute(
                "UPDATE jobs SET status = 'queued', lease_owner = NULL WHERE status = 'running'",
                [],
            )
        })?;
        self.queue_depth()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn job(store: &dyn JobStore) -> Uuid {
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

    fn evaluation(index: usize, lap_time_s: f64) -> Evaluation {
        serde_json::from_value(serde_json::json!({
            "index": index, "w": [0.1, -0.2], "lap_time_s": lap_time_s, "status": "ok",
            "solver_status": null, "excursion_m": 0.0, "best_lap_time_s": lap_time_s,
            "acquisition_value": null, "wall_time_s": 0.5,
        }))
        .expect("an evaluation")
    }

    const LEASE: Duration = Duration::from_secs(10);

    #[test]
    fn evaluations_are_stored_once_and_read_back_in_order() {
        let store = SqliteStore::in_memory().expect("db");
        let id = job(&store);
        let claim = store.claim_next("w", LEASE).expect("claim").expect("a job");
        assert_eq!(claim, Claim { id, attempt: 1 });
        for (i, t) in [(0, 9.0), (1, 8.0), (1, 8.0), (2, 7.5)] {
            store
                .append_evaluation(&claim, &evaluation(i, t))
                .expect("append");
        }
        let all = store.evaluations_after(id, None, 100).expect("evaluations");
        let indices: Vec<usize> = all.iter().map(|e| e.index).collect();
        assert_eq!(indices, vec![0, 1, 2]);
        assert_eq!(all[2].lap_time_s, Some(7.5));
        assert_eq!(
            store
                .evaluations_after(id, Some(1), 100)
                .expect("after")
                .len(),
            1
        );
        assert_eq!(store.job(id).expect("job").expect("row").evaluations, 3);
        // A recomputed evaluation replaces the stored one.
        store
            .append_evaluation(&claim, &evaluation(1, 8.5))
            .expect("append");
        let all = store.evaluations_after(id, None, 100).expect("evaluations");
        assert_eq!(all[1].lap_time_s, Some(8.5));
        // A resumed attempt that recomputes from evaluation 1 drops what came after.
        store.truncate_evaluations(&claim, 1).expect("truncate");
        assert_eq!(
            store
                .evaluations_after(id, None, 100)
                .expect("evaluations")
                .len(),
            1
        );
        assert_eq!(store.job(id).expect("job").expect("row").evaluations, 1);
    }

    #[test]
    fn a_stale_attempt_cannot_write_over_the_next_one() {
        let store = SqliteStore::in_memory().expect("db");
        let id = job(&store);
        let first = store.claim_next("a", LEASE).expect("claim").expect("a job");
        store
            .append_evaluation(&first, &evaluation(0, 9.0))
            .expect("append");
        store.requeue(&first).expect("requeue");
        let second = store.claim_next("b", LEASE).expect("claim").expect("a job");
        assert_eq!(second.attempt, 2);
        let stale = store.append_evaluation(&first, &evaluation(1, 1.0));
        assert_eq!(stale, Err(StoreError::LeaseLost { id, attempt: 1 }));
        assert!(matches!(
            store.heartbeat(&first, LEASE),
            Err(StoreError::LeaseLost { .. })
        ));
        let end = JobEnd {
            status: JobStatus::Done,
            result: Some("{}".into()),
            error: None,
            best_lap_time_s: None,
        };
        assert!(store.finish(id, 1, &end).is_err());
        assert_eq!(
            store
                .evaluations_after(id, None, 100)
                .expect("evaluations")
                .len(),
            1
        );
        store.finish(id, 2, &end).expect("the owner finishes");
        assert_eq!(
            store.job(id).expect("job").expect("row").status,
            JobStatus::Done
        );
    }

    #[test]
    fn a_cancel_request_reaches_the_heartbeat_of_the_running_attempt() {
        let store = SqliteStore::in_memory().expect("db");
        let id = job(&store);
        assert!(!store.request_cancel(id).expect("not running yet"));
        let claim = store.claim_next("w", LEASE).expect("claim").expect("a job");
        assert!(!store.heartbeat(&claim, LEASE).expect("beat"));
        assert!(store.request_cancel(id).expect("request"));
        assert!(store.heartbeat(&claim, LEASE).expect("beat"));
    }

    #[test]
    fn a_cancelled_queued_job_cannot_be_claimed() {
        let store = SqliteStore::in_memory().expect("db");
        let id = job(&store);
        assert!(store.cancel_queued(id).expect("cancel"));
        assert_eq!(store.claim_next("w", LEASE).expect("claim"), None);
        assert_eq!(
            store.job(id).expect("job").expect("row").status,
            JobStatus::Cancelled
        );
    }

    #[test]
    fn recovery_requeues_running_jobs_and_they_are_claimed_oldest_first() {
        let store = SqliteStore::in_memory().expect("db");
        let a = job(&store);
        let b = job(&store);
        assert_eq!(
            store.claim_next("w", LEASE).expect("claim").map(|c| c.id),
            Some(a)
        );
        assert_eq!(store.recover().expect("recover"), 2);
        assert_eq!(
            store.claim_next("w", LEASE).expect("claim").map(|c| c.id),
            Some(a)
        );
        assert_eq!(
            store.claim_next("w", LEASE).expect("claim").map(|c| c.id),
            Some(b)
        );
    }

    #[test]
    fn a_file_of_the_version_before_migrations_keeps_its_evaluations() {
        let dir = std::env::temp_dir().join(format!("raceline-migrate-{}", Uuid::new_v4()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("old.db");
        let id = Uuid::new_v4();
        {
            let c = Connection::open(&path).expect("open");
            c.execute_batch(MIGRATIONS[0]).expect("old schema");
            c.execute(
                "INSERT INTO jobs (id, status, track, vehicle, request, total, created_at) \
                 VALUES (?1, 'running', 'UCB', 'F110', '{}', 3, 0)",
                params![id.to_string()],
            )
            .expect("job");
            let e = serde_json::to_string(&evaluation(0, 9.25)).expect("json");
            c.execute(
                "INSERT INTO events (job_id, seq, data) VALUES (?1, 0, ?2)",
                params![id.to_string(), format!("{{\"seq\":0,\"evaluation\":{e}}}")],
            )
            .expect("event");
        }
        let store = SqliteStore::open(&path, Duration::from_secs(1)).expect("migrated");
        let all = store.evaluations_after(id, None, 10).expect("evaluations");
        assert_eq!(all.len(), 1);
        assert_eq!(all[0].lap_time_s, Some(9.25));
        drop(store);
        let again = SqliteStore::open(&path, Duration::from_secs(1)).expect("reopened");
        assert_eq!(
            again
                .evaluations_after(id, None, 10)
                .expect("evaluations")
                .len(),
            1
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
