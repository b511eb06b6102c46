//! Which plots a run has, and the error of drawing one.

use super::{convergence_svg, gg_svg, iterations_svg, line_svg, speed_svg, TrackGeometry};
use crate::optimize::OptimizeResult;
use crate::track::Track;
use crate::vehicle::Vehicle;

/// A plot could not be drawn (the backend failed or the data is empty).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("plot: {0}")]
pub struct PlotError(pub String);

/// A drawing backend's error as a [`PlotError`].
pub(super) fn backend(e: impl std::fmt::Display) -> PlotError {
    PlotError(e.to_string())
}

/// The plots of one run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlotKind {
    /// The track with the racing line coloured by speed.
    Line,
    /// The best lines after 0, 10, 20, 30, 40 iterations with their nodes.
    Iterations,
    /// Every evaluation's lap time and the best so far.
    Convergence,
    /// Speed and accelerations against distance.
    Speed,
    /// Lateral against longitudinal acceleration, with the friction circle.
    Gg,
}

impl PlotKind {
    /// Every plot, in the order a report shows them.
    pub const ALL: [PlotKind; 5] = [
        PlotKind::Line,
        PlotKind::Iterations,
        PlotKind::Convergence,
        PlotKind::Speed,
        PlotKind::Gg,
    ];

    /// The plot's name in URLs and file names (`line`, `iterations`, ...).
    pub fn name(self) -> &'static str {
        match self {
            PlotKind::Line => "line",
            PlotKind::Iterations => "iterations",
            PlotKind::Convergence => "convergence",
            PlotKind::Speed => "speed",
            PlotKind::Gg => "gg",
        }
    }

    /// The plot of a name, as [`PlotKind::name`] gives it.
    pub fn parse(name: &str) -> Option<PlotKind> {
        PlotKind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Whether this plot shows something of `result`: the iterations plot
    /// only of a run of the paper's search on nodes that recorded its best
    /// line after some iterations (an offset-line method moves B-spline
    /// control values, which have no node markers).
    pub fn applies_to(self, result: &OptimizeResult) -> bool {
        self != PlotKind::Iterations
            || !(result.options.uses_offset_lines()
                || result.nodes.is_empty()
                || result.node_markers.is_empty())
    }

    /// Draws this plot of `result` on `track` for `vehicle`.
    pub fn render(
        self,
        track: &Track,
        vehicle: &Vehicle,
        result: &OptimizeResult,
    ) -> Result<String, PlotError> {
        let method = serde_json::to_value(result.options.method)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        let title = format!(
            "{}: {:.3} s at {} points, {method}",
            track.name,
            result.lap_time_fine_s,
            result.raceline.points.len()
        );
        match self {
            PlotKind::Line | PlotKind::Iterations => {
                let g = TrackGeometry::of_result(track, result);
                if self == PlotKind::Line {
                    line_svg(&g, &result.raceline, &title)
                } else {
                    iterations_svg(&g, &title)
                }
            }
            PlotKind::Convergence => {
                // Only the paper's search starts with random lines.
                let o = &result.options;
                let initial =
                    (!o.uses_offset_lines() || o.searches_then_descends()).then_some(o.initial);
                convergence_svg(&result.history, initial, &title)
            }
            PlotKind::Speed => speed_svg(&result.raceline, &title),
            PlotKind::Gg => gg_svg(&result.raceline, vehicle, &title),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_names_round_trip() {
        for k in PlotKind::ALL {
            assert_eq!(PlotKind::parse(k.name()), Some(k));
        }
        assert_eq!(PlotKind::parse("nope"), None);
    }
}
