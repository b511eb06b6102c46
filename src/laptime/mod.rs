//! Algorithm 1: the minimum time to traverse a fixed path with a point-mass
//! car on a friction circle (or ellipse) and a rear-drive cap, with the
//! optional top speed, drag, downforce, engine and brake limits of
//! the `dynamics` module, as a second-order cone program (Lipp & Boyd 2014),
//! solved in the squared speeds alone by the reduced interior-point method
//! (`reduced`, its answer certified), the conic program's banded
//! interior-point method and Clarabel the fallbacks (and Clarabel the
//! tests' reference); with a power limit, a short sequence of them.
//!
//! The path S(theta), theta in [0, 1], is given by N points; b_j is the square
//! of d theta / dt at point j, a_j = d b / (2 d theta) and the force u_j =
//! (F_long, F_lat) act on segment j. With S'_j and S''_j from the finite
//! differences of `derivatives`, the dynamics `R(phi_j) u_j = m S'_j a_j + m
//! S''_j (b_j + b_{j+1}) / 2` make u_j linear in b, and the lap time
//! `T = sum_j 2 d / (sqrt(b_j) + sqrt(b_{j+1}))` is convex in b.
//!
//! Reference: T. Lipp and S. Boyd, "Minimum-time speed optimisation over a
//! fixed path", International Journal of Control 87(6), 2014.

mod active_set;
mod derivatives;
mod dynamics;
mod ipm;
mod joint;
mod reduced;
mod sensitivity;
mod socp;
mod windows;

use crate::geometry::Point;
use crate::vehicle::Vehicle;
use serde::{Deserialize, Serialize};

pub use derivatives::PathDerivatives;
pub use dynamics::{ActiveLimit, ACTIVE_TOLERANCE};
pub use joint::{min_time_line, JointLine, JointProblem, JointSample};
pub use sensitivity::min_lap_time_with_gradient;
pub use socp::{
    active_set_fallbacks, banded_fallbacks, reduced_fallbacks, reduced_warm_misses,
    window_fallbacks, SolverMethod, SolverSettings,
};

/// How a lap starts and ends.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LapMode {
    /// From standstill at the first point of an open path (the paper's runs).
    #[default]
    Standing,
    /// A closed path driven lap after lap: the speed at the end equals the
    /// speed at the start.
    Flying,
}

impl std::str::FromStr for LapMode {
    type Err = String;

    fn from_str(s: &str) -> Result<LapMode, String> {
        match s.to_ascii_lowercase().as_str() {
            "standing" => Ok(LapMode::Standing),
            "flying" => Ok(LapMode::Flying),
            _ => Err(format!(
                "lap mode must be `standing` or `flying`, got `{s}`"
            )),
        }
    }
}

/// How the conic solver ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// Solved to the requested accuracy.
    Optimal,
    /// Solved to reduced accuracy.
    OptimalInaccurate,
    /// Stopped at the iteration limit.
    MaxIterations,
    /// Stopped at the time limit.
    MaxTime,
    /// Stopped by a numerical error or lack of progress.
    NumericalError,
}

impl SolveStatus {
    /// Whether the lap time can be trusted as the optimum.
    pub fn is_optimal(self) -> bool {
        self == SolveStatus::Optimal
    }
}

/// The minimum-time speed profile along a path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpeedProfile {
    /// Lap time (s).
    pub lap_time_s: f64,
    /// How the solver ended; anything but `optimal` is reported, not hidden.
    pub status: SolveStatus,
    /// Interior-point iterations, summed over the convex solves.
    pub iterations: u32,
    /// Convex solves: 1, or with `power_max` the solve without the power
    /// limit plus one per tangent of it.
    pub convex_solves: u32,
    /// The method that gave the (last) convex solve's answer: `reduced`
    /// (the default), or `banded` / `clarabel` where the methods before it
    /// gave no certified answer.
    pub solver: SolverMethod,
    /// Convex solves whose first method gave no answer (solved by a later
    /// one instead; `iterations` counts the answering method's only).
    pub solver_fallbacks: u32,
    /// Standing start or flying lap.
    pub mode: LapMode,
    /// Arc length at every point, by chords (m); for a flying lap one more
    /// entry closes the loop.
    pub s_m: Vec<f64>,
    /// Speed at every point (m/s).
    pub speed_mps: Vec<f64>,
    /// Time at every point (s), from 0.
    pub time_s: Vec<f64>,
    /// Longitudinal force on every segment (N).
    pub force_long_n: Vec<f64>,
    /// Lateral force on every segment (N), positive to the left.
    pub force_lat_n: Vec<f64>,
    /// Longitudinal acceleration on every segment (m/s^2).
    pub accel_long_mps2: Vec<f64>,
    /// Lateral acceleration on every segment (m/s^2).
    pub accel_lat_mps2: Vec<f64>,
    /// Time spent on every segment (s).
    pub segment_time_s: Vec<f64>,
    /// Speed at the middle of every segment (m/s).
    pub segment_speed_mps: Vec<f64>,
    /// Signed curvature of every segment from the finite differences (1/m).
    pub segment_curvature_radpm: Vec<f64>,
    /// The limit that holds the car at every point: that of the segment
    /// starting there (at the last point of an open path, the segment ending
    /// there), within [`ACTIVE_TOLERANCE`].
    pub active_limit: Vec<ActiveLimit>,
}

impl SpeedProfile {
    /// Share of the lap time spent at each limit, in the order of
    /// [`ActiveLimit::ALL`] (the shares sum to 1).
    pub fn limit_shares(&self) -> Vec<(ActiveLimit, f64)> {
        ActiveLimit::ALL
            .iter()
            .map(|&limit| {
                let t: f64 = self
                    .segment_time_s
                    .iter()
                    .zip(&self.active_limit)
                    .filter(|(_, l)| **l == limit)
                    .map(|(t, _)| t)
                    .sum();
                (limit, t / self.lap_time_s)
            })
            .collect()
    }
}

/// Why a path has no speed profile.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LaptimeError {
    /// Fewer points than the finite differences need.
    #[error("a path needs at least {needed} points, got {got}")]
    TooFewPoints {
        /// Points needed.
        needed: usize,
        /// Points given.
        got: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("path point {0} is not finite")]
    NonFinite(usize),
    /// Two consecutive points coincide: no heading there.
    #[error("path points {0} and {1} coincide: the heading there is undefined")]
    ZeroLengthSegment(usize, usize),
    /// The vehicle is invalid.
    #[error(transparent)]
    Vehicle(#[from] crate::vehicle::VehicleError),
    /// The solver found no way to drive the path.
    #[error("the car cannot follow this path: {0}")]
    Infeasible(String),
    /// The solver could not be set up.
    #[error("solver setup failed: {0}")]
    Solver(String),
}

/// The minimum lap time on `path` with default solver settings.
pub fn min_lap_time(
    path: &[Point],
    vehicle: &Vehicle,
    mode: LapMode,
) -> Result<SpeedProfile, LaptimeError> {
    min_lap_time_with(path, vehicle, mode, &SolverSettings::default())
}

/// The minimum lap time on `path` with the given solver settings.
pub fn min_lap_time_with(
    path: &[Point],
    vehicle: &Vehicle,
    mode: LapMode,
    settings: &SolverSettings,
) -> Result<SpeedProfile, LaptimeError> {
    vehicle.validate()?;
    let der = PathDerivatives::new(path, mode)?;
    let sol = socp::solve(&der, vehicle, settings)?;
    Ok(profile(path, &der, vehicle, mode, &sol))
}

/// Assembles the profile from the squared path speeds b at every point.
fn profile(
    path: &[Point],
    der: &PathDerivatives,
    vehicle: &Vehicle,
    mode: LapMode,
    sol: &socp::Solution,
) -> SpeedProfile {
    let n = path.len();
    let nseg = der.segments();
    let d = der.step();
    let b = &sol.b;
    let bn = |j: usize| b[j % n];
    let mut s_m = Vec::with_capacity(nseg + 1);
    let mut time_s = Vec::with_capacity(nseg + 1);
    let mut segment_time_s = Vec::with_capacity(nseg);
    let (mut s, mut t) = (0.0, 0.0);
    s_m.push(0.0);
    time_s.push(0.0);
    let mut force_long_n = Vec::with_capacity(nseg);
    let mut force_lat_n = Vec::with_capacity(nseg);
    let mut accel_long_mps2 = Vec::with_capacity(nseg);
    let mut accel_lat_mps2 = Vec::with_capacity(nseg);
    let mut segment_speed_mps = Vec::with_capacity(nseg);
    let mut segment_curvature_radpm = Vec::with_capacity(nseg);
    let mut active_limit = Vec::with_capacity(n);
    for j in 0..nseg {
        let (b0, b1) = (bn(j), bn(j + 1));
        let dt = 2.0 * d / (b0.sqrt() + b1.sqrt());
        t += dt;
        s += der.speed_scale[j] * d;
        segment_time_s.push(dt);
        s_m.push(s);
        time_s.push(t);
        let f = &sol.forces[j];
        force_long_n.push(f.force_long.at(b0, b1));
        force_lat_n.push(f.force_lat.at(b0, b1));
        accel_long_mps2.push(f.accel_long.at(b0, b1));
        accel_lat_mps2.push(f.accel_lat.at(b0, b1));
        segment_speed_mps.push(f.speed2.at(b0, b1).sqrt());
        segment_curvature_radpm.push(der.curvature(j));
    }
    // Speed at a point: |S'| from the segments either side (one at an open end).
    let speed_mps: Vec<f64> = (0..n).map(|j| der.point_scale(j) * b[j].sqrt()).collect();
    for (j, f) in sol.forces.iter().enumerate() {
        let ends = [speed_mps[j], speed_mps[(j + 1) % n]];
        active_limit.push(dynamics::classify(vehicle, f, (bn(j), bn(j + 1)), ends));
    }
    if active_limit.len() < n {
        active_limit.push(active_limit[nseg - 1]);
    }
    if mode == LapMode::Standing {
        s_m.truncate(n);
        time_s.truncate(n);
    }
    SpeedProfile {
        lap_time_s: t,
        status: sol.status,
        iterations: sol.iterations,
        convex_solves: sol.solves,
        solver: sol.method,
        solver_fallbacks: sol.fallbacks,
        mode,
        s_m,
        speed_mps,
        time_s,
        accel_long_mps2,
        accel_lat_mps2,
        force_long_n,
        force_lat_n,
        segment_time_s,
        segment_speed_mps,
        segment_curvature_radpm,
        active_limit,
    }
}

#[cfg(test)]
mod tests;
