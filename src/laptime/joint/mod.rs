//! The minimum-time line as one nonlinear program: Algorithm 1's
//! discretisation (the same stencils, forms and rows as the conic program)
//! with the line's offsets free beside the squared speeds, solved by a
//! primal-dual interior-point method with exact second derivatives.
//!
//! The line is N samples P_k = c_k + d_k n_k of a reference frame, the
//! offset d_k = sum_i w_ki z_i a B-spline of control values z; the
//! variables are the free control values and the squared path speeds b.
//! Every constraint is an inequality: on every segment the friction
//! ellipse `long(b)^2 + lat(b)^2 <= (1 + normal(b))^2` (or the diamond's
//! rows) and the linear rows of [`super::dynamics::linear_rows`], their
//! coefficients functions of S'_j and S''_j (linear in z); at every sample
//! the room `lo_k <= d_k <= hi_k` and b_k >= 0. The lap time
//! `sum_j 2 d / (sqrt(b_j) + sqrt(b_{j+1}))` is the objective. Where the
//! descent on the lap time (L-BFGS with Algorithm 1's gradient) needs
//! hundreds of iterations because the offsets of a hairpin are badly
//! conditioned, Newton's method on the joint program takes tens: this is
//! how the free-path reference (`scripts/freepath_reference.py`, IPOPT)
//! finds its lines.
//!
//! The method: every row has a slack, c_i(x) + s_i = 0, s_i > 0; barrier
//! problems min f - mu sum log(s_i), each by Newton steps on the condensed
//! primal-dual system `(H_L + sum lambda_i / s_i grad c_i grad c_i^T +
//! delta I) dx = -grad f - sum (lambda_i + (mu + lambda_i c_i) / s_i) grad
//! c_i` (delta raised until the matrix is positive definite), the slacks'
//! and multipliers' steps from it, each bounded by the fraction to the
//! boundary, and a backtracking line search that accepts a step as IPOPT's
//! filter does (without its memory: Armijo's condition on the barrier
//! function where the residual |c + s| is small, else a fall of the
//! residual or of the barrier function); mu decreased Fiacco-McCormick
//! style by a fixed factor once the barrier problem is solved to 10 mu.
//! The slacks let x cross a curved row between iterations: a method that
//! keeps every row of x strictly inside stalls where the friction ellipse
//! bends (steps of 1e-3 and less; Monza short of its optimum after 600
//! iterations, where this takes 62), and z0 may start outside the room.
//! The matrix is an envelope along the course (every control value
//! ordered after the last b it couples to, so that a row of the factor
//! reaches back only as far as its own row does) with, on a closed lap, a
//! dense border of the few variables coupled across the start.
//!
//! Reference: A. Waechter and L. T. Biegler, "On the implementation of an
//! interior-point filter line-search algorithm for large-scale nonlinear
//! programming", Math. Program. 106, 2006 (the slacks, the barrier, the
//! fraction to the boundary, the inertia correction, the filter's
//! acceptance tests).

mod hyper;
mod kkt;

use super::derivatives::second_difference_stencil;
use super::dynamics::{
    ellipse_row, forces, linear_rows, top_speed_coefficient, Form, LinearRow, Scalar, Segment,
};
use super::{min_lap_time, LapMode, PathDerivatives};
use crate::geometry::Point;
use crate::vehicle::{CombinedGrip, Vehicle};
use hyper::{Hyper, NV};
use kkt::BorderedEnvelope;

/// One sample of the line: the frame's point and normal there, the
/// B-spline's control values and weights, and the room for the offset (m).
#[derive(Clone, Copy, Debug)]
pub struct JointSample {
    /// Reference point c_k.
    pub pos: Point,
    /// Normal n_k (the offset's direction).
    pub normal: Point,
    /// Control values of the offset here.
    pub index: [usize; 4],
    /// Their weights.
    pub weight: [f64; 4],
    /// Lowest and highest offset (m).
    pub room: (f64, f64),
}

/// The joint program of a line.
#[derive(Clone, Copy, Debug)]
pub struct JointProblem<'a> {
    /// The samples, in the order of the course (N points; a closed lap's
    /// point N is its point 0).
    pub samples: &'a [JointSample],
    /// Number of control values.
    pub controls: usize,
    /// Control values held at their start (a standing course's ends).
    pub fixed: &'a [bool],
    /// Standing start (b_0 = 0, an open path) or flying lap (closed).
    pub mode: LapMode,
    /// Scale of the offsets (m), e.g. the mean track width.
    pub width_m: f64,
    /// Further samples where the offset is held to the room (their `pos`
    /// and `normal` unused): a line held at the samples alone may leave
    /// the room between them.
    pub room_samples: &'a [JointSample],
    /// How far inside the room the line is held (m): a line on the edge at
    /// a sample may be a hair outside between samples.
    pub inside_m: f64,
}

/// The result of [`min_time_line`].
#[derive(Clone, Debug)]
pub struct JointLine {
    /// Control values of the line.
    pub z: Vec<f64>,
    /// The program's lap time at them (s).
    pub lap_time_s: f64,
    /// Newton iterations.
    pub iterations: usize,
    /// Whether the last barrier problem was solved to the tolerance.
    pub converged: bool,
}

/// Share of Algorithm 1's squared speeds at which the start is taken,
/// strictly inside every row (the forms are linear in b; 0.97 of the speed).
const START_SHARE: f64 = 0.97 * 0.97;
/// First barrier parameter (the objective is the lap time over the
/// start's): 1e-4 pushed UCB's start 3 % slower before it came back.
const MU_START: f64 = 1e-5;
/// The barrier parameter's decrease once a barrier problem is solved (a
/// superlinear decrease, mu^1.5, left the iterates so far from the next
/// central path that the steps stalled at 1e-3: UCB 150 iterations short
/// of the optimum, 85 to it with this).
const MU_FACTOR: f64 = 0.2;
/// Last barrier parameter.
const MU_END: f64 = 1e-10;
/// The fraction of the distance to the boundary the multipliers' step may go.
const TAU: f64 = 0.995;
/// The least slack of a row at the start (its value's units: widths for
/// the room, the ellipse's (1 + normal)^2 scale), where z0 is outside it.
const SLACK_FLOOR: f64 = 1e-4;
/// Tolerance of the last barrier problem (scaled KKT error).
const TOLERANCE: f64 = 1e-8;

/// Where the line's variables sit in x and in the Newton matrix.
struct Layout {
    /// Points.
    n: usize,
    /// Segments.
    nseg: usize,
    /// Theta step.
    d: f64,
    /// Variable of every control value (None: fixed).
    zvar: Vec<Option<usize>>,
    /// Variable of every point's b~ (None: b_0 = 0 on a standing start).
    bvar: Vec<Option<usize>>,
    /// All variables.
    nx: usize,
    /// Every segment's free control values with d(S'_x, S'_y, S''_x, S''_y)/dx.
    seg_z: Vec<Vec<(usize, [f64; 4])>>,
    /// Matrix position of every variable.
    pos: Vec<usize>,
    /// First column of every envelope row of the Newton matrix.
    first: Vec<usize>,
    /// Border positions.
    border: usize,
}

/// The constraints c_i(x) <= 0 at x, stored flat: each one's value, the
/// variables it depends on, its gradient on them and (in a second-order
/// evaluation) its Hessian on them, row-major.
#[derive(Default)]
struct Rows {
    c: Vec<f64>,
    /// Start of every row's variables and gradient (one more than rows).
    start: Vec<usize>,
    /// Start of every row's Hessian (one more than rows).
    hstart: Vec<usize>,
    vars: Vec<usize>,
    g: Vec<f64>,
    h: Vec<f64>,
}

/// One row of [`Rows`].
struct Row<'a> {
    c: f64,
    vars: &'a [usize],
    g: &'a [f64],
    h: &'a [f64],
}

impl Rows {
    fn new() -> Rows {
        Rows {
            start: vec![0],
            hstart: vec![0],
            ..Rows::default()
        }
    }

    fn push(&mut self, c: f64, vars: &[usize], g: &[f64], h: &[f64]) {
        self.c.push(c);
        self.vars.extend_from_slice(vars);
        self.g.extend_from_slice(g);
        self.h.extend_from_slice(h);
        self.start.push(self.vars.len());
        self.hstart.push(self.h.len());
    }

    fn len(&self) -> usize {
        self.c.len()
    }

    fn iter(&self) -> impl Iterator<Item = Row<'_>> + '_ {
        (0..self.len()).map(move |i| Row {
            c: self.c[i],
            vars: &self.vars[self.start[i]..self.start[i + 1]],
            g: &self.g[self.start[i]..self.start[i + 1]],
            h: &self.h[self.hstart[i]..self.hstart[i + 1]],
        })
    }
}

/// The objective (the lap time over the start's) and the rows at x.
struct Evaluation {
    f: f64,
    grad: Vec<f64>,
    /// The objective's Hessian: (i, j, value) on b's pairs.
    hess: Vec<(usize, usize, f64)>,
    rows: Rows,
}

/// The minimum-time line of `problem` for `vehicle` from the control values
/// z0 (inside the room or not: its rows start with a slack), at most
/// `max_iterations` Newton steps, `stop` asked before each (a cancel). None where z0 cannot be timed, the
/// method failed at its first step, or `stop` said so. A power limit is
/// held by its tangents at z0's speeds and a top speed at z0's speed
/// scales (the program is then not Algorithm 1's exactly: re-time the
/// line).
pub fn min_time_line(
    problem: &JointProblem,
    vehicle: &Vehicle,
    z0: &[f64],
    max_iterations: usize,
    stop: &dyn Fn() -> bool,
) -> Option<JointLine> {
    let n = problem.samples.len();
    let path0 = line_points(problem, z0);
    let profile = min_lap_time(&path0, vehicle, problem.mode)
        .ok()
        .filter(|p| p.status.is_optimal())?;
    let der = PathDerivatives::new(&path0, problem.mode).ok()?;
    let b_start: Vec<f64> = (0..n)
        .map(|k| (profile.speed_mps[k] / der.point_scale(k)).powi(2) * START_SHARE)
        .collect();
    let beta = b_start.iter().fold(0.0, |m: f64, &b| m.max(b));
    // A power limit's rows at their tangents at z0's optimal speeds, and a
    // top speed's at z0's speed scales: the program's line is re-timed by
    // Algorithm 1 (with its own tangent sequence) before it is used.
    let tangent: Option<Vec<f64>> = vehicle.power_max.map(|_| {
        let floor = 1e-12 * beta;
        (0..der.segments())
            .map(|j| (0.5 * (b_start[j] + b_start[(j + 1) % n]) / START_SHARE).max(floor))
            .collect()
    });
    let top_speed: Option<Vec<f64>> = vehicle.v_max.map(|v| {
        (0..n)
            .map(|p| beta * top_speed_coefficient(v, der.point_scale(p)))
            .collect()
    });
    if !(beta > 0.0 && profile.lap_time_s > 0.0) {
        return None;
    }
    let layout = Layout::new(problem, &der);
    let w = problem.width_m;
    let mut x = vec![0.0; layout.nx];
    for (m, v) in layout.zvar.iter().enumerate() {
        if let Some(v) = v {
            x[*v] = z0[m] / w;
        }
    }
    for (k, v) in layout.bvar.iter().enumerate() {
        if let Some(v) = v {
            x[*v] = b_start[k] / beta;
        }
    }
    // The room less `inside_m`; z0 may be outside (its rows start with a
    // slack).
    let inside = problem.inside_m;
    let room: Vec<(f64, f64)> = problem
        .samples
        .iter()
        .chain(problem.room_samples)
        .map(|s| {
            let (lo, hi) = s.room;
            let mid = 0.5 * (lo + hi);
            ((lo + inside).min(mid), (hi - inside).max(mid))
        })
        .collect();
    let program = Program {
        problem,
        vehicle,
        layout: &layout,
        z0,
        room,
        beta,
        t0: profile.lap_time_s,
        tangent,
        top_speed,
    };
    let mut eval = program.evaluate(&x, true)?;
    let mut mu = MU_START;
    // Every row has a slack, c(x) + s = 0 at the optimum: the iterates keep
    // s > 0 (the fraction to the boundary) while x may leave a curved row
    // by a little between iterations; a linear row's slack stays -c(x).
    let mut slack: Vec<f64> = eval.rows.c.iter().map(|c| (-c).max(SLACK_FLOOR)).collect();
    let mut lambda: Vec<f64> = slack.iter().map(|s| mu / s).collect();
    let mut matrix = BorderedEnvelope::new(layout.first.clone(), layout.border);
    // The residual's cap and the size below which it counts as small,
    // IPOPT's: 1e4 and 1e-4 x max(1, theta0). A cap of 1e4 x theta0 (1 at
    // a start inside every row) held ETHZ's flying lap at it, with steps
    // of 1e-2, unconverged after 200 iterations (5.8239 s; 46 iterations
    // to 5.6952 with this).
    let theta = |c: &[f64], s: &[f64]| c.iter().zip(s).map(|(c, s)| (c + s).abs()).sum::<f64>();
    let theta_start = theta(&eval.rows.c, &slack).max(1.0);
    let theta_max = 1e4 * theta_start;
    let theta_min = 1e-4 * theta_start;
    let mut delta_last = 0.0;
    let mut iterations = 0;
    let mut converged = false;
    while iterations < max_iterations {
        if stop() {
            return None;
        }
        // The KKT error of the barrier problem, scaled as IPOPT does.
        let mut grad_l = eval.grad.clone();
        for (r, l) in eval.rows.iter().zip(&lambda) {
            for (v, g) in r.vars.iter().zip(r.g) {
                grad_l[*v] += l * g;
            }
        }
        let dual = grad_l.iter().fold(0.0, |m: f64, g| m.max(g.abs()));
        let lambda_mean = lambda.iter().sum::<f64>() / lambda.len().max(1) as f64;
        let scale = (lambda_mean / 100.0).max(1.0);
        let compl = slack
            .iter()
            .zip(&lambda)
            .fold(0.0, |m: f64, (s, l)| m.max((l * s - mu).abs()));
        let primal = eval
            .rows
            .c
            .iter()
            .zip(&slack)
            .fold(0.0, |m: f64, (c, s)| m.max((c + s).abs()));
        let error = (dual.max(compl) / scale).max(primal);
        if error <= 10.0 * mu {
            if mu <= MU_END && error <= TOLERANCE.max(10.0 * mu) {
                converged = true;
                break;
            }
            if mu > MU_END {
                mu = (MU_FACTOR * mu).max(MU_END);
                continue;
            }
        }
        iterations += 1;
        // The Newton step: (H + J' (lambda / s) J) dx = -grad f - J' (lambda
        // + (mu + lambda c) / s), the matrix made positive definite.
        let mut rhs = eval.grad.clone();
        for ((r, l), s) in eval.rows.iter().zip(&lambda).zip(&slack) {
            let y = l + (mu + l * r.c) / s;
            for (v, g) in r.vars.iter().zip(r.g) {
                rhs[*v] += y * g;
            }
        }
        let mut delta = 0.0;
        let step = loop {
            matrix.clear();
            program.assemble(&eval, &lambda, &slack, &mut matrix);
            if delta > 0.0 {
                matrix.shift_diagonal(delta);
            }
            if matrix.factor() {
                let mut p = vec![0.0; layout.nx];
                for v in 0..layout.nx {
                    p[layout.pos[v]] = -rhs[v];
                }
                matrix.solve(&mut p);
                break Some(
                    (0..layout.nx)
                        .map(|v| p[layout.pos[v]])
                        .collect::<Vec<f64>>(),
                );
            }
            delta = if delta == 0.0 {
                if delta_last == 0.0 {
                    1e-8
                } else {
                    delta_last / 3.0
                }
            } else {
                delta * 8.0
            };
            if delta > 1e20 {
                break None;
            }
        };
        let Some(dx) = step else {
            break;
        };
        delta_last = delta;
        // The slacks' and multipliers' steps and their fractions to the
        // boundary.
        let mut ds = Vec::with_capacity(slack.len());
        let mut dl = Vec::with_capacity(slack.len());
        for ((r, l), s) in eval.rows.iter().zip(&lambda).zip(&slack) {
            let gdx: f64 = r.vars.iter().zip(r.g).map(|(v, g)| g * dx[*v]).sum();
            ds.push(-(r.c + s) - gdx);
            dl.push((mu + l * r.c + l * gdx) / s);
        }
        let fraction = |v: &[f64], dv: &[f64]| {
            v.iter().zip(dv).fold(
                1.0f64,
                |a, (v, d)| if *d < 0.0 { a.min(-TAU * v / d) } else { a },
            )
        };
        let alpha_dual = fraction(&lambda, &dl);
        let alpha_max = fraction(&slack, &ds);
        // Backtracking, a step accepted as IPOPT's filter accepts it
        // (without the filter's memory): by Armijo's condition on the
        // barrier function phi where the residual theta = |c + s|_1 is
        // small and the step descends on phi, else where it lowers theta or
        // phi by a share of theta; never above theta's cap.
        let phi = |f: f64, s: &[f64]| f - mu * s.iter().map(|s| s.ln()).sum::<f64>();
        let theta0 = theta(&eval.rows.c, &slack);
        let phi0 = phi(eval.f, &slack);
        let slope = eval.grad.iter().zip(&dx).map(|(g, d)| g * d).sum::<f64>()
            - mu * ds.iter().zip(&slack).map(|(d, s)| d / s).sum::<f64>();
        let accept = |th: f64, ph: f64, alpha: f64| {
            if th > theta_max {
                return false;
            }
            if theta0 <= theta_min && slope < 0.0 {
                return ph <= phi0 + 1e-4 * alpha * slope;
            }
            th <= (1.0 - 1e-5) * theta0 || ph <= phi0 - 1e-5 * theta0
        };
        let mut alpha = alpha_max;
        let mut accepted = None;
        for _ in 0..40 {
            let trial: Vec<f64> = x.iter().zip(&dx).map(|(a, d)| a + alpha * d).collect();
            let s_trial: Vec<f64> = slack.iter().zip(&ds).map(|(s, d)| s + alpha * d).collect();
            let e = program.evaluate(&trial, false);
            if e.is_some_and(|e| accept(theta(&e.rows.c, &s_trial), phi(e.f, &s_trial), alpha)) {
                accepted = Some((trial, s_trial));
                break;
            }
            alpha *= 0.5;
        }
        let Some((trial, s_trial)) = accepted else {
            break;
        };
        x = trial;
        let Some(e) = program.evaluate(&x, true) else {
            break;
        };
        eval = e;
        // A slack no smaller than its row's -c (the merit only falls).
        for (s, (st, c)) in slack.iter_mut().zip(s_trial.iter().zip(&eval.rows.c)) {
            *s = st.max(-c);
        }
        for ((l, d), s) in lambda.iter_mut().zip(&dl).zip(&slack) {
            *l = (*l + alpha_dual * d).clamp(mu / (1e10 * s), 1e10 * mu / s);
        }
    }
    let mut z = z0.to_vec();
    for (m, v) in layout.zvar.iter().enumerate() {
        if let Some(v) = v {
            z[m] = x[*v] * w;
        }
    }
    Some(JointLine {
        z,
        lap_time_s: eval.f * profile.lap_time_s,
        iterations,
        converged,
    })
}

/// The offsets of z at `samples`.
fn offsets<'a>(samples: &'a [JointSample], z: &'a [f64]) -> impl Iterator<Item = f64> + 'a {
    samples
        .iter()
        .map(move |s| (0..4).map(|j| s.weight[j] * z[s.index[j]]).sum::<f64>())
}

/// The line's points for z.
fn line_points(problem: &JointProblem, z: &[f64]) -> Vec<Point> {
    problem
        .samples
        .iter()
        .zip(offsets(problem.samples, z))
        .map(|(s, d)| [s.pos[0] + d * s.normal[0], s.pos[1] + d * s.normal[1]])
        .collect()
}

impl Layout {
    fn new(problem: &JointProblem, der: &PathDerivatives) -> Layout {
        let n = problem.samples.len();
        let closed = problem.mode == LapMode::Flying;
        let nseg = der.segments();
        let d = der.step();
        let mut zvar = vec![None; problem.controls];
        let mut nz = 0;
        for (m, v) in zvar.iter_mut().enumerate() {
            if !problem.fixed[m] {
                *v = Some(nz);
                nz += 1;
            }
        }
        let mut nx = nz;
        let bvar: Vec<Option<usize>> = (0..n)
            .map(|k| {
                (closed || k > 0).then(|| {
                    nx += 1;
                    nx - 1
                })
            })
            .collect();
        // d(S', S'')_j / dz_m = sum over the stencil's points of the
        // coefficient times n_k times w_km.
        let point = |k: isize| k.rem_euclid(n as isize) as usize;
        let seg_z: Vec<Vec<(usize, [f64; 4])>> = (0..nseg)
            .map(|j| {
                let mut terms: Vec<(usize, f64, f64)> =
                    vec![(j, -1.0 / d, 0.0), (point(j as isize + 1), 1.0 / d, 0.0)];
                let (offs, coeffs, scale) = second_difference_stencil(j, n, problem.mode);
                for (o, c) in offs.iter().zip(coeffs) {
                    terms.push((point(j as isize + o), 0.0, c * scale / (d * d)));
                }
                let mut out: Vec<(usize, [f64; 4])> = Vec::new();
                for (k, a1, a2) in terms {
                    let s = &problem.samples[k];
                    for t in 0..4 {
                        let Some(v) = zvar[s.index[t]] else { continue };
                        let wt = s.weight[t] * problem.width_m;
                        let jac = [
                            a1 * s.normal[0] * wt,
                            a1 * s.normal[1] * wt,
                            a2 * s.normal[0] * wt,
                            a2 * s.normal[1] * wt,
                        ];
                        match out.iter_mut().find(|e| e.0 == v) {
                            Some(e) => (0..4).for_each(|q| e.1[q] += jac[q]),
                            None => out.push((v, jac)),
                        }
                    }
                }
                out
            })
            .collect();
        // Every variable's place on the course (sample index): b_k at k, a
        // control value at the mean of its samples (a circular mean on a
        // closed lap).
        let mut key = vec![0.0; nx];
        for (k, v) in bvar.iter().enumerate() {
            if let Some(v) = v {
                key[*v] = k as f64;
            }
        }
        let mut acc = vec![[0.0; 4]; problem.controls];
        for (k, s) in problem.samples.iter().enumerate() {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            for t in 0..4 {
                let e = &mut acc[s.index[t]];
                e[0] += s.weight[t] * a.cos();
                e[1] += s.weight[t] * a.sin();
                e[2] += s.weight[t] * k as f64;
                e[3] += s.weight[t];
            }
        }
        for (m, v) in zvar.iter().enumerate() {
            if let Some(v) = v {
                key[*v] = if closed {
                    let a = acc[m][1].atan2(acc[m][0]).rem_euclid(std::f64::consts::TAU);
                    a / std::f64::consts::TAU * n as f64
                } else {
                    acc[m][2] / acc[m][3].max(1e-300)
                };
            }
        }
        // The coupled pairs: the variables of one segment or one sample.
        let groups = (0..nseg)
            .map(|j| {
                let mut g: Vec<usize> = seg_z[j].iter().map(|e| e.0).collect();
                g.extend(bvar[j]);
                g.extend(bvar[point(j as isize + 1)]);
                g
            })
            .chain(problem.samples.iter().chain(problem.room_samples).map(|s| {
                (0..4)
                    .filter_map(|t| zvar[s.index[t]])
                    .collect::<Vec<usize>>()
            }));
        let groups: Vec<Vec<usize>> = groups.collect();
        let pairs = || {
            groups
                .iter()
                .flat_map(|g| g.iter().flat_map(move |&a| g.iter().map(move |&b| (a, b))))
        };
        // On a closed lap the border: a few variables (the control values
        // whose samples span the start, b at its ends) such that no other
        // two coupled variables lie on either side of it, taken greedily
        // (the variable of most such pairs first).
        let mut border = vec![false; nx];
        if closed {
            let half = 0.5 * n as f64;
            let mut crossing: Vec<(usize, usize)> = pairs()
                .filter(|&(a, b)| a < b && (key[a] - key[b]).abs() > half)
                .collect();
            crossing.sort_unstable();
            crossing.dedup();
            let mut count = vec![0usize; nx];
            loop {
                count.iter_mut().for_each(|c| *c = 0);
                for &(a, b) in crossing.iter().filter(|(a, b)| !border[*a] && !border[*b]) {
                    count[a] += 1;
                    count[b] += 1;
                }
                let (v, most) =
                    count
                        .iter()
                        .enumerate()
                        .fold((0, 0), |m, (v, &c)| if c > m.1 { (v, c) } else { m });
                if most == 0 {
                    break;
                }
                border[v] = true;
            }
        }
        // The rest in the order of the course, every control value right
        // after the last b it couples to: then b's rows in the Cholesky
        // factor reach back only to the b before (and the control values
        // between), a control value's to the first b it couples to.
        let is_b: Vec<bool> = {
            let mut is_b = vec![false; nx];
            bvar.iter().flatten().for_each(|&v| is_b[v] = true);
            is_b
        };
        let mut last = vec![f64::NEG_INFINITY; nx];
        for (a, b) in pairs() {
            if !is_b[a] && is_b[b] && !border[a] && !border[b] {
                last[a] = last[a].max(key[b] + 0.5);
            }
        }
        let place: Vec<f64> = (0..nx)
            .map(|v| if last[v].is_finite() { last[v] } else { key[v] })
            .collect();
        let mut order: Vec<usize> = (0..nx).filter(|&v| !border[v]).collect();
        order.sort_by(|&a, &b| place[a].total_cmp(&place[b]).then(a.cmp(&b)));
        let nb = order.len();
        order.extend((0..nx).filter(|&v| border[v]));
        let mut pos = vec![0; nx];
        for (p, &v) in order.iter().enumerate() {
            pos[v] = p;
        }
        let mut first: Vec<usize> = (0..nb).collect();
        for (a, b) in pairs() {
            let (pa, pb) = (pos[a], pos[b]);
            if pa < nb && pb < pa {
                first[pa] = first[pa].min(pb);
            }
        }
        Layout {
            n,
            nseg,
            d,
            zvar,
            bvar,
            nx,
            seg_z,
            pos,
            first,
            border: nx - nb,
        }
    }
}

/// The program at one problem's data.
struct Program<'a> {
    problem: &'a JointProblem<'a>,
    vehicle: &'a Vehicle,
    layout: &'a Layout,
    z0: &'a [f64],
    room: Vec<(f64, f64)>,
    beta: f64,
    t0: f64,
    /// The power rows' tangent points b_mid^k (raw), one a segment.
    tangent: Option<Vec<f64>>,
    /// The top speed's coefficient of b~_p at every point.
    top_speed: Option<Vec<f64>>,
}

impl Program<'_> {
    /// The rows of segment j at its geometry and squared speeds, in one
    /// vehicle's order: the friction ellipse (unless a diamond), then the
    /// linear rows, each as c <= 0. The forms' coefficients are functions
    /// of the geometry alone, computed in G (f64, or second-order numbers
    /// in the four geometry variables), the rows (bilinear in them and b)
    /// in T, `lift` taking the one into the other.
    fn segment_rows<G: Scalar, T: Scalar>(
        &self,
        j: usize,
        geo: [G; 4],
        b: [T; 2],
        lift: impl Fn(G) -> T,
        scratch: &mut Vec<LinearRow<G>>,
        out: &mut Vec<T>,
    ) {
        let seg = Segment {
            d1: [geo[0], geo[1]],
            d2: [geo[2], geo[3]],
            d: self.layout.d,
        };
        let f = forces(self.vehicle, &seg);
        let at = |form: Form<G>| lift(form.c0) * b[0] + lift(form.c1) * b[1];
        out.clear();
        if self.vehicle.combined_grip != CombinedGrip::Diamond {
            let e = ellipse_row(self.vehicle, &f, self.beta);
            let (long, lat, normal) = (at(e.long), at(e.lat), T::from(1.0) + at(e.normal));
            out.push(long * long + lat * lat - normal * normal);
        }
        let tangent = self.tangent.as_ref().map(|t| t[j]);
        linear_rows(self.vehicle, &f, self.beta, tangent, scratch);
        for r in scratch.iter() {
            out.push(at(r.form) - lift(r.rhs));
        }
    }

    /// The objective and rows at x; with `second`, their gradients'
    /// Hessians too (the rows' gradients always). None where a segment has
    /// no length or b < 0 under a square root.
    fn evaluate(&self, x: &[f64], second: bool) -> Option<Evaluation> {
        let l = self.layout;
        let w = self.problem.width_m;
        let mut z = self.z0.to_vec();
        for (m, v) in l.zvar.iter().enumerate() {
            if let Some(v) = v {
                z[m] = x[*v] * w;
            }
        }
        let path = line_points(self.problem, &z);
        let der = PathDerivatives::new(&path, self.problem.mode).ok()?;
        let b_of = |k: usize| l.bvar[k].map_or(0.0, |v| x[v]);
        let mut rows = Rows::new();
        let mut grad = vec![0.0; l.nx];
        let mut hess = Vec::new();
        let mut f = 0.0;
        let mut scratch = Vec::new();
        let mut scratch_h = Vec::new();
        let mut values_f = Vec::new();
        let mut values_h = Vec::new();
        // Per segment: its variables, their local Jacobians, a row's
        // gradient and Hessian on them.
        let mut vars: Vec<usize> = Vec::new();
        let mut jacs: Vec<[f64; NV]> = Vec::new();
        let mut hj: Vec<[f64; NV]> = Vec::new();
        let mut g: Vec<f64> = Vec::new();
        let mut h: Vec<f64> = Vec::new();
        let time_scale = 2.0 * l.d / (self.beta.sqrt() * self.t0);
        for j in 0..l.nseg {
            let k1 = (j + 1) % l.n;
            let (b0, b1) = (b_of(j), b_of(k1));
            if b0 < 0.0 || b1 < 0.0 || b0 + b1 <= 0.0 {
                return None;
            }
            f += time_scale / (b0.sqrt() + b1.sqrt());
            let geo = [der.d1[j][0], der.d1[j][1], der.d2[j][0], der.d2[j][1]];
            let bv = [l.bvar[j], l.bvar[k1]];
            if !second {
                self.segment_rows(j, geo, [b0, b1], |g| g, &mut scratch, &mut values_f);
                for &c in &values_f {
                    rows.push(c, &[], &[], &[]);
                }
                continue;
            }
            // The segment's variables: its control values, then b_j, b_{j+1}
            // (where free), each with d(local variables)/d(variable).
            vars.clear();
            jacs.clear();
            for e in &l.seg_z[j] {
                vars.push(e.0);
                jacs.push([e.1[0], e.1[1], e.1[2], e.1[3], 0.0, 0.0]);
            }
            for (t, v) in bv.iter().enumerate() {
                if let Some(v) = v {
                    vars.push(*v);
                    let mut r = [0.0; NV];
                    r[4 + t] = 1.0;
                    jacs.push(r);
                }
            }
            let nv = vars.len();
            // The objective's derivatives in b.
            let sq = |t: usize, v: f64| -> Hyper {
                if bv[t].is_some() {
                    Hyper::var(v, 4 + t).sqrt()
                } else {
                    Hyper::from(0.0)
                }
            };
            let ft = Hyper::from(time_scale) / (sq(0, b0) + sq(1, b1));
            for (t, v) in bv.iter().enumerate() {
                let Some(v) = v else { continue };
                grad[*v] += ft.g[4 + t];
                for (u, v2) in bv.iter().enumerate() {
                    if let Some(v2) = v2 {
                        hess.push((*v, *v2, ft.h[4 + t][4 + u]));
                    }
                }
            }
            let hb: [Hyper; 2] = [
                if bv[0].is_some() {
                    Hyper::var(b0, 4)
                } else {
                    Hyper::from(0.0)
                },
                if bv[1].is_some() {
                    Hyper::var(b1, 5)
                } else {
                    Hyper::from(0.0)
                },
            ];
            let hg: [Hyper<4>; 4] = std::array::from_fn(|q| Hyper::var(geo[q], q));
            self.segment_rows(j, hg, hb, Hyper::lift, &mut scratch_h, &mut values_h);
            for y in &values_h {
                g.clear();
                g.extend(
                    jacs.iter()
                        .map(|ja| (0..NV).map(|q| y.g[q] * ja[q]).sum::<f64>()),
                );
                hj.clear();
                hj.extend(
                    jacs.iter().map(|ja| {
                        std::array::from_fn(|r| (0..NV).map(|q| ja[q] * y.h[q][r]).sum())
                    }),
                );
                h.clear();
                h.resize(nv * nv, 0.0);
                for a in 0..nv {
                    for bb in 0..=a {
                        let v: f64 = (0..NV).map(|r| hj[a][r] * jacs[bb][r]).sum();
                        h[a * nv + bb] = v;
                        h[bb * nv + a] = v;
                    }
                }
                rows.push(y.v, &vars, &g, &h);
            }
        }
        // The room at every sample (in units of the width) and b >= 0:
        // linear rows (no Hessian).
        let all = self.problem.samples.iter().chain(self.problem.room_samples);
        for (k, s) in all.enumerate() {
            vars.clear();
            g.clear();
            for t in 0..4 {
                if let Some(v) = l.zvar[s.index[t]] {
                    vars.push(v);
                    g.push(s.weight[t]);
                }
            }
            if !vars.is_empty() {
                let dk: f64 = (0..4).map(|t| s.weight[t] * z[s.index[t]]).sum();
                let (lo, hi) = self.room[k];
                if second {
                    rows.push((dk - hi) / w, &vars, &g, &[]);
                    g.iter_mut().for_each(|x| *x = -*x);
                    rows.push((lo - dk) / w, &vars, &g, &[]);
                } else {
                    rows.push((dk - hi) / w, &[], &[], &[]);
                    rows.push((lo - dk) / w, &[], &[], &[]);
                }
            }
            if let Some(v) = l.bvar.get(k).copied().flatten() {
                if second {
                    rows.push(-x[v], &[v], &[-1.0], &[]);
                } else {
                    rows.push(-x[v], &[], &[], &[]);
                }
                if let Some(c) = self.top_speed.as_ref().map(|t| t[k]) {
                    let value = c * x[v] - 1.0;
                    if second {
                        rows.push(value, &[v], &[c], &[]);
                    } else {
                        rows.push(value, &[], &[], &[]);
                    }
                }
            }
        }
        if rows.c.iter().any(|c| !c.is_finite()) || !f.is_finite() {
            return None;
        }
        Some(Evaluation {
            f,
            grad,
            hess,
            rows,
        })
    }

    /// The condensed Newton matrix at `eval` with multipliers `lambda`:
    /// the objective's Hessian, sum lambda_i H_i and sum lambda_i / s_i g_i
    /// g_i^T.
    fn assemble(&self, eval: &Evaluation, lambda: &[f64], slack: &[f64], m: &mut BorderedEnvelope) {
        let pos = &self.layout.pos;
        for &(a, b, v) in &eval.hess {
            if pos[a] >= pos[b] {
                m.add(pos[a], pos[b], v);
            }
        }
        for ((r, &l), &s) in eval.rows.iter().zip(lambda).zip(slack) {
            let nv = r.vars.len();
            for a in 0..nv {
                for b in 0..nv {
                    let (pa, pb) = (pos[r.vars[a]], pos[r.vars[b]]);
                    if pa < pb {
                        continue;
                    }
                    if pa == pb && a != b {
                        continue;
                    }
                    let curvature = if r.h.is_empty() {
                        0.0
                    } else {
                        l * r.h[a * nv + b]
                    };
                    let v = curvature + l / s * r.g[a] * r.g[b];
                    m.add(pa, pb, v);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests;
