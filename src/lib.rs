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
//!   second-order cone program, after Lipp & Boyd 2014, solved by a banded
//!   interior-point method, Clarabel the reference and the fallback).
//! - [`offset`]: offset lines p(s) = c(s) + d(s) n(s) on a reference frame,
//!   the candidate space for any track.
//! - [`optimize`]: Algorithm 2 (Bayesian optimisation), minimum curvature
//!   and minimum time, one run ([`optimize::Optimization`]) and comparisons.
//! - [`request`]: the lap-time request the CLI and the HTTP API share.
//! - `service` (feature `server`): the HTTP API, the job engine and stores.
//! - [`plot`]: SVG plots of a run and the drawable track geometry (edges,
//!   node markers, the lines after 0..40 iterations).
//!
//! ```
//! use raceline::{candidate::CandidateSpace, laptime::{min_lap_time, LapMode}, track::Track, vehicle::Vehicle};
//! let track = Track::builtin("ETHZ").unwrap();
//! let space = CandidateSpace::for_track(&track).unwrap();
//! let line = space.line(&vec![0.0; space.dim()], 100, LapMode::Standing).unwrap();
//! let profile = min_lap_time(&line.path(), &Vehicle::orca(), LapMode::Standing).unwrap();
//! assert!((profile.lap_time_s - 8.648).abs() < 0.01);
//! ```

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
