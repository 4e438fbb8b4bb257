//! The error type of `ctmpc-mpc`.

use ctmpc_geodesic::GeodesicError;
use ctmpc_metric::MetricError;
use ctmpc_model::ModelError;

/// Faults of the MPC layer: bad input from the caller, or a failure of a lower layer that
/// the controller cannot turn into a status. Not converging, an infeasible horizon problem
/// or a used-up budget are *not* errors: they are [`crate::Status`] values in the
/// [`crate::StepReport`], with the fallback input applied.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MpcError {
    /// The settings cannot work.
    #[error("invalid MPC setting `{name}` = {value}: {reason}")]
    InvalidSettings {
        /// The setting's name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is required of it.
        reason: &'static str,
    },
    /// The forecast or the reference window is shorter than the horizon needs.
    #[error("{what} holds {got} values but the horizon N = {horizon} needs {needed}; supply a longer one or shorten the horizon")]
    TooShort {
        /// Which sequence (`forecast` or `reference window`).
        what: &'static str,
        /// The horizon `N`.
        horizon: usize,
        /// The number of values needed.
        needed: usize,
        /// The number supplied.
        got: usize,
    },
    /// A NaN or an infinity in the caller's data.
    #[error("{what} (element {index}, component {component}) is {value}, not a finite number; check the caller's data")]
    NonFinite {
        /// What was being read.
        what: &'static str,
        /// The index in the sequence (0 for a single vector).
        index: usize,
        /// The component.
        component: usize,
        /// Its value.
        value: f64,
    },
    /// A state lies outside the box on which the metric is certified, where the Riemannian
    /// distance is not defined.
    #[error("{what} (element {index}) component {component} = {value} is outside the metric's certified domain [{lo}, {hi}]; keep states inside the domain or use a metric certified on a larger box")]
    OutsideMetricDomain {
        /// Which state (`measured state` or `reference state`).
        what: &'static str,
        /// The index in the sequence (0 for the measured state).
        index: usize,
        /// The offending component.
        component: usize,
        /// Its value.
        value: f64,
        /// Lower bound of the domain in that component.
        lo: f64,
        /// Upper bound of the domain in that component.
        hi: f64,
    },
    /// Why a step fell back when no lower layer failed: the SQP ended without a solution
    /// (kept as [`crate::Controller::fallback_cause`], the record's `note`; not returned
    /// by `step`).
    #[error("horizon problem not solved ({status}) after {iterations} SQP iteration(s): {detail}; KKT residual {kkt:.3e}")]
    NotSolved {
        /// The step's status (`qp_failed`, `line_search_failed`, `max_iterations`,
        /// `time_budget`).
        status: &'static str,
        /// SQP iterations made.
        iterations: usize,
        /// The QP status when a QP failed, and the most violated row at the last iterate
        /// (contraction stage, state bound, input bound) with its violation.
        detail: String,
        /// The KKT residual at the last iterate.
        kkt: f64,
    },
    /// An error from the geodesic layer (geodesic solve or contracting feedback).
    #[error(transparent)]
    Geodesic(#[from] GeodesicError),
    /// An error from the metric layer.
    #[error(transparent)]
    Metric(#[from] MetricError),
    /// An error from the plant layer.
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// Check that every component of `z` is finite.
///
/// # Errors
/// [`MpcError::NonFinite`] naming the first offending component.
pub(crate) fn check_finite<const D: usize>(
    what: &'static str,
    index: usize,
    z: &nalgebra::SVector<f64, D>,
) -> Result<(), MpcError> {
    match z.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(component) => Err(MpcError::NonFinite {
            what,
            index,
            component,
            value: z[component],
        }),
    }
}

/// Check that `x` lies in the metric's domain (where the Riemannian distance is defined).
///
/// # Errors
/// [`MpcError::OutsideMetricDomain`] naming the first component outside.
pub(crate) fn in_domain<const N: usize>(
    domain: &ctmpc_model::BoxSet<N>,
    what: &'static str,
    index: usize,
    x: &nalgebra::SVector<f64, N>,
) -> Result<(), MpcError> {
    for r in 0..N {
        if x[r] < domain.lo()[r] || x[r] > domain.hi()[r] {
            return Err(MpcError::OutsideMetricDomain {
                what,
                index,
                component: r,
                value: x[r],
                lo: domain.lo()[r],
                hi: domain.hi()[r],
            });
        }
    }
    Ok(())
}
