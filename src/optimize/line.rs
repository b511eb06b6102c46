//! The racing line handed to a team: the path with its speed profile, as JSON
//! and as the 7-column CSV of the TUM trajectory format.

use crate::candidate::CandidateLine;
use crate::geometry::SplinePoint;
use crate::laptime::{ActiveLimit, LapMode, SpeedProfile};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Header of the CSV format (TUM global trajectory format).
pub const CSV_HEADER: &str = "# s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2";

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
        let mut out = String::with_capacity(80 * (self.points.len() + 1));
        out.push_str(CSV_HEADER);
        out.push('\n');
        let row = |s_m: f64, p: &RacingLinePoint| {
            format!(
                "{:.6};{:.6};{:.6};{:.6};{:.6};{:.6};{:.6}\n",
                s_m,
                p.x_m,
                p.y_m,
                wrap(p.heading_rad - FRAC_PI_2),
                p.curvature_radpm,
                p.speed_mps,
                p.accel_long_mps2
            )
        };
        for p in &self.points {
            out.push_str(&row(p.s_m, p));
        }
        // A flying lap closes the loop as TUM's traj_race_cl does: the first
        // point again at s = lap length.
        if let (LapMode::Flying, Some(first)) = (self.mode, self.points.first()) {
            out.push_str(&row(self.length_m, first));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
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
