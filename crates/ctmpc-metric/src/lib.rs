//! # ctmpc-metric: discrete-time control contraction metrics
//!
//! The offline half of the method (paper Section IV): find polynomial matrix functions
//! `W(x) = M(x)^{-1}` and `L(x) = K(x) W(x)` such that the contraction LMI
//! (eq. tractable_con)
//!
//! ```text
//! [ W(x_+)                 A W(x) + B_u L(x) ]
//! [ (A W(x) + B_u L(x))^T  (1 - beta) W(x)   ]  > 0
//! ```
//!
//! holds on the state box, optionally with the L2-gain LMI of Cor. dd_synth (eq. LMI_dd).
//! Then `M` is a DCCM and `K = L W^{-1}` a contracting differential feedback
//! (Cor. cccontroller).
//!
//! The online layers see a metric through the traits [`RiemannianMetric`] and
//! [`ContractionMetric`]; [`Metric`] is the synthesised polynomial artifact and
//! [`ConstantMetric`] the constant one of a linear design.
#![deny(missing_docs)]

mod basis;
mod error;
mod field;
mod metric;
mod poly;

pub use basis::Monomials;
pub use error::MetricError;
pub use field::{ConstantMetric, ContractionMetric, MetricBounds, RiemannianMetric};
pub use metric::{Metric, METRIC_FORMAT_VERSION};
pub use poly::PolyMatrix;
