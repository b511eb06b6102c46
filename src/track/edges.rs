//! The edges of a track and how far a path stays inside them.

use super::Track;
use crate::geometry::{Point, Projection, SegmentGrid};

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

    /// The nearest point of the center line to `p`, as segment, fraction and
    /// lateral offset (positive to the left).
    pub fn project(&self, p: Point) -> Projection {
        self.grid.project(p)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::candidate::CandidateSpace;
    use crate::laptime::LapMode;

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
