//! Candidate racing lines: lateral offsets w at the nodes -> waypoints ->
//! cubic spline -> path re-sampled at N points (the paper, section IV-A).

use crate::geometry::{distance, Point, Spline2, SplinePoint};
use crate::laptime::LapMode;
use crate::track::Track;

mod nodes;

pub use nodes::{
    check_node_count, curvature_nodes, default_node_count, default_nodes, default_nodes_within,
    MAX_AUTO_NODES, MAX_NODES, MIN_NODES,
};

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_normals_match_the_papers_files() {
        // The normals the paper's ETHZ track file stores (`node_left_normals`)
        // for its first and second node.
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
}
