//! # raceline
//!
//! The racing line of a race track: the path around the track and the speed
//! profile along it that give the minimum lap time for a given vehicle,
//! following A. Jain and M. Morari, "Computing the racing line using Bayesian
//! optimization", IEEE CDC 2020.
//!
//! - [`csv`]: the one reader of the delimited files the tool takes (tracks,
//!   paths, racing lines).
//! - [`track`]: center line, widths, nodes; JSON and CSV formats.
//! - [`vehicle`]: mass, axle distances, friction.
//! - [`candidate`]: lateral offsets w at the nodes -> a spline path.
//! - [`laptime`]: Algorithm 1, the minimum time on a fixed path (a
//!   second-order cone program, after Lipp & Boyd 2014, solved in the
//!   squared speeds alone by a certified interior-point method, the
//!   conic program's banded method and Clarabel the fallbacks).
//! - [`offset`]: offset lines p(s) = c(s) + d(s) n(s) on a reference frame,
//!   the candidate space for any track.
//! - [`optimize`]: Algorithm 2 (Bayesian optimisation), minimum curvature
//!   and minimum time, one run ([`optimize::Optimization`]) and comparisons.
//! - [`request`]: the lap-time request the CLI and the HTTP API share.
//! - `service` (feature `server`): the HTTP API, the job engine and stores.
//! - [`plot`]: SVG plots of a run and the drawable track geometry (edges,
//!   node markers, the lines after 0..40 iterations).
//!
//! ## A racing line in ten lines
//!
//! A track (built in, or your own: [`track::Track::from_csv_str`] reads
//! TUM's CSV), a car (a preset, or a [`vehicle::Vehicle`] of your own with
//! its width, which sets the margin to the edges), one run, the line:
//!
//! ```
//! use raceline::optimize::{Method, Optimization, OptimizeOptions};
//! use raceline::{track::Track, vehicle::Vehicle};
//! let track = Track::builtin("UCB").unwrap();
//! let car = Vehicle::preset("f110").unwrap();
//! // `auto`, the default, is the fastest; `mincurv` the quickest to run.
//! let options = OptimizeOptions { method: Method::Mincurv, ..Default::default() }.margin_for(&car);
//! let result = Optimization::new(&track, &car, &options).run().unwrap();
//! let lap = result.lap_time(); // the line timed at its check resolution
//! let planner_file = result.raceline.to_csv(); // TUM's trajectory columns
//! assert!(lap.lap_time_s > 0.0 && planner_file.starts_with("# s_m;x_m;y_m"));
//! ```
//!
//! Algorithm 1 alone, on a path of your own:
//!
//! ```
//! use raceline::{laptime::{min_lap_time, LapMode}, vehicle::Vehicle};
//! // A circle of radius 20 m: the car can go no faster than sqrt(mu g R).
//! let path: Vec<[f64; 2]> = (0..400)
//!     .map(|i| std::f64::consts::TAU * i as f64 / 400.0)
//!     .map(|a| [20.0 * a.cos(), 20.0 * a.sin()])
//!     .collect();
//! let car = Vehicle::preset("f110").unwrap();
//! let profile = min_lap_time(&path, &car, LapMode::Flying).unwrap();
//! let closed_form = std::f64::consts::TAU * 20.0 / (car.mu * car.g * 20.0).sqrt();
//! assert!((profile.lap_time_s - closed_form).abs() < 1e-3 * closed_form);
//! ```
#![warn(missing_docs)]

pub mod candidate;
pub mod compare;
pub mod csv;
pub mod geometry;
pub mod laptime;
pub mod offset;
pub mod optimize;
pub mod plot;
pub mod request;
#[cfg(feature = "server")]
pub mod service;
pub mod track;
pub mod vehicle;
