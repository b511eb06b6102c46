//! Repeated runs with independent seeds: the mean best lap time against
//! evaluations and its 95 % confidence band (the paper's convergence figures).

use super::search::{optimize, Evaluator, OptimizeResult};
use super::{Acquisition, OptimizeError, OptimizeOptions};
use crate::track::Track;
use crate::vehicle::Vehicle;
use serde::{Deserialize, Serialize};
use std::sync::atomic::AtomicBool;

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

/// Convergence of one acquisition over K seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConvergenceBand {
    /// The acquisition.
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
    /// Runs that found no feasible line (left out of the statistics).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failures: Vec<String>,
}

/// Trials of several acquisitions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialsReport {
    /// Track name.
    pub track: String,
    /// Runs per acquisition.
    pub trials: usize,
    /// One band per acquisition, in the order asked.
    pub bands: Vec<ConvergenceBand>,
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

/// Runs `trials` seeds (options.seed, options.seed + 1, ...) for each
/// acquisition, `threads` runs at a time (None: one per core).
pub fn run_trials(
    track: &Track,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    acquisitions: &[Acquisition],
    trials: usize,
    threads: Option<usize>,
    on_run: &(dyn Fn(Acquisition, &TrialRun) + Sync),
) -> Result<TrialsReport, OptimizeError> {
    // Errors of the setup are the same for every seed: report them once.
    Evaluator::new(track, vehicle, options)?;
    let cancel = AtomicBool::new(false);
    let threads = threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, trials.max(1));
    let mut bands = Vec::new();
    for &acq in acquisitions {
        let seeds: Vec<u64> = (0..trials as u64)
            .map(|k| options.seed.wrapping_add(k))
            .collect();
        let mut results: Vec<Result<OptimizeResult, OptimizeError>> = Vec::new();
        for chunk in seeds.chunks(threads) {
            let chunk_results: Vec<_> = std::thread::scope(|s| {
                let handles: Vec<_> = chunk
                    .iter()
                    .map(|&seed| {
                        let opts = OptimizeOptions {
                            acquisition: acq,
                            seed,
                            ..options.clone()
                        };
                        let cancel = &cancel;
                        s.spawn(move || optimize(track, vehicle, &opts, &mut |_| {}, cancel, &[]))
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| h.join().expect("optimisation thread"))
                    .collect()
            });
            for r in chunk_results {
                if let Ok(res) = &r {
                    on_run(acq, &run_summary(res));
                }
                results.push(r);
            }
        }
        // A run without a feasible line is reported, not allowed to sink the others.
        let mut failures = Vec::new();
        let mut ok = Vec::new();
        for (seed, r) in seeds.iter().zip(results) {
            match r {
                Ok(res) => ok.push(res),
                Err(e @ OptimizeError::NoFeasibleLine(_)) => {
                    failures.push(format!("seed {seed}: {e}"))
                }
                Err(e) => return Err(e),
            }
        }
        if ok.is_empty() {
            return Err(OptimizeError::NoFeasibleLine(options.evaluation_budget()));
        }
        let mut b = band(acq, &ok);
        b.failures = failures;
        bands.push(b);
    }
    Ok(TrialsReport {
        track: track.name.clone(),
        trials,
        bands,
    })
}

fn run_summary(r: &OptimizeResult) -> TrialRun {
    TrialRun {
        seed: r.options.seed,
        lap_time_s: r.lap_time_s,
        lap_time_fine_s: r.lap_time_fine_s,
        min_edge_distance_m: r.containment.min_edge_distance_m,
        evaluations: r.history.len(),
        wall_time_s: r.wall_time_s,
    }
}

fn band(acquisition: Acquisition, results: &[OptimizeResult]) -> ConvergenceBand {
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
    ConvergenceBand {
        acquisition,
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
}
