//! The buffers a solve writes (kept per thread between solves of one size),
//! the Newton work and the iterate.

use super::band::BandCholesky;
use super::cones::Scaling;
/// Variables plus rows of the largest program whose buffers a thread
/// keeps (about 15 MB of them; N = 3000 is about 42 000 with the plain
/// car, 51 000 with the GT preset).
pub(super) const KEEP_BUFFERS_UP_TO: usize = 64_000;

thread_local! {
    /// The buffers of the last banded solve on this thread ([`Program::solve`]).
    pub(super) static BUFFERS: std::cell::RefCell<Option<Buffers>> = const { std::cell::RefCell::new(None) };
}

/// Everything a solve of one size writes: the factor, the scaling, the
/// Newton work and the iterate with its residuals.
pub(super) struct Buffers {
    pub(super) chol: BandCholesky,
    pub(super) scaling: Scaling,
    pub(super) work: Work,
    pub(super) x: Vec<f64>,
    pub(super) s: Vec<f64>,
    pub(super) z: Vec<f64>,
    pub(super) rx: Vec<f64>,
    pub(super) rz: Vec<f64>,
}

/// Work vectors of an iteration.
pub(super) struct Work {
    pub(super) bx: Vec<f64>,
    pub(super) bz: Vec<f64>,
    pub(super) ds_rhs: Vec<f64>,
    pub(super) lsq: Vec<f64>,
    pub(super) u: Vec<f64>,
    pub(super) dx: Vec<f64>,
    pub(super) dz: Vec<f64>,
    pub(super) ds: Vec<f64>,
    pub(super) tmp_x: Vec<f64>,
    pub(super) tmp_s: Vec<f64>,
    pub(super) tmp_z: Vec<f64>,
    pub(super) keep: Kept,
}

/// A direction and its right-hand sides, kept across a refinement step.
#[derive(Default)]
pub(super) struct Kept {
    pub(super) dx: Vec<f64>,
    pub(super) dz: Vec<f64>,
    pub(super) ds: Vec<f64>,
    pub(super) bx: Vec<f64>,
    pub(super) bz: Vec<f64>,
    pub(super) ds_rhs: Vec<f64>,
}

impl Work {
    pub(super) fn new(n: usize, m: usize) -> Work {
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
pub(crate) fn bucket_starts(keys: &[usize], n: usize) -> Vec<usize> {
    let mut start = vec![0usize; n + 1];
    for &k in keys {
        start[k + 1] += 1;
    }
    for b in 0..n {
        start[b + 1] += start[b];
    }
    start
}
