//! The synthesised metric artifact: `W(x)`, `L(x)`, `beta`, bounds and the report.

use ctmpc_model::BoxSet;
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::{
    ContractionMetric, MetricBounds, MetricError, PolyMatrix, ProofReport, RiemannianMetric,
    SynthesisReport,
};

/// The format version written into every metric file.
pub const METRIC_FORMAT_VERSION: u32 = 1;

/// A polynomial discrete-time control contraction metric (Corollary cccontroller):
/// `W(x) = sum_j W_j phi_j(x)`, `L(x) = sum_j L_j psi_j(x)`, `M = W^{-1}`,
/// `K = L W^{-1}`, certified on `domain` with rate `beta`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Metric<const N: usize, const M: usize> {
    /// Format version ([`METRIC_FORMAT_VERSION`]).
    pub version: u32,
    /// The dual metric `W(x)`.
    pub w: PolyMatrix<N, N>,
    /// `L(x) = K(x) W(x)`.
    pub l: PolyMatrix<M, N>,
    /// Contraction rate `beta`.
    pub beta: f64,
    /// The box on which the metric is certified.
    pub domain: BoxSet<N>,
    /// Bounds `w_lo I <= W(x) <= w_hi I` on the domain.
    pub w_lo: f64,
    /// See `w_lo`.
    pub w_hi: f64,
    /// The L2 gain `alpha` of Cor. dd_synth (eq. LMI_dd) certified for the gain
    /// `K = L W^{-1}`, when known (see [`SynthesisReport::alpha`]).
    pub alpha: Option<f64>,
    /// What the synthesis did and sampled; `None` for a metric built by hand.
    #[serde(default)]
    pub report: Option<SynthesisReport>,
    /// The proof on the whole box ([`crate::prove`]); `None` for a metric that was only
    /// sampled.
    #[serde(default)]
    pub proof: Option<ProofReport>,
}

impl<const N: usize, const M: usize> Metric<N, M> {
    /// A metric from its parts.
    ///
    /// # Errors
    /// [`MetricError::InvalidSettings`] for a basis of the wrong state dimension, `beta`
    /// outside `(0, 1]` or bounds that are not `0 < w_lo <= w_hi`.
    pub fn new(
        w: PolyMatrix<N, N>,
        l: PolyMatrix<M, N>,
        beta: f64,
        domain: BoxSet<N>,
        w_lo: f64,
        w_hi: f64,
    ) -> Result<Self, MetricError> {
        if w.basis().n_states() != N || l.basis().n_states() != N {
            return Err(MetricError::InvalidSettings(format!(
                "bases must be over {N} states"
            )));
        }
        if !(beta > 0.0 && beta <= 1.0) {
            return Err(MetricError::InvalidSettings(format!(
                "beta = {beta} must lie in (0, 1]"
            )));
        }
        if !(w_lo > 0.0 && w_lo <= w_hi && w_hi.is_finite()) {
            return Err(MetricError::InvalidSettings(format!(
                "bounds need 0 < w_lo <= w_hi, got w_lo = {w_lo}, w_hi = {w_hi}"
            )));
        }
        Ok(Self {
            version: METRIC_FORMAT_VERSION,
            w,
            l,
            beta,
            domain,
            w_lo,
            w_hi,
            alpha: None,
            report: None,
            proof: None,
        })
    }

    /// The metric as JSON (every `f64` written in its shortest round-trip form, so
    /// [`Metric::from_json`] gives back the same bits).
    ///
    /// # Errors
    /// [`MetricError::Json`] (only for non-finite numbers, which a validated metric has not).
    pub fn to_json(&self) -> Result<String, MetricError> {
        Ok(serde_json::to_string_pretty(self)?)
    }

    /// A **proven** metric from JSON written by [`Metric::to_json`]: everything
    /// [`Metric::from_json_unproven`] checks, plus a proof record whose fingerprint matches
    /// the file's `W`, `L`, `beta` and domain, and whose bounds are the file's `w_lo`,
    /// `w_hi`. (The proof record is what the file says, guarded against accidental edits,
    /// not against forgery; re-run [`crate::prove`] with the plant to check it
    /// independently. `ctmpc` checks that the record's plant fingerprint and boxes match
    /// the scenario's plant.)
    ///
    /// # Errors
    /// [`MetricError::Unproven`] for a file without a proof or one edited after it, and the
    /// errors of [`Metric::from_json_unproven`].
    pub fn from_json(json: &str) -> Result<Self, MetricError> {
        let m = Self::from_json_unproven(json)?;
        m.check_proof_record()?;
        Ok(m)
    }

    /// Whether the proof record matches this metric (fingerprint, `beta`, bounds).
    ///
    /// # Errors
    /// [`MetricError::Unproven`] saying what is missing or inconsistent.
    pub fn check_proof_record(&self) -> Result<(), MetricError> {
        let Some(p) = &self.proof else {
            return Err(MetricError::Unproven {
                reason: "it carries no proof (it was written by a sampled synthesis)".into(),
            });
        };
        let expected = crate::proof::fingerprint(self, self.alpha);
        if p.fingerprint != expected {
            return Err(MetricError::Unproven {
                reason: format!(
                    "its W, L, beta, domain or alpha changed after the proof (fingerprint {} in the proof, {expected} now)",
                    p.fingerprint
                ),
            });
        }
        if p.beta != self.beta || p.w_lo != self.w_lo || p.w_hi != self.w_hi {
            return Err(MetricError::Unproven {
                reason: format!(
                    "its beta, w_lo or w_hi ({}, {}, {}) differ from the proven ones ({}, {}, {})",
                    self.beta, self.w_lo, self.w_hi, p.beta, p.w_lo, p.w_hi
                ),
            });
        }
        let domain = crate::proof::corners(&self.domain);
        if p.state_box != domain || p.alpha != self.alpha {
            return Err(MetricError::Unproven {
                reason: format!(
                    "its domain {domain:?} or alpha {:?} differ from the proven state box {:?} and alpha {:?}",
                    self.alpha, p.state_box, p.alpha
                ),
            });
        }
        if !(p.proven_margin > 0.0 && p.w_lo > 0.0 && p.w_hi >= p.w_lo) {
            return Err(MetricError::Unproven {
                reason: "its proof record has a non-positive margin or inconsistent bounds".into(),
            });
        }
        Ok(())
    }

    /// A metric from JSON **without requiring a proof** (named so that nobody takes the
    /// result for proven): format version, dimensions, coefficient counts, `beta`, bounds,
    /// a symmetric `W`, and `W` positive definite with `w_lo <= lambda(W) <= w_hi` on a
    /// 16-point-per-axis grid of the domain (a sample, not a proof).
    ///
    /// # Errors
    /// [`MetricError::Json`] for malformed JSON, [`MetricError::FormatVersion`] for another
    /// format version, [`MetricError::NotPositiveDefinite`] for `W` not positive definite at
    /// a grid point, [`MetricError::InvalidSettings`] for an asymmetric `W` or bounds that
    /// the grid contradicts, and the errors of [`Metric::new`] / [`PolyMatrix::new`].
    pub fn from_json_unproven(json: &str) -> Result<Self, MetricError> {
        let m: Self = serde_json::from_str(json)?;
        if m.version != METRIC_FORMAT_VERSION {
            return Err(MetricError::FormatVersion {
                found: m.version,
                expected: METRIC_FORMAT_VERSION,
            });
        }
        // Re-validate the parts (a hand-edited file may be inconsistent).
        for (what, b) in [("W", m.w.basis()), ("L", m.l.basis())] {
            if !b.is_consistent() {
                return Err(MetricError::InvalidSettings(format!(
                    "the basis of {what} in the metric file is inconsistent (exponents do not match vars and degree); re-run the synthesis"
                )));
            }
        }
        let w = PolyMatrix::new(m.w.basis().clone(), m.w.coeffs().to_vec())?;
        let l = PolyMatrix::new(m.l.basis().clone(), m.l.coeffs().to_vec())?;
        Metric::new(w, l, m.beta, m.domain, m.w_lo, m.w_hi)?;
        if let Some(a) = m.alpha {
            if !(a.is_finite() && a > 0.0) {
                return Err(MetricError::InvalidSettings(format!(
                    "the metric file's alpha = {a} must be finite and positive (or absent)"
                )));
            }
        }
        if !m.w.is_symmetric() {
            return Err(MetricError::InvalidSettings(
                "the metric file's W coefficients are not symmetric; re-run the synthesis".into(),
            ));
        }
        // The domain finite and ordered (deserialisation does not go through BoxSet::new).
        BoxSet::new("the metric file's domain", *m.domain.lo(), *m.domain.hi())?;
        // W on a grid of the domain: positive definite and within the file's bounds.
        let grid = crate::tensor_grid(&m.domain, 16)?;
        for x in &grid {
            let (lo, hi) = crate::verify::eig_range(&m.w.eval(x.as_slice()));
            if lo.is_nan() || lo <= 0.0 {
                return Err(MetricError::NotPositiveDefinite {
                    point: x.iter().copied().collect(),
                    domain: format!("{:?}", m.domain),
                });
            }
            let tol = 1e-9 * hi.abs();
            if lo < m.w_lo - tol || hi > m.w_hi + tol {
                return Err(MetricError::InvalidSettings(format!(
                    "the metric file claims w_lo = {}, w_hi = {} but W at {:?} has eigenvalues in [{lo}, {hi}]; re-run the synthesis",
                    m.w_lo,
                    m.w_hi,
                    x.as_slice()
                )));
            }
        }
        Ok(m)
    }
}

impl<const N: usize, const M: usize> RiemannianMetric<N> for Metric<N, M> {
    fn w(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        self.w.eval(x.as_slice())
    }
    fn dw(&self, x: &SVector<f64, N>, i: usize) -> SMatrix<f64, N, N> {
        self.w.partial(i, x.as_slice())
    }
    fn d2w(&self, x: &SVector<f64, N>, i: usize, l: usize) -> SMatrix<f64, N, N> {
        self.w.second_partial(i, l, x.as_slice())
    }
    fn dw_apply(&self, x: &SVector<f64, N>, y: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        let mut cols = [SVector::<f64, N>::zeros(); N];
        self.w.partials_apply(x.as_slice(), y, &mut cols);
        SMatrix::from_columns(&cols)
    }
    fn d2w_quadratic(&self, x: &SVector<f64, N>, y: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        let mut h = SMatrix::<f64, N, N>::zeros();
        self.w
            .second_partials_form(x.as_slice(), y, y, N, h.as_mut_slice());
        h
    }
    fn domain(&self) -> BoxSet<N> {
        self.domain
    }
    fn bounds(&self) -> MetricBounds {
        MetricBounds {
            m_lo: 1.0 / self.w_hi,
            m_hi: 1.0 / self.w_lo,
        }
    }
}

impl<const N: usize, const M: usize> ContractionMetric<N, M> for Metric<N, M> {
    fn beta(&self) -> f64 {
        self.beta
    }
    fn gain(&self, x: &SVector<f64, N>) -> Result<SMatrix<f64, M, N>, MetricError> {
        let w = self.w(x);
        let l = self.l.eval(x.as_slice());
        match w.cholesky() {
            // K = L W^{-1}  <=>  K^T = W^{-1} L^T.
            Some(ch) => Ok(ch.solve(&l.transpose()).transpose()),
            None => Err(MetricError::NotPositiveDefinite {
                point: x.iter().copied().collect(),
                domain: format!("{:?}", self.domain),
            }),
        }
    }
}
