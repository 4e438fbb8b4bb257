//! The quadruple tank's synthesis and proof, timed (the figures of issue 23 item 7):
//!
//! `cargo run --release -p ctmpc-metric --example quadruple_tank_proof [-- FILE]`
//!
//! With a metric file `FILE`, proves that metric only. Without, synthesises the preset [`SynthesisSettings::quadruple_tank`] for the P- plant (every
//! proof round included), then proves the synthesised metric again alone, and prints the
//! wall times, cells and depth of each part. `RAYON_NUM_THREADS=1` gives the single-core
//! figures. The criterion benches `metric/quadruple_tank/{synthesis,proof}` in
//! `benches/metric.rs` time the same two calls.

use std::time::Instant;

use ctmpc_metric::{prove, synthesize, Metric, ProofOutcome, ProofSettings, SynthesisSettings};
use ctmpc_model::QuadrupleTank;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let plant = QuadrupleTank::default();
    let settings = SynthesisSettings::quadruple_tank();
    println!("threads: {}", rayon::current_num_threads());
    let t = Instant::now();
    let file = std::env::args().nth(1);
    let metric = match &file {
        Some(path) => Metric::<4, 2>::from_json_unproven(&std::fs::read_to_string(path)?)?,
        None => synthesize(&plant, &settings)?,
    };
    let synthesis_s = t.elapsed().as_secs_f64();
    if let (None, Some(r)) = (&file, metric.report.as_ref()) {
        println!(
            "synthesis: {synthesis_s:.2} s (SDP {:.2} s in {} solves, proofs {:.2} s, {} failed proof round(s))",
            r.solve_time_s,
            r.round_reports.len(),
            r.proof_time_s,
            r.proof_rounds
        );
    }
    let t = Instant::now();
    let out = prove(&plant, &metric, &ProofSettings::default())?;
    let proof_s = t.elapsed().as_secs_f64();
    match out {
        ProofOutcome::Proven(p) => {
            println!(
                "proof: {proof_s:.2} s, margin {:e}, w in [{:e}, {:e}], {} cells, depth {}",
                p.proven_margin, p.w_lo, p.w_hi, p.cells, p.max_depth
            );
            for part in &p.parts {
                println!(
                    "  {}: bound {:e} over ({}), {} cells, depth {}, {:.2} s",
                    part.what,
                    part.bound,
                    part.varying.join(", "),
                    part.cells,
                    part.max_depth,
                    part.time_s
                );
            }
        }
        ProofOutcome::NotProven(f) => println!("proof: {proof_s:.2} s, {f}"),
    }
    Ok(())
}
