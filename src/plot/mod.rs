//! SVG plots of a run, drawn with `plotters`: the track with the racing line
//! coloured by speed, the paper's figure of the lines after 0, 10, 20, 30, 40
//! iterations, the best lap against evaluations, speed and accelerations
//! against distance, and the GG diagram with the friction circle. The HTTP
//! service serves them (`/v1/jobs/{id}/plots/{name}.svg`) and
//! `raceline optimize --plot DIR` writes them.
//!
//! Reference: A. Jain and M. Morari, "Computing the racing line using Bayesian
//! optimization", IEEE CDC 2020, figures 2-4.

mod charts;
mod compare;
mod draw;
mod geometry;
mod gg;
mod kind;
mod track;

pub use charts::{
    braking_points, convergence_bands_svg, convergence_svg, speed_svg, EVALUATION_AXIS,
};
pub use compare::compare_svg;
pub use draw::viridis;
pub use geometry::{IterationLine, NodeMarkerLine, StartMarker, TrackGeometry};
pub use gg::{gg_envelopes, gg_svg, GgEnvelope, GG_ENVELOPE_POINTS};
pub use kind::{PlotError, PlotKind};
pub use track::{iterations_svg, line_svg};
