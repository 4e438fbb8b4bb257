//! The error type of `ctmpc-geodesic`.

use ctmpc_metric::MetricError;

/// Which endpoint of the geodesic an error refers to. The path runs from
/// `gamma(0) = x*` (the reference) to `gamma(1) = x` (the state).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Endpoint {
    /// `gamma(0) = x*`, the reference state.
    Reference,
    /// `gamma(1) = x`, the current (or predicted) state.
    State,
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Endpoint::Reference => write!(f, "reference x* = gamma(0)"),
            Endpoint::State => write!(f, "state x = gamma(1)"),
        }
    }
}

/// What can go wrong in a geodesic solve or a feedback evaluation.
///
/// Non-convergence within the iteration cap is *not* an error: it is a
/// [`crate::GeodesicStatus`] in the report, with the best path found.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GeodesicError {
    /// Settings that cannot work.
    #[error("invalid geodesic settings: `{field}` = {value}: {reason}")]
    InvalidSettings {
        /// The offending field of [`crate::GeodesicSettings`].
        field: &'static str,
        /// Its value (as a number).
        value: f64,
        /// What to change.
        reason: &'static str,
    },
    /// An input vector has a NaN or infinite component.
    #[error("{what} has a non-finite component {index} = {value}; pass finite values")]
    NonFinite {
        /// Which input (`"x"`, `"x_star"`, `"u_star"`).
        what: &'static str,
        /// The component.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// An endpoint lies outside the metric's certified domain, where `W` may be indefinite.
    #[error("{endpoint} component {index} = {value} lies outside the metric's domain [{lo}, {hi}]; project it onto the domain first or synthesise the metric on a larger box")]
    OutsideDomain {
        /// Which endpoint.
        endpoint: Endpoint,
        /// The component.
        index: usize,
        /// Its value.
        value: f64,
        /// Lower bound of the domain in this component.
        lo: f64,
        /// Upper bound of the domain in this component.
        hi: f64,
    },
    /// `W(gamma(s))` is not positive definite (or not finite) at an interpolation node of
    /// the straight-line initial path, which lies inside the certified domain: the metric
    /// is broken there.
    #[error("W is not positive definite at path node {node} (s = {s}, x = {point:?}) inside the metric's domain; the metric is not valid there (re-synthesise or shrink its domain)")]
    NotPositiveDefinite {
        /// Index of the interpolation node.
        node: usize,
        /// The path parameter `s` of the node.
        s: f64,
        /// The point `gamma(s)`.
        point: Vec<f64>,
    },
    /// The differential gain `K(gamma(s))` was not finite at a quadrature node.
    #[error(
        "the gain K is not finite at quadrature node {node} (s = {s}); check the metric's L(x)"
    )]
    NonFiniteGain {
        /// Index of the quadrature node.
        node: usize,
        /// The path parameter `s` of the node.
        s: f64,
    },
    /// An error from the metric layer.
    #[error(transparent)]
    Metric(#[from] MetricError),
}
