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
///
/// A path is measured against the section of the track it is on: each of
/// its points against the part of the center line near the previous
/// point's (within a few track widths of arc length), never against a part
/// that passes over or under it (a figure-eight's bridge), however near.
#[derive(Clone, Debug)]
pub struct TrackEdges {
    grid: SegmentGrid,
    track: Track,
    /// How far along the center line (m) a point of a path may be from the
    /// previous point's place and still be on the same section.
    section_m: f64,
}

/// The section of the track a path point is measured on: this many track
/// widths of arc length to either side of the previous point's place (plus
/// the longest center line segment and the step between the points).
pub const SECTION_WIDTHS: f64 = 2.0;

impl TrackEdges {
    /// The edges of `track`: its center line offset by the width to either side.
    pub fn new(track: &Track) -> TrackEdges {
        let widest = track
            .width_left
            .iter()
            .chain(&track.width_right)
            .fold(0.0f64, |a, &b| a.max(b));
        let n = track.center_line.len();
        let widest_total = (0..n)
            .map(|i| track.width_left[i] + track.width_right[i])
            .fold(0.0, f64::max);
        let longest = (0..n)
            .map(|i| {
                crate::geometry::distance(track.center_line[i], track.center_line[(i + 1) % n])
            })
            .fold(0.0, f64::max);
        TrackEdges {
            grid: SegmentGrid::new(&track.center_polyline(), 2.0 * widest),
            track: track.clone(),
            section_m: SECTION_WIDTHS * widest_total + longest,
        }
    }

    /// The track whose edges these are.
    pub fn track(&self) -> &Track {
        &self.track
    }

    /// The nearest point of the center line to `p`, as segment, fraction and
    /// lateral offset (positive to the left).
    pub fn project(&self, p: Point) -> Projection {
        self.grid.project(p)
    }

    /// Checks every point of `path` (in race order) against the edges of
    /// its own section with a safety margin (m).
    pub fn containment(&self, path: &[Point], margin: f64) -> Containment {
        let mut result = Containment {
            excursion_m: 0.0,
            min_edge_distance_m: f64::INFINITY,
            worst_point: 0,
        };
        let room = |proj: Projection| {
            let (wl, wr) = self.track.widths_at(proj.segment, proj.fraction);
            (wl - proj.lateral).min(wr + proj.lateral)
        };
        let along = self.grid.project_along(path, self.section_m);
        for (i, (&p, own)) in path.iter().zip(along).enumerate() {
            // A point inside its own section is measured there, never
            // against another level's edges. Outside it, against the
            // nearest part of the track, as before: a line that cuts across
            // onto another part of a flat track counts as inside there
            // (measured: counting it outside changes the paper's `bo` runs
            // on ETHZ, whose candidates do, e.g. EI seed 0 6.9443 s to
            // 6.8841 s).
            let local = room(own);
            let to_edge = if local >= 0.0 {
                local
            } else {
                room(self.grid.project(p))
            };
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
    fn the_grid_projection_is_the_full_search_on_every_built_in_track() {
        // Points on, beside and far off each track (up to 40 widths out and
        // past its bounding box), against the search over every segment:
        // the same segment, fraction and lateral distance, bit for bit.
        for t in Track::builtins() {
            let edges = TrackEdges::new(&t);
            let line = t.center_polyline();
            let n = t.center_line.len();
            let mut far = 0;
            for i in 0..n {
                let (a, b) = (t.center_line[i], t.center_line[(i + 1) % n]);
                let len = crate::geometry::distance(a, b);
                let normal = [-(b[1] - a[1]) / len, (b[0] - a[0]) / len];
                let width = t.width_left[i] + t.width_right[i];
                for (k, s) in [0.0, 0.4, -0.6, 1.5, -3.0, 7.0, -15.0, 40.0]
                    .into_iter()
                    .enumerate()
                {
                    // Between the points, at a fraction that varies.
                    let f = (i * 7 + k * 3) % 10;
                    let f = f as f64 / 10.0;
                    let p = [
                        a[0] + f * (b[0] - a[0]) + s * width * normal[0],
                        a[1] + f * (b[1] - a[1]) + s * width * normal[1],
                    ];
                    let want = line.project_closed(p);
                    let got = edges.project(p);
                    assert_eq!(got, want, "{} point {i} at {s} widths", t.name);
                    assert_eq!(got.lateral.to_bits(), want.lateral.to_bits());
                    if want.lateral.abs() > 4.0 * width {
                        far += 1;
                    }
                }
            }
            assert!(far > n, "{}: only {far} points far off the track", t.name);
        }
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
