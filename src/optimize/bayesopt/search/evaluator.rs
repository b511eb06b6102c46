//! The problem the search solves: lap time of one candidate with the
//! containment check (the paper's node offsets), behind the `Problem` trait.

use crate::candidate::{default_nodes, CandidateError, CandidateSpace, MAX_NODES};
use crate::laptime::{min_lap_time_with, SolveStatus, SolverSettings, SpeedProfile};
use crate::optimize::bayesopt::acquisition::parallel;
use crate::optimize::error::OptimizeError;
use crate::optimize::line::RacingLine;
use crate::optimize::options::OptimizeOptions;
use crate::track::Track;
use crate::track::{Containment, TrackEdges};
use crate::vehicle::Vehicle;

use crate::optimize::result::{EvalStatus, Evaluation, StopReason};

/// Lap time of one candidate with the containment check: the problem that
/// the search solves.
pub struct Evaluator<'a> {
    vehicle: &'a Vehicle,
    edges: TrackEdges,
    space: CandidateSpace,
    options: OptimizeOptions,
    solver: SolverSettings,
}

/// What an evaluation of w found.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// Objective value (lap time, s) where there is one.
    pub lap_time_s: Option<f64>,
    /// How it ended.
    pub status: EvalStatus,
    /// The conic solver's status, where it ran.
    pub solver_status: Option<SolveStatus>,
    /// Distance past the edges less the margin (m), 0 inside.
    pub excursion_m: f64,
    /// Smallest distance to an edge (m), where containment is checked.
    pub min_edge_distance_m: Option<f64>,
    /// Why it failed.
    pub message: Option<String>,
}

impl Outcome {
    /// The outcome of a problem without containment: its value where there
    /// is one (status `ok`), else no optimum (status `solver_not_optimal`).
    pub fn unconstrained(value: Option<f64>, solver_status: Option<SolveStatus>) -> Outcome {
        Outcome {
            lap_time_s: value,
            status: if value.is_some() {
                EvalStatus::Ok
            } else {
                EvalStatus::SolverNotOptimal
            },
            solver_status,
            excursion_m: 0.0,
            min_edge_distance_m: None,
            message: None,
        }
    }
}

/// What the search minimises over the unit box (the argmin "problem").
pub trait Problem {
    /// Number of parameters.
    fn dim(&self) -> usize;
    /// Parameters (offsets, m) of a point of the unit box.
    fn params_of_unit(&self, x: &[f64]) -> Vec<f64>;
    /// Unit-box point of parameters.
    fn unit_of_params(&self, w: &[f64]) -> Vec<f64>;
    /// Evaluates parameters.
    fn evaluate(&self, w: &[f64]) -> Outcome;
    /// Whether outcomes carry a constraint (`min_edge_distance_m` against `margin`).
    fn constrained(&self) -> bool;
    /// The margin the constraint is measured against (m).
    fn margin(&self) -> f64;
    /// A length scale of the constraint, to clip wild values (m).
    fn constraint_scale(&self) -> f64;
    /// A unit-box point likely to be feasible, tried once right after the
    /// initial design when none of it was (default: none).
    fn fallback(&self) -> Option<Vec<f64>> {
        None
    }
    /// A unit-box point evaluated first, in place of the initial design's
    /// first draw (default: none, every initial point drawn).
    fn start(&self) -> Option<Vec<f64>> {
        None
    }
}

/// The record of a search: every evaluation, the best feasible one, why it stopped.
#[derive(Clone, Debug, PartialEq)]
pub struct SearchRecord {
    /// Every evaluation, in order.
    pub history: Vec<Evaluation>,
    /// Index and value of the best feasible evaluation.
    pub best: Option<(usize, f64)>,
    /// Why the search stopped.
    pub stop_reason: StopReason,
    /// Wall time, replayed evaluations included (s).
    pub wall_time_s: f64,
}

impl<'a> Evaluator<'a> {
    /// The evaluator of a track, vehicle and options.
    pub fn new(
        track: &'a Track,
        vehicle: &'a Vehicle,
        options: &OptimizeOptions,
    ) -> Result<Evaluator<'a>, OptimizeError> {
        options.validate()?;
        vehicle.validate()?;
        let nodes = default_nodes(track, options.nodes, options.lap_mode());
        // One GP dimension per node: the search is sized for the paper's < 30.
        if nodes.len() > MAX_NODES {
            return Err(CandidateError::Nodes(format!(
                "{} nodes; the search takes at most {MAX_NODES}",
                nodes.len()
            ))
            .into());
        }
        let space = CandidateSpace::new(track, &nodes)?;
        // The center candidate must be buildable in this lap mode (a flying lap
        // needs 3 nodes), or every evaluation would fail.
        space.waypoints(&vec![0.0; space.dim()], options.lap_mode())?;
        Ok(Evaluator {
            vehicle,
            edges: TrackEdges::new(track),
            space,
            options: options.clone(),
            // The default solver, as every other method (the reduced
            // method, certified; the conic methods its fallback): it agrees
            // with Clarabel to 1e-8 at a sixth to a tenth of the banded
            // method's time. (The search path of a Bayesian optimisation
            // turns on such digits, so the paper benchmark's runs differ
            // with the solver; their means over 20 seeds stay within the
            // 95 % bands: docs/benchmarks.md.)
            solver: SolverSettings::default(),
        })
    }

    /// Whether the center candidate (zero offsets) stays on the track at
    /// the fine points, the margin kept: where it does not, the paper's
    /// construction has no line to start from (full-size circuits).
    pub fn center_on_track(&self) -> bool {
        let zero = vec![0.0; self.space.dim()];
        let fine = self.options.fine_points.max(self.options.points);
        self.space
            .line(&zero, fine, self.options.lap_mode())
            .is_ok_and(|l| {
                self.edges
                    .containment(&l.path(), self.options.margin_m)
                    .excursion_m
                    <= 0.0
            })
    }

    /// The candidate space (nodes, normals, bounds).
    pub fn space(&self) -> &CandidateSpace {
        &self.space
    }

    /// The racing line of w at `points` points, its profile and containment.
    pub fn racing_line(
        &self,
        w: &[f64],
        points: usize,
    ) -> Result<(RacingLine, SpeedProfile, Containment), String> {
        let line = self
            .space
            .line(w, points, self.options.lap_mode())
            .map_err(|e| e.to_string())?;
        let path = line.path();
        let profile = min_lap_time_with(&path, self.vehicle, self.options.lap_mode(), &self.solver)
            .map_err(|e| e.to_string())?;
        let c = self.edges.containment(&path, self.options.margin_m);
        Ok((RacingLine::new(&line, &profile), profile, c))
    }
}

impl Problem for Evaluator<'_> {
    fn dim(&self) -> usize {
        self.space.dim()
    }

    /// Offsets from a point of the unit box.
    fn params_of_unit(&self, x: &[f64]) -> Vec<f64> {
        let (lo, hi) = (self.space.lower(), self.space.upper());
        x.iter()
            .enumerate()
            .map(|(i, xi)| lo[i] + xi.clamp(0.0, 1.0) * (hi[i] - lo[i]))
            .collect()
    }

    /// A point of the unit box from offsets.
    fn unit_of_params(&self, w: &[f64]) -> Vec<f64> {
        let (lo, hi) = (self.space.lower(), self.space.upper());
        w.iter()
            .enumerate()
            .map(|(i, wi)| ((wi - lo[i]) / (hi[i] - lo[i])).clamp(0.0, 1.0))
            .collect()
    }

    fn evaluate(&self, w: &[f64]) -> Outcome {
        let failed = |message: String| Outcome {
            lap_time_s: None,
            status: EvalStatus::Failed,
            solver_status: None,
            excursion_m: 0.0,
            min_edge_distance_m: None,
            message: Some(message),
        };
        let line = match self
            .space
            .line(w, self.options.points, self.options.lap_mode())
        {
            Ok(l) => l,
            Err(e) => return failed(e.to_string()),
        };
        let path = line.path();
        // The line is checked as it is returned: at the fine resolution, so
        // that the spline cannot leave the track between the coarse points
        // (on the other core while Algorithm 1 solves).
        let (inside, profile) = parallel::join(
            || {
                self.options.containment.then(|| {
                    let fine = CandidateSpace::resample(
                        &line,
                        self.options.fine_points.max(self.options.points),
                    );
                    self.edges.containment(&fine.path(), self.options.margin_m)
                })
            },
            || min_lap_time_with(&path, self.vehicle, self.options.lap_mode(), &self.solver),
        );
        let profile = match profile {
            Ok(p) => p,
            Err(e) => return failed(e.to_string()),
        };
        let excursion_m = inside.map_or(0.0, |c| c.excursion_m);
        let status = if !profile.status.is_optimal() {
            EvalStatus::SolverNotOptimal
        } else if excursion_m > 0.0 {
            EvalStatus::OffTrack
        } else {
            EvalStatus::Ok
        };
        Outcome {
            lap_time_s: Some(profile.lap_time_s),
            status,
            solver_status: Some(profile.status),
            excursion_m,
            min_edge_distance_m: inside.map(|c| c.min_edge_distance_m),
            message: None,
        }
    }

    fn constrained(&self) -> bool {
        self.options.containment
    }

    fn margin(&self) -> f64 {
        self.options.margin_m
    }

    /// The center candidate (zero offsets): the nodes are placed so that it
    /// stays on the track where it can.
    fn fallback(&self) -> Option<Vec<f64>> {
        self.options
            .containment
            .then(|| self.unit_of_params(&vec![0.0; self.space.dim()]))
    }

    /// Mean half-range of the offsets (m).
    fn constraint_scale(&self) -> f64 {
        let (lo, hi) = (self.space.lower(), self.space.upper());
        lo.iter().zip(hi).map(|(l, h)| 0.5 * (h - l)).sum::<f64>() / lo.len() as f64
    }
}
