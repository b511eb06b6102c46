//! A racing line by Bayesian optimisation with an acquisition function
//! defined here, outside the crate: the probability of improving on the best
//! lap by at least `margin_s`, times the probability that the line stays on
//! the track (the crate's constrained product).
//!
//! ```text
//! PI(x) = Φ((best − margin − μ(x)) / σ(x)),   forward = ln PI(x)
//! ```
//!
//! `cargo run --release --example custom_acquisition [track.json]`
//! (default: the paper's ETHZ track, 10 random + 100 iterations).
//!
//! Reference: H. J. Kushner, "A new method of locating the maximum point of
//! an arbitrary multipeak curve in the presence of noise", J. Basic Eng.
//! 1964 (probability of improvement).

use raceline::optimize::bayesopt::acquisition::{mean_std_with_gradient, AcquisitionFunction};
use raceline::optimize::bayesopt::gp::Gp;
use raceline::optimize::bayesopt::special::log_normal_cdf;
use raceline::optimize::{AcquisitionStrategy, Method, Models, Optimization, OptimizeOptions};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use std::path::PathBuf;

/// ln P(f(x) < target) under the lap-time GP.
struct LogProbabilityOfImprovement<'a> {
    gp: &'a Gp,
    target_s: f64,
}

impl AcquisitionFunction for LogProbabilityOfImprovement<'_> {
    fn forward(&self, x: &[f64]) -> f64 {
        let (mean, var) = self.gp.predict(x);
        log_normal_cdf((self.target_s - mean) / var.sqrt().max(1e-12))
    }

    fn forward_with_gradient(&self, x: &[f64]) -> Option<(f64, Vec<f64>)> {
        let (mean, std, dmean, dstd) = mean_std_with_gradient(self.gp, x);
        let z = (self.target_s - mean) / std;
        let log_pi = log_normal_cdf(z);
        // d ln Φ(z)/dz = φ(z)/Φ(z), formed in log space for z ≪ 0.
        let ratio = (-0.5 * z * z - 0.5 * (2.0 * std::f64::consts::PI).ln() - log_pi).exp();
        let grad = dmean
            .iter()
            .zip(&dstd)
            .map(|(dm, ds)| ratio * (-dm - z * ds) / std)
            .collect();
        Some((log_pi, grad))
    }

    fn value(&self, x: &[f64]) -> f64 {
        self.forward(x).exp()
    }
}

/// Builds the acquisition of every iteration from its models.
struct ProbabilityOfImprovement {
    margin_s: f64,
}

impl AcquisitionStrategy for ProbabilityOfImprovement {
    fn build<'a>(&self, models: &Models<'a>) -> Box<dyn AcquisitionFunction + 'a> {
        models.constrained(Box::new(LogProbabilityOfImprovement {
            gp: models.objective,
            target_s: models.best - self.margin_s,
        }))
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tracks/paper/ETHZ.json"),
        PathBuf::from,
    );
    let track = Track::load(&path)?;
    let vehicle = Vehicle::orca();
    let options = OptimizeOptions {
        method: Method::Bo,
        ..OptimizeOptions::default()
    };
    let result = Optimization::new(&track, &vehicle, &options)
        .acquisition_strategy(ProbabilityOfImprovement { margin_s: 0.01 })
        .run()?;
    println!(
        "{}: best lap {:.3} s ({:.3} s at {} points) after {} evaluations, {:.1} mm from the nearest edge",
        track.name,
        result.lap_time_s,
        result.lap_time_fine_s,
        options.fine_points,
        result.history.len(),
        1e3 * result.containment.min_edge_distance_m
    );
    Ok(())
}
