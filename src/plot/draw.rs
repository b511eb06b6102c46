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

/// A chart's map from data to pixels without plotters' rounding to whole
/// pixels (plotters maps `limit.0 + length * fraction` and floors it): the
/// series drawn through it keep sub-pixel precision, so that a line zoomed
/// into is no staircase.
#[derive(Clone, Copy, Debug)]
pub(super) struct FloatMap {
    x: (f64, f64, f64, f64),
    y: (f64, f64, f64, f64),
}

impl FloatMap {
    /// The map of `chart`: its ranges' ends are whole pixels in plotters' map too.
    pub fn of(chart: &Chart<'_, '_>) -> FloatMap {
        let (xr, yr) = (chart.x_range(), chart.y_range());
        let p0 = chart.backend_coord(&(xr.start, yr.start));
        let p1 = chart.backend_coord(&(xr.end, yr.end));
        FloatMap {
            x: (xr.start, xr.end, f64::from(p0.0), f64::from(p1.0)),
            y: (yr.start, yr.end, f64::from(p0.1), f64::from(p1.1)),
        }
    }

    /// The pixel of the data point (x, y), to 1/100 px.
    pub fn px(&self, x: f64, y: f64) -> (f64, f64) {
        let map = |v: f64, (a, b, pa, pb): (f64, f64, f64, f64)| {
            let f = if b != a { (v - a) / (b - a) } else { 0.5 };
            ((pa + f * (pb - pa)) * 100.0).round() / 100.0
        };
        (map(x, self.x), map(y, self.y))
    }

    /// `points` as SVG path data: `M x,y L x,y ...` (`Z` closes it).
    pub fn path(&self, points: impl IntoIterator<Item = (f64, f64)>, close: bool) -> String {
        let mut d = String::new();
        for (i, (x, y)) in points.into_iter().enumerate() {
            let (px, py) = self.px(x, y);
            d.push_str(&format!("{}{px},{py}", if i == 0 { "M" } else { "L" }));
        }
        if close && !d.is_empty() {
            d.push('Z');
        }
        d
    }

    /// A `<polyline>` through `points`.
    pub fn polyline(
        &self,
        points: impl IntoIterator<Item = (f64, f64)>,
        colour: RGBColor,
        width: f64,
    ) -> String {
        let pts: Vec<String> = points
            .into_iter()
            .map(|(x, y)| {
                let (px, py) = self.px(x, y);
                format!("{px},{py}")
            })
            .collect();
        format!(
            r#"<polyline fill="none" stroke="{}" stroke-width="{width}" stroke-linejoin="round" stroke-linecap="round" points="{}"/>"#,
            hex(colour),
            pts.join(" ")
        )
    }
}

/// `#rrggbb` of a colour.
pub(super) fn hex(c: RGBColor) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

/// The text a [`FloatLayer`] holds the place of in plotters' output.
const LAYER_MARK: &str = "raceline-float-layer";

/// Markup drawn with a [`FloatMap`], put where plotters drew a marker (so
/// that what plotters draws after it stays on top).
#[derive(Default)]
pub(super) struct FloatLayer {
    layers: Vec<String>,
}

impl FloatLayer {
    /// Adds `markup` as the next layer and draws its marker on `chart`.
    pub fn add(&mut self, chart: &mut Chart<'_, '_>, markup: String) -> Result<(), PlotError> {
        let at = (chart.x_range().start, chart.y_range().start);
        let mark = format!("{LAYER_MARK}-{}-end", self.layers.len());
        chart
            .draw_series(std::iter::once(Text::new(mark, at, ("sans-serif", 1))))
            .map_err(backend)?;
        self.layers.push(markup);
        Ok(())
    }

    /// `svg` with each marker's `<text>` element replaced by its layer.
    pub fn fill(&self, mut svg: String) -> String {
        for (i, layer) in self.layers.iter().enumerate() {
            // plotters writes the text on a line of its own inside <text>.
            let mark = format!("{LAYER_MARK}-{i}-end");
            let Some(at) = svg.find(&mark) else { continue };
            let start = svg[..at].rfind("<text").unwrap_or(at);
            let end = svg[at..]
                .find("</text>")
                .map_or(at, |e| at + e + "</text>".len());
            svg.replace_range(start..end, &format!("<g>{layer}</g>"));
        }
        svg
    }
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
