//! Algorithm 1's program in the squared path speeds alone, solved by a
//! primal-dual interior-point method whose Newton matrix is tridiagonal.
//!
//! The conic program of [`super::socp`] carries, besides b~ = b / beta, the
//! auxiliary c~ = sqrt(b~) and e~ = 1 / (c~_j + c~_{j+1}) of every point and
//! segment, and three cones each. Eliminated, what is left is the same
//! program in b~ only:
//!
//! min V(b~) = sum_j 1 / (sqrt(b~_j) + sqrt(b~_{j+1}))  (lap time = 2 d /
//! sqrt(beta) V), s.t. on every segment the linear rows of
//! [`super::dynamics::linear_rows`], the friction ellipse
//! `|(long, lat)|^2 / (1 + normal) - (1 + normal) <= 0` (a
//! quadratic-over-linear function: convex and smooth, where the cone's norm
//! is not at zero force, and the same set since 1 + normal > 0), and the
//! top speed `c b~_p <= 1` of every free point.
//!
//! V is smooth and strictly convex for b~ > 0 and every constraint touches
//! the two ends of one segment (or one point), so the Hessian of the
//! Lagrangian plus the barrier term J' (lambda / s) J is tridiagonal (with a
//! corner on a flying lap): one Newton step costs O(N) with a small
//! constant, a few hundred instructions a point, where the conic method's
//! costs some 5 k. The method is Mehrotra's predictor-corrector for
//! nonlinear programs with slacks, g(b~) + s = 0, s, lambda >= 0 (J. Nocedal
//! and S. J. Wright, *Numerical Optimization*, 2nd ed., 2006, ch. 19).
//!
//! It starts warm ([`Program::warm_start`]): from the forward-backward
//! sweep, every point capped at its segments' coasting speed (5e-4 of the
//! optimum's time at N = 1000, 5e-7 at N = 10 000), backed off into the
//! interior by less the finer the path ([`warm_back_off`]), every row's
//! multiplier mu / s at a gap that falls with N as well ([`warm_gap`]);
//! the fraction to the boundary goes to 1 with the gap. Monza's center
//! line at N = 20 000 (flying, ORCA): 4 iterations, where the cold start
//! took 27. Where that gives no certificate the cold start follows
//! ([`Program::cold_start`]).
//!
//! The answer is checked before it is used (a KKT certificate on the
//! returned point itself, not on the iterates' slacks): primal feasibility
//! of every row, lambda >= 0, the stationarity residual and the
//! complementarity gap, each to a tolerance. Where the check fails the
//! caller solves with the conic method. The duals are returned in the
//! layout of the conic program's z (linear rows, top speed, ellipse as a
//! cone: z = lambda (|u|^2 / t^2 + 1, -2 u / t) with t = 1 + normal), so that
//! [`super::sensitivity`] reads them unchanged.
//!
//! Reference: J. Nocedal and S. J. Wright, *Numerical Optimization* (2006),
//! sections 19.2-19.3; T. Lipp and S. Boyd (2014) for the program.

use super::active_set;
use super::dynamics::{self, LinearRow, SegmentForces};
use super::PathDerivatives;
use crate::vehicle::Vehicle;
use std::sync::atomic::{AtomicU64, Ordering};

/// The Newton steps of one active-set finish (`crossover`).
const CROSSOVER_STEPS: u32 = 4;

/// The least complementarity gap of the start, relative to V: the
/// least-squares mu alone collapses where the rows' coefficients grow with
/// N (their terms in J'(1 / s) cancel and outweigh grad V): on the
/// descent's flying laps of circuits at N >= 568 it came out negative,
/// floored at 1e-12, and from there the iterations stalled at a primal
/// residual of 0.15 for all 80 iterations, so that every one of those
/// solves fell back to the conic methods. Measured on 4400 solves of the
/// descents of Norisring, Spielberg, Monza, UCB and ETHZ: 0.3 / 1 / 3 give
/// 87.6 k / 81.5 k / 79.0 k iterations and 1 / 0 / 3 fallbacks.
const START_GAP: f64 = 1.0;

/// Steps shorter than this, [`JAM_ITERATIONS`] in a row, with the
/// complementarity gap within the tolerance but no certificate, end the
/// iterations ([`Program::iterate`]).
const JAM_STEP: f64 = 1e-2;
const JAM_ITERATIONS: u32 = 2;

/// The warm start's back-off of the sweep's profile, relative to it, at
/// N = 1000 points and below ([`warm_back_off`]).
const WARM_BACK_OFF: f64 = 1e-3;

/// The warm start's back-off at `n` points: [`WARM_BACK_OFF`] (1000 / n)^1.5,
/// at least 1e-6. The sweep comes closer to the optimum the finer the path
/// (its gap falls as N^-2), and a back-off larger than it costs
/// iterations: over 84 solves (7 tracks x ORCA, GT x 1000 / 5000 / 20 000
/// points x standing, flying) the best fixed back-off was 1e-3 at 1000
/// points (455 iterations), 1e-4 at 5000 (396), 1e-5 at 20 000 (390
/// against 686 at 1e-3); this rule 455 / 394 / 386, exponents 1 and 2
/// 1270 and 1256 in all against its 1235.
fn warm_back_off(n: usize) -> f64 {
    (WARM_BACK_OFF * (1000.0 / n as f64).powf(1.5)).clamp(1e-6, WARM_BACK_OFF)
}

/// The warm start's complementarity gap, relative to V, at N = 1000
/// points and below ([`warm_gap`]).
const WARM_GAP: f64 = 0.3;

/// The warm start's gap at `n` points: [`WARM_GAP`] min(1, 1000 / n). The
/// finer the path, the closer the sweep's start, and the less gap it
/// needs: over the 84 solves of [`warm_back_off`] (with it) 1116
/// iterations at 0.3 throughout, 1063 with this rule ((1000 / n)^0.5 and
/// ^1.5: 1080, 1070); a fixed 0.03 took 304 at 20 000 points against 340,
/// but 507 at 1000 against 429.
fn warm_gap(n: usize) -> f64 {
    WARM_GAP * (1000.0 / n as f64).min(1.0)
}

/// The warm start's iteration limit; the cold start follows where it
/// gives no certificate.
const WARM_MAX_ITER: u32 = 20;

/// Solves without a warm start or with one that gave no certificate (the
/// cold start followed).
static WARM_MISSES: AtomicU64 = AtomicU64::new(0);

/// Solves of the reduced method whose sweep gave no warm start or whose
/// warm start gave no certificate, so far in this process (the cold start
/// answered or the caller fell back).
pub(super) fn warm_misses() -> u64 {
    WARM_MISSES.load(Ordering::Relaxed)
}

/// Every row's slack and multiplier, an interior-point iterate's besides
/// its profile.
type SlacksAndMultipliers = (Vec<f64>, Vec<f64>);

/// The least fraction of the step to the boundary taken per iteration
/// (more as the gap closes: max(STEP_FRACTION, 1 - gap / V)).
const STEP_FRACTION: f64 = 0.99;

/// The program: the rows of every segment and point, in b~ = b / beta.
pub(super) struct Program {
    /// Whether the path is a closed lap (no fixed point).
    pub closed: bool,
    /// Whether point 0 is fixed (a standing start's b_0 = 0; an apex
    /// window of [`Program::window`] has none).
    fixed_start: bool,
    /// Points (= free points on a closed lap; one more than the free ones
    /// on an open path, whose point 0 is the fixed b_0 = 0).
    pub npts: usize,
    /// Linear rows per segment.
    pub nlin: usize,
    /// (c0, c1, rhs) of the linear rows, segment by segment.
    linear: Vec<[f64; 3]>,
    /// (long c0, long c1, lat c0, lat c1, normal c0, normal c1) of the
    /// friction ellipse of every segment.
    ellipse: Vec<[f64; 6]>,
    /// The top-speed coefficient c of every free point (or none).
    pub top: Vec<f64>,
    /// The two points every row touches (the same twice for a point's row).
    row_points: Vec<[usize; 2]>,
}

/// The solver's answer.
pub(super) struct Answer {
    /// b~ at every point (0 at a standing start's first point).
    pub x: Vec<f64>,
    /// The duals in the layout of the conic program's z (module docs); the
    /// auxiliary cones' entries are zero.
    pub z: Vec<f64>,
    /// Newton iterations.
    pub iterations: u32,
}

/// The forward-backward sweep's profile and the caps it started from.
pub(super) struct Sweep {
    /// b~ at every point.
    pub x: Vec<f64>,
    /// Every point's cap from the segments either side (the least of their
    /// coasting or steady points' b~ at it, as the sweep was made): where
    /// the profile sits at it, the sweep chose greedily at an apex.
    pub segment_caps: Vec<f64>,
    /// Every point's cap: its segments' and the top speed.
    pub most: Vec<f64>,
}

/// When [`Program::iterate`] stops.
#[derive(Clone, Copy)]
pub(super) enum Stop {
    /// At the tolerance, with the certificate (or earlier by the
    /// active-set crossover from the gap `crossover`, relative to V).
    Certify {
        /// The gap at which the crossover is first tried.
        crossover: Option<f64>,
    },
    /// At this gap (and dual residual) relative to V, the primal residual
    /// within the tolerance: the iterate itself, uncertified.
    Iterate {
        /// The relative gap.
        gap: f64,
    },
}

/// What [`Program::iterate`] ends with.
pub(super) enum Outcome {
    /// A certified answer.
    Certified(Answer),
    /// The iterate (profile, slacks, multipliers) of [`Stop::Iterate`].
    Iterate {
        /// b~ at every point.
        x: Vec<f64>,
        /// The rows' slacks.
        s: Vec<f64>,
        /// The rows' multipliers.
        lambda: Vec<f64>,
        /// Newton iterations.
        iterations: u32,
    },
}

/// One constraint's value and gradient in the two b~ of its segment (one
/// for a point row: its second entry is zero).
#[derive(Clone, Copy, Default)]
pub(super) struct Row {
    pub value: f64,
    pub grad: [f64; 2],
}

impl Program {
    /// The program of a path: the same rows as the conic program's.
    pub(super) fn new(
        der: &PathDerivatives,
        vehicle: &Vehicle,
        forces: &[SegmentForces<f64>],
        beta: f64,
        power_tangent: Option<&[f64]>,
    ) -> Program {
        let nseg = der.segments();
        let closed = der.closed;
        let npts = if closed { nseg } else { nseg + 1 };
        let mut rows: Vec<LinearRow<f64>> = Vec::new();
        let mut linear = Vec::new();
        let mut ellipse = Vec::with_capacity(nseg);
        let mut nlin = 0;
        for (j, f) in forces.iter().enumerate() {
            dynamics::linear_rows(vehicle, f, beta, power_tangent.map(|t| t[j]), &mut rows);
            nlin = rows.len();
            linear.extend(rows.iter().map(|r| [r.form.c0, r.form.c1, r.rhs]));
            let e = dynamics::ellipse_row(vehicle, f, beta);
            ellipse.push([
                e.long.c0,
                e.long.c1,
                e.lat.c0,
                e.lat.c1,
                e.normal.c0,
                e.normal.c1,
            ]);
        }
        let first_free = usize::from(!closed);
        let top = match vehicle.v_max {
            Some(vmax) => (first_free..npts)
                .map(|p| beta * dynamics::top_speed_coefficient(vmax, der.point_scale(p)))
                .collect(),
            None => Vec::new(),
        };
        let program = Program {
            closed,
            fixed_start: !closed,
            npts,
            nlin,
            linear,
            ellipse,
            top,
            row_points: Vec::new(),
        };
        program.with_row_points()
    }

    /// The program with its table of the points every row touches.
    fn with_row_points(mut self) -> Program {
        // Segment by segment: its rows touch its two ends; then one row per
        // free point.
        let mut table = Vec::with_capacity(self.nrows());
        for j in 0..self.nseg() {
            let (p0, p1) = self.ends(j);
            table.extend(std::iter::repeat_n([p0, p1], self.nlin + 1));
        }
        let ff = self.first_free();
        table.extend((0..self.top.len()).map(|k| [ff + k, ff + k]));
        self.row_points = table;
        self
    }

    /// The sub-program of the `nseg` segments from point `first` (round
    /// the loop on a closed lap): an open path whose first point is fixed
    /// only where it is this program's fixed start, with every free
    /// point's top speed, and both end points capped besides (b~ <=
    /// `caps`). Its top-speed rows are then one per free point even where
    /// this program has none (zero rows, never tight, inside).
    pub(super) fn window(&self, first: usize, nseg: usize, caps: [f64; 2]) -> Program {
        let nlin = self.nlin;
        let mut linear = Vec::with_capacity(nseg * nlin);
        let mut ellipse = Vec::with_capacity(nseg);
        for k in 0..nseg {
            let j = (first + k) % self.nseg();
            linear.extend_from_slice(&self.linear[j * nlin..(j + 1) * nlin]);
            ellipse.push(self.ellipse[j]);
        }
        let fixed_start = self.fixed_start && first == 0;
        let ff = self.first_free();
        let top = (usize::from(fixed_start)..=nseg)
            .map(|q| {
                let p = (first + q) % self.npts;
                let own = if p >= ff && !self.top.is_empty() {
                    self.top[p - ff]
                } else {
                    0.0
                };
                let cap = match q {
                    0 => caps[0],
                    q if q == nseg => caps[1],
                    _ => f64::INFINITY,
                };
                own.max(1.0 / cap)
            })
            .collect();
        Program {
            closed: false,
            fixed_start,
            npts: nseg + 1,
            nlin,
            linear,
            ellipse,
            top,
            row_points: Vec::new(),
        }
        .with_row_points()
    }

    /// Linear rows per segment.
    pub(super) fn linear_rows(&self) -> usize {
        self.nlin
    }

    /// Top-speed rows (one per free point, or none).
    pub(super) fn top_speed_rows(&self) -> usize {
        self.top.len()
    }

    pub(super) fn nseg(&self) -> usize {
        self.ellipse.len()
    }

    pub(super) fn first_free(&self) -> usize {
        usize::from(self.fixed_start)
    }

    /// Free variables.
    pub(super) fn nvar(&self) -> usize {
        self.npts - self.first_free()
    }

    /// Rows: per segment its linear rows and its ellipse, then the top speeds.
    pub(super) fn nrows(&self) -> usize {
        self.nseg() * (self.nlin + 1) + self.top.len()
    }

    /// The points (indices into x over all points) of segment j's two ends.
    pub(super) fn ends(&self, j: usize) -> (usize, usize) {
        // (j + 1) mod npts without the division (j < npts).
        let next = j + 1;
        (j, if next == self.npts { 0 } else { next })
    }

    /// Every row's value and gradient at x (over all points); with `lambda`,
    /// also adds lambda times the ellipses' Hessians to `hess` (per segment:
    /// (d00, d01, d11)).
    pub(super) fn rows(
        &self,
        x: &[f64],
        out: &mut [Row],
        mut hess: Option<(&[f64], &mut [[f64; 3]])>,
    ) {
        let per = self.nlin + 1;
        for j in 0..self.nseg() {
            let (p0, p1) = self.ends(j);
            let (x0, x1) = (x[p0], x[p1]);
            for (k, r) in self.linear[j * self.nlin..(j + 1) * self.nlin]
                .iter()
                .enumerate()
            {
                out[j * per + k] = Row {
                    value: r[0] * x0 + r[1] * x1 - r[2],
                    grad: [r[0], r[1]],
                };
            }
            out[j * per + self.nlin] = match hess.as_mut() {
                Some((lambda, h)) => {
                    let lambda_e = lambda[j * per + self.nlin];
                    let (row, curvature) = self.ellipse_at(j, x0, x1, lambda_e);
                    for (h, c) in h[j].iter_mut().zip(curvature) {
                        *h += c;
                    }
                    row
                }
                None => self.ellipse_row(j, x0, x1).0,
            };
        }
        let base = self.nseg() * per;
        let ff = self.first_free();
        for (i, &c) in self.top.iter().enumerate() {
            out[base + i] = Row {
                value: c * x[ff + i] - 1.0,
                grad: [c, 0.0],
            };
        }
    }

    /// Segment j's friction-ellipse row at (x0, x1), and `lambda` times
    /// its Hessian (d00, d01, d11).
    #[inline(always)]
    fn ellipse_at(&self, j: usize, x0: f64, x1: f64, lambda: f64) -> (Row, [f64; 3]) {
        let (row, [ql, qa, inv_t]) = self.ellipse_row(j, x0, x1);
        let e = &self.ellipse[j];
        // Hessian (2 / t) (wl wl' + wa wa'), w = du - (u / t) dt.
        let c = 2.0 * lambda * inv_t;
        let wl = [e[0] - ql * e[4], e[1] - ql * e[5]];
        let wa = [e[2] - qa * e[4], e[3] - qa * e[5]];
        let curvature = [
            c * (wl[0] * wl[0] + wa[0] * wa[0]),
            c * (wl[0] * wl[1] + wa[0] * wa[1]),
            c * (wl[1] * wl[1] + wa[1] * wa[1]),
        ];
        (row, curvature)
    }

    /// Segment j's friction-ellipse row at (x0, x1), and the (long / t,
    /// lat / t, 1 / t) it was made of.
    #[inline(always)]
    fn ellipse_row(&self, j: usize, x0: f64, x1: f64) -> (Row, [f64; 3]) {
        let e = &self.ellipse[j];
        let long = e[0] * x0 + e[1] * x1;
        let lat = e[2] * x0 + e[3] * x1;
        let t = 1.0 + e[4] * x0 + e[5] * x1;
        let inv_t = 1.0 / t;
        let (ql, qa) = (long * inv_t, lat * inv_t);
        let q = ql * ql + qa * qa;
        // d(|u|^2 / t - t) = 2 u / t du - (|u|^2 / t^2 + 1) dt.
        let dt = q + 1.0;
        let row = Row {
            value: (long * ql + lat * qa) - t,
            grad: [
                2.0 * (ql * e[0] + qa * e[2]) - dt * e[4],
                2.0 * (ql * e[1] + qa * e[3]) - dt * e[5],
            ],
        };
        (row, [ql, qa, inv_t])
    }

    /// The size of row i's terms at x, 1 + |grad| . |x| (the rows' right-hand
    /// sides are of order 1): primal residuals are relative to it, since
    /// the rows' coefficients grow with N (the acceleration's 1 / (2 d)).
    pub(super) fn row_scale(&self, i: usize, r: &Row, x: &[f64]) -> f64 {
        self.row_scale_of(i, r.grad, x)
    }

    /// [`Program::row_scale`] of row i with gradient `grad`.
    fn row_scale_of(&self, i: usize, grad: [f64; 2], x: &[f64]) -> f64 {
        let [p0, p1] = self.row_points[i];
        let second = if p1 != p0 {
            (grad[1] * x[p1]).abs()
        } else {
            0.0
        };
        1.0 + (grad[0] * x[p0]).abs() + second
    }

    /// The points row i touches (from the table).
    #[inline]
    pub(super) fn row_points(&self, i: usize) -> (usize, usize) {
        let [p0, p1] = self.row_points[i];
        (p0, p1)
    }

    /// V, its gradient (over all points) and its Hessian per segment.
    pub(super) fn objective(&self, x: &[f64], grad: &mut [f64], hess: &mut [[f64; 3]]) -> f64 {
        self.objective_with::<true>(x, grad, hess)
    }

    /// V and its gradient (over all points).
    fn value_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        self.objective_with::<false>(x, grad, &mut [])
    }

    /// V alone.
    fn value(&self, x: &[f64]) -> f64 {
        (0..self.nseg())
            .map(|j| {
                let (p0, p1) = self.ends(j);
                1.0 / (x[p0].sqrt() + x[p1].sqrt())
            })
            .sum()
    }

    /// V, its gradient and (with `HESS`) its Hessian per segment.
    fn objective_with<const HESS: bool>(
        &self,
        x: &[f64],
        grad: &mut [f64],
        hess: &mut [[f64; 3]],
    ) -> f64 {
        grad.iter_mut().for_each(|g| *g = 0.0);
        let mut v = 0.0;
        let ff = self.first_free();
        #[allow(clippy::needless_range_loop)] // hess is empty without HESS
        for j in 0..self.nseg() {
            let (p0, p1) = self.ends(j);
            let (r0, r1) = (x[p0].sqrt(), x[p1].sqrt());
            let sum = r0 + r1;
            let h = 1.0 / sum;
            v += h;
            let h2 = h * h;
            // d/dx of 1 / (r0 + r1) = -h^2 / (2 r).
            if p0 >= ff {
                grad[p0] -= 0.5 * h2 / r0;
            }
            grad[p1] -= 0.5 * h2 / r1;
            if HESS {
                let h3 = h2 * h;
                let mut hj = [0.0; 3];
                if p0 >= ff {
                    hj[0] = 0.5 * h3 / x[p0] + 0.25 * h2 / (x[p0] * r0);
                    hj[1] = 0.5 * h3 / (r0 * r1);
                }
                hj[2] = 0.5 * h3 / x[p1] + 0.25 * h2 / (x[p1] * r1);
                hess[j] = hj;
            }
        }
        v
    }

    /// The most b~ that segment j's rows allow at its two ends (b~_j,
    /// b~_{j+1}) without a longitudinal force, where the lateral force can
    /// take the whole ellipse: on the ray b~_{j+1} = r b~_j on which the
    /// ellipse's longitudinal form is zero, at most `cap` at either end.
    /// (b~ is the square of the speed per unit of the path's parameter, so
    /// that a steady b~, b~_j = b~_{j+1}, is no steady speed where the
    /// parameter's speed changes along the segment: its longitudinal term
    /// took a share of the ellipse, and the sweep capped points up to 40 %
    /// below the optimum, ETHZ at N = 10 000.) Where the form is zero on no
    /// ray into the positive quadrant, the steady diagonal. The rows hold
    /// on the whole ray up to the point, since they hold at 0 (no force)
    /// and are convex.
    fn coasting_most(&self, j: usize, cap: f64) -> (f64, f64) {
        let e = &self.ellipse[j];
        let r = if e[1] > 0.0 && e[0] < 0.0 {
            -e[0] / e[1]
        } else {
            1.0
        };
        let mut m = cap.min(cap / r);
        for row in &self.linear[j * self.nlin..(j + 1) * self.nlin] {
            let c = row[0] + r * row[1];
            if c > 0.0 {
                m = m.min(row[2] / c);
            }
        }
        let (ul, ua) = (e[0] + r * e[1], e[2] + r * e[3]);
        let u = (ul * ul + ua * ua).sqrt();
        let n = e[4] + r * e[5];
        if u > n {
            m = m.min(1.0 / (u - n));
        }
        (m, r * m)
    }

    /// The most b~ that segment j's rows allow at a steady b~ (b~_j =
    /// b~_{j+1}), at most `cap`: the rows hold on the whole diagonal up to
    /// it, since they hold at 0 (no force) and are convex.
    fn steady_most(&self, j: usize, cap: f64) -> f64 {
        let mut m = cap;
        for r in &self.linear[j * self.nlin..(j + 1) * self.nlin] {
            let c = r[0] + r[1];
            if c > 0.0 {
                m = m.min(r[2] / c);
            }
        }
        let e = &self.ellipse[j];
        let (ul, ua) = (e[0] + e[1], e[2] + e[3]);
        let u = (ul * ul + ua * ua).sqrt();
        let n = e[4] + e[5];
        if u > n {
            m = m.min(1.0 / (u - n));
        }
        m
    }

    /// The most b~ at one end of segment j that its rows allow with `other`
    /// at the other end (`forward`: the end j + 1 given b~_j), at most `cap`.
    fn most_at_end(&self, j: usize, other: f64, forward: bool, cap: f64) -> f64 {
        // (k_other, k_free) of a form c0 b_j + c1 b_{j+1}.
        let split = |c0: f64, c1: f64| if forward { (c0, c1) } else { (c1, c0) };
        let mut m = cap;
        for r in &self.linear[j * self.nlin..(j + 1) * self.nlin] {
            let (ko, kf) = split(r[0], r[1]);
            if kf > 0.0 {
                m = m.min((r[2] - ko * other) / kf);
            }
        }
        // |(l0 + l1 y, a0 + a1 y)|^2 <= (t0 + n1 y)^2: A y^2 + B y + C <= 0.
        let e = &self.ellipse[j];
        let (lo, lf) = split(e[0], e[1]);
        let (ao, af) = split(e[2], e[3]);
        let (no, nf) = split(e[4], e[5]);
        let (l, a, t) = (lo * other, ao * other, 1.0 + no * other);
        let qa = lf * lf + af * af - nf * nf;
        let qb = 2.0 * (lf * l + af * a - nf * t);
        let qc = l * l + a * a - t * t;
        if qa > 0.0 {
            let disc = qb * qb - 4.0 * qa * qc;
            if disc < 0.0 {
                return 0.0;
            }
            let q = -0.5 * (qb + qb.signum() * disc.sqrt());
            let root = if q != 0.0 { (q / qa).max(qc / q) } else { 0.0 };
            m = m.min(root);
        }
        m.max(0.0)
    }

    /// A starting point near the optimum: the forward-backward sweep on the
    /// program's own rows. Every point is capped by the coasting speed of
    /// the segments either side ([`Program::coasting_most`]) and its top
    /// speed; a forward pass takes the most each segment allows from the
    /// point before, a backward pass the most it allows before the point
    /// after (a closed lap: both passes twice round from the most tightly
    /// capped point).
    #[inline(never)]
    pub(super) fn sweep(&self) -> Vec<f64> {
        self.sweep_capped(true).x
    }

    /// The sweep's profile and every point's caps, every point capped at
    /// its segments' coasting speed ([`Program::coasting_most`]: the warm
    /// start's) or, `coasting` false, at their steady b~ (the cold start's:
    /// the one its iterations were tuned on; from the coasting sweep the
    /// cold start jams on ETHZ's standing start at N = 80 000, from this one
    /// it does not).
    pub(super) fn sweep_capped(&self, coasting: bool) -> Sweep {
        let cap = 1e6;
        let n = self.npts;
        let ff = self.first_free();
        let mut most = vec![cap; n];
        for j in 0..self.nseg() {
            let (m0, m1) = if coasting {
                self.coasting_most(j, cap)
            } else {
                let m = self.steady_most(j, cap);
                (m, m)
            };
            let (p0, p1) = self.ends(j);
            most[p0] = most[p0].min(m0);
            most[p1] = most[p1].min(m1);
        }
        let segment_caps = most.clone();
        for (i, &c) in self.top.iter().enumerate() {
            most[ff + i] = most[ff + i].min(1.0 / c);
        }
        let mut x = most.clone();
        self.passes(&mut x, &most, None);
        Sweep {
            x,
            segment_caps,
            most,
        }
    }

    /// The sweep's forward and backward passes over `x` (which starts at
    /// the caps `most`), leaving the `pinned` points as they are.
    pub(super) fn passes(&self, x: &mut [f64], most: &[f64], pinned: Option<&[bool]>) {
        let n = self.npts;
        let nseg = self.nseg();
        let free = |p: usize| pinned.is_none_or(|pin| !pin[p]);
        if !self.closed {
            x[0] = 0.0;
            for j in 0..nseg {
                if free(j + 1) {
                    x[j + 1] = self.most_at_end(j, x[j], true, most[j + 1]);
                }
            }
            for j in (1..nseg).rev() {
                if free(j) {
                    x[j] = x[j].min(self.most_at_end(j, x[j + 1], false, most[j]));
                }
            }
        } else {
            let first = (0..n)
                .min_by(|&a, &b| most[a].total_cmp(&most[b]))
                .unwrap_or(0);
            // The second time round a pass stops at the first point it
            // leaves as it was: from there on it would compute what the
            // first time round did.
            for k in 0..2 * n {
                let j = (first + k) % n;
                let p1 = (j + 1) % n;
                let old = x[p1];
                if free(p1) {
                    x[p1] = old.min(self.most_at_end(j, x[j], true, most[p1]));
                }
                if k >= n && x[p1] == old {
                    break;
                }
            }
            for k in 0..2 * n {
                let j = (first + 2 * n - 1 - k) % n;
                let old = x[j];
                if free(j) {
                    x[j] = old.min(self.most_at_end(j, x[(j + 1) % n], false, most[j]));
                }
                if k >= n && x[j] == old {
                    break;
                }
            }
        }
    }

    /// Solves to relative accuracy `tolerance`, at most `max_iter` Newton
    /// iterations; `None` where it does not converge or the certificate
    /// fails.
    ///
    /// With `crossover` = Some(c), once the complementarity gap is within
    /// c of V the iterate is handed to the active-set Newton finish of
    /// [`super::active_set::finish`]; where that gives no certificate the
    /// iterations go on, and it is tried again at a gap 100 times smaller.
    pub(super) fn solve(
        &self,
        tolerance: f64,
        max_iter: u32,
        crossover: Option<f64>,
    ) -> Option<Answer> {
        let sweep = self.sweep();
        let stop = Stop::Certify { crossover };
        if let Some((x, mu)) = self.warm_start(&sweep) {
            if let Some(Outcome::Certified(answer)) =
                self.iterate_warm(x, mu, tolerance, WARM_MAX_ITER.min(max_iter), stop)
            {
                return Some(answer);
            }
        }
        // No warm start (a sweep with a point at 0) or none that
        // certified.
        WARM_MISSES.fetch_add(1, Ordering::Relaxed);
        let cold = self.sweep_capped(false).x;
        match self.iterate(cold, tolerance, max_iter, stop)? {
            Outcome::Certified(answer) => Some(answer),
            Outcome::Iterate { .. } => None,
        }
    }

    /// The cold start: the profile `x` (the sweep's) backed off into the
    /// interior, slacks of at least 1 and lambda = mu / s with the mu
    /// closest to stationarity (least squares), but a complementarity gap
    /// of at least START_GAP V: about as few iterations as any start of
    /// this kind tried (slacks of 1e-3 to 1, mu 0.1 to 10 times that), on
    /// ETHZ and Monza; [`Program::warm_start`] is tried first.
    fn cold_start(&self, x: &mut [f64]) -> SlacksAndMultipliers {
        let n = self.npts;
        let m = self.nrows();
        let nseg = self.nseg();
        let ff = self.first_free();
        for v in x.iter_mut().skip(ff) {
            *v = (*v * 0.99).max(1e-12);
        }
        let mut rows = vec![Row::default(); m];
        self.rows(x, &mut rows, None);
        let s: Vec<f64> = rows.iter().map(|r| (-r.value).max(1.0)).collect();
        let lambda = {
            let mut grad_v = vec![0.0; n];
            let mut hess = vec![[0.0; 3]; nseg];
            let v0 = self.objective(x, &mut grad_v, &mut hess);
            let mut jt = vec![0.0; n];
            for (i, r) in rows.iter().enumerate() {
                let (p0, p1) = self.row_points(i);
                jt[p0] += r.grad[0] / s[i];
                if p1 != p0 {
                    jt[p1] += r.grad[1] / s[i];
                }
            }
            let num: f64 = grad_v[ff..].iter().zip(&jt[ff..]).map(|(g, j)| g * j).sum();
            let den: f64 = jt[ff..].iter().map(|j| j * j).sum();
            let mu = (-num / den).max(START_GAP * v0 / m as f64);
            s.iter().map(|s| mu / s).collect::<Vec<f64>>()
        };
        (s, lambda)
    }

    /// The warm start from the sweep's profile (module docs): the profile
    /// backed off by [`warm_back_off`], every row's slack s its value's
    /// there (taken by the first evaluation) and its multiplier mu / s,
    /// mu the gap [`warm_gap`] of V at the sweep per row: a point on the
    /// central path's complementarity, whatever its stationarity. `None`
    /// where the sweep has no positive profile.
    ///
    /// Until the ninth session the multipliers of the rows the sweep holds
    /// tight came from least squares (grad V + J_A' lambda = 0, the normal
    /// equations tridiagonal), a tight top speed's from what its point
    /// left, each at least mu / s; over the 84 solves of [`warm_back_off`]
    /// none came out above mu / s but a top speed's on one (its lap time
    /// the same to 1e-12, the iterations the same in all 84), so they went,
    /// and with them a pass over the rows at the sweep and the normal
    /// equations (6 M of the headline solve's 91 M instructions).
    fn warm_start(&self, sweep: &[f64]) -> Option<(Vec<f64>, f64)> {
        let n = self.npts;
        let ff = self.first_free();
        if self.nseg() < 3 || sweep[ff..].iter().any(|&b| !(b > 0.0 && b.is_finite())) {
            return None;
        }
        // V at the sweep, not at x: they differ by the back-off (1e-3 at
        // most).
        let mu = warm_gap(n) * self.value(sweep) / self.nrows() as f64;
        let back_off = warm_back_off(n);
        let mut x = sweep.to_vec();
        for v in x.iter_mut().skip(ff) {
            *v *= 1.0 - back_off;
        }
        Some((x, mu))
    }

    /// The interior-point iterations from the profile `x` (its fixed
    /// points as they are, the free ones backed off into the interior),
    /// until `stop` says.
    pub(super) fn iterate(
        &self,
        mut x: Vec<f64>,
        tolerance: f64,
        max_iter: u32,
        stop: Stop,
    ) -> Option<Outcome> {
        if self.nvar() < 3 {
            return None;
        }
        let start = self.cold_start(&mut x);
        self.run(x, start, None, tolerance, max_iter, stop)
    }

    /// [`Program::iterate`] from the warm start of [`Program::warm_start`]:
    /// x as it is, the rows' slacks their values' there and their
    /// multipliers mu / s.
    pub(super) fn iterate_warm(
        &self,
        x: Vec<f64>,
        mu: f64,
        tolerance: f64,
        max_iter: u32,
        stop: Stop,
    ) -> Option<Outcome> {
        // (Placeholders: the first evaluation sets both.)
        let m = self.nrows();
        let start = (vec![f64::NAN; m], vec![0.0; m]);
        self.run(x, start, Some(mu), tolerance, max_iter, stop)
    }

    /// The iterations from x, the rows' slacks and multipliers `start`;
    /// with `first_mu`, the slacks are the rows' values at x (the first
    /// evaluation's) and the multipliers first_mu / s.
    fn run(
        &self,
        mut x: Vec<f64>,
        (s, lambda): SlacksAndMultipliers,
        first_mu: Option<f64>,
        tolerance: f64,
        max_iter: u32,
        stop: Stop,
    ) -> Option<Outcome> {
        let n = self.npts;
        let m = self.nrows();
        let ff = self.first_free();
        let nvar = self.nvar();
        if nvar < 3 {
            return None;
        }
        let mut state: Vec<RowState> = s
            .iter()
            .zip(&lambda)
            .map(|(&s, &lambda)| RowState {
                s,
                lambda,
                ..RowState::default()
            })
            .collect();
        drop((s, lambda));
        let mut work = PointWork::new(n);
        let mut system = Tridiagonal::new(nvar, self.closed);
        let mut crossover_gap = match stop {
            Stop::Certify { crossover } => crossover,
            Stop::Iterate { .. } => None,
        };
        let mut alpha = 0.0;
        let mut stalled = 0;
        for iter in 0..max_iter {
            let (v, gap) = match first_mu {
                Some(mu) if iter == 0 => {
                    self.evaluate::<true>(&mut x, mu, &mut state, &mut work, &mut system)
                }
                _ => self.evaluate::<false>(&mut x, alpha, &mut state, &mut work, &mut system),
            };
            if let Stop::Iterate { gap: target } = stop {
                let gscale = work.grad_v[ff..].iter().fold(0.0f64, |a, g| a.max(g.abs()));
                let rd_max = work.rd[ff..].iter().fold(0.0f64, |a, g| a.max(g.abs()));
                if gap <= target * v
                    && self.primal_residual(&x, &state) <= tolerance
                    && rd_max <= target * gscale
                {
                    let (s, lambda) = slacks_and_multipliers(&state);
                    return Some(Outcome::Iterate {
                        x,
                        s,
                        lambda,
                        iterations: iter,
                    });
                }
            } else if gap <= tolerance * v
                && self.primal_residual(&x, &state) <= tolerance
                && self.stationarity(&x, &work.rd, v) <= 10.0 * tolerance
            {
                // The rows, V and rd were evaluated at x itself.
                return self
                    .certified(x, &state, &work.rd, v, tolerance, iter)
                    .map(Outcome::Certified);
            }
            if !(v.is_finite() && gap.is_finite()) {
                return None;
            }
            // Short steps with the gap already within the tolerance but no
            // certificate are a jam: the primal and dual residuals no
            // longer fall (ETHZ's flying lap at N = 60 000 from iteration
            // 22: the Newton matrix's entries at 1e18 of its right-hand
            // side, steps of 1e-3 to 1e-10 until the limit), and the
            // caller's fallback is cheaper than the iterations left.
            // (Not where the crossover is on: its tries at smaller gaps are
            // what such an end-game is for.)
            if iter > 0 && gap <= tolerance * v && alpha < JAM_STEP {
                stalled += 1;
                if stalled >= JAM_ITERATIONS && matches!(stop, Stop::Certify { crossover: None }) {
                    return None;
                }
            } else {
                stalled = 0;
            }
            if let Some(c) = crossover_gap {
                if gap <= c * v {
                    let (s, lambda) = slacks_and_multipliers(&state);
                    let iterate = (&x[..], &s[..], &lambda[..]);
                    let finished =
                        active_set::finish(self, iterate, tolerance, CROSSOVER_STEPS, iter);
                    if finished.is_some() {
                        return finished.map(Outcome::Certified);
                    }
                    crossover_gap = Some(0.01 * c);
                }
            }
            if !system.factor() {
                return None;
            }
            // Predictor (affine scaling), then Mehrotra's corrector with
            // sigma = (gap_aff / gap)^3 from the predictor's step.
            let (a_aff, [d1, d2]) = self.direction::<true>(&x, &mut state, &mut work, &system, 0.0);
            let gap_aff = gap + a_aff * d1 + a_aff * a_aff * d2;
            let sigma = (gap_aff / gap).clamp(0.0, 1.0).powi(3);
            let mu = gap / m as f64;
            let (a, _) = self.direction::<false>(&x, &mut state, &mut work, &system, sigma * mu);
            // The step itself is taken by the next evaluation.
            // The fraction to the boundary, 1 - gap / V but at most
            // STEP_FRACTION short of it (J. Nocedal and S. J. Wright, 2006,
            // eq. 19.9, tau = max(tau_min, 1 - mu)): at 0.99 throughout,
            // every residual fell by at most 100 a step (the headline
            // solve's stationarity 1.9e4 -> 9e-8 in six steps), one step
            // fewer in many solves (module docs).
            let tau = (1.0 - gap / v).max(STEP_FRACTION);
            alpha = (tau * a).min(1.0);
        }
        None
    }

    /// One iteration's quantities in one pass over the segments, after the
    /// step `alpha` along the last direction (x by `work.dx`, the rows' s
    /// and lambda by their ds and dlambda): V, its gradient, the dual
    /// residual rd = grad V + J' lambda and the predictor's Newton
    /// right-hand side -rd - J' (D rp - lambda) into `work` (D = lambda /
    /// s); every row's gradient, primal residual rp = g + s, 1 / s, D into
    /// `state`; the Newton matrix, the Hessian of the Lagrangian plus J' D
    /// J, into `system`. Returns V and the complementarity gap s' lambda.
    /// A point's sums are carried from the segment ending there to the one
    /// starting there and written once (point 0's at the end).
    fn evaluate<const FIRST: bool>(
        &self,
        x: &mut [f64],
        alpha_or_mu: f64,
        state: &mut [RowState],
        work: &mut PointWork,
        system: &mut Tridiagonal,
    ) -> (f64, f64) {
        let n = self.npts;
        let ff = self.first_free();
        let per = self.nlin + 1;
        // The step (none on the first evaluation), or the start's gap.
        let (alpha, mu) = if FIRST {
            (0.0, alpha_or_mu)
        } else {
            (alpha_or_mu, 0.0)
        };
        let PointWork {
            grad_v,
            rd,
            rhs,
            dx,
            ..
        } = work;
        // A point after the step: b~, sqrt(b~) and its inverse (0 at a
        // fixed start, where V's terms in it vanish).
        let mut at = |p: usize| {
            if p < ff {
                return (x[p], 0.0, 0.0);
            }
            x[p] += alpha * dx[p];
            let r = x[p].sqrt();
            (x[p], r, 1.0 / r)
        };
        let (mut v, mut gap) = (0.0, 0.0);
        // A row's share of rd, the right-hand side, the Newton matrix and
        // the gap.
        let mut take = |r: &mut RowState, row: Row, sums: &mut [f64; 7]| {
            if FIRST {
                r.s = (-row.value).max(f64::MIN_POSITIVE);
                r.lambda = mu / r.s;
            } else {
                r.s += alpha * r.ds;
                r.lambda += alpha * r.dl;
            }
            let [g0, g1] = row.grad;
            r.value = row.value;
            r.g = row.grad;
            r.rp = row.value + r.s;
            r.inv_s = 1.0 / r.s;
            r.w = r.lambda * r.inv_s;
            let y = r.w * r.rp - r.lambda;
            sums[0] += r.w * g0 * g0;
            sums[1] += r.w * g0 * g1;
            sums[2] += r.w * g1 * g1;
            sums[3] += r.lambda * g0;
            sums[4] += r.lambda * g1;
            sums[5] += y * g0;
            sums[6] += y * g1;
            gap += r.s * r.lambda;
        };
        // Point j's grad V, rd, right-hand side and diagonal, once whole.
        let mut write = |diag: &mut [f64], p: usize, sums: [f64; 4]| {
            grad_v[p] = sums[0];
            rd[p] = sums[1];
            rhs[p] = sums[2];
            if p >= ff {
                diag[p - ff] = sums[3];
            }
        };
        let (segments, points) = state.split_at_mut(self.nseg() * per);
        let first = at(0);
        let mut here = first;
        let (mut head, mut carry) = ([0.0; 4], [0.0; 4]);
        for (j, (chunk, linear)) in segments
            .chunks_exact_mut(per)
            .zip(self.linear.chunks_exact(self.nlin))
            .enumerate()
        {
            let closing = j + 1 == n;
            let next = if closing { first } else { at(j + 1) };
            let ((x0, r0, i0), (x1, r1, i1)) = (here, next);
            // V's term 1 / (r0 + r1): d/dx = -h^2 / (2 r).
            let h = 1.0 / (r0 + r1);
            v += h;
            let (h2, half) = (h * h, 0.5 * h);
            let (gv0, gv1) = (-0.5 * h2 * i0, -0.5 * h2 * i1);
            // Newton block (h00, h01, h11), J' lambda, J' (D rp - lambda).
            let mut sums = [
                i0 * i0 * h2 * (half + 0.25 * i0),
                half * h2 * i0 * i1,
                i1 * i1 * h2 * (half + 0.25 * i1),
                0.0,
                0.0,
                0.0,
                0.0,
            ];
            let (ellipse, lin_rows) = chunk.split_last_mut().expect("a segment has its ellipse");
            for (r, c) in lin_rows.iter_mut().zip(linear) {
                let row = Row {
                    value: c[0] * x0 + c[1] * x1 - c[2],
                    grad: [c[0], c[1]],
                };
                take(r, row, &mut sums);
            }
            let (row, curvature) = if FIRST {
                // The multiplier comes with the slack at x (the curvature
                // is linear in it).
                let (row, unit) = self.ellipse_at(j, x0, x1, 1.0);
                let lambda_e = mu / (-row.value).max(f64::MIN_POSITIVE);
                (row, unit.map(|c| lambda_e * c))
            } else {
                let lambda_e = ellipse.lambda + alpha * ellipse.dl;
                self.ellipse_at(j, x0, x1, lambda_e)
            };
            for (b, c) in sums.iter_mut().zip(curvature) {
                *b += c;
            }
            take(ellipse, row, &mut sums);
            let (rd0, rd1) = (gv0 + sums[3], gv1 + sums[4]);
            let own = [gv0, rd0, -rd0 - sums[5], sums[0]];
            let point: [f64; 4] = std::array::from_fn(|k| carry[k] + own[k]);
            if j == 0 {
                head = point;
            } else {
                write(&mut system.diag, j, point);
            }
            carry = [gv1, rd1, -rd1 - sums[6], sums[2]];
            if j >= ff {
                if closing {
                    system.corner = sums[1];
                } else {
                    system.off[j - ff] = sums[1];
                }
            }
            here = next;
        }
        if self.closed {
            let point = std::array::from_fn(|k| head[k] + carry[k]);
            write(&mut system.diag, 0, point);
        } else {
            write(&mut system.diag, 0, head);
            write(&mut system.diag, n - 1, carry);
        }
        for ((r, &c), p) in points.iter_mut().zip(&self.top).zip(ff..) {
            let row = Row {
                value: c * x[p] - 1.0,
                grad: [c, 0.0],
            };
            let mut sums = [0.0; 7];
            take(r, row, &mut sums);
            rd[p] += sums[3];
            rhs[p] -= sums[3] + sums[5];
            system.diag[p - ff] += sums[0];
        }
        (v, gap)
    }

    /// The largest primal residual |g + s| of the iterate in `state`,
    /// relative to its row's scale ([`Program::row_scale`]).
    fn primal_residual(&self, x: &[f64], state: &[RowState]) -> f64 {
        state
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let [p0, p1] = self.row_points[i];
                let second = if p1 != p0 {
                    (r.g[1] * x[p1]).abs()
                } else {
                    0.0
                };
                r.rp.abs() / (1.0 + (r.g[0] * x[p0]).abs() + second)
            })
            .fold(0.0, f64::max)
    }

    /// A Newton direction from [`Program::evaluate`]'s quantities: the
    /// predictor's (`PREDICTOR`), or the corrector's with the
    /// complementarity target s o lambda + ds_aff o dl_aff - `shift` from
    /// the predictor's direction still in `state`. (H + J' D J) dx = -rd -
    /// J' (D rp - rc / s) with D = lambda / s; then ds = -(J dx + rp) (the
    /// linearised g + s = 0) and dlambda = D (J dx + rp) - rc / s.
    /// Returns the largest step in (0, 1 / STEP_FRACTION] that keeps x, s
    /// and lambda positive, and for the predictor (sum s dl + lambda ds,
    /// sum ds dl): the gap after a step a is gap + a (first) + a^2 (second).
    fn direction<const PREDICTOR: bool>(
        &self,
        x: &[f64],
        state: &mut [RowState],
        work: &mut PointWork,
        system: &Tridiagonal,
        shift: f64,
    ) -> (f64, [f64; 2]) {
        let ff = self.first_free();
        let n = self.npts;
        let per = self.nlin + 1;
        let (segments, points) = state.split_at_mut(self.nseg() * per);
        if PREDICTOR {
            system.solve(&work.rhs[ff..], &mut work.dx[ff..]);
        } else {
            // The right-hand side -rd - J' (D rp - lambda - c), c the
            // corrector's change: rhs + J' c, point by point (segment j's
            // rows give their first entries to point j, their second to
            // the next).
            let (rhs, shifted) = (&work.rhs, &mut work.shifted);
            let (mut head, mut carry) = (0.0, 0.0);
            for (j, chunk) in segments.chunks_exact_mut(per).enumerate() {
                let (mut a0, mut a1) = (0.0, 0.0);
                for r in chunk {
                    r.c = (r.ds * r.dl - shift) * r.inv_s;
                    a0 += r.g[0] * r.c;
                    a1 += r.g[1] * r.c;
                }
                if j == 0 {
                    head = a0;
                } else {
                    shifted[j] = rhs[j] + carry + a0;
                }
                carry = a1;
            }
            if self.closed {
                shifted[0] = rhs[0] + head + carry;
            } else {
                shifted[0] = rhs[0] + head;
                shifted[n - 1] = rhs[n - 1] + carry;
            }
            for (r, p) in points.iter_mut().zip(ff..) {
                r.c = (r.ds * r.dl - shift) * r.inv_s;
                shifted[p] += r.g[0] * r.c;
            }
            system.solve(&work.shifted[ff..], &mut work.dx[ff..]);
        }
        let mut a: f64 = 1.0 / STEP_FRACTION;
        for (x, dx) in x[ff..].iter().zip(&work.dx[ff..]) {
            if x + a * dx < 0.0 {
                a = -x / dx;
            }
        }
        let (mut first, mut second) = (0.0, 0.0);
        // ds and dlambda of a row from its J dx.
        let mut step = |r: &mut RowState, jdx: f64| {
            r.ds = -(jdx + r.rp);
            r.dl = -r.w * r.ds - r.lambda;
            if PREDICTOR {
                first += r.s * r.dl + r.lambda * r.ds;
                second += r.ds * r.dl;
            } else {
                r.dl -= r.c;
            }
            if r.s + a * r.ds < 0.0 {
                a = -r.s / r.ds;
            }
            if r.lambda + a * r.dl < 0.0 {
                a = -r.lambda / r.dl;
            }
        };
        let dx = &work.dx;
        for (j, chunk) in segments.chunks_exact_mut(per).enumerate() {
            let p1 = if j + 1 == n { 0 } else { j + 1 };
            let (d0, d1) = (dx[j], dx[p1]);
            for r in chunk {
                step(r, r.g[0] * d0 + r.g[1] * d1);
            }
        }
        for (r, p) in points.iter_mut().zip(ff..) {
            step(r, r.g[0] * dx[p]);
        }
        (a, [first, second])
    }

    /// The stationarity residual rd = grad V + J' lambda at x, as the
    /// first-order change of V it allows, relative: sum_p |rd_p| x_p / V.
    /// For a feasible x and lambda >= 0, V(x) - V* <= gap + rd . (x - x*)
    /// (the Lagrangian is convex in x), so with x* within a factor of two
    /// of x at every point this bounds the dual residual's share of the
    /// lap time's error. Unlike max |rd| / max |grad V|, it does not ask
    /// for digits that the sum of the rows' terms (lambda times
    /// coefficients that grow with N, cancelling to grad V) does not carry:
    /// on the descent's flying laps at N = 2000-2700 that measure stalls at
    /// 1e-9 to 1e-7 while the gap falls to 1e-18.
    pub(super) fn stationarity(&self, x: &[f64], rd: &[f64], v: f64) -> f64 {
        let ff = self.first_free();
        rd[ff..]
            .iter()
            .zip(&x[ff..])
            .map(|(r, x)| r.abs() * x.abs())
            .sum::<f64>()
            / v
    }

    /// The KKT certificate at x itself: every row within `tolerance` of
    /// feasible, the stationarity residual ([`Program::stationarity`]) and
    /// the complementarity gap (lambda' max(-g, 0)) within 10 `tolerance`
    /// relative (together a bound on V's excess over the optimum); then the
    /// duals in the conic layout.
    pub(super) fn certify(
        &self,
        x: &[f64],
        lambda: &[f64],
        tolerance: f64,
        iter: u32,
    ) -> Option<Answer> {
        let n = self.npts;
        let m = self.nrows();
        let mut rows = vec![Row::default(); m];
        let mut grad_v = vec![0.0; n];
        let v = self.value_and_gradient(x, &mut grad_v);
        self.rows(x, &mut rows, None);
        let mut rd = grad_v;
        for (i, r) in rows.iter().enumerate() {
            let (p0, p1) = self.row_points(i);
            rd[p0] += lambda[i] * r.grad[0];
            if p1 != p0 {
                rd[p1] += lambda[i] * r.grad[1];
            }
        }
        let state: Vec<RowState> = rows
            .iter()
            .zip(lambda)
            .map(|(r, &lambda)| RowState {
                value: r.value,
                g: r.grad,
                lambda,
                ..RowState::default()
            })
            .collect();
        self.certified(x.to_vec(), &state, &rd, v, tolerance, iter)
    }

    /// [`Program::certify`] from every row's value, gradient and
    /// multiplier at x (in `state`), the dual residual rd = grad V + J'
    /// lambda and V there.
    fn certified(
        &self,
        x: Vec<f64>,
        state: &[RowState],
        rd: &[f64],
        v: f64,
        tolerance: f64,
        iter: u32,
    ) -> Option<Answer> {
        let ff = self.first_free();
        let mut gap = 0.0;
        for (i, r) in state.iter().enumerate() {
            let scale = self.row_scale_of(i, r.g, &x);
            if r.value > tolerance * scale || r.lambda < 0.0 {
                return None;
            }
            gap += r.lambda * (-r.value).max(0.0);
        }
        let stationarity = self.stationarity(&x, rd, v);
        if !(gap <= 10.0 * tolerance * v && stationarity <= 10.0 * tolerance) {
            return None;
        }
        // (b > 0 and finite: NaN fails both comparisons.)
        if !x[ff..].iter().all(|&b| b > 0.0 && b <= f64::MAX) {
            return None;
        }
        // The conic layout: linear rows of every segment, top speeds, then
        // three ellipse rows per segment; the auxiliary cones after them.
        let nseg = self.nseg();
        let nlin = self.nlin;
        let per = nlin + 1;
        let ntop = self.top.len();
        let nb = self.nvar();
        let mut z = vec![0.0; nlin * nseg + ntop + 3 * nseg + 3 * nb + 3 * nseg];
        for j in 0..nseg {
            for k in 0..nlin {
                z[nlin * j + k] = state[j * per + k].lambda;
            }
        }
        for k in 0..ntop {
            z[nlin * nseg + k] = state[nseg * per + k].lambda;
        }
        let base = nlin * nseg + ntop;
        for j in 0..nseg {
            let (p0, p1) = self.ends(j);
            let e = &self.ellipse[j];
            let t = 1.0 + e[4] * x[p0] + e[5] * x[p1];
            let ql = (e[0] * x[p0] + e[1] * x[p1]) / t;
            let qa = (e[2] * x[p0] + e[3] * x[p1]) / t;
            let l = state[j * per + nlin].lambda;
            z[base + 3 * j] = l * (ql * ql + qa * qa + 1.0);
            z[base + 3 * j + 1] = -2.0 * l * ql;
            z[base + 3 * j + 2] = -2.0 * l * qa;
        }
        Some(Answer {
            x,
            z,
            iterations: iter,
        })
    }
}

/// A row's quantities during the iterations.
#[derive(Clone, Copy, Default)]
struct RowState {
    /// The slack.
    s: f64,
    /// The multiplier.
    lambda: f64,
    /// The row's value at the iterate.
    value: f64,
    /// The gradient in the row's two points (the second 0 for a point's row).
    g: [f64; 2],
    /// The primal residual g + s.
    rp: f64,
    /// 1 / s.
    inv_s: f64,
    /// lambda / s.
    w: f64,
    /// The corrector's change of the Newton right-hand side's term D rp -
    /// lambda: (ds_aff dl_aff - sigma mu) / s.
    c: f64,
    /// The last direction's ds.
    ds: f64,
    /// The last direction's dlambda.
    dl: f64,
}

/// The rows' slacks and multipliers, as vectors.
fn slacks_and_multipliers(state: &[RowState]) -> (Vec<f64>, Vec<f64>) {
    state.iter().map(|r| (r.s, r.lambda)).unzip()
}

/// The iterations' quantities of every point.
struct PointWork {
    /// grad V.
    grad_v: Vec<f64>,
    /// The dual residual grad V + J' lambda.
    rd: Vec<f64>,
    /// The Newton right-hand side.
    rhs: Vec<f64>,
    /// The Newton step in b~.
    dx: Vec<f64>,
    /// The corrector's right-hand side.
    shifted: Vec<f64>,
}

impl PointWork {
    fn new(n: usize) -> PointWork {
        PointWork {
            grad_v: vec![0.0; n],
            rd: vec![0.0; n],
            rhs: vec![0.0; n],
            dx: vec![0.0; n],
            shifted: vec![0.0; n],
        }
    }
}

/// A symmetric positive definite tridiagonal matrix, with a corner entry
/// (0, n-1) on a closed lap, and its LDL' factors (the inverse pivots and
/// the multipliers in place): the elimination in order of a closed lap's
/// matrix fills the last column only.
struct Tridiagonal {
    /// Diagonal, then the inverse pivots.
    diag: Vec<f64>,
    /// (i, i+1) for i < n - 1, then the multipliers (on a closed lap for
    /// i < n - 2: the band's last entry moves to `last`).
    off: Vec<f64>,
    /// The corner (0, n-1) of a closed lap.
    corner: f64,
    /// A closed lap's last column (i, n-1) for i < n - 1 (the corner at 0,
    /// the band at n - 2, and the fill), then its multipliers; empty on an
    /// open path.
    last: Vec<f64>,
}

impl Tridiagonal {
    fn new(n: usize, closed: bool) -> Tridiagonal {
        Tridiagonal {
            diag: vec![0.0; n],
            off: vec![0.0; n - 1],
            corner: 0.0,
            last: if closed { vec![0.0; n - 1] } else { Vec::new() },
        }
    }

    /// Factors in place; false at a pivot that is not positive.
    fn factor(&mut self) -> bool {
        let n = self.diag.len();
        let pivot = |d: &mut f64| {
            let ok = *d > 0.0 && d.is_finite();
            *d = 1.0 / *d;
            ok
        };
        if self.last.is_empty() {
            for i in 0..n - 1 {
                if !pivot(&mut self.diag[i]) {
                    return false;
                }
                let l = self.off[i] * self.diag[i];
                self.diag[i + 1] -= l * self.off[i];
                self.off[i] = l;
            }
        } else {
            self.last.fill(0.0);
            self.last[0] = self.corner;
            self.last[n - 2] += self.off[n - 2];
            for i in 0..n - 1 {
                if !pivot(&mut self.diag[i]) {
                    return false;
                }
                let inv = self.diag[i];
                if i + 2 < n {
                    let l = self.off[i] * inv;
                    self.diag[i + 1] -= l * self.off[i];
                    self.last[i + 1] -= l * self.last[i];
                    self.off[i] = l;
                }
                let m = self.last[i] * inv;
                self.diag[n - 1] -= m * self.last[i];
                self.last[i] = m;
            }
        }
        pivot(&mut self.diag[n - 1])
    }

    /// Solves with the factors.
    fn solve(&self, rhs: &[f64], x: &mut [f64]) {
        let n = self.diag.len();
        x[0] = rhs[0];
        if self.last.is_empty() {
            for i in 0..n - 1 {
                x[i + 1] = rhs[i + 1] - self.off[i] * x[i];
            }
            x[n - 1] *= self.diag[n - 1];
            for i in (0..n - 1).rev() {
                x[i] = x[i] * self.diag[i] - self.off[i] * x[i + 1];
            }
        } else {
            // The band to n - 2, the last column's sum apart.
            let mut tail = rhs[n - 1];
            for i in 0..n - 2 {
                let xi = x[i];
                x[i + 1] = rhs[i + 1] - self.off[i] * xi;
                tail -= self.last[i] * xi;
            }
            tail -= self.last[n - 2] * x[n - 2];
            tail *= self.diag[n - 1];
            x[n - 1] = tail;
            x[n - 2] = x[n - 2] * self.diag[n - 2] - self.last[n - 2] * tail;
            for i in (0..n - 2).rev() {
                x[i] = x[i] * self.diag[i] - self.last[i] * tail - self.off[i] * x[i + 1];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Program, Tridiagonal};
    use crate::candidate::CandidateSpace;
    use crate::laptime::{dynamics, LapMode, PathDerivatives};
    use crate::track::Track;
    use crate::vehicle::Vehicle;

    /// A closed lap's passes as they were before the second round could
    /// stop early, the reference: the segments twice round from the most
    /// tightly capped point, every one of them forward, then all of them
    /// backward in the reverse order.
    fn full_rounds(program: &Program, x: &mut [f64], most: &[f64], pinned: &[bool]) {
        let n = program.npts;
        let first = (0..n)
            .min_by(|&a, &b| most[a].total_cmp(&most[b]))
            .unwrap_or(0);
        let order: Vec<usize> = (0..2 * n).map(|k| (first + k) % n).collect();
        for &j in &order {
            let at = (j + 1) % n;
            if !pinned[at] {
                x[at] = x[at].min(program.most_at_end(j, x[j], true, most[at]));
            }
        }
        for &j in order.iter().rev() {
            if !pinned[j] {
                x[j] = x[j].min(program.most_at_end(j, x[(j + 1) % n], false, most[j]));
            }
        }
    }

    /// The program of a track's center line at `n` points.
    fn center_line_program(name: &str, vehicle: &Vehicle, n: usize, mode: LapMode) -> Program {
        let track = Track::builtin(name).unwrap();
        let cs = CandidateSpace::for_track(&track).unwrap();
        let path = cs.line(&vec![0.0; cs.dim()], n, mode).unwrap().path();
        let der = PathDerivatives::new(&path, mode).unwrap();
        let forces: Vec<_> = (0..der.segments())
            .map(|j| dynamics::forces(vehicle, &der.segment(j)))
            .collect();
        Program::new(&der, vehicle, &forces, 1.0, None)
    }

    fn objective_at(program: &Program, x: &[f64]) -> f64 {
        let mut grad = vec![0.0; x.len()];
        let mut hess = vec![[0.0; 3]; program.nseg()];
        program.objective(x, &mut grad, &mut hess)
    }

    #[test]
    fn the_coasting_sweep_is_feasible_and_within_the_discretisations_error_of_the_optimum() {
        // The optimum by the certified solve (KKT checked on the answer,
        // to 1e-10); a feasible profile is never faster. The issue's own
        // sweep was 7e-5 to 4e-3 slow at N = 1000 and 4e-7 to 1e-5 at
        // N = 10 000; the steady-capped sweep, 1.1 % at both on ETHZ.
        for (name, vehicle, mode) in [
            ("ETHZ", Vehicle::orca(), LapMode::Standing),
            ("ETHZ", Vehicle::orca(), LapMode::Flying),
            ("Monza", Vehicle::preset("gt").unwrap(), LapMode::Flying),
            ("UCB", Vehicle::f110(), LapMode::Standing),
        ] {
            for (n, bound) in [(1000, 4e-3), (10_000, 2e-5)] {
                let program = center_line_program(name, &vehicle, n, mode);
                let sweep = program.sweep();
                let mut rows = vec![super::Row::default(); program.nrows()];
                program.rows(&sweep, &mut rows, None);
                for (i, r) in rows.iter().enumerate() {
                    assert!(
                        r.value <= 1e-9 * program.row_scale(i, r, &sweep),
                        "{name} {n} {mode:?}: row {i} broken by {}",
                        r.value
                    );
                }
                let best = program.solve(1e-10, 200, Some(1e-5)).expect("certified");
                let (vs, vo) = (
                    objective_at(&program, &sweep),
                    objective_at(&program, &best.x),
                );
                let gap = vs / vo - 1.0;
                assert!(
                    (-1e-9..=bound).contains(&gap),
                    "{name} {n} {mode:?}: the sweep is {gap:e} off the optimum"
                );
                if name == "ETHZ" {
                    let steady = program.sweep_capped(false).x;
                    let old = objective_at(&program, &steady) / vo - 1.0;
                    assert!(old > 5e-3, "{name} {n}: the steady caps' sweep {old:e}");
                }
            }
        }
    }

    #[test]
    fn the_warm_start_certifies_the_cold_starts_optimum_in_fewer_iterations() {
        use super::{Outcome, Stop};
        let stop = Stop::Certify { crossover: None };
        let (mut warm_total, mut cold_total, mut cold_misses) = (0, 0, 0);
        for vehicle in Vehicle::presets() {
            for name in ["ETHZ", "UCB", "Monza", "Norisring"] {
                for mode in [LapMode::Standing, LapMode::Flying] {
                    let program = center_line_program(name, &vehicle, 2000, mode);
                    let case = format!("{name} {} {mode:?}", vehicle.name);
                    let sweep = program.sweep();
                    let (x, mu) = program.warm_start(&sweep).expect("a warm start");
                    let Some(Outcome::Certified(warm)) =
                        program.iterate_warm(x, mu, 1e-7, super::WARM_MAX_ITER, stop)
                    else {
                        panic!("{case}: no certificate from the warm start");
                    };
                    // (The cold start can jam, where the caller's fallback
                    // answers: at 1e-9 on the GT car's flying lap of the
                    // 1:10 UCB track; at 1e-7 on none of these 40 cases,
                    // which took 279 iterations warm and 573 cold.)
                    let cold_sweep = program.sweep_capped(false).x;
                    let Some(Outcome::Certified(cold)) =
                        program.iterate(cold_sweep, 1e-7, 80, stop)
                    else {
                        cold_misses += 1;
                        continue;
                    };
                    let (vw, vc) = (
                        objective_at(&program, &warm.x),
                        objective_at(&program, &cold.x),
                    );
                    assert!((vw - vc).abs() <= 2e-6 * vc, "{case}: {vw} against {vc}");
                    warm_total += warm.iterations;
                    cold_total += cold.iterations;
                }
            }
        }
        assert!(
            cold_misses <= 4,
            "{cold_misses} cold starts without a certificate"
        );
        assert!(
            10 * warm_total <= 7 * cold_total,
            "warm {warm_total} against cold {cold_total} iterations"
        );
    }

    #[test]
    fn the_sweeps_early_stop_gives_both_full_rounds_bit_for_bit() {
        for (name, vehicle) in [
            ("ETHZ", Vehicle::orca()),
            ("UCB", Vehicle::f110()),
            ("Monza", Vehicle::preset("gt").unwrap()),
        ] {
            let track = Track::builtin(name).unwrap();
            let cs = CandidateSpace::for_track(&track).unwrap();
            let w: Vec<f64> = (0..cs.dim())
                .map(|i| 0.4 * cs.upper()[i] * ((i as f64) * 0.37).sin())
                .collect();
            for n in [100, 1000] {
                let path = cs.line(&w, n, LapMode::Flying).unwrap().path();
                let der = PathDerivatives::new(&path, LapMode::Flying).unwrap();
                let forces: Vec<_> = (0..der.segments())
                    .map(|j| dynamics::forces(&vehicle, &der.segment(j)))
                    .collect();
                let program = Program::new(&der, &vehicle, &forces, 1.0, None);
                let sweep = program.sweep_capped(true);
                let most = &sweep.most;
                // The sweep itself, and the passes from a standstill pinned
                // just before the point they start from (caps of 1e6, the
                // least at n / 2): its effect runs past the start into the
                // second round.
                let mut reference = most.clone();
                full_rounds(&program, &mut reference, most, &vec![false; n]);
                let mut caps = vec![1e6; n];
                caps[n / 2] = 0.999e6;
                let mut pinned = vec![false; n];
                pinned[n / 2 - 1] = true;
                let mut x = caps.clone();
                x[n / 2 - 1] = 0.0;
                let mut pinned_reference = x.clone();
                full_rounds(&program, &mut pinned_reference, &caps, &pinned);
                program.passes(&mut x, &caps, Some(&pinned));
                assert!(
                    x[n / 2] < 1e-3 * caps[n / 2],
                    "{name} N={n}: the pin reaches the start"
                );
                for (got, want) in [(&sweep.x, &reference), (&x, &pinned_reference)] {
                    assert!(
                        got.iter()
                            .zip(want)
                            .all(|(a, b)| a.to_bits() == b.to_bits()),
                        "{name} N={n}"
                    );
                }
            }
        }
    }

    /// The matrix of `blocks` (one per segment of a path with `n` points,
    /// closed or with its first point fixed) as a dense one, the
    /// independent reference.
    fn dense(n: usize, closed: bool, blocks: &[[f64; 3]]) -> Vec<Vec<f64>> {
        let ff = usize::from(!closed);
        let nvar = n - ff;
        let mut a = vec![vec![0.0; nvar]; nvar];
        for (j, h) in blocks.iter().enumerate() {
            let (p0, p1) = (j, (j + 1) % n);
            if p0 >= ff {
                a[p0 - ff][p0 - ff] += h[0];
                a[p0 - ff][p1 - ff] += h[1];
                a[p1 - ff][p0 - ff] += h[1];
            }
            a[p1 - ff][p1 - ff] += h[2];
        }
        a
    }

    #[test]
    fn the_tridiagonal_solve_matches_the_dense_matrix_open_and_closed() {
        for closed in [false, true] {
            for n in [4, 5, 9, 40] {
                let nseg = if closed { n } else { n - 1 };
                // Diagonally dominant blocks with couplings of both signs.
                let blocks: Vec<[f64; 3]> = (0..nseg)
                    .map(|j| {
                        let t = j as f64;
                        [2.0 + t.sin(), (1.7 * t).cos(), 2.5 + (0.3 * t).cos()]
                    })
                    .collect();
                let ff = usize::from(!closed);
                let nvar = n - ff;
                let a = dense(n, closed, &blocks);
                let mut system = Tridiagonal::new(nvar, closed);
                for (i, row) in a.iter().enumerate() {
                    system.diag[i] = row[i];
                    if i + 1 < nvar {
                        system.off[i] = row[i + 1];
                    }
                }
                if closed {
                    system.corner = a[0][nvar - 1];
                }
                assert!(system.factor(), "positive definite, n = {n}");
                let rhs: Vec<f64> = (0..nvar).map(|i| (i as f64 * 0.7).sin() + 0.5).collect();
                let mut x = vec![0.0; nvar];
                system.solve(&rhs, &mut x);
                for (row, b) in a.iter().zip(&rhs) {
                    let ax: f64 = row.iter().zip(&x).map(|(a, x)| a * x).sum();
                    assert!(
                        (ax - b).abs() < 1e-12,
                        "closed {closed}, n = {n}: {ax} vs {b}"
                    );
                }
            }
        }
    }
}
