//! Why an optimisation could not run, and what is wrong with a comparison.

use super::options::OptionsError;

/// Why an optimisation could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptimizeError {
    /// Bad options.
    #[error(transparent)]
    Options(#[from] OptionsError),
    /// The candidate space could not be built.
    #[error(transparent)]
    Candidate(#[from] crate::candidate::CandidateError),
    /// The vehicle is invalid.
    #[error(transparent)]
    Vehicle(#[from] crate::vehicle::VehicleError),
    /// Not one candidate was feasible: no racing line to report.
    #[error(
        "no feasible line found in {0} evaluations (every candidate left the track or failed)"
    )]
    NoFeasibleLine(usize),
    /// No offset-line space for this track, margin and node count.
    #[error(transparent)]
    Offset(#[from] crate::offset::OffsetError),
    /// The best line could not be re-timed at the fine resolution.
    #[error("the best line could not be re-evaluated at the fine resolution: {0}")]
    FineEvaluation(String),
    /// An offset-line method failed.
    #[error("{0}")]
    Method(String),
    /// A comparison that makes no sense.
    #[error(transparent)]
    Comparison(#[from] ComparisonError),
    /// Cancelled before any feasible line was found.
    #[error("cancelled")]
    Cancelled,
}

/// What is wrong with a comparison: the field (`trials`, `arms[1].options.nodes`)
/// and the problem.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ComparisonError {
    /// The field at fault.
    pub field: String,
    /// What is wrong with it.
    pub message: String,
}
