//! One optimisation run as the CLI, the service and the benchmarks start
//! it: the problem (track, vehicle, options) first, then what watches and
//! steers it (an observer of every evaluation, a cancel flag, the stored
//! evaluations of an interrupted run), then [`Optimization::run`]. After
//! argmin's `Executor`: `Executor::new(problem, solver).add_observer(..).run()`.

use super::bayesopt::acquisition::AcquisitionStrategy;
use super::bayesopt::search::Evaluator;
use super::error::OptimizeError;
use super::offset_line;
use super::options::OptimizeOptions;
use super::result::{Evaluation, OptimizeResult};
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

/// Checks everything a run of `options` on `track` and `vehicle` would
/// refuse, without running it (the service's check before it queues a job).
pub fn check(
    track: &Track,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
) -> Result<(), OptimizeError> {
    if options.uses_offset_lines() {
        options.validate()?;
        vehicle.validate()?;
        crate::offset::OffsetSpace::new(
            track,
            options.lap_mode(),
            options.nodes,
            options.margin_m,
        )?;
        Ok(())
    } else {
        Evaluator::new(track, vehicle, options).map(|_| ())
    }
}

/// Runs the optimisation of `options` (any method). `observer` receives
/// every new evaluation; `cancel` is checked between evaluations; `replay`
/// holds evaluations of an earlier, interrupted run with the same options,
/// which are taken instead of being computed again for as long as they match
/// the candidates this run proposes (the run is deterministic, so they all
/// do), and are not passed to the observer again.
pub fn optimize(
    track: &Track,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    observer: &mut dyn FnMut(&Evaluation),
    cancel: &AtomicBool,
    replay: &[Evaluation],
) -> Result<OptimizeResult, OptimizeError> {
    let strategy = options.acquisition;
    optimize_with(track, vehicle, options, &strategy, observer, cancel, replay)
}

/// [`optimize`] with the candidates of `bo` chosen by `strategy` instead of
/// `options.acquisition` (the offset-line methods do not use it).
pub fn optimize_with(
    track: &Track,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    strategy: &dyn AcquisitionStrategy,
    observer: &mut dyn FnMut(&Evaluation),
    cancel: &AtomicBool,
    replay: &[Evaluation],
) -> Result<OptimizeResult, OptimizeError> {
    if options.searches_then_descends() {
        offset_line::run_standing_auto(track, vehicle, options, strategy, observer, cancel, replay)
    } else if options.uses_offset_lines() {
        offset_line::run(track, vehicle, options, observer, cancel, replay)
    } else {
        offset_line::run_bo(track, vehicle, options, strategy, observer, cancel, replay)
    }
}
