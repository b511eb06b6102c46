//! What a picture of a job needs besides its racing line: the track's edges,
//! the node markers (where each node may move) and the candidate lines after
//! 0, 10, 20, 30, 40 iterations (the paper's figure), so that clients never
//! recompute them from the center line and widths.

use crate::candidate::{default_nodes, CandidateSpace};
use crate::geometry::Point;
use crate::optimize::{OptimizeOptions, OptimizeResult};
use crate::track::Track;
use serde::Serialize;

/// The drawable geometry of a track and, where a run has been made, of the
/// candidate lines of its search.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrackGeometry {
    /// The track's name.
    pub track: String,
    /// Center line points in race order (m); the loop closes implicitly.
    pub center_line: Vec<Point>,
    /// The left edge, one point per center line point (m).
    pub left_edge: Vec<Point>,
    /// The right edge, one point per center line point (m).
    pub right_edge: Vec<Point>,
    /// Where the lap starts and which way it goes.
    pub start: StartMarker,
    /// The nodes whose lateral offsets the paper's search moves; empty for
    /// the offset-line methods, whose control values have no fixed place.
    pub nodes: Vec<NodeMarkerLine>,
    /// The best candidate line after 0, 10, 20, 30, 40 iterations (those
    /// the run reached); empty for the offset-line methods.
    pub iterations: Vec<IterationLine>,
}

/// The start of the lap: the first center line point and the direction of
/// travel there.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StartMarker {
    /// Position x (m).
    pub x_m: f64,
    /// Position y (m).
    pub y_m: f64,
    /// Heading of the center line at the start, atan2(dy, dx) (rad).
    pub heading_rad: f64,
}

/// One node: the segment across the track along which it moves.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NodeMarkerLine {
    /// Center line index of the node.
    pub index: usize,
    /// The node's center line point (m).
    pub center: Point,
    /// The end of its range to the left: offset at the upper bound (m).
    pub left: Point,
    /// The end of its range to the right: offset at the lower bound (m).
    pub right: Point,
}

/// The best candidate of a run after some iterations.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IterationLine {
    /// Iterations after the initial ones.
    pub after: usize,
    /// Evaluations made by then, the initial ones included.
    pub evaluations: usize,
    /// Its lap time (s), at the run's `points`.
    pub lap_time_s: f64,
    /// Its node offsets (m).
    pub w: Vec<f64>,
    /// Where the line crosses each node's marker (m).
    pub node_points: Vec<Point>,
    /// The line at the run's `points` (m).
    pub line: Vec<Point>,
}

impl TrackGeometry {
    /// The edges of `track`: the center line moved by the widths along its
    /// left normal at every point.
    pub fn of_track(track: &Track) -> TrackGeometry {
        let center = track.center_polyline();
        // The length once: `Track::length` sums the whole center line, and
        // once per point made the edges cost O(n²) in its points.
        let eps = 1e-3 * track.length().max(1e-9);
        let normals: Vec<Point> = center
            .arc_lengths()
            .iter()
            .map(|&theta| center.left_normal(theta, eps))
            .collect();
        let moved = |i: usize, d: f64| {
            let (p, n) = (track.center_line[i], normals[i]);
            [p[0] + d * n[0], p[1] + d * n[1]]
        };
        let k = track.center_line.len();
        let (p0, p1) = (track.center_line[0], track.center_line[1 % k]);
        TrackGeometry {
            track: track.name.clone(),
            center_line: track.center_line.clone(),
            left_edge: (0..k).map(|i| moved(i, track.width_left[i])).collect(),
            right_edge: (0..k).map(|i| moved(i, -track.width_right[i])).collect(),
            start: StartMarker {
                x_m: p0[0],
                y_m: p0[1],
                heading_rad: (p1[1] - p0[1]).atan2(p1[0] - p0[0]),
            },
            nodes: Vec::new(),
            iterations: Vec::new(),
        }
    }

    /// The edges and the node markers of the paper's search on `nodes`
    /// (center line indices; none for the offset-line methods).
    pub fn with_nodes(track: &Track, nodes: &[usize]) -> TrackGeometry {
        let mut g = TrackGeometry::of_track(track);
        if let Ok(space) = CandidateSpace::new(track, nodes) {
            g.nodes = (0..space.dim())
                .map(|i| NodeMarkerLine {
                    index: space.nodes()[i],
                    center: node_at(track, &space, i, 0.0),
                    left: node_at(track, &space, i, space.upper()[i]),
                    right: node_at(track, &space, i, space.lower()[i]),
                })
                .collect();
        }
        g
    }

    /// The geometry of a job before it has a result: the edges, and the
    /// nodes the paper's search will move (as [`crate::optimize::Evaluator`]
    /// places them).
    pub fn of_job(track: &Track, options: &OptimizeOptions) -> TrackGeometry {
        if options.uses_offset_lines() {
            return TrackGeometry::of_track(track);
        }
        TrackGeometry::with_nodes(
            track,
            &default_nodes(track, options.nodes, options.lap_mode()),
        )
    }

    /// The edges, and for a run of the paper's search its node markers and
    /// the best lines after 0, 10, 20, 30, 40 iterations
    /// (`result.node_markers`).
    pub fn of_result(track: &Track, result: &OptimizeResult) -> TrackGeometry {
        if result.options.uses_offset_lines() || result.nodes.is_empty() {
            return TrackGeometry::of_track(track);
        }
        let mut g = TrackGeometry::with_nodes(track, &result.nodes);
        let Ok(space) = CandidateSpace::new(track, &result.nodes) else {
            return g;
        };
        let lap = result.options.lap_mode();
        g.iterations = result
            .node_markers
            .iter()
            .filter_map(|m| {
                let line = space.line(&m.w, result.options.points, lap).ok()?;
                Some(IterationLine {
                    after: m.after,
                    evaluations: result.options.initial + m.after,
                    lap_time_s: m.lap_time_s,
                    w: m.w.clone(),
                    node_points: (0..m.w.len())
                        .map(|i| node_at(track, &space, i, m.w[i]))
                        .collect(),
                    line: line.path(),
                })
            })
            .collect();
        g
    }
}

/// Node `i` moved by `offset` (m) along its left normal; a node sits on its
/// center line point (`Polyline::at` of its arc length).
fn node_at(track: &Track, space: &CandidateSpace, i: usize, offset: f64) -> Point {
    let (p, n) = (track.center_line[space.nodes()[i]], space.normals()[i]);
    [p[0] + offset * n[0], p[1] + offset * n[1]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_lie_at_the_widths_from_the_center_line() {
        let track = Track::builtin("UCB").expect("UCB");
        let g = TrackGeometry::of_track(&track);
        assert_eq!(g.left_edge.len(), track.center_line.len());
        for i in 0..track.center_line.len() {
            let c = track.center_line[i];
            let dl = (g.left_edge[i][0] - c[0]).hypot(g.left_edge[i][1] - c[1]);
            let dr = (g.right_edge[i][0] - c[0]).hypot(g.right_edge[i][1] - c[1]);
            assert!((dl - track.width_left[i]).abs() < 1e-9);
            assert!((dr - track.width_right[i]).abs() < 1e-9);
        }
    }
}
