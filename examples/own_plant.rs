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
    // The metric; the synthesis ends with a proof of eq. tractable_con on the whole box.
    let settings = SynthesisSettings {
        beta: 0.05,
        grid_per_dim: 8,
        ..Default::default()
    };
    let metric = synthesize(&Oscillator, &settings)?;
    let settings = MpcSettings::default();
    let mut mpc: Ccmpc<Oscillator, 2, 1, 1> =
        CcMpc::with_geodesics(Oscillator, metric.clone(), InputEnergy, settings)?;
    let experiment = Tracking {
        plant: &Oscillator,
        x0: vector![0.6, -0.4],
        x_star0: vector![0.0, 0.0],
        steps: 100,
        disturbance: &Disturbance::paper(7),
        forecast_model: ForecastModel::Deterministic,
    };
    let r = experiment.run(&mut mpc, &metric)?;
    let s = r.summary;
    println!(
        "sum|x - x*| = {:.4}, sum u^2 = {:.4}, final |x - x*| = {:.2e}",
        s.tracking, s.input_energy, s.final_error
    );
    println!("{}", r.theory.report());
    Ok(())
}
