//! Acquisition functions for minimising lap time, and their maximiser (the
//! "next candidate" step of Jain & Morari's Algorithm 2).
//!
//! The split is BoTorch's `AcquisitionFunction.forward` / `optimize_acqf`:
//!
//! - an [`AcquisitionFunction`] scores a point of the unit box (larger is
//!   better): [`ExpectedImprovement`], [`LogExpectedImprovement`],
//!   [`NoisyEi`], the [`Constrained`] product with the probability of
//!   feasibility and [`ProbabilityOfFeasibility`] alone;
//! - an [`AcquisitionStrategy`] builds the function of an iteration from its
//!   [`Models`] (the GPs and the incumbent), or asks for uniform draws
//!   (random search). The built-in [`Acquisition`] names (`ei`, `nei`,
//!   `random`, as the CLI and HTTP options spell them) are strategies; a
//!   user's own type implementing the trait plugs into
//!   [`crate::optimize::Optimization::acquisition_strategy`];
//! - [`optimize_acqf`] maximises any function over the box from raw samples
//!   ([`raw_samples`]) with projected L-BFGS; [`propose`] puts the three
//!   together.
//!
//! Reference: M. Balandat et al., "BoTorch: a framework for efficient
//! Monte-Carlo Bayesian optimization", NeurIPS 2020.

mod constrained;
mod ei;
mod function;
mod maximize;
mod nei;
pub(crate) mod parallel;
mod strategy;

pub use constrained::{Constrained, Feasibility, ProbabilityOfFeasibility};
pub use ei::{
    expected_improvement, log_expected_improvement, log_expected_improvement_with_gradient,
    mean_std_with_gradient, ExpectedImprovement, LogExpectedImprovement,
};
pub use function::AcquisitionFunction;
pub use maximize::{
    maximize, maximize_constrained, optimize_acqf, propose, raw_samples, MaximizeSettings, Proposal,
};
pub use nei::{qmc_normal_samples, NoisyEi};
pub use strategy::{Acquisition, AcquisitionStrategy, Models};
