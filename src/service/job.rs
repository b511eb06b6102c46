//! A job as the engine and the HTTP layer see it, whichever store keeps it.

use crate::optimize::{Comparison, OptimizeOptions};
use crate::track::Track;
use crate::vehicle::Vehicle;
use serde_json::Value;
use uuid::Uuid;

/// Where a job is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum JobStatus {
    /// Waiting for a worker (also after a restart or a lost lease interrupted it).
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

    /// The lowercase name used in JSON, the databases and query strings.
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

impl std::fmt::Display for JobStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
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
    /// Times a worker started the job (more than 1 after a restart or a
    /// lost lease); the current attempt is the fencing token of its writes.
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

/// How a job ended, to store.
#[derive(Clone, Debug)]
pub struct JobEnd {
    /// Its final status.
    pub status: JobStatus,
    /// The result JSON, where the run gave one.
    pub result: Option<String>,
    /// Error code and message of a failed job.
    pub error: Option<(String, String)>,
    /// The lap time of the result's line, where the run gave one: the job's
    /// best lap from then on. Progress records of a descent's coarse levels
    /// are timed on their own (coarser) samples and can lie below it.
    pub best_lap_time_s: Option<f64>,
}

/// A validated job: what a worker needs to run it (parsed from a request
/// and read back from the store in [`super::input`]).
#[derive(Clone, Debug)]
pub struct JobSpec {
    /// The track.
    pub track: Track,
    /// The track as stored: its built-in name or the inline object.
    pub track_ref: Value,
    /// The vehicle.
    pub vehicle: Vehicle,
    /// The options: of the run, or for a comparison the base options
    /// (unresolved, as the arms change them) that each arm changes.
    pub options: OptimizeOptions,
    /// The arms and seeds of a comparison job (`options.trials`,
    /// `options.arms`); None for a job of one run.
    pub comparison: Option<Comparison>,
}
