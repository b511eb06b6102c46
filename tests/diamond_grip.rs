//! The friction diamond (`combined_grip: "diamond"`, TU Munich's grip
//! exponent 1) against independent truths: a straight path has no lateral
//! force, so the diamond is the ellipse there; the diamond lies inside the
//! ellipse, so no lap is faster on it; the forces recomputed from the
//! returned speeds and the path's curvature stay inside the diamond and
//! touch it; every solver method gives the same optimum.

use raceline::candidate::CandidateSpace;
use raceline::geometry::Point;
use raceline::laptime::{
    min_lap_time_with, min_lap_time_with_gradient, ActiveLimit, LapMode, SolverSettings,
    SpeedProfile,
};
use raceline::track::Track;
use raceline::vehicle::{CombinedGrip, Vehicle};

fn diamond(v: &Vehicle) -> Vehicle {
    Vehicle {
        combined_grip: CombinedGrip::Diamond,
        ..v.clone()
    }
}

/// A smooth line of every built-in track, its offsets a fixed sine.
fn lines(n: usize, mode: LapMode) -> Vec<(String, Vec<Point>)> {
    Track::builtins()
        .into_iter()
        .map(|track| {
            let cs = CandidateSpace::for_track(&track).unwrap();
            let w: Vec<f64> = (0..cs.dim())
                .map(|i| 0.3 * cs.upper()[i] * ((i as f64) * 0.7).sin())
                .collect();
            (track.name.clone(), cs.line(&w, n, mode).unwrap().path())
        })
        .collect()
}

/// The largest |F_long| / mu_long + |F_lat| / mu_lat - N over the segments,
/// relative to m g, with the forces recomputed from the profile alone: F_lat
/// = m v_mid^2 kappa, F_long = m (v_{j+1}^2 - v_j^2) / (2 ds) plus the drag,
/// N = m g plus the downforce, ds the chord.
fn diamond_excess(p: &SpeedProfile, v: &Vehicle) -> Vec<f64> {
    let n = p.segment_time_s.len();
    let weight = v.mass * v.g;
    (0..n)
        .map(|j| {
            let (v0, v1) = (p.speed_mps[j], p.speed_mps[(j + 1) % p.speed_mps.len()]);
            let ds = p.s_m[j + 1] - p.s_m[j];
            let vm2 = p.segment_speed_mps[j].powi(2);
            let lat = v.mass * vm2 * p.segment_curvature_radpm[j];
            let long = v.mass * (v1 * v1 - v0 * v0) / (2.0 * ds) + v.drag_per_speed2() * vm2;
            let normal = weight + v.downforce_per_speed2() * vm2;
            (long.abs() / v.friction_long() + lat.abs() / v.friction_lat() - normal) / weight
        })
        .collect()
}

#[test]
fn on_a_straight_the_diamond_is_the_ellipse() {
    // No lateral force: both models allow |F_long| <= mu_long N.
    let path: Vec<Point> = (0..200).map(|i| [5.0 * i as f64, 0.0]).collect();
    for veh in Vehicle::presets() {
        let settings = SolverSettings::default();
        let e = min_lap_time_with(&path, &veh, LapMode::Standing, &settings).unwrap();
        let d = min_lap_time_with(&path, &diamond(&veh), LapMode::Standing, &settings).unwrap();
        assert!(e.status.is_optimal() && d.status.is_optimal());
        let rel = (d.lap_time_s - e.lap_time_s).abs() / e.lap_time_s;
        assert!(
            rel < 1e-7,
            "{}: diamond {} vs ellipse {}",
            veh.name,
            d.lap_time_s,
            e.lap_time_s
        );
    }
}

#[test]
fn the_diamond_is_never_faster_and_its_forces_stay_inside_it_and_touch_it() {
    let settings = SolverSettings::default();
    let (mut cases, mut held) = (0, 0);
    for (mode, n) in [(LapMode::Standing, 150), (LapMode::Flying, 200)] {
        for (track, path) in lines(n, mode) {
            for veh in Vehicle::presets() {
                let case = format!("{track} {} {mode:?}", veh.name);
                let dv = diamond(&veh);
                let e = min_lap_time_with(&path, &veh, mode, &settings).unwrap();
                let d = min_lap_time_with(&path, &dv, mode, &settings).unwrap();
                assert!(d.status.is_optimal(), "{case}: {:?}", d.status);
                // The diamond lies inside the ellipse: a smaller feasible set.
                assert!(
                    d.lap_time_s >= e.lap_time_s * (1.0 - 1e-7),
                    "{case}: diamond {} < ellipse {}",
                    d.lap_time_s,
                    e.lap_time_s
                );
                // The solver's own forces: inside the diamond to its tolerance, and on it.
                let weight = dv.mass * dv.g;
                let own: Vec<f64> = (0..d.force_long_n.len())
                    .map(|j| {
                        let normal =
                            weight + dv.downforce_per_speed2() * d.segment_speed_mps[j].powi(2);
                        (d.force_long_n[j].abs() / dv.friction_long()
                            + d.force_lat_n[j].abs() / dv.friction_lat()
                            - normal)
                            / weight
                    })
                    .collect();
                let worst = own.iter().fold(f64::MIN, |m, x| m.max(*x));
                assert!(worst <= 1e-5, "{case}: diamond exceeded by {worst} m g");
                assert!(worst >= -1e-4, "{case}: the diamond never holds ({worst})");
                // The lateral force is the mid speed's centripetal force.
                for j in 0..d.force_lat_n.len() {
                    let lat =
                        dv.mass * d.segment_speed_mps[j].powi(2) * d.segment_curvature_radpm[j];
                    assert!(
                        (lat - d.force_lat_n[j]).abs() <= 1e-6 * weight,
                        "{case} segment {j}: {lat} vs {}",
                        d.force_lat_n[j]
                    );
                }
                // Reported as held by the diamond (unless a limit of higher
                // preference, as the top speed, holds there too).
                cases += 1;
                held += usize::from(d.active_limit.contains(&ActiveLimit::Diamond));
                assert!(!d.active_limit.contains(&ActiveLimit::Grip), "{case}");
            }
        }
    }
    assert!(
        held * 10 >= cases * 9,
        "held by the diamond in {held} of {cases}"
    );
}

/// A stadium (two 200 m straights, two half circles of radius 40 m) with
/// points every metre or so of arc, evenly spaced on each piece, and the
/// indices of the points where two pieces meet.
fn stadium() -> (Vec<Point>, [usize; 5]) {
    let (l, r) = (200.0, 40.0);
    let arc = std::f64::consts::PI * r;
    let (ns, na) = (200, (arc / 1.0).round() as usize);
    let mut out = Vec::new();
    for i in 0..ns {
        out.push([l * i as f64 / ns as f64, 0.0]);
    }
    for i in 0..na {
        let a = std::f64::consts::PI * i as f64 / na as f64;
        out.push([l + r * a.sin(), r - r * a.cos()]);
    }
    for i in 0..ns {
        out.push([l - l * i as f64 / ns as f64, 2.0 * r]);
    }
    for i in 0..na {
        let a = std::f64::consts::PI * i as f64 / na as f64;
        out.push([-r * a.sin(), r + r * a.cos()]);
    }
    let n = out.len();
    (out, [0, ns, ns + na, 2 * ns + na, n])
}

#[test]
fn on_a_fine_stadium_the_forces_recomputed_from_the_speeds_stay_in_the_diamond_and_touch_it() {
    let (path, joints) = stadium();
    // Where a straight meets an arc the curvature has a kink that the
    // finite differences spread over the segments either side.
    let near_joint = |j: usize| joints.iter().any(|&k| j + 3 > k && j < k + 3);
    for veh in Vehicle::presets() {
        let dv = diamond(&veh);
        for mode in [LapMode::Standing, LapMode::Flying] {
            let case = format!("{} {mode:?}", veh.name);
            let d = min_lap_time_with(&path, &dv, mode, &SolverSettings::default()).unwrap();
            assert!(d.status.is_optimal(), "{case}");
            let excess: Vec<f64> = diamond_excess(&d, &dv)
                .into_iter()
                .enumerate()
                .map(|(j, x)| if near_joint(j) { f64::MIN } else { x })
                .collect();
            let worst = excess.iter().fold(f64::MIN, |m, x| m.max(*x));
            let jw = excess.iter().position(|x| *x == worst).unwrap();
            assert!(worst <= 1e-2, "{case}: excess {worst} m g at segment {jw}");
            // Held by the diamond where it brakes into the corners: the
            // recomputed forces are on it to the discretisation.
            assert!(worst >= -1e-2, "{case}: the diamond never holds ({worst})");
            let touching = excess.iter().filter(|x| x.abs() <= 1e-2).count();
            assert!(
                touching * 10 >= excess.len(),
                "{case}: {touching} on the diamond"
            );
            // The check can fail: the ellipse car combines more and leaves the diamond.
            let e = min_lap_time_with(&path, &veh, mode, &SolverSettings::default()).unwrap();
            let out = diamond_excess(&e, &veh)
                .into_iter()
                .fold(f64::MIN, f64::max);
            assert!(
                out > 5e-2,
                "{case}: the ellipse car stays in the diamond ({out})"
            );
        }
    }
}

#[test]
fn every_solver_method_agrees_with_clarabel_on_diamond_cars() {
    let clarabel = SolverSettings::clarabel(1e-9);
    let methods = [
        (
            "banded",
            SolverSettings {
                tolerance: 1e-9,
                reduced: false,
                ..SolverSettings::default()
            },
            1e-7,
        ),
        (
            // (The reduced method alone solves to the settings' tolerance:
            // at the default 1e-7 its gradient was off by 1 % of the
            // largest entry on ETHZ with the FS car, standing; the other
            // methods here solve at 1e-9 or finish exactly.)
            "reduced",
            SolverSettings {
                reduced: true,
                tolerance: 1e-10,
                ..SolverSettings::default()
            },
            1e-6,
        ),
        ("crossover", SolverSettings::reporting(), 1e-7),
        (
            "windows",
            SolverSettings {
                windows: true,
                ..SolverSettings::default()
            },
            1e-7,
        ),
    ];
    for (mode, n) in [(LapMode::Standing, 100), (LapMode::Flying, 160)] {
        for (track, path) in lines(n, mode) {
            for veh in Vehicle::presets() {
                let dv = diamond(&veh);
                let (r, gr) = min_lap_time_with_gradient(&path, &dv, mode, &clarabel).unwrap();
                assert!(r.status.is_optimal());
                let scale = gr.iter().map(|g| g[0].hypot(g[1])).fold(0.0, f64::max);
                for (name, settings, tol) in &methods {
                    let case = format!("{track} {} {mode:?} {name}", veh.name);
                    let (p, g) = min_lap_time_with_gradient(&path, &dv, mode, settings).unwrap();
                    assert!(p.status.is_optimal(), "{case}: {:?}", p.status);
                    let rel = (p.lap_time_s - r.lap_time_s).abs() / r.lap_time_s;
                    assert!(rel <= *tol, "{case}: {} vs {}", p.lap_time_s, r.lap_time_s);
                    let worst = g
                        .iter()
                        .zip(&gr)
                        .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
                        .fold(0.0, f64::max);
                    assert!(
                        worst <= 5e-4 * scale,
                        "{case}: gradient off by {worst} of {scale}"
                    );
                }
            }
        }
    }
}
