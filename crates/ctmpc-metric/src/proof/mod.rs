//! A proof, not a sample: the contraction LMI (eq. tractable_con), optionally eq. LMI_dd,
//! and the bounds `w_lo I <= W(x) <= w_hi I`, shown to hold at **every** point of the
//! plant's box, with every floating-point rounding accounted for.
//!
//! # What is proven
//! For a metric `(W, L, beta)` and a plant with boxes `X`, `U`, `V`:
//! - `lambda_min(G(x, u, nu)) >= proven_margin > 0` for every `x in X`, `u in U`,
//!   `nu in V`, where `G` is the matrix of eq. tractable_con with `x_+ = f(x) + B_u u +
//!   B_nu nu` and `A` the Jacobian of eq. dsys_dist_nom. The coordinates `G` does not depend
//!   on are found by an interval enclosure of its partial derivative over the whole box that
//!   is exactly zero (e.g. `u` and `nu` for Lotka-Volterra, where `W` does not depend on the
//!   states they drive); the cells split only the others. Since `W(x_+)` and `(1-beta) W(x)`
//!   are principal blocks of `G`, this also proves `W > 0` on the image of `X x U x V`
//!   (which can leave `X`).
//! - `w_lo <= lambda_min(W(x))` and `lambda_max(W(x)) <= w_hi` for every `x in X`, with the
//!   proven `w_lo`, `w_hi` (these become the metric's bounds).
//! - When the metric carries an L2 gain `alpha` (eq. LMI_dd): the congruence-scaled matrix of
//!   eq. LMI_dd at `(t W, t L)` and `gamma = alpha_proven^2` is positive definite on the whole
//!   box, with `alpha_proven` the reported `alpha` inflated until the proof succeeds.
//!
//! # How
//! Interval branch and bound with a second-order (Taylor) bound per cell and a rigorous
//! eigenvalue bound per cell vertex: see `search.rs` and `psd.rs`. The plant is evaluated
//! over intervals and dual numbers of intervals ([`ctmpc_model::Interval`]), so its one
//! generic implementation gives every enclosure.

mod claims;
mod enclose;
mod psd;
mod search;

use std::time::{Duration, Instant};

use ctmpc_model::{BoxSet, Plant};
use serde::{Deserialize, Serialize};

use crate::{Metric, MetricError, NoProgress, Progress, ProgressEvent};
pub(crate) use claims::check_w_claims;
use enclose::{Coord, Form, LmiFunction};
pub(crate) use search::Witness;
use search::{oracle, search, Limits, Outcome, MAX_DIMS};

/// Settings of [`prove`]. Plain data: `Default`, [`ProofSettings::validate`], serde.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProofSettings {
    /// Cells per axis of the initial partition.
    pub initial_cells_per_dim: usize,
    /// Maximum number of bisections of a cell below the initial partition.
    pub max_depth: u32,
    /// Maximum number of cells evaluated per inequality. With
    /// [`ProofSettings::max_depth`] and [`ProofSettings::max_counterexamples`] it bounds the
    /// work of every proof, so that a metric that cannot be proven is reported in bounded
    /// time (stopped by `max_cells`) and the verdict is the same on every machine.
    pub max_cells: usize,
    /// Opt-in wall-clock limit for the whole proof in seconds (`0`, the default: none).
    /// The counts above ([`ProofSettings::max_cells`], [`ProofSettings::max_depth`]) are
    /// what ends a proof by default, so that its outcome does not depend on the machine
    /// or its load; a proof stopped by this limit is reported as such
    /// ([`ProofFailure::stopped_by`] = `"time_limit_s"`).
    pub time_limit_s: f64,
    /// A cell of the LMI is accepted once its bound reaches this fraction of the smallest
    /// eigenvalue seen at a cell centre so far (cells at the maximum depth are accepted with
    /// any positive bound). Larger values prove a larger margin with more cells.
    pub target_fraction: f64,
    /// The bounds of `W` are proven within this relative distance of the extreme
    /// eigenvalues seen at cell centres.
    pub bound_slack: f64,
    /// Stop after this many violating cell centres (they become cutting planes in the
    /// synthesis).
    pub max_counterexamples: usize,
}

impl Default for ProofSettings {
    fn default() -> Self {
        Self {
            initial_cells_per_dim: 8,
            max_depth: 40,
            max_cells: 1_000_000,
            time_limit_s: 0.0,
            target_fraction: 0.25,
            bound_slack: 1e-2,
            max_counterexamples: 64,
        }
    }
}

impl ProofSettings {
    /// Check the settings.
    ///
    /// # Errors
    /// [`MetricError::InvalidSettings`] naming the field.
    pub fn validate(&self) -> Result<(), MetricError> {
        let bad = |m: String| Err(MetricError::InvalidSettings(format!("proof.{m}")));
        if !(1..=64).contains(&self.initial_cells_per_dim) {
            return bad(format!(
                "initial_cells_per_dim = {} must lie in 1..=64",
                self.initial_cells_per_dim
            ));
        }
        if self.max_depth > 200 {
            return bad(format!(
                "max_depth = {} must be at most 200",
                self.max_depth
            ));
        }
        if self.max_cells == 0 || self.max_cells > 100_000_000 {
            return bad(format!(
                "max_cells = {} must lie in 1..=100000000",
                self.max_cells
            ));
        }
        if !(self.time_limit_s.is_finite() && self.time_limit_s >= 0.0) {
            return bad(format!(
                "time_limit_s = {} must be finite and >= 0 (0 = none)",
                self.time_limit_s
            ));
        }
        if !(0.0..1.0).contains(&self.target_fraction) {
            return bad(format!(
                "target_fraction = {} must lie in [0, 1)",
                self.target_fraction
            ));
        }
        if !(self.bound_slack > 0.0 && self.bound_slack < 1.0) {
            return bad(format!(
                "bound_slack = {} must lie in (0, 1)",
                self.bound_slack
            ));
        }
        if self.max_counterexamples == 0 {
            return bad("max_counterexamples must be at least 1".into());
        }
        Ok(())
    }
}

/// One inequality's branch and bound.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProofPart {
    /// What was bounded: `"tractable_con"`, `"LMI_dd"`, `"W lower bound"`,
    /// `"W upper bound"`.
    pub what: String,
    /// The coordinates the cells split (`x1`, `u1`, `nu1`, ...); the matrix provably does
    /// not depend on the others.
    pub varying: Vec<String>,
    /// The proven lower bound of the smallest eigenvalue over the whole box.
    pub bound: f64,
    /// The cell where `bound` is attained (lower, upper corner, in the varying coordinates).
    pub worst_cell: (Vec<f64>, Vec<f64>),
    /// Cells evaluated.
    pub cells: usize,
    /// Deepest bisection below the initial partition.
    pub max_depth: u32,
    /// Wall time (s).
    pub time_s: f64,
}

/// What [`prove`] proved: the certificate a metric file carries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProofReport {
    /// The method, in words.
    pub method: String,
    /// The plant the proof is for.
    pub plant: String,
    /// The state box `X` (lower, upper corner).
    pub state_box: (Vec<f64>, Vec<f64>),
    /// The input box `U`.
    pub input_box: (Vec<f64>, Vec<f64>),
    /// The exogenous range `V`.
    pub exogenous_box: (Vec<f64>, Vec<f64>),
    /// `beta` of eq. tractable_con.
    pub beta: f64,
    /// `lambda_min` of eq. tractable_con is at least this on `X x U x V`.
    pub proven_margin: f64,
    /// Proven `lambda_min(W) >= w_lo` on `X`.
    pub w_lo: f64,
    /// Proven `lambda_max(W) <= w_hi` on `X`.
    pub w_hi: f64,
    /// The L2 gain proven with eq. LMI_dd (`None` when the metric has none, or it could not
    /// be proven for a condition-number metric).
    pub alpha: Option<f64>,
    /// The scale `t` of `(t W, t L)` at which `alpha` is proven.
    pub alpha_scale: Option<f64>,
    /// Total cells over all parts.
    pub cells: usize,
    /// Deepest bisection over all parts.
    pub max_depth: u32,
    /// Wall time of the whole proof (s).
    pub time_s: f64,
    /// Each inequality.
    pub parts: Vec<ProofPart>,
    /// A fingerprint of the metric's `W`, `L`, `beta`, domain and proven `alpha` at the time
    /// of the proof (FNV-1a over the bits): a metric file edited afterwards no longer
    /// matches it.
    pub fingerprint: String,
    /// [`plant_fingerprint`] of the plant the proof is for.
    pub plant_fingerprint: String,
}

/// Why [`prove`] could not prove a metric.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProofFailure {
    /// Which inequality failed.
    pub what: String,
    /// The region: a cell (lower, upper corner, in the varying coordinates `varying`) whose
    /// centre violates the inequality, or the worst undecided cell.
    pub region: (Vec<f64>, Vec<f64>),
    /// The varying coordinates.
    pub varying: Vec<String>,
    /// The smallest floating-point eigenvalue found at a cell centre (negative: a real
    /// violation, up to rounding).
    pub best_margin: f64,
    /// Whether a cell centre violates the inequality (a counterexample), as opposed to a
    /// search that ran out of depth, cells or time.
    pub counterexample: bool,
    /// The limit that stopped the search, if any.
    pub stopped_by: Option<String>,
    /// Share of the box proven before the search stopped.
    pub proven_share: f64,
    /// Cells evaluated.
    pub cells: usize,
    /// Deepest bisection reached.
    pub max_depth: u32,
    /// Wall time (s).
    pub time_s: f64,
    /// Violating or undecided cell centres as full `(x, u, nu)` vectors, worst first
    /// (cutting-plane candidates).
    pub witnesses: Vec<Vec<f64>>,
}

impl std::fmt::Display for ProofFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} not proven: {} in the cell {:?} x {:?} of ({}), smallest eigenvalue at a cell centre {:.3e}; {:.4}% of the box proven, {} cells, depth {}, {:.2} s{}",
            self.what,
            if self.counterexample {
                "violated"
            } else {
                "undecided"
            },
            self.region.0,
            self.region.1,
            self.varying.join(", "),
            self.best_margin,
            100.0 * self.proven_share,
            self.cells,
            self.max_depth,
            self.time_s,
            self.stopped_by
                .as_ref()
                .map_or(String::new(), |s| format!(" (stopped by {s})"))
        )
    }
}

/// The verdict of [`prove`].
#[derive(Debug, Clone, PartialEq)]
pub enum ProofOutcome {
    /// Everything listed in [`ProofReport`] holds on the whole box.
    Proven(ProofReport),
    /// Something could not be proven.
    NotProven(ProofFailure),
}

/// FNV-1a over 64-bit words.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn eat(&mut self, v: f64) {
        self.word(v.to_bits());
    }
    fn word(&mut self, w: u64) {
        for b in w.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn len(&mut self, n: usize) {
        self.word(u64::MAX ^ n as u64);
    }
    fn hex(&self) -> String {
        format!("fnv1a64:{:016x}", self.0)
    }
}

/// FNV-1a over the metric's bases (state count, variables, degrees, with their lengths),
/// coefficients, `beta`, domain and the proven `alpha`: an accidental edit of any of them
/// after the proof changes it (it is not a cryptographic signature).
pub(crate) fn fingerprint<const N: usize, const M: usize>(
    metric: &Metric<N, M>,
    alpha: Option<f64>,
) -> String {
    let mut h = Fnv::new();
    for b in [metric.w.basis(), metric.l.basis()] {
        h.len(b.n_states());
        h.len(b.vars().len());
        b.vars().iter().for_each(|&v| h.len(v));
        h.len(b.degree() as usize);
    }
    h.len(metric.w.coeffs().len());
    for c in metric.w.coeffs() {
        c.iter().for_each(|&v| h.eat(v));
    }
    h.len(metric.l.coeffs().len());
    for c in metric.l.coeffs() {
        c.iter().for_each(|&v| h.eat(v));
    }
    h.eat(metric.beta);
    metric.domain.lo().iter().for_each(|&v| h.eat(v));
    metric.domain.hi().iter().for_each(|&v| h.eat(v));
    match alpha {
        Some(a) => h.eat(a),
        None => h.len(0),
    }
    h.hex()
}

/// A fingerprint of a plant's dynamics: FNV-1a over its name, its boxes and the bits of
/// its step `f(x) + B_u u + B_nu nu` at every corner and the centre of `X`, each with `u`
/// and `nu` at the lower and the upper corners of `U` and `V`. A proof records it, so that
/// a metric file proven for one plant is not taken for another with the same name and
/// boxes but other parameters (any change that moves the step at these points). A plant
/// with an [`identity`](Plant::identity) (a plant written as equations) also has it hashed,
/// so any change of its equations, parameters or boxes changes the fingerprint even where
/// the sampled steps do not move; plants without one keep their fingerprints.
pub fn plant_fingerprint<Pl: Plant<N, M, P>, const N: usize, const M: usize, const P: usize>(
    plant: &Pl,
) -> String {
    let mut h = Fnv::new();
    h.len(plant.name().len());
    plant.name().bytes().for_each(|b| h.word(u64::from(b)));
    if let Some(id) = plant.identity() {
        h.len(id.len());
        id.bytes().for_each(|b| h.word(u64::from(b)));
    }
    let (x, u, v) = (plant.state_box(), plant.input_box(), plant.exogenous_box());
    for (lo, hi) in [
        (x.lo().as_slice(), x.hi().as_slice()),
        (u.lo().as_slice(), u.hi().as_slice()),
        (v.lo().as_slice(), v.hi().as_slice()),
    ] {
        h.len(lo.len());
        lo.iter().chain(hi).for_each(|&b| h.eat(b));
    }
    let mut points = x.corners();
    points.push(x.centre());
    for p in &points {
        for (uu, vv) in [(u.lo(), v.lo()), (u.hi(), v.hi())] {
            plant
                .step_unchecked(p, uu, vv)
                .iter()
                .for_each(|&s| h.eat(s));
        }
    }
    h.hex()
}

/// The cell budget of one attempt at eq. LMI_dd (see [`prove`]).
const L2_CELLS_PER_ATTEMPT: usize = 20_000;

/// The cell budget of all attempts at eq. LMI_dd together when the metric does not need
/// it (a condition-number metric whose sampled `alpha` the proof tries to certify as a
/// bonus): a count, not a time, so that whether `alpha` is proven does not depend on the
/// machine's load (Lotka-Volterra's sixth attempt proves after about 12000 cells in all).
/// Such an attempt is not started when its initial partition alone has more than an eighth
/// of this budget (with 8 cells per axis: when eq. LMI_dd varies in more than 3
/// coordinates, as for the quadruple tank, whose `alpha` takes about 35000 cells, twice its
/// contraction proof); the L2-gain objective (which needs `alpha`) always gets
/// [`L2_CELLS_PER_ATTEMPT`] per attempt.
const OPTIONAL_L2_CELLS: usize = 20_000;

fn coord_names(n: usize, m: usize, p: usize) -> Vec<String> {
    (1..=n)
        .map(|i| format!("x{i}"))
        .chain((1..=m).map(|i| format!("u{i}")))
        .chain((1..=p).map(|i| format!("nu{i}")))
        .collect()
}

struct Boxes {
    lo: Vec<f64>,
    hi: Vec<f64>,
}

/// One inequality's search: its outcome, the coordinates it split, its wall time and its
/// witnesses (violating or undecided cell centres as full `(x, u, nu)` vectors, worst
/// first).
struct PartRun {
    what: &'static str,
    out: Outcome,
    varying: Vec<String>,
    time: Duration,
    witnesses: Vec<Vec<f64>>,
}

impl PartRun {
    /// The summary of a proven part.
    fn summary(&self) -> ProofPart {
        ProofPart {
            what: self.what.to_string(),
            varying: self.varying.clone(),
            bound: self.out.min_bound,
            worst_cell: self.out.worst.clone().unwrap_or_default(),
            cells: self.out.cells,
            max_depth: self.out.depth,
            time_s: self.time.as_secs_f64(),
        }
    }

    /// What a part that is not proven found: the worst witness cell is the region.
    fn failure(self) -> ProofFailure {
        let worst = Self::sorted_witnesses(&self.out)
            .first()
            .map(|w| ((w.lo.clone(), w.hi.clone()), w.estimate));
        let (region, best_margin) = worst.unwrap_or(((Vec::new(), Vec::new()), f64::NAN));
        ProofFailure {
            what: self.what.to_string(),
            region,
            varying: self.varying,
            best_margin: if best_margin.is_finite() {
                best_margin
            } else {
                f64::NAN
            },
            counterexample: !self.out.counterexamples.is_empty(),
            stopped_by: self.out.stopped_by.map(str::to_string),
            proven_share: self.out.proven_share,
            cells: self.out.cells,
            max_depth: self.out.depth,
            time_s: self.time.as_secs_f64(),
            witnesses: self.witnesses,
        }
    }

    /// The witness cells of the search, worst (smallest finite centre estimate) first.
    fn sorted_witnesses(out: &Outcome) -> Vec<&Witness> {
        let mut ws: Vec<&Witness> = out.counterexamples.iter().chain(&out.undecided).collect();
        ws.sort_by(|a, b| {
            let key = |w: &Witness| {
                if w.estimate.is_finite() {
                    w.estimate
                } else {
                    f64::INFINITY
                }
            };
            key(a).total_cmp(&key(b))
        });
        ws
    }
}

/// One inequality: detect its varying coordinates, search, collect the witnesses.
fn run_part<Pl: Plant<N, M, P>, const N: usize, const M: usize, const P: usize>(
    plant: &Pl,
    metric: &Metric<N, M>,
    form: Form,
    what: &'static str,
    boxes: &Boxes,
    limits: &Limits,
    progress: &dyn Progress,
) -> Result<PartRun, MetricError> {
    let t0 = Instant::now();
    let names = coord_names(N, M, P);
    let mut f = LmiFunction {
        plant,
        w: &metric.w,
        l: &metric.l,
        beta: metric.beta,
        form,
        coords: vec![Coord::Varying(0); N + M + P],
    };
    // Every coordinate varying first (the detection evaluates over the whole box).
    let mut coords = Vec::with_capacity(N + M + P);
    let mut varying = Vec::new();
    let (mut lo, mut hi) = (Vec::new(), Vec::new());
    for idx in 0..N + M + P {
        let independent = match form {
            // W depends on its basis' states only.
            Form::WLower | Form::WUpper { .. } | Form::WAbove { .. } => {
                idx >= N || !metric.w.basis().depends_on(idx)
            }
            _ => f.independent_of(idx, &boxes.lo, &boxes.hi),
        };
        if independent {
            coords.push(Coord::Fixed(0.5 * (boxes.lo[idx] + boxes.hi[idx])));
        } else {
            coords.push(Coord::Varying(varying.len()));
            varying.push(names[idx].clone());
            lo.push(boxes.lo[idx]);
            hi.push(boxes.hi[idx]);
        }
    }
    f.coords = coords;
    let d = varying.len();
    if d == 0 {
        // A constant matrix: one cell of zero width in a dummy coordinate.
        f.coords.push(Coord::Fixed(0.0));
        lo.push(0.0);
        hi.push(0.0);
    }
    let dims = d.max(1);
    // eq. LMI_dd mixes blocks of very different scales: bound the congruence
    // diag(s) G diag(s) with s = 1/sqrt(diag) at the box centre (same definiteness).
    let scale = match form {
        Form::L2 { .. } => {
            let c: Vec<f64> = lo.iter().zip(&hi).map(|(a, b)| 0.5 * (a + b)).collect();
            let o = oracle(&f, dims, None).ok_or_else(|| too_many(what, d))?;
            let mut value = Vec::new();
            let mut grad = Vec::new();
            o.centre(&c, &mut value, &mut grad);
            let k = f.size();
            let s: Vec<f64> = (0..k)
                .map(|i| {
                    let dii = value.get(i * k + i).map_or(f64::NAN, |v| v.mid());
                    if dii.is_finite() && dii > 0.0 {
                        // A power of two: the scaling itself is exact.
                        let e = (-0.5 * dii.log2()).round();
                        2f64.powi(e as i32)
                    } else {
                        1.0
                    }
                })
                .collect();
            Some(s)
        }
        _ => None,
    };
    let o = oracle(&f, dims, scale).ok_or_else(|| too_many(what, d))?;
    let out = search(o.as_ref(), &lo, &hi, limits, progress, what);
    let varying = if d == 0 {
        vec!["(none)".into()]
    } else {
        varying
    };
    let varying = if d == 0 {
        vec!["(none)".into()]
    } else {
        varying
    };
    let witnesses: Vec<Vec<f64>> = PartRun::sorted_witnesses(&out)
        .iter()
        .map(|w| {
            (0..N + M + P)
                .map(|idx| match f.coords.get(idx) {
                    Some(Coord::Varying(c)) => w.point.get(*c).copied().unwrap_or(f64::NAN),
                    Some(Coord::Fixed(v)) => *v,
                    None => f64::NAN,
                })
                .collect()
        })
        .collect();
    Ok(PartRun {
        what,
        out,
        varying,
        time: t0.elapsed(),
        witnesses,
    })
}

/// The lower and upper corner of a box as vectors (the form a [`ProofReport`] stores).
pub(crate) fn corners<const D: usize>(b: &BoxSet<D>) -> (Vec<f64>, Vec<f64>) {
    (
        b.lo().iter().copied().collect(),
        b.hi().iter().copied().collect(),
    )
}

fn too_many(what: &str, d: usize) -> MetricError {
    MetricError::InvalidSettings(format!(
        "the proof of {what} would split {d} coordinates; at most {MAX_DIMS} are supported (let W depend on fewer states, or make B_u, B_nu constant)"
    ))
}

/// Prove that `metric` is a contraction metric for `plant` on the plant's whole boxes
/// (eq. tractable_con with a positive margin, the bounds of `W`, and eq. LMI_dd when the
/// metric has an `alpha`); see the module documentation for exactly what is proven.
///
/// The state parts of [`ProofFailure::witnesses`] are in the plant's state coordinates
/// only when the varying coordinates start with the states (they always do: states come
/// first); [`crate::synthesize`] uses them as cutting planes.
///
/// # Errors
/// [`MetricError::InvalidSettings`] for bad settings, a metric domain that does not cover
/// the plant's state box, or more than six varying coordinates.
pub fn prove<Pl: Plant<N, M, P>, const N: usize, const M: usize, const P: usize>(
    plant: &Pl,
    metric: &Metric<N, M>,
    settings: &ProofSettings,
) -> Result<ProofOutcome, MetricError> {
    prove_with_progress(plant, metric, settings, &NoProgress)
}

/// [`prove`], reporting each batch of cells ([`ProgressEvent::ProofCells`]) and the end
/// ([`ProgressEvent::ProofDone`]) to `progress`.
///
/// # Errors
/// As [`prove`].
pub fn prove_with_progress<Pl: Plant<N, M, P>, const N: usize, const M: usize, const P: usize>(
    plant: &Pl,
    metric: &Metric<N, M>,
    settings: &ProofSettings,
    progress: &dyn Progress,
) -> Result<ProofOutcome, MetricError> {
    let outcome = prove_parts(plant, metric, settings, progress)?;
    let (proven, cells, time_s) = match &outcome {
        ProofOutcome::Proven(r) => (true, r.cells, r.time_s),
        ProofOutcome::NotProven(f) => (false, f.cells, f.time_s),
    };
    progress.event(&ProgressEvent::ProofDone {
        proven,
        cells,
        time_s,
    });
    Ok(outcome)
}

/// The body of [`prove_with_progress`].
fn prove_parts<Pl: Plant<N, M, P>, const N: usize, const M: usize, const P: usize>(
    plant: &Pl,
    metric: &Metric<N, M>,
    settings: &ProofSettings,
    progress: &dyn Progress,
) -> Result<ProofOutcome, MetricError> {
    settings.validate()?;
    let start = Instant::now();
    // The proof reads the upper triangle of W's coefficients; the metric's users read all
    // of it: they must agree.
    if !metric.w.is_symmetric() {
        return Err(MetricError::InvalidSettings(
            "W's coefficient matrices are not symmetric; a proof would be about another matrix"
                .into(),
        ));
    }
    let (x, u, v) = (plant.state_box(), plant.input_box(), plant.exogenous_box());
    if !metric.domain.covers(&x) {
        return Err(MetricError::InvalidSettings(format!(
            "the metric's domain [{:?}, {:?}] does not cover the plant's state box [{:?}, {:?}]; synthesise the metric on the plant's box",
            metric.domain.lo().as_slice(),
            metric.domain.hi().as_slice(),
            x.lo().as_slice(),
            x.hi().as_slice()
        )));
    }
    let boxes = Boxes {
        lo: x
            .lo()
            .iter()
            .chain(u.lo().iter())
            .chain(v.lo().iter())
            .copied()
            .collect(),
        hi: x
            .hi()
            .iter()
            .chain(u.hi().iter())
            .chain(v.hi().iter())
            .copied()
            .collect(),
    };
    if boxes
        .lo
        .iter()
        .zip(&boxes.hi)
        .any(|(a, b)| !(a.is_finite() && b.is_finite() && a <= b))
    {
        return Err(MetricError::InvalidSettings(
            "the plant's boxes must be finite and non-empty for a proof".into(),
        ));
    }
    let deadline = (settings.time_limit_s > 0.0)
        .then(|| start + Duration::from_secs_f64(settings.time_limit_s));
    let limits = Limits {
        target_fraction: settings.target_fraction,
        max_depth: settings.max_depth,
        max_cells: settings.max_cells,
        deadline,
        initial_per_dim: settings.initial_cells_per_dim,
        max_counterexamples: settings.max_counterexamples,
        max_initial_cells: None,
    };
    let mut parts = Vec::new();
    let contraction = run_part(
        plant,
        metric,
        Form::Contraction,
        "tractable_con",
        &boxes,
        &limits,
        progress,
    )?;
    if !contraction.out.proven {
        return Ok(ProofOutcome::NotProven(contraction.failure()));
    }
    let margin = contraction.out.min_bound;
    parts.push(contraction.summary());

    // Bounds of W: tight to bound_slack of the extremes seen at cell centres.
    let bound_limits = Limits {
        target_fraction: 1.0 - settings.bound_slack,
        ..limits
    };
    let lower = run_part(
        plant,
        metric,
        Form::WLower,
        "W lower bound",
        &boxes,
        &bound_limits,
        progress,
    )?;
    if !lower.out.proven {
        return Ok(ProofOutcome::NotProven(lower.failure()));
    }
    let w_lo = lower.out.min_bound;
    parts.push(lower.summary());
    // Upper bound: lambda_min(-W) < 0, so bound lambda_min(w_ref I - W) > 0 instead.
    let w_hi = match upper_bound_w(plant, metric, &boxes, &bound_limits, progress)? {
        Ok((w_hi, upper)) => {
            parts.push(upper.summary());
            w_hi
        }
        Err(upper) => return Ok(ProofOutcome::NotProven(upper.failure())),
    };

    // eq. LMI_dd at the metric's alpha, inflated until proven.
    let (mut alpha, mut alpha_scale) = (None, None);
    if let Some(a) = metric.alpha {
        let scale = metric
            .report
            .as_ref()
            .and_then(|r| r.alpha_scale)
            .unwrap_or(1.0);
        let l2_required = metric
            .report
            .as_ref()
            .is_some_and(|r| matches!(r.objective, crate::Objective::L2Gain { .. }));
        let mut last = None;
        let mut optional_left = OPTIONAL_L2_CELLS;
        // eq. LMI_dd is non-strict and the SDP's optimum lies on its boundary (for a
        // deadbeat gain even independently of gamma): shrink the scale t slightly (which
        // makes the identity blocks strictly feasible) and inflate gamma until it proves.
        for (shrink, inflate) in [
            (1.0, 1.0 + 1e-6),
            (1.0 - 1e-6, 1.0 + 1e-5),
            (1.0 - 1e-4, 1.0 + 1e-3),
            (1.0 - 1e-3, 1.01),
            (0.99, 1.1),
            (0.9, 1.5),
        ] {
            let gamma = a * a * inflate;
            let scale = scale * shrink;
            // eq. LMI_dd is a definiteness statement (its margin has no meaning after the
            // congruence scaling): any positive bound accepts a cell.
            // Each attempt has a budget of cells: a nearly singular attempt gives way to the
            // next, looser one instead of refining for millions of cells.
            // A metric that does not need eq. LMI_dd (it is optional) shares one small
            // budget over the attempts.
            let (budget, max_initial_cells) = if l2_required {
                (L2_CELLS_PER_ATTEMPT, None)
            } else {
                (
                    optional_left.min(L2_CELLS_PER_ATTEMPT),
                    Some(OPTIONAL_L2_CELLS / 8),
                )
            };
            let l2_limits = Limits {
                target_fraction: 0.0,
                max_cells: limits.max_cells.min(budget).max(1),
                max_initial_cells,
                ..limits
            };
            let l2 = run_part(
                plant,
                metric,
                Form::L2 { scale, gamma },
                "LMI_dd",
                &boxes,
                &l2_limits,
                progress,
            )?;
            if l2.out.proven {
                // Rounded up: any alpha with alpha^2 >= gamma is certified.
                alpha = Some(gamma.sqrt().next_up());
                alpha_scale = Some(scale);
                parts.push(l2.summary());
                last = None;
                break;
            }
            optional_left = optional_left.saturating_sub(l2.out.cells);
            let skipped = l2.out.cells == 0;
            let out_of_time = l2.out.stopped_by == Some("time_limit_s");
            last = Some(l2.failure());
            if out_of_time || skipped || (!l2_required && optional_left == 0) {
                break;
            }
        }
        match (last, l2_required) {
            (Some(f), true) => return Ok(ProofOutcome::NotProven(f)),
            (Some(f), false) => log::info!(
                "the optional L2 gain alpha = {a:e} is not proven (the metric keeps no alpha): {f}"
            ),
            (None, _) => {}
        }
    }

    Ok(ProofOutcome::Proven(ProofReport {
        method: "interval branch and bound: second-order Taylor enclosure per cell, rigorous eigenvalue bound (verified Cholesky residual) at the cell's vertices, outward rounding throughout".into(),
        plant: plant.name().to_string(),
        state_box: corners(&x),
        input_box: corners(&u),
        exogenous_box: corners(&v),
        beta: metric.beta,
        proven_margin: margin,
        w_lo,
        w_hi,
        alpha,
        alpha_scale,
        cells: parts.iter().map(|p| p.cells).sum(),
        max_depth: parts.iter().map(|p| p.max_depth).max().unwrap_or(0),
        time_s: start.elapsed().as_secs_f64(),
        parts,
        fingerprint: fingerprint(metric, alpha),
        plant_fingerprint: plant_fingerprint(plant),
    }))
}

/// A proven upper bound of `lambda_max(W)` on `X`: `lambda_min(w_ref I - W) >= b > 0`
/// gives `lambda_max(W) <= w_ref - b`. `w_ref` starts at the metric's `w_hi` and grows while
/// a cell centre shows `lambda_max(W) > w_ref`. Returns the bound with its run, or the last
/// run that failed.
fn upper_bound_w<Pl: Plant<N, M, P>, const N: usize, const M: usize, const P: usize>(
    plant: &Pl,
    metric: &Metric<N, M>,
    boxes: &Boxes,
    limits: &Limits,
    progress: &dyn Progress,
) -> Result<Result<(f64, PartRun), PartRun>, MetricError> {
    let mut w_ref = if metric.w_hi.is_finite() && metric.w_hi > 0.0 {
        metric.w_hi
    } else {
        1.0
    };
    let mut attempt = 0;
    loop {
        let form = Form::WUpper { shift: w_ref };
        let run = run_part(
            plant,
            metric,
            form,
            "W upper bound",
            boxes,
            limits,
            progress,
        )?;
        if run.out.proven {
            // lambda_max(W) = w_ref - lambda_min(w_ref I - W) <= w_ref - bound.
            let w_hi = ctmpc_model::Interval::add_up(w_ref, -run.out.min_bound);
            return Ok(Ok((w_hi, run)));
        }
        attempt += 1;
        if attempt == 8 {
            return Ok(Err(run));
        }
        let worst = PartRun::sorted_witnesses(&run.out)
            .first()
            .map(|w| w.estimate)
            .filter(|v| v.is_finite())
            .unwrap_or(0.0)
            .min(0.0);
        w_ref = (w_ref - 2.0 * worst) * 1.01;
    }
}
