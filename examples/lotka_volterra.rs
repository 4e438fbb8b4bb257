//! The paper's Section V example end to end.
//!
//! ```sh
//! cargo run --release --example lotka_volterra
//! ```
//!
//! 1. synthesises the Lotka-Volterra contraction metric (beta = 0.1, eq. tractable_con)
//!    and writes it to `out/lotka_volterra_metric.json`;
//! 2. runs the contraction-constrained MPC (N = 5, l = |u|^2, eqs. EMPCini, cc_predH) in
//!    closed loop with nu_k = 0.1 sin(0.1 k) + 0.1 w_k measured exactly and forecast with
//!    w = 0, from the reference (0.99, 0.99) and from (1.4, 0.6), T = 300; prints the checks
//!    of the theory and writes CSV, JSON and plots (the paper's Fig. 2 is
//!    `out/lotka_volterra_offset_ccmpc_states.png`);
//! 3. runs the baselines and prints the comparison table.
//!
//! Pass `--seeds K` for a Monte Carlo of the table over K noise realisations.

use std::path::Path;

use ctmpc::sim::app::{
    compare_command, load_scenario, simulate_command, synthesize_command, CommonOptions,
};
use ctmpc::sim::scenario::ControllerKind;
use ctmpc::sim::SimError;

fn main() -> Result<(), SimError> {
    let seeds = std::env::args()
        .skip_while(|a| a != "--seeds")
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenarios");
    let opts = CommonOptions {
        out: Some("out".into()),
        command: std::env::args().skip(1).fold(
            String::from("cargo run --release --example lotka_volterra --"),
            |acc, a| acc + " " + &a,
        ),
        ..CommonOptions::default()
    };

    // 1. The metric, once for both scenarios (same plant and settings).
    let paper = load_scenario(&dir.join("lotka_volterra.toml"), &opts)?;
    let (report, metric_file) = synthesize_command(&paper, &opts)?;
    print!("{report}");
    let opts = CommonOptions {
        metric: Some(metric_file),
        ..opts
    };

    // 2. The paper's controller on both starts.
    let scenarios = [
        load_scenario(&dir.join("lotka_volterra.toml"), &opts)?,
        load_scenario(&dir.join("lotka_volterra_offset.toml"), &opts)?,
    ];
    for s in &scenarios {
        let (report, _) = simulate_command(s, Some(ControllerKind::Ccmpc), 1, &opts)?;
        println!("\n{report}");
    }

    // 3. The baselines.
    let (report, _) = compare_command(&scenarios, &ControllerKind::ALL, seeds, &opts, None)?;
    println!("{report}");
    println!("plots: out/lotka_volterra_offset_ccmpc_overview.png (and *_states, *_input, *_disturbance, *_distance)");
    Ok(())
}
