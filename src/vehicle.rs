//! The vehicle model of Algorithm 1: a point mass on a friction circle (or
//! ellipse), rear wheel drive, and the optional figures teams describe a car
//! by: top speed, drag, downforce, engine force and power, brake force.
//!
//! Every optional figure is absent by default, and then the car is the
//! paper's. How each one enters the speed program is in
//! [`crate::laptime`]'s `dynamics` module.

use serde::{Deserialize, Serialize};

pub mod ggv;
pub use ggv::GgvFit;

/// Standard gravity used by the paper (m/s^2).
pub const GRAVITY: f64 = 9.81;

/// Air density when a car with drag or downforce gives none: the ISA
/// standard atmosphere at sea level (kg/m^3).
pub const AIR_DENSITY: f64 = 1.225;

/// A car as Algorithm 1 sees it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vehicle {
    /// Name, for display.
    #[serde(default)]
    pub name: String,
    /// Mass (kg).
    pub mass: f64,
    /// Distance from the centre of gravity to the front axle (m).
    pub lf: f64,
    /// Distance from the centre of gravity to the rear axle (m).
    pub lr: f64,
    /// Tyre-road friction coefficient (dimensionless); the default of
    /// `mu_long` and `mu_lat`.
    #[serde(default = "default_mu")]
    pub mu: f64,
    /// Gravitational acceleration (m/s^2).
    #[serde(default = "default_g", alias = "gravity")]
    pub g: f64,
    /// Longitudinal friction coefficient of the friction ellipse (default `mu`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mu_long: Option<f64>,
    /// Lateral friction coefficient of the friction ellipse (default `mu`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mu_lat: Option<f64>,
    /// Top speed (m/s): v <= v_max at every point (default none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v_max: Option<f64>,
    /// Drag coefficient times frontal area (m^2): drag 0.5 rho c_d_a v^2
    /// against the motion (default none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c_d_a: Option<f64>,
    /// Lift (downforce) coefficient times area (m^2): the normal force is
    /// m g + 0.5 rho c_l_a v^2 (default none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c_l_a: Option<f64>,
    /// Air density (kg/m^3, default [`AIR_DENSITY`]); used with `c_d_a` and `c_l_a`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rho: Option<f64>,
    /// Largest driving force of the engine at the wheels (N, default none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive_force_max: Option<f64>,
    /// Largest braking force of the brakes (N, default none: grip only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub brake_force_max: Option<f64>,
    /// Largest power at the wheels (W): F_long v <= power_max (default none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub power_max: Option<f64>,
    /// Overall width of the car (m): a run keeps the line
    /// [`Vehicle::default_margin_m`] from the edges unless told otherwise
    /// (default none: a point, as in the paper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<f64>,
    /// How the tyres combine longitudinal and lateral grip (default
    /// [`CombinedGrip::Ellipse`]).
    #[serde(default, skip_serializing_if = "CombinedGrip::is_ellipse")]
    pub combined_grip: CombinedGrip,
    /// Where the figures come from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
}

/// How the tyres share their grip between the longitudinal and the lateral
/// force, with N the normal force.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CombinedGrip {
    /// The friction ellipse, ||(F_long / mu_long, F_lat / mu_lat)|| <= N
    /// (the paper's; a grip exponent of 2).
    #[default]
    Ellipse,
    /// The diamond, |F_long| / mu_long + |F_lat| / mu_lat <= N: a grip
    /// exponent of 1, as TU Munich's velocity profile with its default
    /// `dyn_model_exp` 1.0 (`ax_avail = ax_max (1 - |ay / ay_max|^e)^(1/e)`).
    /// It lies inside the ellipse and touches it at pure braking, driving
    /// and cornering.
    Diamond,
}

impl CombinedGrip {
    /// The names a vehicle file takes.
    pub const NAMES: [&'static str; 2] = ["ellipse", "diamond"];

    /// Whether this is the default, the ellipse.
    pub fn is_ellipse(&self) -> bool {
        *self == CombinedGrip::Ellipse
    }

    /// The model of a name of [`CombinedGrip::NAMES`], or the error naming
    /// the field.
    pub fn parse(name: &str) -> Result<CombinedGrip, String> {
        match name {
            "ellipse" => Ok(CombinedGrip::Ellipse),
            "diamond" => Ok(CombinedGrip::Diamond),
            _ => Err(format!(
                "vehicle field `combined_grip` must be \"ellipse\" or \"diamond\", got {name:?}"
            )),
        }
    }
}

impl<'de> Deserialize<'de> for CombinedGrip {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<CombinedGrip, D::Error> {
        let name = String::deserialize(d).map_err(|_| {
            serde::de::Error::custom(
                "vehicle field `combined_grip` must be the string \"ellipse\" or \"diamond\"",
            )
        })?;
        CombinedGrip::parse(&name).map_err(serde::de::Error::custom)
    }
}

/// The buffer beside the car's half width in the default margin, as a share
/// of the width: 5 % (10 cm on a 2 m car, 1.6 cm on a 0.31 m F1TENTH car).
pub const MARGIN_BUFFER_SHARE: f64 = 0.05;

fn default_mu() -> f64 {
    1.0
}

fn default_g() -> f64 {
    GRAVITY
}

/// A vehicle name that is not a built-in one.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("unknown vehicle `{0}` (built-in: {names})", names = Vehicle::preset_names().join(", "))]
pub struct UnknownVehicle(pub String);

/// A vehicle parameter that is not a positive finite number.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("vehicle field `{field}` must be a positive finite number, got {value}")]
pub struct VehicleError {
    /// The offending field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
}

/// The preset files of `vehicles/`, compiled in: (file name, JSON).
const PRESET_FILES: [(&str, &str); 5] = [
    ("orca", include_str!("../vehicles/orca.json")),
    ("f110", include_str!("../vehicles/f110.json")),
    ("fs", include_str!("../vehicles/fs.json")),
    ("gt", include_str!("../vehicles/gt.json")),
    ("openwheel", include_str!("../vehicles/openwheel.json")),
];

impl Vehicle {
    /// A validated vehicle with mu = 1 and g = 9.81 and none of the optional figures.
    pub fn new(name: &str, mass: f64, lf: f64, lr: f64) -> Result<Vehicle, VehicleError> {
        let v = Vehicle {
            name: name.to_string(),
            mass,
            lf,
            lr,
            mu: 1.0,
            g: GRAVITY,
            mu_long: None,
            mu_lat: None,
            v_max: None,
            c_d_a: None,
            c_l_a: None,
            rho: None,
            drive_force_max: None,
            brake_force_max: None,
            power_max: None,
            width: None,
            combined_grip: CombinedGrip::Ellipse,
            source: None,
        };
        v.validate()?;
        Ok(v)
    }

    /// The ORCA 1:43 car of the ETH Zurich tracks (paper, Table I).
    pub fn orca() -> Vehicle {
        Vehicle::preset("orca").expect("preset is valid")
    }

    /// The F1TENTH 1:10 car of the UC Berkeley track (paper, Table I).
    pub fn f110() -> Vehicle {
        Vehicle::preset("f110").expect("preset is valid")
    }

    /// The built-in vehicles of `vehicles/*.json`: `orca`, `f110` (the
    /// paper's), `fs` (Formula Student), `gt` (GT3), `openwheel` (Formula 2).
    pub fn presets() -> Vec<Vehicle> {
        PRESET_FILES
            .iter()
            .map(|(file, json)| {
                // Compiled-in data, checked by the tests below.
                let v: Vehicle = serde_json::from_str(json)
                    .unwrap_or_else(|e| panic!("vehicles/{file}.json: {e}"));
                v.validate()
                    .unwrap_or_else(|e| panic!("vehicles/{file}.json: {e}"));
                v
            })
            .collect()
    }

    /// The names of the built-in vehicles, as the CLI and the API take them.
    pub fn preset_names() -> Vec<&'static str> {
        PRESET_FILES.iter().map(|(file, _)| *file).collect()
    }

    /// A built-in vehicle by case-insensitive name (`orca`, `f110`, `fs`, `gt`, `openwheel`).
    pub fn preset(name: &str) -> Option<Vehicle> {
        let (_, json) = PRESET_FILES
            .iter()
            .find(|(file, _)| file.eq_ignore_ascii_case(name))?;
        serde_json::from_str(json).ok()
    }

    /// A built-in vehicle by name, or the error the CLI and the API give for
    /// a name that is none.
    pub fn named(name: &str) -> Result<Vehicle, UnknownVehicle> {
        Vehicle::preset(name).ok_or_else(|| UnknownVehicle(name.to_string()))
    }

    /// Checks that every parameter given is positive and finite.
    pub fn validate(&self) -> Result<(), VehicleError> {
        let optional = [
            ("mu_long", self.mu_long),
            ("mu_lat", self.mu_lat),
            ("v_max", self.v_max),
            ("c_d_a", self.c_d_a),
            ("c_l_a", self.c_l_a),
            ("rho", self.rho),
            ("drive_force_max", self.drive_force_max),
            ("brake_force_max", self.brake_force_max),
            ("power_max", self.power_max),
            ("width", self.width),
        ];
        let given = optional
            .iter()
            .filter_map(|(field, value)| value.map(|v| (*field, v)));
        for (field, value) in [
            ("mass", self.mass),
            ("lf", self.lf),
            ("lr", self.lr),
            ("mu", self.mu),
            ("g", self.g),
        ]
        .into_iter()
        .chain(given)
        {
            if !(value.is_finite() && value > 0.0) {
                return Err(VehicleError { field, value });
            }
        }
        Ok(())
    }

    /// The margin to the track edges a run keeps by default (m): half the
    /// width plus [`MARGIN_BUFFER_SHARE`] of it, so that the whole car stays
    /// on the track; 0 for a car without a width.
    pub fn default_margin_m(&self) -> f64 {
        self.width.map_or(0.0, |w| (0.5 + MARGIN_BUFFER_SHARE) * w)
    }

    /// Longitudinal friction coefficient: `mu_long`, else `mu`.
    pub fn friction_long(&self) -> f64 {
        self.mu_long.unwrap_or(self.mu)
    }

    /// Lateral friction coefficient: `mu_lat`, else `mu`.
    pub fn friction_lat(&self) -> f64 {
        self.mu_lat.unwrap_or(self.mu)
    }

    /// Air density (kg/m^3): `rho`, else [`AIR_DENSITY`].
    pub fn air_density(&self) -> f64 {
        self.rho.unwrap_or(AIR_DENSITY)
    }

    /// Drag force per squared speed, 0.5 rho c_d_a (N s^2/m^2; 0 without drag).
    pub fn drag_per_speed2(&self) -> f64 {
        self.c_d_a.map_or(0.0, |c| 0.5 * self.air_density() * c)
    }

    /// Downforce per squared speed, 0.5 rho c_l_a (N s^2/m^2; 0 without downforce).
    pub fn downforce_per_speed2(&self) -> f64 {
        self.c_l_a.map_or(0.0, |c| 0.5 * self.air_density() * c)
    }

    /// Share of the normal force on the driven rear axle, lf / (lf + lr).
    pub fn rear_share(&self) -> f64 {
        self.lf / (self.lf + self.lr)
    }

    /// Largest total tyre force at rest on a friction circle, mu m g (N).
    pub fn max_force(&self) -> f64 {
        self.mu * self.mass * self.g
    }

    /// Largest driving force at rest: the rear axle's share lf / (lf + lr)
    /// of mu_long m g, or the engine's `drive_force_max` if lower (N).
    pub fn max_drive_force(&self) -> f64 {
        // In the paper's code's order: Fmax lf / (lf + lr).
        let traction = self.friction_long() * self.mass * self.g * self.lf / (self.lf + self.lr);
        self.drive_force_max.map_or(traction, |f| f.min(traction))
    }

    /// Largest forward acceleration at rest (m/s^2): lf / (lf + lr) mu g
    /// for the paper's cars.
    pub fn max_acceleration(&self) -> f64 {
        self.max_drive_force() / self.mass
    }

    /// The accelerations the car can reach at `speed_mps`: a closed polygon
    /// of `points` (lateral, longitudinal) pairs (m/s^2, lateral positive to
    /// the left), empty above `v_max`. It has the constraints of the speed
    /// program (`crate::laptime`'s `dynamics` module) at that speed: the
    /// normal force m g + downforce, the tyre force m a_long + drag inside
    /// the friction ellipse (or diamond), traction (the rear share of mu_long times the
    /// normal force), drive and brake forces, and power P / v.
    pub fn gg_envelope(&self, speed_mps: f64, points: usize) -> Vec<[f64; 2]> {
        if self.v_max.is_some_and(|v| speed_mps > v) || points < 4 {
            return Vec::new();
        }
        let v2 = speed_mps * speed_mps;
        let normal = self.mass * self.g + self.downforce_per_speed2() * v2;
        let drag = self.drag_per_speed2() * v2;
        let (mu_long, mu_lat) = (self.friction_long(), self.friction_lat());
        let mut drive = self.rear_share() * mu_long * normal;
        if let Some(f) = self.drive_force_max {
            drive = drive.min(f);
        }
        if let (Some(p), true) = (self.power_max, speed_mps > 0.0) {
            drive = drive.min(p / speed_mps);
        }
        let brake = self.brake_force_max.unwrap_or(f64::INFINITY);
        let lat_max = mu_lat * normal;
        let half = points / 2;
        // Upper side left to right, lower side right to left: one loop.
        let mut out = Vec::with_capacity(2 * half + 1);
        // The lateral tyre force at step k and the longitudinal force the
        // ellipse leaves beside it.
        let at = |k: usize| {
            let f_lat = lat_max * (std::f64::consts::PI * k as f64 / half as f64).cos();
            let f_long = match self.combined_grip {
                CombinedGrip::Ellipse => {
                    mu_long * (normal * normal - (f_lat / mu_lat).powi(2)).max(0.0).sqrt()
                }
                CombinedGrip::Diamond => mu_long * (normal - f_lat.abs() / mu_lat).max(0.0),
            };
            (-f_lat / self.mass, f_long)
        };
        for k in 0..=half {
            let (a_lat, f_long) = at(k);
            out.push([a_lat, (f_long.min(drive) - drag) / self.mass]);
        }
        for k in (0..=half).rev() {
            let (a_lat, f_long) = at(k);
            out.push([a_lat, (-f_long.min(brake) - drag) / self.mass]);
        }
        out
    }
}

/// Warnings about figures that are possible but unlikely for the car's
/// class or for the track's scale: the likely unit mistakes (power in kW
/// instead of W, speed in km/h instead of m/s, a force in kN) and a car
/// whose size does not fit the track (a 1:43 car on a full-size circuit).
/// Impossible values are errors of [`Vehicle::validate`] and the front
/// ends' ranges; these only warn, as a class may be unusual.
pub fn plausibility(v: &Vehicle, track: &crate::track::Track) -> Vec<String> {
    let mut out = Vec::new();
    let weight = v.mass * v.g;
    // Specific power: road and race cars 50-1000 W/kg, RC cars 50-500.
    if let Some(p) = v.power_max {
        let per_kg = p / v.mass;
        if per_kg < 5.0 {
            out.push(format!(
                "power_max is {p} W for a {} kg car ({per_kg:.2} W/kg): power is in watts (W), e.g. 400 kW = 400000",
                v.mass
            ));
        } else if per_kg > 5000.0 {
            out.push(format!(
                "power_max is {p} W for a {} kg car ({per_kg:.0} W/kg), more than any car's",
                v.mass
            ));
        }
    }
    for (name, force) in [
        ("drive_force_max", v.drive_force_max),
        ("brake_force_max", v.brake_force_max),
    ] {
        if let Some(f) = force {
            let ratio = f / weight;
            if ratio < 0.02 {
                out.push(format!(
                    "{name} is {f} N, {ratio:.3} times the car's weight: forces are in newtons (N), e.g. 9 kN = 9000"
                ));
            } else if ratio > 10.0 {
                out.push(format!(
                    "{name} is {f} N, {ratio:.0} times the car's weight"
                ));
            }
        }
    }
    if let Some(top) = v.v_max {
        if top > 120.0 {
            out.push(format!(
                "v_max is {top} m/s ({:.0} km/h): speeds are in m/s, e.g. 300 km/h = 83.3",
                top * 3.6
            ));
        }
    }
    // Frontal area grows with the car's size, about mass^(2/3).
    let size2 = v.mass.powf(2.0 / 3.0);
    for (name, coefficient, most) in [("c_d_a", v.c_d_a, 0.2), ("c_l_a", v.c_l_a, 0.5)] {
        if let Some(c) = coefficient {
            if c / size2 > most {
                out.push(format!(
                    "{name} is {c} m^2 for a {} kg car: large for its size (a 1300 kg GT3 car has about 1 to 3 m^2)",
                    v.mass
                ));
            }
        }
    }
    if v.mu.max(v.friction_long()).max(v.friction_lat()) > 3.0 {
        out.push(format!(
            "a friction coefficient of {} is more than tyres give (1 to 2)",
            v.mu.max(v.friction_long()).max(v.friction_lat())
        ));
    }
    let n = track.center_line.len().max(1) as f64;
    let track_width = track
        .width_left
        .iter()
        .zip(&track.width_right)
        .map(|(l, r)| l + r)
        .sum::<f64>()
        / n;
    if let Some(w) = v.width {
        let wheelbase = v.lf + v.lr;
        if !(0.2..=3.0).contains(&(w / wheelbase)) {
            out.push(format!(
                "width is {w} m for a wheelbase of {wheelbase} m: a car is about 0.5 to 1.2 times as wide as its wheelbase"
            ));
        }
        if w >= 0.8 * track_width {
            out.push(format!(
                "the car ({w} m wide) takes {:.0} % of the track's mean width ({track_width:.3} m)",
                100.0 * w / track_width
            ));
        }
    }
    // The car's length scale, mass^(1/3) (about 11 m^(1/3) kg for 1300 kg,
    // 0.35 for a 41 g ORCA car), against the track's width: full-size cars on
    // 10 m tracks and 1:43 cars on 0.37 m tracks both give about 1.
    let scale = track_width / v.mass.cbrt();
    if !(0.05..=20.0).contains(&scale) {
        out.push(format!(
            "a {} kg car on a track {track_width:.3} m wide on average: the car and the track are of different scales (mass in kg, lengths in m?)",
            v.mass
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::Track;

    #[test]
    fn a_paper_cars_gg_envelope_is_its_friction_circle_cut_at_the_rear_drive_limit() {
        let v = Vehicle::f110();
        let limit = v.mu * v.g;
        for speed in [0.0, 3.0, 8.0] {
            let env = v.gg_envelope(speed, 180);
            assert_eq!(env.len(), 182);
            for [lat, long] in &env {
                assert!(lat.hypot(*long) <= limit * (1.0 + 1e-12), "{lat} {long}");
                assert!(*long <= v.rear_share() * limit + 1e-12);
            }
            // Full braking and full cornering reach the circle.
            let low = env.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
            let wide = env.iter().map(|p| p[0]).fold(0.0, f64::max);
            assert!((low + limit).abs() < 1e-9 && (wide - limit).abs() < 1e-9);
        }
    }

    #[test]
    fn a_diamond_cars_gg_envelope_is_the_diamond_cut_at_the_rear_drive_limit() {
        let car = Vehicle {
            combined_grip: CombinedGrip::Diamond,
            ..Vehicle::orca()
        };
        let (mu, g) = (car.mu, car.g);
        let env = car.gg_envelope(1.0, 64);
        assert!(!env.is_empty());
        for [lat, long] in env {
            // |a_long| / mu + |a_lat| / mu <= g, below the drive cap.
            assert!(
                long.abs() + lat.abs() <= mu * g * (1.0 + 1e-12),
                "{lat} {long}"
            );
            assert!(long <= car.max_acceleration() * (1.0 + 1e-12));
            if long < 0.0 {
                assert!((long.abs() + lat.abs() - mu * g).abs() < 1e-9 * mu * g);
            }
        }
    }

    #[test]
    fn a_gt_cars_gg_envelope_grows_with_downforce_and_ends_at_its_top_speed() {
        let v = Vehicle::preset("gt").unwrap();
        let at = |speed: f64| {
            let env = v.gg_envelope(speed, 120);
            let wide = env.iter().map(|p| p[0]).fold(0.0, f64::max);
            (env, wide)
        };
        let speed = 60.0;
        let downforce = 0.5 * v.air_density() * v.c_l_a.unwrap() * speed * speed;
        let (env, wide) = at(speed);
        assert!((wide - v.friction_lat() * (v.g + downforce / v.mass)).abs() < 1e-9);
        assert!(wide > v.mu * v.g * 1.5, "{wide}");
        // Flat out it pulls no more than its power allows, less the drag.
        let drag = 0.5 * v.air_density() * v.c_d_a.unwrap() * speed * speed;
        let top = env.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
        let power = v.power_max.unwrap() / speed;
        assert!(top <= (power - drag) / v.mass + 1e-9);
        assert!(at(v.v_max.unwrap() + 1.0).0.is_empty());
    }

    #[test]
    fn presets_on_their_own_tracks_raise_no_warning_and_unit_mistakes_do() {
        for (car, track) in [
            ("orca", "ETHZ"),
            ("orca", "ETHZMobil"),
            ("f110", "UCB"),
            ("fs", "Spielberg"),
            ("gt", "Monza"),
            ("openwheel", "Silverstone"),
        ] {
            let v = Vehicle::preset(car).unwrap();
            let t = Track::builtin(track).unwrap();
            assert_eq!(
                plausibility(&v, &t),
                Vec::<String>::new(),
                "{car} on {track}"
            );
        }
        let monza = Track::builtin("Monza").unwrap();
        let kw = Vehicle {
            power_max: Some(400.0),
            ..Vehicle::preset("gt").unwrap()
        };
        let w = plausibility(&kw, &monza);
        assert!(
            w.len() == 1 && w[0].contains("power_max") && w[0].contains("watts"),
            "{w:?}"
        );
        let kmh = Vehicle {
            v_max: Some(290.0),
            ..Vehicle::preset("gt").unwrap()
        };
        assert!(plausibility(&kmh, &monza)[0].contains("km/h"));
        // A 1:43 car on a full-size circuit, and a GT car on a 1:43 track.
        assert!(plausibility(&Vehicle::orca(), &monza)
            .iter()
            .any(|w| w.contains("different scales")));
        let ethz = Track::builtin("ETHZ").unwrap();
        let gt_on_ethz = plausibility(&Vehicle::preset("gt").unwrap(), &ethz);
        assert!(
            gt_on_ethz.iter().any(|w| w.contains("different scales")),
            "{gt_on_ethz:?}"
        );
        assert!(
            gt_on_ethz.iter().any(|w| w.contains("% of the track")),
            "{gt_on_ethz:?}"
        );
    }

    #[test]
    fn presets_carry_the_papers_force_limits() {
        // The paper's code: Fmax = mu m g and Flongmax = lf / (lf + lr) Fmax, with
        // its ORCA and F1TENTH parameters (vehicles/orca.json, f110.json).
        let orca = Vehicle::orca();
        assert!((orca.max_force() - 0.40221).abs() < 1e-12);
        assert!((orca.max_drive_force() - 0.18813048387096776).abs() < 1e-12);
        let f110 = Vehicle::preset("F110").expect("preset");
        assert!((f110.max_force() - 36.689400000000006).abs() < 1e-9);
        assert!((f110.max_drive_force() - 17.63913461538462).abs() < 1e-9);
        // The paper's cars have none of the optional figures.
        for v in [orca, f110] {
            let plain = Vehicle::new(&v.name, v.mass, v.lf, v.lr).unwrap();
            assert_eq!(
                Vehicle {
                    source: None,
                    width: None,
                    ..v
                },
                plain
            );
        }
    }

    #[test]
    fn every_preset_file_parses_validates_and_names_its_source() {
        let presets = Vehicle::presets();
        assert_eq!(presets.len(), Vehicle::preset_names().len());
        for (v, name) in presets.iter().zip(Vehicle::preset_names()) {
            assert!(v.name.eq_ignore_ascii_case(name), "{} vs {name}", v.name);
            assert_eq!(Vehicle::preset(name).as_ref(), Some(v));
            assert!(v.source.as_deref().is_some_and(|s| !s.is_empty()), "{name}");
        }
        let gt = Vehicle::preset("GT").unwrap();
        assert!(gt.power_max.is_some() && gt.c_l_a.is_some() && gt.mu_long.is_some());
        assert!(Vehicle::preset("bogus").is_none());
    }

    #[test]
    fn each_parameter_must_be_positive_and_finite() {
        let fields = [
            "mass",
            "lf",
            "lr",
            "mu",
            "g",
            "mu_long",
            "mu_lat",
            "v_max",
            "c_d_a",
            "c_l_a",
            "rho",
            "drive_force_max",
            "brake_force_max",
            "power_max",
            "width",
        ];
        for field in fields {
            for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
                let mut v = Vehicle::orca();
                match field {
                    "mass" => v.mass = bad,
                    "lf" => v.lf = bad,
                    "lr" => v.lr = bad,
                    "mu" => v.mu = bad,
                    "g" => v.g = bad,
                    "mu_long" => v.mu_long = Some(bad),
                    "mu_lat" => v.mu_lat = Some(bad),
                    "v_max" => v.v_max = Some(bad),
                    "c_d_a" => v.c_d_a = Some(bad),
                    "c_l_a" => v.c_l_a = Some(bad),
                    "rho" => v.rho = Some(bad),
                    "drive_force_max" => v.drive_force_max = Some(bad),
                    "brake_force_max" => v.brake_force_max = Some(bad),
                    "width" => v.width = Some(bad),
                    _ => v.power_max = Some(bad),
                }
                let err = v.validate().expect_err("must be rejected");
                assert_eq!(err.field, field);
                assert!(err.to_string().contains(field));
            }
        }
    }

    #[test]
    fn json_defaults_mu_and_rejects_unknown_fields() {
        let v: Vehicle = serde_json::from_str(r#"{"mass": 1, "lf": 0.1, "lr": 0.2}"#).unwrap();
        assert_eq!(v.mu, 1.0);
        assert_eq!(v.g, GRAVITY);
        assert_eq!(v.power_max, None);
        assert_eq!(v.friction_long(), 1.0);
        assert_eq!(v.drag_per_speed2(), 0.0);
        // The paper's vehicle files carry fields of the paper's code we refuse.
        assert!(
            serde_json::from_str::<Vehicle>(r#"{"mass": 1, "lf": 0.1, "lr": 0.2, "Fmax": 1}"#)
                .is_err()
        );
        // The combined-grip model: ellipse by default (not written out), a
        // bad value refused naming the field.
        assert_eq!(v.combined_grip, CombinedGrip::Ellipse);
        let d: Vehicle = serde_json::from_str(
            r#"{"mass": 1, "lf": 0.1, "lr": 0.2, "combined_grip": "diamond"}"#,
        )
        .unwrap();
        assert_eq!(d.combined_grip, CombinedGrip::Diamond);
        assert!(serde_json::to_string(&d)
            .unwrap()
            .contains(r#""combined_grip":"diamond""#));
        for bad in [r#""circle""#, r#""Diamond""#, "1", "null"] {
            let text = format!(r#"{{"mass": 1, "lf": 0.1, "lr": 0.2, "combined_grip": {bad}}}"#);
            let err = serde_json::from_str::<Vehicle>(&text)
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("`combined_grip`") && err.contains("diamond"),
                "{bad}: {err}"
            );
        }
        // Absent optional figures are not written out: the JSON of a paper car is as before.
        let text = serde_json::to_string(&Vehicle::new("x", 1.0, 0.1, 0.2).unwrap()).unwrap();
        assert!(
            !text.contains("v_max") && !text.contains("source") && !text.contains("combined"),
            "{text}"
        );
    }
}
