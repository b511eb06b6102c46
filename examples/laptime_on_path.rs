//! Algorithm 1 on a path of your own, with the library alone (no server, no
//! CLI: `cargo run --example laptime_on_path --no-default-features`).
//!
//! The path is a circle of radius 20 m driven as a flying lap by the F1TENTH
//! car of the paper. On a circle the car can do no better than the speed at
//! which its friction circle holds the centripetal force, v = sqrt(mu g R),
//! all the way round: the example prints that closed form beside the solver.

use raceline::laptime::{min_lap_time, LapMode};
use raceline::vehicle::Vehicle;

fn main() {
    let radius = 20.0;
    let points = 400;
    let path: Vec<[f64; 2]> = (0..points)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / points as f64;
            [radius * a.cos(), radius * a.sin()]
        })
        .collect();
    let car = Vehicle::preset("f110").expect("a built-in vehicle");
    let profile = match min_lap_time(&path, &car, LapMode::Flying) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("laptime_on_path: {e}");
            std::process::exit(1);
        }
    };
    let v = (car.mu * car.g * radius).sqrt();
    // The polygon through the points is a little shorter than the circle.
    let perimeter = 2.0 * points as f64 * radius * (std::f64::consts::PI / points as f64).sin();
    println!(
        "circle R = {radius} m, {points} points: lap {:.4} s by Algorithm 1, {:.4} s by sqrt(mu g R) = {v:.3} m/s",
        profile.lap_time_s,
        perimeter / v
    );
}
