//! Charts of a run: the lap time against evaluations (one run, or the mean
//! and 95 % band of each arm of a comparison), speed and accelerations against
//! distance, and the GG diagram.

use super::draw::{axes, legend, padded, range, render_svg, Ticks};
use super::kind::{backend, PlotError};
use crate::optimize::{EvalStatus, Evaluation, RacingLine, TrialsReport};
use crate::vehicle::Vehicle;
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
/// initial design; x counts evaluations from 1.
pub fn convergence_svg(
    history: &[Evaluation],
    initial: usize,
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
        if initial < n {
            let x = initial as f64 + 0.5;
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(x, yr.start), (x, yr.end)],
                    6,
                    4,
                    RGBColor(120, 120, 120).into(),
                ))
                .map_err(backend)?
                .label(format!("end of the {initial} initial lines"))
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

/// Speed (top) and longitudinal and lateral acceleration (bottom) against
/// the distance along the line.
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
    render_svg((WIDTH, 2 * HEIGHT - 100), title, |body| {
        let (top, bottom) = body.split_vertically(HEIGHT - 80);
        let vr = padded(range(speed.iter().map(|p| p.1)).unwrap_or((0.0, 1.0)), 0.05);
        let mut chart = axes(
            &top,
            0.0..s_end,
            vr,
            ("distance along the line (m)", "speed (m/s)"),
            Ticks::Decimal,
        )?;
        chart
            .draw_series(LineSeries::new(speed, FEASIBLE.stroke_width(2)))
            .map_err(backend)?;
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
            .label("longitudinal")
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

/// Points of the friction circle's polyline.
pub const FRICTION_CIRCLE_POINTS: usize = 181;

/// The GG diagram: lateral against longitudinal acceleration at every point
/// of the line, the friction circle |a| = mu g and the rear-drive limit
/// a_long = lf / (lf + lr) mu g, with one metre per second squared the same
/// length on both axes.
pub fn gg_svg(line: &RacingLine, vehicle: &Vehicle, title: &str) -> Result<String, PlotError> {
    if line.points.is_empty() {
        return Err(PlotError("the racing line has no points".into()));
    }
    let limit = vehicle.mu * vehicle.g;
    let reach = line
        .points
        .iter()
        .map(|p| p.accel_lat_mps2.abs().max(p.accel_long_mps2.abs()))
        .filter(|a| a.is_finite())
        .fold(limit, f64::max)
        * 1.1;
    let drive = vehicle.lf / (vehicle.lf + vehicle.lr) * limit;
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
        let circle: Vec<(f64, f64)> = (0..FRICTION_CIRCLE_POINTS)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / (FRICTION_CIRCLE_POINTS - 1) as f64;
                (limit * a.cos(), limit * a.sin())
            })
            .collect();
        chart
            .draw_series(LineSeries::new(circle, BLACK.stroke_width(2)))
            .map_err(backend)?
            .label(format!("friction circle, mu g = {limit:.2} m/s²"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        let half = (limit * limit - drive * drive).max(0.0).sqrt();
        chart
            .draw_series(DashedLineSeries::new(
                vec![(-half, drive), (half, drive)],
                6,
                4,
                RGBColor(120, 120, 120).stroke_width(2),
            ))
            .map_err(backend)?
            .label(format!("rear-drive limit, {drive:.2} m/s²"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(120, 120, 120)));
        chart
            .draw_series(line.points.iter().map(|p| {
                Circle::new(
                    (p.accel_lat_mps2, p.accel_long_mps2),
                    2,
                    FEASIBLE.mix(0.6).filled(),
                )
            }))
            .map_err(backend)?
            .label("points of the line")
            .legend(|(x, y)| Circle::new((x + 10, y), 3, FEASIBLE.filled()));
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(())
    })
}
