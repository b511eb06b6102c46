//! The joint program's Newton matrix: symmetric, a band along the course
//! and (on a closed lap) a dense border of the variables at the start, which
//! the wrap-around couples to both ends; its Cholesky factorisation by the
//! border's Schur complement.

// Index loops over the band's rows and columns read as the algebra does.
#![allow(clippy::needless_range_loop)]

/// A symmetric matrix with a band of `width` below the diagonal on the
/// first `n` positions and a dense border of `k` positions after them.
pub(super) struct BorderedBand {
    n: usize,
    k: usize,
    width: usize,
    /// Band rows: position i holds columns i - width ..= i at i * (width + 1) + (j - i + width).
    band: Vec<f64>,
    /// Border: n x k, row-major.
    border: Vec<f64>,
    /// Corner: k x k, row-major.
    corner: Vec<f64>,
    /// After [`BorderedBand::factor`]: A^-1 B (n x k) and the Cholesky
    /// factor of the Schur complement.
    ainv_b: Vec<f64>,
    schur: Vec<f64>,
}

impl BorderedBand {
    pub(super) fn new(n: usize, k: usize, width: usize) -> BorderedBand {
        BorderedBand {
            n,
            k,
            width,
            band: vec![0.0; n * (width + 1)],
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
    /// below n are the band's, from n on the border's.
    pub(super) fn add(&mut self, i: usize, j: usize, v: f64) {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        let w = self.width;
        if i < self.n {
            debug_assert!(i - j <= w, "outside the band: {i} {j}");
            self.band[i * (w + 1) + (j + w - i)] += v;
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
        let w = self.width;
        for i in 0..self.n {
            self.band[i * (w + 1) + w] += shift;
        }
        for a in 0..self.k {
            self.corner[a * self.k + a] += shift;
        }
    }

    /// Cholesky factorisation in place; false where the matrix is not
    /// positive definite (the entries are then spoilt: build it again).
    pub(super) fn factor(&mut self) -> bool {
        let (n, w) = (self.n, self.width);
        let stride = w + 1;
        for i in 0..n {
            let lo = i.saturating_sub(w);
            for j in lo..=i {
                // Row i's and row j's factor entries in columns from..j.
                let from = lo.max(j.saturating_sub(w));
                let len = j - from;
                let (head, tail) = self.band.split_at_mut(i * stride);
                let row_i = &tail[..stride];
                let row_j: &[f64] = if j < i {
                    &head[j * stride..(j + 1) * stride]
                } else {
                    row_i
                };
                let a = &row_i[from + w - i..from + w - i + len];
                let b = &row_j[from + w - j..from + w - j + len];
                let sum = row_i[j + w - i] - dot(a, b);
                if i == j {
                    if !sum.is_finite() || sum <= 0.0 {
                        return false;
                    }
                    tail[w] = sum.sqrt();
                } else {
                    let pivot = head[j * stride + w];
                    tail[j + w - i] = sum / pivot;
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
            let lo = i.saturating_sub(w);
            let (done, rest) = self.ainv_b.split_at_mut(i * k);
            let xi = &mut rest[..k];
            for t in lo..i {
                let l = self.band[i * stride + (t + w - i)];
                let xt = &done[t * k..(t + 1) * k];
                for (a, b) in xi.iter_mut().zip(xt) {
                    *a -= l * b;
                }
            }
            let d = self.band[i * stride + w];
            xi.iter_mut().for_each(|a| *a /= d);
        }
        for i in (0..n).rev() {
            let d = self.band[i * stride + w];
            let lo = i.saturating_sub(w);
            let (before, rest) = self.ainv_b.split_at_mut(i * k);
            let xi = &mut rest[..k];
            xi.iter_mut().for_each(|a| *a /= d);
            for t in lo..i {
                let l = self.band[i * stride + (t + w - i)];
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

    /// Solves L L^T x = r with the band's factor.
    fn band_solve(&self, x: &mut [f64]) {
        let (n, w) = (self.n, self.width);
        for i in 0..n {
            let lo = i.saturating_sub(w);
            let mut s = x[i];
            for t in lo..i {
                s -= self.band[i * (w + 1) + (t + w - i)] * x[t];
            }
            x[i] = s / self.band[i * (w + 1) + w];
        }
        for i in (0..n).rev() {
            x[i] /= self.band[i * (w + 1) + w];
            let xi = x[i];
            let lo = i.saturating_sub(w);
            for t in lo..i {
                x[t] -= self.band[i * (w + 1) + (t + w - i)] * xi;
            }
        }
    }

    /// Solves the factored system for `rhs` (band positions, then border) in place.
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

    /// A random symmetric positive definite matrix of the bordered shape:
    /// the solve against a dense Gaussian elimination.
    #[test]
    fn the_bordered_solve_is_the_dense_one() {
        let (n, k, w) = (40, 3, 4);
        let total = n + k;
        let mut dense = vec![vec![0.0; total]; total];
        let mut m = BorderedBand::new(n, k, w);
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for i in 0..total {
            for j in 0..=i {
                let in_shape = i >= n || i - j <= w;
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
        let mut bad = BorderedBand::new(n, k, w);
        bad.add(3, 3, -1.0);
        assert!(!bad.factor());
    }
}
