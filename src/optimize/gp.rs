//! TEMPORARY interface placeholder: replaced by the Gaussian process module.
#[derive(Debug, Clone, thiserror::Error)]
#[error("gp not available")]
pub struct GpError;
#[derive(Clone, Debug, Default)]
pub struct GpSettings {
    pub noise_floor: f64,
}
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Hyperparameters;
pub struct Gp;
impl Gp {
    pub fn fit(
        _x: &[Vec<f64>],
        _y: &[f64],
        _s: &GpSettings,
        _w: Option<&Hyperparameters>,
    ) -> Result<Gp, GpError> {
        Err(GpError)
    }
    pub fn hyperparameters(&self) -> &Hyperparameters {
        &Hyperparameters
    }
}
