//! Error paths: bad settings, NaN, endpoints outside the domain, a metric that is not
//! positive definite inside its domain, a broken gain. None of them panics.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::*;
use ctmpc_geodesic::{
    ContractingFeedback, Endpoint, GeodesicError, GeodesicSettings, GeodesicSolver, WarmStart,
};
use ctmpc_metric::{ContractionMetric, MetricBounds, MetricError, RiemannianMetric};
use ctmpc_model::BoxSet;
use nalgebra::{vector, SMatrix, Vector1, Vector2};

#[test]
fn invalid_settings_name_the_field() {
    let base = GeodesicSettings::default();
    assert!(base.validate().is_ok());
    let cases = [
        (GeodesicSettings { degree: 1, ..base }, "degree"),
        (
            GeodesicSettings {
                degree: 65,
                nodes: 66,
                ..base
            },
            "degree",
        ),
        (
            GeodesicSettings {
                nodes: base.degree,
                ..base
            },
            "nodes",
        ),
        (
            GeodesicSettings {
                tolerance: 0.0,
                ..base
            },
            "tolerance",
        ),
        (
            GeodesicSettings {
                tolerance: f64::NAN,
                ..base
            },
            "tolerance",
        ),
        (
            GeodesicSettings {
                relative_tolerance: -1e-6,
                ..base
            },
            "relative_tolerance",
        ),
        (
            GeodesicSettings {
                relative_tolerance: f64::INFINITY,
                ..base
            },
            "relative_tolerance",
        ),
        (
            GeodesicSettings {
                max_iterations: 0,
                ..base
            },
            "max_iterations",
        ),
        (
            GeodesicSettings {
                armijo: 0.7,
                ..base
            },
            "armijo",
        ),
    ];
    for (settings, name) in cases {
        match GeodesicSolver::<2>::new(settings) {
            Err(GeodesicError::InvalidSettings { field, .. }) => assert_eq!(field, name),
            other => panic!("{name}: {other:?}"),
        }
        assert!(ContractingFeedback::<2, 1>::new(settings).is_err());
    }
}

#[test]
fn settings_round_trip_through_serde_defaults() {
    let s: GeodesicSettings = serde_json::from_str(r#"{"degree": 12, "nodes": 13}"#).unwrap();
    assert_eq!(s.degree, 12);
    assert_eq!(s.tolerance, GeodesicSettings::default().tolerance);
    assert_eq!(
        s.relative_tolerance,
        GeodesicSettings::default().relative_tolerance
    );
    assert!(serde_json::from_str::<GeodesicSettings>(r#"{"degre": 12}"#).is_err());
}

#[test]
fn nan_and_outside_domain_are_errors() {
    let lv = lv_fixture();
    let mut s = GeodesicSolver::<2>::new(GeodesicSettings::default()).unwrap();
    let ok = vector![1.0, 1.0];
    match s.solve(&lv, &ok, &vector![f64::NAN, 1.0], WarmStart::Cold) {
        Err(GeodesicError::NonFinite {
            what: "x",
            index: 0,
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    match s.solve(&lv, &vector![1.0, f64::INFINITY], &ok, WarmStart::Previous) {
        Err(GeodesicError::NonFinite {
            what: "x_star",
            index: 1,
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    match s.solve(&lv, &ok, &vector![1.0, 2.5], WarmStart::Cold) {
        Err(
            e @ GeodesicError::OutsideDomain {
                endpoint: Endpoint::State,
                index: 1,
                ..
            },
        ) => {
            assert!(e.to_string().contains("outside the metric's domain"));
        }
        other => panic!("{other:?}"),
    }
    match s.solve(&lv, &vector![0.05, 1.0], &ok, WarmStart::Cold) {
        Err(GeodesicError::OutsideDomain {
            endpoint: Endpoint::Reference,
            index: 0,
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    // After errors, the solver still works and a warm start falls back to cold.
    let r = s
        .solve(&lv, &ok, &vector![1.2, 0.9], WarmStart::Previous)
        .unwrap();
    assert_eq!(r.start, WarmStart::Cold);
}

/// `W = (x1^2 - 0.01) I`: positive definite at the ends of the segment from (-1, 0) to
/// (1, 0), indefinite in the middle, although the domain claims all of `[-1, 1]^2`.
struct BrokenMiddle;

impl RiemannianMetric<2> for BrokenMiddle {
    fn w(&self, x: &Vector2<f64>) -> SMatrix<f64, 2, 2> {
        SMatrix::identity() * (x[0] * x[0] - 0.01)
    }
    fn dw(&self, x: &Vector2<f64>, i: usize) -> SMatrix<f64, 2, 2> {
        SMatrix::identity() * if i == 0 { 2.0 * x[0] } else { 0.0 }
    }
    fn d2w(&self, _x: &Vector2<f64>, i: usize, l: usize) -> SMatrix<f64, 2, 2> {
        SMatrix::identity() * if i == 0 && l == 0 { 2.0 } else { 0.0 }
    }
    fn domain(&self) -> BoxSet<2> {
        BoxSet::cube("broken domain", -1.0, 1.0).unwrap()
    }
    fn bounds(&self) -> MetricBounds {
        MetricBounds {
            m_lo: 1.0,
            m_hi: 1.0,
        }
    }
}

#[test]
fn not_positive_definite_names_the_node() {
    let settings = GeodesicSettings::with_degree(10);
    let mut s = GeodesicSolver::<2>::new(settings).unwrap();
    match s.solve(
        &BrokenMiddle,
        &vector![-1.0, 0.0],
        &vector![1.0, 0.0],
        WarmStart::Cold,
    ) {
        Err(e @ GeodesicError::NotPositiveDefinite { node: 5, .. }) => {
            let GeodesicError::NotPositiveDefinite { s, ref point, .. } = e else {
                unreachable!()
            };
            assert!((s - 0.5).abs() < 1e-14);
            assert!(point[0].abs() < 1e-14);
            assert!(e.to_string().contains("node 5"));
        }
        other => panic!("{other:?}"),
    }
}

/// A gain that fails with a metric error.
struct FailingGain;

impl RiemannianMetric<1> for FailingGain {
    fn w(&self, x: &Vector1<f64>) -> SMatrix<f64, 1, 1> {
        ExpMetric.w(x)
    }
    fn dw(&self, x: &Vector1<f64>, i: usize) -> SMatrix<f64, 1, 1> {
        ExpMetric.dw(x, i)
    }
    fn d2w(&self, x: &Vector1<f64>, i: usize, l: usize) -> SMatrix<f64, 1, 1> {
        ExpMetric.d2w(x, i, l)
    }
    fn domain(&self) -> BoxSet<1> {
        ExpMetric.domain()
    }
    fn bounds(&self) -> MetricBounds {
        ExpMetric.bounds()
    }
}

impl ContractionMetric<1, 1> for FailingGain {
    fn beta(&self) -> f64 {
        0.5
    }
    fn gain(&self, _x: &Vector1<f64>) -> Result<SMatrix<f64, 1, 1>, MetricError> {
        Err(MetricError::InvalidSettings("no gain".into()))
    }
}

#[test]
fn feedback_errors() {
    let lv = lv_fixture();
    let mut fb = ContractingFeedback::<2, 1>::new(GeodesicSettings::default()).unwrap();
    let (x, xs) = (vector![1.1, 0.9], vector![1.0, 1.0]);
    match fb.control(&lv, &xs, &x, &Vector1::new(f64::NAN), None) {
        Err(GeodesicError::NonFinite { what: "u_star", .. }) => {}
        other => panic!("{other:?}"),
    }
    match fb.control(&NanGain(&lv), &xs, &x, &Vector1::new(0.0), None) {
        Err(GeodesicError::NonFiniteGain { node: 0, .. }) => {}
        other => panic!("{other:?}"),
    }
    let mut fb1 = ContractingFeedback::<1, 1>::new(GeodesicSettings::default()).unwrap();
    match fb1.control(
        &FailingGain,
        &Vector1::new(0.0),
        &Vector1::new(0.5),
        &Vector1::new(0.0),
        None,
    ) {
        Err(GeodesicError::Metric(MetricError::InvalidSettings(_))) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn feedback_saturates_to_the_input_box() {
    let lv = lv_fixture();
    let mut fb = ContractingFeedback::<2, 1>::new(GeodesicSettings::default()).unwrap();
    let u_box = BoxSet::cube("U", -0.01, 0.01).unwrap();
    let (x, xs) = (vector![1.5, 0.6], vector![1.0, 1.0]);
    let (u, report) = fb
        .control(&lv, &xs, &x, &Vector1::new(0.0), Some(&u_box))
        .unwrap();
    assert!(report.saturated);
    assert!(report.u_unsaturated[0].abs() > 0.01);
    assert_eq!(u[0], 0.01f64.copysign(report.u_unsaturated[0]));
    let (u2, r2) = fb.control(&lv, &xs, &x, &Vector1::new(0.0), None).unwrap();
    assert!(!r2.saturated);
    assert!((u2 - report.u_unsaturated).norm() < 1e-12);
}
