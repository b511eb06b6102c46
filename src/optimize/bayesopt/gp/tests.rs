//! The Gaussian process against textbook computations, finite differences
//! and its own refactorisations.

use super::kernel::*;
use super::likelihood::*;
use super::linalg::*;
use super::model::*;
use super::settings::GpError;
use super::settings::GpSettings;
use super::settings::Hyperparameters;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn settings_without_priors() -> GpSettings {
    GpSettings {
        use_priors: false,
        ..GpSettings::default()
    }
}

fn random_data(n: usize, d: usize, seed: u64) -> (Vec<Vec<f64>>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x: Vec<Vec<f64>> = (0..n)
        .map(|_| (0..d).map(|_| rng.random::<f64>()).collect())
        .collect();
    let y = x
        .iter()
        .map(|p| {
            10.0 + p
                .iter()
                .enumerate()
                .map(|(j, v)| ((j + 1) as f64 * v).sin())
                .sum::<f64>()
                + 0.01 * rng.random::<f64>()
        })
        .collect();
    (x, y)
}

fn some_hyper(d: usize) -> Hyperparameters {
    Hyperparameters {
        log_lengthscales: (0..d).map(|j| (0.3 + 0.2 * j as f64).ln()).collect(),
        log_outputscale: 0.4,
        log_noise: (1e-3f64).ln(),
        mean: 0.2,
    }
}

#[test]
fn posterior_matches_a_dense_textbook_computation() {
    let (x, y) = random_data(7, 2, 1);
    let hyper = some_hyper(2);
    let gp = Gp::fit_fixed(&x, &y, hyper.clone(), &GpSettings::default()).expect("fit");

    // Independent computation in original units with an explicit inverse.
    let n = x.len();
    let (ym, ys) = {
        let m = y.iter().sum::<f64>() / n as f64;
        let v = y.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n as f64 - 1.0);
        (m, v.sqrt())
    };
    let ell: Vec<f64> = hyper.log_lengthscales.iter().map(|v| v.exp()).collect();
    let sf2 = hyper.log_outputscale.exp() * ys * ys;
    let sn2 = hyper.log_noise.exp() * ys * ys;
    let kern = |a: &[f64], b: &[f64]| {
        let r = a
            .iter()
            .zip(b)
            .zip(&ell)
            .map(|((p, q), l)| ((p - q) / l).powi(2))
            .sum::<f64>()
            .sqrt();
        sf2 * (1.0 + 5f64.sqrt() * r + 5.0 * r * r / 3.0) * (-(5f64.sqrt()) * r).exp()
    };
    let k = DMatrix::from_fn(n, n, |a, b| {
        kern(&x[a], &x[b]) + if a == b { sn2 } else { 0.0 }
    });
    let k_inv = k.clone().try_inverse().expect("invertible");
    let m0 = ym + ys * hyper.mean;
    let resid = DVector::from_iterator(n, y.iter().map(|v| v - m0));
    let tests = [vec![0.1, 0.9], vec![0.5, 0.5], x[3].clone()];
    for t in &tests {
        let ks = DVector::from_iterator(n, x.iter().map(|xi| kern(t, xi)));
        let mean = m0 + (ks.transpose() * &k_inv * &resid)[0];
        let var = sf2 - (ks.transpose() * &k_inv * &ks)[0];
        let (pm, pv) = gp.predict(t);
        assert!((pm - mean).abs() < 1e-9 * mean.abs(), "{pm} vs {mean}");
        assert!((pv - var).abs() < 1e-9 * sf2, "{pv} vs {var}");
    }
    let (jm, jc) = gp.joint_posterior(&tests);
    for a in 0..tests.len() {
        let (pm, pv) = gp.predict(&tests[a]);
        assert!((jm[a] - pm).abs() < 1e-10 * pm.abs());
        assert!((jc[(a, a)] - pv).abs() < 1e-9 * sf2);
        for b in 0..tests.len() {
            let ka = DVector::from_iterator(n, x.iter().map(|xi| kern(&tests[a], xi)));
            let kb = DVector::from_iterator(n, x.iter().map(|xi| kern(&tests[b], xi)));
            let c = kern(&tests[a], &tests[b]) - (ka.transpose() * &k_inv * &kb)[0];
            assert!((jc[(a, b)] - c).abs() < 1e-9 * sf2);
        }
    }
}

#[test]
fn extended_model_equals_a_fresh_factorisation() {
    let (x, y) = random_data(40, 3, 4);
    let settings = GpSettings::default();
    let hyper = some_hyper(3);
    let mut gp = Gp::fit_fixed(&x[..25], &y[..25], hyper.clone(), &settings).expect("fit");
    // One point at a time, then the rest at once; the outputs of the
    // first points change as well (as the search's fallback targets do).
    let mut y2 = y.clone();
    y2[3] += 0.5;
    for n in 26..=30 {
        gp = gp.extended(&x[..n], &y2[..n], &settings).expect("extend");
    }
    let gp = gp.extended(&x, &y2, &settings).expect("extend");
    let fresh = Gp::fit_fixed(&x, &y2, hyper, &settings).expect("fit");
    assert_eq!(gp.jitter(), fresh.jitter());
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-10 * (1.0 + b.abs());
    for (a, b) in gp.l.iter().zip(fresh.l.iter()) {
        assert!(close(*a, *b), "L: {a} vs {b}");
    }
    for (a, b) in gp.v_train.iter().zip(fresh.v_train.iter()) {
        assert!(close(*a, *b), "V: {a} vs {b}");
    }
    assert!(close(
        gp.log_marginal_likelihood(),
        fresh.log_marginal_likelihood()
    ));
    assert!(close(gp.log_posterior(), fresh.log_posterior()));
    for t in [vec![0.2, 0.7, 0.1], x[31].clone(), vec![0.9, 0.9, 0.5]] {
        let (m, v) = gp.predict(&t);
        let (fm, fv) = fresh.predict(&t);
        assert!(close(m, fm) && close(v, fv), "{m} {v} vs {fm} {fv}");
    }
}

#[test]
fn the_noise_map_takes_a_kernel_to_the_posterior_cross_covariance() {
    // C k against k − V' L⁻¹ k, the form without K⁻¹, down to a noise
    // at the floor, and on an extended model.
    let (x, y) = random_data(40, 3, 21);
    for log_noise in [(1e-6f64).ln(), (1e-2f64).ln()] {
        let hyper = Hyperparameters {
            log_noise,
            ..some_hyper(3)
        };
        let full = Gp::fit_fixed(&x, &y, hyper.clone(), &GpSettings::default()).expect("fit");
        let part = Gp::fit_fixed(&x[..30], &y[..30], hyper, &GpSettings::default())
            .expect("fit")
            .extended(&x, &y, &GpSettings::default())
            .expect("extended");
        for gp in [full, part] {
            let map = gp.noise_map();
            for p in [
                [0.1, 0.5, 0.9],
                [0.33, 0.71, 0.2],
                x[7].clone().try_into().expect("3"),
            ] {
                let direct = gp.train_cross_covariance(&p);
                let via = &map * gp.kernel_std(&p);
                let scale = direct.amax().max(1e-3 * gp.y_std * gp.y_std);
                assert!(
                    (&via - &direct).amax() <= 1e-8 * scale,
                    "noise {}: {} apart, scale {scale}",
                    log_noise.exp(),
                    (&via - &direct).amax()
                );
            }
        }
    }
}

#[test]
fn batched_prediction_equals_the_per_point_loop() {
    let (x, y) = random_data(30, 4, 6);
    let gp = Gp::fit_fixed(&x, &y, some_hyper(4), &GpSettings::default()).expect("fit");
    let (tests, _) = random_data(25, 4, 7);
    let (means, vars) = gp.predict_batch(&tests);
    for (t, (m, v)) in tests.iter().zip(means.iter().zip(&vars)) {
        let (pm, pv) = gp.predict(t);
        assert!((m - pm).abs() <= 1e-12 * pm.abs(), "{m} vs {pm}");
        assert!((v - pv).abs() <= 1e-12 * (1.0 + pv), "{v} vs {pv}");
    }
}

#[test]
fn a_model_extended_by_other_inputs_is_refactorised() {
    let (x, y) = random_data(12, 2, 5);
    let settings = GpSettings::default();
    let gp = Gp::fit_fixed(&x[..6], &y[..6], some_hyper(2), &settings).expect("fit");
    let other: Vec<Vec<f64>> = x.iter().rev().cloned().collect();
    let ext = gp.extended(&other, &y, &settings).expect("extend");
    let fresh = Gp::fit_fixed(&other, &y, some_hyper(2), &settings).expect("fit");
    assert_eq!(ext.predict(&[0.3, 0.3]), fresh.predict(&[0.3, 0.3]));
}

#[test]
fn log_marginal_likelihood_gradient_matches_finite_differences() {
    let (x, y) = random_data(15, 3, 2);
    let hyper = some_hyper(3);
    for settings in [settings_without_priors(), GpSettings::default()] {
        let f = |h: &Hyperparameters| {
            if settings.use_priors {
                log_posterior_and_gradient(&x, &y, h, &settings).expect("eval")
            } else {
                lml_and_gradient(&x, &y, h, &settings).expect("eval")
            }
        };
        let (_, grad) = f(&hyper);
        let theta = hyper.to_vec();
        for k in 0..theta.len() {
            let h = 1e-5;
            let mut tp = theta.clone();
            tp[k] += h;
            let mut tm = theta.clone();
            tm[k] -= h;
            let fd = (f(&Hyperparameters::from_vec(&tp, 3)).0
                - f(&Hyperparameters::from_vec(&tm, 3)).0)
                / (2.0 * h);
            let tol = 1e-5 * grad[k].abs().max(1e-2);
            assert!(
                (fd - grad[k]).abs() < tol,
                "component {k}: analytic {} vs fd {fd}",
                grad[k]
            );
        }
    }
}

#[test]
fn gp_fitted_to_sine_samples_interpolates_and_is_unsure_between_samples() {
    let truth = |x: f64| (6.0 * x).sin();
    let x: Vec<Vec<f64>> = (0..12).map(|i| vec![i as f64 / 11.0]).collect();
    let y: Vec<f64> = x.iter().map(|p| truth(p[0])).collect();
    let gp = Gp::fit(&x, &y, &GpSettings::default(), None).expect("fit");
    for i in 0..11 {
        let t = (i as f64 + 0.5) / 11.0;
        let (m, _) = gp.predict(&[t]);
        assert!((m - truth(t)).abs() < 0.02, "at {t}: {m} vs {}", truth(t));
    }
    let noise = gp.noise_variance();
    let (_, v_train) = gp.predict(&x[5]);
    let (_, v_mid) = gp.predict(&[5.5 / 11.0]);
    assert!(v_train <= 1.01 * noise, "{v_train} vs noise {noise}");
    assert!(v_mid > 2.0 * v_train, "{v_mid} vs {v_train}");
}

#[test]
fn warm_started_fit_is_at_least_as_good_as_its_start() {
    let (x, y) = random_data(30, 4, 3);
    for settings in [settings_without_priors(), GpSettings::default()] {
        let start = some_hyper(4);
        let at_start = Gp::fit_fixed(&x, &y, start.clone(), &settings).expect("fixed");
        let fitted = Gp::fit(&x, &y, &settings, Some(&start)).expect("fit");
        assert!(fitted.log_posterior() >= at_start.log_posterior());
        if !settings.use_priors {
            assert!(fitted.log_marginal_likelihood() >= at_start.log_marginal_likelihood());
        }
        assert!(fitted.log_posterior() > at_start.log_posterior() + 1e-3);
        // A refit from the optimum stays there (up to the line search).
        let again = Gp::fit(&x, &y, &settings, Some(fitted.hyperparameters())).expect("refit");
        assert!(again.log_posterior() >= fitted.log_posterior() - 1e-9);
    }
}

#[test]
fn duplicated_points_without_noise_factorise_with_jitter() {
    let x = vec![vec![0.2], vec![0.2], vec![0.7], vec![0.7], vec![0.9]];
    let y = vec![1.0, 1.2, 2.0, 2.0, 1.5];
    let settings = GpSettings {
        noise_floor: 0.0,
        ..GpSettings::default()
    };
    let hyper = Hyperparameters {
        log_lengthscales: vec![(0.3f64).ln()],
        log_outputscale: 0.0,
        log_noise: -700.0,
        mean: 0.0,
    };
    let gp = Gp::fit_fixed(&x, &y, hyper, &settings).expect("jitter rescues");
    assert!(gp.jitter() > 0.0);
    let (m, v) = gp.predict(&[0.2]);
    assert!((m - 1.1).abs() < 1e-3, "mean of duplicates {m}");
    assert!(v.is_finite() && v >= 0.0);
}

#[test]
fn non_finite_inputs_are_errors_not_panics() {
    let (mut x, mut y) = random_data(5, 2, 4);
    let s = GpSettings::default();
    y[2] = f64::NAN;
    assert!(matches!(
        Gp::fit(&x, &y, &s, None),
        Err(GpError::BadInput(_))
    ));
    y[2] = 1.0;
    x[1][0] = f64::NAN;
    assert!(matches!(
        Gp::fit(&x, &y, &s, None),
        Err(GpError::BadInput(_))
    ));
    assert!(matches!(
        Gp::fit_fixed(&x, &y, some_hyper(2), &s),
        Err(GpError::BadInput(_))
    ));
    x[1][0] = 0.5;
    let mut h = some_hyper(2);
    h.mean = f64::NAN;
    assert!(matches!(
        Gp::fit_fixed(&x, &y, h, &s),
        Err(GpError::BadInput(_))
    ));
    assert!(Gp::fit(&x, &y[..4], &s, None).is_err());
    assert!(Gp::fit(&[], &[], &s, None).is_err());
}

#[test]
fn constant_outputs_fit_and_predict_the_constant() {
    let x: Vec<Vec<f64>> = (0..6).map(|i| vec![i as f64 / 5.0, 0.3]).collect();
    let y = vec![4.2; 6];
    let gp = Gp::fit(&x, &y, &GpSettings::default(), None).expect("fit");
    let (m, v) = gp.predict(&[0.45, 0.3]);
    assert!((m - 4.2).abs() < 1e-6);
    assert!(v.is_finite());
}

#[test]
fn prediction_gradients_match_finite_differences() {
    let (x, y) = random_data(12, 3, 5);
    let gp = Gp::fit_fixed(&x, &y, some_hyper(3), &GpSettings::default()).expect("fit");
    let p = vec![0.3, 0.6, 0.45];
    let (_, _, dm, dv) = gp.predict_with_gradient(&p);
    for j in 0..3 {
        let h = 1e-6;
        let mut a = p.clone();
        a[j] += h;
        let mut b = p.clone();
        b[j] -= h;
        let (ma, va) = gp.predict(&a);
        let (mb, vb) = gp.predict(&b);
        assert!(((ma - mb) / (2.0 * h) - dm[j]).abs() < 1e-5 * dm[j].abs().max(1.0));
        assert!(((va - vb) / (2.0 * h) - dv[j]).abs() < 1e-5 * dv[j].abs().max(1e-2));
    }
}

#[test]
fn vectorised_kernels_and_blocked_solves_are_bit_identical_to_the_per_pair_loops() {
    let (x, y) = random_data(37, 5, 8);
    let gp = Gp::fit_fixed(&x, &y, some_hyper(5), &GpSettings::default()).expect("fit");
    let (tests, _) = random_data(41, 5, 9);
    let ks = gp.cross_kernel(&tests);
    for (c, t) in tests.iter().enumerate() {
        let (k, jac) = gp.kernel_std_with_jacobian(t);
        for (r, xr) in x.iter().enumerate() {
            // The loops these replace, term for term.
            let r2: f64 = t
                .iter()
                .zip(xr)
                .zip(&gp.inv_ell2)
                .map(|((a, b), w)| (a - b) * (a - b) * w)
                .sum();
            let (kv, dk) = matern52(r2.sqrt());
            assert_eq!(
                ks[(r, c)],
                gp.outputscale * kernel_unit(t, xr, &gp.inv_ell2)
            );
            assert_eq!(k[r], gp.outputscale * kv);
            for (j, ((a, b), w)) in t.iter().zip(xr).zip(&gp.inv_ell2).enumerate() {
                assert_eq!(jac[(r, j)], -gp.outputscale * dk * (a - b) * w);
            }
        }
    }
    let k = DMatrix::from_fn(37, 37, |a, b| {
        gp.outputscale * kernel_unit(&x[a], &x[b], &gp.inv_ell2) + if a == b { 1e-3 } else { 0.0 }
    });
    let ours = cholesky_lower(k.clone()).expect("positive definite");
    let theirs = nalgebra::Cholesky::new(k).expect("positive definite").l();
    assert_eq!(ours, theirs);
    assert!(cholesky_lower(DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0])).is_none());
    let mut blocked = ks.clone();
    solve_lower_by_blocks(&gp.l, &mut blocked);
    let mut columnwise = ks;
    gp.l.solve_lower_triangular_unchecked_mut(&mut columnwise);
    assert_eq!(blocked, columnwise);
}

#[test]
fn the_fit_objective_equals_the_textbook_formulas() {
    // The log marginal likelihood and its length-scale gradient from a
    // dense inverse, against `evaluate` (which forms neither K⁻¹ nor the
    // pair distances the same way): on uniform points, and on points
    // clustered far from the origin (half of them within 1e-3 of
    // (0.9, 0.9, 0.9), as a search closing in on its incumbent), where
    // distances from a Gram product would cancel without centring.
    let (ux, uy) = random_data(23, 3, 10);
    let (cx, cy) = random_data(24, 3, 11);
    let clustered: Vec<Vec<f64>> = cx
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if i % 2 == 0 {
                p.iter().map(|v| 0.9 + 1e-3 * v).collect()
            } else {
                p.clone()
            }
        })
        .collect();
    for (x, y) in [(ux, uy), (clustered, cy)] {
        textbook_check(&x, &y);
    }
}

fn textbook_check(x: &[Vec<f64>], y: &[f64]) {
    let h = some_hyper(3);
    let (data, _, _) = Data::new(x, y).expect("data");
    let e = evaluate(&data, &h.to_vec(), 1e-6, false).expect("eval");
    let n = x.len();
    let ell: Vec<f64> = h.log_lengthscales.iter().map(|v| v.exp()).collect();
    let (sf2, sn2) = (h.log_outputscale.exp(), h.log_noise.exp());
    let r = |a: usize, b: usize| {
        (0..3)
            .map(|j| ((x[a][j] - x[b][j]) / ell[j]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let kern =
        |r: f64| sf2 * (1.0 + 5f64.sqrt() * r + 5.0 * r * r / 3.0) * (-(5f64.sqrt()) * r).exp();
    let k = DMatrix::from_fn(n, n, |a, b| kern(r(a, b)) + if a == b { sn2 } else { 0.0 });
    let k_inv = k.clone().try_inverse().expect("invertible");
    let resid = data.z.add_scalar(-h.mean);
    let alpha = &k_inv * &resid;
    let lml = -0.5 * resid.dot(&alpha) - 0.5 * k.determinant().ln() - 0.5 * n as f64 * LN_2PI;
    assert!((e.lml - lml).abs() < 1e-9 * lml.abs(), "{} vs {lml}", e.lml);
    for j in 0..3 {
        // ∂K/∂ln ℓ_j = σ_f² (5/3)(1 + √5 r) e^{−√5 r} Δ_j² / ℓ_j².
        let dk = DMatrix::from_fn(n, n, |a, b| {
            let rr = r(a, b);
            sf2 * 5.0 / 3.0
                * (1.0 + 5f64.sqrt() * rr)
                * (-(5f64.sqrt()) * rr).exp()
                * ((x[a][j] - x[b][j]) / ell[j]).powi(2)
        });
        let w = &alpha * alpha.transpose() - &k_inv;
        let g = 0.5 * (w * dk).trace();
        assert!(
            (e.grad[j] - g).abs() < 1e-9 * g.abs().max(1.0),
            "{} vs {g}",
            e.grad[j]
        );
    }
}

#[test]
fn triangular_inverse_times_factor_is_identity() {
    let (x, y) = random_data(9, 2, 7);
    let gp = Gp::fit_fixed(&x, &y, some_hyper(2), &GpSettings::default()).expect("fit");
    let inv = lower_triangular_inverse(&gp.l);
    let err = (&inv * &gp.l - DMatrix::<f64>::identity(9, 9)).abs().max();
    assert!(err < 1e-10, "{err}");
}
