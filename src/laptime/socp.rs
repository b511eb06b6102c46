//! Algorithm 1 as one sparse second-order cone program for Clarabel.
//!
//! Exact reformulation of the Lipp & Boyd program (T. Lipp and S. Boyd,
//! "Minimum-time speed optimisation over a fixed path", IJC 2014): a_j and u_j are
//! linear in b and are substituted; for a standing start b_0 = 0 is a constant,
//! not a variable. What is left: b~_k = b_k / beta at every free point, c~_k
//! with c~_k^2 <= b~_k (c = sqrt(beta) c~ is sqrt(b)), and e~_j with
//! e~_j (c~_j + c~_{j+1}) >= 1 on every segment, so that the lap time is
//! (2 d / sqrt(beta)) sum_j e~_j. beta is a rough estimate of the typical b
//! (from the friction-limited cornering speed and the straight-line bound), so
//! every variable is of order 1 on tracks of any size; near a standing start
//! each point has its own scale besides (`point_scales`). Scaling the
//! columns leaves the rows of the car, and so their duals, unchanged. The rows of the car
//! (friction ellipse, traction, engine, brakes, top speed, power) come from
//! [`super::dynamics`], already normalised.
//!
//! Reference: T. Lipp and S. Boyd, "Minimum-time speed optimisation over a
//! fixed path", International Journal of Control 87(6), 2014, section 3.

use super::dynamics::{self, ActiveLimit, SegmentForces};
use super::{ipm, reduced, windows, LaptimeError, PathDerivatives, SolveStatus};
use crate::vehicle::Vehicle;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};

/// Solves the reduced method gave back to the conic methods, in this process.
static REDUCED_FALLBACKS: AtomicU64 = AtomicU64::new(0);

/// The tolerance of the reduced method finished by the active-set
/// crossover (and of the apex windows): relative gap, primal and dual
/// residuals (lap times within about 1e-10 relative of the optimum). The
/// reduced method alone solves to [`SolverSettings::tolerance`].
const REDUCED_TOLERANCE: f64 = 1e-10;

/// The reduced method's iteration limit; past it the conic method solves.
const REDUCED_MAX_ITER: u32 = 80;

/// How many convex solves the reduced method (`src/laptime/reduced.rs`)
/// handed to the conic methods (no certificate) in this process so far.
pub fn reduced_fallbacks() -> u64 {
    REDUCED_FALLBACKS.load(Ordering::Relaxed)
}

/// How many of the reduced method's solves had no warm start from the
/// sweep's profile (a sweep with a point at 0) or found no certificate
/// from it, and started again from the cold start
/// (`src/laptime/reduced.rs`), in this process.
pub fn reduced_warm_misses() -> u64 {
    reduced::warm_misses()
}

/// Solves the reduced method with the active-set crossover gave back to
/// the conic methods, in this process.
static ACTIVE_SET_FALLBACKS: AtomicU64 = AtomicU64::new(0);

/// The reduced method's iterations hand over to the active-set finish at
/// this complementarity gap, relative to the objective.
const CROSSOVER_GAP: f64 = 1e-5;

/// How many convex solves the reduced method with the active-set
/// crossover (`src/laptime/active_set.rs`) handed to the conic methods (no
/// certificate) in this process so far.
pub fn active_set_fallbacks() -> u64 {
    ACTIVE_SET_FALLBACKS.load(Ordering::Relaxed)
}

/// Solves the apex-window method gave back to the reduced method and its
/// crossover, in this process.
static WINDOW_FALLBACKS: AtomicU64 = AtomicU64::new(0);

/// How many convex solves the apex-window method (`src/laptime/windows.rs`)
/// handed to the reduced method and its crossover (no certificate) in this
/// process so far.
pub fn window_fallbacks() -> u64 {
    WINDOW_FALLBACKS.load(Ordering::Relaxed)
}

/// Solves the banded method gave back to Clarabel, in this process.
static BANDED_FALLBACKS: AtomicU64 = AtomicU64::new(0);

/// How many convex solves the banded interior-point method handed to Clarabel
/// (it did not converge) in this process so far.
pub fn banded_fallbacks() -> u64 {
    BANDED_FALLBACKS.load(Ordering::Relaxed)
}

/// Settings of Algorithm 1's solve.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverSettings {
    /// Iteration limit of the conic methods (default 200; the reduced
    /// method has its own, 80).
    pub max_iter: u32,
    /// Relative and absolute gap and feasibility tolerance (default 1e-7: lap
    /// times within ~1e-8 relative of a 1e-10 solve, half an iteration less
    /// than Clarabel's 1e-8 on the paper's tracks).
    pub tolerance: f64,
    /// Clarabel's iterative refinement of the KKT solves (default off: the
    /// scaled program does not need it, and it costs about a third of the time).
    pub iterative_refinement: bool,
    /// Scale b to order 1 (default on).
    pub scale_variables: bool,
    /// With `scale_variables`, scale b near a standing start by the most it
    /// can be there, point by point (default on): holds the interior-point
    /// iterations flatter in N.
    pub scale_standing_start: bool,
    /// Keep the solver of a program size for the next program of that size
    /// on this thread, replacing only its data (default on).
    pub reuse_solver: bool,
    /// With a power limit: stop the sequence of convex solves when the lap
    /// time changes by less than this, relative (default 1e-6).
    pub power_tolerance: f64,
    /// With a power limit: at most this many tangent solves after the first
    /// (default 30).
    pub max_power_iterations: u32,
    /// Solve the conic program with the banded interior-point method
    /// (`src/laptime/ipm/`) where the reduced method gives no answer or is
    /// off (default on); Clarabel where that does not converge too, and
    /// as the conic method when off.
    pub banded: bool,
    /// Solve first with the reduced method in b alone
    /// (`src/laptime/reduced.rs`) to `tolerance`, keeping its answer where
    /// its KKT certificate holds; the conic methods otherwise (default
    /// on: the same lap times within the tolerance at a sixth to a tenth
    /// of the banded method's time, N = 1000 to 80 000, where it
    /// certifies; on flying laps at N >= 60 000 it may not, and stops at
    /// its jam for the banded method: `docs/benchmarks.md`, "The reduced
    /// method as the default").
    pub reduced: bool,
    /// Solve first with the reduced method finished by an active-set
    /// Newton crossover (`src/laptime/active_set.rs`): its iterations stop
    /// at a loose gap, the rows it holds tight become the active set, and
    /// Newton's method on their KKT conditions gives the exact optimum,
    /// kept where its certificate holds; the conic methods otherwise
    /// (default off; on in [`SolverSettings::reporting`]).
    pub active_set: bool,
    /// Solve first from the forward-backward sweep, exactly only in
    /// windows round its apexes, with the KKT certificate on the whole
    /// path (`src/laptime/windows.rs`); where that fails the reduced method
    /// with the active-set crossover, then the conic methods.
    pub windows: bool,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            max_iter: 200,
            tolerance: 1e-7,
            iterative_refinement: false,
            scale_variables: true,
            scale_standing_start: true,
            reuse_solver: true,
            power_tolerance: 1e-6,
            max_power_iterations: 30,
            banded: true,
            reduced: true,
            active_set: false,
            windows: false,
        }
    }
}

impl SolverSettings {
    /// The settings meant for a lap time that is only reported, not
    /// searched over: the reduced method finished by the active-set
    /// crossover. Its lap times are the exact optimum (within about 1e-10
    /// of the conic program at tolerance 1e-10), so they differ from the
    /// default's by its tolerance, up to about 1e-8 relative; nothing in
    /// the command line or the server uses it yet.
    pub fn reporting() -> SolverSettings {
        SolverSettings {
            active_set: true,
            ..SolverSettings::default()
        }
    }

    /// Clarabel alone on the conic program at `tolerance` (neither the
    /// reduced nor the banded method): the tests' independent reference.
    pub fn clarabel(tolerance: f64) -> SolverSettings {
        SolverSettings {
            banded: false,
            reduced: false,
            tolerance,
            ..SolverSettings::default()
        }
    }
}

/// The method whose answer a convex solve returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SolverMethod {
    /// The reduced method in b alone, certified (`src/laptime/reduced.rs`;
    /// also its crossover and apex windows where they are on).
    Reduced,
    /// The banded interior-point method on the conic program.
    Banded,
    /// Clarabel on the conic program.
    Clarabel,
}

/// The solver's answer: b at every path point (b_0 = 0 for a standing start).
pub(super) struct Solution {
    pub b: Vec<f64>,
    pub status: SolveStatus,
    /// Interior-point iterations, summed over the convex solves.
    pub iterations: u32,
    /// Convex solves: 1, or with a power limit the solve without it plus
    /// one per tangent.
    pub solves: u32,
    /// The dual solution (Clarabel's z) of the last solve, row by row: the
    /// `linear_rows` rows of every segment first, then (with a top speed)
    /// one row per free point, then three friction-ellipse rows per segment.
    pub z: Vec<f64>,
    /// Linear rows per segment.
    pub linear_rows: usize,
    /// Top-speed rows (one per free point, or none).
    pub top_speed_rows: usize,
    /// The tangent points b_mid^k of the power rows of the last solve.
    pub power_tangent: Option<Vec<f64>>,
    /// The scale of b (b = beta b~): the lap time is 2 d / sqrt(beta) times
    /// the program's optimal value.
    pub beta: f64,
    /// Solves whose first method's certificate failed (active-set or
    /// reduced: solved by a later method instead).
    pub fallbacks: u32,
    /// The method that answered (the last solve's, with a power limit).
    pub method: SolverMethod,
    /// The forces of every segment as linear forms in b (the program's
    /// rows were made from them; the profile's forces are read from them).
    pub forces: Vec<SegmentForces<f64>>,
}

/// Triplets of a sparse matrix under construction.
struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
}

impl Triplets {
    /// The matrix in compressed columns: a stable counting sort by column
    /// (the rows are pushed in order, so each column's rows come sorted),
    /// repeated entries summed. What `CscMatrix::new_from_triplets` gives,
    /// without its comparison sort (a tenth of a solve at N = 1000).
    fn into_csc(self, nrows: usize, ncols: usize) -> CscMatrix<f64> {
        debug_assert!(self.rows.windows(2).all(|w| w[0] <= w[1]));
        let mut colptr = ipm::bucket_starts(&self.cols, ncols);
        let mut fill = colptr.clone();
        let nnz = self.vals.len();
        let (mut rowval, mut nzval) = (vec![0usize; nnz], vec![0.0; nnz]);
        for ((&r, &c), &v) in self.rows.iter().zip(&self.cols).zip(&self.vals) {
            rowval[fill[c]] = r;
            nzval[fill[c]] = v;
            fill[c] += 1;
        }
        // Sum repeated (row, column) entries, compacting in place.
        let mut write = 0;
        let mut start = 0;
        for c in 0..ncols {
            let end = colptr[c + 1];
            let first = write;
            for k in start..end {
                if write > first && rowval[write - 1] == rowval[k] {
                    nzval[write - 1] += nzval[k];
                } else {
                    rowval[write] = rowval[k];
                    nzval[write] = nzval[k];
                    write += 1;
                }
            }
            start = end;
            colptr[c + 1] = write;
        }
        rowval.truncate(write);
        nzval.truncate(write);
        CscMatrix::new(nrows, ncols, colptr, rowval, nzval)
    }

    fn push(&mut self, row: usize, col: Option<usize>, val: f64) {
        if let Some(c) = col {
            self.rows.push(row);
            self.cols.push(c);
            self.vals.push(val);
        }
    }
}

/// A rough typical value of b along the path, for scaling.
fn typical_b(der: &PathDerivatives, vehicle: &Vehicle) -> f64 {
    let nseg = der.segments();
    let length: f64 = der.speed_scale.iter().sum::<f64>() * der.step();
    let mut est: Vec<f64> = (0..nseg)
        .map(|j| {
            let s2 = der.speed_scale[j].powi(2);
            let mut straight = 2.0 * vehicle.max_acceleration() * length / s2;
            if let Some(vmax) = vehicle.v_max {
                straight = straight.min(vmax * vmax / s2);
            }
            let k = der.curvature(j).abs();
            if k > 0.0 {
                (vehicle.friction_lat() * vehicle.g / (k * s2)).min(straight)
            } else {
                straight
            }
        })
        .collect();
    // The median (the same element a sort would put there, in O(N)).
    let (_, &mut beta, _) = est.select_nth_unstable_by(nseg / 2, f64::total_cmp);
    if beta.is_finite() && beta > 0.0 {
        beta
    } else {
        1.0
    }
}

/// Per-point scales s_p of the program's variables (b~_p = s_p b'_p,
/// c~_p = sqrt(s_p) c'_p): 1 on a flying lap. From a standstill b can grow
/// no faster than 2 a s / |S'|^2 along the arc s, so near a standing start
/// it is far below the typical beta, the more so the finer the path: with
/// one scale for all points the first cones are badly scaled and the
/// interior-point iterations grow with N (18 at N = 1000 against 15 with
/// these scales on ETHZ, 21 against 16 at N = 3000).
fn point_scales(der: &PathDerivatives, vehicle: &Vehicle, beta: f64, enabled: bool) -> Vec<f64> {
    let nseg = der.segments();
    let npts = if der.closed { nseg } else { nseg + 1 };
    let mut scale = vec![1.0; npts];
    if enabled && !der.closed {
        let accel = 2.0 * vehicle.max_acceleration();
        let mut arc = 0.0;
        for (p, sp) in scale.iter_mut().enumerate().skip(1) {
            arc += der.speed_scale[p - 1] * der.step();
            let bound = accel * arc / der.point_scale(p).powi(2);
            *sp = (bound / beta).clamp(1e-8, 1.0);
        }
        scale[0] = scale[1];
    }
    scale
}

/// The lap time of squared path speeds b (s).
pub(super) fn lap_time(der: &PathDerivatives, b: &[f64]) -> f64 {
    let d = der.step();
    (0..der.segments())
        .map(|j| 2.0 * d / (b[j].sqrt() + b[(j + 1) % b.len()].sqrt()))
        .sum()
}

/// Algorithm 1: one convex solve, or with `power_max` a short sequence of
/// them. The first solve leaves the power limit out; each later one holds
/// the power row at the tangent of P / (s sqrt(b_mid)) at the previous
/// solve's b_mid, which lies below the curve: every later solve is feasible
/// for the true limit and its lap time is at most the previous one's. The
/// sequence stops when the lap time changes by less than
/// `settings.power_tolerance` (relative) or after `max_power_iterations` tangents.
pub(super) fn solve(
    der: &PathDerivatives,
    vehicle: &Vehicle,
    settings: &SolverSettings,
) -> Result<Solution, LaptimeError> {
    let nseg = der.segments();
    if der.closed && !(0..nseg).any(|j| dynamics::bounds_speed(vehicle, der.curvature(j))) {
        return Err(LaptimeError::Infeasible(
            "nothing limits the speed: downforce adds grip faster than any corner of this \
             path needs it (give the vehicle a v_max, or drag with a power_max)"
                .into(),
        ));
    }
    let forces: Vec<SegmentForces<f64>> = (0..nseg)
        .map(|j| dynamics::forces(vehicle, &der.segment(j)))
        .collect();
    let mut sol = solve_once(der, vehicle, &forces, settings, None)?;
    if vehicle.power_max.is_none() {
        sol.forces = forces;
        return Ok(sol);
    }
    let mut previous = f64::INFINITY;
    let (mut iterations, mut solves, mut fallbacks) = (sol.iterations, 1, sol.fallbacks);
    for _ in 0..settings.max_power_iterations {
        let floor = 1e-12 * sol.beta;
        let tangent: Vec<f64> = (0..nseg)
            .map(|j| (0.5 * (sol.b[j] + sol.b[(j + 1) % sol.b.len()])).max(floor))
            .collect();
        sol = solve_once(der, vehicle, &forces, settings, Some(tangent))?;
        iterations += sol.iterations;
        solves += 1;
        fallbacks += sol.fallbacks;
        let t = lap_time(der, &sol.b);
        let done = (previous - t).abs() <= settings.power_tolerance * t;
        previous = t;
        if done {
            break;
        }
    }
    sol.iterations = iterations;
    sol.solves = solves;
    sol.fallbacks = fallbacks;
    sol.forces = forces;
    Ok(sol)
}

/// One convex solve; the power rows (if any) at the tangent points given.
fn solve_once(
    der: &PathDerivatives,
    vehicle: &Vehicle,
    forces: &[SegmentForces<f64>],
    settings: &SolverSettings,
    power_tangent: Option<Vec<f64>>,
) -> Result<Solution, LaptimeError> {
    let nseg = der.segments();
    let closed = der.closed;
    let npts = if closed { nseg } else { nseg + 1 };
    // Variable index of b at point p (None: the fixed b_0 = 0 of a standing start).
    let first_free = if closed { 0 } else { 1 };
    let nb = npts - first_free;
    let bv = |p: usize| -> Option<usize> {
        let p = p % npts;
        (p >= first_free).then(|| p - first_free)
    };
    let cv = |p: usize| bv(p).map(|i| nb + i);
    let ev = |j: usize| 2 * nb + j;
    let nvar = 2 * nb + nseg;

    let beta = if settings.scale_variables {
        typical_b(der, vehicle)
    } else {
        1.0
    };
    let scale = point_scales(
        der,
        vehicle,
        beta,
        settings.scale_variables && settings.scale_standing_start,
    );
    let sb = |p: usize| scale[p % npts];
    let mut fallbacks = 0;
    if settings.reduced || settings.active_set || settings.windows {
        let program = reduced::Program::new(der, vehicle, forces, beta, power_tangent.as_deref());
        let mut answer = None;
        if settings.windows {
            answer = windows::solve(&program, REDUCED_TOLERANCE);
            if answer.is_none() {
                WINDOW_FALLBACKS.fetch_add(1, Ordering::Relaxed);
                fallbacks = 1;
            }
        }
        let crossover = (settings.active_set || settings.windows).then_some(CROSSOVER_GAP);
        if answer.is_none() {
            // The crossover's finish is exact; the reduced method alone
            // stops at the settings' tolerance, like the banded method.
            let tolerance = match crossover {
                Some(_) => REDUCED_TOLERANCE,
                None => settings.tolerance,
            };
            answer = program.solve(tolerance, REDUCED_MAX_ITER, crossover);
        }
        if answer.is_none() {
            let counter = if settings.active_set || settings.windows {
                &ACTIVE_SET_FALLBACKS
            } else {
                &REDUCED_FALLBACKS
            };
            counter.fetch_add(1, Ordering::Relaxed);
            fallbacks = 1;
        }
        match answer {
            Some(answer) => {
                let b: Vec<f64> = answer.x.iter().map(|x| beta * x).collect();
                return Ok(Solution {
                    b,
                    status: SolveStatus::Optimal,
                    iterations: answer.iterations,
                    solves: 1,
                    z: answer.z,
                    linear_rows: program.linear_rows(),
                    top_speed_rows: program.top_speed_rows(),
                    power_tangent,
                    beta,
                    fallbacks,
                    method: SolverMethod::Reduced,
                    forces: Vec::new(),
                });
            }
            None => fallbacks = 1,
        }
    }
    let mut linear = Vec::new();
    dynamics::linear_rows(
        vehicle,
        &forces[0],
        beta,
        power_tangent.as_ref().map(|t| t[0]),
        &mut linear,
    );
    let nlin = linear.len();
    let downforce = vehicle.c_l_a.is_some();

    let ntop = if vehicle.v_max.is_some() { nb } else { 0 };
    let nrows = nlin * nseg + ntop + 3 * nseg + 3 * nb + 3 * nseg;
    let nnz = (2 * nlin + 6) * nseg + ntop + 3 * nb + 6 * nseg;
    let mut a = Triplets {
        rows: Vec::with_capacity(nnz),
        cols: Vec::with_capacity(nnz),
        vals: Vec::with_capacity(nnz),
    };
    let mut rhs = vec![0.0; nrows];
    let mut cones: Vec<SupportedConeT<f64>> = Vec::with_capacity(1 + 2 * nseg + nb);

    // Linear rows form(b) <= rhs of every segment (traction, engine, brakes,
    // top speed, power tangent).
    cones.push(SupportedConeT::NonnegativeConeT(nlin * nseg));
    let mut r = 0;
    for (j, f) in forces.iter().enumerate() {
        dynamics::linear_rows(
            vehicle,
            f,
            beta,
            power_tangent.as_ref().map(|t| t[j]),
            &mut linear,
        );
        for row in &linear {
            a.push(r, bv(j), row.form.c0 * sb(j));
            a.push(r, bv(j + 1), row.form.c1 * sb(j + 1));
            rhs[r] = row.rhs;
            r += 1;
        }
    }
    // Top speed at every free point: c b_p <= 1.
    if let Some(vmax) = vehicle.v_max {
        cones.push(SupportedConeT::NonnegativeConeT(ntop));
        for p in first_free..npts {
            let c = dynamics::top_speed_coefficient(vmax, der.point_scale(p));
            a.push(r, bv(p), beta * c * sb(p));
            rhs[r] = 1.0;
            r += 1;
        }
    }
    // Friction ellipse: ||(long, lat)|| <= 1 + normal.
    for (j, f) in forces.iter().enumerate() {
        let e = dynamics::ellipse_row(vehicle, f, beta);
        rhs[r] = 1.0;
        let (s0, s1) = (sb(j), sb(j + 1));
        if downforce {
            a.push(r, bv(j), -e.normal.c0 * s0);
            a.push(r, bv(j + 1), -e.normal.c1 * s1);
        }
        a.push(r + 1, bv(j), -e.long.c0 * s0);
        a.push(r + 1, bv(j + 1), -e.long.c1 * s1);
        a.push(r + 2, bv(j), -e.lat.c0 * s0);
        a.push(r + 2, bv(j + 1), -e.lat.c1 * s1);
        cones.push(SupportedConeT::SecondOrderConeT(3));
        r += 3;
    }
    // c~^2 <= b~ as ||(2 c~, b~ - 1)|| <= b~ + 1, in the scaled c' and b'
    // (c~^2 <= b~ is c'^2 <= b').
    for p in first_free..npts {
        a.push(r, bv(p), -1.0);
        rhs[r] = 1.0;
        a.push(r + 1, cv(p), -2.0);
        a.push(r + 2, bv(p), -1.0);
        rhs[r + 2] = -1.0;
        cones.push(SupportedConeT::SecondOrderConeT(3));
        r += 3;
    }
    // e~ (c~_j + c~_{j+1}) >= 1 as ||(2, e' - sigma)|| <= e' + sigma with
    // e' = m_j e~ and sigma = (sqrt(s_j) c'_j + sqrt(s_{j+1}) c'_{j+1}) / m_j,
    // m_j the mean of the two sqrt(s): the objective sum e~ is sum e' / m_j.
    let seg_scale: Vec<f64> = (0..nseg)
        .map(|j| 0.5 * (sb(j).sqrt() + sb(j + 1).sqrt()))
        .collect();
    for (j, &m) in seg_scale.iter().enumerate() {
        let (w0, w1) = (sb(j).sqrt() / m, sb(j + 1).sqrt() / m);
        a.push(r, Some(ev(j)), -1.0);
        a.push(r, cv(j), -w0);
        a.push(r, cv(j + 1), -w1);
        rhs[r + 1] = 2.0;
        a.push(r + 2, Some(ev(j)), -1.0);
        a.push(r + 2, cv(j), w0);
        a.push(r + 2, cv(j + 1), w1);
        cones.push(SupportedConeT::SecondOrderConeT(3));
        r += 3;
    }
    debug_assert_eq!(r, nrows);

    let amat = a.into_csc(nrows, nvar);
    let pmat = CscMatrix::zeros((nvar, nvar));
    let mut q = vec![0.0; nvar];
    for (j, m) in seg_scale.iter().enumerate() {
        q[ev(j)] = 1.0 / m;
    }
    let key = SolverKey {
        nvar,
        nrows,
        closed,
        max_iter: settings.max_iter,
        tolerance: settings.tolerance.to_bits(),
        refine: settings.iterative_refinement,
        structure: structure_of(&linear, downforce) << 1 | u64::from(ntop > 0),
    };
    let banded = if settings.banded {
        // Along the path: b, c of a point, then the e of the segment from it;
        // a closed lap's point 0 (which its last segment couples back to)
        // as the border.
        let mut order = Vec::with_capacity(nvar);
        for p in 0..npts {
            if let (false, Some(i)) = (closed && p == 0, bv(p)) {
                order.extend([i, nb + i]);
            }
            if p < nseg {
                order.push(ev(p));
            }
        }
        let border = if closed { 2 } else { 0 };
        if closed {
            order.extend([0, nb]);
        }
        let mut position = vec![0; nvar];
        for (k, &v) in order.iter().enumerate() {
            position[v] = k;
        }
        let tolerances = ipm::Tolerances {
            tolerance: settings.tolerance,
            max_iter: settings.max_iter,
            separate_steps: closed,
        };
        let answer = ipm::Program::new(&amat, &rhs, &q, &cones, position, border)
            .and_then(|program| program.solve(&tolerances));
        if answer.is_none() {
            BANDED_FALLBACKS.fetch_add(1, Ordering::Relaxed);
        }
        answer
    } else {
        None
    };
    let method = if banded.is_some() {
        SolverMethod::Banded
    } else {
        if settings.banded {
            fallbacks = 1;
        }
        SolverMethod::Clarabel
    };
    let (x, z, status, iterations) = match banded {
        Some(a) => (a.x, a.z, SolverStatus::Solved, a.iterations),
        None => with_solver(key, settings, &pmat, &q, &amat, &rhs, &cones)?,
    };
    let status = match status {
        SolverStatus::Solved => SolveStatus::Optimal,
        SolverStatus::AlmostSolved => SolveStatus::OptimalInaccurate,
        SolverStatus::MaxIterations => SolveStatus::MaxIterations,
        SolverStatus::MaxTime => SolveStatus::MaxTime,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            return Err(LaptimeError::Infeasible(
                "the speed program is primal infeasible".into(),
            ))
        }
        SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
            return Err(LaptimeError::Infeasible(
                "the speed program is unbounded: nothing limits the speed \
                 (give the vehicle a v_max or a power_max)"
                    .into(),
            ))
        }
        _ => SolveStatus::NumericalError,
    };
    let mut b = vec![0.0; npts];
    for (p, bp) in b.iter_mut().enumerate() {
        if let Some(i) = bv(p) {
            *bp = (beta * scale[p] * x[i]).max(0.0);
        }
    }
    if b.iter()
        .skip(first_free)
        .any(|&x| !(x.is_finite() && x > 0.0))
    {
        return Err(LaptimeError::Infeasible(format!(
            "the solver ended with status {status:?} and no positive speed profile"
        )));
    }
    Ok(Solution {
        b,
        status,
        iterations,
        solves: 1,
        z,
        linear_rows: nlin,
        top_speed_rows: ntop,
        power_tangent,
        beta,
        fallbacks,
        method,
        forces: Vec::new(),
    })
}

/// The sparsity of the rows a vehicle adds: its linear rows in order (three
/// bits each) and whether the ellipse rows carry the downforce.
fn structure_of(linear: &[dynamics::LinearRow<f64>], downforce: bool) -> u64 {
    linear.iter().fold(u64::from(downforce), |acc, row| {
        let code = ActiveLimit::ALL
            .iter()
            .position(|l| *l == row.limit)
            .unwrap_or(0) as u64;
        (acc << 3) | (code + 1)
    })
}

/// What makes two programs share a solver: the same sparsity (sizes and
/// path kind) and the same settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct SolverKey {
    nvar: usize,
    nrows: usize,
    closed: bool,
    max_iter: u32,
    tolerance: u64,
    refine: bool,
    structure: u64,
}

/// Solvers kept per thread: the sparsity of the program depends only on the
/// number of points, the path kind and the vehicle's kinds of rows, so a later solve of the same size
/// only replaces the values of A, q and b (Clarabel's data update), skipping
/// the setup (ordering, symbolic factorisation, allocation), about a fifth
/// of a solve at N = 100.
const MAX_CACHED_SOLVERS: usize = 8;

thread_local! {
    static SOLVERS: RefCell<HashMap<SolverKey, DefaultSolver<f64>>> = RefCell::new(HashMap::new());
}

/// Solves with a cached solver of the same structure, or a new one.
/// Returns the primal and dual solutions, Clarabel's status and its iterations.
#[allow(clippy::too_many_arguments)]
fn with_solver(
    key: SolverKey,
    settings: &SolverSettings,
    pmat: &CscMatrix<f64>,
    q: &[f64],
    amat: &CscMatrix<f64>,
    rhs: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Result<(Vec<f64>, Vec<f64>, SolverStatus, u32), LaptimeError> {
    SOLVERS.with(|cell| {
        let mut cache = cell.borrow_mut();
        if settings.reuse_solver {
            if let Some(solver) = cache.get_mut(&key) {
                // q too: the per-point scales of a standing start enter it.
                if solver.update_A(&amat.nzval).is_ok()
                    && solver.update_q(&q.to_vec()).is_ok()
                    && solver.update_b(&rhs.to_vec()).is_ok()
                {
                    solver.solve();
                    let sol = &solver.solution;
                    return Ok((sol.x.clone(), sol.z.clone(), sol.status, sol.iterations));
                }
                cache.remove(&key);
            }
        }
        let cl_settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(settings.max_iter)
            .tol_gap_abs(settings.tolerance)
            .tol_gap_rel(settings.tolerance)
            .tol_feas(settings.tolerance)
            .iterative_refinement_enable(settings.iterative_refinement)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .equilibrate_enable(false)
            .build()
            .map_err(|e| LaptimeError::Solver(format!("{e:?}")))?;
        let mut solver = DefaultSolver::new(pmat, q, amat, rhs, cones, cl_settings)
            .map_err(|e| LaptimeError::Solver(format!("{e:?}")))?;
        solver.solve();
        let sol = &solver.solution;
        let out = (sol.x.clone(), sol.z.clone(), sol.status, sol.iterations);
        if settings.reuse_solver {
            if cache.len() >= MAX_CACHED_SOLVERS {
                cache.clear();
            }
            cache.insert(key, solver);
        }
        Ok(out)
    })
}
