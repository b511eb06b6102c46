//! Where the nodes of a candidate line sit: the track's own, or placed by
//! curvature and refined until the zero-offset line stays on the track. The
//! limits on node counts that the CLI and the HTTP API check live here too.

use super::CandidateSpace;
use crate::geometry::distance;
use crate::laptime::LapMode;
use crate::track::{Track, TrackEdges};

/// Smallest number of nodes a search takes.
pub const MIN_NODES: usize = 3;

/// Largest number of nodes placed automatically.
pub const MAX_AUTO_NODES: usize = 40;

/// Largest number of nodes (dimensions) a search takes, when asked for: a
/// full-size circuit of 5-6 km needs about 50 for its center line to be a
/// candidate that stays on the track.
pub const MAX_NODES: usize = 60;

/// Points at which the refinement of [`default_nodes`] checks the zero-offset
/// line against the edges. Fixed, not a job's `fine_points`: the nodes are a
/// property of the track and the lap mode, the same for every run on them, so
/// that a stored job resumes on the same candidate space.
const NODE_CHECK_POINTS: usize = 1000;

/// Checks a node count asked for against [`MIN_NODES`] and [`MAX_NODES`],
/// with the message the CLI and the HTTP API give.
pub fn check_node_count(count: usize) -> Result<(), String> {
    if (MIN_NODES..=MAX_NODES).contains(&count) {
        Ok(())
    } else {
        Err(format!(
            "must be between {MIN_NODES} and {MAX_NODES}, got {count}"
        ))
    }
}

/// A default node count from the track's turning: one node per ~0.6 rad of
/// (smoothed) heading change, at least 8 and at most [`MAX_AUTO_NODES`].
pub fn default_node_count(track: &Track) -> usize {
    let kappa = track.curvature(track.length() / 100.0);
    let n = track.center_line.len();
    let turning: f64 = (0..n)
        .map(|i| kappa[i] * distance(track.center_line[i], track.center_line[(i + 1) % n]))
        .sum();
    ((turning / 0.6).ceil() as usize).clamp(8, MAX_AUTO_NODES)
}

/// Places `count` nodes along the center line, denser where the curvature
/// is high (density 1 + kappa / mean kappa per metre), as the paper advises
/// (section IV-A). The nodes avoid point 0 (the start) and end on the last
/// point, like the paper's node lists.
pub fn curvature_nodes(track: &Track, count: usize) -> Vec<usize> {
    let n = track.center_line.len();
    let count = count.clamp(1, n - 1);
    let kappa = track.curvature(track.length() / 100.0);
    let mean_k = kappa.iter().sum::<f64>() / n as f64;
    let density: Vec<f64> = kappa
        .iter()
        .map(|k| 1.0 + if mean_k > 0.0 { k / mean_k } else { 0.0 })
        .collect();
    // Cumulative weight over points 1..n-1 (segment lengths times density).
    let mut cum = vec![0.0; n];
    for i in 1..n {
        let seg = distance(track.center_line[i - 1], track.center_line[i]);
        cum[i] = cum[i - 1] + seg * 0.5 * (density[i - 1] + density[i]);
    }
    let total = cum[n - 1];
    let mut nodes = Vec::with_capacity(count);
    for k in 1..=count {
        let target = total * k as f64 / count as f64;
        let mut idx = cum.partition_point(|&c| c < target).min(n - 1);
        let lowest = nodes.last().map_or(1, |&l: &usize| l + 1);
        let highest = n - 1 - (count - k);
        idx = idx.clamp(lowest, highest);
        nodes.push(idx);
    }
    nodes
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
        return count.map_or_else(|| track.nodes.clone(), |c| curvature_nodes(track, c));
    }
    placed_nodes(&TrackEdges::new(track), count, mode)
}

/// [`default_nodes`] of the track of `edges`, for a caller that has its
/// edges already (they are not built again).
pub fn default_nodes_within(edges: &TrackEdges, count: Option<usize>, mode: LapMode) -> Vec<usize> {
    let track = edges.track();
    if !track.nodes.is_empty() {
        return count.map_or_else(|| track.nodes.clone(), |c| curvature_nodes(track, c));
    }
    placed_nodes(edges, count, mode)
}

/// The nodes [`default_nodes`] places on a track without its own.
fn placed_nodes(edges: &TrackEdges, count: Option<usize>, mode: LapMode) -> Vec<usize> {
    let track = edges.track();
    let cap = count.unwrap_or(MAX_AUTO_NODES);
    let first = count.unwrap_or_else(|| default_node_count(track));
    let mut nodes = curvature_nodes(track, first.min(AUTO_NODES_BEFORE_REFINEMENT));
    while nodes.len() < cap {
        let Ok(space) = CandidateSpace::new(track, &nodes) else {
            break;
        };
        let Ok(line) = space.line(&vec![0.0; nodes.len()], NODE_CHECK_POINTS, mode) else {
            break;
        };
        let path = line.path();
        let c = edges.containment(&path, 0.0);
        if c.inside() {
            break;
        }
        let proj = edges.project(path[c.worst_point]);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placed_nodes_increase_and_cluster_in_corners() {
        let monza = Track::builtin("Monza").unwrap();
        let count = default_node_count(&monza);
        assert!((8..=MAX_AUTO_NODES).contains(&count));
        let nodes = curvature_nodes(&monza, count);
        assert_eq!(nodes.len(), count);
        assert!(nodes.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(*nodes.last().unwrap(), monza.center_line.len() - 1);
        // Nodes sit where curvature is above average more often than uniform spacing would.
        let kappa = monza.curvature(monza.length() / 100.0);
        let mean = kappa.iter().sum::<f64>() / kappa.len() as f64;
        let at_nodes = nodes.iter().map(|&i| kappa[i]).sum::<f64>() / nodes.len() as f64;
        assert!(at_nodes > 1.2 * mean, "{at_nodes} vs {mean}");
    }

    #[test]
    fn default_nodes_are_refined_until_the_center_candidate_stays_on_the_track() {
        // Norisring comes without nodes; curvature placement alone lets the
        // zero-offset spline cut its hairpin.
        let t = Track::builtin("Norisring").unwrap();
        let plain = curvature_nodes(&t, default_node_count(&t).min(AUTO_NODES_BEFORE_REFINEMENT));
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
    fn node_counts_outside_the_limits_are_refused() {
        assert!(check_node_count(MIN_NODES).is_ok() && check_node_count(MAX_NODES).is_ok());
        let e = check_node_count(MAX_NODES + 1).unwrap_err();
        assert!(e.contains("between 3 and 60") && e.contains("61"), "{e}");
        assert!(check_node_count(MIN_NODES - 1).is_err());
    }
}
