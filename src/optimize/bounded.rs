//! Minimisation of a smooth function over a box by projected L-BFGS: the
//! GP's hyperparameter fits, the acquisition maximiser and the
//! minimum-time line all use it.

use std::collections::VecDeque;

/// Result of [`minimize_box`] and [`minimize_box_observed`].
#[derive(Clone, Debug)]
pub struct BoxMinimum {
    /// Best point found, inside the box.
    pub x: Vec<f64>,
    /// Objective at `x` (`+∞` if the start could not be evaluated).
    pub value: f64,
    /// Iterations taken.
    pub iterations: usize,
}

/// Minimises a smooth `f` (returning value and gradient, or `None` where it is
/// undefined) over the box `[lower, upper]` by projected L-BFGS (memory 8) with
/// an Armijo backtracking search along the projected path. Monotone: the
/// result is never worse than the projected start.
///
/// Reference: R. H. Byrd, P. Lu, J. Nocedal and C. Zhu, "A limited memory
/// algorithm for bound constrained optimization", SIAM J. Sci. Comput. 1995
/// (simplified: free-variable two-loop recursion instead of the Cauchy point).
pub fn minimize_box<F>(
    f: F,
    x0: &[f64],
    lower: &[f64],
    upper: &[f64],
    max_iters: usize,
) -> BoxMinimum
where
    F: FnMut(&[f64]) -> Option<(f64, Vec<f64>)>,
{
    minimize_box_observed(f, x0, lower, upper, max_iters, 8, &mut |_, _, _| true)
}

/// [`minimize_box`] with `memory` correction pairs and an observer called
/// after every accepted iteration with its number, the point and the value;
/// the observer returns `false` to stop (cancel, time limit).
pub fn minimize_box_observed<F>(
    mut f: F,
    x0: &[f64],
    lower: &[f64],
    upper: &[f64],
    max_iters: usize,
    memory: usize,
    observer: &mut dyn FnMut(usize, &[f64], f64) -> bool,
) -> BoxMinimum
where
    F: FnMut(&[f64]) -> Option<(f64, Vec<f64>)>,
{
    let project = |x: &mut [f64]| {
        for ((v, lo), hi) in x.iter_mut().zip(lower).zip(upper) {
            *v = v.clamp(*lo, *hi);
        }
    };
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>();
    let mut eval = |x: &[f64]| match f(x) {
        Some((v, g)) if v.is_finite() && g.iter().all(|g| g.is_finite()) => Some((v, g)),
        _ => None,
    };

    let mut x = x0.to_vec();
    project(&mut x);
    let Some((mut fx, mut g)) = eval(&x) else {
        return BoxMinimum {
            x,
            value: f64::INFINITY,
            iterations: 0,
        };
    };
    let mut hist: VecDeque<(Vec<f64>, Vec<f64>, f64)> = VecDeque::new();
    let mut iterations = 0;
    while iterations < max_iters {
        iterations += 1;
        let free: Vec<bool> = (0..x.len())
            .map(|i| !((x[i] <= lower[i] && g[i] > 0.0) || (x[i] >= upper[i] && g[i] < 0.0)))
            .collect();
        let pg = (0..x.len())
            .map(|i| ((x[i] - g[i]).clamp(lower[i], upper[i]) - x[i]).abs())
            .fold(0.0, f64::max);
        if pg <= 1e-9 * (1.0 + fx.abs()) {
            break;
        }
        let gf: Vec<f64> = g
            .iter()
            .zip(&free)
            .map(|(g, &fr)| if fr { *g } else { 0.0 })
            .collect();
        // L-BFGS two-loop recursion (Nocedal & Wright, alg. 7.4).
        let mut q = gf.clone();
        let mut alphas = Vec::with_capacity(hist.len());
        for (s, y, rho) in hist.iter().rev() {
            let a = rho * dot(s, &q);
            for (qi, yi) in q.iter_mut().zip(y) {
                *qi -= a * yi;
            }
            alphas.push(a);
        }
        if let Some((s, y, _)) = hist.back() {
            let gamma = dot(s, y) / dot(y, y);
            q.iter_mut().for_each(|v| *v *= gamma);
        }
        for ((s, y, rho), a) in hist.iter().zip(alphas.iter().rev()) {
            let b = rho * dot(y, &q);
            for (qi, si) in q.iter_mut().zip(s) {
                *qi += (a - b) * si;
            }
        }
        let mut dir: Vec<f64> = q
            .iter()
            .zip(&free)
            .map(|(v, &fr)| if fr { -v } else { 0.0 })
            .collect();
        if dot(&dir, &g) >= 0.0 {
            hist.clear();
            dir = gf.iter().map(|v| -v).collect();
        }
        if hist.is_empty() {
            let big = dir.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if big > 1.0 {
                dir.iter_mut().for_each(|v| *v /= big);
            }
        }
        let mut t = 1.0;
        let mut accepted = None;
        for _ in 0..40 {
            let mut xn: Vec<f64> = x.iter().zip(&dir).map(|(a, b)| a + t * b).collect();
            project(&mut xn);
            let step: Vec<f64> = xn.iter().zip(&x).map(|(a, b)| a - b).collect();
            let decrease = dot(&g, &step);
            if decrease >= 0.0 {
                break;
            }
            if let Some((fnew, gnew)) = eval(&xn) {
                if fnew <= fx + 1e-4 * decrease {
                    accepted = Some((xn, fnew, gnew, step));
                    break;
                }
            }
            t *= 0.5;
        }
        let Some((xn, fnew, gnew, s)) = accepted else {
            if hist.is_empty() {
                break;
            }
            hist.clear();
            continue;
        };
        let yv: Vec<f64> = gnew.iter().zip(&g).map(|(a, b)| a - b).collect();
        let sy = dot(&s, &yv);
        if sy > 1e-12 * dot(&s, &s).sqrt() * dot(&yv, &yv).sqrt() && sy > 0.0 {
            if hist.len() == memory {
                hist.pop_front();
            }
            hist.push_back((s, yv, 1.0 / sy));
        }
        let df = fx - fnew;
        x = xn;
        fx = fnew;
        g = gnew;
        if !observer(iterations, &x, fx) {
            break;
        }
        if df <= 1e-12 * (1.0 + fx.abs()) {
            break;
        }
    }
    BoxMinimum {
        x,
        value: fx,
        iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_minimiser_solves_a_bounded_rosenbrock() {
        let f = |x: &[f64]| {
            let (a, b) = (x[0], x[1]);
            Some((
                (1.0 - a).powi(2) + 100.0 * (b - a * a).powi(2),
                vec![
                    -2.0 * (1.0 - a) - 400.0 * a * (b - a * a),
                    200.0 * (b - a * a),
                ],
            ))
        };
        let m = minimize_box(f, &[-1.2, 1.0], &[-2.0, -2.0], &[2.0, 2.0], 500);
        assert!(
            (m.x[0] - 1.0).abs() < 1e-4 && (m.x[1] - 1.0).abs() < 1e-4,
            "{:?}",
            m.x
        );
        // With the optimum cut off by the box the answer sits on the bound.
        let m = minimize_box(f, &[-1.2, 1.0], &[-2.0, -2.0], &[0.5, 2.0], 500);
        assert!(
            (m.x[0] - 0.5).abs() < 1e-6 && (m.x[1] - 0.25).abs() < 1e-4,
            "{:?}",
            m.x
        );
    }
}
