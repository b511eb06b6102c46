//! Charts of a run: the lap time against evaluations (one run, or the mean
//! and 95 % band of each arm of a comparison), speed and accelerations against
//! distance, and the GG diagram.

use super::draw::{axes, legend, padded, range, render_svg, Ticks};
use super::kind::{backend, PlotError};
use crate::laptime::ActiveLimit;
use crate::optimize::{EvalStatus, Evaluation, RacingLine, TrialsReport};
use plotters::prelude::*;

const WIDTH: u32 = 900;
const HEIGHT: u32 = 520;

/// The x axis of the convergence charts: evaluations counted from 1, the
/// initial (random) ones included.
pub const EVALUATION_AXIS: &str = "evaluation (1 = first initial line; initial ones included)";

const FEASIBLE: RGBColor = RGBColor(31, 119, 180);
const OUTSIDE: RGBColor = RGBColor(214, 39, 40);
const BAND_COLOURS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
];

/// Every evaluation's lap time (filled: inside the edges; hollow red: outside
/// or failed after timing), the best feasible lap so far, and the end of the
/// random initial lines of the paper's search where the run has them
/// (`initial`); x counts evaluations from 1.
pub fn convergence_svg(
    history: &[Evaluation],
    initial: Option<usize>,
    title: &str,
) -> Result<String, PlotError> {
    let n = history.len();
    if n == 0 {
        return Err(PlotError("the run has no evaluations".into()));
    }
    let timed = || {
        history.iter().filter_map(|e| {
            e.lap_time_s
                .map(|t| (e.index + 1, t, e.status == EvalStatus::Ok))
        })
    };
    let yr = padded(
        range(
            timed()
                .map(|(_, t, _)| t)
                .chain(history.iter().filter_map(|e| e.best_lap_time_s)),
        )
        .unwrap_or((0.0, 1.0)),
        0.05,
    );
    render_svg((WIDTH, HEIGHT), title, |body| {
        let mut chart = axes(
            body,
            0.5..(n as f64 + 0.5),
            yr.clone(),
            (EVALUATION_AXIS, "lap time (s)"),
            Ticks::Integer,
        )?;
        if let Some(initial) = initial.filter(|&k| k < n) {
            let x = initial as f64 + 0.5;
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(x, yr.start), (x, yr.end)],
                    6,
                    4,
                    RGBColor(120, 120, 120).into(),
                ))
                .map_err(backend)?
                .label(format!("end of the {initial} random initial lines"))
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(120, 120, 120))
                });
        }
        chart
            .draw_series(
                timed()
                    .filter(|e| e.2)
                    .map(|(i, t, _)| Circle::new((i as f64, t), 3, FEASIBLE.filled())),
            )
            .map_err(backend)?
            .label("lap time of the evaluation, inside the edges")
            .legend(|(x, y)| Circle::new((x + 10, y), 3, FEASIBLE.filled()));
        chart
            .draw_series(
                timed()
                    .filter(|e| !e.2)
                    .map(|(i, t, _)| Circle::new((i as f64, t), 3, OUTSIDE.stroke_width(1))),
            )
            .map_err(backend)?
            .label("outside the edges (not counted)")
            .legend(|(x, y)| Circle::new((x + 10, y), 3, OUTSIDE.stroke_width(1)));
        let best: Vec<(f64, f64)> = history
            .iter()
            .filter_map(|e| e.best_lap_time_s.map(|b| ((e.index + 1) as f64, b)))
            .collect();
        chart
            .draw_series(LineSeries::new(best, BLACK.stroke_width(2)))
            .map_err(backend)?
            .label("best lap so far")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// The mean best lap of a comparison's trials against evaluations with its
/// 95 % band, one colour per arm; x counts evaluations from 1, as in
/// [`convergence_svg`] (each band starts at its arm's last initial
/// evaluation).
pub fn convergence_bands_svg(report: &TrialsReport) -> Result<String, PlotError> {
    let at = |initial: usize, v: &[Option<f64>]| -> Vec<(f64, f64)> {
        v.iter()
            .enumerate()
            .filter_map(|(i, m)| m.map(|m| ((initial + i) as f64, m)))
            .collect()
    };
    let xs = report
        .bands
        .iter()
        .map(|b| (b.options.initial + b.mean.len()) as f64);
    let n = xs.fold(1.0, f64::max);
    let yr = padded(
        range(
            report
                .bands
                .iter()
                .flat_map(|b| b.lower.iter().chain(&b.upper).flatten().copied()),
        )
        .unwrap_or((0.0, 1.0)),
        0.05,
    );
    let title = format!(
        "{}: mean best lap of {} trials, 95 % band",
        report.track, report.trials
    );
    render_svg((WIDTH, HEIGHT), &title, |body| {
        let mut chart = axes(
            body,
            0.5..(n - 0.5),
            yr,
            (EVALUATION_AXIS, "best lap time (s)"),
            Ticks::Integer,
        )?;
        for (k, b) in report.bands.iter().enumerate() {
            let colour = BAND_COLOURS[k % BAND_COLOURS.len()];
            let initial = b.options.initial;
            let mut band = at(initial, &b.upper);
            band.extend(at(initial, &b.lower).into_iter().rev());
            chart
                .draw_series(std::iter::once(Polygon::new(
                    band,
                    colour.mix(0.2).filled(),
                )))
                .map_err(backend)?;
            let name = &b.arm;
            chart
                .draw_series(LineSeries::new(
                    at(initial, &b.mean),
                    colour.stroke_width(2),
                ))
                .map_err(backend)?
                .label(format!(
                    "{name}: {:.3} ± {:.3} s",
                    b.final_mean_s, b.final_ci95_s
                ))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// Where braking zones start: the first point (index) of each run of
/// falling speed that loses at least 2 m/s or 5 % of its speed (10 % below
/// 10 m/s, for small cars).
pub fn braking_points(line: &RacingLine) -> Vec<usize> {
    let v: Vec<f64> = line.points.iter().map(|p| p.speed_mps).collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i + 1 < v.len() {
        if v[i + 1] < v[i] {
            let mut j = i;
            while j + 1 < v.len() && v[j + 1] <= v[j] {
                j += 1;
            }
            let drop = v[i] - v[j];
            if drop >= (0.05 * v[i]).max(2.0) || (v[i] < 10.0 && drop >= 0.1 * v[i]) {
                out.push(i);
            }
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

/// The colour of a limit's band in the speed plot.
fn limit_colour(limit: ActiveLimit) -> RGBColor {
    match limit {
        ActiveLimit::Grip => RGBColor(158, 202, 225),
        ActiveLimit::Diamond => RGBColor(107, 174, 214),
        ActiveLimit::Traction => RGBColor(253, 208, 162),
        ActiveLimit::Drive => RGBColor(253, 174, 107),
        ActiveLimit::Power => RGBColor(188, 189, 220),
        ActiveLimit::Brake => RGBColor(252, 187, 161),
        ActiveLimit::TopSpeed => RGBColor(199, 233, 192),
        ActiveLimit::None => RGBColor(238, 238, 238),
    }
}

/// Speed (top) over bands of the limit that holds the car, with the braking
/// points marked, and longitudinal and lateral acceleration (bottom)
/// against the distance along the line.
pub fn speed_svg(line: &RacingLine, title: &str) -> Result<String, PlotError> {
    if line.points.is_empty() {
        return Err(PlotError("the racing line has no points".into()));
    }
    let s_end = line
        .points
        .last()
        .map_or(1.0, |p| p.s_m)
        .max(line.length_m)
        .max(1e-9);
    let series = |f: fn(&crate::optimize::RacingLinePoint) -> f64| -> Vec<(f64, f64)> {
        line.points.iter().map(|p| (p.s_m, f(p))).collect()
    };
    let speed = series(|p| p.speed_mps);
    let along = series(|p| p.accel_long_mps2);
    let across = series(|p| p.accel_lat_mps2);
    // Runs of one limit: (from, to, limit).
    let mut runs: Vec<(f64, f64, ActiveLimit)> = Vec::new();
    for (i, p) in line.points.iter().enumerate() {
        let to = line.points.get(i + 1).map_or(s_end, |q| q.s_m);
        match runs.last_mut() {
            Some(r) if r.2 == p.active_limit => r.1 = to,
            _ => runs.push((p.s_m, to, p.active_limit)),
        }
    }
    render_svg((WIDTH, 2 * HEIGHT - 100), title, |body| {
        let (top, bottom) = body.split_vertically(HEIGHT - 80);
        let vmax = range(speed.iter().map(|p| p.1)).map_or(1.0, |r| r.1) * 1.05;
        let mut chart = axes(
            &top,
            0.0..s_end,
            0.0..vmax,
            ("distance along the line (m)", "speed (m/s)"),
            Ticks::Decimal,
        )?;
        for limit in ActiveLimit::ALL {
            if !runs.iter().any(|r| r.2 == limit) {
                continue;
            }
            let colour = limit_colour(limit);
            chart
                .draw_series(
                    runs.iter()
                        .filter(|r| r.2 == limit)
                        .map(|r| Rectangle::new([(r.0, 0.0), (r.1, vmax)], colour.filled())),
                )
                .map_err(backend)?
                .label(format!("held by {}", limit.as_str().replace('_', " ")))
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 14, y + 5)], colour.filled())
                });
        }
        chart
            .draw_series(LineSeries::new(speed, FEASIBLE.stroke_width(2)))
            .map_err(backend)?;
        let brakes = braking_points(line);
        chart
            .draw_series(brakes.iter().map(|&i| {
                let p = &line.points[i];
                TriangleMarker::new((p.s_m, p.speed_mps), 6, OUTSIDE.filled())
            }))
            .map_err(backend)?
            .label(format!("braking point ({})", brakes.len()))
            .legend(|(x, y)| TriangleMarker::new((x + 7, y), 6, OUTSIDE.filled()));
        legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        let ar = padded(
            range(along.iter().chain(&across).map(|p| p.1)).unwrap_or((0.0, 1.0)),
            0.05,
        );
        let mut chart = axes(
            &bottom,
            0.0..s_end,
            ar,
            ("distance along the line (m)", "acceleration (m/s²)"),
            Ticks::Decimal,
        )?;
        chart
            .draw_series(LineSeries::new(along, OUTSIDE.stroke_width(2)))
            .map_err(backend)?
            .label("longitudinal: d(v²)/2ds of the speed (it swings where the grip limit of the line's curvature does)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], OUTSIDE.stroke_width(2)));
        chart
            .draw_series(LineSeries::new(across, BAND_COLOURS[2].stroke_width(2)))
            .map_err(backend)?
            .label("lateral (positive: to the left)")
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], BAND_COLOURS[2].stroke_width(2))
            });
        legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        Ok(())
    })
}
