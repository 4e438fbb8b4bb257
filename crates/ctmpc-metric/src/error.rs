//! The error type of `ctmpc-metric`.

use ctmpc_model::ModelError;

/// What can go wrong in metric evaluation or synthesis.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MetricError {
    /// Settings that cannot work (bad degree, basis variables, grid, bounds, rate).
    #[error("invalid metric settings: {0}")]
    InvalidSettings(String),
    /// The dual metric `W(x)` is not positive definite at a point (outside the certified
    /// domain, or a bad metric file).
    #[error("W(x) is not positive definite at x = {point:?}; evaluate only inside the certified domain {domain}")]
    NotPositiveDefinite {
        /// The point.
        point: Vec<f64>,
        /// The certified domain, for the message.
        domain: String,
    },
    /// A coefficient array had the wrong length.
    #[error("{what}: expected {expected} coefficients, got {got}")]
    DimensionMismatch {
        /// What was being built.
        what: &'static str,
        /// Required length.
        expected: usize,
        /// Supplied length.
        got: usize,
    },
    /// An error from the plant layer.
    #[error(transparent)]
    Model(#[from] ModelError),
}
