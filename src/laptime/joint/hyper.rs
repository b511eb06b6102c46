//! Second-order forward-mode automatic differentiation over the six local
//! variables of one segment of the joint program: (S'_x, S'_y, S''_x,
//! S''_y, b_j, b_{j+1}).

use super::super::dynamics::Scalar;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// Local variables of a segment.
pub(super) const NV: usize = 6;

/// A value with its gradient and Hessian with respect to the [`NV`] local
/// variables.
#[derive(Clone, Copy, Debug)]
pub(super) struct Hyper<const N: usize = NV> {
    /// The value.
    pub v: f64,
    /// Its gradient.
    pub g: [f64; N],
    /// Its Hessian (symmetric, stored whole).
    pub h: [[f64; N]; N],
}

impl<const N: usize> Hyper<N> {
    /// The k-th local variable with value v.
    pub fn var(v: f64, k: usize) -> Hyper<N> {
        let mut x = Hyper::from(v);
        x.g[k] = 1.0;
        x
    }

    /// f(self) by the chain rule, with f(v), f'(v) and f''(v).
    fn unary(self, f: f64, df: f64, ddf: f64) -> Hyper<N> {
        let mut out = Hyper::from(f);
        for a in 0..N {
            out.g[a] = df * self.g[a];
            for b in 0..N {
                out.h[a][b] = df * self.h[a][b] + ddf * self.g[a] * self.g[b];
            }
        }
        out
    }

    /// The square root (a positive argument).
    pub fn sqrt(self) -> Hyper<N> {
        let r = self.v.sqrt();
        self.unary(r, 0.5 / r, -0.25 / (r * self.v))
    }

    fn recip(self) -> Hyper<N> {
        let r = 1.0 / self.v;
        self.unary(r, -r * r, 2.0 * r * r * r)
    }
}

impl Hyper<4> {
    /// The same number over the six local variables, the first four of
    /// which are this one's.
    pub fn lift(self) -> Hyper<NV> {
        let mut out = Hyper::<NV>::from(self.v);
        for a in 0..4 {
            out.g[a] = self.g[a];
            for b in 0..4 {
                out.h[a][b] = self.h[a][b];
            }
        }
        out
    }
}

impl<const N: usize> From<f64> for Hyper<N> {
    fn from(v: f64) -> Hyper<N> {
        Hyper {
            v,
            g: [0.0; N],
            h: [[0.0; N]; N],
        }
    }
}

impl<const N: usize> Add for Hyper<N> {
    type Output = Hyper<N>;
    fn add(mut self, o: Hyper<N>) -> Hyper<N> {
        self.v += o.v;
        for a in 0..N {
            self.g[a] += o.g[a];
            for b in 0..N {
                self.h[a][b] += o.h[a][b];
            }
        }
        self
    }
}

impl<const N: usize> Sub for Hyper<N> {
    type Output = Hyper<N>;
    fn sub(self, o: Hyper<N>) -> Hyper<N> {
        self + (-o)
    }
}

impl<const N: usize> Neg for Hyper<N> {
    type Output = Hyper<N>;
    fn neg(mut self) -> Hyper<N> {
        self.v = -self.v;
        for a in 0..N {
            self.g[a] = -self.g[a];
            for b in 0..N {
                self.h[a][b] = -self.h[a][b];
            }
        }
        self
    }
}

// The product and quotient rules mix the operators.
#[allow(clippy::suspicious_arithmetic_impl)]
impl<const N: usize> Mul for Hyper<N> {
    type Output = Hyper<N>;
    fn mul(self, o: Hyper<N>) -> Hyper<N> {
        let mut out = Hyper::from(self.v * o.v);
        for a in 0..N {
            out.g[a] = self.g[a] * o.v + self.v * o.g[a];
            for b in 0..N {
                out.h[a][b] = self.h[a][b] * o.v
                    + self.v * o.h[a][b]
                    + self.g[a] * o.g[b]
                    + o.g[a] * self.g[b];
            }
        }
        out
    }
}

#[allow(clippy::suspicious_arithmetic_impl)]
impl<const N: usize> Div for Hyper<N> {
    type Output = Hyper<N>;
    fn div(self, o: Hyper<N>) -> Hyper<N> {
        self * o.recip()
    }
}

impl<const N: usize> Scalar for Hyper<N> {
    fn hypot(self, other: Hyper<N>) -> Hyper<N> {
        (self * self + other * other).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// f(x) = sqrt(x0 x1 + x2^2) / (x3 - x4 x5): the gradient and Hessian
    /// against central differences of the value.
    #[test]
    fn the_gradient_and_hessian_match_finite_differences() {
        let f = |x: [Hyper; NV]| (x[0] * x[1] + x[2] * x[2]).sqrt() / (x[3] - x[4] * x[5]);
        let at = [0.7, 1.3, -0.4, 2.0, 0.3, 0.9];
        let vars: [Hyper; NV] = std::array::from_fn(|k| Hyper::var(at[k], k));
        let y = f(vars);
        let value = |x: [f64; NV]| f(x.map(Hyper::from)).v;
        let h = 1e-4;
        for a in 0..NV {
            let mut p = at;
            p[a] += h;
            let mut m = at;
            m[a] -= h;
            let fd = (value(p) - value(m)) / (2.0 * h);
            assert!(
                (fd - y.g[a]).abs() < 1e-7,
                "gradient {a}: {} vs {fd}",
                y.g[a]
            );
            for b in 0..NV {
                let shift = |x: &mut [f64; NV], sa: f64, sb: f64| {
                    x[a] += sa * h;
                    x[b] += sb * h;
                };
                let mut pp = at;
                shift(&mut pp, 1.0, 1.0);
                let mut pm = at;
                shift(&mut pm, 1.0, -1.0);
                let mut mp = at;
                shift(&mut mp, -1.0, 1.0);
                let mut mm = at;
                shift(&mut mm, -1.0, -1.0);
                let fd = (value(pp) - value(pm) - value(mp) + value(mm)) / (4.0 * h * h);
                assert!(
                    (fd - y.h[a][b]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "hessian {a} {b}: {} vs {fd}",
                    y.h[a][b]
                );
            }
        }
    }
}
