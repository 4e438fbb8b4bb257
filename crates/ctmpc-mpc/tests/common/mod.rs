//! Shared test fixtures: a linear plant with a constant DCCM certified by a discrete
//! Lyapunov equation, and helpers.

#![allow(clippy::unwrap_used, clippy::expect_used)]
#![allow(dead_code)]

use ctmpc_metric::ConstantMetric;
use ctmpc_model::{BoxSet, Forecast, Plant, Real};
use nalgebra::{matrix, Matrix2, SMatrix, SVector};

/// `x+ = A x + B (u + nu)`, `A = [[0.9, 0.4], [-0.4, 0.9]]` (a slowly decaying rotation),
/// `B = (1, 0)^T`: matched disturbance, `B_u = B_nu`.
#[derive(Debug, Clone, Copy)]
pub struct Linear;

pub const A: Matrix2<f64> = matrix![0.9, 0.4; -0.4, 0.9];

impl Plant<2, 1, 1> for Linear {
    fn name(&self) -> &str {
        "linear"
    }
    fn drift<T: Real>(&self, x: &SVector<T, 2>) -> SVector<T, 2> {
        SVector::<T, 2>::new(
            x[0] * A[(0, 0)] + x[1] * A[(0, 1)],
            x[0] * A[(1, 0)] + x[1] * A[(1, 1)],
        )
    }
    fn input_matrix<T: Real>(&self, _x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        SMatrix::<T, 2, 1>::new(T::from(1.0), T::from(0.0))
    }
    fn exogenous_matrix<T: Real>(&self, _x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        SMatrix::<T, 2, 1>::new(T::from(1.0), T::from(0.0))
    }
    fn state_box(&self) -> BoxSet<2> {
        BoxSet::cube("X", -5.0, 5.0).unwrap()
    }
    fn input_box(&self) -> BoxSet<1> {
        BoxSet::cube("U", -3.0, 3.0).unwrap()
    }
    fn exogenous_box(&self) -> BoxSet<1> {
        BoxSet::cube("V", -1.0, 1.0).unwrap()
    }
}

/// `K = [-0.9, 0.1]` places the eigenvalues of `A + B K` at 0.5 and 0.4.
pub const K: SMatrix<f64, 1, 2> = matrix![-0.9, 0.1];

/// A constant DCCM for [`Linear`] with rate `beta`: `M` solves the discrete Lyapunov
/// equation `A_s^T M A_s - M = -I` for `A_s = (A + B K) / sqrt(1 - beta)`, so that
/// `(A + B K)^T M (A + B K) = (1 - beta) (M - I) < (1 - beta) M`. Returned with its `M`.
pub fn linear_metric(beta: f64) -> (ConstantMetric<2, 1>, Matrix2<f64>) {
    let b = SVector::<f64, 2>::new(1.0, 0.0);
    let ac = A + b * K;
    let as_ = ac / (1.0 - beta).sqrt();
    let mut m = Matrix2::<f64>::zeros();
    let mut p = Matrix2::<f64>::identity();
    for _ in 0..400 {
        m += p.transpose() * p;
        p *= as_;
    }
    let w = m.try_inverse().unwrap();
    let domain = BoxSet::cube("X", -5.0, 5.0).unwrap();
    (ConstantMetric::new(w, K, beta, domain).unwrap(), m)
}

/// The reference `x*_{k+1} = A x*_k` from `(2, 0)` (unforced: `u* = nu* = 0`).
pub fn linear_reference(steps: usize) -> Vec<SVector<f64, 2>> {
    let mut x = SVector::<f64, 2>::new(2.0, 0.0);
    let mut out = vec![x];
    for _ in 0..steps {
        x = A * x;
        out.push(x);
    }
    out
}

/// A forecast of `h` values.
pub fn forecast(values: &[f64]) -> Forecast<1> {
    Forecast::new(values.iter().map(|v| SVector::<f64, 1>::new(*v)).collect()).unwrap()
}

/// `d(x, y)` for a constant metric `M`.
pub fn dist(m: &Matrix2<f64>, x: &SVector<f64, 2>, y: &SVector<f64, 2>) -> f64 {
    let d = x - y;
    d.dot(&(m * d)).sqrt()
}

/// One controller step with the measurement `nu` as element 0 of the forecast (the
/// forecast's other values as given), without reference inputs.
pub fn step<C, const N: usize, const M: usize, const P: usize>(
    controller: &mut C,
    k: usize,
    x: &SVector<f64, N>,
    nu: &SVector<f64, P>,
    forecast: &Forecast<P>,
    reference: &[SVector<f64, N>],
) -> Result<(SVector<f64, M>, ctmpc_mpc::StepReport), ctmpc_mpc::MpcError>
where
    C: ctmpc_mpc::Controller<N, M, P> + ?Sized,
{
    let mut values = forecast.as_slice().to_vec();
    match values.first_mut() {
        Some(v) => *v = *nu,
        None => values.push(*nu),
    }
    let forecast = Forecast::new(values)?;
    controller.step(&ctmpc_mpc::StepInput::new(k, x, &forecast, reference))
}

/// The paper's LV reference orbit from `x*_0 = (0.99, 0.99)` under `u* = nu* = 0`,
/// `steps + 1` states.
pub fn lv_reference(steps: usize) -> Vec<SVector<f64, 2>> {
    ctmpc_model::Trajectory::generate(
        &ctmpc_model::LotkaVolterra::default(),
        &nalgebra::vector![0.99, 0.99],
        steps,
        |_| SVector::zeros(),
        |_| SVector::zeros(),
        true,
    )
    .unwrap()
    .states
}

/// The geodesic oracle with the default settings.
pub fn lv_oracle() -> ctmpc_mpc::GeodesicOracle<2, 1> {
    ctmpc_mpc::GeodesicOracle::new(ctmpc_geodesic::GeodesicSettings::default()).unwrap()
}
