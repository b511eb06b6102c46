//! Candidate racing lines: lateral offsets w at the nodes -> waypoints ->
//! cubic spline -> path re-sampled at N points (PAPER.md, "Parameterisation";
//! the paper, section IV-A).

use crate::geometry::{distance, Point, SegmentGrid, Spline2, SplinePoint};
use crate::laptime::{LapMode, SpeedProfile};
use crate::track::{Track, MAX_AUTO_NODES};
use crate::vehicle::Vehicle;

/// Default number of re-sampled path points (the paper's 100).
pub const DEFAULT_POINTS: usize = 100;

/// What is wrong with a set of offsets or the line built from them.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CandidateError {
    /// Not one offset per node.
    #[error("expected {expected} offsets (one per node), got {got}")]
    Count {
        /// Number of nodes.
        expected: usize,
        /// Offsets given.
        got: usize,
    },
    /// An offset is NaN or infinite.
    #[error("offset {index} is not a finite number")]
    NonFinite {
        /// Node position.
        index: usize,
    },
    /// An offset outside the node's bounds.
    #[error("offset {index} = {value} m is outside its bounds [{lower}, {upper}] m")]
    OutOfBounds {
        /// Node position.
        index: usize,
        /// Offset given (m).
        value: f64,
        /// Lower bound (m).
        lower: f64,
        /// Upper bound (m).
        upper: f64,
    },
    /// Two consecutive waypoints coincide, so no spline passes through them.
    #[error("waypoints {index} and {next} coincide")]
    CoincidentWaypoints {
        /// First waypoint.
        index: usize,
        /// The next one.
        next: usize,
    },
    /// No nodes, or nodes that are not valid indices.
    #[error("invalid nodes: {0}")]
    Nodes(String),
    /// Too few re-sampled points.
    #[error("at least 4 path points are needed, got {0}")]
    Points(usize),
}

/// The space of candidate lines of one track: node positions, their normals
/// and the offset bounds.
#[derive(Clone, Debug)]
pub struct CandidateSpace {
    nodes: Vec<usize>,
    node_points: Vec<Point>,
    normals: Vec<Point>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    start: Point,
    finish: Point,
}

/// One candidate line: the spline through its waypoints and the re-sampled path.
#[derive(Clone, Debug)]
pub struct CandidateLine {
    /// The spline through the waypoints.
    pub spline: Spline2,
    /// The waypoints the spline passes through.
    pub waypoints: Vec<Point>,
    /// The re-sampled points, with derivatives.
    pub samples: Vec<SplinePoint>,
    /// Standing start (open path) or flying lap (closed loop).
    pub mode: LapMode,
}

impl CandidateLine {
    /// The re-sampled path points (m).
    pub fn path(&self) -> Vec<Point> {
        self.samples.iter().map(|p| p.pos).collect()
    }
}

impl CandidateSpace {
    /// The candidate space of `track` with the given node indices.
    pub fn new(track: &Track, nodes: &[usize]) -> Result<CandidateSpace, CandidateError> {
        let k = track.center_line.len();
        if nodes.is_empty() {
            return Err(CandidateError::Nodes("no nodes".into()));
        }
        if let Some(w) = nodes.windows(2).find(|w| w[1] <= w[0]) {
            return Err(CandidateError::Nodes(format!(
                "{} does not come after {}",
                w[1], w[0]
            )));
        }
        if let Some(&bad) = nodes.iter().find(|&&i| i >= k) {
            return Err(CandidateError::Nodes(format!(
                "{bad} is not a center line index (0..{k})"
            )));
        }
        let center = track.center_polyline();
        let theta = center.arc_lengths();
        let eps = track.length() / 5.0 / nodes.len() as f64;
        let node_points: Vec<Point> = nodes.iter().map(|&i| center.at(theta[i])).collect();
        let normals: Vec<Point> = nodes
            .iter()
            .map(|&i| center.left_normal(theta[i], eps))
            .collect();
        let lower = nodes
            .iter()
            .map(|&i| -track.scale * track.width_right[i])
            .collect();
        let upper = nodes
            .iter()
            .map(|&i| track.scale * track.width_left[i])
            .collect();
        Ok(CandidateSpace {
            nodes: nodes.to_vec(),
            node_points,
            normals,
            lower,
            upper,
            start: track.center_line[0],
            finish: track.center_line[nodes[0]],
        })
    }

    /// The candidate space of a track with its default nodes (see [`default_nodes`]).
    pub fn for_track(track: &Track) -> Result<CandidateSpace, CandidateError> {
        CandidateSpace::new(track, &default_nodes(track, None, LapMode::Standing))
    }

    /// Number of nodes, the dimension of w.
    pub fn dim(&self) -> usize {
        self.nodes.len()
    }

    /// The node indices.
    pub fn nodes(&self) -> &[usize] {
        &self.nodes
    }

    /// Unit left normals at the nodes.
    pub fn normals(&self) -> &[Point] {
        &self.normals
    }

    /// Lower bounds of the offsets (m, negative: to the right).
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper bounds of the offsets (m, positive: to the left).
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Checks that w has one finite in-bounds offset per node.
    pub fn check(&self, w: &[f64]) -> Result<(), CandidateError> {
        if w.len() != self.dim() {
            return Err(CandidateError::Count {
                expected: self.dim(),
                got: w.len(),
            });
        }
        for (index, &value) in w.iter().enumerate() {
            if !value.is_finite() {
                return Err(CandidateError::NonFinite { index });
            }
            let (lower, upper) = (self.lower[index], self.upper[index]);
            // A relative slack of 1e-12 keeps bounds that went through a unit-box
            // round trip inside.
            let slack = 1e-12 * (upper - lower);
            if value < lower - slack || value > upper + slack {
                return Err(CandidateError::OutOfBounds {
                    index,
                    value,
                    lower,
                    upper,
                });
            }
        }
        Ok(())
    }

    /// The waypoints of the candidate: for a standing start the start point,
    /// the moved nodes and the first node's center point (the paper's
    /// construction); for a flying lap the moved nodes alone.
    pub fn waypoints(&self, w: &[f64], mode: LapMode) -> Result<Vec<Point>, CandidateError> {
        self.check(w)?;
        let moved = self
            .node_points
            .iter()
            .zip(&self.normals)
            .zip(w)
            .map(|((p, n), wi)| [p[0] + wi * n[0], p[1] + wi * n[1]]);
        let pts: Vec<Point> = match mode {
            LapMode::Standing => std::iter::once(self.start)
                .chain(moved)
                .chain(std::iter::once(self.finish))
                .collect(),
            LapMode::Flying => moved.collect(),
        };
        let m = pts.len();
        let pairs = match mode {
            LapMode::Standing => m - 1,
            LapMode::Flying => m,
        };
        for index in 0..pairs {
            let next = (index + 1) % m;
            if distance(pts[index], pts[next]) <= 1e-9 {
                return Err(CandidateError::CoincidentWaypoints { index, next });
            }
        }
        if mode == LapMode::Flying && m < 3 {
            return Err(CandidateError::Nodes(
                "a flying lap needs at least 3 nodes".into(),
            ));
        }
        Ok(pts)
    }

    /// The candidate line for offsets w, re-sampled at `points` points.
    pub fn line(
        &self,
        w: &[f64],
        points: usize,
        mode: LapMode,
    ) -> Result<CandidateLine, CandidateError> {
        if points < 4 {
            return Err(CandidateError::Points(points));
        }
        let waypoints = self.waypoints(w, mode)?;
        let (spline, samples) = match mode {
            LapMode::Standing => {
                let sp = Spline2::natural(&waypoints);
                let samples = sp.resample_open(points);
                (sp, samples)
            }
            LapMode::Flying => {
                let sp = Spline2::periodic(&waypoints);
                let samples = sp.resample_closed(points);
                (sp, samples)
            }
        };
        Ok(CandidateLine {
            spline,
            waypoints,
            samples,
            mode,
        })
    }

    /// The same line re-sampled at a different number of points.
    pub fn resample(line: &CandidateLine, points: usize) -> CandidateLine {
        let samples = match line.mode {
            LapMode::Standing => line.spline.resample_open(points),
            LapMode::Flying => line.spline.resample_closed(points),
        };
        CandidateLine {
            samples,
            ..line.clone()
        }
    }
}

/// Curvature-placed nodes before [`default_nodes`] refines them.
const AUTO_NODES_BEFORE_REFINEMENT: usize = 25;

/// The nodes of a track. A track with nodes of its own: those, or `count`
/// placed by curvature when a count is asked for. A track without (the real
/// circuits): placed by curvature (at most 25), then refined while the
/// zero-offset line of `mode` leaves the track, by a node at the center point
/// nearest to its worst point; without a count up to [`MAX_AUTO_NODES`], with
/// one until exactly `count` nodes (the longest gaps are split once the line
/// stays on the track). On a full-size circuit the curvature rule alone puts
/// too few nodes in the chicanes for the spline to follow them.
pub fn default_nodes(track: &Track, count: Option<usize>, mode: LapMode) -> Vec<usize> {
    if !track.nodes.is_empty() {
        return count.map_or_else(|| track.nodes.clone(), |c| track.place_nodes(c));
    }
    let cap = count.unwrap_or(MAX_AUTO_NODES);
    let first = count.unwrap_or_else(|| track.default_node_count());
    let mut nodes = track.place_nodes(first.min(AUTO_NODES_BEFORE_REFINEMENT));
    let edges = TrackEdges::new(track);
    while nodes.len() < cap {
        let Ok(space) = CandidateSpace::new(track, &nodes) else {
            break;
        };
        let Ok(line) = space.line(&vec![0.0; nodes.len()], 1000, mode) else {
            break;
        };
        let path = line.path();
        let c = edges.containment(&path, 0.0);
        if c.inside() {
            break;
        }
        let proj = edges.grid.project(path[c.worst_point]);
        let k = track.center_line.len();
        let idx = if proj.fraction > 0.5 {
            (proj.segment + 1) % k
        } else {
            proj.segment
        };
        match nodes.binary_search(&idx) {
            Err(pos) if idx > 0 => nodes.insert(pos, idx),
            // The worst point sits at a node (or the start): split the longer
            // interval next to it instead.
            found => {
                let pos = found.unwrap_or(0);
                let before = if pos == 0 {
                    (0, nodes[0])
                } else {
                    (nodes[pos - 1], nodes[pos])
                };
                let after = if pos + 1 < nodes.len() {
                    (nodes[pos], nodes[pos + 1])
                } else {
                    before
                };
                let (a, b) = if after.1 - after.0 > before.1 - before.0 {
                    after
                } else {
                    before
                };
                let mid = (a + b) / 2;
                match nodes.binary_search(&mid) {
                    Err(p) if mid > 0 => nodes.insert(p, mid),
                    _ => break,
                }
            }
        }
    }
    if let Some(c) = count {
        fill_to(&mut nodes, c.min(track.center_line.len() - 1));
    }
    nodes
}

/// Splits the longest gaps between nodes (in center-line points) until there
/// are `count`.
fn fill_to(nodes: &mut Vec<usize>, count: usize) {
    while nodes.len() < count {
        let mut widest = (0, 0usize);
        let mut prev = 0;
        for (k, &n) in nodes.iter().enumerate() {
            if n - prev > widest.1 {
                widest = (k, n - prev);
            }
            prev = n;
        }
        if widest.1 < 2 {
            break;
        }
        let k = widest.0;
        let before = if k == 0 { 0 } else { nodes[k - 1] };
        nodes.insert(k, before + widest.1 / 2);
    }
}

/// How far a path stays inside a track's edges.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Containment {
    /// Largest distance (m) by which a point passes the edge less the margin;
    /// 0 when every point is inside.
    pub excursion_m: f64,
    /// Smallest distance (m) from a point to either edge (negative: outside).
    pub min_edge_distance_m: f64,
    /// Index of the point closest to (or furthest past) an edge.
    pub worst_point: usize,
}

impl Containment {
    /// Whether every point is inside the edges less the margin.
    pub fn inside(&self) -> bool {
        self.excursion_m <= 0.0
    }
}

/// The edges of a track, indexed for fast containment checks of many paths.
#[derive(Clone, Debug)]
pub struct TrackEdges {
    grid: SegmentGrid,
    track: Track,
}

impl TrackEdges {
    /// The edges of `track`: its center line offset by the width to either side.
    pub fn new(track: &Track) -> TrackEdges {
        let widest = track
            .width_left
            .iter()
            .chain(&track.width_right)
            .fold(0.0f64, |a, &b| a.max(b));
        TrackEdges {
            grid: SegmentGrid::new(&track.center_polyline(), 2.0 * widest),
            track: track.clone(),
        }
    }

    /// Checks every point of `path` against the edges with a safety margin (m).
    pub fn containment(&self, path: &[Point], margin: f64) -> Containment {
        let mut result = Containment {
            excursion_m: 0.0,
            min_edge_distance_m: f64::INFINITY,
            worst_point: 0,
        };
        for (i, &p) in path.iter().enumerate() {
            let proj = self.grid.project(p);
            let (wl, wr) = self.track.widths_at(proj.segment, proj.fraction);
            let to_edge = (wl - proj.lateral).min(wr + proj.lateral);
            if to_edge < result.min_edge_distance_m {
                result.min_edge_distance_m = to_edge;
                result.worst_point = i;
            }
            result.excursion_m = result.excursion_m.max(margin - to_edge);
        }
        result
    }
}

/// Checks every point of `path` against the edges of `track` with a safety
/// margin (m); for many paths on one track, build [`TrackEdges`] once.
pub fn containment(track: &Track, path: &[Point], margin: f64) -> Containment {
    TrackEdges::new(track).containment(path, margin)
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

impl<'a> LaptimeReport<'a> {
    /// The report of `profile` on `path`.
    pub fn new(
        profile: &'a SpeedProfile,
        path: &[Point],
        track: Option<&'a Track>,
        vehicle: &'a Vehicle,
        w: Option<&'a [f64]>,
    ) -> LaptimeReport<'a> {
        LaptimeReport {
            profile,
            track: track.map(|t| t.name.as_str()),
            vehicle,
            w,
            x_m: path.iter().map(|p| p[0]).collect(),
            y_m: path.iter().map(|p| p[1]).collect(),
            containment: track.map(|t| containment(t, path, 0.0)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_normals_match_the_papers_files() {
        // shared/tracks/paper/ETHZ.json: node_left_normals of the first and second node.
        let t = Track::builtin("ETHZ").unwrap();
        let cs = CandidateSpace::for_track(&t).unwrap();
        let n0 = cs.normals()[0];
        assert!(
            (n0[0] - 0.7071106369010375).abs() < 1e-9 && (n0[1] - 0.707102925451033).abs() < 1e-9
        );
        let n1 = cs.normals()[1];
        assert!(
            (n1[0] + 0.5878049480680889).abs() < 1e-9 && (n1[1] - 0.8090026841900286).abs() < 1e-9
        );
        // Bounds are +-scale * width / 2 = 0.17575 m.
        assert!((cs.upper()[3] - 0.17575).abs() < 1e-12 && (cs.lower()[3] + 0.17575).abs() < 1e-12);
    }

    #[test]
    fn default_nodes_are_refined_until_the_center_candidate_stays_on_the_track() {
        // Norisring comes without nodes; curvature placement alone lets the
        // zero-offset spline cut its hairpin.
        let t = Track::builtin("Norisring").unwrap();
        let plain = t.place_nodes(t.default_node_count().min(AUTO_NODES_BEFORE_REFINEMENT));
        let edges = TrackEdges::new(&t);
        let line = |nodes: &[usize]| {
            let cs = CandidateSpace::new(&t, nodes).unwrap();
            cs.line(&vec![0.0; nodes.len()], 1000, LapMode::Standing)
                .unwrap()
                .path()
        };
        assert!(!edges.containment(&line(&plain), 0.0).inside());
        let refined = default_nodes(&t, None, LapMode::Standing);
        assert!(refined.len() > plain.len() && refined.len() <= MAX_AUTO_NODES);
        assert!(refined.windows(2).all(|w| w[0] < w[1]));
        assert!(edges.containment(&line(&refined), 0.0).inside());
        // Tracks with their own nodes, and an explicit count, are left alone.
        let ethz = Track::builtin("ETHZ").unwrap();
        assert_eq!(default_nodes(&ethz, None, LapMode::Standing), ethz.nodes);
        assert_eq!(default_nodes(&t, Some(12), LapMode::Standing).len(), 12);
        // A count asked for is met exactly, also past the refinement's needs.
        for c in [30, 45] {
            let nodes = default_nodes(&t, Some(c), LapMode::Standing);
            assert_eq!(nodes.len(), c);
            assert!(nodes.windows(2).all(|w| w[0] < w[1]) && nodes[0] > 0);
        }
    }

    #[test]
    fn offsets_are_checked_not_clipped() {
        let t = Track::builtin("UCB").unwrap();
        let cs = CandidateSpace::for_track(&t).unwrap();
        let mut w = vec![0.0; cs.dim()];
        w[4] = 0.39;
        assert!(matches!(
            cs.line(&w, 100, LapMode::Standing),
            Err(CandidateError::OutOfBounds { index: 4, .. })
        ));
        assert!(matches!(
            cs.line(&w[..3], 100, LapMode::Standing),
            Err(CandidateError::Count {
                expected: 12,
                got: 3
            })
        ));
        w[4] = f64::NAN;
        assert_eq!(cs.check(&w), Err(CandidateError::NonFinite { index: 4 }));
    }

    #[test]
    fn flying_candidate_is_a_closed_loop_through_the_nodes() {
        let t = Track::builtin("ETHZ").unwrap();
        let cs = CandidateSpace::for_track(&t).unwrap();
        let line = cs.line(&vec![0.0; cs.dim()], 200, LapMode::Flying).unwrap();
        assert_eq!(line.waypoints.len(), 21);
        let first = line.spline.eval(0.0).pos;
        let last = line.spline.eval(line.spline.length()).pos;
        assert!(distance(first, last) < 1e-9);
        assert!(distance(first, t.center_line[t.nodes[0]]) < 1e-12);
    }

    #[test]
    fn a_line_cutting_a_corner_is_flagged_with_its_excursion() {
        // A square track with a narrow lane: straight lines between far nodes cut corners.
        let mut pts = Vec::new();
        for k in 0..40 {
            pts.push([k as f64, 0.0]);
        }
        for k in 0..40 {
            pts.push([40.0, k as f64]);
        }
        for k in 0..40 {
            pts.push([40.0 - k as f64, 40.0]);
        }
        for k in 0..40 {
            pts.push([0.0, 40.0 - k as f64]);
        }
        let spec = format!(
            r#"{{"name":"sq","center_line":{},"width":2.0,"nodes":[20,60,100,140,159]}}"#,
            serde_json::to_string(&pts).unwrap()
        );
        let t = Track::from_json_str(&spec).unwrap();
        let cs = CandidateSpace::for_track(&t).unwrap();
        let line = cs
            .line(&vec![0.0; cs.dim()], 100, LapMode::Standing)
            .unwrap();
        let c = containment(&t, &line.path(), 0.0);
        assert!(!c.inside());
        assert!(c.excursion_m > 1.0, "{c:?}");
        // The center line itself is inside with 1 m to either edge.
        let c0 = containment(&t, &t.center_line, 0.0);
        assert!(c0.inside());
        assert!((c0.min_edge_distance_m - 1.0).abs() < 1e-9);
        // A margin larger than the half width puts even the center line outside.
        let c1 = containment(&t, &t.center_line, 1.2);
        assert!((c1.excursion_m - 0.2).abs() < 1e-9);
    }
}
