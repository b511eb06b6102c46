//! A team's car as TU Munich describes it: a ggv diagram (`ggv.csv`:
//! speed, largest longitudinal and lateral acceleration) and the
//! machine's acceleration limit (`ax_max_machines.csv`: speed, largest
//! driving acceleration), read onto the point mass of [`Vehicle`] through
//! the speed-dependent terms Algorithm 1 already has: the grip as
//! mu (g + 0.5 rho c_l_a v^2 / m) on each axis (a diagram constant in
//! speed is exact, one that grows with v^2 is exact, others are fitted by
//! least squares), and the machine as min(F / m, P / (m v)) (a driving
//! force, then a power). Only the rows the car drives count (speeds up to
//! its `v_max`); the worst error over them is reported, so that a diagram
//! the point mass cannot follow is seen.
//!
//! What the point mass does not follow: TU Munich's velocity-profile
//! calculator (`trajectory_planning_helpers.calc_vel_profile`) combines the two
//! accelerations by `dyn_model_exp` (TUM's default 1.0, a diamond
//! |ax|/ax_max + |ay|/ay_max <= 1, where Algorithm 1 has the ellipse of
//! exponent 2; the exponent is in TUM's `racecar.ini`, not in these files:
//! a car on TUM's default sets the vehicle field `combined_grip` to
//! `"diamond"`, [`super::CombinedGrip::Diamond`]), and its machine limit is
//! a table, where a power falls as 1/v (TUM's default table falls faster
//! above 40 m/s).
//! docs/tum-comparison.md measures what each costs.
//!
//! Reference: TUM FTM, global_racetrajectory_optimization,
//! `inputs/veh_dyn_info/` (the files' layout).

use super::{Vehicle, VehicleError};

/// How closely the vehicle follows the files (m/s^2): the worst error over
/// the rows the car can drive (speeds up to `top_speed_mps`).
#[derive(Clone, Debug, PartialEq)]
pub struct GgvFit {
    /// Worst error of the longitudinal grip.
    pub ax_error_mps2: f64,
    /// Worst error of the lateral grip.
    pub ay_error_mps2: f64,
    /// Worst error of the machine's acceleration.
    pub machine_error_mps2: f64,
    /// The fastest speed fitted (m/s): the vehicle's `v_max`, else the
    /// last row of the shorter table.
    pub top_speed_mps: f64,
}

/// Rows of numbers of a TUM vehicle file (`#` comments and blank lines
/// skipped), each with `columns` values; `field` names the file in errors.
fn rows(text: &str, columns: usize, field: &'static str) -> Result<Vec<Vec<f64>>, VehicleError> {
    let bad = |value| VehicleError { field, value };
    let mut out = Vec::new();
    for line in text.lines().map(str::trim) {
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let row: Vec<f64> = line
            .split([',', ';'])
            .map(|c| c.trim().parse::<f64>().map_err(|_| bad(f64::NAN)))
            .collect::<Result<_, _>>()?;
        if row.len() != columns {
            return Err(bad(row.len() as f64));
        }
        if let Some(&x) = row.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
            return Err(bad(x));
        }
        out.push(row);
    }
    if out.len() < 2 {
        return Err(bad(out.len() as f64));
    }
    Ok(out)
}

/// Least squares of y = a + b x: (a, b).
fn line_fit(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxx: f64 = x.iter().map(|v| (v - mx) * (v - mx)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (my - b * mx, b)
}

/// The rows of a table the car can drive: those up to `top` (m/s).
fn driven(rows: &[Vec<f64>], top: f64) -> Vec<Vec<f64>> {
    rows.iter().filter(|r| r[0] <= top).cloned().collect()
}

impl Vehicle {
    /// This vehicle (its mass, axles, drag, top speed, width) with the
    /// grip of the ggv diagram `ggv_csv` and the driving limit of
    /// `machines_csv` (TU Munich's files; module docs), and how closely it
    /// follows them. Both tables are fitted over the rows the car can
    /// drive: up to its `v_max`, else up to the last row of the shorter
    /// table (speeds must increase from row to row, one row at least up
    /// to the top speed). The error names the file (`ggv` or
    /// `ax_max_machines`) of a malformed table.
    pub fn with_ggv(
        &self,
        ggv_csv: &str,
        machines_csv: &str,
    ) -> Result<(Vehicle, GgvFit), VehicleError> {
        let ggv = rows(ggv_csv, 3, "ggv")?;
        let machines = rows(machines_csv, 2, "ax_max_machines")?;
        for (table, field) in [(&ggv, "ggv"), (&machines, "ax_max_machines")] {
            if let Some(w) = table.windows(2).find(|w| w[1][0] <= w[0][0]) {
                return Err(VehicleError {
                    field,
                    value: w[1][0],
                });
            }
        }
        let last = |t: &[Vec<f64>]| t[t.len() - 1][0];
        let top = self
            .v_max
            .unwrap_or_else(|| last(&ggv).min(last(&machines)));
        let (ggv, machines) = (driven(&ggv, top), driven(&machines, top));
        if ggv.is_empty() || machines.is_empty() {
            return Err(VehicleError {
                field: if ggv.is_empty() {
                    "ggv"
                } else {
                    "ax_max_machines"
                },
                value: top,
            });
        }
        let grid: Vec<f64> = ggv.iter().map(|r| r[0]).collect();
        let v2: Vec<f64> = grid.iter().map(|v| v * v).collect();
        let ax: Vec<f64> = ggv.iter().map(|r| r[1]).collect();
        let ay: Vec<f64> = ggv.iter().map(|r| r[2]).collect();
        // a(v) = mu g + mu k v^2, with one k = 0.5 rho c_l_a / m for both
        // axes: the mean of the two fits' k.
        let (ax0, ax_slope) = line_fit(&v2, &ax);
        let (ay0, ay_slope) = line_fit(&v2, &ay);
        if !(ax0 > 0.0 && ay0 > 0.0) {
            return Err(VehicleError {
                field: "ggv",
                value: ax0.min(ay0),
            });
        }
        let k = (0.5 * (ax_slope / ax0 + ay_slope / ay0)).max(0.0);
        let g = self.g;
        let (mu_long, mu_lat) = (ax0 / g, ay0 / g);
        let rho = self.air_density();
        let c_l_a = (k > 1e-12).then(|| 2.0 * self.mass * k * g / rho);
        let grip = |mu: f64, v: f64| mu * (g + k * g * v * v);
        // The machine: F / m from the slowest row, P / m by least squares
        // of P / (m v) over the rows below F / m.
        let f_per_m = machines[0][1];
        let table: Vec<(f64, f64)> = machines.iter().map(|r| (r[0], r[1])).collect();
        let fall: Vec<&(f64, f64)> = table
            .iter()
            .filter(|(v, a)| *v > 0.0 && *a < f_per_m - 1e-9)
            .collect();
        let p_per_m = (!fall.is_empty()).then(|| {
            let num: f64 = fall.iter().map(|(v, a)| a / v).sum();
            let den: f64 = fall.iter().map(|(v, _)| 1.0 / (v * v)).sum();
            num / den
        });
        let machine = |v: f64| match p_per_m {
            Some(p) if v > 0.0 => f_per_m.min(p / v),
            _ => f_per_m,
        };
        let worst = |it: &mut dyn Iterator<Item = f64>| it.fold(0.0f64, |m, e| m.max(e.abs()));
        let fit = GgvFit {
            ax_error_mps2: worst(&mut grid.iter().zip(&ax).map(|(&v, a)| grip(mu_long, v) - a)),
            ay_error_mps2: worst(&mut grid.iter().zip(&ay).map(|(&v, a)| grip(mu_lat, v) - a)),
            machine_error_mps2: worst(&mut table.iter().map(|&(v, a)| machine(v) - a)),
            top_speed_mps: top,
        };
        let vehicle = Vehicle {
            mu: mu_long.max(mu_lat),
            mu_long: Some(mu_long),
            mu_lat: Some(mu_lat),
            c_l_a,
            drive_force_max: Some(self.mass * f_per_m),
            power_max: p_per_m.map(|p| self.mass * p),
            source: Some(format!(
                "{} with a ggv diagram (mu_long {mu_long:.4}, mu_lat {mu_lat:.4}) and the machine's limit ({:.0} N, {})",
                self.name,
                self.mass * f_per_m,
                p_per_m.map_or("no power limit".to_string(), |p| format!("{:.0} W", self.mass * p))
            )),
            ..self.clone()
        };
        vehicle.validate()?;
        Ok((vehicle, fit))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laptime::{min_lap_time, LapMode};

    fn base() -> Vehicle {
        Vehicle::new("car", 1200.0, 1.5, 1.5).unwrap()
    }

    #[test]
    fn a_constant_ggv_is_a_friction_ellipse_and_the_machine_a_force_then_a_power() {
        // TU Munich's default layout: 12 m/s^2 both ways at every speed; a
        // machine of 5.3 m/s^2 up to 36 m/s, then a power of 1200 kg x
        // 5.3 x 36 W: both recovered exactly.
        let ggv: String = (0..10).map(|i| format!("{},12.0,11.0\n", 8 * i)).collect();
        let p = 5.3 * 36.0;
        let machines: String = (0..19)
            .map(|i| {
                let v = 4.0 * i as f64;
                format!("{v},{}\n", if v <= 36.0 { 5.3 } else { p / v })
            })
            .collect();
        let (v, fit) = base()
            .with_ggv(
                &format!("# v_mps,ax_max_mps2,ay_max_mps2\n{ggv}"),
                &machines,
            )
            .unwrap();
        assert!((v.friction_long() * 9.81 - 12.0).abs() < 1e-9);
        assert!((v.friction_lat() * 9.81 - 11.0).abs() < 1e-9);
        assert_eq!(v.c_l_a, None);
        assert!((v.drive_force_max.unwrap() - 1200.0 * 5.3).abs() < 1e-6);
        assert!((v.power_max.unwrap() - 1200.0 * p).abs() < 1e-6);
        assert!(fit.ax_error_mps2 < 1e-9 && fit.ay_error_mps2 < 1e-9);
        assert!(fit.machine_error_mps2 < 1e-9);
        // A circle at the ggv's lateral limit: v^2 / r = 11 m/s^2.
        let r = 50.0;
        let circle: Vec<[f64; 2]> = (0..400)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / 400.0;
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        let lap = min_lap_time(&circle, &v, LapMode::Flying)
            .unwrap()
            .lap_time_s;
        let exact = std::f64::consts::TAU * r / (11.0f64 * r).sqrt();
        assert!((lap - exact).abs() < 1e-3 * exact, "{lap} vs {exact}");
    }

    #[test]
    fn a_ggv_that_grows_with_the_squared_speed_is_downforce() {
        // a(v) = mu (g + 0.5 rho c_l_a v^2 / m) with a known c_l_a.
        let c_l_a = 2.5;
        let k = 0.5 * 1.225 * c_l_a / 1200.0;
        let ggv: String = (0..10)
            .map(|i| {
                let v = 8.0 * i as f64;
                let g = 9.81 + k * v * v;
                format!("{v},{},{}\n", 1.1 * g, 1.3 * g)
            })
            .collect();
        let (v, fit) = base().with_ggv(&ggv, "0,5\n80,5\n").unwrap();
        assert!((v.c_l_a.unwrap() - c_l_a).abs() < 1e-6, "{:?}", v.c_l_a);
        assert!((v.friction_long() - 1.1).abs() < 1e-9);
        assert!(fit.ay_error_mps2 < 1e-9);
        assert_eq!(v.power_max, None);
    }

    /// The machine's acceleration of a fitted vehicle at speed v (m/s^2).
    fn machine_of(v: &Vehicle, speed: f64) -> f64 {
        let f = v.drive_force_max.unwrap();
        v.power_max.map_or(f, |p| f.min(p / speed)) / v.mass
    }

    #[test]
    fn rows_beyond_the_top_speed_do_not_count() {
        // A force then a power up to 40 m/s, nonsense beyond: with a top
        // speed of 40 the fit is exact; without one it is not.
        let p = 5.0 * 30.0;
        let machines: String = (0..16)
            .map(|i| {
                let v = 4.0 * i as f64;
                let a = if v > 40.0 { 0.2 } else { 5.0f64.min(p / v) };
                format!("{v},{a}\n")
            })
            .collect();
        let ggv = "0,12,12\n60,12,12\n";
        let capped = Vehicle {
            v_max: Some(40.0),
            ..base()
        };
        let (v, fit) = capped.with_ggv(ggv, &machines).unwrap();
        assert!((v.power_max.unwrap() - 1200.0 * p).abs() < 1e-6);
        assert!(fit.machine_error_mps2 < 1e-9, "{fit:?}");
        assert_eq!(fit.top_speed_mps, 40.0);
        let (_, open) = base().with_ggv(ggv, &machines).unwrap();
        assert_eq!(open.top_speed_mps, 60.0);
        assert!(open.machine_error_mps2 > 0.5, "{open:?}");
    }

    #[test]
    fn the_reported_error_is_the_worst_driven_row_and_the_power_is_least_squares() {
        // A table shaped like TU Munich's default (flat, then falling
        // faster than 1/v), on a car with a top speed of 70 m/s.
        let table: Vec<[f64; 2]> = (0..19)
            .map(|i| {
                let v = 4.0 * i as f64;
                let a = if v <= 36.0 {
                    5.3
                } else {
                    5.3 * 36.0 / v - 0.0015 * (v - 36.0) * (v - 36.0)
                };
                [v, a]
            })
            .collect();
        let text: String = table
            .iter()
            .map(|r| format!("{},{}\n", r[0], r[1]))
            .collect();
        let car = Vehicle {
            v_max: Some(70.0),
            ..base()
        };
        let (v, fit) = car.with_ggv("0,12,12\n72,12,12\n", &text).unwrap();
        // Independent: the rows up to the top speed, and none beyond.
        let driven: Vec<[f64; 2]> = table.iter().copied().filter(|r| r[0] <= 70.0).collect();
        let seen = driven
            .iter()
            .map(|r| (machine_of(&v, r[0]) - r[1]).abs())
            .fold(0.0f64, f64::max);
        assert!(
            (seen - fit.machine_error_mps2).abs() < 1e-12,
            "{seen} vs {fit:?}"
        );
        assert!(seen > 0.3, "the table falls faster than 1/v: {seen}");
        // The power minimises the squared error over the falling rows: 1 %
        // either way is worse.
        let sse = |p: f64| -> f64 {
            driven
                .iter()
                .filter(|r| r[1] < 5.3 - 1e-9)
                .map(|r| (p / (1200.0 * r[0]) - r[1]).powi(2))
                .sum()
        };
        let p = v.power_max.unwrap();
        assert!(sse(p) < sse(1.01 * p) && sse(p) < sse(0.99 * p));
        assert!((v.drive_force_max.unwrap() - 1200.0 * 5.3).abs() < 1e-9);
    }

    #[test]
    fn malformed_files_name_the_file() {
        let e = base().with_ggv("0,12\n", "0,5\n10,5\n").unwrap_err();
        assert_eq!(e.field, "ggv");
        let e = base().with_ggv("0,12,12\n8,12,12\n", "0,x\n").unwrap_err();
        assert_eq!(e.field, "ax_max_machines");
        // Speeds must increase from row to row.
        let e = base()
            .with_ggv("0,12,12\n8,12,12\n8,11,11\n", "0,5\n10,5\n")
            .unwrap_err();
        assert_eq!(e.field, "ggv");
        let e = base()
            .with_ggv("0,12,12\n8,12,12\n", "10,5\n0,5\n")
            .unwrap_err();
        assert_eq!(e.field, "ax_max_machines");
    }
}
