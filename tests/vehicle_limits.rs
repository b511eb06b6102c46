//! The optional vehicle figures against closed forms and integrals: the
//! terminal speed of drag and power, a top-speed plateau, the cornering
//! speed with downforce, drag and a friction ellipse, and the braking
//! distance with drag.

use raceline::geometry::Point;
use raceline::laptime::{min_lap_time, ActiveLimit, LapMode, LaptimeError};
use raceline::vehicle::Vehicle;

/// A car of 1000 kg, 1.5 m to either axle, mu = 1.5 and nothing else.
fn car() -> Vehicle {
    Vehicle {
        mu: 1.5,
        ..Vehicle::new("test car", 1000.0, 1.5, 1.5).unwrap()
    }
}

fn straight(len: f64, n: usize) -> Vec<Point> {
    (0..n)
        .map(|i| [len * i as f64 / (n - 1) as f64, 0.0])
        .collect()
}

fn circle(r: f64, n: usize) -> Vec<Point> {
    let angle = |i: usize| std::f64::consts::TAU * i as f64 / n as f64;
    (0..n)
        .map(|i| angle(i).sin_cos())
        .map(|(s, c)| [r * c, r * s])
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn a_straight_with_drag_and_power_ends_at_the_terminal_speed() {
    // P = 0.5 rho c_d_a v^3: drive force equals drag at full power.
    let veh = Vehicle {
        c_d_a: Some(1.0),
        rho: Some(1.2),
        power_max: Some(100e3),
        ..car()
    };
    let terminal = (100e3 / (0.5 * 1.2 * 1.0f64)).cbrt();
    let p = min_lap_time(&straight(8000.0, 400), &veh, LapMode::Standing).unwrap();
    assert!(p.status.is_optimal());
    assert!(p.convex_solves > 1, "the power limit takes a sequence");
    let end = *p.speed_mps.last().unwrap();
    assert!(rel(end, terminal) < 2e-3, "{end} vs {terminal}");
    for (j, s) in p.segment_speed_mps.iter().enumerate() {
        assert!(*s <= terminal * (1.0 + 1e-4), "segment {j}: {s} m/s");
        // Every point meets the true power limit, not just its tangent.
        assert!(p.force_long_n[j] * s <= 100e3 * (1.0 + 1e-5), "segment {j}");
    }
    assert_eq!(*p.active_limit.last().unwrap(), ActiveLimit::Power);
    assert_eq!(p.active_limit[0], ActiveLimit::Traction);
}

#[test]
fn the_power_sequence_never_makes_the_lap_slower_than_its_first_feasible_solve() {
    // More power never costs time, and the profile with power is slower
    // than without it.
    let path = straight(3000.0, 200);
    let free = min_lap_time(&path, &car(), LapMode::Standing).unwrap();
    let mut last = f64::INFINITY;
    for power in [50e3, 100e3, 200e3, 400e3] {
        let veh = Vehicle {
            power_max: Some(power),
            c_d_a: Some(0.8),
            ..car()
        };
        let t = min_lap_time(&path, &veh, LapMode::Standing)
            .unwrap()
            .lap_time_s;
        assert!(t <= last * (1.0 + 1e-9), "{power} W: {t} s after {last} s");
        assert!(t > free.lap_time_s);
        last = t;
    }
}

#[test]
fn a_top_speed_gives_a_plateau_and_the_closed_form_time() {
    let vmax = 40.0;
    let veh = Vehicle {
        v_max: Some(vmax),
        ..car()
    };
    let len = 1000.0;
    let p = min_lap_time(&straight(len, 201), &veh, LapMode::Standing).unwrap();
    let a = veh.max_acceleration();
    let exact = vmax / a + (len - vmax * vmax / (2.0 * a)) / vmax;
    assert!(
        rel(p.lap_time_s, exact) < 2e-3,
        "{} vs {exact}",
        p.lap_time_s
    );
    for (i, s) in p.speed_mps.iter().enumerate() {
        assert!(*s <= vmax * (1.0 + 1e-6), "point {i}: {s}");
        if p.s_m[i] > 1.2 * vmax * vmax / (2.0 * a) {
            assert!(rel(*s, vmax) < 1e-5, "point {i}: {s}");
            assert_eq!(p.active_limit[i], ActiveLimit::TopSpeed, "point {i}");
        }
    }
}

#[test]
fn a_circle_with_downforce_drag_and_an_ellipse_runs_at_the_closed_form_speed() {
    // m v^2 / R lateral, D v^2 longitudinal on the ellipse of N = m g + L v^2:
    // v^2 sqrt((D / mu_long)^2 + (m / (R mu_lat))^2) = m g + L v^2.
    let downforce_only = Vehicle {
        c_l_a: Some(3.0),
        ..car()
    };
    let everything = Vehicle {
        c_l_a: Some(3.0),
        c_d_a: Some(1.0),
        mu_long: Some(1.2),
        mu_lat: Some(1.6),
        ..car()
    };
    for veh in [downforce_only, everything] {
        for r in [30.0, 100.0] {
            let p = min_lap_time(&circle(r, 200), &veh, LapMode::Flying).unwrap();
            let (m, g) = (veh.mass, veh.g);
            let (d, l) = (veh.drag_per_speed2(), veh.downforce_per_speed2());
            let need = (d / veh.friction_long()).hypot(m / (r * veh.friction_lat()));
            let v = (m * g / (need - l)).sqrt();
            for s in &p.speed_mps {
                assert!(rel(*s, v) < 1e-3, "R {r}: {s} vs {v}");
            }
            assert!(p.active_limit.iter().all(|l| *l == ActiveLimit::Grip));
            if veh.c_d_a.is_none() {
                // Without downforce the speed would be sqrt(mu g R): more here.
                assert!(v > (veh.friction_lat() * g * r).sqrt() * 1.02);
            }
        }
    }
}

#[test]
fn braking_with_drag_takes_the_distance_of_the_integral() {
    // A 1.5 km straight into a hairpin: the car brakes from its top speed at
    // the brake force cap F_b, helped by drag D v^2, so
    // m v dv/ds = -(F_b + D v^2) and the distance from v0 to v1 is
    // m / (2 D) ln((F_b + D v0^2) / (F_b + D v1^2)) (to 0: v1 = 0).
    let fb = 8000.0;
    let veh = Vehicle {
        c_d_a: Some(1.2),
        brake_force_max: Some(fb),
        v_max: Some(60.0),
        ..car()
    };
    let mut path = straight(1500.0, 301);
    let r = 20.0;
    path.extend((1..=12).map(|i| {
        let a = std::f64::consts::PI * i as f64 / 12.0;
        [1500.0 + r * a.sin(), r - r * a.cos()]
    }));
    let p = min_lap_time(&path, &veh, LapMode::Standing).unwrap();
    let first = p
        .active_limit
        .iter()
        .position(|l| *l == ActiveLimit::Brake)
        .expect("a braking zone");
    let len = p.active_limit[first..]
        .iter()
        .take_while(|l| **l == ActiveLimit::Brake)
        .count();
    assert!(len > 10, "braking zone of {len} segments");
    let (m, d) = (veh.mass, veh.drag_per_speed2());
    let distance =
        |v0: f64, v1: f64| m / (2.0 * d) * ((fb + d * v0 * v0) / (fb + d * v1 * v1)).ln();
    let v0 = p.speed_mps[first];
    for i in first + 1..=first + len {
        let exact = distance(v0, p.speed_mps[i]);
        let got = p.s_m[i] - p.s_m[first];
        assert!(
            (got - exact).abs() < 2e-3 * exact + 0.1,
            "point {i}: {got} m vs {exact} m"
        );
    }
    // Drag matters here: without it the zone would be much longer.
    let v1 = p.speed_mps[first + len];
    let dragless = m * (v0 * v0 - v1 * v1) / (2.0 * fb);
    assert!(dragless > 1.05 * distance(v0, v1));
}

#[test]
fn a_downforce_car_with_nothing_to_limit_its_speed_is_an_error_not_a_panic() {
    // mu L R / m > 1: the faster the car goes, the more grip it has.
    let veh = Vehicle {
        c_l_a: Some(5.0),
        ..car()
    };
    match min_lap_time(&circle(1000.0, 100), &veh, LapMode::Flying) {
        Err(LaptimeError::Infeasible(msg)) => assert!(msg.contains("v_max"), "{msg}"),
        other => panic!("expected an unbounded program, got {other:?}"),
    }
    // A top speed bounds it.
    let bounded = Vehicle {
        v_max: Some(90.0),
        ..veh
    };
    let p = min_lap_time(&circle(1000.0, 100), &bounded, LapMode::Flying).unwrap();
    assert!(p.speed_mps.iter().all(|s| rel(*s, 90.0) < 1e-4));
}

#[test]
fn every_preset_drives_a_flying_lap_of_monza_within_all_its_limits() {
    let monza = raceline::track::Track::builtin("Monza").unwrap();
    let tol = 1e-5;
    for veh in Vehicle::presets() {
        let p = min_lap_time(&monza.center_line, &veh, LapMode::Flying).unwrap();
        let name = &veh.name;
        assert!(p.status.is_optimal(), "{name}: {:?}", p.status);
        let (d, l) = (veh.drag_per_speed2(), veh.downforce_per_speed2());
        for j in 0..p.segment_time_s.len() {
            let v = p.segment_speed_mps[j];
            let (long, lat) = (p.force_long_n[j], p.force_lat_n[j]);
            let normal = veh.mass * veh.g + l * v * v;
            let ellipse = (long / veh.friction_long()).hypot(lat / veh.friction_lat());
            assert!(ellipse <= normal * (1.0 + tol), "{name} {j}: grip");
            assert!(
                long <= veh.rear_share() * veh.friction_long() * normal * (1.0 + tol),
                "{name} {j}: traction"
            );
            if let Some(fd) = veh.drive_force_max {
                assert!(long <= fd * (1.0 + tol), "{name} {j}: drive");
            }
            if let Some(fb) = veh.brake_force_max {
                assert!(-long <= fb * (1.0 + tol), "{name} {j}: brake");
            }
            if let Some(pm) = veh.power_max {
                assert!(long * v <= pm * (1.0 + tol), "{name} {j}: power");
            }
            // The tyres' force is the car's acceleration plus the drag.
            let accel = p.accel_long_mps2[j];
            assert!((long - veh.mass * accel - d * v * v).abs() <= 1e-6 * normal);
        }
        if let Some(vm) = veh.v_max {
            assert!(
                p.speed_mps.iter().all(|s| *s <= vm * (1.0 + 1e-6)),
                "{name}"
            );
        }
        let shares: f64 = p.limit_shares().iter().map(|(_, s)| s).sum();
        assert!(
            (shares - 1.0).abs() < 1e-9,
            "{name}: shares sum to {shares}"
        );
    }
}
