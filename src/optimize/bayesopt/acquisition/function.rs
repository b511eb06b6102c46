//! The acquisition-function trait.

/// A function of a point of the unit box `[0, 1]^d` that the maximiser
/// makes as large as possible (BoTorch's `AcquisitionFunction.forward`).
/// The built-in ones work in log space (ln EI, ln NEI, plus ln P(feasible)),
/// which stays finite and smooth far from the incumbent; [`value`] gives the
/// acquisition in its own units (EI in seconds) for the record.
///
/// It is `Sync`: the maximiser scores the raw samples and runs its
/// L-BFGS starts on both cores.
///
/// [`value`]: AcquisitionFunction::value
pub trait AcquisitionFunction: Sync {
    /// The maximised quantity at `x`; −∞ where the acquisition is zero.
    fn forward(&self, x: &[f64]) -> f64;

    /// [`AcquisitionFunction::forward`] and its gradient in `x`; `None`
    /// where it is −∞ or has no gradient (the maximiser then keeps the point
    /// it started from).
    fn forward_with_gradient(&self, x: &[f64]) -> Option<(f64, Vec<f64>)>;

    /// [`AcquisitionFunction::forward`] at many points (the maximiser's raw
    /// samples); the default loops, the GP-based ones evaluate the posterior
    /// of all points in one matrix product.
    fn forward_batch(&self, xs: &[Vec<f64>]) -> Vec<f64> {
        xs.iter().map(|x| self.forward(x)).collect()
    }

    /// The acquisition at `x` in its own units, as recorded with the
    /// candidate (EI and NEI in seconds); by default `forward`.
    fn value(&self, x: &[f64]) -> f64 {
        self.forward(x)
    }
}

impl<A: AcquisitionFunction + ?Sized> AcquisitionFunction for Box<A> {
    fn forward(&self, x: &[f64]) -> f64 {
        (**self).forward(x)
    }

    fn forward_with_gradient(&self, x: &[f64]) -> Option<(f64, Vec<f64>)> {
        (**self).forward_with_gradient(x)
    }

    fn forward_batch(&self, xs: &[Vec<f64>]) -> Vec<f64> {
        (**self).forward_batch(xs)
    }

    fn value(&self, x: &[f64]) -> f64 {
        (**self).value(x)
    }
}
