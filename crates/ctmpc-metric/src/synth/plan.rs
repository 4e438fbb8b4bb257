//! Before the first SDP: the plant's boxes, the synthesis points and their samples, the
//! bases of `W` and `L`, the verification points and the data that every round shares.

use std::time::Instant;

use ctmpc_model::{BoxSet, Plant};
use nalgebra::SVector;

use super::{Progress, Synthesis};
use crate::grid::{random_points, tensor_grid, InputSet, Sample};
use crate::sdp::{AssemblyData, Layout};
use crate::{MetricError, Monomials, Objective, SynthesisSettings};

/// What stays fixed over the rounds of a synthesis.
#[derive(Debug, Clone)]
pub(super) struct Plan<const N: usize, const M: usize, const P: usize> {
    /// The plant's state box: where the points lie and the metric's domain.
    pub(super) x_box: BoxSet<N>,
    /// The inputs and exogenous inputs combined with every state point.
    pub(super) inputs: InputSet<M, P>,
    /// Where each decision variable lives in the SDP's vector.
    pub(super) layout: Layout,
    /// The SDP's data besides the samples (`beta`, `eps`, `w_lo`, the objective).
    pub(super) assembly: AssemblyData,
    /// A verification sample whose LMI eigenvalue is below this (`cut_fraction * eps`) is
    /// a cut candidate.
    pub(super) cut_level: f64,
    /// The spacing of the verification grid.
    pub(super) grid: GridSpacing<N>,
}

impl<const N: usize, const M: usize, const P: usize> Plan<N, M, P> {
    /// The number of samples at each state point (inputs times exogenous inputs).
    pub(super) fn samples_per_point(&self) -> usize {
        self.inputs.inputs.len() * self.inputs.exogenous.len()
    }
}

/// State points and their samples: all the input set's samples at each point, in order
/// (a proof may add single samples at its witnesses).
#[derive(Debug, Clone)]
pub(super) struct PointSet<const N: usize, const M: usize, const P: usize> {
    /// The state points.
    pub(super) points: Vec<SVector<f64, N>>,
    /// Their samples.
    pub(super) samples: Vec<Sample<N, M, P>>,
}

impl<const N: usize, const M: usize, const P: usize> PointSet<N, M, P> {
    /// The points with their samples.
    ///
    /// # Errors
    /// [`MetricError::NonFinitePlant`] at the first point where the plant is not finite.
    fn new<Pl: Plant<N, M, P>>(
        plant: &Pl,
        inputs: &InputSet<M, P>,
        points: Vec<SVector<f64, N>>,
    ) -> Result<Self, MetricError> {
        let mut samples = Vec::new();
        for x in &points {
            inputs.samples(plant, *x, &mut samples)?;
        }
        Ok(Self { points, samples })
    }

    /// Add the point `x` and its samples.
    ///
    /// # Errors
    /// [`MetricError::NonFinitePlant`] where the plant is not finite at `x`.
    pub(super) fn add<Pl: Plant<N, M, P>>(
        &mut self,
        plant: &Pl,
        inputs: &InputSet<M, P>,
        x: SVector<f64, N>,
    ) -> Result<(), MetricError> {
        self.points.push(x);
        inputs.samples(plant, x, &mut self.samples)
    }
}

/// The spacing of the verification grid: the size of the local grids and how far apart
/// new points are kept.
#[derive(Debug, Clone, Copy)]
pub(super) struct GridSpacing<const N: usize> {
    /// The grid's spacing per axis: the half-width of a local grid around a point.
    pub(super) cell: SVector<f64, N>,
    /// The grid's spacing in box-normalised coordinates.
    pub(super) normalised: f64,
    /// `1 / width` of the state box per axis (0 for a flat axis): the factors that give
    /// box-normalised coordinates.
    pub(super) scale: SVector<f64, N>,
}

impl<const N: usize> GridSpacing<N> {
    /// The spacing of a grid of `per_dim` points per axis of `x_box`.
    fn new(x_box: &BoxSet<N>, per_dim: usize) -> Self {
        let intervals = (per_dim - 1).max(1) as f64;
        Self {
            cell: SVector::from_fn(|i, _| (x_box.hi()[i] - x_box.lo()[i]) / intervals),
            normalised: 1.0 / intervals,
            scale: SVector::from_fn(|i, _| {
                let w = x_box.hi()[i] - x_box.lo()[i];
                if w > 0.0 {
                    1.0 / w
                } else {
                    0.0
                }
            }),
        }
    }

    /// Up to `count` points from `order` (indices into `points`, best candidates first)
    /// that are more than `1.5 spacing` apart (in box-normalised coordinates).
    pub(super) fn spread(
        &self,
        order: &[usize],
        points: &[SVector<f64, N>],
        spacing: f64,
        count: usize,
    ) -> Vec<SVector<f64, N>> {
        let mut chosen: Vec<SVector<f64, N>> = Vec::new();
        for &i in order {
            if chosen.len() >= count {
                break;
            }
            let Some(x) = points.get(i) else {
                continue;
            };
            let far = chosen
                .iter()
                .all(|y| (x - y).component_mul(&self.scale).amax() > 1.5 * spacing);
            if far {
                chosen.push(*x);
            }
        }
        chosen
    }
}

impl<'a, const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>
    Synthesis<'a, N, M, P, Pl>
{
    /// Everything before the first SDP: check the plant's boxes, build the synthesis
    /// points, choose the bases, combine the points with the input samples, build the
    /// verification points.
    ///
    /// # Errors
    /// As [`super::synthesize`], for the settings, the plant's boxes and the plant's
    /// values at the points.
    pub(super) fn plan(
        plant: &'a Pl,
        settings: &'a SynthesisSettings,
        start: Instant,
        observer: &'a dyn crate::Progress,
    ) -> Result<Self, MetricError> {
        let x_box = plant.state_box();
        let u_box = plant.input_box();
        let v_box = plant.exogenous_box();
        check_box(&x_box, "state box")?;
        check_box(&u_box, "input box")?;
        check_box(&v_box, "exogenous range")?;
        let points = synthesis_points(&x_box, settings)?;
        // Which states the input and the exogenous input act on.
        let input_driven = driven_states(&points, |x, i| {
            let b = plant.input_matrix(x);
            (0..M).any(|j| b[(i, j)] != 0.0)
        });
        let exo_driven = driven_states(&points, |x, i| {
            let b = plant.exogenous_matrix(x);
            (0..P).any(|j| b[(i, j)] != 0.0)
        });
        let (w_basis, l_basis) = bases::<N>(settings, &input_driven)?;
        let inputs = input_set(plant, settings, &u_box, &v_box, &w_basis, &exo_driven)?;
        let synthesis = PointSet::new(plant, &inputs, points)?;
        let (verification, grid) = verification_points(plant, settings, &x_box, &inputs)?;
        let l2 = matches!(settings.objective, Objective::L2Gain { .. });
        let assembly = assembly_data(settings);
        let plan = Plan {
            x_box,
            inputs,
            layout: Layout::new(N, M, P, w_basis, l_basis, l2),
            cut_level: settings.cut_fraction * assembly.eps,
            assembly,
            grid,
        };
        Ok(Self {
            plant,
            settings,
            start,
            plan,
            synthesis,
            verification,
            progress: Progress::default(),
            observer,
        })
    }
}

/// A state box that is not empty and finite.
fn check_box<const D: usize>(b: &BoxSet<D>, what: &str) -> Result<(), MetricError> {
    for i in 0..D {
        let (lo, hi) = (b.lo()[i], b.hi()[i]);
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(MetricError::InvalidSettings(format!(
                "the plant's {what} has component {i} = [{lo}, {hi}]; it must be a finite, non-empty box (validate the plant's parameters)"
            )));
        }
    }
    Ok(())
}

/// The synthesis points: the tensor grid and the user's points.
fn synthesis_points<const N: usize>(
    x_box: &BoxSet<N>,
    settings: &SynthesisSettings,
) -> Result<Vec<SVector<f64, N>>, MetricError> {
    let mut points = tensor_grid(x_box, settings.grid_per_dim)?;
    for (index, p) in settings.extra_points.iter().enumerate() {
        let bad = |reason| MetricError::InvalidPoint {
            index,
            point: p.clone(),
            reason,
        };
        if p.len() != N {
            return Err(bad("wrong length (must equal the plant's state dimension)"));
        }
        let x = SVector::<f64, N>::from_column_slice(p);
        if x.iter().any(|v| !v.is_finite()) {
            return Err(bad("not finite"));
        }
        if !x_box.contains(&x) {
            return Err(bad("outside the plant's state box"));
        }
        points.push(x);
    }
    Ok(points)
}

/// The states whose row of a matrix function is nonzero at some point.
fn driven_states<const N: usize>(
    points: &[SVector<f64, N>],
    row_nonzero: impl Fn(&SVector<f64, N>, usize) -> bool,
) -> Vec<bool> {
    (0..N)
        .map(|i| points.iter().any(|x| row_nonzero(x, i)))
        .collect()
}

/// The bases of `W` and `L`: the settings' states, by default for `W` those the input
/// does not act on (`input_driven`) and for `L` all.
///
/// # Errors
/// [`MetricError::InputDrivenMetric`] when `W` depends on an input-driven state and the
/// input box is not gridded; the basis errors of [`Monomials::new`].
fn bases<const N: usize>(
    settings: &SynthesisSettings,
    input_driven: &[bool],
) -> Result<(Monomials, Monomials), MetricError> {
    let w_states: Vec<usize> = match &settings.w_states {
        Some(v) => v.clone(),
        None => (0..N).filter(|&i| !input_driven[i]).collect(),
    };
    let l_states: Vec<usize> = match &settings.l_states {
        Some(v) => v.clone(),
        None => (0..N).collect(),
    };
    let w_basis = Monomials::new(N, &w_states, settings.w_degree)?;
    let l_basis = Monomials::new(N, &l_states, settings.l_degree)?;
    if settings.input_grid_per_dim == 0 {
        if let Some(&state) = w_basis.vars().iter().find(|&&i| input_driven[i]) {
            return Err(MetricError::InputDrivenMetric { state });
        }
    }
    Ok((w_basis, l_basis))
}

/// The inputs and exogenous inputs combined with every state point: the gridded input box
/// (or its point nearest 0), the nominal exogenous input, and the corners of the
/// exogenous range when it acts on a state `W` depends on (`exo_driven`).
fn input_set<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    plant: &Pl,
    settings: &SynthesisSettings,
    u_box: &BoxSet<M>,
    v_box: &BoxSet<P>,
    w_basis: &Monomials,
    exo_driven: &[bool],
) -> Result<InputSet<M, P>, MetricError> {
    let inputs = if settings.input_grid_per_dim == 0 {
        vec![u_box.project(&SVector::zeros())]
    } else {
        tensor_grid(u_box, settings.input_grid_per_dim)?
    };
    let nominal = plant.nominal_exogenous();
    if nominal.iter().any(|v| !v.is_finite()) {
        return Err(MetricError::InvalidSettings(
            "the plant's nominal exogenous input is not finite".into(),
        ));
    }
    let mut exogenous = vec![nominal];
    if w_basis.vars().iter().any(|&i| exo_driven[i]) {
        exogenous.extend(v_box.corners());
    }
    Ok(InputSet { inputs, exogenous })
}

/// The verification points (the grid `verify_refinement` times finer per axis than the
/// synthesis grid, and the random points) with their samples, and that grid's spacing.
fn verification_points<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    plant: &Pl,
    settings: &SynthesisSettings,
    x_box: &BoxSet<N>,
    inputs: &InputSet<M, P>,
) -> Result<(PointSet<N, M, P>, GridSpacing<N>), MetricError> {
    let fine = settings
        .verify_refinement
        .saturating_mul(settings.grid_per_dim - 1)
        .saturating_add(1);
    let mut points = tensor_grid(x_box, fine)?;
    points.extend(random_points(
        x_box,
        settings.verify_random_points,
        settings.seed,
    ));
    let grid = GridSpacing::new(x_box, fine);
    Ok((PointSet::new(plant, inputs, points)?, grid))
}

/// The SDP's data besides the samples: the margin `eps = margin * w_lo` and the objective
/// weight of `w_hi`.
fn assembly_data(settings: &SynthesisSettings) -> AssemblyData {
    AssemblyData {
        beta: settings.beta,
        eps: settings.margin * settings.w_lo,
        w_lo: settings.w_lo,
        w_hi_cost: match settings.objective {
            Objective::ConditionNumber => 1.0,
            Objective::L2Gain { w_hi_weight } => w_hi_weight / settings.w_lo,
        },
    }
}

/// The states the input acts on (a nonzero row of `B_u` at some point of the synthesis
/// grid): what the default `w_states` leaves out.
///
/// # Errors
/// [`MetricError::InvalidSettings`] for a bad state box or grid.
pub(super) fn input_driven_states<
    const N: usize,
    const M: usize,
    const P: usize,
    Pl: Plant<N, M, P>,
>(
    plant: &Pl,
    settings: &SynthesisSettings,
) -> Result<Vec<bool>, MetricError> {
    let x_box = plant.state_box();
    check_box(&x_box, "state box")?;
    let points = synthesis_points(&x_box, settings)?;
    Ok(driven_states(&points, |x, i| {
        let b = plant.input_matrix(x);
        (0..M).any(|j| b[(i, j)] != 0.0)
    }))
}
