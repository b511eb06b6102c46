//! The program and the iteration: Mehrotra's predictor-corrector on the
//! banded normal equations (the method is described in the module doc).

use super::band::{dot, inf_norm, BandCholesky, Shape, MAX_WIDTH};
use super::cones::{cone_w, cone_winv2, jordan_div3, Cones, Power, Scaling};
use super::work::{bucket_starts, Buffers, Work, BUFFERS, KEEP_BUFFERS_UP_TO};
use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;

/// The most entries a row of G has (the rows of [`super::socp`] have at
/// most three: the segment's e and its two c).
pub(super) const ROW_WIDTH: usize = 3;

/// Most entries of a column of G that [`Program::gt_times`] pads to.
pub(super) const MAX_COL_WIDTH: usize = 8;

/// The fraction of the step to the boundary of the cones taken per iteration.
pub(super) const STEP_FRACTION: f64 = 0.99;

/// Refinement of the corrector's Newton direction (the predictor's only
/// sets the centring) against the residual of the whole linearised system,
/// one step once the relative gap is below this: the
/// normal equations lose digits as the cones near their boundary (the dual
/// residual stalls about 1e-7 without it), and one step wins them back.
pub(super) const REFINE_BELOW_GAP: f64 = 1e-4;

/// One term of the normal matrix of a nonnegative row: H[slot] += (z/s) coef.
#[derive(Clone, Copy)]
pub(super) struct LinearTerm {
    pub(super) slot: usize,
    pub(super) coef: f64,
}

/// One entry of the normal matrix that a 3-dimensional second-order cone
/// touches: H[slot] += sum_k M_k coef_k over the six entries of the cone's
/// symmetric W^-2 (M00, M11, M22, M01, M02, M12).
#[derive(Clone, Copy)]
pub(super) struct ConeTerm {
    pub(super) slot: usize,
    pub(super) coef: [f64; 6],
}

/// The program, its columns replaced by their positions in the band order.
/// Rows 0..nlin are nonnegative, then come `nsoc` second-order cones of
/// dimension 3 (the layout of [`super::socp`]'s programs).
pub(crate) struct Program<'a> {
    pub(super) q: Vec<f64>,
    pub(super) h: &'a [f64],
    /// G by rows, ROW_WIDTH entries a row (padded with zeros at position 0).
    pub(super) row_pos: Vec<[usize; ROW_WIDTH]>,
    pub(super) row_val: Vec<[f64; ROW_WIDTH]>,
    /// G by columns in position order (G' z as a gather): position p's
    /// entries at col_start[p]..col_start[p + 1].
    pub(super) col_start: Vec<usize>,
    pub(super) col_row: Vec<usize>,
    pub(super) col_val: Vec<f64>,
    /// The same columns padded to `col_width` entries each (row 0, value
    /// 0, after the column's own, so that the sums are the CSC's), where
    /// no column has more than [`MAX_COL_WIDTH`]: loops of constant length.
    pub(super) col_width: usize,
    pub(super) col_pad_row: Vec<usize>,
    pub(super) col_pad_val: Vec<f64>,
    pub(super) nlin: usize,
    pub(super) nsoc: usize,
    pub(super) lin_terms: Vec<LinearTerm>,
    pub(super) lin_start: Vec<usize>,
    pub(super) cone_terms: Vec<ConeTerm>,
    pub(super) cone_start: Vec<usize>,
    /// The position of each variable in the band order.
    pub(super) position: Vec<usize>,
    pub(super) shape: Shape,
}

/// The solver's answer.
pub(crate) struct Answer {
    pub x: Vec<f64>,
    pub z: Vec<f64>,
    pub iterations: u32,
}

/// Settings of a solve.
pub(crate) struct Tolerances {
    pub tolerance: f64,
    pub max_iter: u32,
    /// Separate step lengths for the primal (x, s) and the dual (z) side,
    /// each to the boundary of its own cones, instead of one common step:
    /// fewer iterations on flying laps (README, "Benchmarks"). Standing
    /// starts keep the common step, and with it their solutions to the bit
    /// (the paper benchmark's searches run on them).
    pub separate_steps: bool,
}

impl<'a> Program<'a> {
    /// The program min q'x s.t. G x + s = h, s in `cones`. `position[v]` is
    /// variable v's place in the band order; the last `border` positions are
    /// the dense border. `None` for a layout this solver does not handle
    /// (other cones, or nonnegative rows after the first second-order cone).
    pub(crate) fn new(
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

    pub(super) fn nrows(&self) -> usize {
        self.nlin + 3 * self.nsoc
    }

    pub(super) fn nvar(&self) -> usize {
        self.q.len()
    }

    /// out = G x.
    pub(super) fn g_times(&self, x: &[f64], out: &mut [f64]) {
        for ((o, pos), val) in out.iter_mut().zip(&self.row_pos).zip(&self.row_val) {
            *o = row_dot(pos, val, x);
        }
    }

    /// out = G' z.
    pub(super) fn gt_times(&self, z: &[f64], out: &mut [f64]) {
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
    pub(super) fn gt_times_padded<const W: usize>(&self, z: &[f64], out: &mut [f64]) {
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
    pub(super) fn gt_times_csc(&self, z: &[f64], out: &mut [f64]) {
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
    pub(super) fn degree(&self) -> usize {
        self.nlin + self.nsoc
    }

    /// H = G' M G into `chol`: M the per-row `diag` (no cone coupling) or,
    /// with `scaling`, W^-2 of every cone.
    pub(super) fn assemble(
        &self,
        chol: &mut BandCholesky,
        diag: Option<&[f64]>,
        scaling: &Scaling,
    ) {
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
    pub(crate) fn solve(&self, tol: &Tolerances) -> Option<Answer> {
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
    pub(super) fn solve_in(&self, tol: &Tolerances, buffers: &mut Buffers) -> Option<Answer> {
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
    pub(super) fn direction(
        &self,
        scaling: &Scaling,
        chol: &BandCholesky,
        work: &mut Work,
        refine: bool,
    ) {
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
    pub(super) fn raw_direction(&self, scaling: &Scaling, chol: &BandCholesky, work: &mut Work) {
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
pub(super) fn row_dot(pos: &[usize; ROW_WIDTH], val: &[f64; ROW_WIDTH], x: &[f64]) -> f64 {
    val[0] * x[pos[0]] + val[1] * x[pos[1]] + val[2] * x[pos[2]]
}
