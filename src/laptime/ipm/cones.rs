//! The cones of a program and their Nesterov-Todd scaling: the step to a
//! cone's boundary, the scaling W of each second-order cone, its products.

use super::band::norm;
/// The cones of a program: `nlin` nonnegative rows, then `nsoc`
/// second-order cones of dimension 3.
#[derive(Clone, Copy, PartialEq)]
pub(super) struct Cones {
    pub(super) nlin: usize,
    pub(super) nsoc: usize,
}

impl Cones {
    /// out = u o v (the Jordan product of every cone).
    pub(super) fn jordan(&self, u: &[f64], v: &[f64], out: &mut [f64]) {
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
    pub(super) fn add_identity(&self, t: f64, u: &mut [f64]) {
        let l = self.nlin;
        u[..l].iter_mut().for_each(|v| *v += t);
        u[l..].chunks_exact_mut(3).for_each(|c| c[0] += t);
    }

    /// Moves u into the interior of the cones where it is not: u + (1 + t) e
    /// with t the most negative eigenvalue (CVXOPT's start).
    pub(super) fn shift_inside(&self, u: &mut [f64]) {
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
    pub(super) fn max_step(&self, s: &[f64], ds: &[f64], z: &[f64], dz: &[f64], limit: f64) -> f64 {
        let primal = self.max_step_one(s, ds, limit);
        self.max_step_one(z, dz, primal.min(limit)).min(primal)
    }

    /// The largest step alpha with u + alpha du in the cones where it is
    /// below `limit` (infinite where none binds before `limit`). A cone that
    /// still holds the point at the smallest step so far cannot bind before
    /// it (the cone is convex): only the others take the root of their
    /// quadratic.
    pub(super) fn max_step_one(&self, u: &[f64], du: &[f64], limit: f64) -> f64 {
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
pub(super) fn soc_step(u: &[f64], du: &[f64]) -> f64 {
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
pub(super) fn cone_w(c: &ConeW, v: [f64; 3]) -> [f64; 3] {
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
pub(super) fn cone_winv(c: &ConeW, v: [f64; 3]) -> [f64; 3] {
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
pub(super) fn cone_winv2(c: &ConeW, v: [f64; 3]) -> [f64; 3] {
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
pub(super) fn jordan3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2],
        a[0] * b[1] + b[0] * a[1],
        a[0] * b[2] + b[0] * a[2],
    ]
}

/// x with a o x = d for one cone, a inside it, given 1 / det(a) and 1 / a_0.
#[inline(always)]
pub(super) fn jordan_div3(a: &[f64], inv: &[f64; 2], b: &[f64]) -> [f64; 3] {
    let x0 = (a[0] * b[0] - a[1] * b[1] - a[2] * b[2]) * inv[0];
    [x0, (b[1] - a[1] * x0) * inv[1], (b[2] - a[2] * x0) * inv[1]]
}

/// The Nesterov-Todd scaling W of every cone at (s, z), and lambda = W z.
/// A nonnegative row's W is sqrt(s / z); a cone's is
/// eta [w0 w1'; w1 I + w1 w1'/(1 + w0)] with wbar = (w0, w1) a unit
/// hyperbolic vector (w0^2 - |w1|^2 = 1).
pub(super) struct Scaling {
    pub(super) cones: Cones,
    /// W of every nonnegative row.
    pub(super) w: Vec<f64>,
    pub(super) lambda: Vec<f64>,
    /// W of every cone, with its inverses precomputed (the Newton solves
    /// multiply where they would divide).
    pub(super) cone: Vec<ConeW>,
    /// Per cone: 1 / det(lambda) and 1 / lambda_0 (the Jordan division).
    pub(super) lambda_inv: Vec<[f64; 2]>,
    /// Per nonnegative row: 1 / W^2 and 1 / lambda.
    pub(super) lin_inv: Vec<[f64; 2]>,
}

/// The Nesterov-Todd scaling of one cone: wbar, eta and the inverses the
/// products with W, W^-1 and W^-2 use.
#[derive(Clone, Copy, Default)]
pub(super) struct ConeW {
    pub(super) w: [f64; 3],
    pub(super) eta: f64,
    pub(super) inv_eta: f64,
    pub(super) inv_eta2: f64,
    pub(super) inv_1pw0: f64,
}

impl ConeW {
    pub(super) fn new(w: [f64; 3], eta: f64) -> ConeW {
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
pub(super) enum Power {
    W,
    WInv,
}

impl Scaling {
    pub(super) fn new(cones: Cones) -> Scaling {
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
    pub(super) fn update(&mut self, s: &[f64], z: &[f64]) -> bool {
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

    pub(super) fn apply(&self, v: &[f64], out: &mut [f64], power: Power) {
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
    pub(super) fn corrector_rhs(
        &self,
        ds: &[f64],
        dz: &[f64],
        lsq: &[f64],
        t: f64,
        out: &mut [f64],
    ) {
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
    pub(super) fn winv2_lin(&self, r: usize) -> f64 {
        self.lin_inv[r][0]
    }

    /// The six entries (00, 11, 22, 01, 02, 12) of cone k's W^-2.
    pub(super) fn winv2_cone(&self, k: usize) -> [f64; 6] {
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
