//! What a caller asks of the library, checked and answered in one place: the
//! CLI and the HTTP API parse their own syntax into these requests and report
//! the answers, so both give the same result and name the same field when a
//! request is wrong.

use crate::candidate::{default_nodes_within, CandidateError, CandidateSpace, DEFAULT_POINTS};
use crate::geometry::Point;
use crate::laptime::{min_lap_time, LapMode, LaptimeError, SpeedProfile};
use crate::track::{Containment, Track, TrackEdges};
use crate::vehicle::Vehicle;

/// Fewest re-sampled points of a candidate line that a request may ask for.
pub const MIN_POINTS: usize = 10;

/// Points a candidate line starts from when its resolution is chosen
/// ([`LaptimeRequest::points`] `None`).
pub const AUTO_START_POINTS: usize = 250;
/// Most points the chosen resolution goes to.
pub const AUTO_MAX_POINTS: usize = 32_000;
/// The chosen resolution: the first N whose lap time is within this share
/// of the time at 2N (then the time at 2N is reported; with the error
/// falling as N^-2 it is within about a third of this of the continuous
/// line's).
pub const AUTO_TOLERANCE: f64 = 5e-4;

/// What is wrong with a request: the field (a JSON path such as
/// `offsets[3]`, `vehicle.mass` or `path[0]`) and the problem.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct RequestError {
    /// The field at fault.
    pub field: String,
    /// What is wrong with it.
    pub message: String,
}

impl RequestError {
    /// An error of `field`.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> RequestError {
        RequestError {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// Where the path of a lap-time request comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum PathSource {
    /// The points of a path, timed as given.
    Points(Vec<Point>),
    /// Node offsets of the track's candidate lines (none: the center line).
    Offsets(Option<Vec<f64>>),
}

/// Algorithm 1 on one path: a path given as points, or the candidate line of
/// a track's node offsets.
#[derive(Clone, Debug)]
pub struct LaptimeRequest {
    /// The track: needed for offsets, optional with points (then no
    /// containment is reported).
    pub track: Option<Track>,
    /// The vehicle.
    pub vehicle: Vehicle,
    /// The path.
    pub path: PathSource,
    /// Re-sampled points of a candidate line (not used for a path of
    /// points); `None`: chosen from the line, doubling from
    /// [`AUTO_START_POINTS`] until the lap time changes by less than
    /// [`AUTO_TOLERANCE`] (at most [`AUTO_MAX_POINTS`]).
    pub points: Option<usize>,
    /// Standing start or flying lap.
    pub lap: LapMode,
    /// Node count asked for (none: the track's own or placed ones).
    pub nodes: Option<usize>,
}

impl LaptimeRequest {
    /// The center line of `track`, timed at the default points.
    pub fn center_line(track: Track, vehicle: Vehicle) -> LaptimeRequest {
        LaptimeRequest {
            track: Some(track),
            vehicle,
            path: PathSource::Offsets(None),
            points: Some(DEFAULT_POINTS),
            lap: LapMode::default(),
            nodes: None,
        }
    }

    /// Builds the path and times it.
    pub fn run(&self) -> Result<LaptimeAnswer, RequestError> {
        // Built once: for the containment check and the placed nodes.
        let edges = self.track.as_ref().map(TrackEdges::new);
        let (path, w, resolution) = match &self.path {
            PathSource::Points(p) => {
                let mut p = p.clone();
                // A closed loop written with its closing point: a flying lap
                // joins the last point to the first by itself.
                if self.lap == LapMode::Flying && p.len() > 3 && p[0] == p[p.len() - 1] {
                    p.pop();
                }
                let n = p.len();
                (p, None, Resolution::Given { points: n })
            }
            PathSource::Offsets(offsets) => {
                let track_edges = edges.as_ref().ok_or_else(|| {
                    RequestError::new("track", "a track is needed unless a `path` is given")
                })?;
                if let Some(points) = self.points.filter(|&p| p < MIN_POINTS) {
                    return Err(RequestError::new(
                        "points",
                        format!("must be at least {MIN_POINTS}, got {points}"),
                    ));
                }
                if let Some(n) = self.nodes {
                    crate::candidate::check_node_count(n)
                        .map_err(|m| RequestError::new("nodes", m))?;
                }
                let nodes = default_nodes_within(track_edges, self.nodes, self.lap);
                let space = CandidateSpace::new(track_edges.track(), &nodes)
                    .map_err(|e| RequestError::new("track.nodes", e.to_string()))?;
                let w = offsets.clone().unwrap_or_else(|| vec![0.0; space.dim()]);
                let path_at = |points: usize| -> Result<Vec<Point>, RequestError> {
                    let line = space
                        .line(&w, points, self.lap)
                        .map_err(|e| RequestError::new(offsets_field(&e), e.to_string()))?;
                    Ok(line.path())
                };
                match self.points {
                    Some(points) => (path_at(points)?, Some(w), Resolution::Given { points }),
                    None => {
                        let (path, profile, resolution) = self.converged(&path_at)?;
                        let containment = Some(track_edges.containment(&path, 0.0));
                        return Ok(LaptimeAnswer {
                            profile,
                            path,
                            w: Some(w),
                            containment,
                            resolution,
                        });
                    }
                }
            }
        };
        let profile = self.time(&path)?;
        let containment = edges.as_ref().map(|e| e.containment(&path, 0.0));
        Ok(LaptimeAnswer {
            profile,
            path,
            w,
            containment,
            resolution,
        })
    }

    fn time(&self, path: &[Point]) -> Result<SpeedProfile, RequestError> {
        min_lap_time(path, &self.vehicle, self.lap)
            .map_err(|e| RequestError::new(path_field(&e), e.to_string()))
    }

    /// The line at the first resolution whose lap time is within
    /// [`AUTO_TOLERANCE`] of twice as many points' (that finer one
    /// returned), or at [`AUTO_MAX_POINTS`].
    fn converged(
        &self,
        path_at: &dyn Fn(usize) -> Result<Vec<Point>, RequestError>,
    ) -> Result<(Vec<Point>, SpeedProfile, Resolution), RequestError> {
        let mut n = AUTO_START_POINTS;
        let mut path = path_at(n)?;
        let mut profile = self.time(&path)?;
        while 2 * n <= AUTO_MAX_POINTS {
            let finer_path = path_at(2 * n)?;
            let finer = self.time(&finer_path)?;
            let change = (profile.lap_time_s - finer.lap_time_s).abs() / finer.lap_time_s;
            n *= 2;
            (path, profile) = (finer_path, finer);
            if change <= AUTO_TOLERANCE {
                return Ok((
                    path,
                    profile,
                    Resolution::Converged {
                        points: n,
                        change_from_half: change,
                    },
                ));
            }
        }
        Ok((path, profile, Resolution::Capped { points: n }))
    }

    /// The report of `answer`, an answer to this request.
    pub fn report<'a>(&'a self, answer: &'a LaptimeAnswer) -> LaptimeReport<'a> {
        LaptimeReport {
            profile: &answer.profile,
            track: self.track.as_ref().map(|t| t.name.as_str()),
            vehicle: &self.vehicle,
            w: answer.w.as_deref(),
            x_m: answer.path.iter().map(|p| p[0]).collect(),
            y_m: answer.path.iter().map(|p| p[1]).collect(),
            containment: answer.containment,
            resolution: answer.resolution,
        }
    }
}

/// The field an offsets error points at.
fn offsets_field(e: &CandidateError) -> String {
    match e {
        CandidateError::NonFinite { index } | CandidateError::OutOfBounds { index, .. } => {
            format!("offsets[{index}]")
        }
        _ => "offsets".into(),
    }
}

/// The field an Algorithm 1 error points at.
fn path_field(e: &LaptimeError) -> String {
    match e {
        LaptimeError::NonFinite(i) | LaptimeError::ZeroLengthSegment(i, _) => format!("path[{i}]"),
        LaptimeError::Vehicle(v) => format!("vehicle.{}", v.field),
        _ => "path".into(),
    }
}

/// The answer to a [`LaptimeRequest`].
#[derive(Clone, Debug)]
pub struct LaptimeAnswer {
    /// The speed profile.
    pub profile: SpeedProfile,
    /// The path timed.
    pub path: Vec<Point>,
    /// The node offsets the path was built from, if it was.
    pub w: Option<Vec<f64>>,
    /// Containment in the track's edges (margin 0), where a track was given.
    pub containment: Option<Containment>,
    /// The points the path was timed at, and why that many.
    pub resolution: Resolution,
}

/// The points a lap-time request was timed at, and why.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "source", rename_all = "snake_case")]
pub enum Resolution {
    /// As asked (`points`), or a path's own points.
    Given {
        /// Points of the path timed.
        points: usize,
    },
    /// Chosen: the lap time changed by `change_from_half` (relative) from
    /// half as many points, within [`AUTO_TOLERANCE`].
    Converged {
        /// Points of the line timed.
        points: usize,
        /// Relative change of the lap time from half the points.
        change_from_half: f64,
    },
    /// Chosen, but still changing by more than [`AUTO_TOLERANCE`] at
    /// [`AUTO_MAX_POINTS`].
    Capped {
        /// Points of the line timed.
        points: usize,
    },
}

impl Resolution {
    /// Points of the path timed.
    pub fn points(&self) -> usize {
        match *self {
            Resolution::Given { points }
            | Resolution::Capped { points }
            | Resolution::Converged { points, .. } => points,
        }
    }
}

/// Algorithm 1's answer on one path as the CLI and the HTTP API report it:
/// the speed profile, what it was computed for, the path and how far it
/// stays inside the track.
#[derive(Debug, serde::Serialize)]
pub struct LaptimeReport<'a> {
    /// The speed profile (its fields at the top level).
    #[serde(flatten)]
    pub profile: &'a SpeedProfile,
    /// The track's name, where a track was given.
    pub track: Option<&'a str>,
    /// The vehicle.
    pub vehicle: &'a Vehicle,
    /// The node offsets the path was built from, if it was.
    pub w: Option<&'a [f64]>,
    /// Path x coordinates (m).
    pub x_m: Vec<f64>,
    /// Path y coordinates (m).
    pub y_m: Vec<f64>,
    /// Containment in the track's edges (margin 0), where a track was given.
    pub containment: Option<Containment>,
    /// The points timed, and why that many.
    pub resolution: Resolution,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ethz() -> LaptimeRequest {
        LaptimeRequest::center_line(
            Track::builtin("ETHZ").unwrap(),
            Vehicle::preset("orca").unwrap(),
        )
    }

    #[test]
    fn offsets_and_the_path_they_make_get_the_same_time() {
        let req = ethz();
        let by_offsets = req.run().unwrap();
        let by_points = LaptimeRequest {
            path: PathSource::Points(by_offsets.path.clone()),
            ..ethz()
        }
        .run()
        .unwrap();
        assert_eq!(by_offsets.profile.lap_time_s, by_points.profile.lap_time_s);
        assert_eq!(by_offsets.w.as_deref(), Some(&vec![0.0; 21][..]));
        assert!(by_points.w.is_none());
        // The center line is inside the track with the edges at half width.
        let c = by_offsets.containment.unwrap();
        assert!(c.inside() && c.min_edge_distance_m > 0.0);
    }

    #[test]
    fn errors_name_the_field_at_fault() {
        let field = |req: LaptimeRequest| req.run().unwrap_err().field;
        let mut w = vec![0.0; 21];
        w[4] = 1.0;
        assert_eq!(
            field(LaptimeRequest {
                path: PathSource::Offsets(Some(w)),
                ..ethz()
            }),
            "offsets[4]"
        );
        assert_eq!(
            field(LaptimeRequest {
                path: PathSource::Offsets(Some(vec![0.0; 3])),
                ..ethz()
            }),
            "offsets"
        );
        assert_eq!(
            field(LaptimeRequest {
                path: PathSource::Points(vec![[0.0, 0.0], [0.0, 0.0], [2.0, 0.0], [3.0, 1.0]]),
                ..ethz()
            }),
            "path[0]"
        );
        assert_eq!(
            field(LaptimeRequest {
                points: Some(5),
                ..ethz()
            }),
            "points"
        );
        assert_eq!(
            field(LaptimeRequest {
                nodes: Some(61),
                ..ethz()
            }),
            "nodes"
        );
        assert_eq!(
            field(LaptimeRequest {
                track: None,
                ..ethz()
            }),
            "track"
        );
        let mut heavy = Vehicle::preset("orca").unwrap();
        heavy.mass = -1.0;
        assert_eq!(
            field(LaptimeRequest {
                vehicle: heavy,
                ..ethz()
            }),
            "vehicle.mass"
        );
    }
}
