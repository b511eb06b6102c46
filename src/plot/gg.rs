//! The GG diagram: lateral against longitudinal acceleration at every point
//! of a line, coloured by speed, over the car's envelope at a few speeds
//! ([`Vehicle::gg_envelope`]: downforce widens it, drag shifts it back, the
//! drive, power and brake forces cut it).

use super::draw::{axes, legend, range, render_svg, viridis, Ticks};
use super::kind::{backend, PlotError};
use crate::optimize::RacingLine;
use crate::vehicle::Vehicle;
use plotters::prelude::*;
use serde::Serialize;

/// Steps of an envelope's polygon: [`Vehicle::gg_envelope`] gives two more
/// points than this (both ends of both sides).
pub const GG_ENVELOPE_POINTS: usize = 180;

/// Speeds at which the envelope is drawn.
const ENVELOPE_SPEEDS: usize = 4;

/// The car's envelope at one speed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GgEnvelope {
    /// The speed (m/s).
    pub speed_mps: f64,
    /// The polygon's (lateral, longitudinal) accelerations (m/s^2).
    pub points: Vec<[f64; 2]>,
}

/// The envelopes of `vehicle` at four speeds from the
/// slowest to the fastest of `line` (rounded to 0.1 m/s), and the range
/// of the line's speeds that colours them.
pub fn gg_envelopes(vehicle: &Vehicle, line: &RacingLine) -> (Vec<GgEnvelope>, (f64, f64)) {
    let (lo, hi) = range(line.points.iter().map(|p| p.speed_mps)).unwrap_or((0.0, 1.0));
    let envelopes = (0..ENVELOPE_SPEEDS)
        .map(|k| {
            let v = lo + (hi - lo) * k as f64 / (ENVELOPE_SPEEDS - 1) as f64;
            let v = ((10.0 * v).round() / 10.0).clamp(0.0, vehicle.v_max.unwrap_or(f64::MAX));
            GgEnvelope {
                speed_mps: v,
                points: vehicle.gg_envelope(v, GG_ENVELOPE_POINTS),
            }
        })
        .filter(|e| !e.points.is_empty())
        .collect();
    (envelopes, (lo, hi))
}

/// The viridis colour of `v` in the speed range `(lo, hi)`.
fn speed_colour(v: f64, (lo, hi): (f64, f64)) -> RGBColor {
    let (r, g, b) = viridis((v - lo) / (hi - lo).max(1e-9));
    RGBColor(r, g, b)
}

/// The GG diagram of `line` for `vehicle`, one m/s^2 the same length on
/// both axes: the envelope at a few speeds and the points, both coloured
/// by speed (viridis: dark slow, yellow fast).
pub fn gg_svg(line: &RacingLine, vehicle: &Vehicle, title: &str) -> Result<String, PlotError> {
    if line.points.is_empty() {
        return Err(PlotError("the racing line has no points".into()));
    }
    let (envelopes, speeds) = gg_envelopes(vehicle, line);
    let reach = line
        .points
        .iter()
        .map(|p| p.accel_lat_mps2.abs().max(p.accel_long_mps2.abs()))
        .chain(
            envelopes
                .iter()
                .flat_map(|e| e.points.iter().map(|p| p[0].abs().max(p[1].abs()))),
        )
        .filter(|a| a.is_finite())
        .fold(vehicle.mu * vehicle.g, f64::max)
        * 1.08;
    let side = 640;
    render_svg((side + 10, side + 40), title, |body| {
        let mut chart = axes(
            body,
            -reach..reach,
            -reach..reach,
            (
                "lateral acceleration (m/s², positive: to the left)",
                "longitudinal acceleration (m/s²)",
            ),
            Ticks::Decimal,
        )?;
        for e in &envelopes {
            let colour = speed_colour(e.speed_mps, speeds);
            let pts: Vec<(f64, f64)> = e.points.iter().map(|p| (p[0], p[1])).collect();
            chart
                .draw_series(LineSeries::new(pts, colour.stroke_width(2)))
                .map_err(backend)?
                .label(format!("car's limit at {:.1} m/s", e.speed_mps))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        chart
            .draw_series(line.points.iter().map(|p| {
                Circle::new(
                    (p.accel_lat_mps2, p.accel_long_mps2),
                    2,
                    speed_colour(p.speed_mps, speeds).mix(0.7).filled(),
                )
            }))
            .map_err(backend)?
            .label(format!(
                "points of the line, {:.1} to {:.1} m/s",
                speeds.0, speeds.1
            ))
            .legend(move |(x, y)| {
                Circle::new((x + 10, y), 3, speed_colour(speeds.1, speeds).filled())
            });
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(())
    })
}
