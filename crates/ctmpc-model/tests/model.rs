//! Tests of ctmpc-model against independent computations: central finite differences for
//! the AD Jacobians, the closed-form Lotka-Volterra fixed point, and hand-evaluated
//! dynamics.

#![allow(clippy::unwrap_used, clippy::expect_used)]
use ctmpc_model::{
    BoxSet, Cstr, CstrDisturbance, Disturbance, Forecast, ForecastModel, LotkaVolterra, ModelError,
    Plant, Signal, Trajectory,
};
use nalgebra::{vector, SMatrix, SVector};
use proptest::prelude::*;

/// Central finite-difference Jacobian of one plant step in `x`, with a relative step.
fn fd_jacobian<Pl: Plant<2, 1, 1>>(
    plant: &Pl,
    x: &SVector<f64, 2>,
    u: &SVector<f64, 1>,
    nu: &SVector<f64, 1>,
) -> SMatrix<f64, 2, 2> {
    let mut jac = SMatrix::<f64, 2, 2>::zeros();
    for c in 0..2 {
        let h = 1e-6 * x[c].abs().max(1.0);
        let mut xp = *x;
        let mut xm = *x;
        xp[c] += h;
        xm[c] -= h;
        let d = (plant.step_unchecked(&xp, u, nu) - plant.step_unchecked(&xm, u, nu)) / (2.0 * h);
        jac.set_column(c, &d);
    }
    jac
}

fn fd_input<Pl: Plant<2, 1, 1>>(
    plant: &Pl,
    x: &SVector<f64, 2>,
    u: &SVector<f64, 1>,
    nu: &SVector<f64, 1>,
) -> (SVector<f64, 2>, SVector<f64, 2>) {
    let h = 1e-4;
    let du = (plant.step_unchecked(x, &(u + vector![h]), nu)
        - plant.step_unchecked(x, &(u - vector![h]), nu))
        / (2.0 * h);
    let dnu = (plant.step_unchecked(x, u, &(nu + vector![h]))
        - plant.step_unchecked(x, u, &(nu - vector![h])))
        / (2.0 * h);
    (du, dnu)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn lv_jacobians_match_finite_differences(
        x1 in 0.1f64..2.0, x2 in 0.1f64..2.0, u in -1.0f64..1.0, nu in -0.5f64..0.5,
    ) {
        let plant = LotkaVolterra::default();
        let (x, u, nu) = (vector![x1, x2], vector![u], vector![nu]);
        let jac = plant.jacobians(&x, &u, &nu);
        let fd = fd_jacobian(&plant, &x, &u, &nu);
        prop_assert!((jac.a - fd).amax() < 1e-7, "A = {} fd = {}", jac.a, fd);
        let (du, dnu) = fd_input(&plant, &x, &u, &nu);
        prop_assert!((jac.b_u.column(0) - du).amax() < 1e-9);
        prop_assert!((jac.b_nu.column(0) - dnu).amax() < 1e-9);
    }

    #[test]
    fn cstr_jacobians_match_finite_differences(
        ca in 0.1f64..0.9, t in 320.0f64..380.0, tc in 270.0f64..330.0, nu in -10.0f64..10.0,
        feed_conc in any::<bool>(),
    ) {
        let plant = Cstr {
            disturbance: if feed_conc { CstrDisturbance::FeedConcentration } else { CstrDisturbance::FeedTemperature },
            nu_range: if feed_conc { [-0.2, 0.2] } else { [-10.0, 10.0] },
            ..Cstr::default()
        };
        let nu = if feed_conc { nu / 50.0 } else { nu };
        let (x, u, nu) = (vector![ca, t], vector![tc], vector![nu]);
        let jac = plant.jacobians(&x, &u, &nu);
        let fd = fd_jacobian(&plant, &x, &u, &nu);
        // Entries differ by orders of magnitude (mol/L vs K): compare each relative to its
        // own scale.
        for r in 0..2 {
            for c in 0..2 {
                let scale = jac.a[(r, c)].abs().max(1e-3);
                prop_assert!(((jac.a[(r, c)] - fd[(r, c)]) / scale).abs() < 1e-5,
                    "A[{r},{c}] = {} fd = {}", jac.a[(r, c)], fd[(r, c)]);
            }
        }
        let (du, dnu) = fd_input(&plant, &x, &u, &nu);
        prop_assert!((jac.b_u.column(0) - du).amax() < 1e-8);
        prop_assert!((jac.b_nu.column(0) - dnu).amax() < 1e-8);
    }
}

#[test]
fn lv_step_matches_the_paper_equation() {
    // eq. sim:sys written out by hand.
    let p = LotkaVolterra::default();
    let (x1, x2, u, nu) = (1.3, 0.7, 0.2, -0.05);
    let (t, a, b) = (p.tau, p.alpha, p.growth_beta);
    let e1 = (1.0 + t * a) * x1 + t * b * x1 - t * a * x1 * x2 + u + nu;
    let e2 = (1.0 - t * a) * x2 + t * b * x2 + t * a * x1 * x2;
    let next = p.step(&vector![x1, x2], &vector![u], &vector![nu]).unwrap();
    assert!((next - vector![e1, e2]).amax() < 1e-15);
}

#[test]
fn lv_fixed_point_is_fixed() {
    let p = LotkaVolterra::default();
    let xf = p.fixed_point();
    assert!((xf - vector![1.0 - 0.001, 1.0 + 0.001]).amax() < 1e-15);
    let next = p.step(&xf, &SVector::zeros(), &SVector::zeros()).unwrap();
    assert!((next - xf).amax() < 1e-14, "moved to {next}");
    // And a point next to it is not fixed (the check can fail).
    let off = xf + vector![0.01, 0.0];
    let next = p.step(&off, &SVector::zeros(), &SVector::zeros()).unwrap();
    assert!((next - off).amax() > 1e-5);
}

#[test]
fn paper_reference_stays_in_the_box_for_300_steps() {
    let p = LotkaVolterra::default();
    let r = Trajectory::generate(
        &p,
        &vector![0.99, 0.99],
        300,
        |_| SVector::zeros(),
        |_| SVector::zeros(),
        true,
    )
    .unwrap();
    assert_eq!(r.states.len(), 301);
    assert!(r.feasibility_residual(&p) < 1e-14);
    // It is a genuine orbit, not a fixed point: it moves.
    let spread = r
        .states
        .iter()
        .map(|x| x[0])
        .fold(f64::NEG_INFINITY, f64::max)
        - r.states.iter().map(|x| x[0]).fold(f64::INFINITY, f64::min);
    assert!(spread > 1e-3, "spread {spread}");
}

#[test]
fn reference_leaving_the_box_is_an_error_naming_the_step() {
    let p = LotkaVolterra::default();
    let err = Trajectory::generate(
        &p,
        &vector![1.9, 0.5],
        300,
        |_| vector![1.0],
        |_| SVector::zeros(),
        true,
    )
    .unwrap_err();
    match err {
        ModelError::OutOfBox { what, .. } => assert!(what.contains("step"), "{what}"),
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn cstr_default_has_the_textbook_steady_state() {
    let p = Cstr::default();
    p.validate().unwrap();
    let xs = vector![0.5, 350.0];
    // k(350 K) = 7.2e10 exp(-25) = 0.99996..., so C_A = 0.5 is at rest only to ~1e-5.
    let tc = 300.0;
    let next = p.step(&xs, &vector![tc], &SVector::zeros()).unwrap();
    assert!((next[0] - xs[0]).abs() < 1e-5, "{next}");
    assert!((next[1] - xs[1]).abs() < 1e-2, "{next}");
}

#[test]
fn non_finite_inputs_are_typed_errors() {
    let p = LotkaVolterra::default();
    let e = p
        .step(
            &vector![f64::NAN, 1.0],
            &SVector::zeros(),
            &SVector::zeros(),
        )
        .unwrap_err();
    assert!(matches!(
        e,
        ModelError::NonFinite {
            what: "state",
            index: 0,
            ..
        }
    ));
    let e = p
        .step(
            &vector![1.0, 1.0],
            &vector![f64::INFINITY],
            &SVector::zeros(),
        )
        .unwrap_err();
    assert!(matches!(e, ModelError::NonFinite { what: "input", .. }));
    let e = p
        .step_in_box(&vector![2.5, 1.0], &SVector::zeros(), &SVector::zeros())
        .unwrap_err();
    assert!(matches!(e, ModelError::OutOfBox { index: 0, .. }));
    let e = p
        .step_in_box(&vector![1.0, 1.0], &vector![1.5], &SVector::zeros())
        .unwrap_err();
    assert!(matches!(e, ModelError::OutOfBox { .. }));
}

#[test]
fn invalid_parameters_and_boxes_are_rejected() {
    let bad = LotkaVolterra {
        tau: -0.1,
        ..LotkaVolterra::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(ModelError::InvalidParameter { name: "tau", .. })
    ));
    // Physically meaningless values the issue found accepted: negative or absurd growth,
    // a disturbance the input cannot compensate.
    for (bad, field) in [
        (
            LotkaVolterra {
                growth_beta: -0.5,
                ..LotkaVolterra::default()
            },
            "growth_beta",
        ),
        (
            LotkaVolterra {
                growth_beta: 1e6,
                ..LotkaVolterra::default()
            },
            "growth_beta",
        ),
        (
            LotkaVolterra {
                nu_max: 1e11,
                ..LotkaVolterra::default()
            },
            "nu_max",
        ),
    ] {
        match bad.validate() {
            Err(ModelError::InvalidParameter { name, .. }) => assert_eq!(name, field),
            other => panic!("{field}: {other:?}"),
        }
    }
    let bad = LotkaVolterra {
        x_lo: 3.0,
        ..LotkaVolterra::default()
    };
    assert!(matches!(bad.validate(), Err(ModelError::InvalidBox { .. })));
    // An unvalidated bad plant gives an empty box: every check fails, nothing panics.
    assert!(bad.state_box().check("state", &vector![1.0, 1.0]).is_err());
    assert!(BoxSet::<2>::new("b", vector![0.0, 1.0], vector![1.0, f64::NAN]).is_err());
    let bad = Cstr {
        k0: 0.0,
        ..Cstr::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(ModelError::InvalidParameter { name: "k0", .. })
    ));
    assert!(matches!(
        ctmpc_model::vector_from_slice::<2>("x", &[1.0]),
        Err(ModelError::DimensionMismatch {
            expected: 2,
            got: 1,
            ..
        })
    ));
}

#[test]
fn paper_disturbance_is_reproducible_and_has_the_right_statistics() {
    let d = Disturbance::paper(7);
    let a = d.realise::<1>(2000).unwrap();
    let b = d.realise::<1>(2000).unwrap();
    assert_eq!(a, b, "same seed, same draw");
    let c = Disturbance::paper(8).realise::<1>(2000).unwrap();
    assert_ne!(a.actual, c.actual);
    for k in [0usize, 5, 17, 999] {
        assert!((a.deterministic[k][0] - 0.1 * (0.1 * k as f64).sin()).abs() < 1e-15);
    }
    // The noise w = (nu - det) / 0.1 is standard normal: mean ~ 0, std ~ 1 (4 sigma bands).
    let w: Vec<f64> = (0..2000)
        .map(|k| (a.actual[k][0] - a.deterministic[k][0]) / 0.1)
        .collect();
    let mean = w.iter().sum::<f64>() / 2000.0;
    let var = w.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 1999.0;
    assert!(mean.abs() < 4.0 / 2000f64.sqrt(), "mean {mean}");
    assert!((var.sqrt() - 1.0).abs() < 0.07, "std {}", var.sqrt());
    // Wrong channel count is a typed error.
    assert!(matches!(
        d.realise::<2>(10),
        Err(ModelError::DimensionMismatch { .. })
    ));
}

#[test]
fn signals_evaluate_as_documented() {
    let s = Signal::Step {
        at: 3,
        before: 1.0,
        after: 2.0,
    };
    assert_eq!((s.value(2).unwrap(), s.value(3).unwrap()), (1.0, 2.0));
    let r = Signal::Ramp {
        start: 2,
        initial: 0.5,
        slope: 0.25,
    };
    assert_eq!((r.value(2).unwrap(), r.value(6).unwrap()), (0.5, 1.5));
    let series = Signal::Series {
        values: vec![0.1, 0.2],
    };
    assert_eq!(series.value(1).unwrap(), 0.2);
    assert!(matches!(
        series.value(2),
        Err(ModelError::TooShort {
            needed: 3,
            got: 2,
            ..
        })
    ));
}

#[test]
fn forecasts_follow_the_section_iii_convention() {
    let d = Disturbance::paper(3);
    let real = d.realise::<1>(20).unwrap();
    let mut f = Forecast::with_capacity(5);
    ForecastModel::Deterministic
        .forecast(4, 5, &real, &mut f)
        .unwrap();
    assert_eq!(f.horizon(), 5);
    assert_eq!(
        f.measurement(),
        Some(&real.actual[4]),
        "element 0 is the measurement"
    );
    assert_eq!(f.as_slice()[2], real.deterministic[6]);
    ForecastModel::Perfect
        .forecast(4, 5, &real, &mut f)
        .unwrap();
    assert_eq!(f.as_slice()[4], real.actual[8]);
    ForecastModel::HoldLast
        .forecast(4, 5, &real, &mut f)
        .unwrap();
    assert!(f.as_slice().iter().all(|v| *v == real.actual[4]));
    // Too short: typed error, and a forecast asked to hold more than it has says so.
    assert!(matches!(
        ForecastModel::Perfect.forecast(17, 5, &real, &mut f),
        Err(ModelError::TooShort {
            needed: 22,
            got: 20,
            ..
        })
    ));
    let f = Forecast::new(vec![vector![0.0]; 3]).unwrap();
    assert!(matches!(
        f.require(5),
        Err(ModelError::TooShort {
            needed: 5,
            got: 3,
            ..
        })
    ));
    assert!(Forecast::<1>::new(vec![]).is_err());
    assert!(Forecast::new(vec![vector![f64::NAN]]).is_err());
}

#[test]
fn plant_serde_rejects_unknown_fields() {
    let lv: LotkaVolterra = serde_json::from_str(r#"{"tau": 0.2}"#).unwrap();
    assert_eq!(lv.tau, 0.2);
    assert_eq!(lv.alpha, 1.0);
    assert!(serde_json::from_str::<LotkaVolterra>(r#"{"taux": 0.2}"#).is_err());
}

/// The infallible box constructors: valid bounds give the same box as the fallible ones;
/// invalid bounds give the empty box, which every check refuses with a typed error.
#[test]
fn infallible_boxes_fail_at_first_use() {
    let b = BoxSet::<2>::cube_or_empty("X", -1.0, 2.0);
    assert_eq!(b, BoxSet::<2>::cube("X", -1.0, 2.0).unwrap());
    for (lo, hi) in [(1.0, -1.0), (f64::NAN, 1.0), (0.0, f64::INFINITY)] {
        let e = BoxSet::<2>::cube_or_empty("X", lo, hi);
        assert!(!e.contains(&nalgebra::Vector2::new(0.5, 0.5)));
        assert!(matches!(
            e.check("state", &nalgebra::Vector2::new(0.5, 0.5)),
            Err(ModelError::OutOfBox { .. })
        ));
        let e =
            BoxSet::<1>::new_or_empty("U", nalgebra::Vector1::new(lo), nalgebra::Vector1::new(hi));
        assert!(!e.contains(&nalgebra::Vector1::new(0.0)));
    }
}
