//! A metric file's claimed bounds `w_lo I <= W(x) <= w_hi I` checked on load, by the
//! proof's interval branch and bound (never by sampling, never trusted).
//!
//! The bounds feed the theory checks as guarantees (`m_hi = 1 / w_lo`, `m_lo = 1 / w_hi`
//! bound the Riemannian distance by the Euclidean one), so a claim is accepted only when
//! it is **proven** on the whole domain, and refused when it is false or so loose that the
//! checks it feeds say nothing:
//!
//! | decided over the domain (interval arithmetic, every rounding accounted for) | verdict |
//! |---|---|
//! | `W(x) - w_lo (1 - CLAIM_ROUNDING) I > 0` proven | `w_lo` sound |
//! | a cell centre with `lambda_min(W) < w_lo (1 - CLAIM_ROUNDING)` | `w_lo` false |
//! | neither within the budget | `w_lo` not provable: refused |
//! | `W(x) - 2 w_lo I > 0` proven | `w_lo` vacuous (loose by more than 2): refused |
//!
//! and the same for `w_hi` with `w_hi (1 + CLAIM_ROUNDING) I - W(x)` and `w_hi / 2`. The
//! relative slack `CLAIM_ROUNDING = 1e-9` is the rounding floor of the rigorous eigenvalue
//! bound (a constant `W`, e.g. the quadruple tank's, is a single point cell that cannot be
//! refined, and its proven bound is the claim itself up to rounding): what is proven is
//! `lambda_min(W) >= w_lo (1 - 1e-9)` and `lambda_max(W) <= w_hi (1 + 1e-9)` at every point
//! of the domain. The cells of the domain are those of the proof ([`super::prove`]): `W`
//! depends on its basis' states only, the others are fixed.

use std::time::{Duration, Instant};

use ctmpc_model::{BoxSet, Plant, Real};
use nalgebra::{SMatrix, SVector};

use super::enclose::Form;
use super::search::Limits;
use super::{run_part, Boxes, PartRun};
use crate::{BoundVerdict, Metric, MetricError};

/// The relative slack of a proven claim: `lambda_min(W) >= w_lo (1 - CLAIM_ROUNDING)`,
/// `lambda_max(W) <= w_hi (1 + CLAIM_ROUNDING)` (see the module documentation).
pub(crate) const CLAIM_ROUNDING: f64 = 1e-9;

/// How much looser than `W` a claimed bound may be before it is refused as vacuous.
pub(crate) const CLAIM_LOOSENESS: f64 = 2.0;

/// Cells per decision (a 1-D `W` of degree 4 needs about a hundred, a constant one 8).
const CLAIM_CELLS: usize = 100_000;

/// Wall-clock limit of all four decisions of a file (s): a bound on the time a hostile file
/// can cost (the shipped files need about a millisecond).
const CLAIM_SECONDS: f64 = 10.0;

/// `W` alone: the proof's matrices of `W` do not evaluate the plant, so the bounds of a
/// metric file are checked without one (the search is generic over a plant type).
#[derive(Debug, Clone, Copy)]
struct NoPlant<const N: usize, const M: usize>;

impl<const N: usize, const M: usize> Plant<N, M, 0> for NoPlant<N, M> {
    fn name(&self) -> &str {
        "W only"
    }
    fn drift<T: Real>(&self, x: &SVector<T, N>) -> SVector<T, N> {
        *x
    }
    fn input_matrix<T: Real>(&self, _x: &SVector<T, N>) -> SMatrix<T, N, M> {
        SMatrix::from_element(T::from(0.0))
    }
    fn exogenous_matrix<T: Real>(&self, _x: &SVector<T, N>) -> SMatrix<T, N, 0> {
        SMatrix::from_element(T::from(0.0))
    }
    fn state_box(&self) -> BoxSet<N> {
        BoxSet::new_or_empty("unused", SVector::zeros(), SVector::zeros())
    }
    fn input_box(&self) -> BoxSet<M> {
        BoxSet::new_or_empty("unused", SVector::zeros(), SVector::zeros())
    }
    fn exogenous_box(&self) -> BoxSet<0> {
        BoxSet::new_or_empty("unused", SVector::zeros(), SVector::zeros())
    }
}

/// What one decision found.
enum Decision {
    /// The matrix is positive definite on the whole domain.
    Proven,
    /// A cell centre where it is not (floating point): the state and the eigenvalue of the
    /// shifted matrix there.
    Refuted { point: Vec<f64>, value: f64 },
    /// Neither, within the budget.
    Undecided(String),
}

/// Decide `form > 0` on the metric's domain.
fn decide<const N: usize, const M: usize>(
    metric: &Metric<N, M>,
    form: Form,
    max_cells: usize,
    deadline: Instant,
) -> Result<Decision, MetricError> {
    let boxes = Boxes {
        lo: metric
            .domain
            .lo()
            .iter()
            .copied()
            .chain(std::iter::repeat_n(0.0, M))
            .collect(),
        hi: metric
            .domain
            .hi()
            .iter()
            .copied()
            .chain(std::iter::repeat_n(0.0, M))
            .collect(),
    };
    let limits = Limits {
        target_fraction: 0.0,
        max_depth: 40,
        max_cells,
        deadline: Some(deadline),
        initial_per_dim: 8,
        max_counterexamples: 1,
        max_initial_cells: None,
    };
    let run: PartRun = run_part(
        &NoPlant::<N, M>,
        metric,
        form,
        "W bound",
        &boxes,
        &limits,
        &crate::NoProgress,
    )?;
    if run.out.proven {
        return Ok(Decision::Proven);
    }
    if let Some(w) = run.out.counterexamples.first() {
        // The varying coordinates are the states W depends on, in order (see `run_part`);
        // the others sit at the domain's centre.
        let mut varying = w.point.iter();
        let centre = metric.domain.centre();
        let point = (0..N)
            .map(|i| match metric.w.basis().depends_on(i) {
                true => varying.next().copied().unwrap_or(f64::NAN),
                false => centre[i],
            })
            .collect();
        return Ok(Decision::Refuted {
            point,
            value: w.estimate,
        });
    }
    Ok(Decision::Undecided(match run.out.stopped_by {
        Some(limit) => format!(
            "undecided after {} cells (stopped by the {limit} of the check)",
            run.out.cells
        ),
        None => format!(
            "undecided after {} cells (cells at depth {} not decided)",
            run.out.cells, run.out.depth
        ),
    }))
}

/// Check a metric file's `w_lo` and `w_hi` against its `W` on the whole domain (see the
/// module documentation).
///
/// # Errors
/// [`MetricError::BoundClaim`] naming the key and the verdict.
pub(crate) fn check_w_claims<const N: usize, const M: usize>(
    metric: &Metric<N, M>,
) -> Result<(), MetricError> {
    let refuse = |key: &'static str, claimed: f64, verdict: BoundVerdict| {
        Err(MetricError::BoundClaim {
            key,
            claimed,
            verdict,
        })
    };
    let (w_lo, w_hi) = (metric.w_lo, metric.w_hi);
    let deadline = Instant::now() + Duration::from_secs_f64(CLAIM_SECONDS);
    let run = |form: Form, cells: usize| decide(metric, form, cells, deadline);
    // w_lo: sound, then not vacuous.
    let shift = w_lo * (1.0 - CLAIM_ROUNDING);
    match run(Form::WAbove { shift }, CLAIM_CELLS)? {
        Decision::Proven => {}
        Decision::Refuted { point, value } => {
            return refuse(
                "w_lo",
                w_lo,
                BoundVerdict::False {
                    point,
                    eigenvalue: value + shift,
                },
            )
        }
        Decision::Undecided(reason) => {
            return refuse("w_lo", w_lo, BoundVerdict::Unproven { reason })
        }
    }
    let loose = CLAIM_LOOSENESS * w_lo;
    if loose.is_finite() {
        if let Decision::Proven = run(Form::WAbove { shift: loose }, CLAIM_CELLS / 5)? {
            return refuse(
                "w_lo",
                w_lo,
                BoundVerdict::Vacuous {
                    proven: loose,
                    factor: CLAIM_LOOSENESS,
                },
            );
        }
    }
    // w_hi: sound (a bound beyond f64::MAX is true), then not vacuous.
    let shift = w_hi * (1.0 + CLAIM_ROUNDING);
    if shift.is_finite() {
        match run(Form::WUpper { shift }, CLAIM_CELLS)? {
            Decision::Proven => {}
            Decision::Refuted { point, value } => {
                return refuse(
                    "w_hi",
                    w_hi,
                    BoundVerdict::False {
                        point,
                        eigenvalue: shift - value,
                    },
                )
            }
            Decision::Undecided(reason) => {
                return refuse("w_hi", w_hi, BoundVerdict::Unproven { reason })
            }
        }
    }
    let loose = w_hi / CLAIM_LOOSENESS;
    if let Decision::Proven = run(Form::WUpper { shift: loose }, CLAIM_CELLS / 5)? {
        return refuse(
            "w_hi",
            w_hi,
            BoundVerdict::Vacuous {
                proven: loose,
                factor: CLAIM_LOOSENESS,
            },
        );
    }
    Ok(())
}
