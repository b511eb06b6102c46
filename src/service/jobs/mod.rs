//! The job engine: a bounded queue in the store, worker threads that claim
//! jobs from it and run the optimiser off the async runtime, leases kept by
//! a heartbeat, cancellation flags, and the broadcast of progress events to
//! live subscribers of this process.
//!
//! `engine`: the queue, the live jobs and what the API asks of them;
//! `execute`: how a worker thread runs a claimed job and records its end.

mod engine;
mod execute;

pub use engine::*;
pub use execute::comparison_json;
