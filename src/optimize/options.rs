//! The options of one run: what the CLI and the HTTP API take, their
//! defaults, the defaults that depend on other options, and their checks.

use super::bayesopt::acquisition::Acquisition;
use super::method::Method;
use super::offset_line::budget;
use crate::laptime::LapMode;
use crate::vehicle::Vehicle;
use serde::{Deserialize, Serialize};

/// Candidates after the initial ones of `bo` by default (the paper's).
pub const BO_ITERATIONS: usize = 100;
/// Descent iterations of the racing-line methods by default: the joint
/// polish after the descent ([`crate::laptime::min_time_line`]) ends at
/// the same line from a third of the descent that came before it
/// (Norisring 57.9765 s after 900, 57.9772 after 300; Spielberg 102.7212
/// after both; Monza 119.9968 and 120.0072), and takes about the time
/// the other two thirds took (`cargo bench --bench circuits`).
pub const OFFSET_ITERATIONS: usize = 300;

/// Options of one optimisation run (the CLI's and the HTTP API's `options`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizeOptions {
    /// How the line is found: `bo` (the paper's Bayesian optimisation over
    /// node offsets), or on offset lines `mincurv`, `mintime`, `auto`.
    pub method: Method,
    /// How the next candidate is chosen (`bo`).
    pub acquisition: Acquisition,
    /// Random initial candidates (the paper's 10).
    pub initial: usize,
    /// Candidates after the initial ones (`bo`; the paper's 100), or
    /// descent iterations of the racing-line methods; `None`: 100 for `bo`,
    /// [`OFFSET_ITERATIONS`] otherwise.
    pub iterations: Option<usize>,
    /// Seed of the random number generator: the same seed, the same result.
    pub seed: u64,
    /// Number of nodes to place; `None`: the track's own nodes, or a default
    /// count placed by curvature for tracks without them.
    pub nodes: Option<usize>,
    /// Re-sampled path points per evaluation (the paper's 100).
    pub points: usize,
    /// Points of the final re-evaluation of the best line (`lap_time_fine_s`).
    pub fine_points: usize,
    /// Standing start (the paper's) or flying lap; `None`: standing for
    /// `bo` (the paper's), flying for the racing-line methods.
    pub lap: Option<LapMode>,
    /// Safety margin to the track edges (m): half the car's width plus a
    /// buffer. The CLI and the HTTP API default it to the vehicle's
    /// [`Vehicle::default_margin_m`] ([`OptimizeOptions::margin_for`]).
    pub margin_m: f64,
    /// Where `margin_m` comes from: given (`options`), the vehicle's
    /// `width`, or neither (`none`: 0, the car is a point). Set by the front
    /// ends; reported with the options of a job and a result.
    pub margin_source: MarginSource,
    /// Keep lines inside the edges; `false` only for parity with the paper,
    /// which bounds only the nodes.
    pub containment: bool,
    /// Stop early when the best lap time has not improved by more than
    /// `tolerance_s` for this many evaluations after the initial ones.
    pub patience: Option<usize>,
    /// Improvement that counts for `patience` (s).
    pub tolerance_s: f64,
    /// How much time `auto` spends for a line closer to the optimum: the
    /// starts of its global layer ([`Effort::search_plan`]).
    pub effort: Effort,
}

/// How much time `auto` spends for a line closer to the optimum.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Effort {
    /// Half the default descent budget: a first look in half the time.
    Low,
    /// The default budget, one start: the minimum-curvature line (on a
    /// standing start the faster of it and the paper's search's line).
    #[default]
    Normal,
    /// Twice the default budget, and the global layer: several starts,
    /// each a short coarse descent, then the paper's search over changes
    /// of the fastest one's line (each line descended briefly), the
    /// fastest of all descended in full. (Twice
    /// the control values too was measured and left out: UCB standing
    /// 4.2132 s against 4.2299, but ETHZ 6.6163 against 6.4908 and
    /// ETHZMobil 4.3344 against 4.3311, the finer descent converging
    /// slower within the budget.)
    High,
}

impl std::str::FromStr for Effort {
    type Err = String;

    fn from_str(s: &str) -> Result<Effort, String> {
        match s.to_ascii_lowercase().as_str() {
            "low" => Ok(Effort::Low),
            "normal" => Ok(Effort::Normal),
            "high" => Ok(Effort::High),
            _ => Err(format!(
                "effort must be one of low, normal, high; got `{s}`"
            )),
        }
    }
}

/// The global layer's plan at one effort ([`crate::optimize::offset_line::global`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchPlan {
    /// Whether there is a search over several starts at all.
    pub search: bool,
    /// Latin-hypercube perturbations of the minimum-curvature line.
    pub perturbed: usize,
    /// Their spread: the share of each control value's range (0 to 1).
    pub spread: f64,
    /// Descent iterations of each start on the coarsest level.
    pub iterations: usize,
    /// The paper's Bayesian optimisation as the explorer of the coarsest
    /// level after the starts (`None`: none).
    pub explorer: Option<ExplorerPlan>,
}

/// The budget of the global layer's explorer: the paper's search over
/// long-wave changes of the best start's line, each line descended briefly
/// before its lap time is taken.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExplorerPlan {
    /// Search coordinates (a coarse cubic B-spline over the coarsest
    /// level's control values).
    pub coordinates: usize,
    /// Random initial lines (the best start's line first).
    pub initial: usize,
    /// Lines chosen by expected improvement after them.
    pub iterations: usize,
    /// Descent iterations of each line before its lap time is taken.
    pub descent: usize,
}

impl SearchPlan {
    /// Evaluations the plan records at most: every start (the reference,
    /// the paper's line, the center line, the shortest path and the
    /// perturbations), its own and its descent's; the explorer's lines
    /// and the descent of its best.
    pub fn records(&self) -> usize {
        if !self.search {
            return 0;
        }
        let explorer = self.explorer.map_or(0, |e| {
            (e.initial + e.iterations) * e.descent + self.iterations
        });
        (4 + self.perturbed) * (self.iterations + 1) + explorer
    }
}

impl Effort {
    /// The factor on the default descent budget of the offset-line
    /// methods (`iterations` given: that).
    pub fn descent_scale(&self) -> f64 {
        match self {
            Effort::Low => 0.5,
            Effort::Normal => 1.0,
            Effort::High => 2.0,
        }
    }

    /// The global layer's plan at this effort.
    pub fn search_plan(&self) -> SearchPlan {
        match self {
            Effort::Low | Effort::Normal => SearchPlan {
                search: false,
                perturbed: 0,
                spread: 0.0,
                iterations: 0,
                explorer: None,
            },
            Effort::High => SearchPlan {
                search: true,
                perturbed: 4,
                spread: 0.5,
                iterations: 30,
                explorer: Some(ExplorerPlan {
                    coordinates: 12,
                    initial: 10,
                    iterations: 20,
                    descent: 10,
                }),
            },
        }
    }
}

impl Default for OptimizeOptions {
    fn default() -> Self {
        OptimizeOptions {
            method: Method::Auto,
            acquisition: Acquisition::Ei,
            initial: 10,
            iterations: None,
            seed: 0,
            nodes: None,
            points: crate::candidate::DEFAULT_POINTS,
            fine_points: 1000,
            lap: None,
            margin_m: 0.0,
            margin_source: MarginSource::Options,
            containment: true,
            patience: None,
            tolerance_s: 1e-4,
            effort: Effort::Normal,
        }
    }
}

/// Where the margin of a run comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MarginSource {
    /// `margin_m` as given in the options.
    #[default]
    Options,
    /// Half the vehicle's `width` plus a buffer ([`Vehicle::default_margin_m`]).
    VehicleWidth,
    /// Neither a margin nor a vehicle width was given: 0, the car a point.
    None,
}

/// Options that make no sense.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("option `{field}`: {message}")]
pub struct OptionsError {
    /// The option.
    pub field: &'static str,
    /// What is wrong with it.
    pub message: String,
}

impl OptimizeOptions {
    /// Whether the run's line is an offset line (`mincurv`, `mintime`,
    /// `auto`) rather than the paper's node offsets (`bo`). (`auto` on a
    /// standing start runs the paper's search first, on the track's own
    /// nodes, and descends on offset lines from its best line; `nodes` and
    /// `iterations` are the descent's.)
    pub fn uses_offset_lines(&self) -> bool {
        self.method != Method::Bo
    }

    /// Whether the run is `auto` on a standing start: the paper's search,
    /// then the descent from its line.
    pub fn searches_then_descends(&self) -> bool {
        self.method == Method::Auto && self.lap_mode() == LapMode::Standing
    }

    /// The lap of the run: `lap`, or the method's own (standing for `bo`,
    /// flying otherwise).
    pub fn lap_mode(&self) -> LapMode {
        self.lap.unwrap_or(match self.method {
            Method::Bo => LapMode::Standing,
            _ => LapMode::Flying,
        })
    }

    /// Iterations of the run at most: `iterations`, or the method's own
    /// default (for `auto` on a standing start its most: the run takes
    /// fewer on a track of many path points,
    /// [`budget::standing_descent_iterations`]); the offset-line methods'
    /// default scaled by the effort ([`Effort::descent_scale`]).
    pub fn iteration_budget(&self) -> usize {
        let scaled = |n: usize| (n as f64 * self.effort.descent_scale()).round() as usize;
        self.iterations.unwrap_or(if self.searches_then_descends() {
            scaled(budget::STANDING_POLISH_MAX_ITERATIONS)
        } else if self.uses_offset_lines() {
            scaled(OFFSET_ITERATIONS)
        } else {
            BO_ITERATIONS
        })
    }

    /// Evaluations a run reports at most (for progress bars): the initial
    /// and later candidates of `bo`; the start, the minimum-curvature QPs,
    /// the start of every level and the descent of the offset-line methods
    /// (and for `auto` on a standing start the paper's search before them).
    pub fn evaluation_budget(&self) -> usize {
        let search = if self.method == Method::Auto {
            self.effort.search_plan().records()
        } else {
            0
        };
        if self.searches_then_descends() {
            self.initial
                + BO_ITERATIONS
                + self.iteration_budget()
                + budget::RECORDS_BESIDE_DESCENT
                + search
        } else if self.uses_offset_lines() {
            self.iteration_budget() + budget::RECORDS_BESIDE_DESCENT + search
        } else {
            self.initial + self.iteration_budget()
        }
    }

    /// The options with the margin the vehicle asks for: half its width
    /// plus the buffer ([`Vehicle::default_margin_m`]), or 0 for a car
    /// without a width; for the front ends when no margin is given.
    pub fn margin_for(self, vehicle: &Vehicle) -> OptimizeOptions {
        let (margin_m, margin_source) = match vehicle.width {
            Some(_) => (vehicle.default_margin_m(), MarginSource::VehicleWidth),
            None => (0.0, MarginSource::None),
        };
        OptimizeOptions {
            margin_m,
            margin_source,
            ..self
        }
    }

    /// The options with every default that depends on another option made
    /// explicit (what a stored job reports). The descent's default budget
    /// of `auto` on a standing start depends on the track's frame, not on
    /// the options: it stays `None` here, and the run's result reports
    /// the value it used.
    pub fn resolved(&self) -> OptimizeOptions {
        OptimizeOptions {
            lap: Some(self.lap_mode()),
            iterations: if self.searches_then_descends() {
                self.iterations
            } else {
                Some(self.iteration_budget())
            },
            ..self.clone()
        }
    }

    /// Checks ranges; `field` names the option at fault.
    pub fn validate(&self) -> Result<(), OptionsError> {
        let err = |field, message: &str| {
            Err(OptionsError {
                field,
                message: message.to_string(),
            })
        };
        if self.initial < 1 || self.initial > 1000 {
            return err("initial", "must be between 1 and 1000");
        }
        if self.iteration_budget() > 10_000 {
            return err("iterations", "must be at most 10000");
        }
        if matches!(self.method, Method::Mincurv | Method::Mintime)
            && self.lap_mode() == LapMode::Standing
        {
            return err(
                "lap",
                "the offset-line methods drive flying laps; for a standing start use `bo` or `auto`",
            );
        }
        if let Some(n) = self.nodes {
            let max = crate::offset::MAX_CONTROLS;
            if !self.uses_offset_lines() {
                if let Err(m) = crate::candidate::check_node_count(n) {
                    return err("nodes", &format!("{m} for method `bo`"));
                }
            }
            if self.uses_offset_lines() && !(12..=max).contains(&n) {
                return err(
                    "nodes",
                    &format!("must be between 12 and {max} for offset-line methods"),
                );
            }
        }
        if !(10..=5000).contains(&self.points) {
            return err("points", "must be between 10 and 5000");
        }
        if !(10..=20_000).contains(&self.fine_points) {
            return err("fine_points", "must be between 10 and 20000");
        }
        if self.fine_points < self.points {
            return err(
                "fine_points",
                "must be at least `points` (the returned line is checked at fine_points)",
            );
        }
        if !(self.margin_m.is_finite() && self.margin_m >= 0.0) {
            return err("margin_m", "must be a non-negative number of metres");
        }
        if !(self.tolerance_s.is_finite() && self.tolerance_s >= 0.0) {
            return err("tolerance_s", "must be a non-negative number of seconds");
        }
        if self.patience == Some(0) {
            return err("patience", "must be at least 1");
        }
        Ok(())
    }
}
