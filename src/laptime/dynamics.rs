//! The car on one path segment, in one place: the forces it needs to follow
//! the path at the squared path speeds b_j, b_{j+1} at the segment's ends,
//! the constraints they must meet, and which of them holds the car.
//!
//! On segment j, with S'_j, S''_j from [`super::PathDerivatives`] and
//! s = |S'_j| (metres per unit theta):
//! - the squared speed at the midpoint is v^2 = s^2 (b_j + b_{j+1}) / 2;
//! - the acceleration is `R(phi_j)^T (S'_j (b_{j+1} - b_j) / (2 d) + S''_j
//!   (b_j + b_{j+1}) / 2)` (Lipp & Boyd 2014, eq. 11);
//! - the tyres provide m a plus the drag 0.5 rho c_d_a v^2 along the path;
//! - the normal force is m g + 0.5 rho c_l_a v^2.
//!
//! All of these are linear (affine) in b, so every constraint below is a
//! linear inequality or a second-order cone in b:
//! - friction ellipse: ||(F_long / mu_long, F_lat / mu_lat)|| <= N;
//! - for a vehicle whose `combined_grip` is the diamond, also the four
//!   linear rows +-F_long / mu_long +- F_lat / mu_lat <= N (the diamond lies
//!   inside the ellipse, so the ellipse is then redundant);
//! - rear-axle traction: F_long <= lf / (lf + lr) mu_long N;
//! - engine and brakes: F_long <= drive_force_max, -F_long <= brake_force_max;
//! - top speed at both ends: s^2 b <= v_max^2;
//! - power F_long v <= P, not convex: F_long <= P / (s sqrt(b_mid)) is
//!   replaced by its tangent at a given b_mid^k, which lies below the
//!   (convex) right-hand side, so the row is a restriction of the true one.
//!
//! Rows are divided by forces of their own order (mu m g) so that the
//! program's data is of order one. Everything is generic over [`Scalar`] so
//! that the same code gives the rows (f64) and their derivatives with
//! respect to S'_j and S''_j ([`Dual`]) for the exact gradient: a new term
//! added here is in the gradient too.
//!
//! Reference: T. Lipp and S. Boyd, "Minimum-time speed optimisation over a
//! fixed path", International Journal of Control 87(6), 2014, section 4.

use crate::vehicle::{CombinedGrip, Vehicle};
use serde::{Deserialize, Serialize};
use std::ops::{Add, Div, Mul, Neg, Sub};

/// Which constraint holds the car on a segment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActiveLimit {
    /// The friction circle (ellipse) of the tyres.
    Grip,
    /// The friction diamond of the tyres (a vehicle with `combined_grip`
    /// diamond): |F_long| / mu_long + |F_lat| / mu_lat = N.
    Diamond,
    /// The grip of the driven rear axle.
    Traction,
    /// The engine's largest driving force.
    Drive,
    /// The engine's power.
    Power,
    /// The brakes' largest force.
    Brake,
    /// The top speed.
    TopSpeed,
    /// None within the tolerance (a transition between two limits).
    None,
}

impl ActiveLimit {
    /// Every limit, in the order of preference when several hold at once.
    pub const ALL: [ActiveLimit; 8] = [
        ActiveLimit::TopSpeed,
        ActiveLimit::Power,
        ActiveLimit::Drive,
        ActiveLimit::Brake,
        ActiveLimit::Traction,
        ActiveLimit::Grip,
        ActiveLimit::Diamond,
        ActiveLimit::None,
    ];

    /// The lowercase name used in the JSON outputs.
    pub fn as_str(self) -> &'static str {
        match self {
            ActiveLimit::Grip => "grip",
            ActiveLimit::Diamond => "diamond",
            ActiveLimit::Traction => "traction",
            ActiveLimit::Drive => "drive",
            ActiveLimit::Power => "power",
            ActiveLimit::Brake => "brake",
            ActiveLimit::TopSpeed => "top_speed",
            ActiveLimit::None => "none",
        }
    }
}

/// A number the dynamics can be computed in: f64, or a [`Dual`] carrying
/// derivatives.
pub(super) trait Scalar:
    Copy
    + From<f64>
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// sqrt(self^2 + other^2).
    fn hypot(self, other: Self) -> Self;
}

impl Scalar for f64 {
    fn hypot(self, other: f64) -> f64 {
        f64::hypot(self, other)
    }
}

/// A value with its derivatives with respect to (S'_x, S'_y, S''_x, S''_y)
/// of one segment (forward-mode automatic differentiation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Dual {
    /// The value.
    pub v: f64,
    /// Its partial derivatives.
    pub d: [f64; 4],
}

impl Dual {
    /// The k-th independent variable with value v.
    pub fn var(v: f64, k: usize) -> Dual {
        let mut d = [0.0; 4];
        d[k] = 1.0;
        Dual { v, d }
    }

    fn map(self, v: f64, slope: f64) -> Dual {
        Dual {
            v,
            d: self.d.map(|x| slope * x),
        }
    }
}

impl From<f64> for Dual {
    fn from(v: f64) -> Dual {
        Dual { v, d: [0.0; 4] }
    }
}

impl Add for Dual {
    type Output = Dual;
    fn add(self, o: Dual) -> Dual {
        Dual {
            v: self.v + o.v,
            d: std::array::from_fn(|k| self.d[k] + o.d[k]),
        }
    }
}

impl Sub for Dual {
    type Output = Dual;
    fn sub(self, o: Dual) -> Dual {
        Dual {
            v: self.v - o.v,
            d: std::array::from_fn(|k| self.d[k] - o.d[k]),
        }
    }
}

// The product and quotient rules mix the operators.
#[allow(clippy::suspicious_arithmetic_impl)]
impl Mul for Dual {
    type Output = Dual;
    fn mul(self, o: Dual) -> Dual {
        Dual {
            v: self.v * o.v,
            d: std::array::from_fn(|k| self.d[k] * o.v + self.v * o.d[k]),
        }
    }
}

#[allow(clippy::suspicious_arithmetic_impl)]
impl Div for Dual {
    type Output = Dual;
    fn div(self, o: Dual) -> Dual {
        let q = self.v / o.v;
        Dual {
            v: q,
            d: std::array::from_fn(|k| (self.d[k] - q * o.d[k]) / o.v),
        }
    }
}

impl Neg for Dual {
    type Output = Dual;
    fn neg(self) -> Dual {
        self.map(-self.v, -1.0)
    }
}

impl Scalar for Dual {
    fn hypot(self, other: Dual) -> Dual {
        let h = self.v.hypot(other.v);
        Dual {
            v: h,
            d: std::array::from_fn(|k| (self.v * self.d[k] + other.v * other.d[k]) / h),
        }
    }
}

/// The geometry of one segment: S'_j, S''_j and the theta step d.
#[derive(Clone, Copy, Debug)]
pub(super) struct Segment<T> {
    /// S'_j.
    pub d1: [T; 2],
    /// S''_j.
    pub d2: [T; 2],
    /// The theta step.
    pub d: f64,
}

/// A linear form c0 b_j + c1 b_{j+1} in the squared path speeds at the ends
/// of a segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Form<T> {
    /// Coefficient of b_j.
    pub c0: T,
    /// Coefficient of b_{j+1}.
    pub c1: T,
}

impl<T: Scalar> Form<T> {
    fn scale(self, k: T) -> Form<T> {
        Form {
            c0: self.c0 * k,
            c1: self.c1 * k,
        }
    }

    fn plus(self, o: Form<T>) -> Form<T> {
        Form {
            c0: self.c0 + o.c0,
            c1: self.c1 + o.c1,
        }
    }

    /// The form's value at (b_j, b_{j+1}).
    pub fn at(self, b0: f64, b1: f64) -> T {
        self.c0 * T::from(b0) + self.c1 * T::from(b1)
    }
}

/// What the car does on a segment, each linear in (b_j, b_{j+1}).
#[derive(Clone, Copy, Debug)]
pub(super) struct SegmentForces<T> {
    /// |S'_j| (m per unit theta).
    pub speed_scale: T,
    /// Squared speed at the midpoint (m^2/s^2).
    pub speed2: Form<T>,
    /// Longitudinal acceleration (m/s^2).
    pub accel_long: Form<T>,
    /// Lateral acceleration, positive to the left (m/s^2).
    pub accel_lat: Form<T>,
    /// Longitudinal tyre force: m a_long plus the drag (N).
    pub force_long: Form<T>,
    /// Lateral tyre force (N).
    pub force_lat: Form<T>,
    /// Downforce (N): the normal force is m g plus this.
    pub downforce: Form<T>,
}

/// The forces on a segment (module docs).
pub(super) fn forces<T: Scalar>(vehicle: &Vehicle, seg: &Segment<T>) -> SegmentForces<T> {
    let [dx, dy] = seg.d1;
    let [ddx, ddy] = seg.d2;
    // In the order of the paper's code (and of this crate before the vehicle
    // terms), so that the paper's cars get the very same program.
    let len = dx.hypot(dy);
    let (t0, t1) = (dx / len, dy / len);
    let tang = t0 * ddx + t1 * ddy;
    let norm = -t1 * ddx + t0 * ddy;
    let half = T::from(0.5);
    let v = len / T::from(2.0 * seg.d);
    let accel_long = Form {
        c0: half * tang - v,
        c1: half * tang + v,
    };
    let accel_lat = Form {
        c0: half * norm,
        c1: half * norm,
    };
    let s2 = half * len * len;
    let speed2 = Form { c0: s2, c1: s2 };
    let m = T::from(vehicle.mass);
    let mut force_long = accel_long.scale(m);
    if vehicle.c_d_a.is_some() {
        force_long = force_long.plus(speed2.scale(T::from(vehicle.drag_per_speed2())));
    }
    SegmentForces {
        speed_scale: len,
        speed2,
        accel_long,
        accel_lat,
        force_long,
        force_lat: accel_lat.scale(m),
        downforce: speed2.scale(T::from(vehicle.downforce_per_speed2())),
    }
}

/// A linear row `form(b~) <= rhs`, normalised, in b~ = b / beta.
#[derive(Clone, Copy, Debug)]
pub(super) struct LinearRow<T> {
    /// The limit the row stands for.
    pub limit: ActiveLimit,
    /// Its left-hand side.
    pub form: Form<T>,
    /// Its right-hand side.
    pub rhs: T,
}

/// The friction ellipse as a cone: `||(long(b), lat(b))|| <= 1 + normal(b)`,
/// normalised by mu_long m g, mu_lat m g and m g.
#[derive(Clone, Copy, Debug)]
pub(super) struct EllipseRow<T> {
    /// F_long / (mu_long m g).
    pub long: Form<T>,
    /// F_lat / (mu_lat m g).
    pub lat: Form<T>,
    /// Downforce / (m g).
    pub normal: Form<T>,
}

/// The friction ellipse of a segment, as forms in b~ = b / beta.
pub(super) fn ellipse_row<T: Scalar>(
    vehicle: &Vehicle,
    f: &SegmentForces<T>,
    beta: f64,
) -> EllipseRow<T> {
    let weight = vehicle.mass * vehicle.g;
    let long_unit = vehicle.friction_long() * vehicle.mass * vehicle.g;
    let lat_unit = vehicle.friction_lat() * vehicle.mass * vehicle.g;
    EllipseRow {
        long: scaled_long(vehicle, f, beta, long_unit),
        lat: f.accel_lat.scale(T::from(beta * vehicle.mass / lat_unit)),
        normal: f.downforce.scale(T::from(beta / weight)),
    }
}

/// The linear rows of a segment in b~ = b / beta, always in the same order for one vehicle:
/// traction, then drive, brake and the power tangent at `power_tangent`
/// (b_mid^k), each where the vehicle has it (power only with a tangent
/// point), then for a diamond vehicle the diamond's four rows
/// `+-long +- lat <= 1 + normal` in the normalisation of [`ellipse_row`].
/// The top speed is a row of a point: [`top_speed_coefficient`].
pub(super) fn linear_rows<T: Scalar>(
    vehicle: &Vehicle,
    f: &SegmentForces<T>,
    beta: f64,
    power_tangent: Option<f64>,
    out: &mut Vec<LinearRow<T>>,
) {
    out.clear();
    let long_unit = vehicle.friction_long() * vehicle.mass * vehicle.g;
    let long = scaled_long(vehicle, f, beta, long_unit);
    // Rear-axle traction: F_long <= share mu_long (m g + downforce); the
    // right-hand side as the paper's code computes it.
    let share = (long_unit * vehicle.lf / (vehicle.lf + vehicle.lr)) / long_unit;
    let mut traction = long;
    if vehicle.c_l_a.is_some() {
        let k = vehicle.rear_share() * beta / (vehicle.mass * vehicle.g);
        traction = traction.plus(f.downforce.scale(T::from(-k)));
    }
    out.push(LinearRow {
        limit: ActiveLimit::Traction,
        form: traction,
        rhs: T::from(share),
    });
    if let Some(fd) = vehicle.drive_force_max {
        out.push(LinearRow {
            limit: ActiveLimit::Drive,
            form: long,
            rhs: T::from(fd / long_unit),
        });
    }
    if let Some(fb) = vehicle.brake_force_max {
        out.push(LinearRow {
            limit: ActiveLimit::Brake,
            form: long.scale(T::from(-1.0)),
            rhs: T::from(fb / long_unit),
        });
    }
    if let (Some(p), Some(bk)) = (vehicle.power_max, power_tangent) {
        // F_long <= g(b_mid) = P / (s sqrt(b_mid)) by its tangent at bk:
        // g(bk) (3/2 - b_mid / (2 bk)).
        let g_k = T::from(p / (long_unit * bk.sqrt())) / f.speed_scale;
        let slope = g_k * T::from(0.25 * beta / bk);
        out.push(LinearRow {
            limit: ActiveLimit::Power,
            form: Form {
                c0: long.c0 + slope,
                c1: long.c1 + slope,
            },
            rhs: g_k * T::from(1.5),
        });
    }
    if vehicle.combined_grip == CombinedGrip::Diamond {
        let e = ellipse_row(vehicle, f, beta);
        let minus_normal = e.normal.scale(T::from(-1.0));
        for (sl, sa) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
            out.push(LinearRow {
                limit: ActiveLimit::Diamond,
                form: e
                    .long
                    .scale(T::from(sl))
                    .plus(e.lat.scale(T::from(sa)))
                    .plus(minus_normal),
                rhs: T::from(1.0),
            });
        }
    }
}

/// F_long / (mu_long m g) as a form in b~ = b / beta: beta m / (mu_long m
/// g) times the acceleration (the paper's code's factor and order), plus
/// the drag.
fn scaled_long<T: Scalar>(
    vehicle: &Vehicle,
    f: &SegmentForces<T>,
    beta: f64,
    long_unit: f64,
) -> Form<T> {
    let mut long = f.accel_long.scale(T::from(beta * vehicle.mass / long_unit));
    if vehicle.c_d_a.is_some() {
        long = long.plus(
            f.speed2
                .scale(T::from(beta * vehicle.drag_per_speed2() / long_unit)),
        );
    }
    long
}

/// The top speed at a point, v_p = s_p sqrt(b_p) <= v_max with s_p the
/// point's speed scale (the mean |S'| of the segments either side, as the
/// reported speed): the row `c b_p <= 1` has c = s_p^2 / v_max^2.
pub fn top_speed_coefficient(v_max: f64, point_scale: f64) -> f64 {
    point_scale * point_scale / (v_max * v_max)
}

/// Whether a segment of curvature `curvature` (1/m) bounds the speed of a
/// flying lap: by the top speed, by drag against a drive force, power or
/// traction cap that downforce cannot outgrow, or by a corner whose
/// centripetal force grows faster than the grip downforce adds
/// (m |kappa| > mu_lat 0.5 rho c_l_a). On a flying lap one such segment
/// bounds every speed (a finite distance from it at finite acceleration);
/// with none the program is unbounded.
pub(super) fn bounds_speed(vehicle: &Vehicle, curvature: f64) -> bool {
    let drag = vehicle.drag_per_speed2();
    let downforce = vehicle.downforce_per_speed2();
    let longitudinal = drag > 0.0
        && (vehicle.drive_force_max.is_some()
            || vehicle.power_max.is_some()
            || drag > vehicle.rear_share() * vehicle.friction_long() * downforce);
    vehicle.v_max.is_some()
        || longitudinal
        || vehicle.mass * curvature.abs() > vehicle.friction_lat() * downforce
}

/// Relative tolerance within which a limit counts as active.
pub const ACTIVE_TOLERANCE: f64 = 1e-3;

/// The limit that holds the car on a segment at (b_j, b_{j+1}): the first of
/// [`ActiveLimit::ALL`] met within [`ACTIVE_TOLERANCE`]; `end_speeds` are
/// the speeds at its two points (m/s).
pub(super) fn classify(
    vehicle: &Vehicle,
    f: &SegmentForces<f64>,
    (b0, b1): (f64, f64),
    end_speeds: [f64; 2],
) -> ActiveLimit {
    let tight = |value: f64, limit: f64| value >= limit * (1.0 - ACTIVE_TOLERANCE);
    let long = f.force_long.at(b0, b1);
    let lat = f.force_lat.at(b0, b1);
    let normal = vehicle.mass * vehicle.g + f.downforce.at(b0, b1);
    let v = f.speed2.at(b0, b1).sqrt();
    let checks = [
        (
            ActiveLimit::TopSpeed,
            vehicle
                .v_max
                .is_some_and(|vm| tight(end_speeds[0].max(end_speeds[1]), vm)),
        ),
        (
            ActiveLimit::Power,
            vehicle.power_max.is_some_and(|p| tight(long * v, p)),
        ),
        (
            ActiveLimit::Drive,
            vehicle.drive_force_max.is_some_and(|fd| tight(long, fd)),
        ),
        (
            ActiveLimit::Brake,
            vehicle.brake_force_max.is_some_and(|fb| tight(-long, fb)),
        ),
        (
            ActiveLimit::Traction,
            tight(
                long,
                vehicle.rear_share() * vehicle.friction_long() * normal,
            ),
        ),
        (
            ActiveLimit::Grip,
            vehicle.combined_grip == CombinedGrip::Ellipse
                && tight(
                    (long / vehicle.friction_long()).hypot(lat / vehicle.friction_lat()),
                    normal,
                ),
        ),
        (
            ActiveLimit::Diamond,
            vehicle.combined_grip == CombinedGrip::Diamond
                && tight(
                    long.abs() / vehicle.friction_long() + lat.abs() / vehicle.friction_lat(),
                    normal,
                ),
        ),
    ];
    checks
        .iter()
        .find(|(_, hit)| *hit)
        .map_or(ActiveLimit::None, |(limit, _)| *limit)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dual_numbers_differentiate_the_segment_forces() {
        // Forward mode against a central difference on a GT car's rows.
        let veh = Vehicle::preset("gt").unwrap();
        let base = [12.0, -3.0, 40.0, 25.0];
        let seg = |x: [f64; 4]| Segment {
            d1: [x[0], x[1]],
            d2: [x[2], x[3]],
            d: 0.01,
        };
        let dual = Segment {
            d1: [Dual::var(base[0], 0), Dual::var(base[1], 1)],
            d2: [Dual::var(base[2], 2), Dual::var(base[3], 3)],
            d: 0.01,
        };
        let (b0, b1) = (40.0, 44.0);
        let mut rows = Vec::new();
        let fd = forces(&veh, &dual);
        linear_rows(&veh, &fd, 1.0, Some(41.0), &mut rows);
        let exact: Vec<Dual> = rows.iter().map(|r| r.form.at(b0, b1) - r.rhs).collect();
        for k in 0..4 {
            let h = 1e-6;
            let value = |sign: f64| {
                let mut x = base;
                x[k] += sign * h;
                let f = forces(&veh, &seg(x));
                let mut rows = Vec::new();
                linear_rows(&veh, &f, 1.0, Some(41.0), &mut rows);
                rows.iter()
                    .map(|r| r.form.at(b0, b1) - r.rhs)
                    .collect::<Vec<f64>>()
            };
            let (up, down) = (value(1.0), value(-1.0));
            for (i, e) in exact.iter().enumerate() {
                let numeric = (up[i] - down[i]) / (2.0 * h);
                assert!(
                    (numeric - e.d[k]).abs() <= 1e-6 * (1.0 + numeric.abs()),
                    "row {i} variable {k}: {} vs {numeric}",
                    e.d[k]
                );
            }
        }
        assert_eq!(rows.len(), 4, "traction, drive, brake, power");
    }

    #[test]
    fn the_diamonds_rows_are_its_four_sides_in_the_ellipses_normalisation() {
        // A GT car on the diamond at (b_j, b_{j+1}): each row's value is
        // (+-F_long / mu_long +- F_lat / mu_lat - downforce) / (m g) from the forces.
        let veh = Vehicle {
            combined_grip: CombinedGrip::Diamond,
            ..Vehicle::preset("gt").unwrap()
        };
        let seg = Segment {
            d1: [12.0, -3.0],
            d2: [40.0, 25.0],
            d: 0.01,
        };
        let f = forces(&veh, &seg);
        let mut rows = Vec::new();
        linear_rows(&veh, &f, 2.0, Some(41.0), &mut rows);
        assert_eq!(rows.len(), 8, "traction, drive, brake, power, four sides");
        let (b0, b1) = (20.0, 22.0);
        let long = f.force_long.at(2.0 * b0, 2.0 * b1) / veh.friction_long();
        let lat = f.force_lat.at(2.0 * b0, 2.0 * b1) / veh.friction_lat();
        let down = f.downforce.at(2.0 * b0, 2.0 * b1);
        let weight = veh.mass * veh.g;
        let sides = [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)];
        for (row, (sl, sa)) in rows[4..].iter().zip(sides) {
            assert_eq!(row.limit, ActiveLimit::Diamond);
            let expect = (sl * long + sa * lat - down) / weight;
            let got = row.form.at(b0, b1);
            assert!(
                (got - expect).abs() < 1e-12 * (1.0 + expect.abs()),
                "{got} {expect}"
            );
            assert_eq!(row.rhs, 1.0);
        }
        // The ellipse vehicle's rows are unchanged.
        linear_rows(
            &Vehicle::preset("gt").unwrap(),
            &f,
            2.0,
            Some(41.0),
            &mut rows,
        );
        assert_eq!(rows.len(), 4);
    }

    #[test]
    fn limits_serialise_as_their_lowercase_names() {
        for limit in ActiveLimit::ALL {
            let json = serde_json::to_value(limit).unwrap();
            assert_eq!(json, serde_json::json!(limit.as_str()));
            assert_eq!(limit.as_str(), limit.as_str().to_lowercase());
        }
    }

    #[test]
    fn the_power_tangent_lies_below_the_power_curve_and_touches_it() {
        let veh = Vehicle::preset("gt").unwrap();
        let seg = Segment {
            d1: [100.0, 0.0],
            d2: [0.0, 0.0],
            d: 0.01,
        };
        let f = forces(&veh, &seg);
        let mut rows = Vec::new();
        let bk = 0.3;
        linear_rows(&veh, &f, 1.0, Some(bk), &mut rows);
        let power = rows.last().unwrap();
        assert_eq!(power.limit, ActiveLimit::Power);
        let unit = veh.friction_long() * veh.mass * veh.g;
        for b in [0.05, 0.2, 0.3, 0.5, 0.8] {
            // Largest F_long the row allows at b_j = b_{j+1} = b, against P / v.
            let long = f.force_long.at(b, b) / unit;
            let allowed = long + power.rhs - power.form.at(b, b);
            let curve = veh.power_max.unwrap() / (100.0 * b.sqrt()) / unit;
            assert!(allowed <= curve * (1.0 + 1e-12), "b {b}");
            if b == bk {
                assert!((allowed - curve).abs() < 1e-12 * curve);
            }
        }
    }
}
