//! The built-in plants written as equations (tests/data/equations/*.toml) match the
//! built-in `Plant` impls: step, `f`, `B_u`, `B_nu` and the Jacobians at random points of
//! the box, to 1e-12 relative (the textbook forms with `integrator = "euler"`) and bit for
//! bit (the twins written in the built-ins' order of operations); and their interval
//! enclosures agree on the box.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use ctmpc_model::{Cstr, EquationPlant, Interval, LotkaVolterra, Plant, QuadrupleTank};
use nalgebra::SVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn load<const N: usize, const M: usize, const P: usize>(file: &str) -> EquationPlant<N, M, P> {
    let path = format!("{}/tests/data/equations/{file}", env!("CARGO_MANIFEST_DIR"));
    EquationPlant::from_toml(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn point<const D: usize>(
    rng: &mut ChaCha8Rng,
    lo: &SVector<f64, D>,
    hi: &SVector<f64, D>,
) -> SVector<f64, D> {
    SVector::from_fn(|i, _| lo[i] + rng.random::<f64>() * (hi[i] - lo[i]))
}

/// `|a - b| <= tol max(|a|, |b|)` entrywise; the largest relative difference seen.
fn rel(a: &[f64], b: &[f64], tol: f64, what: &str) -> f64 {
    let mut worst = 0.0f64;
    for (x, y) in a.iter().zip(b) {
        let d = (x - y).abs();
        let s = x.abs().max(y.abs());
        assert!(d <= tol * s, "{what}: {x} vs {y}");
        if s > 0.0 {
            worst = worst.max(d / s);
        }
    }
    worst
}

fn twin<const N: usize, const M: usize, const P: usize>(
    built_in: &impl Plant<N, M, P>,
    eq: &EquationPlant<N, M, P>,
) -> f64 {
    assert_eq!(built_in.name(), eq.name());
    assert_eq!(built_in.state_box(), eq.state_box());
    assert_eq!(built_in.input_box(), eq.input_box());
    assert_eq!(built_in.exogenous_box(), eq.exogenous_box());
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let (xb, ub, vb) = (eq.state_box(), eq.input_box(), eq.exogenous_box());
    let mut worst = 0.0f64;
    for _ in 0..500 {
        let x = point(&mut rng, xb.lo(), xb.hi());
        let u = point(&mut rng, ub.lo(), ub.hi());
        let nu = point(&mut rng, vb.lo(), vb.hi());
        let tol = 1e-12;
        worst = worst.max(rel(
            built_in.step(&x, &u, &nu).unwrap().as_slice(),
            eq.step(&x, &u, &nu).unwrap().as_slice(),
            tol,
            "step",
        ));
        worst = worst.max(rel(
            built_in.drift(&x).as_slice(),
            eq.drift(&x).as_slice(),
            tol,
            "f",
        ));
        worst = worst.max(rel(
            built_in.input_matrix(&x).as_slice(),
            eq.input_matrix(&x).as_slice(),
            tol,
            "B_u",
        ));
        worst = worst.max(rel(
            built_in.exogenous_matrix(&x).as_slice(),
            eq.exogenous_matrix(&x).as_slice(),
            tol,
            "B_nu",
        ));
        let (j1, j2) = (built_in.jacobians(&x, &u, &nu), eq.jacobians(&x, &u, &nu));
        worst = worst.max(rel(j1.a.as_slice(), j2.a.as_slice(), tol, "A"));
        worst = worst.max(rel(
            j1.b_u.as_slice(),
            j2.b_u.as_slice(),
            tol,
            "B_u (Jacobian)",
        ));
        worst = worst.max(rel(
            j1.b_nu.as_slice(),
            j2.b_nu.as_slice(),
            tol,
            "B_nu (Jacobian)",
        ));
    }
    // Interval enclosures of the step over the whole box: both rigorous, so they overlap,
    // and neither is more than a little wider than the other.
    let iv = |b: &ctmpc_model::BoxSet<N>| {
        SVector::<Interval, N>::from_fn(|i, _| Interval::new(b.lo()[i], b.hi()[i]))
    };
    let iu = SVector::<Interval, M>::from_fn(|i, _| Interval::new(ub.lo()[i], ub.hi()[i]));
    let inu = SVector::<Interval, P>::from_fn(|i, _| Interval::new(vb.lo()[i], vb.hi()[i]));
    let (e1, e2) = (
        built_in.step_over(&iv(&xb), &iu, &inu),
        eq.step_over(&iv(&xb), &iu, &inu),
    );
    for i in 0..N {
        assert!(
            e1[i].hull(e2[i]).width() <= 1.01 * e1[i].width().max(e2[i].width()) + 1e-12,
            "{} vs {}",
            e1[i],
            e2[i]
        );
    }
    worst
}

#[test]
fn lotka_volterra_twin_is_bit_identical() {
    let worst = twin(
        &LotkaVolterra::default(),
        &load::<2, 1, 1>("lotka_volterra.toml"),
    );
    assert_eq!(worst, 0.0);
}

#[test]
fn cstr_twins_match_the_built_in() {
    let worst = twin(&Cstr::default(), &load::<2, 1, 1>("cstr.toml"));
    assert_eq!(worst, 0.0, "the twin in the built-in's order of operations");
    let worst = twin(&Cstr::default(), &load::<2, 1, 1>("cstr_euler.toml"));
    eprintln!("CSTR, textbook form with integrator = euler: largest relative difference {worst:e}");
}

#[test]
fn quadruple_tank_twins_match_the_built_in() {
    let worst = twin(
        &QuadrupleTank::minimum_phase(),
        &load::<4, 2, 1>("quadruple_tank.toml"),
    );
    assert_eq!(worst, 0.0, "the twin in the built-in's order of operations");
    let worst = twin(
        &QuadrupleTank::minimum_phase(),
        &load::<4, 2, 1>("quadruple_tank_euler.toml"),
    );
    eprintln!("quadruple tank, textbook form with integrator = euler: largest relative difference {worst:e}");
}

#[test]
fn the_identity_differs_with_a_parameter() {
    let text = std::fs::read_to_string(format!(
        "{}/tests/data/equations/lotka_volterra.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let a: EquationPlant<2, 1, 1> = EquationPlant::from_toml(&text).unwrap();
    let b: EquationPlant<2, 1, 1> =
        EquationPlant::from_toml(&text.replace("beta = 0.001", "beta = 0.002")).unwrap();
    let c: EquationPlant<2, 1, 1> = EquationPlant::from_toml(&text).unwrap();
    assert_ne!(a.identity(), b.identity());
    assert_eq!(a.identity(), c.identity());
    assert!(a.identity().is_some());
}
