//! Synthesise the Lotka-Volterra DCCM of the paper's Section V and print what it certifies.
//!
//! `cargo run --release -p ctmpc-metric --example lv_synthesis [-- out.json]`
//!
//! Runs both objectives: (a) the condition-number bound `w_hi / w_lo` (with the L2 gain
//! `alpha` that the resulting gain certifies at the best scaling) and (b) the L2 gain of
//! Cor. dd_synth (eq. LMI_dd, `w_lo = 1e-6`). With a path argument, the metric of (a) is
//! written there as JSON.

use ctmpc_metric::{synthesize, MetricError, SynthesisSettings};
use ctmpc_model::LotkaVolterra;

fn main() -> Result<(), MetricError> {
    let plant = LotkaVolterra::default();
    let runs = [
        ("condition number", SynthesisSettings::lotka_volterra()),
        (
            "L2 gain",
            SynthesisSettings::lotka_volterra().with_l2_gain(),
        ),
    ];
    let mut first = None;
    for (name, settings) in runs {
        let metric = synthesize(&plant, &settings)?;
        let Some(r) = metric.report.as_ref() else {
            continue;
        };
        println!("objective: {name}");
        println!(
            "  w_lo = {:.6e}, w_hi = {:.6e}, w_hi/w_lo = {:.4}",
            r.w_lo, r.w_hi, r.condition_number
        );
        println!(
            "  alpha = {:?} (at scale {:?}), alpha_sdp = {:?}",
            r.alpha, r.alpha_scale, r.alpha_sdp
        );
        println!(
            "  certified margin = {:.3e} at x = {:?} (imposed {:.1e}), l2 margin = {:?}",
            r.sampled_margin, r.worst_point, r.imposed_margin, r.l2_margin
        );
        println!(
            "  rounds = {}, synthesis points = {}, verification points = {}",
            r.rounds, r.synthesis_points, r.verification_points
        );
        println!(
            "  clarabel: {} iterations, {:.3} s solve; total {:.3} s; status {:?}",
            r.iterations, r.solve_time_s, r.total_time_s, r.status
        );
        for rr in &r.round_reports {
            println!(
                "    round {}: {} samples, {} cones, {} ({} it, {:.3} s), objective {:.6e}, margin {:.3e}, cuts {}",
                rr.round, rr.samples, rr.cones, rr.clarabel_status, rr.iterations, rr.solve_time_s,
                rr.objective, rr.verified_margin, rr.cuts_added
            );
        }
        if first.is_none() {
            first = Some(metric);
        }
    }
    // The pitfall of issue 3: W(x_2), L of degree 2 on a 15 x 15 grid with a margin of
    // 1e-3 and no cutting planes is not certified between the grid points; the cutting
    // planes fix it.
    let pitfall = SynthesisSettings {
        w_degree: 2,
        l_degree: 2,
        grid_per_dim: 15,
        ..SynthesisSettings::lotka_volterra()
    };
    let blunt = SynthesisSettings {
        max_rounds: 0,
        ..pitfall.clone()
    };
    println!("pitfall: degree 2/2, 15 x 15 grid, margin 1e-3");
    match synthesize(&plant, &blunt) {
        Ok(m) => println!(
            "  without cutting planes: certified (unexpected), {:?}",
            m.report.map(|r| r.sampled_margin)
        ),
        Err(e) => println!("  without cutting planes: {e}"),
    }
    match synthesize(&plant, &pitfall) {
        Ok(m) => {
            if let Some(r) = m.report {
                println!(
                    "  with cutting planes: w_hi/w_lo = {:.4}, margin {:.3e}, {} rounds, {} points",
                    r.condition_number, r.sampled_margin, r.rounds, r.synthesis_points
                );
            }
        }
        Err(e) => println!("  with cutting planes: {e}"),
    }
    if let (Some(path), Some(metric)) = (std::env::args().nth(1), first) {
        std::fs::write(&path, metric.to_json()?)
            .map_err(|e| MetricError::InvalidSettings(format!("cannot write {path}: {e}")))?;
        println!("wrote {path}");
    }
    Ok(())
}
