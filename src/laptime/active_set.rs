//! Algorithm 1's program in b~ alone ([`super::reduced::Program`]) solved
//! by an active-set Newton method started from the forward-backward sweep.
//!
//! The sweep already holds nearly every point at the row that limits it
//! (traction or the friction ellipse when accelerating, the brakes or the
//! ellipse when braking, the top speed); it is wrong only within a few
//! points of the apexes, where the midpoint lateral term kappa (b_j +
//! b_{j+1}) / 2 couples both ends of a segment and the greedy choice is not
//! the optimum. So the rows the sweep holds tight are taken as the active
//! set A, and Newton's method solves the KKT conditions of
//! `min V(b~) s.t. g_A(b~) = 0`:
//!
//! ```text
//! [ H   J_A' ] [ db     ]   [ -grad V ]
//! [ J_A  0   ] [ lambda ] = [ -g_A    ]
//! ```
//!
//! with H the Hessian of the Lagrangian (V's and lambda times the
//! ellipses'). Every row touches the two ends of one segment, so ordered
//! along the path (b~_p, then the multipliers of point p's and segment p's
//! active rows) the matrix is banded with a bandwidth of a few; it is
//! factored by a band LU with partial pivoting (it is indefinite), a
//! flying lap's point 0 as a border of one or two columns. After each step
//! the active set changes as in a primal-dual active-set method: a row of
//! A whose multiplier is negative leaves it, a row outside it that is
//! violated enters. Where A no longer changes, Newton's method converges
//! quadratically: a few steps in all, each a few hundred instructions a
//! point.
//!
//! The answer is checked by [`super::reduced::Program::certify`] (every row
//! feasible, multipliers non-negative, stationarity and complementarity, to
//! the tolerance); without a certificate (no convergence within the step
//! limit, a singular system, a failed check) the caller falls back to the
//! interior-point methods. Where the optimum is degenerate (two rows tight
//! at one point, a multiplier zero on an active row) the multipliers are not
//! unique: this method returns a vertex of that set (the multipliers of the
//! active set it ended with), the interior-point methods a point inside it;
//! the lap time is the same, its gradient differs there (see
//! `docs/benchmarks.md`).
//!
//! Reference: M. Hintermüller, K. Ito and K. Kunisch, "The primal-dual
//! active set strategy as a semismooth Newton method", SIAM J. Optim.
//! 13(3), 2002; J. Nocedal and S. J. Wright, *Numerical Optimization*
//! (2006), ch. 16 and 18.

use super::reduced::{Answer, Program, Row};

/// A row outside the active set enters it when violated by more than
/// this much of its size.
const VIOLATED: f64 = 1e-12;

/// The certificate is tried once no point moved by more than this much of
/// its value in a full step (the next residuals are then about its square).
const CONVERGED_STEP: f64 = 1e-6;

/// The most a point moves in one step, relative to its value.
const MAX_MOVE: f64 = 0.25;

/// The proximal weight of the multipliers, relative to a row's
/// J H^-1 J' (module docs).
const PROXIMAL: f64 = 1e-9;

/// Finishes an interior-point iterate (x, slacks s, multipliers lambda):
/// the rows with lambda_i > s_i are taken as active, then at most
/// `max_iter` Newton steps; the certified answer, or `None`. `done` is the
/// count of interior-point iterations before, for the answer's total.
pub(super) fn finish(
    program: &Program,
    (x, s, lambda): (&[f64], &[f64], &[f64]),
    tolerance: f64,
    max_iter: u32,
    done: u32,
) -> Option<Answer> {
    let active: Vec<bool> = s.iter().zip(lambda).map(|(s, l)| l > s).collect();
    let guess = Guess {
        x: x.to_vec(),
        active,
        lambda: lambda.to_vec(),
    };
    finish_from(program, guess, tolerance, (max_iter, 1), done)
}

/// A start of the active-set Newton method: a profile, the rows taken as
/// active and their multipliers (only the active rows' are read).
pub(super) struct Guess {
    /// b~ at every point.
    pub x: Vec<f64>,
    /// Whether each row is in the active set.
    pub active: Vec<bool>,
    /// The multipliers of the active rows (the proximal term's centre).
    pub lambda: Vec<f64>,
}

/// The active-set Newton method from `guess`: at most `max_iter` steps,
/// the set allowed to change in the first `patience` of them only (a set
/// that still changes after that gives up); the certified answer, or
/// `None`.
// Index loops: several arrays of the same points or rows at once.
#[allow(clippy::needless_range_loop)]
pub(super) fn finish_from(
    program: &Program,
    guess: Guess,
    tolerance: f64,
    (max_iter, patience): (u32, u32),
    done: u32,
) -> Option<Answer> {
    let n = program.npts;
    let m = program.nrows();
    let ff = program.first_free();
    let Guess {
        mut x,
        mut active,
        lambda,
    } = guess;
    let mut lambda: Vec<f64> = lambda
        .iter()
        .zip(&active)
        .map(|(&l, &a)| if a { l } else { 0.0 })
        .collect();
    let mut rows = vec![Row::default(); m];
    let mut grad_v = vec![0.0; n];
    let mut hess = vec![[0.0; 3]; program.nseg()];
    let mut kkt = Kkt::default();
    for iter in 0..max_iter {
        program.objective(&x, &mut grad_v, &mut hess);
        program.rows(&x, &mut rows, Some((&lambda, &mut hess)));
        let gscale = grad_v[ff..].iter().fold(0.0f64, |a, g| a.max(g.abs()));
        if !kkt.solve(program, &rows, (&active, &lambda), &grad_v, &hess) {
            return None;
        }
        // Keep every b~ positive: at most half way to zero in one step.
        let mut alpha: f64 = 1.0;
        let mut moved: f64 = 0.0;
        for p in ff..n {
            let d = kkt.dx[p];
            if !d.is_finite() {
                return None;
            }
            if d < 0.0 {
                alpha = alpha.min(-0.5 * x[p] / d);
            }
            moved = moved.max(d.abs() / x[p]);
        }
        // A trust region: no point moves by more than MAX_MOVE of itself.
        if moved > MAX_MOVE {
            alpha = alpha.min(MAX_MOVE / moved);
        }
        for p in ff..n {
            x[p] += alpha * kkt.dx[p];
        }
        for i in 0..m {
            if active[i] {
                lambda[i] += alpha * (kkt.lambda[i] - lambda[i]);
            }
        }
        // The primal-dual active-set update.
        program.rows(&x, &mut rows, None);
        let drop = 1e-14 * gscale;
        let mut changes = 0;
        for i in 0..m {
            if active[i] {
                if lambda[i] < -drop {
                    active[i] = false;
                    lambda[i] = 0.0;
                    changes += 1;
                } else if lambda[i] < 0.0 {
                    lambda[i] = 0.0;
                }
            }
        }
        // Violated rows enter, the most violated of a segment's (or a
        // point's) rows only: several rows of one segment rarely hold at
        // once, and too many rows over too few points make the system
        // degenerate.
        let per = program.nlin + 1;
        let segment_rows = program.nseg() * per;
        let mut worst = (0.0, usize::MAX);
        for i in 0..m {
            if !active[i] {
                let v = rows[i].value / program.row_scale(i, &rows[i], &x);
                if v > VIOLATED && v > worst.0 {
                    worst = (v, i);
                }
            }
            let group_ends = i >= segment_rows || (i + 1) % per == 0;
            if group_ends && worst.1 != usize::MAX {
                active[worst.1] = true;
                changes += 1;
                worst = (0.0, usize::MAX);
            }
        }
        // From a good iterate the set settles at once; where it still
        // changes after the first step the iterate is not near enough, and
        // the interior-point iterations go on (a failed finish is cheap).
        if changes > 0 && iter + 1 > patience {
            return None;
        }
        if changes == 0 && alpha == 1.0 && moved <= CONVERGED_STEP {
            return program.certify(&x, &lambda, tolerance, done + iter + 1);
        }
    }
    None
}

/// The KKT system of one Newton step, its ordering and factors, and the
/// step it gives.
#[derive(Default)]
struct Kkt {
    /// Position of b~_p among the unknowns (`usize::MAX`: fixed).
    pos_x: Vec<usize>,
    /// Position of row i's multiplier (`usize::MAX`: not active).
    pos_row: Vec<usize>,
    /// The banded part (every unknown but the border).
    band: BandLu,
    /// The border's columns in the banded part's rows (a flying lap's b~_0
    /// and its top-speed multiplier), one vector per border unknown.
    border: Vec<Vec<f64>>,
    /// The border's own block, row-major.
    corner: Vec<f64>,
    /// Right-hand side, then the solution.
    rhs: Vec<f64>,
    /// The step in b~ over all points.
    dx: Vec<f64>,
    /// The new multipliers of the active rows (others untouched).
    lambda: Vec<f64>,
    /// The proximal weight of every row's multiplier (0: not active).
    delta: Vec<f64>,
}

impl Kkt {
    /// Assembles and solves the Newton system; false where it is singular.
    #[allow(clippy::needless_range_loop)]
    fn solve(
        &mut self,
        program: &Program,
        rows: &[Row],
        (active, lambda): (&[bool], &[f64]),
        grad_v: &[f64],
        hess: &[[f64; 3]],
    ) -> bool {
        let n = program.npts;
        let m = rows.len();
        let nseg = program.nseg();
        let nlin = program.nlin;
        let per = nlin + 1;
        let base = nseg * per;
        let ntop = program.top.len();
        let ff = program.first_free();
        let top_row = |p: usize| (ntop > 0 && p >= ff).then(|| base + p - ff);
        const NONE: usize = usize::MAX;
        self.pos_x.clear();
        self.pos_x.resize(n, NONE);
        self.pos_row.clear();
        self.pos_row.resize(m, NONE);
        // Along the path: segment 0's rows, then per point b~_p, its top
        // speed and segment p's rows; a flying lap's point 0 last.
        let mut next = 0;
        let place_segment = |j: usize, next: &mut usize, pos_row: &mut [usize]| {
            for i in j * per..(j + 1) * per {
                if active[i] {
                    pos_row[i] = *next;
                    *next += 1;
                }
            }
        };
        place_segment(0, &mut next, &mut self.pos_row);
        for p in 1..n {
            self.pos_x[p] = next;
            next += 1;
            if let Some(t) = top_row(p) {
                if active[t] {
                    self.pos_row[t] = next;
                    next += 1;
                }
            }
            if p < nseg {
                place_segment(p, &mut next, &mut self.pos_row);
            }
        }
        let n1 = next;
        if program.closed {
            self.pos_x[0] = next;
            next += 1;
            if let Some(t) = top_row(0) {
                if active[t] {
                    self.pos_row[t] = next;
                    next += 1;
                }
            }
        }
        let nb = next - n1;
        // The proximal term of the multipliers, -delta_i on the diagonal
        // and -delta_i lambda_i on the right (a fixed point is a KKT point
        // all the same): a degenerate active set (more rows than points
        // can hold, consistent) keeps the system regular.
        let mut hdiag = vec![0.0; n];
        for (j, h) in hess.iter().enumerate() {
            let (p0, p1) = program.ends(j);
            hdiag[p0] += h[0];
            hdiag[p1] += h[2];
        }
        self.delta.clear();
        self.delta.resize(m, 0.0);
        for (i, r) in rows.iter().enumerate() {
            if active[i] {
                let (p0, p1) = program.row_points(i);
                let mut d = 0.0;
                if p0 >= ff {
                    d += r.grad[0] * r.grad[0] / hdiag[p0];
                }
                if p1 != p0 {
                    d += r.grad[1] * r.grad[1] / hdiag[p1];
                }
                self.delta[i] = PROXIMAL * d;
            }
        }
        let delta = &self.delta;
        // The entries (upper or lower: the matrix is symmetric).
        let pos_x = &self.pos_x;
        let pos_row = &self.pos_row;
        let each_entry = |f: &mut dyn FnMut(usize, usize, f64)| {
            for (j, h) in hess.iter().enumerate() {
                let (p0, p1) = program.ends(j);
                if pos_x[p0] != NONE {
                    f(pos_x[p0], pos_x[p0], h[0]);
                    f(pos_x[p0], pos_x[p1], h[1]);
                }
                f(pos_x[p1], pos_x[p1], h[2]);
            }
            for (i, r) in rows.iter().enumerate() {
                if pos_row[i] == NONE {
                    continue;
                }
                f(pos_row[i], pos_row[i], -delta[i]);
                let (p0, p1) = program.row_points(i);
                if pos_x[p0] != NONE {
                    f(pos_row[i], pos_x[p0], r.grad[0]);
                }
                if p1 != p0 {
                    f(pos_row[i], pos_x[p1], r.grad[1]);
                }
            }
        };
        let mut width = 0;
        each_entry(&mut |a, b, _| {
            if a < n1 && b < n1 {
                width = width.max(a.abs_diff(b));
            }
        });
        self.band.reset(n1, width);
        self.border.resize(nb, Vec::new());
        for col in &mut self.border {
            col.clear();
            col.resize(n1, 0.0);
        }
        self.corner.clear();
        self.corner.resize(nb * nb, 0.0);
        let (band, border, corner) = (&mut self.band, &mut self.border, &mut self.corner);
        each_entry(&mut |a, b, v| {
            let diagonal = a == b;
            match (a < n1, b < n1) {
                (true, true) => {
                    band.add(a, b, v);
                    if !diagonal {
                        band.add(b, a, v);
                    }
                }
                (true, false) => border[b - n1][a] += v,
                (false, true) => border[a - n1][b] += v,
                (false, false) => {
                    corner[(a - n1) * nb + (b - n1)] += v;
                    if !diagonal {
                        corner[(b - n1) * nb + (a - n1)] += v;
                    }
                }
            }
        });
        self.rhs.clear();
        self.rhs.resize(next, 0.0);
        for p in ff..n {
            self.rhs[self.pos_x[p]] = -grad_v[p];
        }
        for (i, r) in rows.iter().enumerate() {
            if self.pos_row[i] != NONE {
                self.rhs[self.pos_row[i]] = -r.value - self.delta[i] * lambda[i];
            }
        }
        if !self.band.factor() {
            return false;
        }
        if nb > 0 && !self.solve_bordered(n1, nb) {
            return false;
        }
        if nb == 0 {
            self.band.solve(&mut self.rhs);
        }
        self.dx.clear();
        self.dx.resize(n, 0.0);
        for p in ff..n {
            self.dx[p] = self.rhs[self.pos_x[p]];
        }
        self.lambda.resize(m, 0.0);
        for i in 0..m {
            if self.pos_row[i] != NONE {
                self.lambda[i] = self.rhs[self.pos_row[i]];
            }
        }
        true
    }

    /// Solves [A11 A12; A12' A22] with A11 the factored band, A12 the
    /// border columns, A22 the corner, by the Schur complement of A11.
    fn solve_bordered(&mut self, n1: usize, nb: usize) -> bool {
        for col in &mut self.border {
            // Keep A12 for the Schur complement: solve a copy.
            let mut y = col.clone();
            self.band.solve(&mut y);
            col.extend_from_slice(&y);
        }
        // S = A22 - A12' A11^-1 A12; the border's right-hand side r2 - A12' y1.
        let mut schur = self.corner.clone();
        for a in 0..nb {
            for b in 0..nb {
                let (ca, yb) = (&self.border[a][..n1], &self.border[b][n1..]);
                schur[a * nb + b] -= ca.iter().zip(yb).map(|(u, v)| u * v).sum::<f64>();
            }
        }
        let (r1, r2) = self.rhs.split_at_mut(n1);
        self.band.solve(r1);
        let mut x2 = [0.0; 2];
        for a in 0..nb {
            let ca = &self.border[a][..n1];
            x2[a] = r2[a] - ca.iter().zip(r1.iter()).map(|(u, v)| u * v).sum::<f64>();
        }
        let x2 = match nb {
            1 => [x2[0] / schur[0], 0.0],
            _ => {
                let det = schur[0] * schur[3] - schur[1] * schur[2];
                [
                    (schur[3] * x2[0] - schur[1] * x2[1]) / det,
                    (schur[0] * x2[1] - schur[2] * x2[0]) / det,
                ]
            }
        };
        if !x2.iter().all(|v| v.is_finite()) {
            return false;
        }
        for (a, &xa) in x2.iter().enumerate().take(nb) {
            let y = &self.border[a][n1..];
            for (r, yv) in r1.iter_mut().zip(y) {
                *r -= yv * xa;
            }
            r2[a] = xa;
        }
        true
    }
}

/// A square band matrix of `width` sub- and superdiagonals and its LU
/// factors with partial pivoting (the factors' upper part has up to twice
/// the width): row r holds columns r - width ..= r + 2 width.
#[derive(Default)]
struct BandLu {
    n: usize,
    width: usize,
    values: Vec<f64>,
    pivots: Vec<usize>,
}

impl BandLu {
    fn reset(&mut self, n: usize, width: usize) {
        self.n = n;
        self.width = width;
        self.values.clear();
        self.values.resize(n * (3 * width + 1), 0.0);
        self.pivots.clear();
        self.pivots.resize(n, 0);
    }

    /// Where entry (r, c) is stored: row r's columns start at r - width.
    #[inline]
    fn at(&self, r: usize, c: usize) -> usize {
        3 * self.width * r + self.width + c
    }

    fn add(&mut self, r: usize, c: usize, v: f64) {
        let k = self.at(r, c);
        self.values[k] += v;
    }

    /// Factors in place; false at a zero or non-finite pivot.
    fn factor(&mut self) -> bool {
        let (n, w) = (self.n, self.width);
        for k in 0..n {
            let last_row = (k + w).min(n - 1);
            let last_col = (k + 2 * w).min(n - 1);
            let mut pivot = k;
            let mut best = self.values[self.at(k, k)].abs();
            for i in k + 1..=last_row {
                let v = self.values[self.at(i, k)].abs();
                if v > best {
                    (pivot, best) = (i, v);
                }
            }
            if !(best > 0.0 && best.is_finite()) {
                return false;
            }
            self.pivots[k] = pivot;
            if pivot != k {
                for c in k..=last_col {
                    let (a, b) = (self.at(k, c), self.at(pivot, c));
                    self.values.swap(a, b);
                }
            }
            let d = self.values[self.at(k, k)];
            let row_k = self.at(k, 0);
            for i in k + 1..=last_row {
                let ik = self.at(i, k);
                let l = self.values[ik] / d;
                self.values[ik] = l;
                if l != 0.0 {
                    let row_i = self.at(i, 0);
                    for c in k + 1..=last_col {
                        self.values[row_i + c] -= l * self.values[row_k + c];
                    }
                }
            }
        }
        true
    }

    /// Solves with the factors, in place.
    #[allow(clippy::needless_range_loop)]
    fn solve(&self, y: &mut [f64]) {
        let (n, w) = (self.n, self.width);
        for k in 0..n {
            y.swap(k, self.pivots[k]);
            let yk = y[k];
            if yk != 0.0 {
                for i in k + 1..=(k + w).min(n - 1) {
                    y[i] -= self.values[self.at(i, k)] * yk;
                }
            }
        }
        for k in (0..n).rev() {
            let row_k = self.at(k, 0);
            let mut v = y[k];
            for c in k + 1..=(k + 2 * w).min(n - 1) {
                v -= self.values[row_k + c] * y[c];
            }
            y[k] = v / self.values[row_k + k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::BandLu;

    /// An indefinite band matrix (a zero diagonal, as in a KKT system)
    /// that needs row exchanges: the band LU's solution against the
    /// product it must reproduce.
    #[test]
    fn band_lu_with_pivoting_solves_an_indefinite_band_system() {
        let (n, w) = (40, 2);
        let entry = |r: usize, c: usize| -> f64 {
            if r.abs_diff(c) > w {
                0.0
            } else if r == c {
                if r.is_multiple_of(3) {
                    0.0
                } else {
                    1.0 + r as f64 * 0.1
                }
            } else {
                ((r * 7 + c * 3) % 5) as f64 - 2.0 + 0.5
            }
        };
        let mut lu = BandLu::default();
        lu.reset(n, w);
        for r in 0..n {
            for c in r.saturating_sub(w)..(r + w + 1).min(n) {
                lu.add(r, c, entry(r, c));
            }
        }
        assert!(lu.factor());
        let truth: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut y: Vec<f64> = (0..n)
            .map(|r| (0..n).map(|c| entry(r, c) * truth[c]).sum())
            .collect();
        lu.solve(&mut y);
        for (a, b) in y.iter().zip(&truth) {
            assert!((a - b).abs() < 1e-10, "{a} vs {b}");
        }
    }
}
