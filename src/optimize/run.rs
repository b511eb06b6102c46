//! One optimisation run as the CLI, the service and the benchmarks start
//! it: the problem (track, vehicle, options) first, then what watches and
//! steers it (an observer of every evaluation, a cancel flag, the stored
//! evaluations of an interrupted run), then [`Optimization::run`]. After
//! argmin's `Executor`: `Executor::new(problem, solver).add_observer(..).run()`.

use super::acquisition::AcquisitionStrategy;
use super::search::{optimize_with, Evaluation, OptimizeResult};
use super::{check, OptimizeError, OptimizeOptions};
use crate::track::Track;
use crate::vehicle::Vehicle;
use std::sync::atomic::AtomicBool;

/// A configured run; see the module documentation.
pub struct Optimization<'a> {
    track: &'a Track,
    vehicle: &'a Vehicle,
    options: OptimizeOptions,
    observer: Box<dyn FnMut(&Evaluation) + 'a>,
    cancel: Option<&'a AtomicBool>,
    replay: &'a [Evaluation],
    strategy: Option<Box<dyn AcquisitionStrategy + 'a>>,
}

impl<'a> Optimization<'a> {
    /// The run of `options` (the method among them) on `track` for `vehicle`.
    pub fn new(track: &'a Track, vehicle: &'a Vehicle, options: &OptimizeOptions) -> Self {
        Optimization {
            track,
            vehicle,
            options: options.clone(),
            observer: Box::new(|_| {}),
            cancel: None,
            replay: &[],
            strategy: None,
        }
    }

    /// Calls `observer` with every new evaluation (one per BO candidate or
    /// descent iteration), in order.
    pub fn observer(mut self, observer: impl FnMut(&Evaluation) + 'a) -> Self {
        self.observer = Box::new(observer);
        self
    }

    /// Stops the run, with the best line so far, once `flag` is set.
    pub fn cancel_on(mut self, flag: &'a AtomicBool) -> Self {
        self.cancel = Some(flag);
        self
    }

    /// Resumes an interrupted run from its stored evaluations: they are
    /// replayed, not sent to the observer again, and the run ends as the
    /// uninterrupted one would.
    pub fn resume_from(mut self, stored: &'a [Evaluation]) -> Self {
        self.replay = stored;
        self
    }

    /// Chooses the candidates of `bo` with `strategy` (an acquisition of the
    /// caller's own, see [`AcquisitionStrategy`]) instead of
    /// `options.acquisition`; a resumed run must use the same strategy.
    pub fn acquisition_strategy(mut self, strategy: impl AcquisitionStrategy + 'a) -> Self {
        self.strategy = Some(Box::new(strategy));
        self
    }

    /// The options of the run.
    pub fn options(&self) -> &OptimizeOptions {
        &self.options
    }

    /// Everything the run would refuse, checked without running it.
    pub fn check(&self) -> Result<(), OptimizeError> {
        check(self.track, self.vehicle, &self.options)
    }

    /// Runs to the end: the budget, convergence, the cancel flag or patience.
    pub fn run(mut self) -> Result<OptimizeResult, OptimizeError> {
        let never = AtomicBool::new(false);
        let cancel = self.cancel.unwrap_or(&never);
        let builtin = self.options.acquisition;
        let strategy = self.strategy.as_deref().unwrap_or(&builtin);
        optimize_with(
            self.track,
            self.vehicle,
            &self.options,
            strategy,
            &mut *self.observer,
            cancel,
            self.replay,
        )
    }
}
