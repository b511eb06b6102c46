//! The joint program's Newton matrix: symmetric, an envelope along the
//! course (every row from its first coupled column to the diagonal; the
//! Cholesky factor's fill stays inside it) and, on a closed lap, a dense
//! border of the few variables that couple across the start; its Cholesky
//! factorisation by the border's Schur complement.

// Index loops over the envelope's rows and columns read as the algebra does.
#![allow(clippy::needless_range_loop)]

/// A symmetric matrix with an envelope below the diagonal on the first `n`
/// positions (row i from column `first[i]`) and a dense border of `k`
/// positions after them.
pub(super) struct BorderedEnvelope {
    n: usize,
    k: usize,
    /// First column of every envelope row.
    first: Vec<usize>,
    /// Start of every envelope row in `band` (one more than rows).
    start: Vec<usize>,
    /// Envelope rows: row i holds columns first[i] ..= i.
    band: Vec<f64>,
    /// Border: n x k, row-major.
    border: Vec<f64>,
    /// Corner: k x k, row-major.
    corner: Vec<f64>,
    /// After [`BorderedEnvelope::factor`]: A^-1 B (n x k) and the Cholesky
    /// factor of the Schur complement.
    ainv_b: Vec<f64>,
    schur: Vec<f64>,
}

impl BorderedEnvelope {
    /// The matrix of `first.len()` envelope rows (`first[i] <= i`) and `k`
    /// border positions.
    pub(super) fn new(first: Vec<usize>, k: usize) -> BorderedEnvelope {
        let n = first.len();
        let mut start = Vec::with_capacity(n + 1);
        start.push(0);
        for (i, f) in first.iter().enumerate() {
            debug_assert!(*f <= i);
            start.push(start[i] + i + 1 - f);
        }
        BorderedEnvelope {
            n,
            k,
            band: vec![0.0; start[n]],
            first,
            start,
            border: vec![0.0; n * k],
            corner: vec![0.0; k * k],
            ainv_b: vec![0.0; n * k],
            schur: vec![0.0; k * k],
        }
    }

    /// All entries zero.
    pub(super) fn clear(&mut self) {
        self.band.iter_mut().for_each(|v| *v = 0.0);
        self.border.iter_mut().for_each(|v| *v = 0.0);
        self.corner.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Adds v to entry (i, j) and, off the diagonal, to (j, i): positions
    /// below n are the envelope's, from n on the border's.
    pub(super) fn add(&mut self, i: usize, j: usize, v: f64) {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        if i < self.n {
            debug_assert!(j >= self.first[i], "outside the envelope: {i} {j}");
            self.band[self.start[i] + j - self.first[i]] += v;
        } else if j < self.n {
            self.border[j * self.k + (i - self.n)] += v;
        } else {
            let (a, b) = (i - self.n, j - self.n);
            self.corner[a * self.k + b] += v;
            if a != b {
                self.corner[b * self.k + a] += v;
            }
        }
    }

    /// Adds `shift` to the diagonal.
    pub(super) fn shift_diagonal(&mut self, shift: f64) {
        for i in 0..self.n {
            self.band[self.start[i + 1] - 1] += shift;
        }
        for a in 0..self.k {
            self.corner[a * self.k + a] += shift;
        }
    }

    /// Entry (i, t) of the envelope's factor, t in first[i] ..= i.
    fn l(&self, i: usize, t: usize) -> f64 {
        self.band[self.start[i] + t - self.first[i]]
    }

    /// Cholesky factorisation in place; false where the matrix is not
    /// positive definite (the entries are then spoilt: build it again).
    pub(super) fn factor(&mut self) -> bool {
        let n = self.n;
        for i in 0..n {
            let fi = self.first[i];
            let (head, tail) = self.band.split_at_mut(self.start[i]);
            for j in fi..=i {
                // Row i's and row j's factor entries in columns from..j.
                let fj = self.first[j];
                let from = fi.max(fj);
                let a = &tail[from - fi..j - fi];
                let sum = if j < i {
                    let b = &head[self.start[j] + from - fj..self.start[j] + j - fj];
                    tail[j - fi] - dot(a, b)
                } else {
                    tail[j - fi] - dot(a, a)
                };
                if i == j {
                    if !sum.is_finite() || sum <= 0.0 {
                        return false;
                    }
                    tail[j - fi] = sum.sqrt();
                } else {
                    let pivot = head[self.start[j + 1] - 1];
                    tail[j - fi] = sum / pivot;
                }
            }
        }
        let k = self.k;
        if k == 0 {
            return true;
        }
        // A^-1 B, all k columns at once (row-major n x k).
        self.ainv_b.copy_from_slice(&self.border);
        for i in 0..n {
            let (done, rest) = self.ainv_b.split_at_mut(i * k);
            let xi = &mut rest[..k];
            for t in self.first[i]..i {
                let l = self.band[self.start[i] + t - self.first[i]];
                let xt = &done[t * k..(t + 1) * k];
                for (a, b) in xi.iter_mut().zip(xt) {
                    *a -= l * b;
                }
            }
            let d = self.band[self.start[i + 1] - 1];
            xi.iter_mut().for_each(|a| *a /= d);
        }
        for i in (0..n).rev() {
            let d = self.band[self.start[i + 1] - 1];
            let (before, rest) = self.ainv_b.split_at_mut(i * k);
            let xi = &mut rest[..k];
            xi.iter_mut().for_each(|a| *a /= d);
            for t in self.first[i]..i {
                let l = self.band[self.start[i] + t - self.first[i]];
                let xt = &mut before[t * k..(t + 1) * k];
                for (a, b) in xt.iter_mut().zip(xi.iter()) {
                    *a -= l * b;
                }
            }
        }
        // S = C - B^T A^-1 B, then its dense Cholesky factor.
        self.schur.copy_from_slice(&self.corner);
        for i in 0..n {
            let bi = &self.border[i * k..(i + 1) * k];
            let xi = &self.ainv_b[i * k..(i + 1) * k];
            for a in 0..k {
                let ba = bi[a];
                if ba == 0.0 {
                    continue;
                }
                for b in 0..=a {
                    self.schur[a * k + b] -= ba * xi[b];
                }
            }
        }
        for a in 0..k {
            for b in 0..=a {
                let mut s = self.schur[a * k + b];
                for t in 0..b {
                    s -= self.schur[a * k + t] * self.schur[b * k + t];
                }
                if a == b {
                    if !s.is_finite() || s <= 0.0 {
                        return false;
                    }
                    self.schur[a * k + a] = s.sqrt();
                } else {
                    self.schur[a * k + b] = s / self.schur[b * k + b];
                }
            }
        }
        true
    }

    /// Solves L L^T x = r with the envelope's factor.
    fn band_solve(&self, x: &mut [f64]) {
        let n = self.n;
        for i in 0..n {
            let mut s = x[i];
            for t in self.first[i]..i {
                s -= self.l(i, t) * x[t];
            }
            x[i] = s / self.l(i, i);
        }
        for i in (0..n).rev() {
            x[i] /= self.l(i, i);
            let xi = x[i];
            for t in self.first[i]..i {
                x[t] -= self.l(i, t) * xi;
            }
        }
    }

    /// Solves the factored system for `rhs` (envelope positions, then border) in place.
    pub(super) fn solve(&self, rhs: &mut [f64]) {
        let (n, k) = (self.n, self.k);
        let (top, bottom) = rhs.split_at_mut(n);
        self.band_solve(top);
        if k == 0 {
            return;
        }
        // y = S^-1 (r2 - B^T t), x = t - A^-1 B y.
        let mut y: Vec<f64> = (0..k)
            .map(|a| bottom[a] - (0..n).map(|i| self.border[i * k + a] * top[i]).sum::<f64>())
            .collect();
        for a in 0..k {
            let s: f64 = (0..a).map(|t| self.schur[a * k + t] * y[t]).sum();
            y[a] = (y[a] - s) / self.schur[a * k + a];
        }
        for a in (0..k).rev() {
            let s: f64 = (a + 1..k).map(|t| self.schur[t * k + a] * y[t]).sum();
            y[a] = (y[a] - s) / self.schur[a * k + a];
        }
        for i in 0..n {
            top[i] -= (0..k).map(|c| self.ainv_b[i * k + c] * y[c]).sum::<f64>();
        }
        bottom.copy_from_slice(&y);
    }
}

/// The dot product of two slices of one length.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random symmetric positive definite matrix of the bordered shape
    /// (an envelope of rows 1 to 9 wide): the solve against a dense
    /// Gaussian elimination.
    #[test]
    fn the_bordered_solve_is_the_dense_one() {
        let (n, k) = (40, 3);
        let first: Vec<usize> = (0..n)
            .map(|i: usize| i.saturating_sub(1 + (i * 7) % 9))
            .collect();
        let total = n + k;
        let mut dense = vec![vec![0.0; total]; total];
        let mut m = BorderedEnvelope::new(first.clone(), k);
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for i in 0..total {
            for j in 0..=i {
                let in_shape = i >= n || j >= first[i];
                if !in_shape {
                    continue;
                }
                let v = if i == j { 10.0 + rnd() } else { rnd() };
                m.add(i, j, v);
                dense[i][j] += v;
                if i != j {
                    dense[j][i] += v;
                }
            }
        }
        let rhs: Vec<f64> = (0..total).map(|_| rnd()).collect();
        let mut x = rhs.clone();
        assert!(m.factor());
        m.solve(&mut x);
        for (i, row) in dense.iter().enumerate() {
            let r: f64 = row.iter().zip(&x).map(|(a, b)| a * b).sum();
            assert!((r - rhs[i]).abs() < 1e-10, "row {i}: {r} vs {}", rhs[i]);
        }
        // Not positive definite: refused.
        let mut bad = BorderedEnvelope::new(first, k);
        bad.add(3, 3, -1.0);
        assert!(!bad.factor());
    }
}
