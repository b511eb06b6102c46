//! Two racing lines on one track compared at the same places: every point
//! of each line is projected onto the track's center line, so that both
//! are timed against one distance axis (the center line's arc length from
//! the start), and the cumulative time delta, the sector times and the
//! speed traces are read off that axis.
//!
//! The delta at a distance is the time line `b` has taken to get there minus
//! line `a`'s: 0 at the start, the lap-time difference at the end. Sector
//! times telescope, so each line's sectors sum to its lap time.

use crate::geometry::{Point, SegmentGrid};
use crate::laptime::LapMode;
use crate::optimize::RacingLine;
use crate::track::Track;
use serde::Serialize;

/// Points of the common distance axis (both ends included).
pub const COMPARE_SAMPLES: usize = 501;

/// Why two lines cannot be compared.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CompareError {
    /// The sector boundaries are not increasing distances inside the lap.
    #[error("sectors: {0}")]
    Sectors(String),
    /// A line has too few points to be timed along.
    #[error("line {0} has fewer than 2 points")]
    TooFewPoints(&'static str),
}

/// The time of one sector on both lines.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SectorTime {
    /// Where the sector starts, along the center line (m).
    pub from_m: f64,
    /// Where it ends (m).
    pub to_m: f64,
    /// Line `a`'s time in it (s).
    pub a_s: f64,
    /// Line `b`'s time in it (s).
    pub b_s: f64,
    /// `b_s - a_s` (s): positive where `b` is slower.
    pub delta_s: f64,
}

/// Two lines compared along the center line.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LineComparison {
    /// Length of the center line's closed loop: the end of the axis (m).
    pub track_length_m: f64,
    /// The common distance axis: [`COMPARE_SAMPLES`] distances along the
    /// center line from 0 to `track_length_m` (m).
    pub distance_m: Vec<f64>,
    /// Cumulative delta at each distance, time of `b` minus time of `a` (s).
    pub delta_s: Vec<f64>,
    /// Line `a`'s speed at each distance (m/s).
    pub speed_a_mps: Vec<f64>,
    /// Line `b`'s speed at each distance (m/s).
    pub speed_b_mps: Vec<f64>,
    /// Lap time of line `a` along its own points (s).
    pub lap_time_a_s: f64,
    /// Lap time of line `b` (s).
    pub lap_time_b_s: f64,
    /// The sectors, in race order; their times sum to the lap times.
    pub sectors: Vec<SectorTime>,
}

/// A line's time and speed against the center line's distance.
struct Timed {
    station_m: Vec<f64>,
    time_s: Vec<f64>,
    speed_mps: Vec<f64>,
}

impl Timed {
    /// Linear interpolation of `values` at `station` (m) on the
    /// non-decreasing `station_m`.
    fn at(&self, values: &[f64], station: f64) -> f64 {
        let s = &self.station_m;
        let k = s.partition_point(|&x| x <= station);
        if k == 0 {
            return values[0];
        }
        if k >= s.len() {
            return values[s.len() - 1];
        }
        let (s0, s1) = (s[k - 1], s[k]);
        let f = if s1 > s0 {
            (station - s0) / (s1 - s0)
        } else {
            0.0
        };
        values[k - 1] + f * (values[k] - values[k - 1])
    }
}

/// The center-line distance of every point of a line driven once around
/// `track`: each point projected near the previous one's
/// ([`SegmentGrid::project_along`]: a line passing close to another part
/// of the track stays on its own), unwrapped, made non-decreasing and
/// scaled so that the line's end is the loop's length.
fn stations(grid: &SegmentGrid, window_m: f64, pts: &[Point]) -> Vec<f64> {
    let len = grid.loop_length();
    let wrap = |d: f64| (d + 0.5 * len).rem_euclid(len) - 0.5 * len;
    let local: Vec<f64> = grid
        .project_along(pts, window_m)
        .iter()
        .map(|p| grid.station(p))
        .collect();
    let start = wrap(local[0]);
    let mut out = Vec::with_capacity(pts.len());
    out.push(start);
    for w in local.windows(2) {
        let prev = *out.last().unwrap_or(&start);
        out.push((prev + wrap(w[1] - w[0])).max(prev));
    }
    let end = out.last().copied().unwrap_or(start);
    let scale = if end > start {
        len / (end - start)
    } else {
        1.0
    };
    out.iter().map(|u| (u - start) * scale).collect()
}

/// A racing line's (x, y), time and speed at each point; a flying lap's
/// loop closed by its first point again at the lap time.
fn samples(line: &RacingLine) -> (Vec<Point>, Vec<f64>, Vec<f64>) {
    let mut xy: Vec<Point> = line.points.iter().map(|p| [p.x_m, p.y_m]).collect();
    let mut t: Vec<f64> = line.points.iter().map(|p| p.time_s).collect();
    let mut v: Vec<f64> = line.points.iter().map(|p| p.speed_mps).collect();
    if let (LapMode::Flying, Some(p)) = (line.mode, line.points.first()) {
        xy.push([p.x_m, p.y_m]);
        t.push(line.lap_time_s);
        v.push(p.speed_mps);
    } else if let Some(last) = t.last_mut() {
        // The last point's time is the lap's (to rounding).
        *last = line.lap_time_s;
    }
    (xy, t, v)
}

/// Sector boundaries: `given` distances along the center line (m), strictly
/// increasing inside (0, `length_m`), or equal thirds.
pub fn sector_bounds(given: Option<&[f64]>, length_m: f64) -> Result<Vec<f64>, CompareError> {
    let inner: Vec<f64> = match given {
        None => vec![length_m / 3.0, 2.0 * length_m / 3.0],
        Some(d) => d.to_vec(),
    };
    if inner.len() > 50 {
        return Err(CompareError::Sectors("at most 50 boundaries".into()));
    }
    let mut prev = 0.0;
    for &d in &inner {
        if !d.is_finite() || d <= prev || d >= length_m {
            return Err(CompareError::Sectors(format!(
                "boundaries must increase strictly between 0 and the track's {length_m:.1} m, got {d}"
            )));
        }
        prev = d;
    }
    let mut bounds = vec![0.0];
    bounds.extend(inner);
    bounds.push(length_m);
    Ok(bounds)
}

/// Lines `a` and `b` of `track` compared along its center line, with the
/// sector boundaries `sectors` (m along the center line; None: thirds).
pub fn compare_lines(
    track: &Track,
    a: &RacingLine,
    b: &RacingLine,
    sectors: Option<&[f64]>,
) -> Result<LineComparison, CompareError> {
    let widest = (0..track.center_line.len())
        .map(|i| track.width_left[i] + track.width_right[i])
        .fold(1e-6, f64::max);
    let grid = SegmentGrid::new(&track.center_polyline(), 2.0 * widest);
    let timed = |line: &RacingLine, name: &'static str| -> Result<Timed, CompareError> {
        if line.points.len() < 2 {
            return Err(CompareError::TooFewPoints(name));
        }
        let (xy, time_s, speed_mps) = samples(line);
        Ok(Timed {
            station_m: stations(&grid, 5.0 * widest, &xy),
            time_s,
            speed_mps,
        })
    };
    let (ta, tb) = (timed(a, "a")?, timed(b, "b")?);
    let len = grid.loop_length();
    let bounds = sector_bounds(sectors, len)?;
    let distance_m: Vec<f64> = (0..COMPARE_SAMPLES)
        .map(|i| len * i as f64 / (COMPARE_SAMPLES - 1) as f64)
        .collect();
    let delta_s = distance_m
        .iter()
        .map(|&s| tb.at(&tb.time_s, s) - ta.at(&ta.time_s, s))
        .collect();
    let speed = |t: &Timed| distance_m.iter().map(|&s| t.at(&t.speed_mps, s)).collect();
    let sector_times = bounds
        .windows(2)
        .map(|w| {
            let time = |t: &Timed| t.at(&t.time_s, w[1]) - t.at(&t.time_s, w[0]);
            let (a_s, b_s) = (time(&ta), time(&tb));
            SectorTime {
                from_m: w[0],
                to_m: w[1],
                a_s,
                b_s,
                delta_s: b_s - a_s,
            }
        })
        .collect();
    Ok(LineComparison {
        track_length_m: len,
        speed_a_mps: speed(&ta),
        speed_b_mps: speed(&tb),
        distance_m,
        delta_s,
        lap_time_a_s: a.lap_time_s,
        lap_time_b_s: b.lap_time_s,
        sectors: sector_times,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimize::RacingLinePoint;
    use std::f64::consts::TAU;

    /// A flying lap on a circle of radius `r` at the constant speed `v`.
    fn circle_line(r: f64, v: f64, n: usize) -> RacingLine {
        let len = TAU * r;
        let points = (0..n)
            .map(|j| {
                let a = TAU * j as f64 / n as f64;
                RacingLinePoint {
                    s_m: len * j as f64 / n as f64,
                    x_m: r * a.cos(),
                    y_m: r * a.sin(),
                    heading_rad: a + TAU / 4.0,
                    curvature_radpm: 1.0 / r,
                    speed_mps: v,
                    time_s: len * j as f64 / n as f64 / v,
                    accel_long_mps2: 0.0,
                    accel_lat_mps2: v * v / r,
                    active_limit: crate::laptime::ActiveLimit::Grip,
                }
            })
            .collect();
        RacingLine {
            mode: LapMode::Flying,
            lap_time_s: len / v,
            length_m: len,
            points,
        }
    }

    fn circle_track(r: f64, k: usize) -> Track {
        let center: Vec<Point> = (0..k)
            .map(|i| {
                let a = TAU * i as f64 / k as f64;
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        Track {
            name: "circle".into(),
            center_line: center,
            width_left: vec![2.0; k],
            width_right: vec![2.0; k],
            nodes: Vec::new(),
            scale: 1.0,
            source: String::new(),
        }
    }

    #[test]
    fn a_slower_line_on_a_circle_loses_time_in_proportion_to_distance() {
        let track = circle_track(50.0, 200);
        let (a, b) = (circle_line(50.0, 20.0, 400), circle_line(51.0, 15.0, 300));
        let c = compare_lines(&track, &a, &b, None).expect("compared");
        let last = c.delta_s.len() - 1;
        assert_eq!(c.delta_s[0], 0.0);
        assert!((c.delta_s[last] - (b.lap_time_s - a.lap_time_s)).abs() < 1e-9);
        // Halfway round, half the difference (both at constant speed).
        let half = c.delta_s[last / 2];
        assert!((half - 0.5 * c.delta_s[last]).abs() < 0.02, "{half}");
        for s in &c.sectors {
            assert!((s.a_s - a.lap_time_s / 3.0).abs() < 0.02, "{s:?}");
        }
        let sum = |f: fn(&SectorTime) -> f64| c.sectors.iter().map(f).sum::<f64>();
        assert!((sum(|s| s.a_s) - a.lap_time_s).abs() < 1e-9);
        assert!((sum(|s| s.b_s) - b.lap_time_s).abs() < 1e-9);
    }

    #[test]
    fn sectors_must_increase_inside_the_lap() {
        assert!(sector_bounds(Some(&[10.0, 5.0]), 100.0).is_err());
        assert!(sector_bounds(Some(&[0.0]), 100.0).is_err());
        assert!(sector_bounds(Some(&[100.0]), 100.0).is_err());
        assert_eq!(
            sector_bounds(Some(&[40.0]), 100.0).expect("ok"),
            vec![0.0, 40.0, 100.0]
        );
    }
}
