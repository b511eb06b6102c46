//! The racing line handed to a team: the path with its speed profile, as JSON
//! and as CSV for a team's stack: TUM's 7-column trajectory format (their
//! `traj_race_cl`, optionally at a fixed step and with the active limit as
//! an eighth column) or F1TENTH waypoints (`x_m,y_m,yaw_rad,v_mps`).
//!
//! Heading conventions: the JSON's `heading_rad` and F1TENTH's `yaw_rad`
//! are atan2(dy, dx), 0 along +x (east), counter-clockwise positive (ROS
//! REP 103); TUM's `psi_rad` is 0 along +y (north), counter-clockwise
//! positive, so psi = heading - pi/2, wrapped to [-pi, pi).

use crate::candidate::CandidateLine;
use crate::geometry::SplinePoint;
use crate::laptime::{ActiveLimit, LapMode, SpeedProfile};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Header of the CSV format (TUM global trajectory format).
pub const CSV_HEADER: &str = "# s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2";

/// Header of the F1TENTH waypoint CSV.
pub const F1TENTH_HEADER: &str = "# x_m,y_m,yaw_rad,v_mps";

/// The column layout of a racing-line CSV.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CsvLayout {
    /// TUM's trajectory format: `s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2`.
    #[default]
    Tum,
    /// F1TENTH waypoints: `x_m,y_m,yaw_rad,v_mps` (yaw 0 along +x).
    F1tenth,
}

impl std::str::FromStr for CsvLayout {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "tum" | "csv" => Ok(CsvLayout::Tum),
            "f1tenth" => Ok(CsvLayout::F1tenth),
            other => Err(format!("unknown CSV layout `{other}` (tum, f1tenth)")),
        }
    }
}

/// How a racing line is written as CSV.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CsvExport {
    /// The columns.
    pub layout: CsvLayout,
    /// Points at this fixed arc-length step (m) instead of the line's own.
    pub step_m: Option<f64>,
    /// An extra last column `active_limit` (TUM layout only), the limit that
    /// holds the car at each point.
    pub active_limit: bool,
}

/// Smallest step of a fixed-step export (m).
pub const MIN_STEP_M: f64 = 1e-3;
/// Most points of a fixed-step export.
pub const MAX_STEP_POINTS: usize = 200_000;

/// One point of a racing line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RacingLinePoint {
    /// Arc length from the start (m).
    pub s_m: f64,
    /// Position x (m).
    pub x_m: f64,
    /// Position y (m).
    pub y_m: f64,
    /// Heading, atan2(dy, dx): 0 along +x, counter-clockwise positive (rad).
    pub heading_rad: f64,
    /// Signed curvature, positive turning left (1/m).
    pub curvature_radpm: f64,
    /// Speed (m/s).
    pub speed_mps: f64,
    /// Time from the start (s).
    pub time_s: f64,
    /// Longitudinal acceleration (m/s^2).
    pub accel_long_mps2: f64,
    /// Lateral acceleration, positive to the left (m/s^2).
    pub accel_lat_mps2: f64,
    /// The limit that holds the car here (JSON only: the CSV columns are TUM's).
    #[serde(default = "no_limit")]
    pub active_limit: ActiveLimit,
}

/// The limit of a point read from a racing line stored before it was recorded.
fn no_limit() -> ActiveLimit {
    ActiveLimit::None
}

/// A racing line: points in race order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RacingLine {
    /// Standing start (open path) or flying lap (closed loop).
    pub mode: LapMode,
    /// Lap time along these points (s).
    pub lap_time_s: f64,
    /// Length of the line (m): for a flying lap the closed loop's.
    #[serde(default)]
    pub length_m: f64,
    /// The points.
    pub points: Vec<RacingLinePoint>,
}

/// Wraps an angle into [-pi, pi).
fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

impl RacingLine {
    /// The racing line of a candidate and its speed profile (same points).
    pub fn new(line: &CandidateLine, profile: &SpeedProfile) -> RacingLine {
        RacingLine::from_samples(&line.samples, profile)
    }

    /// The racing line of path samples and their speed profile (same points).
    pub fn from_samples(samples: &[SplinePoint], profile: &SpeedProfile) -> RacingLine {
        let n = samples.len();
        let nseg = profile.force_long_n.len();
        // Per point acceleration: mean of the segments either side.
        let at_point = |v: &[f64], j: usize| -> f64 {
            match profile.mode {
                LapMode::Standing if j == 0 => v[0],
                LapMode::Standing if j >= nseg => v[nseg - 1],
                LapMode::Standing => 0.5 * (v[j - 1] + v[j]),
                LapMode::Flying => 0.5 * (v[(j + nseg - 1) % nseg] + v[j]),
            }
        };
        let points = (0..n)
            .map(|j| {
                let sp = &samples[j];
                RacingLinePoint {
                    s_m: profile.s_m[j],
                    x_m: sp.pos[0],
                    y_m: sp.pos[1],
                    heading_rad: sp.heading(),
                    curvature_radpm: sp.curvature(),
                    speed_mps: profile.speed_mps[j],
                    time_s: profile.time_s[j],
                    accel_long_mps2: at_point(&profile.accel_long_mps2, j),
                    accel_lat_mps2: at_point(&profile.accel_lat_mps2, j),
                    active_limit: profile.active_limit[j],
                }
            })
            .collect();
        RacingLine {
            mode: profile.mode,
            lap_time_s: profile.lap_time_s,
            length_m: profile.s_m.last().copied().unwrap_or(0.0),
            points,
        }
    }

    /// The line as CSV in the TUM trajectory format: `s_m;x_m;y_m;psi_rad;
    /// kappa_radpm;vx_mps;ax_mps2`, where psi follows that format's convention
    /// (0 = north, i.e. +y, counter-clockwise positive, in [-pi, pi)).
    pub fn to_csv(&self) -> String {
        self.to_csv_with(&CsvExport::default())
    }

    /// The line as CSV in `export`'s layout, at its step. A flying lap in
    /// TUM's layout closes the loop as TUM's `traj_race_cl` does: the first
    /// point again at s = lap length.
    pub fn to_csv_with(&self, export: &CsvExport) -> String {
        let line = match export.step_m {
            Some(step) => std::borrow::Cow::Owned(self.resampled(step)),
            None => std::borrow::Cow::Borrowed(self),
        };
        let mut out = String::with_capacity(90 * (line.points.len() + 2));
        match export.layout {
            CsvLayout::Tum => {
                out.push_str(CSV_HEADER);
                if export.active_limit {
                    out.push_str(";active_limit");
                }
                out.push('\n');
                let row = |out: &mut String, s_m: f64, p: &RacingLinePoint| {
                    out.push_str(&format!(
                        "{:.6};{:.9};{:.9};{:.6};{:.6};{:.6};{:.6}",
                        s_m,
                        p.x_m,
                        p.y_m,
                        wrap(p.heading_rad - FRAC_PI_2),
                        p.curvature_radpm,
                        p.speed_mps,
                        p.accel_long_mps2
                    ));
                    if export.active_limit {
                        out.push(';');
                        out.push_str(p.active_limit.as_str());
                    }
                    out.push('\n');
                };
                for p in &line.points {
                    row(&mut out, p.s_m, p);
                }
                if let (LapMode::Flying, Some(first)) = (line.mode, line.points.first()) {
                    row(&mut out, line.length_m, first);
                }
            }
            CsvLayout::F1tenth => {
                out.push_str(F1TENTH_HEADER);
                out.push('\n');
                for p in &line.points {
                    out.push_str(&format!(
                        "{:.9},{:.9},{:.6},{:.6}\n",
                        p.x_m, p.y_m, p.heading_rad, p.speed_mps
                    ));
                }
            }
        }
        out
    }

    /// The line at a fixed arc-length step (m): points at s = 0, step,
    /// 2 step, ... (and at the finish of a standing start); the position on
    /// the cubic Hermite curve through the two points around with their
    /// headings as tangents (the heading its direction), every other
    /// quantity interpolated linearly in s; the active limit is the one of
    /// the point before. A flying lap interpolates across its closing segment.
    pub fn resampled(&self, step_m: f64) -> RacingLine {
        let n = self.points.len();
        if n < 2 || !(step_m.is_finite() && step_m > 0.0) {
            return self.clone();
        }
        let flying = self.mode == LapMode::Flying;
        let end = if flying {
            self.length_m
        } else {
            self.points[n - 1].s_m
        };
        // The knots in s: a flying lap's first point again at its length.
        let knot = |j: usize| -> (f64, &RacingLinePoint, f64) {
            if j == n {
                (self.length_m, &self.points[0], self.lap_time_s)
            } else {
                (self.points[j].s_m, &self.points[j], self.points[j].time_s)
            }
        };
        let last = if flying { n } else { n - 1 };
        let count = ((end / step_m).floor() as usize).min(MAX_STEP_POINTS);
        let mut targets: Vec<f64> = (0..=count).map(|k| k as f64 * step_m).collect();
        if flying {
            // The closing row at s = length is written by the CSV itself.
            targets.retain(|&s| s < end - 1e-9);
        } else if end - targets[targets.len() - 1] > 1e-9 {
            targets.push(end);
        }
        let mut j = 0;
        let points = targets
            .iter()
            .map(|&s| {
                while j + 1 < last && knot(j + 1).0 <= s {
                    j += 1;
                }
                let (s0, a, t0) = knot(j);
                let (s1, b, t1) = knot(j + 1);
                let f = if s1 > s0 {
                    ((s - s0) / (s1 - s0)).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let lerp = |x: f64, y: f64| x + f * (y - x);
                // Position on the cubic Hermite curve through both points
                // with their headings as tangents (a chord would put kinks
                // at the line's own points, which Algorithm 1 reads as
                // curvature), heading along it.
                let ds = s1 - s0;
                let (f2, f3) = (f * f, f * f * f);
                let (h00, h10, h01, h11) = (
                    2.0 * f3 - 3.0 * f2 + 1.0,
                    f3 - 2.0 * f2 + f,
                    -2.0 * f3 + 3.0 * f2,
                    f3 - f2,
                );
                let (d00, d10, d01, d11) = (
                    6.0 * f2 - 6.0 * f,
                    3.0 * f2 - 4.0 * f + 1.0,
                    -6.0 * f2 + 6.0 * f,
                    3.0 * f2 - 2.0 * f,
                );
                let (ta, tb) = (
                    [ds * a.heading_rad.cos(), ds * a.heading_rad.sin()],
                    [ds * b.heading_rad.cos(), ds * b.heading_rad.sin()],
                );
                let hermite =
                    |p0: f64, m0: f64, p1: f64, m1: f64| h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1;
                let slope =
                    |p0: f64, m0: f64, p1: f64, m1: f64| d00 * p0 + d10 * m0 + d01 * p1 + d11 * m1;
                let (dx, dy) = (
                    slope(a.x_m, ta[0], b.x_m, tb[0]),
                    slope(a.y_m, ta[1], b.y_m, tb[1]),
                );
                RacingLinePoint {
                    s_m: s,
                    x_m: hermite(a.x_m, ta[0], b.x_m, tb[0]),
                    y_m: hermite(a.y_m, ta[1], b.y_m, tb[1]),
                    heading_rad: if dx == 0.0 && dy == 0.0 {
                        wrap(a.heading_rad + f * wrap(b.heading_rad - a.heading_rad))
                    } else {
                        dy.atan2(dx)
                    },
                    curvature_radpm: lerp(a.curvature_radpm, b.curvature_radpm),
                    speed_mps: lerp(a.speed_mps, b.speed_mps),
                    time_s: lerp(t0, t1),
                    accel_long_mps2: lerp(a.accel_long_mps2, b.accel_long_mps2),
                    accel_lat_mps2: lerp(a.accel_lat_mps2, b.accel_lat_mps2),
                    active_limit: a.active_limit,
                }
            })
            .collect();
        RacingLine {
            mode: self.mode,
            lap_time_s: self.lap_time_s,
            length_m: self.length_m,
            points,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_at_a_fixed_step_stays_on_the_circle_its_points_are_on() {
        // A flying lap on a circle of radius 50 m, 40 points: resampled at
        // 0.5 m (a tenth of the spacing) the points stay on the circle to
        // the Hermite curve's error, and their arc lengths are the steps.
        let (r, n) = (50.0, 40);
        let length = TAU * r;
        let points = (0..n)
            .map(|k| {
                let a = TAU * k as f64 / n as f64;
                RacingLinePoint {
                    s_m: r * a,
                    x_m: r * a.cos(),
                    y_m: r * a.sin(),
                    heading_rad: wrap(a + FRAC_PI_2),
                    curvature_radpm: 1.0 / r,
                    speed_mps: 10.0,
                    time_s: r * a / 10.0,
                    accel_long_mps2: 0.0,
                    accel_lat_mps2: 2.0,
                    active_limit: ActiveLimit::Grip,
                }
            })
            .collect();
        let line = RacingLine {
            mode: LapMode::Flying,
            lap_time_s: length / 10.0,
            length_m: length,
            points,
        };
        let stepped = line.resampled(0.5);
        assert_eq!(stepped.points.len(), (length / 0.5).ceil() as usize);
        for (k, p) in stepped.points.iter().enumerate() {
            assert!((p.s_m - 0.5 * k as f64).abs() < 1e-9);
            let off = p.x_m.hypot(p.y_m) - r;
            assert!(off.abs() < 2e-3, "point {k}: {off} m off the circle");
            let tangent = wrap(p.y_m.atan2(p.x_m) + FRAC_PI_2);
            assert!(wrap(p.heading_rad - tangent).abs() < 1e-3, "point {k}");
            assert!((p.time_s - p.s_m / 10.0).abs() < 1e-9);
        }
    }
    use crate::candidate::CandidateSpace;
    use crate::laptime::min_lap_time;
    use crate::track::Track;
    use crate::vehicle::Vehicle;

    #[test]
    fn csv_has_seven_columns_and_the_tum_heading_convention() {
        let t = Track::builtin("UCB").unwrap();
        let cs = CandidateSpace::for_track(&t).unwrap();
        let line = cs
            .line(&vec![0.0; cs.dim()], 100, LapMode::Standing)
            .unwrap();
        let prof = min_lap_time(&line.path(), &Vehicle::f110(), LapMode::Standing).unwrap();
        let rl = RacingLine::new(&line, &prof);
        let csv = rl.to_csv();
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some(CSV_HEADER));
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(';').map(|c| c.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 100);
        assert!(rows.iter().all(|r| r.len() == 7));
        // UCB starts along +x: heading 0, TUM psi = -pi/2.
        assert!(rl.points[0].heading_rad.abs() < 0.2);
        assert!((rows[0][3] + FRAC_PI_2).abs() < 0.2);
        // Arc length increases, speeds are those of the profile.
        assert!(rows.windows(2).all(|w| w[1][0] > w[0][0]));
        assert!((rows[50][5] - prof.speed_mps[50]).abs() < 1e-5);
        // The active limit is in the JSON only, as a lowercase string.
        let json = serde_json::to_value(&rl).unwrap();
        assert_eq!(
            json["points"][0]["active_limit"],
            serde_json::json!(prof.active_limit[0].as_str())
        );
        assert!(!csv.contains("grip") && !csv.contains("traction"));
        // A line stored before the field existed reads back without it.
        let mut old = json.clone();
        for p in old["points"].as_array_mut().unwrap() {
            p.as_object_mut().unwrap().remove("active_limit");
        }
        let back: RacingLine = serde_json::from_value(old).unwrap();
        assert_eq!(back.points[3].active_limit, ActiveLimit::None);
    }
}
