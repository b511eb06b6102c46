//! Drawing pieces the plots share: the SVG canvas, axes, legend, colour map
//! and axis ranges.

use super::kind::{backend, PlotError};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;

/// The viridis colour map at `f` in [0, 1] (dark blue: slow, yellow: fast).
pub fn viridis(f: f64) -> (u8, u8, u8) {
    const STOPS: [(f64, f64, f64); 6] = [
        (68.0, 1.0, 84.0),
        (65.0, 68.0, 135.0),
        (42.0, 120.0, 142.0),
        (34.0, 168.0, 132.0),
        (122.0, 209.0, 81.0),
        (253.0, 231.0, 37.0),
    ];
    let f = if f.is_finite() {
        f.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = f * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let t = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: f64, q: f64| (p + t * (q - p)).round() as u8;
    (mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// An SVG document of `size` (px) with `title` on top and what `draw`
/// draws below it.
pub(super) fn render_svg(
    size: (u32, u32),
    title: &str,
    draw: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), PlotError>,
) -> Result<String, PlotError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(backend)?;
        let body = root.titled(title, ("sans-serif", 20)).map_err(backend)?;
        draw(&body)?;
        root.present().map_err(backend)?;
    }
    Ok(svg)
}

/// A chart on `area` in data coordinates.
pub(super) type Chart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// How the x axis labels its ticks.
#[derive(Clone, Copy)]
pub(super) enum Ticks {
    /// Whole numbers (evaluation counts).
    Integer,
    /// As plotters chooses.
    Decimal,
}

/// A chart with both axes labelled (`desc`: x, y) and the light grid lines
/// dropped.
pub(super) fn axes<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, Shift>,
    x: Range<f64>,
    y: Range<f64>,
    desc: (&str, &str),
    ticks: Ticks,
) -> Result<Chart<'a, 'b>, PlotError> {
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(x, y)
        .map_err(backend)?;
    let integer = |x: &f64| format!("{x:.0}");
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(WHITE)
        .label_style(LABELS)
        .axis_desc_style(LABELS)
        .x_desc(desc.0)
        .y_desc(desc.1);
    if let Ticks::Integer = ticks {
        mesh.x_label_formatter(&integer);
    }
    mesh.draw().map_err(backend)?;
    Ok(chart)
}

/// The legend of the series that have a label, in a framed box.
pub(super) fn legend<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    position: SeriesLabelPosition,
) -> Result<(), PlotError> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(backend)
}

/// Tick labels and axis descriptions.
pub(super) const LABELS: (&str, u32) = ("sans-serif", 14);

/// Smallest and largest of finite values, or None when there are none.
pub(super) fn range(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// `[lo, hi]` widened by `frac` of its width on both sides (a unit when empty).
pub(super) fn padded((lo, hi): (f64, f64), frac: f64) -> std::ops::Range<f64> {
    let pad = if hi > lo { frac * (hi - lo) } else { 0.5 };
    (lo - pad)..(hi + pad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_runs_from_dark_blue_to_yellow() {
        assert_eq!(viridis(0.0), (68, 1, 84));
        assert_eq!(viridis(1.0), (253, 231, 37));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
    }
}
