//! Plots on the track: the racing line coloured by speed (with a colour bar,
//! the start and the direction of travel) and the paper's figure of the best
//! lines after 0, 10, 20, 30, 40 iterations with their node markers.

use super::draw::{
    hex, legend, padded, range, render_svg, viridis, Chart, FloatLayer, FloatMap, LABELS,
};
use super::kind::{backend, PlotError};
use super::TrackGeometry;
use crate::geometry::Point;
use crate::laptime::LapMode;
use crate::optimize::RacingLine;
use plotters::coord::Shift;
use plotters::prelude::*;

/// Width of a track plot (px), colour bar included.
const WIDTH: u32 = 960;
/// Width of the colour bar's column (px).
const BAR_WIDTH: u32 = 110;
/// Margin, x label and y label areas of a chart (px).
const MARGIN: u32 = 10;
const X_LABELS: u32 = 40;
const Y_LABELS: u32 = 70;
/// Height of the title (px).
const TITLE: u32 = 34;

/// The colours of the lines after 0, 10, 20, 30, 40 iterations.
const ITERATION_COLOURS: [RGBColor; 5] = [
    RGBColor(214, 39, 40),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
    RGBColor(148, 103, 189),
];

/// Height (px) and ranges that give one metre the same length on both axes
/// in a plotting area `plot_w` px wide.
fn equal_scale(
    g: &TrackGeometry,
    plot_w: f64,
) -> (u32, std::ops::Range<f64>, std::ops::Range<f64>) {
    let pts = || g.left_edge.iter().chain(&g.right_edge);
    let xr = padded(range(pts().map(|p| p[0])).unwrap_or((0.0, 1.0)), 0.03);
    let yr = padded(range(pts().map(|p| p[1])).unwrap_or((0.0, 1.0)), 0.03);
    let (dx, dy) = (xr.end - xr.start, yr.end - yr.start);
    let plot_h = (plot_w * dy / dx).clamp(300.0, 1000.0);
    let overhead = 2 * MARGIN + X_LABELS + TITLE;
    // Widen whichever range is too short for the area's aspect ratio.
    let per_px = (dx / plot_w).max(dy / plot_h);
    let (cx, cy) = ((xr.start + xr.end) / 2.0, (yr.start + yr.end) / 2.0);
    let (hx, hy) = (per_px * plot_w / 2.0, per_px * plot_h / 2.0);
    (
        plot_h.round() as u32 + overhead,
        (cx - hx)..(cx + hx),
        (cy - hy)..(cy + hy),
    )
}

/// Stroke width (px) of the racing line: half the track's mean width at
/// `px_per_m`, from 1 to 4 px, so that the line stays inside the drawn track
/// of a 5 km circuit.
fn line_width(g: &TrackGeometry, px_per_m: f64) -> f64 {
    let k = g.left_edge.len().max(1) as f64;
    let mean_width = g
        .left_edge
        .iter()
        .zip(&g.right_edge)
        .map(|(l, r)| (l[0] - r[0]).hypot(l[1] - r[1]))
        .sum::<f64>()
        / k;
    ((0.5 * mean_width * px_per_m).clamp(1.0, 4.0) * 10.0).round() / 10.0
}

/// The track, filled between its edges, on a chart in metres, its surface,
/// edges and node markers drawn at sub-pixel precision into `layer`.
fn draw_track<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, Shift>,
    g: &TrackGeometry,
    xr: std::ops::Range<f64>,
    yr: std::ops::Range<f64>,
    layer: &mut FloatLayer,
) -> Result<(Chart<'a, 'b>, FloatMap), PlotError> {
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(xr, yr)
        .map_err(backend)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .label_style(LABELS)
        .axis_desc_style(LABELS)
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()
        .map_err(backend)?;
    let map = FloatMap::of(&chart);
    let tuples = |p: &[Point]| p.iter().map(|q| (q[0], q[1])).collect::<Vec<_>>();
    // Both edges as one even-odd path: the surface between them.
    let surface = format!(
        r#"<path fill="{}" fill-rule="evenodd" stroke="{}" stroke-width="1" d="{}{}"/>"#,
        hex(RGBColor(210, 210, 210)),
        hex(RGBColor(60, 60, 60)),
        map.path(tuples(&g.left_edge), true),
        map.path(tuples(&g.right_edge), true)
    );
    let nodes: String = g
        .nodes
        .iter()
        .map(|n| {
            map.polyline(
                [(n.right[0], n.right[1]), (n.left[0], n.left[1])],
                RGBColor(110, 110, 110),
                1.0,
            )
        })
        .collect();
    layer.add(&mut chart, surface + &nodes)?;
    Ok((chart, map))
}

/// An arrow at `at` pointing along `heading_rad`, labelled `start`.
fn draw_start(
    chart: &mut Chart<'_, '_>,
    at: (f64, f64),
    heading_rad: f64,
) -> Result<(), PlotError> {
    // Pixel y grows downwards; both axes have the same scale.
    let (dx, dy) = (heading_rad.cos(), -heading_rad.sin());
    let px = |along: f64, across: f64| {
        (
            (along * dx - across * dy).round() as i32,
            (along * dy + across * dx).round() as i32,
        )
    };
    let arrow = EmptyElement::at(at)
        + Polygon::new(
            vec![px(16.0, 0.0), px(-6.0, 8.0), px(-6.0, -8.0)],
            RED.filled(),
        )
        + Text::new(
            "start",
            (10, 10),
            ("sans-serif", 15).into_font().color(&RED),
        );
    chart.draw_series(std::iter::once(arrow)).map_err(backend)?;
    Ok(())
}

/// The track with the racing line coloured by speed, a colour bar, the start
/// and the direction of travel, and the node markers where there are nodes.
pub fn line_svg(g: &TrackGeometry, line: &RacingLine, title: &str) -> Result<String, PlotError> {
    if line.points.is_empty() {
        return Err(PlotError("the racing line has no points".into()));
    }
    let plot_w = f64::from(WIDTH - BAR_WIDTH - 2 * MARGIN - Y_LABELS);
    let (height, xr, yr) = equal_scale(g, plot_w);
    let stroke = line_width(g, plot_w / (xr.end - xr.start));
    let (vmin, vmax) = range(line.points.iter().map(|p| p.speed_mps)).unwrap_or((0.0, 1.0));
    let span = (vmax - vmin).max(1e-9);
    let mut layer = FloatLayer::default();
    let svg = render_svg((WIDTH, height), title, |body| {
        let (left, bar) = body.split_horizontally(WIDTH - BAR_WIDTH);
        let (mut chart, map) = draw_track(&left, g, xr, yr, &mut layer)?;
        let mut xy: Vec<(f64, f64)> = line.points.iter().map(|p| (p.x_m, p.y_m)).collect();
        let n = xy.len();
        // A dark casing under the whole line, then the line in runs of one
        // colour (viridis in 64 steps), each run's last point the next's first.
        let mut markup = map.polyline(xy.clone(), RGBColor(30, 30, 30), stroke + 2.0);
        if line.mode == LapMode::Flying {
            xy.push(xy[0]);
        }
        let step = |i: usize| ((line.points[i % n].speed_mps - vmin) / span * 63.0).round() / 63.0;
        let mut i = 0;
        while i + 1 < xy.len() {
            let level = step(i);
            let mut j = i + 1;
            while j + 1 < xy.len() && step(j) == level {
                j += 1;
            }
            let (r, gr, b) = viridis(level);
            markup.push_str(&map.polyline(xy[i..=j].iter().copied(), RGBColor(r, gr, b), stroke));
            i = j;
        }
        layer.add(&mut chart, markup)?;
        let p0 = &line.points[0];
        draw_start(&mut chart, (p0.x_m, p0.y_m), p0.heading_rad)?;
        colour_bar(&bar, vmin, vmax)?;
        Ok(())
    })?;
    Ok(layer.fill(svg))
}

/// A vertical colour bar of the speed from `vmin` to `vmax` (m/s).
fn colour_bar(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    vmin: f64,
    vmax: f64,
) -> Result<(), PlotError> {
    let top = vmax.max(vmin + 1e-6);
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN)
        .margin_right(20)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(0)
        .right_y_label_area_size(60)
        .build_cartesian_2d(0.0..1.0, vmin..top)
        .map_err(backend)?
        .set_secondary_coord(0.0..1.0, vmin..top);
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .disable_y_axis()
        .draw()
        .map_err(backend)?;
    chart
        .configure_secondary_axes()
        .label_style(LABELS)
        .axis_desc_style(LABELS)
        .y_desc("speed (m/s)")
        .draw()
        .map_err(backend)?;
    const STEPS: usize = 64;
    let dv = (top - vmin) / STEPS as f64;
    chart
        .draw_series((0..STEPS).map(|i| {
            let (r, g, b) = viridis((i as f64 + 0.5) / STEPS as f64);
            let v = vmin + i as f64 * dv;
            Rectangle::new([(0.0, v), (1.0, v + dv)], RGBColor(r, g, b).filled())
        }))
        .map_err(backend)?;
    Ok(())
}

/// The paper's figure: the track, the node markers, and the best line after
/// 0, 10, 20, 30, 40 iterations with the points where it crosses the nodes.
pub fn iterations_svg(g: &TrackGeometry, title: &str) -> Result<String, PlotError> {
    let plot_w = f64::from(WIDTH - 2 * MARGIN - Y_LABELS);
    let (height, xr, yr) = equal_scale(g, plot_w);
    let mut layer = FloatLayer::default();
    let svg = render_svg((WIDTH, height), title, |body| {
        let (mut chart, map) = draw_track(body, g, xr, yr, &mut layer)?;
        let mut markup = String::new();
        for (k, it) in g.iterations.iter().enumerate() {
            let colour = ITERATION_COLOURS[k % ITERATION_COLOURS.len()];
            markup.push_str(&map.polyline(it.line.iter().map(|p| (p[0], p[1])), colour, 2.0));
            for p in &it.node_points {
                let (cx, cy) = map.px(p[0], p[1]);
                markup.push_str(&format!(
                    r#"<circle cx="{cx}" cy="{cy}" r="3" fill="{}"/>"#,
                    hex(colour)
                ));
            }
            // The legend's entry (an empty series carries it).
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                .map_err(backend)?
                .label(format!(
                    "after {} iterations ({} evaluations): {:.3} s",
                    it.after, it.evaluations, it.lap_time_s
                ))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        layer.add(&mut chart, markup)?;
        draw_start(&mut chart, (g.start.x_m, g.start.y_m), g.start.heading_rad)?;
        if !g.iterations.is_empty() {
            legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        Ok(())
    })?;
    Ok(layer.fill(svg))
}
