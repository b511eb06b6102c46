//! What a caller asks of the library, checked and answered in one place: the
//! CLI and the HTTP API parse their own syntax into these requests and report
//! the answers, so both give the same result and name the same field when a
//! request is wrong.

use crate::candidate::{default_nodes, CandidateError, CandidateSpace, DEFAULT_POINTS};
use crate::geometry::Point;
use crate::laptime::{min_lap_time, LapMode, LaptimeError, SpeedProfile};
use crate::track::{containment, Containment, Track};
use crate::vehicle::Vehicle;

/// Fewest re-sampled points of a candidate line that a request may ask for.
pub const MIN_POINTS: usize = 10;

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
    /// Re-sampled points of a candidate line (not used for a path of points).
    pub points: usize,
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
            points: DEFAULT_POINTS,
            lap: LapMode::default(),
            nodes: None,
        }
    }

    /// Builds the path and times it.
    pub fn run(&self) -> Result<LaptimeAnswer, RequestError> {
        let (path, w) = match &self.path {
            PathSource::Points(p) => (p.clone(), None),
            PathSource::Offsets(offsets) => {
                let track = self.track.as_ref().ok_or_else(|| {
                    RequestError::new("track", "a track is needed unless a `path` is given")
                })?;
                if self.points < MIN_POINTS {
                    return Err(RequestError::new(
                        "points",
                        format!("must be at least {MIN_POINTS}, got {}", self.points),
                    ));
                }
                if let Some(n) = self.nodes {
                    crate::candidate::check_node_count(n)
                        .map_err(|m| RequestError::new("nodes", m))?;
                }
                let nodes = default_nodes(track, self.nodes, self.lap);
                let space = CandidateSpace::new(track, &nodes)
                    .map_err(|e| RequestError::new("track.nodes", e.to_string()))?;
                let w = offsets.clone().unwrap_or_else(|| vec![0.0; space.dim()]);
                let line = space
                    .line(&w, self.points, self.lap)
                    .map_err(|e| RequestError::new(offsets_field(&e), e.to_string()))?;
                (line.path(), Some(w))
            }
        };
        let profile = min_lap_time(&path, &self.vehicle, self.lap)
            .map_err(|e| RequestError::new(path_field(&e), e.to_string()))?;
        let containment = self.track.as_ref().map(|t| containment(t, &path, 0.0));
        Ok(LaptimeAnswer {
            profile,
            path,
            w,
            containment,
        })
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
                points: 5,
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
