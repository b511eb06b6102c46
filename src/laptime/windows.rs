//! Algorithm 1's program in b~ alone ([`super::reduced::Program`]) solved
//! from the forward-backward sweep, exactly only in small windows round the
//! apexes, then certified on the whole path.
//!
//! The sweep holds every point at the row that limits it from the point
//! before (accelerating) or after (braking), except where it caps a point
//! at the steady speed of the segments either side: the apexes. There the
//! midpoint lateral term kappa (b_j + b_{j+1}) / 2 couples both ends of a
//! segment and the greedy choice is not the optimum (the optimum takes a
//! little less at the apex and more beside it). So:
//!
//! 1. the sweep, and the points it capped at a steady speed;
//! 2. round every run of capped points a window of [`REACH`] points each
//!    side, solved by the reduced interior-point method as a program of
//!    its own (its end points capped at the sweep's values, b~ <= b~_sweep,
//!    as the rest of the path would hold them) to a gap of
//!    [`WINDOW_GAP`]: its rows with lambda > s are the active set there,
//!    but for [`MARGIN`] points at each end where the caps stand in for
//!    the rest of the path;
//! 3. outside the windows the rows the sweep holds tight are active;
//! 4. Newton's method on the KKT conditions of that active set on the
//!    whole path ([`super::active_set::finish_from`]): a change of one
//!    apex moves the acceleration and braking arcs either side of it too,
//!    by little, and those steps converge quadratically; the set may still
//!    change in the first [`PATIENCE`] steps;
//! 5. the KKT certificate of [`super::reduced::Program::certify`] on the
//!    whole path (every row feasible, multipliers non-negative,
//!    stationarity and complementarity to the tolerance).
//!
//! Without a certificate (a window that does not converge, a singular
//! system, a set that keeps changing, a failed check) the caller solves
//! with the reduced method and its crossover, then the conic methods.
//!
//! Reference: T. Lipp and S. Boyd (2014) for the program; J. Nocedal and
//! S. J. Wright, *Numerical Optimization* (2006), ch. 16 and 19, for the
//! active-set and interior-point methods.

use super::active_set::{self, Guess};
use super::reduced::{Answer, Outcome, Program, Row, Stop};

/// Points each side of a run of capped points that a window takes.
const REACH: usize = 20;

/// Points at each end of a window whose rows keep the sweep's active set
/// (the window's end caps are not the rest of the path).
const MARGIN: usize = 4;

/// The relative gap to which a window is solved.
const WINDOW_GAP: f64 = 1e-9;

/// A window's iteration limit.
const WINDOW_MAX_ITER: u32 = 100;

/// A row the sweep holds within this much of its size is active.
const TIGHT: f64 = 1e-9;

/// A point sits at its steady cap within this much of it.
const AT_CAP: f64 = 1e-12;

/// Rounds of window solves, each from the profile of the one before.
const ROUNDS: usize = 2;

/// Newton steps on the whole path, and those in which the set may change.
const STEPS: u32 = 8;
const PATIENCE: u32 = 3;

/// The certified optimum, or `None` (module docs).
pub(super) fn solve(program: &Program, tolerance: f64) -> Option<Answer> {
    let n = program.npts;
    let nseg = program.nseg();
    let ff = program.first_free();
    let super::reduced::Sweep {
        x: sweep,
        segment_caps: steady,
        most,
    } = program.sweep_capped(false);
    if sweep[ff..].iter().any(|&b| !(b > 0.0 && b.is_finite())) {
        return None;
    }
    let capped: Vec<usize> = (ff..n)
        .filter(|&p| sweep[p] >= steady[p] * (1.0 - AT_CAP))
        .collect();
    let windows = windows(&capped, n, program.closed)?;
    let m = program.nrows();
    let mut active = vec![false; m];
    let mut decided = vec![false; m];
    let mut lambda = vec![0.0; m];
    let mut x = sweep.clone();
    let mut pinned = vec![false; n];
    let mut iterations = 0;
    let mut sweep = sweep;
    let per = program.nlin + 1;
    let base = nseg * per;
    for _ in 0..ROUNDS {
        for &(first, len) in &windows {
            // The path's own ends are no window ends: no cap, no margin there.
            let starts_path = !program.closed && first == 0;
            let ends_path = !program.closed && first + len == nseg;
            let last = (first + len) % n;
            // An end on an arc into this window's apex (braking before it,
            // accelerating after it) is free: that arc follows the apex. An
            // end on an arc of the neighbouring apex is capped at the sweep.
            let next = (first + 1) % n;
            let before_last = (first + len - 1) % n;
            let caps = [
                if sweep[next] > sweep[first] {
                    sweep[first]
                } else {
                    f64::INFINITY
                },
                if !ends_path && sweep[last] < sweep[before_last] {
                    sweep[last]
                } else {
                    f64::INFINITY
                },
            ];
            let sub = program.window(first, len, caps);
            let start: Vec<f64> = (0..=len).map(|q| sweep[(first + q) % n]).collect();
            let Outcome::Iterate {
                x: xw,
                s,
                lambda: lw,
                iterations: used,
            } = sub.iterate(
                start,
                tolerance,
                WINDOW_MAX_ITER,
                Stop::Iterate { gap: WINDOW_GAP },
            )?
            else {
                return None;
            };
            iterations += used;
            let lo = if starts_path { 0 } else { MARGIN };
            let hi = if ends_path { len } else { len - MARGIN };
            for q in lo..=hi {
                x[(first + q) % n] = xw[q];
                pinned[(first + q) % n] = true;
            }
            for k in lo..hi {
                let j = (first + k) % nseg;
                for r in 0..per {
                    let (iw, ip) = (k * per + r, j * per + r);
                    active[ip] = lw[iw] > s[iw];
                    decided[ip] = true;
                    lambda[ip] = lw[iw];
                }
            }
            if !program.top.is_empty() {
                let (wbase, wff) = (len * per, sub.first_free());
                for q in lo.max(wff)..=hi {
                    let p = (first + q) % n;
                    if p >= ff {
                        let (iw, ip) = (wbase + q - wff, base + p - ff);
                        active[ip] = lw[iw] > s[iw];
                        decided[ip] = true;
                        lambda[ip] = lw[iw];
                    }
                }
            }
        }
        // The arcs between the windows again, from the windows' profiles; the
        // rows they hold tight are active.
        for p in ff..n {
            if !pinned[p] {
                x[p] = most[p];
            }
        }
        program.passes(&mut x, &most, Some(&pinned));
        sweep.copy_from_slice(&x);
    }
    let mut rows = vec![Row::default(); m];
    program.rows(&x, &mut rows, None);
    for (i, r) in rows.iter().enumerate() {
        if !decided[i] {
            active[i] = r.value >= -TIGHT * program.row_scale(i, r, &x);
        }
    }
    let guess = Guess { x, active, lambda };
    active_set::finish_from(program, guess, tolerance, (STEPS, PATIENCE), iterations)
}

/// The windows (first point, segments) round the capped points (sorted):
/// [`REACH`] points each side of every run, runs closer than twice that
/// merged; `None` where a closed lap's windows would meet round the loop
/// or a window is too short for its margins.
fn windows(capped: &[usize], n: usize, closed: bool) -> Option<Vec<(usize, usize)>> {
    if capped.is_empty() {
        return Some(Vec::new());
    }
    let join = 4 * REACH;
    // On a closed lap, start after the widest gap between capped points.
    let order: Vec<usize> = if closed {
        let k = capped.len();
        let gap = |i: usize| (capped[(i + 1) % k] + n - capped[i] - 1) % n + 1;
        let widest = (0..k).max_by_key(|&i| gap(i)).unwrap_or(0);
        if gap(widest) <= join + 1 {
            return None;
        }
        let start = (widest + 1) % k;
        let unrolled: Vec<usize> = (0..k)
            .map(|i| {
                let p = capped[(start + i) % k];
                if p < capped[start] {
                    p + n
                } else {
                    p
                }
            })
            .collect();
        unrolled
    } else {
        capped.to_vec()
    };
    let mut out = Vec::new();
    let mut run = (order[0], order[0]);
    let mut push = |(a, b): (usize, usize)| {
        if closed {
            let first = (a + n - REACH) % n;
            out.push((first, b - a + 2 * REACH));
        } else {
            let first = a.saturating_sub(REACH);
            let end = (b + REACH).min(n - 1);
            out.push((first, end - first));
        }
    };
    for &p in &order[1..] {
        if p - run.1 <= join {
            run.1 = p;
        } else {
            push(run);
            run = (p, p);
        }
    }
    push(run);
    if closed && out.iter().map(|w| w.1).sum::<usize>() >= n {
        return None;
    }
    if out.iter().any(|&(_, len)| len < 2 * MARGIN + 2) {
        return None;
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::{windows, REACH};

    #[test]
    fn windows_take_reach_points_each_side_and_merge_close_runs() {
        let r = REACH;
        // Open path of 200 points: runs at 50-52 and 60 merge, 150 alone.
        let w = windows(&[50, 51, 52, 60, 150], 200, false).unwrap();
        assert_eq!(w, vec![(50 - r, 10 + 2 * r), (150 - r, 2 * r)]);
        // Clamped at the ends.
        let w = windows(&[3, 195], 200, false).unwrap();
        assert_eq!(w, vec![(0, 3 + r), (195 - r, 4 + r)]);
        // A closed lap's window may wrap round point 0.
        let w = windows(&[2, 100, 198], 200, true).unwrap();
        assert_eq!(w, vec![(198 - r, 4 + 2 * r), (100 - r, 2 * r)]);
        // A closed lap whose windows would meet round the loop: none.
        assert!(windows(&(0..40).map(|i| 5 * i).collect::<Vec<_>>(), 200, true).is_none());
    }
}
