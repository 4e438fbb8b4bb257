//! Bring your own plant: implement `Plant`, synthesise a metric, run the CCMPC.
//!
//! ```sh
//! cargo run --release --example own_plant
//! ```
use ctmpc::prelude::*;
use nalgebra::{vector, SMatrix, SVector};

/// A damped nonlinear oscillator, x1+ = x1 + tau x2, x2+ = x2 + tau (-x1 - x2/2 + x1^2/2 + u + nu).
struct Oscillator;

impl Plant<2, 1, 1> for Oscillator {
    fn name(&self) -> &str {
        "oscillator"
    }
    fn drift<T: Real>(&self, x: &SVector<T, 2>) -> SVector<T, 2> {
        let tau = 0.1;
        SVector::<T, 2>::new(
            x[0] + x[1] * tau,
            x[1] + (-x[0] - x[1] * 0.5 + x[0] * x[0] * 0.5) * tau,
        )
    }
    fn input_matrix<T: Real>(&self, _x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        SMatrix::<T, 2, 1>::new(T::from(0.0), T::from(0.1))
    }
    fn exogenous_matrix<T: Real>(&self, x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        self.input_matrix(x)
    }
    fn state_box(&self) -> BoxSet<2> {
        BoxSet::cube_or_empty("X", -1.0, 1.0)
    }
    fn input_box(&self) -> BoxSet<1> {
        BoxSet::cube_or_empty("U", -5.0, 5.0)
    }
    fn exogenous_box(&self) -> BoxSet<1> {
        BoxSet::cube_or_empty("V", -1.0, 1.0)
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let settings = SynthesisSettings {
        beta: 0.05,
        grid_per_dim: 8,
        ..SynthesisSettings::default()
    };
    // Synthesis ends with a proof of eq. tractable_con on the whole box (or an error).
    let metric = synthesize(&Oscillator, &settings)?;
    if let Some(p) = &metric.proof {
        println!(
            "metric proven on the whole box: margin {:.3e}, {:.3e} <= lambda(W) <= {:.3e}, {} cells, {:.2} s",
            p.proven_margin, p.w_lo, p.w_hi, p.cells, p.time_s
        );
    }
    let (steps, horizon) = (100, 5);
    let reference = Trajectory::generate(
        &Oscillator,
        &vector![0.0, 0.0],
        steps + horizon,
        |_| SVector::zeros(),
        |_| SVector::zeros(),
        true,
    )?;
    let realisation = Disturbance::paper(7).realise::<1>(steps + horizon)?;
    let settings = MpcSettings {
        horizon,
        ..MpcSettings::default()
    };
    let mut mpc: Ccmpc<Oscillator, 2, 1, 1> =
        CcMpc::with_geodesics(Oscillator, metric.clone(), InputEnergy, settings)?;
    let setup = RunSetup {
        scenario: "own_plant",
        plant: &Oscillator,
        x0: vector![0.6, -0.4],
        steps,
        reference: &reference,
        realisation: &realisation,
        forecast_model: ForecastModel::Deterministic,
    };
    let mut distance = GeodesicDistance::new(metric, Default::default())?;
    let run = simulate(&setup, &mut mpc, &mut distance, None)?;
    let s = Summary::of(&run);
    println!("own plant: sum|x - x*| = {:.4}, sum u^2 = {:.4}, final |x - x*| = {:.2e}, d: {:.3e} -> {:.3e}", s.tracking, s.input_energy, s.final_error, run.steps[0].distance, run.final_distance);
    Ok(())
}
