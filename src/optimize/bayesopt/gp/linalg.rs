//! The dense linear algebra of the Gaussian process: Cholesky factors (with
//! jitter), triangular inverses and blocked forward substitution, each
//! bit-identical to nalgebra's algorithm it replaces.

use super::settings::GpError;
use nalgebra::DMatrix;

/// Relative jitters tried, in order, when a kernel matrix is factorised.
pub(super) const JITTERS: [f64; 8] = [0.0, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3];
/// Smallest accepted squared Cholesky pivot, relative to the mean diagonal.
pub(super) const MIN_PIVOT: f64 = 1e-13;

/// The lower Cholesky factor of the symmetric `m` (its lower triangle
/// read), with a zero upper triangle; `None` where a pivot is not positive.
/// nalgebra's left-looking algorithm (`Cholesky::new`), the same operations
/// in the same order, so bit-identical, on contiguous column slices (which
/// vectorise) instead of its strided generic loops.
pub fn cholesky_lower(mut m: DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = m.nrows();
    assert_eq!(n, m.ncols(), "the matrix must be square");
    let s = m.as_mut_slice();
    for j in 0..n {
        let (done, rest) = s.split_at_mut(j * n);
        let col_j = &mut rest[j..n];
        for k in 0..j {
            let factor = done[k * n + j];
            let col_k = &done[k * n + j..(k + 1) * n];
            for (y, x) in col_j.iter_mut().zip(col_k) {
                *y -= factor * x;
            }
        }
        let diag = col_j[0];
        if diag.is_nan() || diag <= 0.0 {
            return None;
        }
        let denom = diag.sqrt();
        col_j[0] = denom;
        col_j[1..].iter_mut().for_each(|v| *v /= denom);
    }
    m.fill_upper_triangle(0.0, 1);
    Some(m)
}

/// Lower Cholesky factor ([`cholesky_lower`]) of a symmetric matrix with the smallest jitter
/// `(0, 1e-9, …, 1e-3) × mean diagonal` that gives pivots above `1e-13 × mean
/// diagonal`; returns the factor and the absolute jitter added.
pub fn cholesky_with_jitter(k: &DMatrix<f64>) -> Result<(DMatrix<f64>, f64), GpError> {
    let n = k.nrows();
    let scale = (k.trace() / n as f64).abs().max(f64::MIN_POSITIVE);
    if !k.iter().all(|v| v.is_finite()) {
        return Err(GpError::BadInput("kernel matrix is not finite".into()));
    }
    for rel in JITTERS {
        let jitter = rel * scale;
        let mut m = k.clone();
        for i in 0..n {
            m[(i, i)] += jitter;
        }
        if let Some(l) = cholesky_lower(m) {
            if (0..n).all(|i| l[(i, i)] * l[(i, i)] > MIN_PIVOT * scale) {
                return Ok((l, jitter));
            }
        }
    }
    Err(GpError::NotPositiveDefinite {
        jitter: JITTERS[JITTERS.len() - 1] * scale,
    })
}

/// Inverse of the lower triangle of `l` (upper triangle ignored), by
/// column-oriented forward substitution that skips the known zeros (n³/6 flops).
pub(super) fn lower_triangular_inverse(l: &DMatrix<f64>) -> DMatrix<f64> {
    let n = l.nrows();
    let mut inv = DMatrix::zeros(n, n);
    let ls = l.as_slice();
    for (j, column) in inv.as_mut_slice().chunks_exact_mut(n).enumerate() {
        // Rows j.. of column j of the inverse, computed where they are kept.
        let x = &mut column[j..];
        x[0] = 1.0;
        for k in 0..n - j {
            let xk = x[k] / ls[(j + k) * n + j + k];
            x[k] = xk;
            if xk != 0.0 {
                let col = &ls[(j + k) * n + j + k + 1..(j + k + 1) * n];
                for (xi, lik) in x[k + 1..].iter_mut().zip(col) {
                    *xi -= xk * lik;
                }
            }
        }
    }
    inv
}

/// Columns solved together by [`solve_lower_by_blocks`]: a block of them
/// (n × 16 values) stays in the first-level cache while L streams past once.
pub(super) const SOLVE_BLOCK: usize = 16;

/// `B ← L⁻¹ B` for the lower triangle of `l`: nalgebra's column-by-column
/// forward substitution (`solve_lower_triangular_unchecked_mut`), the same
/// operations in the same order for every column, so bit-identical, but
/// with the columns taken [`SOLVE_BLOCK`] at a time, so that each column of
/// L is read once per block rather than once per column of B.
pub(super) fn solve_lower_by_blocks(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    forward_substitution(l, b.as_mut_slice());
}

/// [`solve_lower_by_blocks`] on the columns of `b`, column-major (n values
/// a column): a vector, a Jacobian or many right-hand sides.
pub(crate) fn forward_substitution(l: &DMatrix<f64>, b: &mut [f64]) {
    let n = l.nrows();
    if n == 0 {
        return;
    }
    let ls = l.as_slice();
    for block in b.chunks_mut(n * SOLVE_BLOCK) {
        for i in 0..n {
            let diag = ls[i * n + i];
            let below = &ls[i * n + i + 1..(i + 1) * n];
            for column in block.chunks_exact_mut(n) {
                let coeff = column[i] / diag;
                column[i] = coeff;
                for (y, x) in column[i + 1..].iter_mut().zip(below) {
                    *y -= coeff * x;
                }
            }
        }
    }
}
