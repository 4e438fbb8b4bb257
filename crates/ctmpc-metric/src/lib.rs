//! # ctmpc-metric: discrete-time control contraction metrics
//!
//! The offline half of the method (paper Section IV): find polynomial matrix functions
//! `W(x) = M(x)^{-1} = sum_j W_j phi_j(x)` (symmetric `W_j`) and
//! `L(x) = K(x) W(x) = sum_j L_j psi_j(x)` such that the contraction LMI
//! (eq. tractable_con, Cor. cccontroller)
//!
//! ```text
//! [ W(x_+)                 A W(x) + B_u L(x) ]
//! [ (A W(x) + B_u L(x))^T  (1 - beta) W(x)   ]  >= eps I,     x_+ = f(x) + B_u u + B_nu nu,
//! ```
//!
//! and `w_lo I <= W <= w_hi I` hold on the state box and its image. Then `M` is a DCCM
//! and `K = L W^{-1}` a contracting differential feedback:
//! `(A + B_u K)^T M(x_+) (A + B_u K) <= (1 - beta) M(x)` (eq. pre ctr con).
//!
//! With [`Objective::L2Gain`] the LMI is the 4 x 4 block form of Cor. dd_synth
//! (eq. LMI_dd)
//!
//! ```text
//! [ W_+                  A W + B_u L   B_nu       0 ]
//! [ (A W + B_u L)^T      (1 - beta) W  0          W ]
//! [ B_nu^T               0             alpha^2 I  0 ]  >= 0,
//! [ 0                    W             0          I ]
//! ```
//!
//! minimising `alpha^2`, the incremental L2 gain from forecast error to tracking error
//! (Prop. dd_cc). Derivation check: with `Q = -I, S = 0, R = alpha^2 I` the dissipation
//! inequality (diff diss sub) reads
//! `diag((1 - beta) M - I, alpha^2 I) - [A_c, B_nu]^T M_+ [A_c, B_nu] >= 0`
//! (the proof of Cor. dd_synth prints `I + (1 - beta) M`, a sign slip); a Schur
//! complement on `M_+ = W_+^{-1}`, congruence with `diag(I, W, I)` and a Schur complement
//! on the `I` block (`(1 - beta) W - W W`) give exactly the printed eq. LMI_dd, which is
//! what [`synthesize`] imposes. It is not invariant under scaling of `W`, so its scale is
//! fixed by [`SynthesisSettings::w_lo`].
//!
//! # How
//! [`synthesize`] imposes the LMI at a tensor grid of states (plus user points), assembles
//! clarabel's conic form directly (one PSD triangle cone per block, `s = b - A z`), solves,
//! then checks the smallest eigenvalues on a grid at least 4 times finer and at random
//! points, adds violating points and re-solves (cutting planes). A metric whose
//! verification margin is negative is an error, never a result. The returned [`Metric`]
//! carries a [`SynthesisReport`] and round-trips through JSON bit for bit.
//!
//! # API for the layers above
//! - [`synthesize`]`(&plant, &settings) -> Result<Metric<N, M>, MetricError>` for any
//!   [`ctmpc_model::Plant`]; [`synthesize_lotka_volterra`]`()` for the paper's example;
//!   settings presets [`SynthesisSettings::lotka_volterra`] and
//!   [`SynthesisSettings::with_l2_gain`].
//! - [`synthesize_search`]`(&plant, &settings, &search, usable, &progress)` around it
//!   ([`BetaSearch`]): `beta = max` (the largest `beta` whose metric is *proven*, by a
//!   bracketing search; [`synthesize_max_beta`] for short), the degree ladder of `W`, the
//!   usable `beta` on a reference region ([`UsableRegion`], [`input_demand`]), and for a
//!   fixed `beta` that does not prove one [`MetricError::Diagnosed`] ([`Diagnosis`]: a
//!   proven smaller `beta`, the binding point, the advice that can help). Every attempt
//!   is in [`SynthesisReport::search`].
//! - Progress: [`synthesize_with_progress`], [`prove_with_progress`] and the search call a
//!   [`Progress`] with [`ProgressEvent`]s (rounds, proof cells, attempts).
//! - [`Metric::to_json`] / [`Metric::from_json`] to store and load the artifact;
//!   `metric.report` ([`SynthesisReport`]) holds `w_lo, w_hi, condition_number, alpha,
//!   margin, rounds, ...`.
//! - Evaluation, allocation-free: [`RiemannianMetric::w`], [`RiemannianMetric::dw`],
//!   [`RiemannianMetric::d2w`], [`RiemannianMetric::m`], [`RiemannianMetric::bounds`],
//!   [`RiemannianMetric::domain`], [`ContractionMetric::gain`] (`K = L W^{-1}`),
//!   [`ContractionMetric::beta`].
//!
//! The online layers see a metric through the traits [`RiemannianMetric`] and
//! [`ContractionMetric`]; [`Metric`] is the synthesised polynomial artifact and
//! [`ConstantMetric`] the constant one of a linear design.
//!
//! # Example
//! ```no_run
//! use ctmpc_metric::{synthesize_lotka_volterra, ContractionMetric, RiemannianMetric};
//! use nalgebra::vector;
//! let metric = synthesize_lotka_volterra()?;
//! let x = vector![1.0, 1.0];
//! let w = metric.w(&x);           // W(x)
//! let k = metric.gain(&x)?;       // K(x) = L(x) W(x)^{-1}
//! println!("{w} {k} {:?}", metric.report.as_ref().map(|r| r.condition_number));
//! # Ok::<(), ctmpc_metric::MetricError>(())
//! ```
//!
//! # Features
//! - `synthesis` (default): [`synthesize`] and the SDP stack it needs (clarabel, and
//!   `ctmpc-lapack` for its BLAS/LAPACK symbols). Without it the crate still has the metric
//!   types and traits, their evaluation, JSON loading, the sampled check [`sample_margin`]
//!   and the proof [`prove`]: what the geodesic and MPC layers need, without the SDP build.
#![deny(missing_docs)]

// clarabel's PSD cone needs BLAS/LAPACK symbols; this crate provides them in pure Rust.
#[cfg(feature = "synthesis")]
use ctmpc_lapack as _;

mod basis;
mod diagnosis;
mod error;
mod field;
mod grid;
mod metric;
mod poly;
mod progress;
mod proof;
mod report;
#[cfg(feature = "synthesis")]
mod sdp;
mod settings;
#[cfg(feature = "synthesis")]
mod synth;
mod verify;

#[cfg(all(test, feature = "synthesis"))]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests;

pub use basis::{Monomials, MAX_BASIS_LEN};
pub use diagnosis::{Advice, BindingPoint, Diagnosis, Uncontrollable};
pub use error::{BoundVerdict, MetricError};
pub use field::{ConstantMetric, ContractionMetric, MetricBounds, RiemannianMetric};
pub use grid::{random_points, tensor_grid, Sample};
pub use metric::{Metric, METRIC_FORMAT_VERSION};
pub use poly::PolyMatrix;
pub use progress::{NoProgress, Progress, ProgressEvent};
pub use proof::{
    plant_fingerprint, prove, prove_with_progress, ProofFailure, ProofOutcome, ProofPart,
    ProofReport, ProofSettings,
};
pub use report::{
    AttemptOutcome, BetaAttempt, RoundReport, SearchReport, SolveStatus, SynthesisReport,
};
pub use settings::{
    BetaSearch, BetaTarget, Objective, SolverSettings, SynthesisSettings, UsableRegion,
};
#[cfg(feature = "synthesis")]
pub use synth::{
    input_demand, synthesize, synthesize_lotka_volterra, synthesize_max_beta, synthesize_search,
    synthesize_with_progress,
};
pub use verify::{sample_margin, SampledMargin};
