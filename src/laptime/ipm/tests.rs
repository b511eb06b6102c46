//! The interior-point method's parts against closed forms.

use super::band::*;
use super::cones::*;

#[test]
#[allow(clippy::needless_range_loop)]
fn band_cholesky_solves_band_with_border() {
    for (n, nband, width) in [
        (12, 10, 3),
        (9, 9, 2),
        (7, 4, 1),
        (4, 2, 3),
        (30, 28, 8),
        (40, 37, 3),
        (5, 3, 0),
        (3, 0, 2),
    ] {
        let shape = Shape { n, nband, width };
        // A diagonally dominant matrix of the shape.
        let mut h = vec![vec![0.0; n]; n];
        for i in 0..n {
            for j in 0..=i {
                if shape.slot(i, j).is_some() {
                    let v = ((i * 7 + j * 3) % 5) as f64 * 0.1 + if i == j { 4.0 } else { 0.0 };
                    h[i][j] = v;
                    h[j][i] = v;
                }
            }
        }
        let mut chol = BandCholesky::new(shape);
        for (i, row) in h.iter().enumerate() {
            for (j, &v) in row.iter().enumerate().take(i + 1) {
                if let Some(slot) = shape.slot(i, j) {
                    chol.data[slot] += v;
                }
            }
        }
        assert!(chol.factor());
        let x_true: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut b: Vec<f64> = h.iter().map(|row| dot(row, &x_true)).collect();
        chol.solve(&mut b);
        for (a, t) in b.iter().zip(&x_true) {
            assert!((a - t).abs() < 1e-12, "{a} vs {t}");
        }
    }
}

#[test]
fn all_finite_finds_any_nan_or_infinity_in_every_lane_and_the_rest() {
    assert!(all_finite(&[]));
    assert!(all_finite(&[1.0, -2.0, 0.0, 1e300, -1e-300, 5.0, 7.0]));
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for len in 1..=9 {
            for at in 0..len {
                let mut v = vec![1.5; len];
                v[at] = bad;
                assert!(!all_finite(&v), "{bad} at {at} of {len}");
            }
        }
    }
}

#[test]
fn dot_wide_is_the_dot_product() {
    for len in 0..=11 {
        let a: Vec<f64> = (0..len).map(|i| (i as f64 * 0.7).sin()).collect();
        let b: Vec<f64> = (0..len).map(|i| (i as f64 * 1.3).cos()).collect();
        let exact: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((dot_wide(&a, &b) - exact).abs() < 1e-14, "{len}");
    }
}

#[test]
fn the_step_of_both_sides_is_the_least_of_each_sides_step() {
    let cones = Cones { nlin: 2, nsoc: 2 };
    // Points inside the cones, directions leaving them on one side or
    // the other or not at all.
    let s = [1.0, 2.0, 3.0, 0.5, 1.0, 2.0, 1.0, 0.2];
    let z = [0.5, 1.0, 2.0, 0.1, -0.3, 1.5, 0.4, 0.4];
    let leaves = [-2.0, 0.5, -1.0, 2.0, 0.0, -4.0, 1.0, 3.0];
    let stays = [1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0];
    for (ds, dz) in [
        (leaves, stays),
        (stays, leaves),
        (leaves, leaves),
        (stays, stays),
    ] {
        let both = cones.max_step(&s, &ds, &z, &dz, 10.0);
        let each = cones
            .max_step_one(&s, &ds, 10.0)
            .min(cones.max_step_one(&z, &dz, 10.0));
        assert_eq!(both, each);
        if both.is_finite() {
            // At the step one of the cones is on its boundary.
            let at = |u: &[f64], du: &[f64]| -> Vec<f64> {
                u.iter().zip(du).map(|(a, b)| a + both * b).collect()
            };
            let (sa, za) = (at(&s, &ds), at(&z, &dz));
            let margin = |u: &[f64]| {
                let lin = u[..2].iter().fold(f64::INFINITY, |m, &v| m.min(v));
                u[2..]
                    .chunks(3)
                    .fold(lin, |m, c| m.min(c[0] - c[1].hypot(c[2])))
            };
            assert!(margin(&sa).min(margin(&za)).abs() < 1e-12, "{both}");
        }
    }
}

#[test]
fn nesterov_todd_scaling_maps_z_to_s() {
    let cones = Cones { nlin: 1, nsoc: 1 };
    let s = [0.3, 2.0, 0.5, -0.7];
    let z = [1.2, 1.5, -0.3, 0.9];
    let mut sc = Scaling::new(cones);
    assert!(sc.update(&s, &z));
    let (mut ws, mut wz, mut back) = ([0.0; 4], [0.0; 4], [0.0; 4]);
    sc.apply(&s, &mut ws, Power::WInv);
    sc.apply(&z, &mut wz, Power::W);
    back[0] = s[0] / (sc.w[0] * sc.w[0]);
    back[1..].copy_from_slice(&cone_winv2(&sc.cone[0], [s[1], s[2], s[3]]));
    for k in 0..4 {
        assert!((ws[k] - sc.lambda[k]).abs() < 1e-12, "W^-1 s = lambda");
        assert!((wz[k] - sc.lambda[k]).abs() < 1e-12, "W z = lambda");
        assert!((back[k] - z[k]).abs() < 1e-12, "W^-2 s = z");
    }
    // The entries of W^-2 give the same product.
    let m = sc.winv2_cone(0);
    let full = [[m[0], m[3], m[4]], [m[3], m[1], m[5]], [m[4], m[5], m[2]]];
    for (a, row) in full.iter().enumerate() {
        let v: f64 = row.iter().zip(&s[1..]).map(|(x, y)| x * y).sum();
        assert!((v - z[1 + a]).abs() < 1e-12);
    }
    assert!((sc.winv2_lin(0) * s[0] - z[0]).abs() < 1e-12);
}

#[test]
fn jordan_division_inverts_the_product() {
    let cones = Cones { nlin: 1, nsoc: 1 };
    let u = [0.5, 2.0, 0.3, -1.1];
    let x = [1.7, -0.4, 0.8, 0.25];
    let mut d = [0.0; 4];
    cones.jordan(&u, &x, &mut d);
    let a = &u[1..];
    let inv = [1.0 / (a[0] * a[0] - a[1] * a[1] - a[2] * a[2]), 1.0 / a[0]];
    let back = jordan_div3(a, &inv, &d[1..]);
    assert!((d[0] / u[0] - x[0]).abs() < 1e-12);
    for k in 0..3 {
        assert!((back[k] - x[k + 1]).abs() < 1e-12);
    }
}

#[test]
fn soc_step_reaches_the_boundary() {
    let u = [2.0, 0.5, 0.0];
    let du = [-1.0, 0.5, 0.3];
    let alpha = soc_step(&u, &du);
    let p: Vec<f64> = u.iter().zip(&du).map(|(a, b)| a + alpha * b).collect();
    assert!((p[0] - norm(&p[1..])).abs() < 1e-12, "on the boundary");
    assert_eq!(soc_step(&u, &[1.0, 0.0, 0.0]), f64::INFINITY);
}
