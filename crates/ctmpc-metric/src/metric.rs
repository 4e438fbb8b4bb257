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
    /// result for proven). Everything in the file is checked, nothing is trusted:
    /// - the dimensions: `W` over `N` states (`w.basis.n_states`, `w.coeffs`), `L` with `M`
    ///   rows (`l.coeffs`), before the numbers are read;
    /// - the format version, the domain finite and ordered (`domain.lo[i] <= domain.hi[i]`),
    ///   consistent bases, finite coefficients, `beta`, `alpha` positive or absent, a
    ///   symmetric `W`, `W` positive definite on a 16-point-per-axis grid of the domain;
    /// - the bounds `w_lo`, `w_hi`: **proven** against `W` on the whole domain by the
    ///   proof's interval branch and bound (every rounding accounted for, so a narrow dip of
    ///   `W` between sample points cannot fool it), to a relative `1e-9`, and refused when
    ///   false, not provable, or looser than `W` by more than a factor 2 (`w_lo = 5e-324`
    ///   would make the bound checks that use `m_hi = 1 / w_lo` vacuous).
    ///
    /// # Errors
    /// [`MetricError::Json`] for malformed JSON or unknown keys,
    /// [`MetricError::FileValue`] for another plant's dimensions, a swapped or non-finite
    /// domain, a non-positive `alpha`, [`MetricError::FormatVersion`] for another format
    /// version, [`MetricError::NotPositiveDefinite`] for `W` not positive definite at a
    /// grid point, [`MetricError::BoundClaim`] for `w_lo`/`w_hi` that `W` does not bear
    /// out, [`MetricError::InvalidSettings`] for an inconsistent basis or an asymmetric
    /// `W`, and the errors of [`Metric::new`] / [`PolyMatrix::new`].
    pub fn from_json_unproven(json: &str) -> Result<Self, MetricError> {
        check_dimensions::<N, M>(json)?;
        let m: Self = serde_json::from_str(json)?;
        if m.version != METRIC_FORMAT_VERSION {
            return Err(MetricError::FormatVersion {
                found: m.version,
                expected: METRIC_FORMAT_VERSION,
            });
        }
        // The domain finite and ordered (deserialisation does not go through BoxSet::new).
        for i in 0..N {
            let (lo, hi) = (m.domain.lo()[i], m.domain.hi()[i]);
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(MetricError::FileValue {
                    key: format!("domain (component {i})"),
                    reason: format!("[{lo}, {hi}] is not finite; re-run `ctmpc synthesize`"),
                });
            }
            if lo > hi {
                return Err(MetricError::FileValue {
                    key: format!("domain.lo[{i}]"),
                    reason: format!(
                        "= {lo} exceeds `domain.hi[{i}]` = {hi}: the lower corner of the domain must not exceed the upper one (swapped bounds?); swap them back or re-run `ctmpc synthesize`"
                    ),
                });
            }
        }
        // Re-validate the parts (a hand-edited file may be inconsistent).
        for (what, b) in [("W", m.w.basis()), ("L", m.l.basis())] {
            if !b.is_consistent() {
                return Err(MetricError::InvalidSettings(format!(
                    "the basis of {what} in the metric file is inconsistent (exponents do not match n_states, vars and degree, or it has more than {} functions); re-run the synthesis",
                    crate::basis::MAX_BASIS_LEN
                )));
            }
        }
        let w = PolyMatrix::new(m.w.basis().clone(), m.w.coeffs().to_vec())?;
        let l = PolyMatrix::new(m.l.basis().clone(), m.l.coeffs().to_vec())?;
        Metric::new(w, l, m.beta, m.domain, m.w_lo, m.w_hi)?;
        if let Some(a) = m.alpha {
            if !(a.is_finite() && a > 0.0) {
                return Err(MetricError::FileValue {
                    key: "alpha".into(),
                    reason: format!(
                        "= {a}: an L2 gain must be finite and positive; remove the value (null) or re-run `ctmpc synthesize`"
                    ),
                });
            }
        }
        if !m.w.is_symmetric() {
            return Err(MetricError::InvalidSettings(
                "the metric file's W coefficients are not symmetric; re-run the synthesis".into(),
            ));
        }
        // W positive definite on a grid of the domain (a clear message for a negated or
        // indefinite W; the bounds below are then proven on the whole domain).
        let grid = crate::tensor_grid(&m.domain, 16)?;
        for x in &grid {
            let (lo, _) = crate::verify::eig_range(&m.w.eval(x.as_slice()));
            if lo.is_nan() || lo <= 0.0 {
                return Err(MetricError::NotPositiveDefinite {
                    point: x.iter().copied().collect(),
                    domain: format!("{:?}", m.domain),
                });
            }
        }
        crate::proof::check_w_claims(&m)?;
        Ok(m)
    }
}

/// The dimensions a metric file is for, read before its numbers: another plant's file is
/// refused with the key and the dimensions, not with a serde message about array lengths.
fn check_dimensions<const N: usize, const M: usize>(json: &str) -> Result<(), MetricError> {
    use serde::de::IgnoredAny;
    #[derive(Deserialize)]
    struct Basis {
        n_states: Option<usize>,
    }
    #[derive(Deserialize)]
    struct Poly {
        basis: Option<Basis>,
        coeffs: Option<Vec<Vec<IgnoredAny>>>,
    }
    #[derive(Deserialize)]
    struct Header {
        w: Option<Poly>,
        l: Option<Poly>,
    }
    // Malformed files are left to the full parse, which says where.
    let Ok(h) = serde_json::from_str::<Header>(json) else {
        return Ok(());
    };
    let advice = "use a metric synthesised for this plant (`ctmpc synthesize` with its scenario)";
    let wrong = |key: &str, reason: String| {
        Err(MetricError::FileValue {
            key: key.into(),
            reason: format!("{reason}; {advice}"),
        })
    };
    for (key, p) in [("w", &h.w), ("l", &h.l)] {
        if let Some(n) = p
            .as_ref()
            .and_then(|p| p.basis.as_ref())
            .and_then(|b| b.n_states)
        {
            if n != N {
                return wrong(
                    &format!("{key}.basis.n_states"),
                    format!("= {n}: the file is for a plant with {n} states, this plant has {N}"),
                );
            }
        }
    }
    let len = |p: &Option<Poly>| {
        p.as_ref()
            .and_then(|p| p.coeffs.as_ref())
            .and_then(|c| c.iter().map(Vec::len).find(|&l| l != 0))
    };
    if let Some(k) = len(&h.w).filter(|&k| k != N * N) {
        return wrong(
            "w.coeffs",
            format!(
                "has matrices of {k} entries; W of a plant with {N} states has {}",
                N * N
            ),
        );
    }
    if let Some(k) = len(&h.l).filter(|&k| k != M * N) {
        return wrong(
            "l.coeffs",
            format!(
                "has matrices of {k} entries (a plant with {} inputs); L of this plant ({M} inputs, {N} states) has {}",
                k / N.max(1),
                M * N
            ),
        );
    }
    Ok(())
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
