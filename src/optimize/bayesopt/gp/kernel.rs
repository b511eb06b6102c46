//! The ARD Matérn-5/2 kernel: its value and slope, and the scaled squared
//! distances it is evaluated on.

pub(super) const SQRT5: f64 = 2.236_067_977_499_79;

/// The points `x` (each of `d` coordinates) dimension-major: `j * n + a`.
pub(super) fn dimension_major(x: &[Vec<f64>], d: usize) -> Vec<f64> {
    let n = x.len();
    let mut cols = vec![0.0; n * d];
    for (a, xa) in x.iter().enumerate() {
        for (j, v) in xa.iter().enumerate() {
            cols[j * n + a] = *v;
        }
    }
    cols
}

/// `out[b] = Σ_j (p_j − cols[j n + b])² w_j` over `b` in `range`, the
/// scaled squared distances from `p` to the points of the dimension-major
/// `cols` (`n` points): the same operations in the same order as
/// [`kernel_unit`]'s sum for each pair, done for all `b` at once (which
/// vectorises).
#[inline]
pub(super) fn scaled_sq_dists(
    p: &[f64],
    cols: &[f64],
    n: usize,
    inv_ell2: &[f64],
    range: std::ops::Range<usize>,
    out: &mut [f64],
) {
    out.iter_mut().for_each(|v| *v = 0.0);
    for (j, (pj, w)) in p.iter().zip(inv_ell2).enumerate() {
        let col = &cols[j * n + range.start..j * n + range.end];
        for (o, q) in out.iter_mut().zip(col) {
            let diff = pj - q;
            *o += diff * diff * w;
        }
    }
}

/// Matérn-5/2 value and `-(1/r) dk/dr` (finite at r = 0) for unit variance.
#[inline]
pub(super) fn matern52(r: f64) -> (f64, f64) {
    let e = (-SQRT5 * r).exp();
    let k = (1.0 + SQRT5 * r + 5.0 / 3.0 * r * r) * e;
    let dk = 5.0 / 3.0 * (1.0 + SQRT5 * r) * e;
    (k, dk)
}

/// Unit-variance Matérn-5/2 kernel between two points.
pub(super) fn kernel_unit(a: &[f64], b: &[f64], inv_ell2: &[f64]) -> f64 {
    let r2: f64 = a
        .iter()
        .zip(b)
        .zip(inv_ell2)
        .map(|((p, q), w)| (p - q) * (p - q) * w)
        .sum();
    matern52(r2.sqrt()).0
}
