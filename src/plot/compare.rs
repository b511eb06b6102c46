//! Two lines compared: the cumulative time delta along the center line with
//! the sector boundaries and times (top), and both speed traces (bottom).

use super::draw::{axes, legend, padded, range, render_svg, Ticks};
use super::kind::{backend, PlotError};
use crate::compare::LineComparison;
use plotters::prelude::*;

const WIDTH: u32 = 900;
const PANEL: u32 = 420;
const A_COLOUR: RGBColor = RGBColor(31, 119, 180);
const B_COLOUR: RGBColor = RGBColor(214, 39, 40);

/// The delta and speed traces of `c`; `names` label lines a and b.
pub fn compare_svg(
    c: &LineComparison,
    names: (&str, &str),
    title: &str,
) -> Result<String, PlotError> {
    let xy = |ys: &[f64]| -> Vec<(f64, f64)> {
        c.distance_m
            .iter()
            .copied()
            .zip(ys.iter().copied())
            .collect()
    };
    let x = 0.0..c.track_length_m.max(1e-9);
    render_svg((WIDTH, 2 * PANEL), title, |body| {
        let (top, bottom) = body.split_vertically(PANEL - 20);
        let dr = padded(
            range(c.delta_s.iter().copied().chain([0.0])).unwrap_or((0.0, 1.0)),
            0.08,
        );
        let mut chart = axes(
            &top,
            x.clone(),
            dr.clone(),
            (
                "distance along the center line (m)",
                "delta (s), positive: b slower",
            ),
            Ticks::Decimal,
        )?;
        chart
            .draw_series(LineSeries::new(
                vec![(x.start, 0.0), (x.end, 0.0)],
                BLACK.mix(0.4),
            ))
            .map_err(backend)?;
        for s in &c.sectors[1..] {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(s.from_m, dr.start), (s.from_m, dr.end)],
                    5,
                    4,
                    RGBColor(120, 120, 120).into(),
                ))
                .map_err(backend)?;
        }
        chart
            .draw_series(c.sectors.iter().enumerate().map(|(k, s)| {
                Text::new(
                    format!("S{}: {:+.3} s", k + 1, s.delta_s),
                    (
                        s.from_m + 0.02 * (x.end - x.start),
                        dr.end - 0.06 * (dr.end - dr.start),
                    ),
                    ("sans-serif", 14),
                )
            }))
            .map_err(backend)?;
        chart
            .draw_series(LineSeries::new(xy(&c.delta_s), BLACK.stroke_width(2)))
            .map_err(backend)?
            .label(format!(
                "{} minus {}: {:+.3} s at the end",
                names.1,
                names.0,
                c.lap_time_b_s - c.lap_time_a_s
            ))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
        let vr = padded(
            range(c.speed_a_mps.iter().chain(&c.speed_b_mps).copied()).unwrap_or((0.0, 1.0)),
            0.05,
        );
        let mut chart = axes(
            &bottom,
            x,
            vr,
            ("distance along the center line (m)", "speed (m/s)"),
            Ticks::Decimal,
        )?;
        for (ys, colour, name, lap) in [
            (&c.speed_a_mps, A_COLOUR, names.0, c.lap_time_a_s),
            (&c.speed_b_mps, B_COLOUR, names.1, c.lap_time_b_s),
        ] {
            chart
                .draw_series(LineSeries::new(xy(ys), colour.stroke_width(2)))
                .map_err(backend)?
                .label(format!("{name}: {lap:.3} s"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        Ok(())
    })
}
