//! Synthetic track layouts that the built-in circuits do not cover: a
//! figure-eight whose center line crosses itself (a bridge), a track given
//! by sparse points, a hairpin. `tests/data/{figure_eight,sparse,hairpin}.json`
//! are these tracks as written by
//! `RACELINE_WRITE_LAYOUTS=1 cargo test --profile tests --test track_layouts`;
//! a test checks that the files are what the generator makes.

#![allow(dead_code)]

use serde_json::{json, Value};
use std::f64::consts::{PI, TAU};

/// A point (m).
pub type Point = [f64; 2];

/// The closed curve `f` (t in [0, 1)) resampled at `step(t)` metres of arc
/// length, with widths (left, right) `width(t)`: the JSON of a track.
fn track_json(
    name: &str,
    source: &str,
    f: &dyn Fn(f64) -> Point,
    step: &dyn Fn(f64) -> f64,
    width: &dyn Fn(f64) -> [f64; 2],
) -> Value {
    // A dense polyline of the curve with its arc length, walked in steps.
    let dense = 200_000;
    let pts: Vec<Point> = (0..=dense).map(|i| f(i as f64 / dense as f64)).collect();
    let mut arc = vec![0.0];
    for w in pts.windows(2) {
        let last = arc[arc.len() - 1];
        arc.push(last + (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]));
    }
    let length = arc[dense];
    let (mut center, mut widths) = (Vec::new(), Vec::new());
    let (mut s, mut i) = (0.0, 0);
    // Stop short of the closing point by at least half a step.
    while s < length - 0.5 * step(1.0) {
        while arc[i + 1] < s {
            i += 1;
        }
        let t = (i as f64 + (s - arc[i]) / (arc[i + 1] - arc[i])) / dense as f64;
        let p = f(t);
        let w = width(t);
        center.push([mm(p[0]), mm(p[1])]);
        widths.push([mm(w[0]), mm(w[1])]);
        s += step(t);
    }
    json!({
        "name": name,
        "center_line": center,
        "widths": widths,
        "source": source,
    })
}

/// Rounded to the millimetre, so that the files are exact and small.
fn mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// A figure-eight (a lemniscate of Gerono, x = a sin t, y = b sin t cos t)
/// 2.8 km round, whose two branches cross at the origin at 60 degrees (one
/// passes over the other on a bridge), points 5 m apart, starting 0.3 rad
/// past the crossing; 8-12 m wide (left 4-6 m, right 4-6 m, varying).
pub fn figure_eight() -> Value {
    let (a, b) = (560.0, 323.3);
    track_json(
        "figure_eight",
        "synthetic (tests/layouts/mod.rs): lemniscate of Gerono, a = 560 m, b = 323.3 m, \
         branches crossing at 60 degrees",
        &|t| {
            let u = TAU * t + 0.3;
            [a * u.sin(), b * u.sin() * u.cos()]
        },
        &|_| 5.0,
        &|t| {
            let u = TAU * t + 0.3;
            [5.0 + (3.0 * u).sin(), 5.0 + (2.0 * u).cos()]
        },
    )
}

/// A 10 m wide circuit (a rounded rectangle 900 m x 400 m with corners of
/// 60 m radius and one 120 m radius bend) given by points 20 m apart in
/// the corners and 40-100 m apart on the straights.
pub fn sparse() -> Value {
    // The boundary of the rectangle [-450, 450] x [-200, 200] rounded by
    // radius 60 m at three corners and 120 m at the fourth, walked
    // counter-clockwise from the middle of the bottom straight.
    let (hx, hy) = (450.0, 200.0);
    let radii = [60.0, 120.0, 60.0, 60.0];
    // Pieces: (straight length, then corner radius) for each side.
    let sides = [2.0 * hx, 2.0 * hy, 2.0 * hx, 2.0 * hy];
    let mut pieces: Vec<(f64, f64)> = Vec::new(); // (length, radius or 0)
    for k in 0..4 {
        let before = radii[(k + 3) % 4];
        let after = radii[k];
        let mut straight = sides[k] - before - after;
        if k == 0 {
            // Start in the middle of the bottom straight: half of it first,
            // the other half last.
            straight /= 2.0;
        }
        pieces.push((straight, 0.0));
        pieces.push((after * PI / 2.0, after));
    }
    pieces.push(((sides[0] - radii[3] - radii[0]) / 2.0, 0.0));
    let total: f64 = pieces.iter().map(|p| p.0).sum();
    // The curve by arc length: position and heading integrated piece by piece.
    let curve = move |t: f64| -> (Point, f64) {
        let mut s = t * total;
        let (mut p, mut heading) = ([0.0, -hy], 0.0f64);
        for &(len, r) in &pieces {
            let l = s.min(len);
            if r == 0.0 {
                p = [p[0] + l * heading.cos(), p[1] + l * heading.sin()];
            } else {
                let turn = l / r;
                p = [
                    p[0] + r * ((heading + turn).sin() - heading.sin()),
                    p[1] - r * ((heading + turn).cos() - heading.cos()),
                ];
                heading += turn;
            }
            s -= l;
            if s <= 0.0 {
                return (p, if r == 0.0 { 0.0 } else { 1.0 / r });
            }
        }
        (p, 0.0)
    };
    // Steps of 20 m in the corners and a repeating 100, 70, 40, 90 m on the
    // straights (the pattern is indexed by position so it is deterministic).
    let pattern = [100.0, 70.0, 40.0, 90.0];
    track_json(
        "sparse",
        "synthetic (tests/layouts/mod.rs): rounded rectangle 900 m x 400 m, corners of \
         60 m and 120 m radius, points 20-100 m apart, 10 m wide",
        &|t| curve(t).0,
        &|t| {
            let (_, kappa) = curve(t);
            if kappa > 0.0 {
                20.0
            } else {
                pattern[((t * total) / 37.0) as usize % pattern.len()]
            }
        },
        &|_| [5.0, 5.0],
    )
}

/// A teardrop circuit 1.4 km round: a hairpin of 10 m radius (190 degrees)
/// at one end, a 60 m loop at the other, 600 m apart, joined by straights;
/// 10 m wide (the inner edge of the hairpin 5 m from its center), points
/// 3 m apart.
pub fn hairpin() -> Value {
    let (r1, r2, dist): (f64, f64, f64) = (10.0, 60.0, 600.0);
    // The boundary of the convex hull of the two discs, counter-clockwise.
    // The tangent points are at angle theta from the x axis on each circle.
    let theta = ((r1 - r2) / dist).acos();
    let arc2 = 2.0 * theta * r2;
    let straight = (dist * dist - (r2 - r1) * (r2 - r1)).sqrt();
    let arc1 = (TAU - 2.0 * theta) * r1;
    let total = arc2 + straight + arc1 + straight;
    let at = move |t: f64| -> Point {
        let s = t * total;
        let on = |c: Point, r: f64, a: f64| [c[0] + r * a.cos(), c[1] + r * a.sin()];
        let (c1, c2) = ([0.0, 0.0], [dist, 0.0]);
        if s < arc2 {
            on(c2, r2, -theta + s / r2)
        } else if s < arc2 + straight {
            let (a, b) = (on(c2, r2, theta), on(c1, r1, theta));
            let f = (s - arc2) / straight;
            [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
        } else if s < arc2 + straight + arc1 {
            on(c1, r1, theta + (s - arc2 - straight) / r1)
        } else {
            let (a, b) = (on(c1, r1, -theta), on(c2, r2, -theta));
            let f = (s - arc2 - straight - arc1) / straight;
            [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
        }
    };
    track_json(
        "hairpin",
        "synthetic (tests/layouts/mod.rs): convex hull of circles of 10 m and 60 m radius \
         600 m apart, 10 m wide",
        &at,
        &|_| 3.0,
        &|_| [5.0, 5.0],
    )
}

/// Every layout with its file name under `tests/data/`.
pub fn all() -> Vec<(&'static str, Value)> {
    vec![
        ("figure_eight.json", figure_eight()),
        ("sparse.json", sparse()),
        ("hairpin.json", hairpin()),
    ]
}
