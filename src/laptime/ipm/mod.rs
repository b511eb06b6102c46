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
//!
//! `program`: the program and the iteration; `cones`: the cones and their
//! scaling; `band`: the banded normal matrix and its factorisation; `work`:
//! the buffers a solve writes.

mod band;
mod cones;
mod program;
#[cfg(test)]
mod tests;
mod work;

pub(super) use program::{Program, Tolerances};
pub(super) use work::bucket_starts;
