//! The normal matrix's shape (a band and a dense border) and its Cholesky
//! factorisation and solve, unrolled for band widths up to 8, and the vector
//! helpers of the iteration.

/// The shape of the normal matrix: n positions, the first `nband` banded of
/// width `width`, the rest a dense border.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Shape {
    pub(super) n: usize,
    pub(super) nband: usize,
    pub(super) width: usize,
}

impl Shape {
    /// The storage index of entry (i, j), i >= j, if the shape has it.
    pub(super) fn slot(&self, i: usize, j: usize) -> Option<usize> {
        debug_assert!(i >= j);
        if i < self.nband {
            (i - j <= self.width).then(|| i * (self.width + 1) + (i - j))
        } else {
            Some(self.nband * (self.width + 1) + (i - self.nband) * self.n + j)
        }
    }

    pub(super) fn len(&self) -> usize {
        self.nband * (self.width + 1) + (self.n - self.nband) * self.n
    }
}

/// A symmetric positive definite matrix of a [`Shape`] (band and border)
/// and, after `factor`, its Cholesky factor L in place.
pub(super) struct BandCholesky {
    pub(super) shape: Shape,
    /// Band row i < nband: entries (i, i - d), d = 0..=w, at i (w + 1) + d;
    /// then border row nband + r: entries (nband + r, j), j < n, at
    /// nband (w + 1) + r n + j.
    pub(super) data: Vec<f64>,
    /// After `factor`: 1 / L(i, i) for every position (the solves multiply).
    pub(super) inv: Vec<f64>,
}

impl BandCholesky {
    pub(super) fn new(shape: Shape) -> BandCholesky {
        BandCholesky {
            shape,
            data: vec![0.0; shape.len()],
            inv: vec![0.0; shape.n],
        }
    }

    pub(super) fn clear(&mut self) {
        self.data.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Factors in place; false if the matrix has non-finite entries.
    pub(super) fn factor(&mut self) -> bool {
        let shape = self.shape;
        let (data, inv) = (&mut self.data[..], &mut self.inv[..]);
        match shape.width {
            0 => factor_band::<0>(shape, data, inv),
            1 => factor_band::<1>(shape, data, inv),
            2 => factor_band::<2>(shape, data, inv),
            3 => factor_band::<3>(shape, data, inv),
            4 => factor_band::<4>(shape, data, inv),
            5 => factor_band::<5>(shape, data, inv),
            6 => factor_band::<6>(shape, data, inv),
            7 => factor_band::<7>(shape, data, inv),
            _ => factor_band::<MAX_WIDTH>(shape, data, inv),
        }
        all_finite(&self.inv) && all_finite(&self.data)
    }

    /// Solves H x = rhs in place with the factor.
    pub(super) fn solve(&self, x: &mut [f64]) {
        let (shape, data, inv) = (self.shape, &self.data[..], &self.inv[..]);
        match shape.width {
            0 => solve_band::<0>(shape, data, inv, x),
            1 => solve_band::<1>(shape, data, inv, x),
            2 => solve_band::<2>(shape, data, inv, x),
            3 => solve_band::<3>(shape, data, inv, x),
            4 => solve_band::<4>(shape, data, inv, x),
            5 => solve_band::<5>(shape, data, inv, x),
            6 => solve_band::<6>(shape, data, inv, x),
            7 => solve_band::<7>(shape, data, inv, x),
            _ => solve_band::<MAX_WIDTH>(shape, data, inv, x),
        }
    }
}

/// The widest band the factorisation takes (wider programs go to Clarabel).
pub(super) const MAX_WIDTH: usize = 8;

/// The Cholesky factor in place, for a band of width W (row i's entries
/// (i, i - d) at band[i (W + 1) + d]) and its dense border, with the
/// inverse pivots into `inv`. The rows past the first W have every one of
/// their W entries, a loop of constant length the compiler unrolls.
pub(super) fn factor_band<const W: usize>(shape: Shape, data: &mut [f64], inv: &mut [f64]) {
    let Shape { n, nband, .. } = shape;
    let w1 = W + 1;
    let (band, border) = data.split_at_mut(nband * w1);
    // L(i, i - d) for d = min(i, W) down to 1, then the pivot.
    let head = W.min(nband);
    for i in 0..head {
        let (prev, rest) = band.split_at_mut(i * w1);
        let row = &mut rest[..w1];
        for d in (1..=i).rev() {
            let rj = &prev[(i - d) * w1..(i - d + 1) * w1];
            let mut sum = row[d];
            for e in d + 1..=i {
                sum -= row[e] * rj[e - d];
            }
            row[d] = sum * inv[i - d];
        }
        let sum = row[0] - row[1..=i].iter().map(|v| v * v).sum::<f64>();
        row[0] = pivot(sum, row[0]);
        inv[i] = 1.0 / row[0];
    }
    for i in head..nband {
        let (prev, rest) = band.split_at_mut(i * w1);
        let prev = &prev[(i - W) * w1..];
        let row = &mut rest[..w1];
        let mut sq = 0.0;
        for d in (1..=W).rev() {
            let rj = &prev[(W - d) * w1..(W - d + 1) * w1];
            let mut sum = row[d];
            for e in d + 1..=W {
                sum -= row[e] * rj[e - d];
            }
            let l = sum * inv[i - d];
            row[d] = l;
            sq += l * l;
        }
        row[0] = pivot(row[0] - sq, row[0]);
        inv[i] = 1.0 / row[0];
    }
    // The border rows: against the band columns (past the first W, loops
    // of constant length as in the band, the same order of terms), then
    // against the border columns before them, and their pivots.
    for r in 0..n - nband {
        let i = nband + r;
        let (done, rest) = border.split_at_mut(r * n);
        let row = &mut rest[..n];
        for j in 0..head {
            let mut sum = row[j];
            for k in 0..j {
                sum -= row[k] * band[j * w1 + (j - k)];
            }
            row[j] = sum * inv[j];
        }
        for j in head..nband {
            let l = &band[j * w1..(j + 1) * w1];
            let (before, at) = row.split_at_mut(j);
            let back = &before[j - W..];
            let mut sum = at[0];
            for d in (1..=W).rev() {
                sum -= back[W - d] * l[d];
            }
            at[0] = sum * inv[j];
        }
        for c in 0..r {
            let j = nband + c;
            let other = &done[c * n..c * n + n];
            row[j] = (row[j] - dot(&row[..j], &other[..j])) * inv[j];
        }
        let sum = row[i] - dot(&row[..i], &row[..i]);
        row[i] = pivot(sum, row[i]);
        inv[i] = 1.0 / row[i];
    }
}

/// x = H^-1 x with the factor of [`factor_band`]: L y = x, then L' x = y.
pub(super) fn solve_band<const W: usize>(shape: Shape, data: &[f64], inv: &[f64], x: &mut [f64]) {
    let Shape { n, nband, .. } = shape;
    let w1 = W + 1;
    let (band, border) = data.split_at(nband * w1);
    let head = W.min(nband);
    for i in 0..head {
        let row = &band[i * w1..(i + 1) * w1];
        let mut sum = x[i];
        for e in 1..=i {
            sum -= row[e] * x[i - e];
        }
        x[i] = sum * inv[i];
    }
    for i in head..nband {
        let row = &band[i * w1..(i + 1) * w1];
        let back = &x[i - W..i];
        let mut sum = x[i];
        for e in 1..=W {
            sum -= row[e] * back[W - e];
        }
        x[i] = sum * inv[i];
    }
    for r in 0..n - nband {
        let i = nband + r;
        let row = &border[r * n..r * n + n];
        x[i] = (x[i] - dot_wide(&row[..i], &x[..i])) * inv[i];
    }
    for r in (0..n - nband).rev() {
        let i = nband + r;
        let mut sum = x[i];
        for c in r + 1..n - nband {
            sum -= border[c * n + i] * x[nband + c];
        }
        x[i] = sum * inv[i];
    }
    let (head_x, tail) = x.split_at_mut(nband);
    // The border's columns of L' first (a pass over each border row), then
    // the band rows from the last: L(i + e, i) is band[(i + e)(W + 1) + e].
    for (r, &xb) in tail.iter().enumerate() {
        for (h, &l) in head_x.iter_mut().zip(&border[r * n..r * n + nband]) {
            *h -= l * xb;
        }
    }
    let full = nband.saturating_sub(W);
    for i in (full..nband).rev() {
        let mut sum = head_x[i];
        for e in 1..nband - i {
            sum -= band[(i + e) * w1 + e] * head_x[i + e];
        }
        head_x[i] = sum * inv[i];
    }
    for i in (0..full).rev() {
        let below = &band[(i + 1) * w1..(i + W + 1) * w1];
        let mut sum = head_x[i];
        for e in 1..=W {
            sum -= below[(e - 1) * w1 + e] * head_x[i + e];
        }
        head_x[i] = sum * inv[i];
    }
}

/// Whether every entry is finite: v * 0 is 0 for a finite v and NaN
/// otherwise, summed in four lanes (a loop without branches that
/// vectorises, where `all(is_finite)` stops to test every entry).
pub(super) fn all_finite(v: &[f64]) -> bool {
    let mut acc = [0.0f64; 4];
    let chunks = v.chunks_exact(4);
    let rest = chunks.remainder().iter().fold(0.0, |a, x| a + x * 0.0);
    for c in chunks {
        for k in 0..4 {
            acc[k] += c[k] * 0.0;
        }
    }
    (acc[0] + acc[1] + acc[2] + acc[3] + rest) == 0.0
}

/// a'b with four partial sums (independent chains of additions, for the
/// border's long rows; rounding differs from [`dot`]'s).
pub(super) fn dot_wide(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// The square root of a pivot, or a huge one where it has vanished.
pub(super) fn pivot(sum: f64, diag: f64) -> f64 {
    if sum.is_finite() && sum > PIVOT_FLOOR * diag.abs().max(f64::MIN_POSITIVE) {
        sum.sqrt()
    } else {
        HUGE_PIVOT
    }
}

/// A pivot at or below this fraction of its diagonal is taken as zero and
/// replaced by a huge one (the direction along it is dropped), as
/// interior-point codes do for the normal equations near the optimum.
pub(super) const PIVOT_FLOOR: f64 = 1e-30;
/// The pivot that replaces one taken as zero.
pub(super) const HUGE_PIVOT: f64 = 1e64;

/// The inner product of two vectors.
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The Euclidean norm.
pub(super) fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// The largest absolute entry.
pub(super) fn inf_norm(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |m, v| m.max(v.abs()))
}
