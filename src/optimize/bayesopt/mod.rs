//! The paper's Algorithm 2: Bayesian optimisation of the node offsets w,
//! with uniform random search as the baseline (`method: bo`).
//!
//! After argmin's split: the *problem* ([`search::Evaluator`]: w -> lap
//! time by Algorithm 1 and the containment check), the *solver*
//! ([`acquisition`] over the Gaussian process of [`gp`]: which w to try
//! next; [`special`] holds the normal distribution's functions it needs), the
//! *executor* ([`search::optimize_nodes`]: initial design, loop, termination,
//! replay of stored evaluations) and the *observer* (a callback that receives
//! every evaluation).
//!
//! Reference: A. Jain and M. Morari, "Computing the racing line using
//! Bayesian optimization", IEEE CDC 2020, section IV-C.

pub mod acquisition;
pub mod gp;
pub mod search;
pub mod special;
