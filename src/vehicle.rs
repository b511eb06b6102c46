//! The vehicle model of Algorithm 1: a point mass on a friction circle, rear
//! wheel drive.

use serde::{Deserialize, Serialize};

/// Standard gravity used by the paper (m/s^2).
pub const GRAVITY: f64 = 9.81;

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
    /// Tyre-road friction coefficient (dimensionless).
    #[serde(default = "default_mu")]
    pub mu: f64,
    /// Gravitational acceleration (m/s^2).
    #[serde(default = "default_g", alias = "gravity")]
    pub g: f64,
}

fn default_mu() -> f64 {
    1.0
}

fn default_g() -> f64 {
    GRAVITY
}

/// A vehicle parameter that is not a positive finite number.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("vehicle field `{field}` must be a positive finite number, got {value}")]
pub struct VehicleError {
    /// The offending field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
}

impl Vehicle {
    /// A validated vehicle with mu = 1 and g = 9.81.
    pub fn new(name: &str, mass: f64, lf: f64, lr: f64) -> Result<Vehicle, VehicleError> {
        let v = Vehicle {
            name: name.to_string(),
            mass,
            lf,
            lr,
            mu: 1.0,
            g: GRAVITY,
        };
        v.validate()?;
        Ok(v)
    }

    /// The ORCA 1:43 car of the ETH Zurich tracks (paper, Table I).
    pub fn orca() -> Vehicle {
        Vehicle::new("ORCA", 0.041, 0.029, 0.033).expect("preset is valid")
    }

    /// The F1TENTH 1:10 car of the UC Berkeley track (paper, Table I).
    pub fn f110() -> Vehicle {
        Vehicle::new("F110", 3.74, 0.15875, 0.17145).expect("preset is valid")
    }

    /// The built-in vehicles.
    pub fn presets() -> Vec<Vehicle> {
        vec![Vehicle::orca(), Vehicle::f110()]
    }

    /// A built-in vehicle by case-insensitive name (`orca`, `f110`).
    pub fn preset(name: &str) -> Option<Vehicle> {
        Vehicle::presets()
            .into_iter()
            .find(|v| v.name.eq_ignore_ascii_case(name))
    }

    /// Checks that every parameter is positive and finite.
    pub fn validate(&self) -> Result<(), VehicleError> {
        for (field, value) in [
            ("mass", self.mass),
            ("lf", self.lf),
            ("lr", self.lr),
            ("mu", self.mu),
            ("g", self.g),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(VehicleError { field, value });
            }
        }
        Ok(())
    }

    /// Largest total tyre force, the friction circle radius mu m g (N).
    pub fn max_force(&self) -> f64 {
        self.mu * self.mass * self.g
    }

    /// Largest driving force: the rear axle's share lf / (lf + lr) of mu m g (N).
    pub fn max_drive_force(&self) -> f64 {
        self.max_force() * self.lf / (self.lf + self.lr)
    }

    /// Largest forward acceleration, lf / (lf + lr) mu g (m/s^2).
    pub fn max_acceleration(&self) -> f64 {
        self.max_drive_force() / self.mass
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_carry_the_papers_force_limits() {
        // shared/vehicles/*.json: Fmax and Flongmax as the paper's code defines them.
        let orca = Vehicle::orca();
        assert!((orca.max_force() - 0.40221).abs() < 1e-12);
        assert!((orca.max_drive_force() - 0.18813048387096776).abs() < 1e-12);
        let f110 = Vehicle::preset("F110").expect("preset");
        assert!((f110.max_force() - 36.689400000000006).abs() < 1e-9);
        assert!((f110.max_drive_force() - 17.63913461538462).abs() < 1e-9);
    }

    #[test]
    fn each_parameter_must_be_positive_and_finite() {
        for field in ["mass", "lf", "lr", "mu", "g"] {
            for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
                let mut v = Vehicle::orca();
                match field {
                    "mass" => v.mass = bad,
                    "lf" => v.lf = bad,
                    "lr" => v.lr = bad,
                    "mu" => v.mu = bad,
                    _ => v.g = bad,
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
        assert!(
            serde_json::from_str::<Vehicle>(r#"{"mass": 1, "lf": 0.1, "lr": 0.2, "x": 1}"#)
                .is_err()
        );
    }
}
