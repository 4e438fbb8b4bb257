//! The quadruple-tank process (4 states, 2 inputs) end to end: the scenario, the proven
//! metric, the CCMPC in closed loop with every theory check, the geodesic distance against
//! its closed form.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::Path;

use ctmpc_metric::{Metric, RiemannianMetric};
use ctmpc_model::{Plant, QuadrupleTank};
use ctmpc_sim::scenario::{ControllerKind, Dimensions};
use ctmpc_sim::{obtain_metric, DistanceMeasure, GeodesicDistance, Prepared, Scenario};
use nalgebra::vector;

fn scenario(file: &str) -> Scenario {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios");
    Scenario::load(&dir.join(file)).unwrap()
}

/// The proven P- metric written by `ctmpc synthesize examples/scenarios/quadruple_tank.toml`.
fn metric() -> Metric<4, 2> {
    Metric::from_json(include_str!(
        "../../ctmpc-mpc/tests/data/quadruple_tank_metric.json"
    ))
    .unwrap()
}

/// From the P- operating point to the new lower levels (14, 14) cm under the scheduled
/// draw-off: the CCMPC converges, every constraint of eq. cc_predH is verified by fresh
/// geodesic solves, and both bounds of the theory hold at every step.
#[test]
fn ccmpc_reaches_the_new_setpoint_with_every_theory_check() {
    let s = scenario("quadruple_tank.toml");
    assert_eq!(s.dispatch(Dimensions).unwrap(), (4, 2, 1));
    let plant = s.quadruple_tank().unwrap();
    let p = Prepared::new(s, plant, Some(metric())).unwrap();
    for kind in [ControllerKind::Ccmpc, ControllerKind::FeedbackFf] {
        let r = p.run(kind, None, None).unwrap();
        let sm = &r.summary;
        assert!(r.run.completed(), "{kind:?}: {:?}", r.run.outcome);
        assert!(sm.inputs_in_box && sm.states_in_box);
        let e0 = r.run.steps[0].error_norm;
        assert!(e0 > 2.0, "{e0}");
        assert!(
            sm.final_error < 1e-2 * e0,
            "{kind:?}: final error {}",
            sm.final_error
        );
        assert!(
            sm.max_contraction_residual <= 1e-6,
            "{kind:?}: {}",
            sm.max_contraction_residual
        );
        let t = r.theory.unwrap();
        assert_eq!(t.distance_violations, 0, "{kind:?}: {}", t.report());
        assert_eq!(t.euclidean_violations, 0, "{kind:?}: {}", t.report());
        if kind == ControllerKind::Ccmpc {
            assert_eq!(sm.fallback_share, 0.0);
        }
        // The lower levels end at the setpoint.
        let last = r.run.final_state;
        assert!(
            (last[0] - 14.0).abs() < 0.05 && (last[1] - 14.0).abs() < 0.05,
            "{last}"
        );
    }
}

/// The metric is constant (every level is pumped, so `W` may not depend on the state), so
/// geodesics are straight lines and `d(x*, x) = |x - x*|_M`: the pseudospectral solver
/// agrees with that closed form.
#[test]
fn geodesic_distance_is_the_constant_metric_norm() {
    let m = metric();
    let m_matrix = m.m(&vector![10.0, 10.0, 10.0, 10.0]).unwrap();
    let mut d = GeodesicDistance::new(m.clone(), Default::default()).unwrap();
    for (a, b) in [
        (vector![14.0, 14.0, 1.7, 1.7], vector![12.3, 12.8, 1.6, 1.4]),
        (vector![1.0, 20.0, 1.0, 20.0], vector![20.0, 1.0, 20.0, 1.0]),
        (vector![5.0, 6.0, 7.0, 8.0], vector![5.1, 5.9, 7.2, 7.7]),
    ] {
        let dx = b - a;
        let exact = dx.dot(&(m_matrix * dx)).sqrt();
        let got = d.distance(&a, &b).unwrap();
        assert!(
            (got - exact).abs() <= 1e-10 * (1.0 + exact),
            "{got} vs {exact}"
        );
    }
}

/// The scenario's synthesis ends in a proof on the whole 4-D box (about a minute on two
/// cores), and the proven margin is below the smallest eigenvalue of eq. tractable_con at
/// random points that neither the synthesis grid nor the proof's cells were built from.
#[test]
fn quadruple_tank_metric_is_synthesised_and_proven() {
    let s = scenario("quadruple_tank.toml");
    let plant = s.quadruple_tank().unwrap();
    let t0 = std::time::Instant::now();
    let (m, _) = obtain_metric(&s, &plant).unwrap();
    let seconds = t0.elapsed().as_secs_f64();
    let proof = m.proof.as_ref().expect("proven");
    assert!(proof.proven_margin > 0.0);
    assert_eq!(proof.state_box.0, vec![1.0; 4]);
    assert!(m.w.basis().vars().is_empty(), "W must be constant");
    // 5^4 grid points (the synthesis used 3^4, the verification 12^4 on another lattice)
    // and 2000 random ones.
    let sampled = ctmpc_metric::sample_margin(&plant, &m, 5, 2000, 7).unwrap();
    assert!(
        proof.proven_margin <= sampled.margin,
        "proven {} above sampled {} at {:?}",
        proof.proven_margin,
        sampled.margin,
        sampled.point
    );
    assert!(seconds < 240.0, "synthesis + proof took {seconds} s");
}

/// P+ (non-minimum phase) is the same plant type with other parameters: the scenario loads,
/// its plant has the published gains, and a P- metric file is refused for it (another plant
/// fingerprint).
#[test]
fn non_minimum_phase_scenario_refuses_the_minimum_phase_metric() {
    let mut s = scenario("quadruple_tank_nmp.toml");
    let plant = s.quadruple_tank().unwrap();
    assert_eq!(plant, QuadrupleTank::non_minimum_phase());
    let dir = std::env::temp_dir().join(format!("ctmpc-qt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("p_minus.json");
    std::fs::write(&file, metric().to_json().unwrap()).unwrap();
    s.metric.file = Some(file);
    let err = obtain_metric(&s, &plant).unwrap_err();
    assert!(err.to_string().contains("plant fingerprint"), "{err}");
    assert_eq!(plant.name(), "quadruple_tank");
}
