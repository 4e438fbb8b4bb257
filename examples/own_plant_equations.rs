//! Bring your own plant as equations: the oscillator of `own_plant.rs`, written as text
//! (issue 22) instead of a `Plant` impl, loaded at run time, its metric synthesised and
//! proven, the CCMPC run on it. No Rust to write for the model: the same table can live in
//! a file (pass its path as the first argument to load that instead).
//!
//! ```sh
//! cargo run --release --example own_plant_equations
//! cargo run --release --example own_plant_equations -- my_plant.toml
//! ```
use ctmpc::model::EquationPlant;
use ctmpc::prelude::*;
use nalgebra::vector;

/// The damped nonlinear oscillator of `own_plant.rs`:
/// x1+ = x1 + tau x2, x2+ = x2 + tau (-x1 - x2/2 + x1^2/2 + u + nu).
const OSCILLATOR: &str = r#"
name = "oscillator"
time = "continuous"
dt = 0.1
integrator = "euler"
states = ["x1", "x2"]
inputs = ["u"]
exogenous = ["nu"]
rhs = ["x2", "-x1 - x2/2 + x1^2/2 + u + nu"]

[box]
x1 = [-1.0, 1.0]
x2 = [-1.0, 1.0]
u = [-5.0, 5.0]
nu = [-1.0, 1.0]
"#;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let text = match std::env::args().nth(1) {
        Some(path) => std::fs::read_to_string(path)?,
        None => OSCILLATOR.to_string(),
    };
    // Parsed and checked once (names, boxes, domain, control-affine form); a mistake in
    // the text is an error naming the equation and the column.
    let plant: EquationPlant<2, 1, 1> = EquationPlant::from_toml(&text)?;
    let (instructions, slots) = plant.model().tape_size();
    println!(
        "{}: tape of {instructions} instructions, {slots} slots",
        plant.name()
    );
    // From here on exactly as own_plant.rs: the metric (the synthesis ends with a proof of
    // eq. tractable_con on the whole box), then the closed loop.
    let settings = SynthesisSettings {
        beta: 0.05,
        grid_per_dim: 8,
        ..Default::default()
    };
    let metric = synthesize(&plant, &settings)?;
    let mut mpc: Ccmpc<EquationPlant<2, 1, 1>, 2, 1, 1> = CcMpc::with_geodesics(
        plant.clone(),
        metric.clone(),
        InputEnergy,
        MpcSettings::default(),
    )?;
    let experiment = Tracking {
        plant: &plant,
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
