//! TEMPORARY interface placeholder: replaced by the acquisition module.
use super::gp::Gp;
use serde::{Deserialize, Serialize};
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Acquisition {
    #[default]
    Ei,
    Nei,
    Random,
}
#[derive(Clone, Debug, Default)]
pub struct MaximizeSettings {
    pub raw_samples: usize,
}
pub struct Proposal {
    pub x: Vec<f64>,
    pub value: f64,
}
pub fn maximize(
    _gp: &Gp,
    _a: Acquisition,
    _best: f64,
    dim: usize,
    rng: &mut impl rand::Rng,
    _s: &MaximizeSettings,
) -> Proposal {
    Proposal {
        x: (0..dim).map(|_| rng.random::<f64>()).collect(),
        value: 0.0,
    }
}
