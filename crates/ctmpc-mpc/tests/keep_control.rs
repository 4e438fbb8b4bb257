//! The keep-control policy ([`KeepControl`], docs/design.md "Keeping control") on the
//! paper's Lotka-Volterra plant with its synthesised DCCM: each fault gets its defined
//! input, checked against the controller that should have produced it, and the normal
//! path is the wrapped controller's, bit for bit.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::sync::OnceLock;

use ctmpc_metric::{synthesize_lotka_volterra, Metric};
use ctmpc_model::{Disturbance, Forecast, ForecastModel, LotkaVolterra, Plant};
use ctmpc_mpc::{
    Applied, CcMpc, Controller, Fault, Faults, FeedbackController, FeedbackOptions, GeodesicOracle,
    InputEnergy, KeepControl, MpcError, MpcSettings, StepInput, StepReport,
};
use nalgebra::{vector, SVector};
use proptest::prelude::*;

const H: usize = 5;

type Mpc = CcMpc<LotkaVolterra, Metric<2, 1>, InputEnergy, GeodesicOracle<2, 1>, 2, 1, 1>;
type Feedback = FeedbackController<LotkaVolterra, Metric<2, 1>, GeodesicOracle<2, 1>, 2, 1, 1>;

fn metric() -> &'static Metric<2, 1> {
    static METRIC: OnceLock<Metric<2, 1>> = OnceLock::new();
    METRIC.get_or_init(|| synthesize_lotka_volterra().unwrap())
}

use common::lv_reference as reference;

use common::lv_oracle as oracle;

fn mpc() -> Mpc {
    let settings = MpcSettings {
        horizon: H,
        time_budget: None,
        ..MpcSettings::default()
    };
    CcMpc::new(
        LotkaVolterra::default(),
        metric().clone(),
        InputEnergy,
        oracle(),
        settings,
    )
    .unwrap()
}

fn feedback() -> Feedback {
    FeedbackController::new(
        LotkaVolterra::default(),
        metric().clone(),
        oracle(),
        FeedbackOptions::default(),
    )
    .unwrap()
}

fn keep<C: Controller<2, 1, 1>>(primary: C) -> KeepControl<C, Feedback, 2, 1, 1> {
    let lv = LotkaVolterra::default();
    KeepControl::new(
        primary,
        feedback(),
        metric().domain,
        lv.input_box(),
        lv.exogenous_box(),
    )
}

fn forecast(values: &[f64]) -> Forecast<1> {
    Forecast::new(values.iter().map(|v| vector![*v]).collect()).unwrap()
}

/// A controller that always fails (a stand-in for a failed QP or geodesic).
struct Failing;

impl Controller<2, 1, 1> for Failing {
    fn name(&self) -> &str {
        "failing"
    }
    fn horizon(&self) -> usize {
        H
    }
    fn reset(&mut self) {}
    fn step(
        &mut self,
        _: &StepInput<'_, 2, 1, 1>,
    ) -> Result<(SVector<f64, 1>, StepReport), MpcError> {
        Err(MpcError::InvalidSettings {
            name: "failing",
            value: 0.0,
            reason: "always fails",
        })
    }
}

/// Without faults the wrapper is the wrapped controller: the same inputs and reports,
/// bit for bit, over the paper's closed loop from an offset start.
#[test]
fn the_normal_path_is_the_wrapped_controller() {
    let lv = LotkaVolterra::default();
    let steps = 25;
    let reference = reference(steps + H + 1);
    let realisation = Disturbance::paper(5).realise::<1>(steps + H + 1).unwrap();
    let (mut bare, mut kept) = (mpc(), keep(mpc()));
    let mut f = Forecast::with_capacity(H);
    let mut x = vector![1.3, 0.7];
    for k in 0..steps {
        ForecastModel::Deterministic
            .forecast(k, H, &realisation, &mut f)
            .unwrap();
        let input = StepInput::new(k, &x, &f, &reference[k..=k + H]);
        let (u0, r0) = bare.step(&input).unwrap();
        let (u1, r1) = kept.step(&input).unwrap();
        assert_eq!(u0, u1, "k {k}");
        assert_eq!(
            (r0.status, r0.applied, r0.iterations),
            (r1.status, r1.applied, r1.iterations)
        );
        assert!(r1.faults.is_empty(), "k {k}: {}", r1.faults);
        x = lv.step(&x, &u0, &realisation.actual[k]).unwrap();
    }
}

/// A NaN measurement holds the last good input; before any good input, `u*_k`
/// saturated to `U`; the bare CCMPC refuses the same step (negative control).
#[test]
fn a_bad_measurement_holds_the_last_good_input() {
    let reference = reference(H + 1);
    let f = forecast(&[0.1; H]);
    let mut kept = keep(mpc());
    let nan = vector![f64::NAN, 1.0];
    let u_ref = [vector![3.0]];
    let first = StepInput::new(0, &nan, &f, &reference).with_reference_inputs(&u_ref);
    let (u, r) = kept.step(&first).unwrap();
    assert_eq!(u, vector![1.0], "u*_k = 3 saturated to U = [-1, 1]");
    assert_eq!(r.applied, Applied::Held);
    assert_eq!(r.faults, Faults::NONE.with(Fault::Measurement));
    assert!(mpc().step(&first).is_err());

    let x = vector![1.2, 0.9];
    let (good, r) = kept.step(&StepInput::new(1, &x, &f, &reference)).unwrap();
    assert!(r.faults.is_empty());
    let inf = vector![1.0, f64::INFINITY];
    let (u, r) = kept.step(&StepInput::new(2, &inf, &f, &reference)).unwrap();
    assert_eq!((u, r.applied), (good, Applied::Held));
    assert!(r.faults.contains(Fault::Measurement));
}

/// A state outside the metric's domain gets the contracting feedback at its projection
/// onto the domain, saturated: the input equals a separate feedback controller's at the
/// projected state. The bare CCMPC refuses the state (negative control).
#[test]
fn a_state_outside_the_domain_gets_feedback_at_its_projection() {
    let reference = reference(H + 1);
    let f = forecast(&[0.2; H]);
    for (x, projected) in [
        (vector![2.4, 1.0], vector![2.0, 1.0]),
        (vector![0.05, 2.7], vector![0.1, 2.0]),
        (vector![-3.0, 0.5], vector![0.1, 0.5]),
    ] {
        let input = StepInput::new(0, &x, &f, &reference);
        assert!(matches!(
            mpc().step(&input),
            Err(MpcError::OutsideMetricDomain { .. })
        ));
        let (u, r) = keep(mpc()).step(&input).unwrap();
        let (expected, _) = feedback()
            .step(&StepInput::new(0, &projected, &f, &reference))
            .unwrap();
        assert_eq!(u, expected, "x = {x}");
        assert!(LotkaVolterra::default().input_box().contains(&u));
        assert_eq!(r.applied, Applied::Fallback);
        assert_eq!(r.faults, Faults::NONE.with(Fault::Domain));
    }
}

/// Forecast values outside `V = [-0.5, 0.5]` are clamped into it: the input equals the
/// CCMPC's with the clamped forecast given directly, and the step is flagged.
#[test]
fn a_forecast_outside_v_is_clamped() {
    let reference = reference(H + 1);
    let x = vector![1.1, 0.95];
    let raw = forecast(&[0.1, 0.3, 1.5, -2.0, 0.4]);
    let clamped = forecast(&[0.1, 0.3, 0.5, -0.5, 0.4]);
    let (u, r) = keep(mpc())
        .step(&StepInput::new(0, &x, &raw, &reference))
        .unwrap();
    let (expected, _) = mpc()
        .step(&StepInput::new(0, &x, &clamped, &reference))
        .unwrap();
    assert_eq!(u, expected);
    assert_eq!(r.faults, Faults::NONE.with(Fault::Forecast));
    let (unclamped, _) = mpc()
        .step(&StepInput::new(0, &x, &raw, &reference))
        .unwrap_or((vector![f64::NAN], StepReport::new(0, r.status, r.applied)));
    assert_ne!(unclamped, u, "the clamp must change this step's input");
}

/// A controller error falls back to the contracting feedback (the cause kept); when the
/// fallback fails too, the last good input is held.
#[test]
fn a_controller_error_falls_back_then_holds() {
    let reference = reference(H + 1);
    let f = forecast(&[0.0; H]);
    let x = vector![1.2, 0.8];
    let mut kept = keep(Failing);
    let input = StepInput::new(0, &x, &f, &reference);
    let (u, r) = kept.step(&input).unwrap();
    assert_eq!(u, feedback().step(&input).unwrap().0);
    assert_eq!(
        (r.applied, r.faults),
        (Applied::Fallback, Faults::NONE.with(Fault::Controller))
    );
    assert!(matches!(
        kept.fallback_cause(),
        Some(MpcError::InvalidSettings {
            name: "failing",
            ..
        })
    ));

    let lv = LotkaVolterra::default();
    let mut both = KeepControl::new(
        Failing,
        Failing,
        metric().domain,
        lv.input_box(),
        lv.exogenous_box(),
    );
    let (u, r) = both.step(&input).unwrap();
    assert_eq!(
        (u, r.applied),
        (vector![0.0], Applied::Held),
        "centre of U before any good input"
    );
    assert!(r.faults.contains(Fault::Controller));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    /// Whatever the state (inside, outside, NaN) and the forecast (inside or far
    /// outside `V`), the wrapped CCMPC returns a finite input in `U` and never an error,
    /// and flags exactly the faults the data has.
    #[test]
    fn every_step_has_a_defined_input(
        x0 in -1.0f64..4.0, x1 in -1.0f64..4.0, nan in 0u8..6,
        f in proptest::collection::vec(-3.0f64..3.0, H),
    ) {
        let reference = reference(H + 1);
        let x = if nan == 0 { vector![f64::NAN, x1] } else { vector![x0, x1] };
        let fc = forecast(&f);
        let mut kept = keep(mpc());
        let (u, r) = kept.step(&StepInput::new(0, &x, &fc, &reference)).unwrap();
        let lv = LotkaVolterra::default();
        prop_assert!(u[0].is_finite() && lv.input_box().contains(&u), "{u}");
        let finite = x.iter().all(|v| v.is_finite());
        prop_assert_eq!(r.faults.contains(Fault::Measurement), !finite);
        if finite {
            prop_assert_eq!(r.faults.contains(Fault::Domain), !metric().domain.contains(&x));
            let outside = f.iter().any(|v| v.abs() > 0.5);
            prop_assert_eq!(r.faults.contains(Fault::Forecast), outside);
        }
    }
}
