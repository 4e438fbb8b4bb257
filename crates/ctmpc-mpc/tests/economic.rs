//! Economic costs with forecast parameters and the economic band, on the linear plant
//! with a constant DCCM (exact distances, so every bound can be checked in closed form).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{dist, forecast, linear_metric, linear_reference, Linear};
use ctmpc_model::{Forecast, Plant, Real};
use ctmpc_mpc::{
    CcMpc, EconomicCost, InputEnergy, MpcError, MpcSettings, ParameterForecast, Stage, StageCost,
    Status, StepInput, StraightLine,
};
use nalgebra::{vector, SVector};
use proptest::prelude::*;

const BETA: f64 = 0.3;

fn settings(h: usize) -> MpcSettings {
    MpcSettings {
        horizon: h,
        time_budget: None,
        ..MpcSettings::default()
    }
}

/// `theta_i = (w_i, a_i)`: `l_i = 1e-3 |u|^2 + w_i (u_i - a_i)^2`,
/// `l_N = w_N (x_N,0 - a_N)^2`. With `w` non-zero at one stage only, the solution of the
/// unconstrained problem reveals which stage's parameters each stage used.
struct Probe;

impl StageCost<2, 1> for Probe {
    fn parameters(&self) -> usize {
        2
    }
    fn eval<T: Real>(&self, _x: &SVector<T, 2>, u: &SVector<T, 1>, st: &Stage<'_, 2, 1>) -> T {
        let d = u[0] - st.parameter(1);
        u[0] * u[0] * 1e-3 + d * d * st.parameter(0)
    }
    fn terminal<T: Real>(&self, x: &SVector<T, 2>, st: &Stage<'_, 2, 1>) -> T {
        assert!(st.terminal && st.index == 4);
        let d = x[0] - st.parameter(1);
        d * d * st.parameter(0)
    }
}

/// The cost's parameters are indexed by stage, the terminal stage included: a weight at
/// stage `j` only pulls `u_j` (or, at `j = N`, `x_N`) to that stage's own target and no
/// other input moves.
#[test]
fn cost_parameters_are_indexed_by_stage() {
    let h = 4;
    let (metric, _) = linear_metric(BETA);
    let s = MpcSettings {
        contraction: false,
        state_constraints: false,
        ..settings(h)
    };
    let targets = [0.5, -0.7, 1.1, 0.3, 1.7];
    let reference = linear_reference(h + 2);
    let fc = forecast(&[0.0; 4]);
    let x = vector![1.0, 0.5];
    for j in 0..=h {
        let mut theta = Vec::new();
        for (i, a) in targets.iter().enumerate() {
            theta.extend([if i == j { 1.0 } else { 0.0 }, *a]);
        }
        let mut mpc = CcMpc::new(Linear, metric.clone(), Probe, StraightLine, s.clone()).unwrap();
        let input = StepInput::new(0, &x, &fc, &reference)
            .with_parameters(ParameterForecast::new(&theta, 2));
        let (_, rep) = mpc.step(&input).unwrap();
        assert_eq!(rep.status, Status::Solved, "stage {j}: {rep:?}");
        let u = mpc.predicted_inputs();
        if j < h {
            for (i, ui) in u.iter().enumerate() {
                let want = if i == j {
                    targets[j] / (1.0 + 1e-3)
                } else {
                    0.0
                };
                assert!(
                    (ui[0] - want).abs() < 1e-6,
                    "stage {j}: u_{i} = {ui}, want {want}"
                );
            }
        } else {
            let xn = mpc.predicted_states()[h];
            assert!(
                (xn[0] - targets[h]).abs() < 1e-2,
                "x_N = {xn}, want {}",
                targets[h]
            );
        }
    }
}

/// A parameter forecast shorter than `N + 1` stages, of the wrong width or with a NaN is
/// refused with a typed error.
#[test]
fn short_or_bad_parameter_forecasts_are_refused() {
    let (metric, _) = linear_metric(BETA);
    let mut mpc = CcMpc::new(Linear, metric, Probe, StraightLine, settings(4)).unwrap();
    let reference = linear_reference(6);
    let fc = forecast(&[0.0; 4]);
    let x = vector![1.0, 0.5];
    let short = [1.0; 8]; // 4 stages, 5 needed
    let err = mpc
        .step(
            &StepInput::new(0, &x, &fc, &reference)
                .with_parameters(ParameterForecast::new(&short, 2)),
        )
        .unwrap_err();
    assert!(
        matches!(
            err,
            MpcError::TooShort {
                needed: 10,
                got: 8,
                ..
            }
        ),
        "{err}"
    );
    let wide = [1.0; 15];
    let err = mpc
        .step(
            &StepInput::new(0, &x, &fc, &reference)
                .with_parameters(ParameterForecast::new(&wide, 3)),
        )
        .unwrap_err();
    assert!(matches!(err, MpcError::TooShort { .. }), "{err}");
    let mut nan = [1.0; 10];
    nan[7] = f64::NAN;
    let err = mpc
        .step(
            &StepInput::new(0, &x, &fc, &reference)
                .with_parameters(ParameterForecast::new(&nan, 2)),
        )
        .unwrap_err();
    assert!(
        matches!(
            err,
            MpcError::NonFinite {
                index: 3,
                component: 1,
                ..
            }
        ),
        "{err}"
    );
    let err = mpc
        .step(&StepInput::new(0, &x, &fc, &reference))
        .unwrap_err();
    assert!(matches!(err, MpcError::TooShort { .. }), "{err}");
}

/// `EconomicCost::default()` (AD derivatives) and `InputEnergy` (hand-written) run the same
/// closed loop, and an explicit `band = 0` is the paper's controller: same inputs.
#[test]
fn default_economic_cost_and_zero_band_are_the_paper_controller() {
    let (metric, _) = linear_metric(BETA);
    let reference = linear_reference(40);
    let mut a = CcMpc::new(
        Linear,
        metric.clone(),
        InputEnergy,
        StraightLine,
        settings(4),
    )
    .unwrap();
    let mut b = CcMpc::new(
        Linear,
        metric.clone(),
        EconomicCost::default(),
        StraightLine,
        MpcSettings {
            band: 0.0,
            ..settings(4)
        },
    )
    .unwrap();
    let mut banded = CcMpc::new(
        Linear,
        metric,
        InputEnergy,
        StraightLine,
        MpcSettings {
            band: 0.5,
            ..settings(4)
        },
    )
    .unwrap();
    let (mut xa, mut xb, mut xc) = (vector![3.0, -1.0], vector![3.0, -1.0], vector![3.0, -1.0]);
    let mut differs = false;
    for k in 0..30 {
        let nus: Vec<f64> = (0..4).map(|i| 0.2 * ((k + i) as f64 * 0.3).sin()).collect();
        let fc = forecast(&nus);
        let nu = vector![nus[0]];
        let (ua, _) = a
            .step(&StepInput::new(k, &xa, &fc, &reference[k..]))
            .unwrap();
        let (ub, _) = b
            .step(&StepInput::new(k, &xb, &fc, &reference[k..]))
            .unwrap();
        let (uc, _) = banded
            .step(&StepInput::new(k, &xc, &fc, &reference[k..]))
            .unwrap();
        assert!(
            (ua - ub).norm() <= 1e-10 * (1.0 + ua.norm()),
            "k = {k}: {ua} vs {ub}"
        );
        differs |= (ua - uc).norm() > 1e-3;
        xa = Linear.step_unchecked(&xa, &ua, &nu);
        xb = Linear.step_unchecked(&xb, &ub, &nu);
        xc = Linear.step_unchecked(&xc, &uc, &nu);
    }
    assert!(
        differs,
        "a band of 0.5 must change the inputs (else the test proves nothing)"
    );
}

/// Brute force on N = 1 with a band: min u^2 s.t. d(x_1(u), x*_1) <= max(sqrt(1-beta) d_0,
/// rho), u in U, by a fine grid.
#[test]
fn brute_force_horizon_one_with_band() {
    let (metric, m) = linear_metric(BETA);
    let reference = linear_reference(4);
    for (x0, nu, rho) in [
        (vector![1.0, 0.5], 0.3, 0.8),
        (vector![2.5, -1.0], -0.4, 1.5),
        (vector![2.0, 0.0], 0.5, 0.4),
    ] {
        let s = MpcSettings {
            band: rho,
            ..settings(1)
        };
        let mut mpc = CcMpc::new(Linear, metric.clone(), InputEnergy, StraightLine, s).unwrap();
        let fc = forecast(&[nu]);
        let (u, rep) = mpc.step(&StepInput::new(0, &x0, &fc, &reference)).unwrap();
        assert_eq!(rep.status, Status::Solved, "{rep:?}");
        let d0 = dist(&m, &x0, &reference[0]);
        let bound = ((1.0 - BETA).sqrt() * d0).max(rho);
        let (mut best, mut best_u) = (f64::INFINITY, f64::NAN);
        let n = 600_001;
        for j in 0..n {
            let uu = -3.0 + 6.0 * j as f64 / (n - 1) as f64;
            let x1 = Linear.step_unchecked(&x0, &vector![uu], &vector![nu]);
            if dist(&m, &x1, &reference[1]) <= bound && uu * uu < best {
                best = uu * uu;
                best_u = uu;
            }
        }
        assert!(
            (u[0] - best_u).abs() < 2e-5,
            "rho {rho}: sqp {u} grid {best_u}"
        );
        assert!(rep.max_contraction_residual <= 1e-7, "{rep:?}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    /// The closed-loop band bound `d_k <= max((1-beta)^{k/2} d_0, rho)` under exact
    /// measurement of `nu_k` and an imperfect forecast, from random starts, disturbances
    /// and bands (exact distances of the constant metric). The starts lie within 1.5 of
    /// `x*_0 = (2, 0)`, where the contracting feedback needs no saturation (the theorem's
    /// assumption; from farther away the fallback saturates at |u| = 3 and the bound may
    /// fail, as a shrunk case at x_0 = (-2.87, 0) showed).
    #[test]
    fn closed_loop_obeys_the_band_bound(
        x0 in (0.5f64..3.5, -1.5f64..1.5),
        rho in 0.0f64..1.5,
        amp in 0.0f64..0.4,
        phase in 0.0f64..6.0,
    ) {
        let (metric, m) = linear_metric(BETA);
        let reference = linear_reference(40);
        let s = MpcSettings { band: rho, ..settings(3) };
        let mut mpc = CcMpc::new(Linear, metric, InputEnergy, StraightLine, s).unwrap();
        let mut x = vector![x0.0, x0.1];
        let d0 = dist(&m, &x, &reference[0]);
        for k in 0..25 {
            let actual = |j: usize| amp * ((j as f64) * 0.7 + phase).sin();
            // Forecast: the measurement, then a biased guess.
            let mut vals = vec![SVector::<f64, 1>::new(actual(k))];
            vals.extend((1..3).map(|i| SVector::<f64, 1>::new(0.8 * actual(k + i) + 0.05)));
            let fc = Forecast::new(vals).unwrap();
            let (u, _) = mpc.step(&StepInput::new(k, &x, &fc, &reference[k..])).unwrap();
            prop_assert!(u[0].abs() <= 3.0 + 1e-12);
            x = Linear.step_unchecked(&x, &u, &vector![actual(k)]);
            let d = dist(&m, &x, &reference[k + 1]);
            let bound = ((1.0 - BETA).powf((k + 1) as f64 / 2.0) * d0).max(rho);
            prop_assert!(d <= bound * (1.0 + 1e-5) + 1e-9, "k = {}: d = {} > {}", k + 1, d, bound);
        }
    }
}
