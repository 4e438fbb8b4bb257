//! The quadruple-tank process against independent computations: central finite
//! differences for the AD Jacobians, the paper's published operating points, the
//! continuous vector field written out separately.

#![allow(clippy::unwrap_used, clippy::expect_used)]
use ctmpc_model::{Plant, QuadrupleTank};
use nalgebra::{vector, SMatrix, SVector};
use proptest::prelude::*;

fn fd_jacobian(
    plant: &QuadrupleTank,
    x: &SVector<f64, 4>,
    u: &SVector<f64, 2>,
    nu: &SVector<f64, 1>,
) -> SMatrix<f64, 4, 4> {
    let mut jac = SMatrix::<f64, 4, 4>::zeros();
    for c in 0..4 {
        let h = 1e-6 * x[c].abs().max(1.0);
        let (mut xp, mut xm) = (*x, *x);
        xp[c] += h;
        xm[c] -= h;
        let d = (plant.step_unchecked(&xp, u, nu) - plant.step_unchecked(&xm, u, nu)) / (2.0 * h);
        jac.set_column(c, &d);
    }
    jac
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn jacobians_match_finite_differences(
        h in prop::array::uniform4(1.0f64..20.0),
        v in prop::array::uniform2(0.0f64..6.0),
        q in 0.0f64..1.5,
        nmp in any::<bool>(),
    ) {
        let plant = if nmp { QuadrupleTank::non_minimum_phase() } else { QuadrupleTank::minimum_phase() };
        let (x, u, nu) = (SVector::<f64, 4>::from(h), SVector::<f64, 2>::from(v), vector![q]);
        let jac = plant.jacobians(&x, &u, &nu);
        let fd = fd_jacobian(&plant, &x, &u, &nu);
        prop_assert!((jac.a - fd).amax() < 1e-7, "A = {} fd = {}", jac.a, fd);
        for j in 0..2 {
            let mut up = u;
            let mut um = u;
            up[j] += 1e-4;
            um[j] -= 1e-4;
            let du = (plant.step_unchecked(&x, &up, &nu) - plant.step_unchecked(&x, &um, &nu)) / 2e-4;
            prop_assert!((jac.b_u.column(j) - du).amax() < 1e-9);
        }
        let dnu = (plant.step_unchecked(&x, &u, &vector![q + 1e-4])
            - plant.step_unchecked(&x, &u, &vector![q - 1e-4])) / 2e-4;
        prop_assert!((jac.b_nu.column(0) - dnu).amax() < 1e-9);
        // The step is explicit Euler of the continuous vector field.
        let euler = x + plant.vector_field(&x, &u, q) * plant.tau;
        prop_assert!((plant.step_unchecked(&x, &u, &nu) - euler).amax() < 1e-12);
    }
}

/// Johansson (2000), Table II: P- has `h = (12.4, 12.7, 1.8, 1.4)` cm at `v = (3.0, 3.0)`
/// V, P+ has `(12.6, 13.0, 4.8, 4.9)` at `(3.15, 3.15)`. Those are rounded measurements of
/// a laboratory rig; the model with the paper's parameters reproduces them within 0.2 cm
/// (the largest gap is P-'s upper tank 3, 1.63 vs 1.8 cm). The parameters are not tuned.
#[test]
fn steady_states_match_the_published_operating_points() {
    let cases = [
        (
            QuadrupleTank::minimum_phase(),
            vector![3.0, 3.0],
            [12.4, 12.7, 1.8, 1.4],
        ),
        (
            QuadrupleTank::non_minimum_phase(),
            vector![3.15, 3.15],
            [12.6, 13.0, 4.8, 4.9],
        ),
    ];
    for (plant, v, published) in cases {
        plant.validate().unwrap();
        let h = plant.steady_levels(&v, 0.0).unwrap();
        for i in 0..4 {
            assert!(
                (h[i] - published[i]).abs() < 0.2,
                "h{} = {} vs {}",
                i + 1,
                h[i],
                published[i]
            );
        }
        // At rest under the discrete step as well, and inside the state box.
        let next = plant.step(&h, &v, &vector![0.0]).unwrap();
        assert!((next - h).amax() < 1e-12);
        assert!(plant.state_box().contains(&h));
        // The inverse: the voltages that hold the lower levels.
        let back = plant.steady_voltages(h[0], h[1], 0.0).unwrap();
        assert!((back - v).amax() < 1e-9, "{back} vs {v}");
    }
    // P-: both lower tanks are fed mostly by their own pump (gamma1 + gamma2 > 1), P+ the
    // other way round (the transmission zero moves to the right half plane).
    let (mp, nmp) = (
        QuadrupleTank::minimum_phase(),
        QuadrupleTank::non_minimum_phase(),
    );
    assert!(mp.gamma[0] + mp.gamma[1] > 1.0 && nmp.gamma[0] + nmp.gamma[1] < 1.0);
}

/// The draw-off lowers the upper tanks' steady levels by the flow it takes.
#[test]
fn draw_off_lowers_the_upper_tanks() {
    let plant = QuadrupleTank::default();
    let v = vector![3.0, 3.0];
    let calm = plant.steady_levels(&v, 0.0).unwrap();
    let drawn = plant.steady_levels(&v, 1.0).unwrap();
    assert!(drawn[2] < calm[2] && drawn[3] < calm[3]);
    // Tank 3 at rest: a3 sqrt(2 g h3) = (1 - gamma2) k2 v2 - q_d / 2.
    let out3 = plant.outlet_area[2] * (2.0 * plant.g * drawn[2]).sqrt();
    assert!((out3 - ((1.0 - plant.gamma[1]) * plant.pump_gain[1] * 3.0 - 0.5)).abs() < 1e-12);
}

#[test]
fn bad_parameters_are_typed_errors() {
    for bad in [
        QuadrupleTank {
            gamma: [1.2, 0.6],
            ..QuadrupleTank::default()
        },
        QuadrupleTank {
            level_range: [0.0, 20.0],
            ..QuadrupleTank::default()
        },
        QuadrupleTank {
            tau: f64::NAN,
            ..QuadrupleTank::default()
        },
        QuadrupleTank {
            tank_area: [28.0, -1.0, 28.0, 32.0],
            ..QuadrupleTank::default()
        },
        QuadrupleTank {
            voltage_range: [6.0, 0.0],
            ..QuadrupleTank::default()
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
    }
    let x = vector![12.0, 12.0, f64::NAN, 2.0];
    assert!(QuadrupleTank::default()
        .step(&x, &vector![3.0, 3.0], &vector![0.0])
        .is_err());
}
