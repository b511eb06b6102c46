//! Comparisons: several arms (settings) run with the same independent seeds,
//! and per arm the mean best lap time against evaluations with its 95 %
//! confidence band (the paper's convergence figures). One definition for the
//! CLI (`--acquisition ei,nei,random --trials K`) and the HTTP API (a job
//! with `options.trials` and `options.arms`): [`Comparison`] says which runs
//! there are, [`TrialsReport::from_runs`] makes the report from their results,
//! so both give the same numbers for the same seeds.

use super::bayesopt::acquisition::Acquisition;
use super::bayesopt::search::Evaluator;
use super::error::{ComparisonError, OptimizeError};
use super::options::OptimizeOptions;
use super::result::RunTag;
use super::result::{Evaluation, OptimizeResult};
use super::run::Optimization;
use crate::track::Track;
use crate::vehicle::Vehicle;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::sync::atomic::AtomicBool;

/// Most seeds per arm a comparison takes.
pub const MAX_TRIALS: usize = 100;

/// Most arms a comparison takes.
pub const MAX_ARMS: usize = 16;

/// Longest arm name.
const MAX_ARM_NAME: usize = 64;

/// One arm of a comparison: the options it changes from the comparison's
/// base options (any option but `seed`), under a name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arm {
    /// The arm's name in results and URLs (letters, digits, `-`, `_`, `.`,
    /// `=`); absent: made from what it changes, e.g. `ei` for
    /// `{"acquisition": "ei"}`, `method=mintime_nodes=30` otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// The options that differ from the base, as in a job's `options`.
    #[serde(default)]
    pub options: Map<String, Value>,
}

impl Arm {
    /// The arm that runs `acquisition`.
    pub fn acquisition(acquisition: Acquisition) -> Arm {
        let mut options = Map::new();
        options.insert(
            "acquisition".into(),
            serde_json::to_value(acquisition).expect("an enum serialises"),
        );
        Arm {
            name: None,
            options,
        }
    }

    /// The arm's name: given, or made from its options.
    pub fn label(&self) -> String {
        if let Some(n) = &self.name {
            return n.clone();
        }
        if self.options.is_empty() {
            return "base".into();
        }
        if let (1, Some(Value::String(a))) = (self.options.len(), self.options.get("acquisition")) {
            return a.clone();
        }
        self.options
            .iter()
            .map(|(k, v)| match v {
                Value::String(s) => format!("{k}={s}"),
                other => format!("{k}={other}"),
            })
            .collect::<Vec<_>>()
            .join("_")
    }
}

/// Runs of several arms with the same seeds: trial k of every arm runs with
/// seed `base.seed + k`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Comparison {
    /// Seeds per arm.
    pub trials: usize,
    /// The arms, in the order the report lists them.
    pub arms: Vec<Arm>,
}

/// One run of a comparison.
#[derive(Clone, Debug, PartialEq)]
pub struct ComparisonRun {
    /// Index of its arm.
    pub arm: usize,
    /// Index of its trial (seed `base.seed + trial`).
    pub trial: usize,
    /// Its options, resolved.
    pub options: OptimizeOptions,
}

impl Comparison {
    /// The CLI's comparison of acquisitions.
    pub fn of_acquisitions(acquisitions: &[Acquisition], trials: usize) -> Comparison {
        Comparison {
            trials,
            arms: acquisitions.iter().copied().map(Arm::acquisition).collect(),
        }
    }

    /// The arms' names, in order.
    pub fn arm_names(&self) -> Vec<String> {
        self.arms.iter().map(Arm::label).collect()
    }

    /// The options of arm `arm` from `base` (seed: `base.seed`), resolved
    /// and checked.
    pub fn arm_options(
        &self,
        base: &OptimizeOptions,
        arm: usize,
    ) -> Result<OptimizeOptions, ComparisonError> {
        let a = &self.arms[arm];
        let field = |rest: &str| format!("arms[{arm}].options{rest}");
        let mut merged = match serde_json::to_value(base) {
            Ok(Value::Object(m)) => m,
            _ => unreachable!("options serialise to an object"),
        };
        for (k, v) in &a.options {
            if k == "seed" {
                return Err(ComparisonError {
                    field: field(".seed"),
                    message: "the seeds are the comparison's (seed, seed + 1, ...)".into(),
                });
            }
            merged.insert(k.clone(), v.clone());
        }
        let options: OptimizeOptions = serde_path_to_error::deserialize(Value::Object(merged))
            .map_err(|e| {
                let path = e.path().to_string();
                ComparisonError {
                    field: if path == "." {
                        field("")
                    } else {
                        field(&format!(".{path}"))
                    },
                    message: e.inner().to_string(),
                }
            })?;
        options.validate().map_err(|e| ComparisonError {
            field: field(&format!(".{}", e.field)),
            message: e.message,
        })?;
        Ok(options.resolved())
    }

    /// Checks the comparison against `base`: trials and arm counts, names
    /// (unique, usable in a URL), and every arm's options.
    pub fn validate(&self, base: &OptimizeOptions) -> Result<(), ComparisonError> {
        let err = |field: String, message: String| Err(ComparisonError { field, message });
        if !(1..=MAX_TRIALS).contains(&self.trials) {
            return err(
                "trials".into(),
                format!("must be between 1 and {MAX_TRIALS}, got {}", self.trials),
            );
        }
        if !(1..=MAX_ARMS).contains(&self.arms.len()) {
            return err(
                "arms".into(),
                format!("between 1 and {MAX_ARMS} arms, got {}", self.arms.len()),
            );
        }
        let names = self.arm_names();
        for (i, name) in names.iter().enumerate() {
            let ok_char = |c: char| c.is_ascii_alphanumeric() || "-_.=".contains(c);
            if name.is_empty() || name.len() > MAX_ARM_NAME || !name.chars().all(ok_char) {
                return err(
                    format!("arms[{i}].name"),
                    format!(
                        "`{name}`: 1 to {MAX_ARM_NAME} letters, digits, `-`, `_`, `.` or `=` (name the arm)"
                    ),
                );
            }
            if let Some(j) = names[..i].iter().position(|n| n == name) {
                return err(
                    format!("arms[{i}].name"),
                    format!("`{name}` is the name of arms[{j}] too"),
                );
            }
            self.arm_options(base, i)?;
        }
        Ok(())
    }

    /// Every run, arm by arm and seed by seed.
    pub fn runs(&self, base: &OptimizeOptions) -> Result<Vec<ComparisonRun>, ComparisonError> {
        let mut runs = Vec::with_capacity(self.arms.len() * self.trials);
        for arm in 0..self.arms.len() {
            let options = self.arm_options(base, arm)?;
            for trial in 0..self.trials {
                runs.push(ComparisonRun {
                    arm,
                    trial,
                    options: OptimizeOptions {
                        seed: base.seed.wrapping_add(trial as u64),
                        ..options.clone()
                    },
                });
            }
        }
        Ok(runs)
    }
}

/// One run of a trial set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialRun {
    /// Its seed.
    pub seed: u64,
    /// Best lap time (s).
    pub lap_time_s: f64,
    /// Best line at the fine resolution (s).
    pub lap_time_fine_s: f64,
    /// Smallest distance of the fine line to an edge (m).
    pub min_edge_distance_m: f64,
    /// Evaluations made.
    pub evaluations: usize,
    /// Wall time (s).
    pub wall_time_s: f64,
}

/// Convergence of one arm over K seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConvergenceBand {
    /// The arm's name.
    pub arm: String,
    /// The arm's options (seed: the first trial's).
    pub options: OptimizeOptions,
    /// The arm's acquisition.
    pub acquisition: Acquisition,
    /// Index i: after the initial candidates and i more evaluations. Mean best
    /// lap time over the runs (s); None where a run had no feasible line yet.
    pub mean: Vec<Option<f64>>,
    /// Lower edge of the 95 % confidence band of the mean (s).
    pub lower: Vec<Option<f64>>,
    /// Upper edge (s).
    pub upper: Vec<Option<f64>>,
    /// Mean final best lap time (s).
    pub final_mean_s: f64,
    /// Half-width of its 95 % confidence interval (s).
    pub final_ci95_s: f64,
    /// Mean `lap_time_fine_s` (s).
    pub final_fine_mean_s: f64,
    /// Mean wall time per run (s).
    pub mean_wall_time_s: f64,
    /// The runs.
    pub runs: Vec<TrialRun>,
    /// Seed of the run with the best line.
    pub best_seed: u64,
    /// Runs that found no feasible line (left out of the statistics).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failures: Vec<String>,
}

/// The report of a comparison.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialsReport {
    /// Track name.
    pub track: String,
    /// Runs per arm.
    pub trials: usize,
    /// One band per arm, in the order asked.
    pub bands: Vec<ConvergenceBand>,
}

/// Columns of [`TrialsReport::to_csv`].
pub const COMPARISON_CSV_HEADER: &str =
    "track,arm,trials,failures,mean_best_s,ci95_s,fine_mean_s,best_s,best_seed,min_edge_mm,wall_s_per_run";

impl TrialsReport {
    /// The report of `comparison` on `track` from its runs' results, in the
    /// order of [`Comparison::runs`]. A run without a feasible line is
    /// counted as a failure of its arm; any other error is returned, as is
    /// an arm with no feasible run.
    pub fn from_runs(
        track: &str,
        comparison: &Comparison,
        runs: &[ComparisonRun],
        results: Vec<Result<OptimizeResult, OptimizeError>>,
    ) -> Result<TrialsReport, OptimizeError> {
        let names = comparison.arm_names();
        let mut per_arm: Vec<(Vec<OptimizeResult>, Vec<String>)> =
            vec![(Vec::new(), Vec::new()); names.len()];
        for (run, r) in runs.iter().zip(results) {
            match r {
                Ok(res) => per_arm[run.arm].0.push(res),
                Err(e @ OptimizeError::NoFeasibleLine(_)) => per_arm[run.arm]
                    .1
                    .push(format!("seed {}: {e}", run.options.seed)),
                Err(e) => return Err(e),
            }
        }
        let mut bands = Vec::with_capacity(names.len());
        for (arm, (ok, failures)) in per_arm.into_iter().enumerate() {
            let first = runs.iter().find(|r| r.arm == arm).expect("every arm runs");
            if ok.is_empty() {
                return Err(OptimizeError::NoFeasibleLine(
                    first.options.evaluation_budget(),
                ));
            }
            let mut b = band(&names[arm], &first.options, &ok);
            b.failures = failures;
            bands.push(b);
        }
        Ok(TrialsReport {
            track: track.to_string(),
            trials: comparison.trials,
            bands,
        })
    }

    /// The comparison table as CSV ([`COMPARISON_CSV_HEADER`]), one row per arm.
    pub fn to_csv(&self) -> String {
        let mut out = String::from(COMPARISON_CSV_HEADER);
        out.push('\n');
        for b in &self.bands {
            let best = b
                .runs
                .iter()
                .map(|r| r.lap_time_s)
                .fold(f64::INFINITY, f64::min);
            let edge = b
                .runs
                .iter()
                .map(|r| r.min_edge_distance_m)
                .fold(f64::INFINITY, f64::min);
            out.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{:.1},{:.3}\n",
                self.track,
                b.arm,
                self.trials,
                b.failures.len(),
                b.final_mean_s,
                b.final_ci95_s,
                b.final_fine_mean_s,
                best,
                b.best_seed,
                1e3 * edge,
                b.mean_wall_time_s
            ));
        }
        out
    }
}

/// Two-sided 95 % Student t quantile for `df` degrees of freedom.
fn t95(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        d if d <= 30 => T[d - 1],
        _ => 1.96,
    }
}

/// Mean and half-width of the 95 % confidence interval of the mean.
pub fn mean_ci95(xs: &[f64]) -> (f64, f64) {
    let k = xs.len();
    let mean = xs.iter().sum::<f64>() / k as f64;
    if k < 2 {
        return (mean, 0.0);
    }
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (k - 1) as f64;
    (mean, t95(k - 1) * (var / k as f64).sqrt())
}

/// The best feasible lap time after each evaluation from the end of the
/// initial design on.
fn best_curve(r: &OptimizeResult) -> Vec<Option<f64>> {
    let start = r.options.initial.saturating_sub(1);
    r.history
        .iter()
        .skip(start)
        .map(|e| e.best_lap_time_s)
        .collect()
}

/// The outcome of a comparison run as one job: the report, and per arm the
/// result of its best run (the best line over all its seeds).
#[derive(Clone, Debug, PartialEq)]
pub struct ComparisonOutcome {
    /// The report, as the CLI gives it.
    pub report: TrialsReport,
    /// Per arm, in order, the result of the run with the best line.
    pub best: Vec<OptimizeResult>,
}

impl ComparisonOutcome {
    /// The arm whose best line is the fastest of all.
    pub fn overall_best(&self) -> usize {
        (0..self.best.len())
            .min_by(|&a, &b| self.best[a].lap_time_s.total_cmp(&self.best[b].lap_time_s))
            .expect("a comparison has an arm")
    }
}

/// Runs every run of `comparison` from `base` one after the other on this
/// thread, as a job does: `observer` gets every new evaluation tagged with
/// its run ([`Evaluation::run`]) and numbered over the whole comparison;
/// `stored` are the tagged evaluations of an earlier attempt, which each run
/// resumes from (so a resumed comparison ends as an uninterrupted one).
/// Stops with [`OptimizeError::Cancelled`] once `cancel` is raised.
pub fn run_comparison_resumable(
    track: &Track,
    vehicle: &Vehicle,
    base: &OptimizeOptions,
    comparison: &Comparison,
    observer: &mut dyn FnMut(&Evaluation),
    cancel: &AtomicBool,
    stored: &[Evaluation],
) -> Result<ComparisonOutcome, OptimizeError> {
    comparison.validate(base)?;
    let runs = comparison.runs(base)?;
    let names = comparison.arm_names();
    let mut results = Vec::with_capacity(runs.len());
    let mut best: Vec<Option<OptimizeResult>> = vec![None; comparison.arms.len()];
    let mut offset = 0;
    for run in &runs {
        let seed = run.options.seed;
        let arm = &names[run.arm];
        let mine = |e: &&Evaluation| {
            e.run
                .as_ref()
                .is_some_and(|t| &t.arm == arm && t.trial == run.trial)
        };
        let replay: Vec<Evaluation> = stored
            .iter()
            .filter(mine)
            .map(|e| {
                let mut e = e.clone();
                e.index = e.run.take().map_or(e.index, |t| t.index);
                e
            })
            .collect();
        let mut count = replay.len();
        let result = Optimization::new(track, vehicle, &run.options)
            .observer(|e: &Evaluation| {
                count = count.max(e.index + 1);
                let mut tagged = e.clone();
                tagged.index = offset + e.index;
                tagged.run = Some(RunTag {
                    arm: arm.clone(),
                    trial: run.trial,
                    seed,
                    index: e.index,
                });
                observer(&tagged);
            })
            .cancel_on(cancel)
            .resume_from(&replay)
            .run();
        if cancel.load(std::sync::atomic::Ordering::SeqCst) {
            return Err(OptimizeError::Cancelled);
        }
        // The next run's evaluations are numbered after this one's, stored or new.
        offset += count;
        if let Ok(r) = &result {
            let slot = &mut best[run.arm];
            if slot.as_ref().is_none_or(|b| r.lap_time_s < b.lap_time_s) {
                *slot = Some(r.clone());
            }
        }
        results.push(result);
    }
    let report = TrialsReport::from_runs(&track.name, comparison, &runs, results)?;
    Ok(ComparisonOutcome {
        report,
        best: best
            .into_iter()
            .map(|b| b.expect("the report has a feasible run per arm"))
            .collect(),
    })
}

/// Runs `trials` seeds (options.seed, options.seed + 1, ...) for each
/// acquisition, `threads` runs at a time (None: one per core).
pub fn run_trials(
    track: &Track,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    acquisitions: &[Acquisition],
    trials: usize,
    threads: Option<usize>,
    on_run: &(dyn Fn(&str, &TrialRun) + Sync),
) -> Result<TrialsReport, OptimizeError> {
    let comparison = Comparison::of_acquisitions(acquisitions, trials);
    run_comparison(track, vehicle, options, &comparison, threads, on_run)
}

/// Runs every run of `comparison` from `base`, `threads` at a time (None:
/// one per core), calling `on_run` with the arm's name and each finished
/// run's summary.
pub fn run_comparison(
    track: &Track,
    vehicle: &Vehicle,
    base: &OptimizeOptions,
    comparison: &Comparison,
    threads: Option<usize>,
    on_run: &(dyn Fn(&str, &TrialRun) + Sync),
) -> Result<TrialsReport, OptimizeError> {
    comparison.validate(base)?;
    let runs = comparison.runs(base)?;
    // Errors of the setup are the same for every seed: report them once per arm.
    for r in runs.iter().filter(|r| r.trial == 0) {
        Evaluator::new(track, vehicle, &r.options)?;
    }
    let names = comparison.arm_names();
    let cancel = AtomicBool::new(false);
    let threads = threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, runs.len().max(1));
    let mut results = Vec::with_capacity(runs.len());
    for chunk in runs.chunks(threads) {
        let chunk_results: Vec<Result<OptimizeResult, OptimizeError>> = std::thread::scope(|s| {
            let handles: Vec<_> = chunk
                .iter()
                .map(|run| {
                    let cancel = &cancel;
                    s.spawn(move || {
                        Optimization::new(track, vehicle, &run.options)
                            .cancel_on(cancel)
                            .run()
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("optimisation thread"))
                .collect()
        });
        for (run, r) in chunk.iter().zip(&chunk_results) {
            if let Ok(res) = r {
                on_run(&names[run.arm], &run_summary(res));
            }
        }
        results.extend(chunk_results);
    }
    TrialsReport::from_runs(&track.name, comparison, &runs, results)
}

/// The summary of one run.
pub fn run_summary(r: &OptimizeResult) -> TrialRun {
    TrialRun {
        seed: r.options.seed,
        lap_time_s: r.lap_time_s,
        lap_time_fine_s: r.lap_time_fine_s,
        min_edge_distance_m: r.containment.min_edge_distance_m,
        evaluations: r.history.len(),
        wall_time_s: r.wall_time_s,
    }
}

fn band(arm: &str, options: &OptimizeOptions, results: &[OptimizeResult]) -> ConvergenceBand {
    let curves: Vec<Vec<Option<f64>>> = results.iter().map(best_curve).collect();
    let len = curves.iter().map(Vec::len).max().unwrap_or(0);
    let (mut mean, mut lower, mut upper) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..len {
        // A run that stopped early keeps its last best value.
        let vals: Option<Vec<f64>> = curves
            .iter()
            .map(|c| c.get(i).or(c.last()).copied().flatten())
            .collect();
        match vals {
            Some(v) => {
                let (m, h) = mean_ci95(&v);
                mean.push(Some(m));
                lower.push(Some(m - h));
                upper.push(Some(m + h));
            }
            None => {
                mean.push(None);
                lower.push(None);
                upper.push(None);
            }
        }
    }
    let finals: Vec<f64> = results.iter().map(|r| r.lap_time_s).collect();
    let (final_mean_s, final_ci95_s) = mean_ci95(&finals);
    let k = results.len() as f64;
    let best = results
        .iter()
        .min_by(|a, b| a.lap_time_s.total_cmp(&b.lap_time_s))
        .expect("at least one run");
    ConvergenceBand {
        arm: arm.to_string(),
        options: options.clone(),
        acquisition: options.acquisition,
        best_seed: best.options.seed,
        mean,
        lower,
        upper,
        final_mean_s,
        final_ci95_s,
        final_fine_mean_s: results.iter().map(|r| r.lap_time_fine_s).sum::<f64>() / k,
        mean_wall_time_s: results.iter().map(|r| r.wall_time_s).sum::<f64>() / k,
        runs: results.iter().map(run_summary).collect(),
        failures: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confidence_interval_matches_the_t_distribution() {
        // Sample 1..5: mean 3, sd sqrt(2.5), t(4) = 2.776.
        let (m, h) = mean_ci95(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert!((m - 3.0).abs() < 1e-12);
        assert!((h - 2.776 * (2.5f64 / 5.0).sqrt()).abs() < 1e-12);
        assert_eq!(mean_ci95(&[7.0]), (7.0, 0.0));
    }

    fn small() -> OptimizeOptions {
        OptimizeOptions {
            method: crate::optimize::Method::Bo,
            initial: 3,
            iterations: Some(3),
            points: 60,
            fine_points: 200,
            seed: 5,
            ..OptimizeOptions::default()
        }
    }

    fn arms(json: Value) -> Vec<Arm> {
        serde_json::from_value(json).unwrap()
    }

    #[test]
    fn a_comparison_names_the_field_at_fault() {
        let base = small();
        let field = |c: Comparison| c.validate(&base).unwrap_err().field;
        let ok = arms(
            serde_json::json!([{"options": {"acquisition": "ei"}}, {"options": {"acquisition": "random"}}]),
        );
        assert_eq!(
            Comparison {
                trials: 2,
                arms: ok.clone()
            }
            .arm_names(),
            ["ei", "random"]
        );
        assert!(Comparison {
            trials: 2,
            arms: ok.clone()
        }
        .validate(&base)
        .is_ok());
        assert_eq!(
            field(Comparison {
                trials: 0,
                arms: ok.clone()
            }),
            "trials"
        );
        assert_eq!(
            field(Comparison {
                trials: 2,
                arms: vec![]
            }),
            "arms"
        );
        let twice = arms(serde_json::json!([{"options": {"nodes": 8}}, {"options": {"nodes": 8}}]));
        assert_eq!(
            field(Comparison {
                trials: 1,
                arms: twice
            }),
            "arms[1].name"
        );
        let bad =
            arms(serde_json::json!([{"name": "a"}, {"name": "b", "options": {"nodes": 1000}}]));
        assert_eq!(
            field(Comparison {
                trials: 1,
                arms: bad
            }),
            "arms[1].options.nodes"
        );
        let typo = arms(serde_json::json!([{"name": "a", "options": {"nodez": 8}}]));
        assert_eq!(
            field(Comparison {
                trials: 1,
                arms: typo
            }),
            "arms[0].options.nodez"
        );
        let wrong_type = arms(serde_json::json!([{"name": "a", "options": {"nodes": "many"}}]));
        assert_eq!(
            field(Comparison {
                trials: 1,
                arms: wrong_type
            }),
            "arms[0].options.nodes"
        );
        let seeded = arms(serde_json::json!([{"name": "a", "options": {"seed": 1}}]));
        assert_eq!(
            field(Comparison {
                trials: 1,
                arms: seeded
            }),
            "arms[0].options.seed"
        );
        let slash = arms(serde_json::json!([{"name": "a/b"}]));
        assert_eq!(
            field(Comparison {
                trials: 1,
                arms: slash
            }),
            "arms[0].name"
        );
    }

    #[test]
    fn a_comparison_reports_what_its_runs_give_one_by_one() {
        let track = Track::builtin("UCB").unwrap();
        let car = Vehicle::preset("orca").unwrap();
        let base = small();
        let c = Comparison {
            trials: 2,
            arms: arms(serde_json::json!([
                {"options": {"acquisition": "random"}},
                {"name": "nodes8", "options": {"nodes": 8, "acquisition": "ei"}}
            ])),
        };
        let report = run_comparison(&track, &car, &base, &c, Some(2), &|_, _| {}).unwrap();
        assert_eq!(report.bands.len(), 2);
        for (band, (nodes, acq)) in report
            .bands
            .iter()
            .zip([(None, Acquisition::Random), (Some(8), Acquisition::Ei)])
        {
            // Each run alone, as a job of its own would run it.
            let alone: Vec<OptimizeResult> = (0..2)
                .map(|k| {
                    let o = OptimizeOptions {
                        nodes,
                        acquisition: acq,
                        seed: base.seed + k,
                        ..base.clone()
                    };
                    Optimization::new(&track, &car, &o).run().unwrap()
                })
                .collect();
            let finals: Vec<f64> = alone.iter().map(|r| r.lap_time_s).collect();
            let (m, h) = mean_ci95(&finals);
            assert_eq!(band.final_mean_s, m);
            assert_eq!(band.final_ci95_s, h);
            assert_eq!(band.acquisition, acq);
            assert_eq!(band.options.nodes, nodes);
            let seeds: Vec<u64> = band.runs.iter().map(|r| r.seed).collect();
            assert_eq!(seeds, [base.seed, base.seed + 1]);
            let best = if finals[0] <= finals[1] { 0 } else { 1 };
            assert_eq!(band.best_seed, base.seed + best as u64);
            // The band at the last evaluation is the mean of the runs' best.
            let last: Vec<f64> = alone
                .iter()
                .map(|r| r.history.last().unwrap().best_lap_time_s.unwrap())
                .collect();
            assert_eq!(
                band.mean.last().copied().flatten(),
                Some(mean_ci95(&last).0)
            );
        }
        // The CSV has the header and one row per arm with the same means.
        let csv = report.to_csv();
        let rows: Vec<&str> = csv.lines().collect();
        assert_eq!(rows[0], COMPARISON_CSV_HEADER);
        assert_eq!(rows.len(), 3);
        let cols: Vec<&str> = rows[2].split(',').collect();
        assert_eq!(cols[1], "nodes8");
        assert_eq!(
            cols[4].parse::<f64>().unwrap(),
            report.bands[1].final_mean_s
        );
    }
}
