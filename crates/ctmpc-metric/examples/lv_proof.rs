//! Prove (or refute) a Lotka-Volterra metric file on the paper's box:
//! `cargo run --release -p ctmpc-metric --example lv_proof -- FILE`
//! (default: the sampled-only fixture, which the proof refutes).

use ctmpc_metric::{prove, Metric, ProofOutcome, ProofSettings};
use ctmpc_model::LotkaVolterra;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).unwrap_or_else(|| {
        "crates/ctmpc-metric/tests/data/lv_metric_sampled_violating.json".into()
    });
    let metric = Metric::<2, 1>::from_json_unproven(&std::fs::read_to_string(&path)?)?;
    let t = std::time::Instant::now();
    match prove(
        &LotkaVolterra::default(),
        &metric,
        &ProofSettings::default(),
    )? {
        ProofOutcome::Proven(p) => {
            println!(
                "proven: margin {:.3e}, {:.4e} <= lambda(W) <= {:.4e}, alpha {:?}, {} cells, depth {}, {:.2} s",
                p.proven_margin, p.w_lo, p.w_hi, p.alpha, p.cells, p.max_depth, p.time_s
            );
            for part in &p.parts {
                println!(
                    "  {}: bound {:.3e} over ({}), {} cells, depth {}, {:.2} s, worst cell {:?}",
                    part.what,
                    part.bound,
                    part.varying.join(", "),
                    part.cells,
                    part.max_depth,
                    part.time_s,
                    part.worst_cell
                );
            }
        }
        ProofOutcome::NotProven(f) => println!(
            "{f}\n  witnesses: {:?}",
            &f.witnesses[..f.witnesses.len().min(5)]
        ),
    }
    println!("{:.2} s", t.elapsed().as_secs_f64());
    Ok(())
}
