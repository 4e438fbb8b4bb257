//! Test metrics with closed-form distances, and the Lotka-Volterra fixture.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use ctmpc_metric::{
    ContractionMetric, Metric, MetricBounds, MetricError, Monomials, PolyMatrix, RiemannianMetric,
};
use ctmpc_model::BoxSet;
use nalgebra::{matrix, SMatrix, SVector, Vector1, Vector2};

/// The Lotka-Volterra DCCM synthesised by `ctmpc_metric::synthesize_lotka_volterra`
/// (condition-number objective), frozen as JSON so the geodesic tests do not depend on
/// the synthesis being rerun.
pub fn lv_fixture() -> Metric<2, 1> {
    Metric::from_json_unproven(include_str!("../data/lv_metric.json")).unwrap()
}

/// Product metric `W = diag(1 + x1^2, 1 + x2^2)` as a hand-made polynomial `Metric`.
/// `M = diag(1/(1 + x1^2), 1/(1 + x2^2))`: in `xi_i = asinh(x_i)` it is Euclidean, so
/// `d(a, b) = |asinh(b) - asinh(a)|` (componentwise, 2-norm).
pub fn separable() -> Metric<2, 1> {
    let basis = Monomials::new(2, &[0, 1], 2).unwrap();
    // basis order: degree, then lex: 1, x1, x2, x1^2, x1 x2, x2^2
    let mut coeffs = vec![SMatrix::<f64, 2, 2>::zeros(); basis.len()];
    let idx = |e: [u32; 2]| {
        basis
            .exponents()
            .iter()
            .position(|r| r[..] == e[..])
            .unwrap()
    };
    coeffs[idx([0, 0])] = SMatrix::identity();
    coeffs[idx([2, 0])] = matrix![1.0, 0.0; 0.0, 0.0];
    coeffs[idx([0, 2])] = matrix![0.0, 0.0; 0.0, 1.0];
    let w = PolyMatrix::new(basis, coeffs).unwrap();
    let l = PolyMatrix::constant(2, SMatrix::<f64, 1, 2>::zeros()).unwrap();
    let domain = BoxSet::cube("separable domain", -2.0, 2.0).unwrap();
    Metric::new(w, l, 0.5, domain, 1.0, 5.0).unwrap()
}

pub fn separable_distance(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    let d0 = b[0].asinh() - a[0].asinh();
    let d1 = b[1].asinh() - a[1].asinh();
    (d0 * d0 + d1 * d1).sqrt()
}

/// The hyperbolic half-plane, conformally flat: `W = x2^2 I`, `M = I / x2^2`, as a
/// hand-made polynomial `Metric` on `[-2, 2] x [0.2, 5]`.
/// `d(a, b) = arcosh(1 + |a - b|^2 / (2 a2 b2))`.
pub fn hyperbolic() -> Metric<2, 1> {
    let basis = Monomials::new(2, &[1], 2).unwrap();
    let coeffs = vec![
        SMatrix::<f64, 2, 2>::zeros(),
        SMatrix::zeros(),
        SMatrix::identity(),
    ];
    let w = PolyMatrix::new(basis, coeffs).unwrap();
    let l = PolyMatrix::constant(2, SMatrix::<f64, 1, 2>::zeros()).unwrap();
    let domain = BoxSet::new(
        "hyperbolic domain",
        Vector2::new(-2.0, 0.2),
        Vector2::new(2.0, 5.0),
    )
    .unwrap();
    Metric::new(w, l, 0.5, domain, 0.04, 25.0).unwrap()
}

pub fn hyperbolic_distance(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    (1.0 + (a - b).norm_squared() / (2.0 * a[1] * b[1])).acosh()
}

/// One-dimensional, non-polynomial: `W(x) = exp(x)` on `[-2, 2]`, `M = exp(-x)`,
/// `d(a, b) = 2 |exp(-a/2) - exp(-b/2)|`.
#[derive(Debug, Clone)]
pub struct ExpMetric;

impl RiemannianMetric<1> for ExpMetric {
    fn w(&self, x: &Vector1<f64>) -> SMatrix<f64, 1, 1> {
        SMatrix::<f64, 1, 1>::new(x[0].exp())
    }
    fn dw(&self, x: &Vector1<f64>, _i: usize) -> SMatrix<f64, 1, 1> {
        SMatrix::<f64, 1, 1>::new(x[0].exp())
    }
    fn d2w(&self, x: &Vector1<f64>, _i: usize, _l: usize) -> SMatrix<f64, 1, 1> {
        SMatrix::<f64, 1, 1>::new(x[0].exp())
    }
    fn domain(&self) -> BoxSet<1> {
        BoxSet::cube("exp domain", -2.0, 2.0).unwrap()
    }
    fn bounds(&self) -> MetricBounds {
        MetricBounds {
            m_lo: (-2.0f64).exp(),
            m_hi: 2.0f64.exp(),
        }
    }
}

pub fn exp_distance(a: f64, b: f64) -> f64 {
    2.0 * ((-a / 2.0).exp() - (-b / 2.0).exp()).abs()
}

/// A synthetic `n = 6` metric: `W(x) = I + 0.3 diag(x)^2 + 0.1 (x x^T) (coupled)`,
/// smooth and positive definite everywhere, on `[-1, 1]^6`. Its derivatives are exact.
#[derive(Debug, Clone)]
pub struct Synthetic6;

impl RiemannianMetric<6> for Synthetic6 {
    fn w(&self, x: &SVector<f64, 6>) -> SMatrix<f64, 6, 6> {
        let mut w = SMatrix::<f64, 6, 6>::identity() + x * x.transpose() * 0.1;
        for i in 0..6 {
            w[(i, i)] += 0.3 * x[i] * x[i];
        }
        w
    }
    fn dw(&self, x: &SVector<f64, 6>, i: usize) -> SMatrix<f64, 6, 6> {
        let e = SVector::<f64, 6>::from_fn(|r, _| if r == i { 1.0 } else { 0.0 });
        let mut d = (e * x.transpose() + x * e.transpose()) * 0.1;
        d[(i, i)] += 0.6 * x[i];
        d
    }
    fn d2w(&self, _x: &SVector<f64, 6>, i: usize, l: usize) -> SMatrix<f64, 6, 6> {
        let ei = SVector::<f64, 6>::from_fn(|r, _| if r == i { 1.0 } else { 0.0 });
        let el = SVector::<f64, 6>::from_fn(|r, _| if r == l { 1.0 } else { 0.0 });
        let mut d = (ei * el.transpose() + el * ei.transpose()) * 0.1;
        if i == l {
            d[(i, i)] += 0.6;
        }
        d
    }
    fn domain(&self) -> BoxSet<6> {
        BoxSet::cube("synthetic domain", -1.0, 1.0).unwrap()
    }
    fn bounds(&self) -> MetricBounds {
        // W in [I, (1 + 0.3 + 0.6) I] on the cube.
        MetricBounds {
            m_lo: 1.0 / 1.9,
            m_hi: 1.0,
        }
    }
}

/// `int_0^1 f(s) ds` by composite 5-point Gauss-Legendre on `segments` equal panels.
pub fn gauss_legendre(segments: usize, mut f: impl FnMut(f64) -> f64) -> f64 {
    let rule = [
        (-0.906_179_845_938_664, 0.236_926_885_056_189),
        (-0.538_469_310_105_683, 0.478_628_670_499_366),
        (0.0, 0.568_888_888_888_889),
        (0.538_469_310_105_683, 0.478_628_670_499_366),
        (0.906_179_845_938_664, 0.236_926_885_056_189),
    ];
    let h = 1.0 / segments as f64;
    let mut total = 0.0;
    for seg in 0..segments {
        for (x, w) in rule {
            total += 0.5 * h * w * f(h * (seg as f64 + 0.5 * (x + 1.0)));
        }
    }
    total
}

/// `c_s^T M(c) c_s` at `s` for a path given by a closure, `c_s` by central differences.
fn speed_squared<const N: usize, Mt: RiemannianMetric<N>>(
    metric: &Mt,
    path: &impl Fn(f64) -> SVector<f64, N>,
    s: f64,
) -> f64 {
    let eps = 1e-6;
    let (a, b) = ((s - eps).max(0.0), (s + eps).min(1.0));
    let cs = (path(b) - path(a)) / (b - a);
    let m = metric.m(&path(s)).unwrap();
    cs.dot(&(m * cs))
}

/// Metric length of a path given by a closure, `int_0^1 sqrt(c_s^T M(c) c_s) ds`
/// ([`gauss_legendre`] on `segments` panels, `c_s` by central differences).
pub fn length_of<const N: usize, Mt: RiemannianMetric<N>>(
    metric: &Mt,
    path: impl Fn(f64) -> SVector<f64, N>,
    segments: usize,
) -> f64 {
    gauss_legendre(segments, |s| speed_squared(metric, &path, s).sqrt())
}

/// Energy of a path given by a closure, `int_0^1 c_s^T M(c) c_s ds`, same quadrature as
/// [`length_of`].
pub fn energy_of<const N: usize, Mt: RiemannianMetric<N>>(
    metric: &Mt,
    path: impl Fn(f64) -> SVector<f64, N>,
    segments: usize,
) -> f64 {
    gauss_legendre(segments, |s| speed_squared(metric, &path, s))
}

/// A contraction metric wrapper used for error-path tests: a gain that is NaN.
pub struct NanGain<'a>(pub &'a Metric<2, 1>);

impl RiemannianMetric<2> for NanGain<'_> {
    fn w(&self, x: &Vector2<f64>) -> SMatrix<f64, 2, 2> {
        self.0.w(x)
    }
    fn dw(&self, x: &Vector2<f64>, i: usize) -> SMatrix<f64, 2, 2> {
        self.0.dw(x, i)
    }
    fn d2w(&self, x: &Vector2<f64>, i: usize, l: usize) -> SMatrix<f64, 2, 2> {
        self.0.d2w(x, i, l)
    }
    fn domain(&self) -> BoxSet<2> {
        self.0.domain()
    }
    fn bounds(&self) -> MetricBounds {
        self.0.bounds()
    }
}

impl ContractionMetric<2, 1> for NanGain<'_> {
    fn beta(&self) -> f64 {
        0.1
    }
    fn gain(&self, _x: &Vector2<f64>) -> Result<SMatrix<f64, 1, 2>, MetricError> {
        Ok(SMatrix::<f64, 1, 2>::new(f64::NAN, 0.0))
    }
}
