//! Synthesis against references: closed-form optima of linear plants, the Lotka-Volterra
//! metric checked at random points (contraction with finite-difference Jacobians, positive
//! definiteness), the JSON round trip, and the error paths.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::OnceLock;

use ctmpc_metric::{
    prove, synthesize, synthesize_lotka_volterra, ContractionMetric, Metric, MetricError,
    Objective, ProofOutcome, ProofSettings, RiemannianMetric, SolveStatus, SynthesisSettings,
    METRIC_FORMAT_VERSION,
};
use ctmpc_model::{BoxSet, LotkaVolterra, Plant, Real};
use nalgebra::{SMatrix, SVector, Vector2};
use proptest::prelude::*;

/// The Lotka-Volterra metric of the preset, synthesised once for all tests.
fn lv_metric() -> &'static Metric<2, 1> {
    static METRIC: OnceLock<Metric<2, 1>> = OnceLock::new();
    METRIC.get_or_init(|| synthesize_lotka_volterra().unwrap())
}

/// A linear plant `x+ = A x + B_u u + B_nu nu` on `[-1, 1]^2`.
#[derive(Debug, Clone, Copy)]
struct Linear2 {
    a: SMatrix<f64, 2, 2>,
    b_u: SMatrix<f64, 2, 1>,
    b_nu: SMatrix<f64, 2, 1>,
}

impl Plant<2, 1, 1> for Linear2 {
    fn name(&self) -> &str {
        "linear2"
    }
    fn drift<T: Real>(&self, x: &SVector<T, 2>) -> SVector<T, 2> {
        SVector::<T, 2>::new(
            x[0] * self.a[(0, 0)] + x[1] * self.a[(0, 1)],
            x[0] * self.a[(1, 0)] + x[1] * self.a[(1, 1)],
        )
    }
    fn input_matrix<T: Real>(&self, _x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        SMatrix::<T, 2, 1>::new(T::from(self.b_u[0]), T::from(self.b_u[1]))
    }
    fn exogenous_matrix<T: Real>(&self, _x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        SMatrix::<T, 2, 1>::new(T::from(self.b_nu[0]), T::from(self.b_nu[1]))
    }
    fn state_box(&self) -> BoxSet<2> {
        BoxSet::cube("state box", -1.0, 1.0).unwrap()
    }
    fn input_box(&self) -> BoxSet<1> {
        BoxSet::cube("input box", -1.0, 1.0).unwrap()
    }
    fn exogenous_box(&self) -> BoxSet<1> {
        BoxSet::cube("exogenous range", -0.5, 0.5).unwrap()
    }
}

/// A scalar linear plant `x+ = a x + b u + b_nu nu` on `[-1, 1]`.
#[derive(Debug, Clone, Copy)]
struct Scalar {
    a: f64,
    b: f64,
    b_nu: f64,
}

impl Plant<1, 1, 1> for Scalar {
    fn name(&self) -> &str {
        "scalar"
    }
    fn drift<T: Real>(&self, x: &SVector<T, 1>) -> SVector<T, 1> {
        SVector::<T, 1>::new(x[0] * self.a)
    }
    fn input_matrix<T: Real>(&self, _x: &SVector<T, 1>) -> SMatrix<T, 1, 1> {
        SMatrix::<T, 1, 1>::new(T::from(self.b))
    }
    fn exogenous_matrix<T: Real>(&self, _x: &SVector<T, 1>) -> SMatrix<T, 1, 1> {
        SMatrix::<T, 1, 1>::new(T::from(self.b_nu))
    }
    fn state_box(&self) -> BoxSet<1> {
        BoxSet::cube("state box", -1.0, 1.0).unwrap()
    }
    fn input_box(&self) -> BoxSet<1> {
        BoxSet::cube("input box", -1.0, 1.0).unwrap()
    }
    fn exogenous_box(&self) -> BoxSet<1> {
        BoxSet::cube("exogenous range", -0.5, 0.5).unwrap()
    }
}

/// Constant `W` and `L` on a small grid (the plant is linear, so every point gives the same
/// LMI).
fn constant_settings() -> SynthesisSettings {
    SynthesisSettings {
        w_degree: 0,
        l_degree: 0,
        grid_per_dim: 3,
        verify_random_points: 20,
        ..SynthesisSettings::default()
    }
}

/// Nilpotent `A = [[0, c], [0, 0]]` without input: eq. tractable_con with constant `W` is the
/// Lyapunov inequality `A^T M A <= (1 - beta) M`, i.e. `(1 - beta) M - c^2 m_11 e_2 e_2^T >= 0`.
/// A reflection symmetry (`A -> -A` under `diag(1, -1)`) makes a diagonal `M` optimal, so
/// the smallest condition number is `w_1 / w_2 = c^2 / (1 - beta)` (when `> 1`).
#[test]
fn condition_number_of_a_nilpotent_lyapunov_inequality() {
    let c = 2.0;
    let beta = 0.1;
    let plant = Linear2 {
        a: SMatrix::<f64, 2, 2>::new(0.0, c, 0.0, 0.0),
        b_u: SMatrix::<f64, 2, 1>::zeros(),
        b_nu: SMatrix::<f64, 2, 1>::zeros(),
    };
    let settings = SynthesisSettings {
        beta,
        margin: 1e-9,
        cut_fraction: 0.0,
        ..constant_settings()
    };
    let metric = synthesize(&plant, &settings).unwrap();
    let r = metric.report.as_ref().unwrap();
    let expected = c * c / (1.0 - beta);
    assert!(
        (r.w_hi_sdp - expected).abs() < 1e-6 * expected,
        "w_hi = {}, expected {expected}",
        r.w_hi_sdp
    );
    assert!((r.condition_number - expected).abs() < 1e-6 * expected);
    // W is diagonal with W_22 = w_lo = 1 and W_11 = w_hi.
    let w = metric.w(&Vector2::zeros());
    assert!((w[(1, 1)] - 1.0).abs() < 1e-6 && (w[(0, 0)] - expected).abs() < 1e-5 * expected);
    assert!(w[(0, 1)].abs() < 1e-5);
    assert_eq!(r.rounds, 0);
}

/// Scalar plant, L2-gain objective: eq. LMI_dd is `[[w, x, b_nu, 0], [x, (1-beta) w, 0, w],
/// [b_nu, 0, gamma, 0], [0, w, 0, 1]] >= 0` with `x = a w + b l`. Its Schur complements give
/// `gamma >= b_nu^2 / (w - x^2 / ((1 - beta) w - w^2))`, so the optimum is deadbeat
/// (`l = -a w / b`, `x = 0`) with the largest `w = 1 - beta`: `alpha^2 = b_nu^2 / (1 - beta)`.
#[test]
fn l2_gain_of_a_scalar_plant_in_closed_form() {
    let (a, b, b_nu, beta) = (1.3, 0.8, 0.7, 0.2);
    let plant = Scalar { a, b, b_nu };
    let settings = SynthesisSettings {
        beta,
        objective: Objective::L2Gain { w_hi_weight: 1e-7 },
        w_lo: 1e-3,
        margin: 1e-7,
        cut_fraction: 0.0,
        ..constant_settings()
    };
    let metric = synthesize(&plant, &settings).unwrap();
    let r = metric.report.as_ref().unwrap();
    let alpha2 = b_nu * b_nu / (1.0 - beta);
    let alpha_sdp = r.alpha_sdp.unwrap();
    assert!(
        (alpha_sdp * alpha_sdp - alpha2).abs() < 1e-6,
        "alpha^2 = {}, expected {alpha2}",
        alpha_sdp * alpha_sdp
    );
    // The proven alpha (eq. LMI_dd on the whole box, at a slightly shrunk scale and
    // inflated gamma, since the optimum lies on the LMI's boundary) is an upper bound of
    // the optimum and close to it.
    let alpha = r.alpha.unwrap();
    assert_eq!(metric.alpha, Some(alpha));
    assert_eq!(metric.proof.as_ref().and_then(|p| p.alpha), Some(alpha));
    assert!(
        alpha * alpha >= alpha2 - 1e-9 && alpha * alpha <= alpha2 * 1.02,
        "proven alpha^2 = {}, optimum {alpha2}",
        alpha * alpha
    );
    let w = metric.w(&SVector::zeros())[(0, 0)];
    assert!((w - (1.0 - beta)).abs() < 1e-6, "w = {w}");
    let k = metric.gain(&SVector::zeros()).unwrap()[(0, 0)];
    assert!(
        (k + a / b).abs() < 1e-4,
        "K = {k}, deadbeat -a/b = {}",
        -a / b
    );
}

/// The paper's case: `W(x_2)` of degree 4, non-negative margin on the fine grid, and the
/// bounds stored in the artifact.
#[test]
fn lotka_volterra_preset_is_certified() {
    let m = lv_metric();
    let r = m.report.as_ref().unwrap();
    assert_eq!(r.w_states, vec![1]);
    assert!(r.w_degree <= 4 && (2..=4).contains(&r.l_degree));
    assert!(r.sampled_margin >= 0.0, "margin {}", r.sampled_margin);
    assert!(matches!(
        r.status,
        SolveStatus::Solved | SolveStatus::AlmostSolved
    ));
    assert!(r.condition_number >= 1.0 && r.condition_number.is_finite());
    assert!(r.alpha.is_some());
    assert_eq!(m.w_lo, r.w_lo);
    assert_eq!(m.w_hi, r.w_hi);
    assert!(r.verification_points >= 45 * 45);
    // dW/dx_1 = 0: the metric does not depend on the input-driven state.
    assert_eq!(
        m.dw(&Vector2::new(0.5, 0.5), 0),
        SMatrix::<f64, 2, 2>::zeros()
    );
}

/// The Jacobian by central differences of the plant's step (independent of the AD).
fn fd_jacobian(plant: &LotkaVolterra, x: &SVector<f64, 2>) -> SMatrix<f64, 2, 2> {
    let h = 1e-6;
    let mut a = SMatrix::<f64, 2, 2>::zeros();
    for j in 0..2 {
        let mut xp = *x;
        let mut xm = *x;
        xp[j] += h;
        xm[j] -= h;
        let d = (plant.step_unchecked(&xp, &SVector::zeros(), &SVector::zeros())
            - plant.step_unchecked(&xm, &SVector::zeros(), &SVector::zeros()))
            / (2.0 * h);
        a.set_column(j, &d);
    }
    a
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// eq. pre ctr con at random states and directions:
    /// `delta^T (A + B_u K)^T M(x_+) (A + B_u K) delta <= (1 - beta) delta^T M(x) delta`.
    #[test]
    fn lv_metric_contracts(
        x1 in 0.1f64..=2.0, x2 in 0.1f64..=2.0,
        d1 in -1.0f64..1.0, d2 in -1.0f64..1.0,
    ) {
        let m = lv_metric();
        let plant = LotkaVolterra::default();
        let x = Vector2::new(x1, x2);
        let delta = Vector2::new(d1, d2);
        prop_assume!(delta.norm() > 1e-3);
        let a = fd_jacobian(&plant, &x);
        let k = m.gain(&x).unwrap();
        let ac = a + Vector2::new(1.0, 0.0) * k;
        let x_next = plant.step_unchecked(&x, &SVector::zeros(), &SVector::zeros());
        let m_next = m.m(&x_next).unwrap();
        let m_here = m.m(&x).unwrap();
        let lhs = (ac * delta).dot(&(m_next * ac * delta));
        let rhs = (1.0 - m.beta()) * delta.dot(&(m_here * delta));
        // The certified margin mu >= 0 gives rhs - lhs >= mu |M delta|^2 at checked points;
        // allow finite-difference and rounding error only.
        prop_assert!(lhs <= rhs + 1e-7 * rhs.abs(), "lhs {lhs} > rhs {rhs} at x = {x:?}");
    }

    /// `W` is positive definite, within the stored bounds, at random states and their next
    /// states (under any admissible input: W does not depend on x_1).
    #[test]
    fn lv_metric_is_positive_definite(
        x1 in 0.1f64..=2.0, x2 in 0.1f64..=2.0, u in -1.0f64..=1.0, nu in -0.5f64..=0.5,
    ) {
        let m = lv_metric();
        let plant = LotkaVolterra::default();
        let x = Vector2::new(x1, x2);
        let xn = plant.step_unchecked(&x, &SVector::from([u]), &SVector::from([nu]));
        for y in [x, xn] {
            let e = m.w(&y).symmetric_eigenvalues();
            prop_assert!(e.min() > 0.0);
            prop_assert!(e.min() >= m.w_lo * (1.0 - 1e-3), "{} < w_lo {}", e.min(), m.w_lo);
            prop_assert!(e.max() <= m.w_hi * (1.0 + 1e-3), "{} > w_hi {}", e.max(), m.w_hi);
        }
    }
}

/// JSON round trip: the same bits, the same text.
#[test]
fn json_round_trip_is_exact() {
    let m = lv_metric();
    let json = m.to_json().unwrap();
    let back = Metric::<2, 1>::from_json(&json).unwrap();
    assert_eq!(&back, m);
    assert_eq!(back.to_json().unwrap(), json);
    for (p, q) in m.w.coeffs().iter().zip(back.w.coeffs()) {
        for (a, b) in p.iter().zip(q.iter()) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }
    assert_eq!(back.version, METRIC_FORMAT_VERSION);
    let x = Vector2::new(0.37, 1.91);
    assert_eq!(back.gain(&x).unwrap(), m.gain(&x).unwrap());
}

#[test]
fn json_of_another_version_is_rejected() {
    let mut m = lv_metric().clone();
    m.version = METRIC_FORMAT_VERSION + 1;
    let json = serde_json::to_string(&m).unwrap();
    assert!(matches!(
        Metric::<2, 1>::from_json(&json),
        Err(MetricError::FormatVersion { .. })
    ));
    assert!(matches!(
        Metric::<2, 1>::from_json("{\"version\": 1}"),
        Err(MetricError::Json(_))
    ));
}

/// `A = diag(1.2, 0.5)`, input on state 2 only: state 1 is unstable and uncontrollable, so
/// no metric contracts (and `beta = 1` never can with a positive margin).
#[test]
fn uncontrollable_plant_is_infeasible() {
    let plant = Linear2 {
        a: SMatrix::<f64, 2, 2>::new(1.2, 0.0, 0.0, 0.5),
        b_u: SMatrix::<f64, 2, 1>::new(0.0, 1.0),
        b_nu: SMatrix::<f64, 2, 1>::zeros(),
    };
    for beta in [0.1, 1.0] {
        let settings = SynthesisSettings {
            beta,
            ..constant_settings()
        };
        match synthesize(&plant, &settings) {
            Err(MetricError::Infeasible { advice, .. }) => {
                assert!(advice.contains("smaller beta"))
            }
            other => panic!("expected Infeasible, got {other:?}"),
        }
    }
}

/// A plant whose Jacobian is NaN on part of the box: the error names the point.
#[derive(Debug, Clone, Copy)]
struct SqrtPlant;

impl Plant<2, 1, 1> for SqrtPlant {
    fn name(&self) -> &str {
        "sqrt"
    }
    fn drift<T: Real>(&self, x: &SVector<T, 2>) -> SVector<T, 2> {
        // sqrt(x_1 - 0.5) is NaN for x_1 < 0.5.
        SVector::<T, 2>::new((x[0] - 0.5).sqrt(), x[1] * 0.5)
    }
    fn input_matrix<T: Real>(&self, _x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        SMatrix::<T, 2, 1>::new(T::from(1.0), T::from(0.0))
    }
    fn exogenous_matrix<T: Real>(&self, _x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        SMatrix::<T, 2, 1>::zeros()
    }
    fn state_box(&self) -> BoxSet<2> {
        BoxSet::cube("state box", 0.0, 1.0).unwrap()
    }
    fn input_box(&self) -> BoxSet<1> {
        BoxSet::cube("input box", -1.0, 1.0).unwrap()
    }
    fn exogenous_box(&self) -> BoxSet<1> {
        BoxSet::cube("exogenous range", 0.0, 0.0).unwrap()
    }
}

#[test]
fn nan_in_the_plant_names_the_point() {
    let err = synthesize(&SqrtPlant, &constant_settings()).unwrap_err();
    match &err {
        MetricError::NonFinitePlant { point, .. } => {
            assert!(point[0] < 0.5, "{point:?}");
            assert!(err.to_string().contains(&format!("{point:?}")));
        }
        other => panic!("expected NonFinitePlant, got {other:?}"),
    }
}

#[test]
fn metric_on_an_input_driven_state_needs_an_input_grid() {
    let settings = SynthesisSettings {
        w_states: Some(vec![0, 1]),
        ..SynthesisSettings::lotka_volterra()
    };
    assert!(matches!(
        synthesize(&LotkaVolterra::default(), &settings),
        Err(MetricError::InputDrivenMetric { state: 0 })
    ));
}

#[test]
fn bad_settings_are_typed_errors() {
    let lv = LotkaVolterra::default();
    let cases = [
        SynthesisSettings {
            beta: 0.0,
            ..SynthesisSettings::default()
        },
        SynthesisSettings {
            grid_per_dim: 1,
            ..SynthesisSettings::default()
        },
        SynthesisSettings {
            verify_refinement: 2,
            ..SynthesisSettings::default()
        },
        SynthesisSettings {
            w_lo: f64::NAN,
            ..SynthesisSettings::default()
        },
        SynthesisSettings {
            w_states: Some(vec![1, 1]),
            ..SynthesisSettings::default()
        },
        SynthesisSettings {
            input_grid_per_dim: 1,
            ..SynthesisSettings::default()
        },
        SynthesisSettings {
            grid_per_dim: 100_000,
            ..SynthesisSettings::default()
        },
        SynthesisSettings {
            verify_refinement: usize::MAX,
            ..SynthesisSettings::default()
        },
    ];
    for s in cases {
        assert!(matches!(
            synthesize(&lv, &s),
            Err(MetricError::InvalidSettings(_))
        ));
    }
    let s = SynthesisSettings {
        w_states: Some(vec![5]),
        ..SynthesisSettings::default()
    };
    assert!(matches!(
        synthesize(&lv, &s),
        Err(MetricError::InvalidSettings(_))
    ));
    for (p, bad) in [
        (vec![1.0], "length"),
        (vec![5.0, 1.0], "box"),
        (vec![f64::NAN, 1.0], "finite"),
    ] {
        let s = SynthesisSettings {
            extra_points: vec![p],
            ..SynthesisSettings::default()
        };
        match synthesize(&lv, &s) {
            Err(MetricError::InvalidPoint { reason, .. }) => assert!(reason.contains(bad)),
            other => panic!("expected InvalidPoint, got {other:?}"),
        }
    }
}

#[test]
fn settings_round_trip_through_json() {
    let s = SynthesisSettings::lotka_volterra().with_l2_gain();
    let json = serde_json::to_string(&s).unwrap();
    let back: SynthesisSettings = serde_json::from_str(&json).unwrap();
    assert_eq!(back, s);
    back.validate().unwrap();
}

/// The worst contraction ratio `max_delta (delta^T A_c^T M_+ A_c delta) / (delta^T M delta)`
/// (a generalised eigenvalue, with finite-difference Jacobians) over many random states and
/// the box corners is at most `1 - beta`, and close to it (the condition-number objective
/// makes the LMI active, so this check is sharp).
#[test]
fn lv_worst_contraction_ratio_is_one_minus_beta() {
    use rand::{Rng, SeedableRng};
    let m = lv_metric();
    let plant = LotkaVolterra::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    let mut points: Vec<Vector2<f64>> = (0..20_000)
        .map(|_| Vector2::new(rng.random_range(0.1..=2.0), rng.random_range(0.1..=2.0)))
        .collect();
    points.extend(plant.state_box().corners());
    let mut worst: f64 = 0.0;
    for x in points {
        let a = fd_jacobian(&plant, &x);
        let ac = a + Vector2::new(1.0, 0.0) * m.gain(&x).unwrap();
        let xn = plant.step_unchecked(&x, &SVector::zeros(), &SVector::zeros());
        let m_next = m.m(&xn).unwrap();
        // M = C C^T; ratio = lambda_max(C^{-1} A_c^T M_+ A_c C^{-T}).
        let c = m.m(&x).unwrap().cholesky().unwrap();
        let l_inv = c.l().try_inverse().unwrap();
        let g = l_inv * ac.transpose() * m_next * ac * l_inv.transpose();
        let r = g.symmetric_eigenvalues().max();
        if r > worst {
            worst = r;
            eprintln!("ratio {r} at {x:?}");
        }
    }
    let target = 1.0 - m.beta();
    assert!(
        worst <= target + 1e-7,
        "worst ratio {worst} > 1 - beta = {target}"
    );
    assert!(
        worst >= target - 0.05,
        "worst ratio {worst} far below 1 - beta: check is not sharp"
    );
}

/// `W` over both Lotka-Volterra states (the input moves `x_1`) with the input box gridded
/// explicitly: the LMI is imposed for every gridded `u` (and, since `nu` also moves `x_1`,
/// every corner of the exogenous range), so `W(x_+)` is evaluated at the true next states.
/// Sampled only (`prove: false`): the proof then has to cover every `u` and `nu` too, and
/// it finds this metric violated between the samples (checked densely at the witness).
#[test]
fn metric_on_an_input_driven_state_with_an_input_grid() {
    let plant = LotkaVolterra::default();
    let settings = SynthesisSettings {
        prove: false,
        w_states: Some(vec![0, 1]),
        w_degree: 2,
        l_degree: 2,
        grid_per_dim: 5,
        input_grid_per_dim: 2,
        verify_random_points: 100,
        verify_local_points: 8,
        ..SynthesisSettings::lotka_volterra()
    };
    let m = synthesize(&plant, &settings).unwrap();
    let r = m.report.as_ref().unwrap();
    assert_eq!(r.w_states, vec![0, 1]);
    assert!(r.sampled_margin >= 0.0);
    // 2 inputs x (nominal + 2 corners) exogenous inputs per state point.
    assert_eq!(r.round_reports[0].samples, 25 * 2 * 3);
    // Contraction at a state under a nonzero input, with x_+ under that input.
    let x = Vector2::new(1.2, 0.4);
    let u = SVector::from([0.7]);
    let xn = plant.step_unchecked(&x, &u, &SVector::zeros());
    let jac = plant.jacobians(&x, &u, &SVector::zeros());
    let ac = jac.a + jac.b_u * m.gain(&x).unwrap();
    let c = m.m(&x).unwrap().cholesky().unwrap();
    let l_inv = c.l().try_inverse().unwrap();
    let g = l_inv * ac.transpose() * m.m(&xn).unwrap() * ac * l_inv.transpose();
    assert!(g.symmetric_eigenvalues().max() <= 1.0 - m.beta() + 1e-9);
    assert!(m.proof.is_none() && m.report.as_ref().unwrap().proven_margin.is_none());

    // The proof splits (x1, x2, u, nu) and finds a violating (x, u, nu) between the
    // sampled inputs; the contraction ratio there, computed densely, exceeds 1 - beta.
    let proof = ProofSettings {
        max_counterexamples: 1,
        ..ProofSettings::default()
    };
    let ProofOutcome::NotProven(f) = prove(&plant, &m, &proof).unwrap() else {
        panic!("a metric sampled at two inputs should not be proven for every input");
    };
    assert!(f.counterexample, "{f}");
    assert_eq!(f.varying, vec!["x1", "x2", "u1", "nu1"]);
    let w = &f.witnesses[0];
    let (x, u, nu) = (
        Vector2::new(w[0], w[1]),
        SVector::from([w[2]]),
        SVector::from([w[3]]),
    );
    let xn = plant.step_unchecked(&x, &u, &nu);
    let jac = plant.jacobians(&x, &u, &nu);
    let ac = jac.a + jac.b_u * m.gain(&x).unwrap();
    let worst = match (m.m(&x), m.m(&xn)) {
        (Ok(mx), Ok(mn)) => {
            let c = mx.cholesky().unwrap();
            let l_inv = c.l().try_inverse().unwrap();
            let g = l_inv * ac.transpose() * mn * ac * l_inv.transpose();
            g.symmetric_eigenvalues().max()
        }
        // W(x_+) indefinite at the witness: the LMI is violated outright.
        _ => f64::INFINITY,
    };
    assert!(worst > 1.0 - m.beta(), "witness {w:?}: ratio {worst}");
}

/// The Lotka-Volterra metric of the L2-gain objective, synthesised once.
fn lv_l2_metric() -> &'static Metric<2, 1> {
    static METRIC: OnceLock<Metric<2, 1>> = OnceLock::new();
    METRIC.get_or_init(|| {
        synthesize(
            &LotkaVolterra::default(),
            &SynthesisSettings::lotka_volterra().with_l2_gain(),
        )
        .unwrap()
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// The differential dissipation inequality behind Cor. dd_synth with `Q = -I`, `S = 0`,
    /// `R = alpha^2 I` (eq. diff diss sub), checked directly at random states and
    /// directions with `M_t = (t W)^{-1}` and finite-difference Jacobians:
    /// `V(x_+, A_c dx + B_nu dnu) - (1 - beta) V(x, dx) <= -|dx|^2 + alpha^2 |dnu|^2`.
    /// This is the sign-corrected form (`(1 - beta) M - I`) that eq. LMI_dd encodes.
    #[test]
    fn lv_l2_metric_is_dissipative(
        x1 in 0.1f64..=2.0, x2 in 0.1f64..=2.0,
        d1 in -1.0f64..1.0, d2 in -1.0f64..1.0, dnu in -1.0f64..1.0,
    ) {
        let m = lv_l2_metric();
        let r = m.report.as_ref().unwrap();
        let (alpha, t) = (r.alpha.unwrap(), r.alpha_scale.unwrap());
        let plant = LotkaVolterra::default();
        let x = Vector2::new(x1, x2);
        let dx = Vector2::new(d1, d2);
        let a = fd_jacobian(&plant, &x);
        let ac = a + Vector2::new(1.0, 0.0) * m.gain(&x).unwrap();
        let b_nu = Vector2::new(1.0, 0.0);
        let xn = plant.step_unchecked(&x, &SVector::zeros(), &SVector::zeros());
        let m_next = m.m(&xn).unwrap() / t;
        let m_here = m.m(&x).unwrap() / t;
        let dxn = ac * dx + b_nu * dnu;
        let lhs = dxn.dot(&(m_next * dxn)) - (1.0 - m.beta()) * dx.dot(&(m_here * dx));
        let rhs = -dx.norm_squared() + alpha * alpha * dnu * dnu;
        let scale = dxn.dot(&(m_next * dxn)).abs() + dx.dot(&(m_here * dx)).abs();
        prop_assert!(lhs <= rhs + 1e-6 * scale, "{lhs} > {rhs} at x = {x:?}");
    }
}

/// The pitfall of issue 3: `W(x_2)`, `L` of degree 2 on a 15 x 15 grid with a margin of
/// `1e-3` and no cutting planes has a smallest eigenvalue of about -0.2 between the grid
/// points; the verification finds it and synthesis refuses to return the metric.
#[test]
fn grid_margin_alone_is_not_a_certificate() {
    let settings = SynthesisSettings {
        w_degree: 2,
        l_degree: 2,
        grid_per_dim: 15,
        max_rounds: 0,
        ..SynthesisSettings::lotka_volterra()
    };
    match synthesize(&LotkaVolterra::default(), &settings) {
        Err(MetricError::NotCertified { margin, rounds, .. }) => {
            assert!(margin < -0.1, "margin {margin}");
            assert_eq!(rounds, 0);
        }
        other => panic!("expected NotCertified, got {other:?}"),
    }
}

/// A hand-edited file whose basis exponents do not match its degree is rejected, not
/// evaluated.
#[test]
fn json_with_an_inconsistent_basis_is_rejected() {
    let mut v: serde_json::Value = serde_json::from_str(&lv_metric().to_json().unwrap()).unwrap();
    v["w"]["basis"]["degree"] = serde_json::json!(7);
    assert!(matches!(
        Metric::<2, 1>::from_json(&v.to_string()),
        Err(MetricError::InvalidSettings(_))
    ));
    let mut v: serde_json::Value = serde_json::from_str(&lv_metric().to_json().unwrap()).unwrap();
    v["l"]["basis"]["exponents"][1] = serde_json::json!([1]);
    assert!(Metric::<2, 1>::from_json(&v.to_string()).is_err());
}

/// The relative difference of two coefficient lists, checked to `tol`.
fn coefficients_agree(a: &Metric<2, 1>, b: &Metric<2, 1>, tol: f64) -> f64 {
    let flat = |m: &Metric<2, 1>| -> Vec<f64> {
        let w = m.w.coeffs().iter().flat_map(|c| c.iter().copied());
        w.chain(m.l.coeffs().iter().flat_map(|c| c.iter().copied()))
            .collect()
    };
    let (fa, fb) = (flat(a), flat(b));
    assert_eq!(fa.len(), fb.len());
    let scale = fa.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    let worst = fa
        .iter()
        .zip(&fb)
        .fold(0.0f64, |s, (x, y)| s.max((x - y).abs() / scale));
    assert!(
        worst <= tol,
        "coefficients differ by {worst:e} (relative to the largest)"
    );
    worst
}

/// The Lotka-Volterra and CSTR plants written as equations synthesise the built-ins'
/// metrics (coefficients to 1e-9 relative to the largest), and the equation plant's
/// metric is proven on the whole box.
#[test]
fn equation_twins_synthesise_the_built_in_metrics() {
    use ctmpc_model::{Cstr, EquationPlant};
    let lv: EquationPlant<2, 1, 1> = EquationPlant::from_toml(include_str!(
        "../../ctmpc-model/tests/data/equations/lotka_volterra.toml"
    ))
    .unwrap();
    let preset = SynthesisSettings::lotka_volterra();
    let eq_metric = synthesize(&lv, &preset).unwrap();
    let worst = coefficients_agree(lv_metric(), &eq_metric, 1e-9);
    eprintln!("LV metric: largest coefficient difference {worst:e}");
    let out = prove(&lv, &eq_metric, &ProofSettings::default()).unwrap();
    assert!(matches!(out, ProofOutcome::Proven(_)), "{out:?}");

    let settings = SynthesisSettings {
        beta: 0.05,
        ..SynthesisSettings::default()
    };
    let built_in = synthesize(&Cstr::default(), &settings).unwrap();
    let cstr: EquationPlant<2, 1, 1> = EquationPlant::from_toml(include_str!(
        "../../ctmpc-model/tests/data/equations/cstr.toml"
    ))
    .unwrap();
    let worst = coefficients_agree(&built_in, &synthesize(&cstr, &settings).unwrap(), 1e-9);
    eprintln!("CSTR metric: largest coefficient difference {worst:e}");
    // The textbook form (integrator = "euler") differs from the built-in by ~1e-15 in
    // the step; the SDP amplifies that (reported, not required).
    let euler: EquationPlant<2, 1, 1> = EquationPlant::from_toml(include_str!(
        "../../ctmpc-model/tests/data/equations/cstr_euler.toml"
    ))
    .unwrap();
    let euler_metric = synthesize(&euler, &settings).unwrap();
    let worst = coefficients_agree(&built_in, &euler_metric, 1e-4);
    eprintln!("CSTR metric, textbook Euler form: largest coefficient difference {worst:e}");
}
