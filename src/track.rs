//! Race tracks: a closed center line, the width to either side at every
//! center point, default node indices and the scale of the offset bounds.
//!
//! Two file formats: our JSON (`{"name", "center_line": [[x, y], ...],
//! "width": w | "widths": [[left, right], ...], "nodes": [...], "scale"}`) and
//! the CSV of racing teams (`# x_m,y_m,w_tr_right_m,w_tr_left_m`). Both describe
//! a closed loop whose last point is joined back to the first.

use crate::geometry::{distance, Point, Polyline, Spline2};
use serde::{Deserialize, Serialize};
use std::path::Path;

mod edges;

pub use edges::{containment, Containment, TrackEdges, SECTION_WIDTHS};

/// Default scale of the offset bounds (the paper's 0.95).
pub const DEFAULT_SCALE: f64 = 0.95;

/// Largest change of direction of the center line at one point (degrees):
/// more is a line that doubles back on itself, not a bend.
pub const MAX_TURN_DEG: f64 = 150.0;

/// Largest turn of the center line towards one side within a stretch as
/// long as the width on that side (degrees). On an arc of radius r the
/// turn within a width w is w / r rad: the inner edge folds where w > r,
/// a turn of 57 degrees; a corner drawn with points a width apart turns
/// by up to 100 degrees within the width where its polygon's inner edge is
/// still a corner, and a track whose edge folds for real (a 50 m wide track
/// on a 1 m circle, a hairpin tighter than half its width) turns by 180
/// degrees or more. The built-in tracks turn by at most 54 degrees.
pub const MAX_TURN_WITHIN_WIDTH_DEG: f64 = 120.0;

/// A validated race track.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Track {
    /// Name, as built-in tracks are looked up.
    pub name: String,
    /// Center line points in race order (m); the loop closes implicitly.
    pub center_line: Vec<Point>,
    /// Distance from the center line to the left edge at every point (m).
    pub width_left: Vec<f64>,
    /// Distance from the center line to the right edge at every point (m).
    pub width_right: Vec<f64>,
    /// Default node indices into the center line (strictly increasing); empty
    /// when the track comes without them (see [`crate::candidate::default_nodes`]).
    pub nodes: Vec<usize>,
    /// Fraction of the half-width a node may move (0 < scale <= 1).
    pub scale: f64,
    /// Where the data comes from, with its licence.
    pub source: String,
}

/// What is wrong with a track.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    /// Fewer than four center points.
    #[error("a track needs at least 4 center line points, got {0}")]
    TooFewPoints(usize),
    /// A coordinate or width is NaN or infinite.
    #[error("{field} of point {index} is not a finite number")]
    NonFinite {
        /// Point index.
        index: usize,
        /// `x`, `y`, `width_left` or `width_right`.
        field: &'static str,
    },
    /// Two consecutive points coincide.
    #[error("zero-length segment between point {index} and point {next}")]
    ZeroLengthSegment {
        /// First point of the segment.
        index: usize,
        /// The next point (0 for the closing segment).
        next: usize,
    },
    /// A width is zero or negative.
    #[error("{field} of point {index} must be positive, got {value}")]
    NonPositiveWidth {
        /// Point index.
        index: usize,
        /// `width_left` or `width_right`.
        field: &'static str,
        /// The width given.
        value: f64,
    },
    /// The number of widths differs from the number of points.
    #[error("{widths} widths given for {points} center line points")]
    WidthCount {
        /// Widths given.
        widths: usize,
        /// Points given.
        points: usize,
    },
    /// A node index is not a center point index.
    #[error("node {index} is point {node}, but the center line has points 0..{points}")]
    NodeOutOfRange {
        /// Position in the node list.
        index: usize,
        /// The index given.
        node: usize,
        /// Number of center points.
        points: usize,
    },
    /// Node indices must increase strictly.
    #[error("node {index} (point {node}) does not come after node {prev} (point {prev_node})")]
    NodesNotIncreasing {
        /// Position in the node list.
        index: usize,
        /// Its point index.
        node: usize,
        /// Position of the node before it.
        prev: usize,
        /// That node's point index.
        prev_node: usize,
    },
    /// The center line turns back on itself at a point (a reversal, as
    /// collinear points joined into a loop make).
    #[error(
        "the center line doubles back at point {index}: it turns by {turn_deg:.0} degrees \
         there (at most {MAX_TURN_DEG} at one point)"
    )]
    DoublesBack {
        /// The point.
        index: usize,
        /// The change of direction there (degrees).
        turn_deg: f64,
    },
    /// The center line turns so sharply towards one side, for the width
    /// on that side, that the edge there folds over itself (a bend of a
    /// radius well below the width).
    #[error(
        "{field} of point {index} ({width_m} m) is too wide for the bend there: the center \
         line turns by {turn_deg:.0} degrees within that width (at most {MAX_TURN_WITHIN_WIDTH_DEG}), \
         so that edge folds over itself"
    )]
    EdgeFolds {
        /// Point index.
        index: usize,
        /// `width_left` or `width_right`.
        field: &'static str,
        /// The width given (m).
        width_m: f64,
        /// How far the center line turns towards that side within a stretch
        /// as long as the width, centred on the point (degrees).
        turn_deg: f64,
    },
    /// The scale is outside (0, 1].
    #[error("scale must be in (0, 1], got {0}")]
    Scale(f64),
    /// Neither `width` nor `widths`, or both.
    #[error("give exactly one of `width` (constant, m) and `widths` ([[left, right], ...])")]
    WidthMissing,
    /// A constant width that is not positive and finite.
    #[error("width must be a positive finite number, got {0}")]
    Width(f64),
    /// The file could not be parsed.
    #[error("{0}")]
    Parse(String),
    /// The file could not be read.
    #[error("cannot read {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What the system said.
        message: String,
    },
    /// No built-in track of that name and no such file.
    #[error("unknown track `{0}` (built-in: {names})", names = Track::builtin_names().join(", "))]
    Unknown(String),
}

impl TrackError {
    /// The field of the track format the error is about, as a JSON path
    /// (`center_line[12]`, `nodes[3]`, ...), for error reports.
    pub fn field(&self) -> String {
        match self {
            TrackError::TooFewPoints(_) => "center_line".into(),
            TrackError::NonFinite { index, field } => match *field {
                "x" | "y" => format!("center_line[{index}]"),
                _ => format!("widths[{index}]"),
            },
            TrackError::ZeroLengthSegment { index, .. } | TrackError::DoublesBack { index, .. } => {
                format!("center_line[{index}]")
            }
            TrackError::NonPositiveWidth { index, .. } | TrackError::EdgeFolds { index, .. } => {
                format!("widths[{index}]")
            }
            TrackError::WidthCount { .. } => "widths".into(),
            TrackError::NodeOutOfRange { index, .. }
            | TrackError::NodesNotIncreasing { index, .. } => {
                format!("nodes[{index}]")
            }
            TrackError::Scale(_) => "scale".into(),
            TrackError::WidthMissing | TrackError::Width(_) => "width".into(),
            TrackError::Parse(_) | TrackError::Io { .. } | TrackError::Unknown(_) => String::new(),
        }
    }
}

/// Our JSON track format.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackSpec {
    /// Track name.
    #[serde(default)]
    pub name: String,
    /// Must be true if given: tracks are closed loops.
    #[serde(default)]
    pub closed: Option<bool>,
    /// Center line points [x, y] (m), race order.
    pub center_line: Vec<Point>,
    /// Constant total width (m), split equally left and right.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<f64>,
    /// Per point [left, right] distances to the edges (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub widths: Option<Vec<[f64; 2]>>,
    /// Node indices into the center line.
    #[serde(default)]
    pub nodes: Vec<usize>,
    /// Scale of the offset bounds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
    /// Origin and licence of the data.
    #[serde(default)]
    pub source: String,
    /// The car the track was made for (informative).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<String>,
}

/// The built-in tracks: (name, format, contents).
const BUILTIN: &[(&str, &str, &str)] = &[
    ("ETHZ", "json", include_str!("../tracks/paper/ETHZ.json")),
    (
        "ETHZMobil",
        "json",
        include_str!("../tracks/paper/ETHZMobil.json"),
    ),
    ("UCB", "json", include_str!("../tracks/paper/UCB.json")),
    (
        "BrandsHatch",
        "csv",
        include_str!("../tracks/tumftm/BrandsHatch.csv"),
    ),
    (
        "Hockenheim",
        "csv",
        include_str!("../tracks/tumftm/Hockenheim.csv"),
    ),
    ("Monza", "csv", include_str!("../tracks/tumftm/Monza.csv")),
    (
        "Norisring",
        "csv",
        include_str!("../tracks/tumftm/Norisring.csv"),
    ),
    (
        "Silverstone",
        "csv",
        include_str!("../tracks/tumftm/Silverstone.csv"),
    ),
    (
        "Spielberg",
        "csv",
        include_str!("../tracks/tumftm/Spielberg.csv"),
    ),
];

const TUMFTM_SOURCE: &str =
    "TUMFTM racetrack-database (Chair of Automotive Technology, TU Munich), \
LGPL-3.0; center line from OpenStreetMap data (c) OpenStreetMap contributors";

impl TryFrom<TrackSpec> for Track {
    type Error = TrackError;

    fn try_from(spec: TrackSpec) -> Result<Track, TrackError> {
        let n = spec.center_line.len();
        let (width_left, width_right) = match (spec.width, &spec.widths) {
            (Some(w), None) => {
                if !(w.is_finite() && w > 0.0) {
                    return Err(TrackError::Width(w));
                }
                (vec![w / 2.0; n], vec![w / 2.0; n])
            }
            (None, Some(ws)) => (
                ws.iter().map(|w| w[0]).collect(),
                ws.iter().map(|w| w[1]).collect(),
            ),
            _ => return Err(TrackError::WidthMissing),
        };
        if spec.closed == Some(false) {
            return Err(TrackError::Parse(
                "`closed` must be true: a race track is a closed loop".into(),
            ));
        }
        let track = Track {
            name: spec.name,
            center_line: spec.center_line,
            width_left,
            width_right,
            nodes: spec.nodes,
            scale: spec.scale.unwrap_or(DEFAULT_SCALE),
            source: spec.source,
        };
        track.validate()?;
        Ok(track)
    }
}

impl Track {
    /// Checks every rule a track must satisfy, naming the first point that breaks one.
    pub fn validate(&self) -> Result<(), TrackError> {
        let n = self.center_line.len();
        if n < 4 {
            return Err(TrackError::TooFewPoints(n));
        }
        if self.width_left.len() != n || self.width_right.len() != n {
            return Err(TrackError::WidthCount {
                widths: self.width_left.len().min(self.width_right.len()),
                points: n,
            });
        }
        for (index, p) in self.center_line.iter().enumerate() {
            for (field, v) in [("x", p[0]), ("y", p[1])] {
                if !v.is_finite() {
                    return Err(TrackError::NonFinite { index, field });
                }
            }
        }
        for index in 0..n {
            for (field, v) in [
                ("width_left", self.width_left[index]),
                ("width_right", self.width_right[index]),
            ] {
                if !v.is_finite() {
                    return Err(TrackError::NonFinite { index, field });
                }
                if v <= 0.0 {
                    return Err(TrackError::NonPositiveWidth {
                        index,
                        field,
                        value: v,
                    });
                }
            }
        }
        for index in 0..n {
            let next = (index + 1) % n;
            if distance(self.center_line[index], self.center_line[next]) <= 1e-9 {
                return Err(TrackError::ZeroLengthSegment { index, next });
            }
        }
        self.check_shape()?;
        for (index, &node) in self.nodes.iter().enumerate() {
            if node >= n {
                return Err(TrackError::NodeOutOfRange {
                    index,
                    node,
                    points: n,
                });
            }
            if index > 0 && node <= self.nodes[index - 1] {
                return Err(TrackError::NodesNotIncreasing {
                    index,
                    node,
                    prev: index - 1,
                    prev_node: self.nodes[index - 1],
                });
            }
        }
        if !(self.scale > 0.0 && self.scale <= 1.0) {
            return Err(TrackError::Scale(self.scale));
        }
        Ok(())
    }

    /// The rules on the shape of the loop (after the per-point ones): it
    /// never doubles back at a point ([`MAX_TURN_DEG`]), and it never turns
    /// so sharply for the width on the inner side that the edge there
    /// folds over itself ([`MAX_TURN_WITHIN_WIDTH_DEG`]). Both are local: a
    /// center line that crosses itself (a figure-eight with a bridge) is a
    /// valid track.
    fn check_shape(&self) -> Result<(), TrackError> {
        let p = &self.center_line;
        let n = p.len();
        for index in 0..n {
            let a = p[(index + n - 1) % n];
            let (b, c) = (p[index], p[(index + 1) % n]);
            let (u, v) = ([b[0] - a[0], b[1] - a[1]], [c[0] - b[0], c[1] - b[1]]);
            let turn_deg = (u[0] * v[1] - u[1] * v[0])
                .atan2(u[0] * v[0] + u[1] * v[1])
                .abs()
                .to_degrees();
            if turn_deg > MAX_TURN_DEG {
                return Err(TrackError::DoublesBack { index, turn_deg });
            }
        }
        // The turning of the periodic spline through the center line (the
        // curve whose normals place the edges: `offset::ReferenceFrame`,
        // `offset::TrackRegion`) over a stretch as long as the width on
        // each side (over a shorter one the noise of measured center lines
        // counts: ETHZ's spline has a radius of 9 cm, half its width, at
        // one kink).
        let heading = SplineHeading::new(p);
        let limit = MAX_TURN_WITHIN_WIDTH_DEG.to_radians();
        for index in 0..n {
            for (field, width_m, side) in [
                ("width_left", self.width_left[index], 1.0),
                ("width_right", self.width_right[index], -1.0),
            ] {
                let turn = side * heading.turn_around(index, width_m);
                // Also where the turn is not finite (a spline through points
                // that stop and reverse).
                if turn > limit || !turn.is_finite() {
                    return Err(TrackError::EdgeFolds {
                        index,
                        field,
                        width_m,
                        turn_deg: turn.to_degrees(),
                    });
                }
            }
        }
        Ok(())
    }

    /// Parses and validates our JSON format.
    pub fn from_json_str(text: &str) -> Result<Track, TrackError> {
        let spec: TrackSpec = serde_json::from_str(text)
            .map_err(|e| TrackError::Parse(format!("track JSON: {e}")))?;
        Track::try_from(spec)
    }

    /// Parses and validates the CSV of racing teams: TUM's
    /// `x_m,y_m,w_tr_right_m,w_tr_left_m` columns (by name where there is a
    /// header, with or without `#`; `,`, `;` or tab separated; a closing row
    /// that repeats the first point is left out: the loop closes implicitly).
    /// The reader is [`crate::csv::read_track`].
    pub fn from_csv_str(name: &str, text: &str) -> Result<Track, TrackError> {
        let rows = crate::csv::read_track(text).map_err(|e| TrackError::Parse(e.to_string()))?;
        let track = Track {
            name: name.to_string(),
            center_line: rows.center_line,
            width_left: rows.width_left,
            width_right: rows.width_right,
            nodes: Vec::new(),
            scale: DEFAULT_SCALE,
            source: String::new(),
        };
        track.validate()?;
        Ok(track)
    }

    /// Reads a track file: `.csv` as CSV, anything else as JSON.
    pub fn load(path: &Path) -> Result<Track, TrackError> {
        let text = std::fs::read_to_string(path).map_err(|e| TrackError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let is_csv = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
        let mut track = if is_csv {
            Track::from_csv_str(&stem, &text)?
        } else {
            Track::from_json_str(&text)?
        };
        if track.name.is_empty() {
            track.name = stem;
        }
        Ok(track)
    }

    /// Names of the built-in tracks.
    pub fn builtin_names() -> Vec<&'static str> {
        BUILTIN.iter().map(|b| b.0).collect()
    }

    /// A built-in track by case-insensitive name.
    pub fn builtin(name: &str) -> Option<Track> {
        let (canon, format, text) = BUILTIN.iter().find(|b| b.0.eq_ignore_ascii_case(name))?;
        let mut track = if *format == "csv" {
            Track::from_csv_str(canon, text)
        } else {
            Track::from_json_str(text)
        }
        .expect("built-in tracks are valid");
        if *format == "csv" {
            track.source = TUMFTM_SOURCE.to_string();
        }
        Some(track)
    }

    /// All built-in tracks.
    pub fn builtins() -> Vec<Track> {
        Track::builtin_names()
            .into_iter()
            .filter_map(Track::builtin)
            .collect()
    }

    /// A built-in track by name, else a file by path.
    pub fn resolve(name_or_path: &str) -> Result<Track, TrackError> {
        if let Some(t) = Track::builtin(name_or_path) {
            return Ok(t);
        }
        let path = Path::new(name_or_path);
        if path.exists() {
            Track::load(path)
        } else {
            Err(TrackError::Unknown(name_or_path.to_string()))
        }
    }

    /// The center line as an open polyline (last point not joined to the first).
    pub fn center_polyline(&self) -> Polyline {
        Polyline::new(&self.center_line)
    }

    /// Length of the closed center line (m).
    pub fn length(&self) -> f64 {
        let open = self
            .center_polyline()
            .arc_lengths()
            .last()
            .copied()
            .unwrap_or(0.0);
        open + distance(
            self.center_line[self.center_line.len() - 1],
            self.center_line[0],
        )
    }

    /// Width to the left and right at a point of the closed center line given
    /// as segment index and fraction, interpolated linearly (m).
    pub fn widths_at(&self, segment: usize, fraction: f64) -> (f64, f64) {
        let n = self.center_line.len();
        let j = (segment + 1) % n;
        let lerp = |w: &[f64]| w[segment] + fraction * (w[j] - w[segment]);
        (lerp(&self.width_left), lerp(&self.width_right))
    }

    /// Unsigned curvature (1/m) at every center point from the circle through
    /// it and its neighbours, smoothed over about `window_m` metres of track.
    pub fn curvature(&self, window_m: f64) -> Vec<f64> {
        let n = self.center_line.len();
        let p = &self.center_line;
        let raw: Vec<f64> = (0..n)
            .map(|i| {
                let a = p[(i + n - 1) % n];
                let b = p[i];
                let c = p[(i + 1) % n];
                let cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
                let denom = distance(a, b) * distance(b, c) * distance(a, c);
                if denom > 0.0 {
                    2.0 * cross.abs() / denom
                } else {
                    0.0
                }
            })
            .collect();
        let spacing = self.length() / n as f64;
        let half = ((window_m / spacing) / 2.0).round() as usize;
        let half = half.min(n / 4);
        (0..n)
            .map(|i| {
                let sum: f64 = (0..=2 * half).map(|k| raw[(i + n + k - half) % n]).sum();
                sum / (2 * half + 1) as f64
            })
            .collect()
    }
}

/// The heading of the periodic spline through a closed center line,
/// accumulated (unwrapped) along its arc length.
struct SplineHeading {
    /// Arc length of every center point, then the length.
    knots: Vec<f64>,
    /// Arc length and accumulated heading change (rad) at samples of the
    /// spline, from 0 to the length.
    samples: Vec<(f64, f64)>,
}

/// Samples of the spline's heading per center line segment.
const HEADING_SAMPLES: usize = 8;

impl SplineHeading {
    fn new(points: &[Point]) -> SplineHeading {
        let n = points.len();
        let spline = Spline2::periodic(points);
        let mut knots = vec![0.0];
        for i in 0..n {
            knots.push(knots[i] + distance(points[i], points[(i + 1) % n]));
        }
        let mut samples = Vec::with_capacity(n * HEADING_SAMPLES + 1);
        let mut last = spline.eval(0.0).d1;
        let mut total = 0.0;
        samples.push((0.0, 0.0));
        for i in 0..n {
            for k in 1..=HEADING_SAMPLES {
                let s = knots[i] + (knots[i + 1] - knots[i]) * k as f64 / HEADING_SAMPLES as f64;
                let d = spline.eval(s).d1;
                total += (last[0] * d[1] - last[1] * d[0]).atan2(last[0] * d[0] + last[1] * d[1]);
                last = d;
                samples.push((s, total));
            }
        }
        SplineHeading { knots, samples }
    }

    /// The accumulated heading at arc length s, on any lap (s may leave
    /// [0, length]: each lap adds the whole loop's turning).
    fn at(&self, s: f64) -> f64 {
        let (length, total) = self.samples[self.samples.len() - 1];
        let laps = (s / length).floor();
        let r = s - laps * length;
        let j = self
            .samples
            .partition_point(|&(t, _)| t <= r)
            .clamp(1, self.samples.len() - 1);
        let ((t0, h0), (t1, h1)) = (self.samples[j - 1], self.samples[j]);
        let f = if t1 > t0 { (r - t0) / (t1 - t0) } else { 0.0 };
        laps * total + h0 + f * (h1 - h0)
    }

    /// The heading change (rad, positive to the left) over the stretch of
    /// `length_m` centred on center point `index`.
    fn turn_around(&self, index: usize, length_m: f64) -> f64 {
        let s = self.knots[index];
        self.at(s + 0.5 * length_m) - self.at(s - 0.5 * length_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(n_side: usize, side: f64) -> TrackSpec {
        let mut pts = Vec::new();
        let corners = [[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]];
        for c in 0..4 {
            let a: Point = corners[c];
            let b: Point = corners[(c + 1) % 4];
            for k in 0..n_side {
                let f = k as f64 / n_side as f64;
                pts.push([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]);
            }
        }
        TrackSpec {
            name: "square".into(),
            closed: None,
            center_line: pts,
            width: Some(1.0),
            widths: None,
            nodes: vec![2, 5, 9],
            scale: None,
            source: String::new(),
            vehicle: None,
        }
    }

    #[test]
    fn builtin_tracks_load_by_any_case_with_the_papers_settings() {
        let ethz = Track::builtin("ethz").expect("ETHZ");
        assert_eq!(ethz.name, "ETHZ");
        assert_eq!(ethz.nodes.len(), 21);
        assert_eq!(ethz.scale, 0.95);
        // The paper's table of tracks: ETHZ is 17.84 m round.
        assert!((ethz.length() - 17.840588102549354).abs() < 1e-9);
        assert!((Track::builtin("ETHZMOBIL").unwrap().length() - 12.851876492740523).abs() < 1e-9);
        assert!((Track::builtin("ucb").unwrap().length() - 19.226856563617325).abs() < 1e-9);
        assert_eq!(Track::builtins().len(), 9);
        let monza = Track::builtin("monza").unwrap();
        assert!(monza.nodes.is_empty());
        assert!(monza.source.contains("LGPL"));
        // Monza is 5.79 km.
        assert!(
            (monza.length() - 5790.0).abs() < 100.0,
            "{}",
            monza.length()
        );
    }

    #[test]
    fn constant_width_splits_equally() {
        let t = Track::try_from(square(5, 10.0)).unwrap();
        assert!(t.width_left.iter().chain(&t.width_right).all(|&w| w == 0.5));
    }

    #[test]
    fn too_few_points_is_rejected() {
        let mut s = square(1, 10.0);
        s.center_line.truncate(3);
        s.nodes = vec![1];
        assert_eq!(Track::try_from(s), Err(TrackError::TooFewPoints(3)));
    }

    #[test]
    fn non_finite_coordinate_names_the_point() {
        let mut s = square(5, 10.0);
        s.center_line[7][1] = f64::NAN;
        let e = Track::try_from(s).unwrap_err();
        assert_eq!(
            e,
            TrackError::NonFinite {
                index: 7,
                field: "y"
            }
        );
        assert_eq!(e.field(), "center_line[7]");
        assert!(e.to_string().contains("point 7"));
    }

    #[test]
    fn zero_length_segment_names_the_point() {
        let mut s = square(5, 10.0);
        s.center_line[4] = s.center_line[3];
        let e = Track::try_from(s).unwrap_err();
        assert_eq!(e, TrackError::ZeroLengthSegment { index: 3, next: 4 });
        assert!(e.to_string().contains("point 3"));
    }

    #[test]
    fn closing_segment_of_zero_length_is_rejected() {
        let mut s = square(5, 10.0);
        let first = s.center_line[0];
        s.center_line.push(first);
        let e = Track::try_from(s).unwrap_err();
        assert_eq!(e, TrackError::ZeroLengthSegment { index: 20, next: 0 });
    }

    #[test]
    fn non_positive_width_names_the_point() {
        let mut s = square(5, 10.0);
        let mut ws = vec![[0.5, 0.5]; 20];
        ws[11] = [0.5, 0.0];
        s.width = None;
        s.widths = Some(ws);
        let e = Track::try_from(s).unwrap_err();
        assert_eq!(
            e,
            TrackError::NonPositiveWidth {
                index: 11,
                field: "width_right",
                value: 0.0
            }
        );
        assert_eq!(e.field(), "widths[11]");
        let mut s = square(5, 10.0);
        s.width = Some(-1.0);
        assert_eq!(Track::try_from(s), Err(TrackError::Width(-1.0)));
    }

    #[test]
    fn node_out_of_range_is_rejected() {
        let mut s = square(5, 10.0);
        s.nodes = vec![3, 20];
        let e = Track::try_from(s).unwrap_err();
        assert_eq!(
            e,
            TrackError::NodeOutOfRange {
                index: 1,
                node: 20,
                points: 20
            }
        );
        assert_eq!(e.field(), "nodes[1]");
    }

    #[test]
    fn nodes_not_increasing_are_rejected() {
        let mut s = square(5, 10.0);
        s.nodes = vec![3, 8, 8];
        let e = Track::try_from(s).unwrap_err();
        assert!(matches!(
            e,
            TrackError::NodesNotIncreasing {
                index: 2,
                node: 8,
                ..
            }
        ));
        assert!(e.to_string().contains("node 2"));
    }

    #[test]
    fn scale_outside_unit_interval_is_rejected() {
        let mut s = square(5, 10.0);
        s.scale = Some(1.5);
        assert_eq!(Track::try_from(s), Err(TrackError::Scale(1.5)));
    }

    #[test]
    fn csv_reads_right_then_left_widths_and_reports_bad_lines() {
        let csv = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,1,2\n10,0,1,2\n10,10,1,2\n0,10,1.5,2\n";
        let t = Track::from_csv_str("sq", csv).unwrap();
        assert_eq!(t.width_right[3], 1.5);
        assert_eq!(t.width_left[0], 2.0);
        assert!((t.length() - 40.0).abs() < 1e-12);
        let bad = "0,0,1,2\n10,0,1\n";
        let e = Track::from_csv_str("sq", bad).unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
        let bad = "0,0,1,2\n10,zero,1,2\n";
        assert!(Track::from_csv_str("sq", bad)
            .unwrap_err()
            .to_string()
            .contains("line 2"));
    }

    #[test]
    fn a_center_line_that_doubles_back_is_rejected_at_the_point() {
        let mut s = square(5, 10.0);
        // Point 7 goes back to point 5's place: a 180 degree turn at 6.
        s.center_line[7] = s.center_line[5];
        let e = Track::try_from(s).unwrap_err();
        assert!(matches!(e, TrackError::DoublesBack { index: 6, .. }), "{e}");
        assert_eq!(e.field(), "center_line[6]");
    }

    #[test]
    fn a_width_past_the_bends_center_folds_the_edge_and_is_rejected() {
        // A circle of radius 10 m: 9 m to the inside is a track, 11 m is not.
        let circle = |left: f64| TrackSpec {
            center_line: (0..60)
                .map(|i| {
                    let a = std::f64::consts::TAU * i as f64 / 60.0;
                    [10.0 * a.cos(), 10.0 * a.sin()]
                })
                .collect(),
            width: None,
            widths: Some(vec![[left, 1.0]; 60]),
            nodes: Vec::new(),
            ..square(1, 1.0)
        };
        assert!(Track::try_from(circle(9.0)).is_ok());
        // 11 m within a 10 m radius: 63 degrees within the width, under
        // the limit; 25 m: 143 degrees.
        assert!(Track::try_from(circle(11.0)).is_ok());
        let e = Track::try_from(circle(25.0)).unwrap_err();
        assert!(
            matches!(
                e,
                TrackError::EdgeFolds {
                    index: 0,
                    field: "width_left",
                    ..
                }
            ),
            "{e}"
        );
        assert_eq!(e.field(), "widths[0]");
        // The figure-eight, whose center line crosses itself, is a track.
        assert!(Track::from_json_str(include_str!("../tests/data/figure_eight.json")).is_ok());
    }
}
