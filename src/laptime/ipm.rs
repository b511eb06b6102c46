//! A primal-dual interior-point method for the cone programs of Algorithm 1,
//! whose normal equations are banded.
//!
//! The program is Clarabel's form without the quadratic term,
//! min q'x  s.t.  G x + s = h,  s in K, with K a product of nonnegative
//! orthants and second-order cones, and the dual z in K with G'z + q = 0 at
//! the optimum (the same signs as Clarabel's z, so the sensitivities of
//! [`super::sensitivity`] read either). The method is Mehrotra's
//! predictor-corrector with Nesterov-Todd scaling from an infeasible start, as
//! in CVXOPT's `coneqp` (L. Vandenberghe, "The CVXOPT linear and quadratic
//! cone program solvers", 2010), without its quadratic term. Unlike
//! `coneqp`, a program may take separate step lengths for its primal (x, s)
//! and dual (z) iterates ([`Tolerances::separate_steps`], as LP codes do:
//! S. J. Wright, "Primal-Dual Interior-Point Methods", SIAM 1997, ch. 11);
//! without a quadratic term the primal residual depends on x and s only and
//! the dual residual on z only, so each shrinks by its own step.
//!
//! Each iteration solves the normal equations G' W^-2 G dx = r twice (the
//! predictor and the corrector). On a path every cone couples the variables
//! of neighbouring points only, so with the variables ordered along the path
//! the matrix is banded (bandwidth 3 for the programs of [`super::socp`]),
//! except for a few border variables that a closed lap's last segment couples
//! back to its first point. A band Cholesky factorisation with a dense border
//! costs O(N w^2 + N k^2) per iteration for bandwidth w and k border variables,
//! where Clarabel's general sparse LDL' of the whole KKT system (variables and
//! rows) does the same order of work with a much larger constant.
//!
//! The solver returns `None` where it does not reach the tolerance (an
//! infeasible or unbounded program, or numerical trouble); the caller then
//! solves with Clarabel, which diagnoses those cases.

use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;

/// The most entries a row of G has (the rows of [`super::socp`] have at
/// most three: the segment's e and its two c).
const ROW_WIDTH: usize = 3;

/// Most entries of a column of G that [`Program::gt_times`] pads to.
const MAX_COL_WIDTH: usize = 8;

/// The fraction of the step to the boundary of the cones taken per iteration.
const STEP_FRACTION: f64 = 0.99;

/// Refinement of the corrector's Newton direction (the predictor's only
/// sets the centring) against the residual of the whole linearised system,
/// one step once the relative gap is below this: the
/// normal equations lose digits as the cones near their boundary (the dual
/// residual stalls about 1e-7 without it), and one step wins them back.
const REFINE_BELOW_GAP: f64 = 1e-4;

/// A pivot at or below this fraction of its diagonal is taken as zero and
/// replaced by a huge one (the direction along it is dropped), as
/// interior-point codes do for the normal equations near the optimum.
const PIVOT_FLOOR: f64 = 1e-30;
const HUGE_PIVOT: f64 = 1e64;

/// One term of the normal matrix of a nonnegative row: H[slot] += (z/s) coef.
#[derive(Clone, Copy)]
struct LinearTerm {
    slot: usize,
    coef: f64,
}

/// One entry of the normal matrix that a 3-dimensional second-order cone
/// touches: H[slot] += sum_k M_k coef_k over the six entries of the cone's
/// symmetric W^-2 (M00, M11, M22, M01, M02, M12).
#[derive(Clone, Copy)]
struct ConeTerm {
    slot: usize,
    coef: [f64; 6],
}

/// The program, its columns replaced by their positions in the band order.
/// Rows 0..nlin are nonnegative, then come `nsoc` second-order cones of
/// dimension 3 (the layout of [`super::socp`]'s programs).
pub(super) struct Program<'a> {
    q: Vec<f64>,
    h: &'a [f64],
    /// G by rows, ROW_WIDTH entries a row (padded with zeros at position 0).
    row_pos: Vec<[usize; ROW_WIDTH]>,
    row_val: Vec<[f64; ROW_WIDTH]>,
    /// G by columns in position order (G' z as a gather): position p's
    /// entries at col_start[p]..col_start[p + 1].
    col_start: Vec<usize>,
    col_row: Vec<usize>,
    col_val: Vec<f64>,
    /// The same columns padded to `col_width` entries each (row 0, value
    /// 0, after the column's own, so that the sums are the CSC's), where
    /// no column has more than [`MAX_COL_WIDTH`]: loops of constant length.
    col_width: usize,
    col_pad_row: Vec<usize>,
    col_pad_val: Vec<f64>,
    nlin: usize,
    nsoc: usize,
    lin_terms: Vec<LinearTerm>,
    lin_start: Vec<usize>,
    cone_terms: Vec<ConeTerm>,
    cone_start: Vec<usize>,
    /// The position of each variable in the band order.
    position: Vec<usize>,
    shape: Shape,
}

/// The solver's answer.
pub(super) struct Answer {
    pub x: Vec<f64>,
    pub z: Vec<f64>,
    pub iterations: u32,
}

/// Settings of a solve.
pub(super) struct Tolerances {
    pub tolerance: f64,
    pub max_iter: u32,
    /// Separate step lengths for the primal (x, s) and the dual (z) side,
    /// each to the boundary of its own cones, instead of one common step:
    /// fewer iterations on flying laps (README, "Benchmarks"). Standing
    /// starts keep the common step, and with it their solutions to the bit
    /// (the paper benchmark's searches run on them).
    pub separate_steps: bool,
}

/// The shape of the normal matrix: n positions, the first `nband` banded of
/// width `width`, the rest a dense border.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Shape {
    n: usize,
    nband: usize,
    width: usize,
}

impl Shape {
    /// The storage index of entry (i, j), i >= j, if the shape has it.
    fn slot(&self, i: usize, j: usize) -> Option<usize> {
        debug_assert!(i >= j);
        if i < self.nband {
            (i - j <= self.width).then(|| i * (self.width + 1) + (i - j))
        } else {
            Some(self.nband * (self.width + 1) + (i - self.nband) * self.n + j)
        }
    }

    fn len(&self) -> usize {
        self.nband * (self.width + 1) + (self.n - self.nband) * self.n
    }
}

impl<'a> Program<'a> {
    /// The program min q'x s.t. G x + s = h, s in `cones`. `position[v]` is
    /// variable v's place in the band order; the last `border` positions are
    /// the dense border. `None` for a layout this solver does not handle
    /// (other cones, or nonnegative rows after the first second-order cone).
    pub(super) fn new(
        g: &CscMatrix<f64>,
        h: &'a [f64],
        q: &[f64],
        cones: &[SupportedConeT<f64>],
        position: Vec<usize>,
        border: usize,
    ) -> Option<Program<'a>> {
        let (nvar, nrows) = (g.n, g.m);
        if position.len() != nvar || h.len() != nrows || q.len() != nvar {
            return None;
        }
        let (mut nlin, mut nsoc) = (0, 0);
        for cone in cones {
            match *cone {
                SupportedConeT::NonnegativeConeT(dim) if nsoc == 0 => nlin += dim,
                SupportedConeT::SecondOrderConeT(3) => nsoc += 1,
                _ => return None,
            }
        }
        if nlin + 3 * nsoc != nrows {
            return None;
        }
        // G by rows, in positions.
        let row_start = bucket_starts(&g.rowval, nrows);
        let mut fill = row_start.clone();
        let mut row_pos = vec![0usize; g.nzval.len()];
        let mut row_val = vec![0.0; g.nzval.len()];
        for (col, &pos) in position.iter().enumerate() {
            for k in g.colptr[col]..g.colptr[col + 1] {
                let r = g.rowval[k];
                row_pos[fill[r]] = pos;
                row_val[fill[r]] = g.nzval[k];
                fill[r] += 1;
            }
        }
        let nband = nvar.checked_sub(border)?;
        if (0..nrows).any(|r| row_start[r + 1] - row_start[r] > ROW_WIDTH) {
            return None;
        }
        let entries = |r: usize| (row_start[r]..row_start[r + 1]).map(|k| (row_pos[k], row_val[k]));
        // The band's width: the widest coupling of two band positions by one cone.
        let mut width = 0;
        let mut widen = |rows: std::ops::Range<usize>| {
            let (mut lo, mut hi) = (usize::MAX, 0);
            for (p, _) in rows.flat_map(entries).filter(|&(p, _)| p < nband) {
                lo = lo.min(p);
                hi = hi.max(p);
            }
            if lo <= hi {
                width = width.max(hi - lo);
            }
        };
        (0..nlin).for_each(|r| widen(r..r + 1));
        (0..nsoc).for_each(|k| widen(nlin + 3 * k..nlin + 3 * k + 3));
        if width > MAX_WIDTH {
            return None;
        }
        let shape = Shape {
            n: nvar,
            nband,
            width,
        };
        // The terms of the normal matrix, row by row and cone by cone.
        let mut lin_terms = Vec::with_capacity(nlin * ROW_WIDTH * (ROW_WIDTH + 1) / 2);
        let mut lin_start = Vec::with_capacity(nlin + 1);
        lin_start.push(0);
        for r in 0..nlin {
            for (pa, va) in entries(r) {
                for (pb, vb) in entries(r) {
                    if pa >= pb {
                        lin_terms.push(LinearTerm {
                            slot: shape.slot(pa, pb)?,
                            coef: va * vb,
                        });
                    }
                }
            }
            lin_start.push(lin_terms.len());
        }
        let mut cone_terms = Vec::with_capacity(nsoc * 6);
        let mut cone_start = Vec::with_capacity(nsoc + 1);
        cone_start.push(0);
        for k in 0..nsoc {
            // The cone's distinct positions, and g[i][a]: row a's value at
            // local position i (at most 3 ROW_WIDTH of each).
            let mut local = [0usize; 3 * ROW_WIDTH];
            let mut gl = [[0.0; 3]; 3 * ROW_WIDTH];
            let mut count = 0;
            for (a, row) in (nlin + 3 * k..nlin + 3 * k + 3).enumerate() {
                for (p, v) in entries(row) {
                    let i = match local[..count].iter().position(|&q| q == p) {
                        Some(i) => i,
                        None => {
                            local[count] = p;
                            count += 1;
                            count - 1
                        }
                    };
                    gl[i][a] += v;
                }
            }
            for i in 0..count {
                for j in 0..count {
                    let (pi, pj) = (local[i], local[j]);
                    if pj > pi || (pj == pi && j != i) {
                        continue;
                    }
                    let (u, v) = (gl[i], gl[j]);
                    let coef = [
                        u[0] * v[0],
                        u[1] * v[1],
                        u[2] * v[2],
                        u[0] * v[1] + u[1] * v[0],
                        u[0] * v[2] + u[2] * v[0],
                        u[1] * v[2] + u[2] * v[1],
                    ];
                    cone_terms.push(ConeTerm {
                        slot: shape.slot(pi, pj)?,
                        coef,
                    });
                }
            }
            cone_start.push(cone_terms.len());
        }
        let mut q_pos = vec![0.0; nvar];
        for (v, &p) in position.iter().enumerate() {
            q_pos[p] = q[v];
        }
        let mut padded_pos = vec![[0usize; ROW_WIDTH]; nrows];
        let mut padded_val = vec![[0.0; ROW_WIDTH]; nrows];
        for r in 0..nrows {
            for (slot, k) in (row_start[r]..row_start[r + 1]).enumerate() {
                padded_pos[r][slot] = row_pos[k];
                padded_val[r][slot] = row_val[k];
            }
        }
        // Columns by position.
        let mut by_position = vec![0usize; nvar];
        for (v, &p) in position.iter().enumerate() {
            by_position[p] = v;
        }
        let mut col_start = Vec::with_capacity(nvar + 1);
        let (mut col_row, mut col_val) = (Vec::new(), Vec::new());
        col_start.push(0);
        for &v in &by_position {
            col_row.extend_from_slice(&g.rowval[g.colptr[v]..g.colptr[v + 1]]);
            col_val.extend_from_slice(&g.nzval[g.colptr[v]..g.colptr[v + 1]]);
            col_start.push(col_row.len());
        }
        let col_width = col_start.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0);
        let (mut col_pad_row, mut col_pad_val) = (Vec::new(), Vec::new());
        if (1..=MAX_COL_WIDTH).contains(&col_width) {
            col_pad_row = vec![0usize; nvar * col_width];
            col_pad_val = vec![0.0; nvar * col_width];
            for p in 0..nvar {
                for (slot, k) in (col_start[p]..col_start[p + 1]).enumerate() {
                    col_pad_row[p * col_width + slot] = col_row[k];
                    col_pad_val[p * col_width + slot] = col_val[k];
                }
            }
        }
        Some(Program {
            q: q_pos,
            h,
            row_pos: padded_pos,
            row_val: padded_val,
            col_start,
            col_row,
            col_val,
            col_width,
            col_pad_row,
            col_pad_val,
            nlin,
            nsoc,
            lin_terms,
            lin_start,
            cone_terms,
            cone_start,
            position,
            shape,
        })
    }

    fn nrows(&self) -> usize {
        self.nlin + 3 * self.nsoc
    }

    fn nvar(&self) -> usize {
        self.q.len()
    }

    /// out = G x.
    fn g_times(&self, x: &[f64], out: &mut [f64]) {
        for ((o, pos), val) in out.iter_mut().zip(&self.row_pos).zip(&self.row_val) {
            *o = row_dot(pos, val, x);
        }
    }

    /// out = G' z.
    fn gt_times(&self, z: &[f64], out: &mut [f64]) {
        match self.col_width {
            1 => self.gt_times_padded::<1>(z, out),
            2 => self.gt_times_padded::<2>(z, out),
            3 => self.gt_times_padded::<3>(z, out),
            4 => self.gt_times_padded::<4>(z, out),
            5 => self.gt_times_padded::<5>(z, out),
            6 => self.gt_times_padded::<6>(z, out),
            7 => self.gt_times_padded::<7>(z, out),
            8 => self.gt_times_padded::<8>(z, out),
            _ => self.gt_times_csc(z, out),
        }
    }

    /// [`Program::gt_times`] on the padded columns of width W.
    fn gt_times_padded<const W: usize>(&self, z: &[f64], out: &mut [f64]) {
        for ((o, rows), vals) in out
            .iter_mut()
            .zip(self.col_pad_row.chunks_exact(W))
            .zip(self.col_pad_val.chunks_exact(W))
        {
            let mut sum = 0.0;
            for k in 0..W {
                sum += vals[k] * z[rows[k]];
            }
            *o = sum;
        }
    }

    /// [`Program::gt_times`] on the columns as they are.
    fn gt_times_csc(&self, z: &[f64], out: &mut [f64]) {
        for (p, o) in out.iter_mut().enumerate() {
            let span = self.col_start[p]..self.col_start[p + 1];
            let mut sum = 0.0;
            for (&r, &v) in self.col_row[span.clone()].iter().zip(&self.col_val[span]) {
                sum += v * z[r];
            }
            *o = sum;
        }
    }

    /// The barrier's degree: each nonnegative row and each cone counts one.
    fn degree(&self) -> usize {
        self.nlin + self.nsoc
    }

    /// H = G' M G into `chol`: M the per-row `diag` (no cone coupling) or,
    /// with `scaling`, W^-2 of every cone.
    fn assemble(&self, chol: &mut BandCholesky, diag: Option<&[f64]>, scaling: &Scaling) {
        chol.clear();
        let store = &mut chol.data;
        for r in 0..self.nlin {
            let m = diag.map_or_else(|| scaling.winv2_lin(r), |d| d[r]);
            for t in &self.lin_terms[self.lin_start[r]..self.lin_start[r + 1]] {
                store[t.slot] += m * t.coef;
            }
        }
        for k in 0..self.nsoc {
            let m = match diag {
                Some(d) => {
                    let r = self.nlin + 3 * k;
                    [d[r], d[r + 1], d[r + 2], 0.0, 0.0, 0.0]
                }
                None => scaling.winv2_cone(k),
            };
            for t in &self.cone_terms[self.cone_start[k]..self.cone_start[k + 1]] {
                let c = &t.coef;
                store[t.slot] += m[0] * c[0]
                    + m[1] * c[1]
                    + m[2] * c[2]
                    + m[3] * c[3]
                    + m[4] * c[4]
                    + m[5] * c[5];
            }
        }
    }

    /// Solves the program; `None` if it does not converge. The buffers of
    /// the last solve on this thread are taken up where the sizes match
    /// (an optimisation run solves thousands of programs alike): every
    /// one is written before it is read, so they start as they are.
    pub(super) fn solve(&self, tol: &Tolerances) -> Option<Answer> {
        let cones = Cones {
            nlin: self.nlin,
            nsoc: self.nsoc,
        };
        let (n, m) = (self.nvar(), self.nrows());
        let mut buffers = BUFFERS
            .with(|b| b.borrow_mut().take())
            .filter(|b| b.chol.shape == self.shape && b.scaling.cones == cones)
            .unwrap_or_else(|| Buffers {
                chol: BandCholesky::new(self.shape),
                scaling: Scaling::new(cones),
                work: Work::new(n, m),
                x: vec![0.0; n],
                s: vec![0.0; m],
                z: vec![0.0; m],
                rx: vec![0.0; n],
                rz: vec![0.0; m],
            });
        let answer = self.solve_in(tol, &mut buffers);
        // Kept for the next solve unless large (a check at tens of
        // thousands of points would hold hundreds of MB on a worker's
        // thread; its allocations cost little beside its solve).
        if n + m <= KEEP_BUFFERS_UP_TO {
            BUFFERS.with(|b| *b.borrow_mut() = Some(buffers));
        }
        answer
    }

    /// [`Program::solve`] in `buffers`.
    fn solve_in(&self, tol: &Tolerances, buffers: &mut Buffers) -> Option<Answer> {
        let m = self.nrows();
        let cones = buffers.scaling.cones;
        let Buffers {
            chol,
            scaling,
            work,
            x,
            s,
            z,
            rx,
            rz,
        } = buffers;

        // Start: x minimises ||G x - h||, s = h - G x; z is the least-norm
        // solution of G'z + q = 0; both shifted into their cones.
        self.assemble(chol, Some(&vec![1.0; m]), scaling);
        if !chol.factor() {
            return None;
        }
        self.gt_times(self.h, x);
        chol.solve(x);
        self.g_times(x, s);
        for (si, hi) in s.iter_mut().zip(self.h) {
            *si = hi - *si;
        }
        let mut y = self.q.clone();
        chol.solve(&mut y);
        self.g_times(&y, z);
        z.iter_mut().for_each(|v| *v = -*v);
        cones.shift_inside(s);
        cones.shift_inside(z);

        let degree = self.degree() as f64;
        let norm_h = inf_norm(self.h);
        let norm_q = inf_norm(&self.q);
        for iteration in 0..tol.max_iter {
            // Residuals and the stopping test (Clarabel's), the row
            // quantities in one pass.
            self.gt_times(z, rx);
            for (r, q) in rx.iter_mut().zip(&self.q) {
                *r += q;
            }
            let (mut gap, mut hz) = (0.0, 0.0);
            let (mut ns, mut nz, mut nrz) = (0.0f64, 0.0f64, 0.0f64);
            for (((((out, pos), val), &si), &zi), &hi) in rz
                .iter_mut()
                .zip(&self.row_pos)
                .zip(&self.row_val)
                .zip(s.iter())
                .zip(z.iter())
                .zip(self.h)
            {
                let v = row_dot(pos, val, x) + si - hi;
                *out = v;
                nrz = nrz.max(v.abs());
                gap += si * zi;
                hz += hi * zi;
                ns = ns.max(si.abs());
                nz = nz.max(zi.abs());
            }
            let pcost = dot(&self.q, x);
            let dcost = -hz;
            let nx = inf_norm(x);
            let res_p = nrz / (norm_h + nx + ns).max(1.0);
            let res_d = inf_norm(rx) / (norm_q + nx + nz).max(1.0);
            let gap_rel = gap / pcost.abs().min(dcost.abs()).max(1e-300);
            if !(gap.is_finite() && res_p.is_finite() && res_d.is_finite()) {
                return None;
            }
            if res_p <= tol.tolerance
                && res_d <= tol.tolerance
                && (gap <= tol.tolerance || gap_rel <= tol.tolerance)
            {
                let out = self.position.iter().map(|&p| x[p]).collect();
                return Some(Answer {
                    x: out,
                    z: z.clone(),
                    iterations: iteration,
                });
            }
            let mu = gap / degree;

            // Scaling and the normal equations at this point.
            if !scaling.update(s, z) {
                return None;
            }
            self.assemble(chol, None, scaling);
            if !chol.factor() {
                return None;
            }

            // Predictor: complementarity target 0, full residuals.
            cones.jordan(&scaling.lambda, &scaling.lambda, &mut work.lsq);
            for (d, l) in work.ds_rhs.iter_mut().zip(&work.lsq) {
                *d = -l;
            }
            for (b, r) in work.bx.iter_mut().zip(rx.iter()) {
                *b = -r;
            }
            for (b, r) in work.bz.iter_mut().zip(rz.iter()) {
                *b = -r;
            }
            let refine = gap_rel < REFINE_BELOW_GAP;
            self.direction(scaling, chol, work, false);
            let alpha_aff = cones.max_step(s, &work.ds, z, &work.dz, 1.0).min(1.0);
            let gap_aff: f64 = s
                .iter()
                .zip(&work.ds)
                .zip(z.iter().zip(&work.dz))
                .map(|((si, dsi), (zi, dzi))| (si + alpha_aff * dsi) * (zi + alpha_aff * dzi))
                .sum();
            let sigma = (gap_aff.max(0.0) / gap).powi(3).clamp(0.0, 1.0);

            // Corrector: the centring term and Mehrotra's second-order term.
            scaling.corrector_rhs(&work.ds, &work.dz, &work.lsq, sigma * mu, &mut work.ds_rhs);
            for (b, r) in work.bx.iter_mut().zip(rx.iter()) {
                *b = -(1.0 - sigma) * r;
            }
            for (b, r) in work.bz.iter_mut().zip(rz.iter()) {
                *b = -(1.0 - sigma) * r;
            }
            self.direction(scaling, chol, work, refine);
            // The step, or with `separate_steps` one for each side (the
            // residuals of each side then shrink by its own step).
            let step = |u: &[f64], du: &[f64]| {
                (STEP_FRACTION * cones.max_step_one(u, du, 1.0 / STEP_FRACTION)).min(1.0)
            };
            let (alpha_p, alpha_d) = if tol.separate_steps {
                (step(s, &work.ds), step(z, &work.dz))
            } else {
                let alpha = (STEP_FRACTION
                    * cones.max_step(s, &work.ds, z, &work.dz, 1.0 / STEP_FRACTION))
                .min(1.0);
                (alpha, alpha)
            };
            if !(alpha_p.is_finite() && alpha_p > 1e-10 && alpha_d.is_finite() && alpha_d > 1e-10) {
                return None;
            }
            for (xi, d) in x.iter_mut().zip(&work.dx) {
                *xi += alpha_p * d;
            }
            for (si, d) in s.iter_mut().zip(&work.ds) {
                *si += alpha_p * d;
            }
            for (zi, d) in z.iter_mut().zip(&work.dz) {
                *zi += alpha_d * d;
            }
        }
        None
    }

    /// The Newton direction for the right-hand sides in `work` (bx of the
    /// dual rows G'dz = bx, bz of the primal rows G dx + ds = bz, ds_rhs of
    /// the complementarity lambda o (W dz + W^-1 ds) = ds_rhs): into
    /// work.dx, dz, ds, refined against the residual of all three.
    fn direction(&self, scaling: &Scaling, chol: &BandCholesky, work: &mut Work, refine: bool) {
        let cones = scaling.cones;
        self.raw_direction(scaling, chol, work);
        if refine {
            // Residuals: ex = bx - G'dz, es = ds_rhs - lambda o (W dz + W^-1 ds)
            // (the primal rows hold by construction).
            let mut keep = std::mem::take(&mut work.keep);
            keep.dx.copy_from_slice(&work.dx);
            keep.dz.copy_from_slice(&work.dz);
            keep.ds.copy_from_slice(&work.ds);
            keep.bx.copy_from_slice(&work.bx);
            keep.bz.copy_from_slice(&work.bz);
            keep.ds_rhs.copy_from_slice(&work.ds_rhs);
            self.gt_times(&work.dz, &mut work.tmp_x);
            for ((b, k), g) in work.bx.iter_mut().zip(&keep.bx).zip(&work.tmp_x) {
                *b = k - g;
            }
            scaling.apply(&work.dz, &mut work.tmp_z, Power::W);
            scaling.apply(&work.ds, &mut work.tmp_s, Power::WInv);
            for (a, b) in work.tmp_z.iter_mut().zip(&work.tmp_s) {
                *a += b;
            }
            cones.jordan(&scaling.lambda, &work.tmp_z, &mut work.tmp_s);
            for ((d, k), j) in work.ds_rhs.iter_mut().zip(&keep.ds_rhs).zip(&work.tmp_s) {
                *d = k - j;
            }
            work.bz.iter_mut().for_each(|b| *b = 0.0);
            self.raw_direction(scaling, chol, work);
            for (d, k) in work.dx.iter_mut().zip(&keep.dx) {
                *d += k;
            }
            for (d, k) in work.dz.iter_mut().zip(&keep.dz) {
                *d += k;
            }
            for (d, k) in work.ds.iter_mut().zip(&keep.ds) {
                *d += k;
            }
            work.bx.copy_from_slice(&keep.bx);
            work.bz.copy_from_slice(&keep.bz);
            work.ds_rhs.copy_from_slice(&keep.ds_rhs);
            work.keep = keep;
        }
    }

    /// One solve of the linearised system through the normal equations,
    /// the row quantities of each side of the factor's solve in one pass.
    fn raw_direction(&self, scaling: &Scaling, chol: &BandCholesky, work: &mut Work) {
        let l = self.nlin;
        let Work {
            bx,
            bz,
            ds_rhs,
            u,
            dx,
            dz,
            ds,
            tmp_z,
            ..
        } = work;
        // u = W (lambda \ ds_rhs) - bz, and W^-2 u.
        for r in 0..l {
            let [inv_w2, inv_lam] = scaling.lin_inv[r];
            let ur = ds_rhs[r] * inv_lam * scaling.w[r] - bz[r];
            u[r] = ur;
            tmp_z[r] = ur * inv_w2;
        }
        for (((((uk, tk), rhs), lam), b), (c, inv)) in u[l..]
            .chunks_exact_mut(3)
            .zip(tmp_z[l..].chunks_exact_mut(3))
            .zip(ds_rhs[l..].chunks_exact(3))
            .zip(scaling.lambda[l..].chunks_exact(3))
            .zip(bz[l..].chunks_exact(3))
            .zip(scaling.cone.iter().zip(&scaling.lambda_inv))
        {
            let wt = cone_w(c, jordan_div3(lam, inv, rhs));
            let v = [wt[0] - b[0], wt[1] - b[1], wt[2] - b[2]];
            uk.copy_from_slice(&v);
            tk.copy_from_slice(&cone_winv2(c, v));
        }
        // dx = H^-1 (bx - G' W^-2 u).
        self.gt_times(tmp_z, dx);
        for (d, b) in dx.iter_mut().zip(bx.iter()) {
            *d = b - *d;
        }
        chol.solve(dx);
        // ds from the primal rows (G dx + ds = bz); dz = W^-2 (G dx + u).
        let dx = &*dx;
        let (pos_l, pos_c) = self.row_pos.split_at(l);
        let (val_l, val_c) = self.row_val.split_at(l);
        let (ds_l, ds_c) = ds.split_at_mut(l);
        let (dz_l, dz_c) = dz.split_at_mut(l);
        for (((((pos, val), dsr), dzr), (ur, br)), inv) in pos_l
            .iter()
            .zip(val_l)
            .zip(ds_l)
            .zip(dz_l)
            .zip(u[..l].iter().zip(&bz[..l]))
            .zip(&scaling.lin_inv)
        {
            let g = row_dot(pos, val, dx);
            *dsr = br - g;
            *dzr = (g + ur) * inv[0];
        }
        for ((((((pos, val), dsk), dzk), uk), bk), c) in pos_c
            .chunks_exact(3)
            .zip(val_c.chunks_exact(3))
            .zip(ds_c.chunks_exact_mut(3))
            .zip(dz_c.chunks_exact_mut(3))
            .zip(u[l..].chunks_exact(3))
            .zip(bz[l..].chunks_exact(3))
            .zip(&scaling.cone)
        {
            let g = [
                row_dot(&pos[0], &val[0], dx),
                row_dot(&pos[1], &val[1], dx),
                row_dot(&pos[2], &val[2], dx),
            ];
            for a in 0..3 {
                dsk[a] = bk[a] - g[a];
            }
            let v = [g[0] + uk[0], g[1] + uk[1], g[2] + uk[2]];
            dzk.copy_from_slice(&cone_winv2(c, v));
        }
    }
}

/// One row of G (its positions and values) times x.
#[inline(always)]
fn row_dot(pos: &[usize; ROW_WIDTH], val: &[f64; ROW_WIDTH], x: &[f64]) -> f64 {
    val[0] * x[pos[0]] + val[1] * x[pos[1]] + val[2] * x[pos[2]]
}

/// The cones of a program: `nlin` nonnegative rows, then `nsoc`
/// second-order cones of dimension 3.
#[derive(Clone, Copy, PartialEq)]
struct Cones {
    nlin: usize,
    nsoc: usize,
}

impl Cones {
    /// out = u o v (the Jordan product of every cone).
    fn jordan(&self, u: &[f64], v: &[f64], out: &mut [f64]) {
        let l = self.nlin;
        for r in 0..l {
            out[r] = u[r] * v[r];
        }
        for ((o, a), b) in out[l..]
            .chunks_exact_mut(3)
            .zip(u[l..].chunks_exact(3))
            .zip(v[l..].chunks_exact(3))
        {
            o.copy_from_slice(&jordan3([a[0], a[1], a[2]], [b[0], b[1], b[2]]));
        }
    }

    /// u += t e (e the identity of every cone).
    fn add_identity(&self, t: f64, u: &mut [f64]) {
        let l = self.nlin;
        u[..l].iter_mut().for_each(|v| *v += t);
        u[l..].chunks_exact_mut(3).for_each(|c| c[0] += t);
    }

    /// Moves u into the interior of the cones where it is not: u + (1 + t) e
    /// with t the most negative eigenvalue (CVXOPT's start).
    fn shift_inside(&self, u: &mut [f64]) {
        let l = self.nlin;
        let lin = u[..l].iter().fold(f64::NEG_INFINITY, |t, v| t.max(-v));
        let t = u[l..]
            .chunks_exact(3)
            .fold(lin, |t, c| t.max(c[1].hypot(c[2]) - c[0]));
        if t >= -1e-8 * norm(u).max(1.0) {
            self.add_identity(1.0 + t, u);
        }
    }

    /// The largest step alpha with s + alpha ds and z + alpha dz in the
    /// cones where it is below `limit` (infinite where none binds before
    /// `limit`).
    fn max_step(&self, s: &[f64], ds: &[f64], z: &[f64], dz: &[f64], limit: f64) -> f64 {
        let primal = self.max_step_one(s, ds, limit);
        self.max_step_one(z, dz, primal.min(limit)).min(primal)
    }

    /// The largest step alpha with u + alpha du in the cones where it is
    /// below `limit` (infinite where none binds before `limit`). A cone that
    /// still holds the point at the smallest step so far cannot bind before
    /// it (the cone is convex): only the others take the root of their
    /// quadratic.
    fn max_step_one(&self, u: &[f64], du: &[f64], limit: f64) -> f64 {
        let l = self.nlin;
        let mut alpha = limit;
        let mut bound = false;
        for (a, b) in u[..l].iter().zip(&du[..l]) {
            if a + alpha * b < 0.0 {
                alpha = -a / b;
                bound = true;
            }
        }
        for (a, b) in u[l..].chunks_exact(3).zip(du[l..].chunks_exact(3)) {
            let v = [
                a[0] + alpha * b[0],
                a[1] + alpha * b[1],
                a[2] + alpha * b[2],
            ];
            if v[0] > 0.0 && v[0] * v[0] - v[1] * v[1] - v[2] * v[2] > 0.0 {
                continue;
            }
            let step = soc_step(a, b);
            if step < alpha {
                alpha = step;
                bound = true;
            }
        }
        if bound {
            alpha
        } else {
            f64::INFINITY
        }
    }
}

/// The largest alpha with u + alpha du in the 3-dimensional second-order
/// cone, u inside: the smallest positive root of the J-norm of u + alpha du.
fn soc_step(u: &[f64], du: &[f64]) -> f64 {
    let (u0, u1, u2) = (u[0], u[1], u[2]);
    let (d0, d1, d2) = (du[0], du[1], du[2]);
    let a = d0 * d0 - d1 * d1 - d2 * d2;
    if d0 >= 0.0 && a >= 0.0 {
        // The direction itself is in the cone: it never leaves.
        return f64::INFINITY;
    }
    let b = 2.0 * (u0 * d0 - u1 * d1 - u2 * d2);
    let c = (u0 * u0 - u1 * u1 - u2 * u2).max(0.0);
    let disc = b * b - 4.0 * a * c;
    if (a > 0.0 && b > 0.0) || disc < 0.0 {
        // No positive root: the direction does not leave the cone.
        return f64::INFINITY;
    }
    if a == 0.0 {
        return if b < 0.0 { -c / b } else { f64::INFINITY };
    }
    let t = -0.5 * (b + b.signum() * disc.sqrt());
    let (r1, r2) = (c / t, t / a);
    let pos = |r: f64| if r > 0.0 { r } else { f64::INFINITY };
    pos(r1).min(pos(r2))
}

/// W v of one cone.
#[inline(always)]
fn cone_w(c: &ConeW, v: [f64; 3]) -> [f64; 3] {
    let wb = &c.w;
    let w1v1 = wb[1] * v[1] + wb[2] * v[2];
    let coef = v[0] + w1v1 * c.inv_1pw0;
    [
        c.eta * (wb[0] * v[0] + w1v1),
        c.eta * (v[1] + coef * wb[1]),
        c.eta * (v[2] + coef * wb[2]),
    ]
}

/// W^-1 v of one cone.
#[inline(always)]
fn cone_winv(c: &ConeW, v: [f64; 3]) -> [f64; 3] {
    let wb = &c.w;
    let w1v1 = wb[1] * v[1] + wb[2] * v[2];
    let coef = -v[0] + w1v1 * c.inv_1pw0;
    [
        c.inv_eta * (wb[0] * v[0] - w1v1),
        c.inv_eta * (v[1] + coef * wb[1]),
        c.inv_eta * (v[2] + coef * wb[2]),
    ]
}

/// W^-2 v of one cone: eta^-2 (2 what what' - J) v, what = J wbar.
#[inline(always)]
fn cone_winv2(c: &ConeW, v: [f64; 3]) -> [f64; 3] {
    let wb = &c.w;
    let proj = wb[0] * v[0] - wb[1] * v[1] - wb[2] * v[2];
    [
        c.inv_eta2 * (2.0 * wb[0] * proj - v[0]),
        c.inv_eta2 * (v[1] - 2.0 * wb[1] * proj),
        c.inv_eta2 * (v[2] - 2.0 * wb[2] * proj),
    ]
}

/// The Jordan product a o b of one cone.
#[inline(always)]
fn jordan3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2],
        a[0] * b[1] + b[0] * a[1],
        a[0] * b[2] + b[0] * a[2],
    ]
}

/// x with a o x = d for one cone, a inside it, given 1 / det(a) and 1 / a_0.
#[inline(always)]
fn jordan_div3(a: &[f64], inv: &[f64; 2], b: &[f64]) -> [f64; 3] {
    let x0 = (a[0] * b[0] - a[1] * b[1] - a[2] * b[2]) * inv[0];
    [x0, (b[1] - a[1] * x0) * inv[1], (b[2] - a[2] * x0) * inv[1]]
}

/// The Nesterov-Todd scaling W of every cone at (s, z), and lambda = W z.
/// A nonnegative row's W is sqrt(s / z); a cone's is
/// eta [w0 w1'; w1 I + w1 w1'/(1 + w0)] with wbar = (w0, w1) a unit
/// hyperbolic vector (w0^2 - |w1|^2 = 1).
struct Scaling {
    cones: Cones,
    /// W of every nonnegative row.
    w: Vec<f64>,
    lambda: Vec<f64>,
    /// W of every cone, with its inverses precomputed (the Newton solves
    /// multiply where they would divide).
    cone: Vec<ConeW>,
    /// Per cone: 1 / det(lambda) and 1 / lambda_0 (the Jordan division).
    lambda_inv: Vec<[f64; 2]>,
    /// Per nonnegative row: 1 / W^2 and 1 / lambda.
    lin_inv: Vec<[f64; 2]>,
}

/// The Nesterov-Todd scaling of one cone: wbar, eta and the inverses the
/// products with W, W^-1 and W^-2 use.
#[derive(Clone, Copy, Default)]
struct ConeW {
    w: [f64; 3],
    eta: f64,
    inv_eta: f64,
    inv_eta2: f64,
    inv_1pw0: f64,
}

impl ConeW {
    fn new(w: [f64; 3], eta: f64) -> ConeW {
        ConeW {
            w,
            eta,
            inv_eta: 1.0 / eta,
            inv_eta2: 1.0 / (eta * eta),
            inv_1pw0: 1.0 / (1.0 + w[0]),
        }
    }
}

#[derive(Clone, Copy)]
enum Power {
    W,
    WInv,
}

impl Scaling {
    fn new(cones: Cones) -> Scaling {
        let m = cones.nlin + 3 * cones.nsoc;
        Scaling {
            cones,
            w: vec![1.0; cones.nlin],
            lambda: vec![0.0; m],
            cone: vec![ConeW::default(); cones.nsoc],
            lambda_inv: vec![[0.0; 2]; cones.nsoc],
            lin_inv: vec![[0.0; 2]; cones.nlin],
        }
    }

    /// The scaling at (s, z), both inside their cones; false if not.
    fn update(&mut self, s: &[f64], z: &[f64]) -> bool {
        let l = self.cones.nlin;
        for r in 0..l {
            if !(s[r] > 0.0 && z[r] > 0.0) {
                return false;
            }
            self.w[r] = (s[r] / z[r]).sqrt();
            self.lambda[r] = (s[r] * z[r]).sqrt();
        }
        for ((cone, sc), zc) in self
            .cone
            .iter_mut()
            .zip(s[l..].chunks_exact(3))
            .zip(z[l..].chunks_exact(3))
        {
            let (ts, tz) = (
                (sc[1] * sc[1] + sc[2] * sc[2]).sqrt(),
                (zc[1] * zc[1] + zc[2] * zc[2]).sqrt(),
            );
            let js = (sc[0] - ts) * (sc[0] + ts);
            let jz = (zc[0] - tz) * (zc[0] + tz);
            if !(js > 0.0 && jz > 0.0 && sc[0] > 0.0 && zc[0] > 0.0) {
                return false;
            }
            let (ns, nz) = (js.sqrt(), jz.sqrt());
            let sz = (sc[0] * zc[0] + sc[1] * zc[1] + sc[2] * zc[2]) / (ns * nz);
            let gamma = (0.5 * (1.0 + sz)).sqrt();
            let wb = [
                (sc[0] / ns + zc[0] / nz) / (2.0 * gamma),
                (sc[1] / ns - zc[1] / nz) / (2.0 * gamma),
                (sc[2] / ns - zc[2] / nz) / (2.0 * gamma),
            ];
            *cone = ConeW::new(wb, (js / jz).sqrt().sqrt());
        }
        // lambda = W z (on the nonnegative rows the same as above).
        let mut lambda = std::mem::take(&mut self.lambda);
        self.apply(z, &mut lambda, Power::W);
        self.lambda = lambda;
        for (r, inv) in self.lin_inv.iter_mut().enumerate() {
            *inv = [1.0 / (self.w[r] * self.w[r]), 1.0 / self.lambda[r]];
        }
        for (inv, a) in self
            .lambda_inv
            .iter_mut()
            .zip(self.lambda[l..].chunks_exact(3))
        {
            *inv = [1.0 / (a[0] * a[0] - a[1] * a[1] - a[2] * a[2]), 1.0 / a[0]];
        }
        true
    }

    fn apply(&self, v: &[f64], out: &mut [f64], power: Power) {
        let l = self.cones.nlin;
        let (out_lin, out_cones) = out.split_at_mut(l);
        let lin = self.w.iter().zip(&v[..l]).zip(out_lin);
        let cones = self
            .cone
            .iter()
            .zip(v[l..].chunks_exact(3))
            .zip(out_cones.chunks_exact_mut(3));
        match power {
            Power::W => {
                lin.for_each(|((w, v), o)| *o = v * w);
                for ((c, v), o) in cones {
                    o.copy_from_slice(&cone_w(c, [v[0], v[1], v[2]]));
                }
            }
            Power::WInv => {
                lin.for_each(|((w, v), o)| *o = v / w);
                for ((c, v), o) in cones {
                    o.copy_from_slice(&cone_winv(c, [v[0], v[1], v[2]]));
                }
            }
        }
    }

    /// The corrector's complementarity right-hand side,
    /// -lambda o lambda - (W^-1 ds) o (W dz) + t e, into `out`.
    fn corrector_rhs(&self, ds: &[f64], dz: &[f64], lsq: &[f64], t: f64, out: &mut [f64]) {
        let l = self.cones.nlin;
        for r in 0..l {
            let w = self.w[r];
            out[r] = -lsq[r] - (ds[r] / w) * (dz[r] * w) + t;
        }
        for ((((o, a), b), q), c) in out[l..]
            .chunks_exact_mut(3)
            .zip(ds[l..].chunks_exact(3))
            .zip(dz[l..].chunks_exact(3))
            .zip(lsq[l..].chunks_exact(3))
            .zip(&self.cone)
        {
            let j = jordan3(
                cone_winv(c, [a[0], a[1], a[2]]),
                cone_w(c, [b[0], b[1], b[2]]),
            );
            o[0] = -q[0] - j[0] + t;
            o[1] = -q[1] - j[1];
            o[2] = -q[2] - j[2];
        }
    }

    /// W^-2 of nonnegative row r.
    fn winv2_lin(&self, r: usize) -> f64 {
        self.lin_inv[r][0]
    }

    /// The six entries (00, 11, 22, 01, 02, 12) of cone k's W^-2.
    fn winv2_cone(&self, k: usize) -> [f64; 6] {
        let ConeW {
            w: wb,
            inv_eta2: scale,
            ..
        } = self.cone[k];
        let (a, b, c) = (wb[0], -wb[1], -wb[2]);
        [
            scale * (2.0 * a * a - 1.0),
            scale * (2.0 * b * b + 1.0),
            scale * (2.0 * c * c + 1.0),
            scale * 2.0 * a * b,
            scale * 2.0 * a * c,
            scale * 2.0 * b * c,
        ]
    }
}

/// Variables plus rows of the largest program whose buffers a thread
/// keeps (about 15 MB of them; N = 3000 is about 42 000 with the plain
/// car, 51 000 with the GT preset).
const KEEP_BUFFERS_UP_TO: usize = 64_000;

thread_local! {
    /// The buffers of the last banded solve on this thread ([`Program::solve`]).
    static BUFFERS: std::cell::RefCell<Option<Buffers>> = const { std::cell::RefCell::new(None) };
}

/// Everything a solve of one size writes: the factor, the scaling, the
/// Newton work and the iterate with its residuals.
struct Buffers {
    chol: BandCholesky,
    scaling: Scaling,
    work: Work,
    x: Vec<f64>,
    s: Vec<f64>,
    z: Vec<f64>,
    rx: Vec<f64>,
    rz: Vec<f64>,
}

/// Work vectors of an iteration.
struct Work {
    bx: Vec<f64>,
    bz: Vec<f64>,
    ds_rhs: Vec<f64>,
    lsq: Vec<f64>,
    u: Vec<f64>,
    dx: Vec<f64>,
    dz: Vec<f64>,
    ds: Vec<f64>,
    tmp_x: Vec<f64>,
    tmp_s: Vec<f64>,
    tmp_z: Vec<f64>,
    keep: Kept,
}

/// A direction and its right-hand sides, kept across a refinement step.
#[derive(Default)]
struct Kept {
    dx: Vec<f64>,
    dz: Vec<f64>,
    ds: Vec<f64>,
    bx: Vec<f64>,
    bz: Vec<f64>,
    ds_rhs: Vec<f64>,
}

impl Work {
    fn new(n: usize, m: usize) -> Work {
        let v = |k| vec![0.0; k];
        Work {
            bx: v(n),
            bz: v(m),
            ds_rhs: v(m),
            lsq: v(m),
            u: v(m),
            dx: v(n),
            dz: v(m),
            ds: v(m),
            tmp_x: v(n),
            tmp_s: v(m),
            tmp_z: v(m),
            keep: Kept {
                dx: v(n),
                dz: v(m),
                ds: v(m),
                bx: v(n),
                bz: v(m),
                ds_rhs: v(m),
            },
        }
    }
}

/// Where each bucket 0..n starts when `keys` are sorted into buckets by
/// counting (n + 1 offsets, the last the number of keys).
pub(super) fn bucket_starts(keys: &[usize], n: usize) -> Vec<usize> {
    let mut start = vec![0usize; n + 1];
    for &k in keys {
        start[k + 1] += 1;
    }
    for b in 0..n {
        start[b + 1] += start[b];
    }
    start
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

fn inf_norm(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |m, v| m.max(v.abs()))
}

/// A symmetric positive definite matrix of a [`Shape`] (band and border)
/// and, after `factor`, its Cholesky factor L in place.
struct BandCholesky {
    shape: Shape,
    /// Band row i < nband: entries (i, i - d), d = 0..=w, at i (w + 1) + d;
    /// then border row nband + r: entries (nband + r, j), j < n, at
    /// nband (w + 1) + r n + j.
    data: Vec<f64>,
    /// After `factor`: 1 / L(i, i) for every position (the solves multiply).
    inv: Vec<f64>,
}

impl BandCholesky {
    fn new(shape: Shape) -> BandCholesky {
        BandCholesky {
            shape,
            data: vec![0.0; shape.len()],
            inv: vec![0.0; shape.n],
        }
    }

    fn clear(&mut self) {
        self.data.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Factors in place; false if the matrix has non-finite entries.
    fn factor(&mut self) -> bool {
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
    fn solve(&self, x: &mut [f64]) {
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
const MAX_WIDTH: usize = 8;

/// The Cholesky factor in place, for a band of width W (row i's entries
/// (i, i - d) at band[i (W + 1) + d]) and its dense border, with the
/// inverse pivots into `inv`. The rows past the first W have every one of
/// their W entries, a loop of constant length the compiler unrolls.
fn factor_band<const W: usize>(shape: Shape, data: &mut [f64], inv: &mut [f64]) {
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
fn solve_band<const W: usize>(shape: Shape, data: &[f64], inv: &[f64], x: &mut [f64]) {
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
fn all_finite(v: &[f64]) -> bool {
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
fn dot_wide(a: &[f64], b: &[f64]) -> f64 {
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
fn pivot(sum: f64, diag: f64) -> f64 {
    if sum.is_finite() && sum > PIVOT_FLOOR * diag.abs().max(f64::MIN_POSITIVE) {
        sum.sqrt()
    } else {
        HUGE_PIVOT
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
