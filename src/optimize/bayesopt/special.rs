//! Special functions of the normal distribution for the acquisition
//! functions: erfc, erfcx, Φ, ln Φ, Φ⁻¹ and ln h(z) = ln(φ(z) + z Φ(z)).
//!
//! `erfc`/`erfcx` use the positive-term series of erf for |x| < 2 and the
//! Laplace continued fraction (60 terms) for x ≥ 2, both near machine
//! precision; the inverse normal CDF is Acklam's rational approximation
//! refined by one Halley step. `ln h` is evaluated as in Ament et al. (2023),
//! eq. 9, so that ln EI stays finite and smooth far below the incumbent:
//!
//! ```text
//! ln h(z) = ln(φ(z) + z Φ(z))                                     z > −1
//!         = −z²/2 − ln√(2π) + log1mexp(ln(erfcx(−z/√2) |z|) + ln√(π/2))   −1/√ε < z ≤ −1
//!         = −z²/2 − ln√(2π) − 2 ln|z|                              z ≤ −1/√ε
//! d ln h / dz = Φ(z) / h(z)
//! ```
//!
//! Reference: S. Ament et al., "Unexpected improvements to expected
//! improvement for Bayesian optimization", NeurIPS 2023; P. J. Acklam, "An
//! algorithm for computing the inverse normal cumulative distribution
//! function", 2003.

const SQRT_2: f64 = std::f64::consts::SQRT_2;
const FRAC_1_SQRT_PI: f64 = 0.564_189_583_547_756_3;
const SQRT_2PI: f64 = 2.506_628_274_631_000_5;
/// ln √(2π).
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;
/// ln √(π/2).
const LN_SQRT_PI_OVER_2: f64 = 0.225_791_352_644_727_4;

/// Complementary error function erfc(x) = 1 − erf(x).
pub fn erfc(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    if x < 2.0 {
        1.0 - erf_series(x)
    } else {
        (-x * x).exp() * erfcx_continued_fraction(x)
    }
}

/// Scaled complementary error function erfcx(x) = exp(x²) erfc(x).
pub fn erfcx(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 * (x * x).exp() - erfcx(-x);
    }
    if x < 2.0 {
        (x * x).exp() * (1.0 - erf_series(x))
    } else {
        erfcx_continued_fraction(x)
    }
}

/// erf(x) = (2/√π) e^{−x²} Σ 2ⁿ x^{2n+1} / (1·3·…·(2n+1)): all terms positive,
/// so no cancellation; used for 0 ≤ x < 2.
fn erf_series(x: f64) -> f64 {
    let x2 = x * x;
    let mut term = x;
    let mut sum = x;
    let mut n = 0.0;
    while term > 1e-17 * sum {
        n += 1.0;
        term *= 2.0 * x2 / (2.0 * n + 1.0);
        sum += term;
    }
    2.0 * FRAC_1_SQRT_PI * (-x2).exp() * sum
}

/// erfcx(x) = (1/√π) / (x + (1/2)/(x + 1/(x + (3/2)/(x + …)))), for x ≥ 2,
/// evaluated bottom-up; 60 terms reach full precision at x = 2.
fn erfcx_continued_fraction(x: f64) -> f64 {
    let mut t = x;
    for k in (1..=60).rev() {
        t = x + 0.5 * k as f64 / t;
    }
    FRAC_1_SQRT_PI / t
}

/// Standard normal density φ(z).
pub fn normal_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / SQRT_2PI
}

/// Standard normal distribution function Φ(z).
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * erfc(-z / SQRT_2)
}

/// ln Φ(z), accurate in both tails.
pub fn log_normal_cdf(z: f64) -> f64 {
    if z < 0.0 {
        let u = -z / SQRT_2;
        (0.5 * erfcx(u)).ln() - u * u
    } else {
        (-0.5 * erfc(z / SQRT_2)).ln_1p()
    }
}

/// Inverse of Φ: the z with Φ(z) = p (−∞ at 0, +∞ at 1, NaN outside [0, 1]).
pub fn inverse_normal_cdf(p: f64) -> f64 {
    if !(0.0..=1.0).contains(&p) {
        return f64::NAN;
    }
    if p == 0.0 {
        return f64::NEG_INFINITY;
    }
    if p == 1.0 {
        return f64::INFINITY;
    }
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const P_LOW: f64 = 0.02425;
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    let mut x = if p < P_LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p <= 1.0 - P_LOW {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    };
    // One Halley step on Φ(x) − p (Acklam's refinement) gives full precision.
    let e = normal_cdf(x) - p;
    let u = e * SQRT_2PI * (0.5 * x * x).exp();
    if u.is_finite() {
        x -= u / (1.0 + 0.5 * x * u);
    }
    x
}

/// ln(1 − eˣ) for x < 0, accurate near 0 and far below it.
fn log1mexp(x: f64) -> f64 {
    if x > -std::f64::consts::LN_2 {
        (-x.exp_m1()).ln()
    } else {
        (-x.exp()).ln_1p()
    }
}

/// ln h(z) with h(z) = φ(z) + z Φ(z), finite for every finite z (Ament et al.
/// 2023, eq. 9).
pub fn log_h(z: f64) -> f64 {
    if z > -1.0 {
        (normal_pdf(z) + z * normal_cdf(z)).ln()
    } else if z > -1.0 / f64::EPSILON.sqrt() {
        let u = -z / SQRT_2;
        -0.5 * z * z - LN_SQRT_2PI + log1mexp((erfcx(u) * -z).ln() + LN_SQRT_PI_OVER_2)
    } else {
        -0.5 * z * z - LN_SQRT_2PI - 2.0 * (-z).ln()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn erfc_and_erfcx_match_high_precision_values() {
        // Reference values from mpmath at 40 digits.
        let erfc_ref = [
            (0.1, 0.887_537_083_981_715),
            (0.5, 0.479_500_122_186_953_5),
            (1.0, 0.157_299_207_050_285_13),
            (1.9, 0.007_209_570_764_742_532_8),
            (2.0, 0.004_677_734_981_047_266),
            (2.5, 0.000_406_952_017_444_958_9),
            (3.0, 2.209_049_699_858_544e-5),
            (5.0, 1.537_459_794_428_035e-12),
            (10.0, 2.088_487_583_762_545e-45),
        ];
        for (x, v) in erfc_ref {
            assert!(rel(erfc(x), v) < 1e-13, "erfc({x}) = {} vs {v}", erfc(x));
            assert!((erfc(-x) - (2.0 - v)).abs() < 1e-15);
        }
        let erfcx_ref = [
            (0.7, 0.525_930_337_349_441),
            (2.0, 0.255_395_676_310_505_74),
            (5.0, 0.110_704_637_733_068_63),
            (30.0, 0.018_795_888_861_416_75),
            (1e3, 0.000_564_189_301_453_387_6),
        ];
        for (x, v) in erfcx_ref {
            assert!(rel(erfcx(x), v) < 1e-13, "erfcx({x}) = {} vs {v}", erfcx(x));
        }
        // The two branches agree where both are valid.
        for i in 0..20 {
            let x = 2.0 + i as f64 * 0.05;
            let series = (x * x).exp() * (1.0 - erf_series(x));
            // 1 − erf(x) carries an absolute rounding error of a few ulps of 1.
            let tol = 4.0 * f64::EPSILON / erfc(x);
            assert!(rel(series, erfcx_continued_fraction(x)) < tol, "x={x}");
        }
    }

    #[test]
    fn normal_log_cdf_and_inverse_match_high_precision_values() {
        let log_cdf_ref = [
            (-40.0, -804.608_442_013_753_8),
            (-10.0, -53.231_285_150_512_47),
            (-3.0, -6.607_726_221_510_35),
            (0.0, -std::f64::consts::LN_2),
            (2.0, -0.023_012_909_328_963_488),
            (8.0, -6.220_960_574_271_786e-16),
        ];
        for (z, v) in log_cdf_ref {
            assert!(
                rel(log_normal_cdf(z), v) < 1e-12,
                "lnΦ({z}) = {}",
                log_normal_cdf(z)
            );
        }
        let ppf_ref = [
            (1e-10, -6.361_340_902_404_056),
            (0.01, -2.326_347_874_040_841),
            (0.3, -0.524_400_512_708_040_8),
            (0.975, 1.959_963_984_540_054),
        ];
        for (p, v) in ppf_ref {
            assert!(rel(inverse_normal_cdf(p), v) < 1e-12, "Φ⁻¹({p})");
        }
        for i in 1..200 {
            let p = i as f64 / 200.0;
            assert!((normal_cdf(inverse_normal_cdf(p)) - p).abs() < 1e-15);
        }
    }

    #[test]
    fn log_h_matches_high_precision_values_and_the_asymptote() {
        let reference = [
            (-40.0, -808.298_568_356_619_9),
            (-10.0, -55.553_122_036_122_36),
            (-3.0, -7.869_686_059_603_029),
            (-1.0, -2.485_121_025_712_641_3),
            (-0.5, -1.620_516_264_387_32),
            (0.0, -0.918_938_533_204_672_7),
            (2.0, 0.697_383_545_788_228_3),
        ];
        for (z, v) in reference {
            assert!(rel(log_h(z), v) < 1e-11, "ln h({z}) = {}", log_h(z));
        }
        // h(z) ≈ φ(z)/z² (1 − 3/z² + 15/z⁴) for z ≪ 0.
        for z in [-1e3, -1e5, -1e7, -1e8] {
            let z2 = z * z;
            let asymptote =
                -0.5 * z2 - LN_SQRT_2PI - z2.ln() + (-3.0 / z2 + 15.0 / (z2 * z2)).ln_1p();
            assert!(rel(log_h(z), asymptote) < 1e-12, "z={z}");
        }
    }
}
