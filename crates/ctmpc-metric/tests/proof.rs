//! The proof of the contraction LMI on the whole box (`ctmpc_metric::prove`): negative
//! controls that sampling accepts and the proof refuses, enclosures of `W` and `L`, and the
//! proven figures against independent dense-grid computations.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use ctmpc_metric::{
    prove, sample_margin, synthesize_lotka_volterra, tensor_grid, Metric, MetricError,
    ProofOutcome, ProofSettings, RiemannianMetric,
};
use ctmpc_model::{BoxSet, Interval, LotkaVolterra, Plant, Real};
use nalgebra::{DMatrix, SMatrix, SVector, Vector2};
use proptest::prelude::*;

const FIXTURE: &str = include_str!("data/lv_metric_sampled_violating.json");

fn fixture() -> Metric<2, 1> {
    Metric::from_json_unproven(FIXTURE).unwrap()
}

/// The smallest eigenvalue of eq. tractable_con at `(x, u = 0, nu = 0)`, built densely from
/// the plant's AD Jacobians and the metric's f64 evaluation (independent of the proof's
/// interval code).
fn lmi_min_eig<Pl: Plant<2, 1, 1>>(plant: &Pl, metric: &Metric<2, 1>, x: &Vector2<f64>) -> f64 {
    let (u, nu) = (SVector::<f64, 1>::zeros(), SVector::<f64, 1>::zeros());
    let jac = plant.jacobians(x, &u, &nu);
    let xn = plant.step(x, &u, &nu).unwrap();
    let w = metric.w(x);
    let wn = metric.w(&xn);
    let l = metric.l.eval(x.as_slice());
    let xm = jac.a * w + jac.b_u * l;
    let mut g = DMatrix::<f64>::zeros(4, 4);
    g.view_mut((0, 0), (2, 2)).copy_from(&wn);
    g.view_mut((0, 2), (2, 2)).copy_from(&xm);
    g.view_mut((2, 0), (2, 2)).copy_from(&xm.transpose());
    g.view_mut((2, 2), (2, 2))
        .copy_from(&(w * (1.0 - metric.beta)));
    g.symmetric_eigenvalues().min()
}

/// The verification grid of the LV synthesis preset (12 per axis, 4x finer: 45) and its
/// 500 random points.
const FINE: usize = 45;
const RANDOM: usize = 500;

#[test]
fn fixture_is_accepted_by_sampling_and_refused_by_the_proof() {
    let plant = LotkaVolterra::default();
    let m = fixture();
    let sampled = sample_margin(&plant, &m, FINE, RANDOM, 1).unwrap();
    assert!(
        sampled.margin > 0.0,
        "sampling should accept it: {sampled:?}"
    );

    let out = prove(&plant, &m, &ProofSettings::default()).unwrap();
    let ProofOutcome::NotProven(f) = out else {
        panic!("the sampled-only fixture must not be proven");
    };
    assert!(f.counterexample, "{f}");
    assert_eq!(f.what, "tractable_con");
    // The violating cell is on the boundary x1 = 0.1 near x2 = 1.336, as found by the
    // independent check of the issue; every witness really violates (dense eigenvalue).
    assert!(
        f.region.0[0] <= 0.1 + 1e-3 && (1.3..1.37).contains(&f.region.0[1]),
        "{f}"
    );
    let w = &f.witnesses[0];
    let x = Vector2::new(w[0], w[1]);
    assert!(
        lmi_min_eig(&plant, &m, &x) < 0.0,
        "witness {x:?} does not violate"
    );
    // The point named in the issue.
    assert!(lmi_min_eig(&plant, &m, &Vector2::new(0.1, 1.3361)) < 0.0);
    assert!(m.check_proof_record().is_err());
    assert!(matches!(
        Metric::<2, 1>::from_json(FIXTURE),
        Err(MetricError::Unproven { .. })
    ));
}

/// Lotka-Volterra with a narrow smooth bump in the predator's drift, centred between the
/// verification grid's points: the LMI fails only inside one grid cell.
struct BumpedLv {
    inner: LotkaVolterra,
    centre: [f64; 2],
    height: f64,
    width: f64,
}

impl Plant<2, 1, 1> for BumpedLv {
    fn name(&self) -> &str {
        "lotka_volterra"
    }
    fn drift<T: Real>(&self, x: &SVector<T, 2>) -> SVector<T, 2> {
        let mut f = self.inner.drift(x);
        let d0 = (x[0] - self.centre[0]) * (1.0 / self.width);
        let d1 = (x[1] - self.centre[1]) * (1.0 / self.width);
        f[0] += (-(d0 * d0 + d1 * d1)).exp() * self.height;
        f
    }
    fn input_matrix<T: Real>(&self, x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        self.inner.input_matrix(x)
    }
    fn exogenous_matrix<T: Real>(&self, x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        self.inner.exogenous_matrix(x)
    }
    fn state_box(&self) -> BoxSet<2> {
        self.inner.state_box()
    }
    fn input_box(&self) -> BoxSet<1> {
        self.inner.input_box()
    }
    fn exogenous_box(&self) -> BoxSet<1> {
        self.inner.exogenous_box()
    }
}

#[test]
fn a_defect_inside_one_grid_cell_is_found() {
    let metric = synthesize_lotka_volterra().unwrap();
    let lv = LotkaVolterra::default();
    let spacing = (lv.x_hi - lv.x_lo) / (FINE - 1) as f64;
    // The middle of a verification-grid cell near the centre of the box.
    let centre = [lv.x_lo + 20.5 * spacing, lv.x_lo + 21.5 * spacing];
    let plant = BumpedLv {
        inner: lv,
        centre,
        height: 1e-3,
        width: 2e-3,
    };
    let sampled = sample_margin(&plant, &metric, FINE, RANDOM, 1).unwrap();
    assert!(
        sampled.margin > 0.0,
        "sampling misses the bump: {sampled:?}"
    );
    // The bump really breaks the LMI at its flank.
    let flank = Vector2::new(centre[0] + 0.7 * 2e-3, centre[1]);
    assert!(lmi_min_eig(&plant, &metric, &flank) < 0.0);

    let ProofOutcome::NotProven(f) = prove(&plant, &metric, &ProofSettings::default()).unwrap()
    else {
        panic!("a metric that fails inside a grid cell must not be proven");
    };
    assert!(f.counterexample, "{f}");
    let w = &f.witnesses[0];
    assert!(
        (w[0] - centre[0]).abs() < 0.02 && (w[1] - centre[1]).abs() < 0.02,
        "witness {w:?} far from the bump at {centre:?}"
    );
    assert!(lmi_min_eig(&plant, &metric, &Vector2::new(w[0], w[1])) < 0.0);
}

/// The synthesised metric is proven, and every proven figure is on the safe side of an
/// independent dense-grid computation of the same quantity.
#[test]
fn proven_figures_are_below_the_dense_grid() {
    let plant = LotkaVolterra::default();
    let m = synthesize_lotka_volterra().unwrap();
    let proof = m.proof.as_ref().expect("the LV metric carries a proof");
    m.check_proof_record().unwrap();
    assert!(proof.proven_margin > 0.0);
    let r = m.report.as_ref().unwrap();
    assert_eq!(r.proven_margin, Some(proof.proven_margin));
    assert!(proof.proven_margin <= r.sampled_margin);
    let grid = tensor_grid(&plant.state_box(), 301).unwrap();
    let mut dense = f64::INFINITY;
    let (mut w_min, mut w_max) = (f64::INFINITY, 0.0f64);
    for x in &grid {
        dense = dense.min(lmi_min_eig(&plant, &m, x));
        let e = m.w(x).symmetric_eigenvalues();
        w_min = w_min.min(e.min());
        w_max = w_max.max(e.max());
    }
    assert!(
        proof.proven_margin <= dense,
        "proven margin {} above the dense-grid minimum {dense}",
        proof.proven_margin
    );
    assert!(
        proof.w_lo <= w_min && proof.w_lo > 0.9 * w_min,
        "{} vs {w_min}",
        proof.w_lo
    );
    assert!(
        proof.w_hi >= w_max && proof.w_hi < 1.1 * w_max,
        "{} vs {w_max}",
        proof.w_hi
    );
    assert_eq!((m.w_lo, m.w_hi), (proof.w_lo, proof.w_hi));
    // What was proven: the plant's whole boxes, split in the states only (W does not depend
    // on the input-driven state, so u and nu provably do not enter eq. tractable_con).
    assert_eq!(proof.state_box, (vec![0.1, 0.1], vec![2.0, 2.0]));
    assert_eq!(proof.input_box, (vec![-1.0], vec![1.0]));
    assert_eq!(proof.exogenous_box, (vec![-0.5], vec![0.5]));
    assert_eq!(proof.parts[0].varying, vec!["x1", "x2"]);
}

/// A proven file loads; edited after the proof, it does not.
#[test]
fn proven_files_load_and_edited_files_are_refused() {
    let m = synthesize_lotka_volterra().unwrap();
    let json = m.to_json().unwrap();
    assert_eq!(Metric::<2, 1>::from_json(&json).unwrap(), m);
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let c = v["l"]["coeffs"][0][0].as_f64().unwrap();
    v["l"]["coeffs"][0][0] = serde_json::json!(c * (1.0 + 1e-9));
    assert!(matches!(
        Metric::<2, 1>::from_json(&v.to_string()),
        Err(MetricError::Unproven { .. })
    ));
    // A smaller L2 gain than the proven one.
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v["alpha"] = serde_json::json!(m.alpha.unwrap() * 0.5);
    assert!(matches!(
        Metric::<2, 1>::from_json(&v.to_string()),
        Err(MetricError::Unproven { .. })
    ));
    // Claimed bounds tighter than the proven ones.
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v["w_lo"] = serde_json::json!(m.w_lo * 1.5);
    assert!(Metric::<2, 1>::from_json(&v.to_string()).is_err());
    // Negated W: refused on load even without a proof requirement.
    let mut bad = fixture();
    let neg: Vec<_> = bad.w.coeffs().iter().map(|c| -c).collect();
    bad.w = ctmpc_metric::PolyMatrix::new(bad.w.basis().clone(), neg).unwrap();
    let text = serde_json::to_string(&bad).unwrap();
    assert!(matches!(
        Metric::<2, 1>::from_json_unproven(&text),
        Err(MetricError::NotPositiveDefinite { .. })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Interval evaluations of `W` and `L` over a random cell contain their f64
    /// evaluations at random points of the cell.
    #[test]
    fn w_and_l_enclosures_contain_point_values(
        a in (0.1f64..2.0, 0.1f64..2.0),
        wdt in (0.0f64..0.5, 0.0f64..0.5),
        t in (0.0f64..=1.0, 0.0f64..=1.0),
    ) {
        let m = fixture();
        let lo = [a.0, a.1];
        let hi = [a.0 + wdt.0, a.1 + wdt.1];
        let cell = [Interval::new(lo[0], hi[0]), Interval::new(lo[1], hi[1])];
        let x = [lo[0] + t.0 * (hi[0] - lo[0]), lo[1] + t.1 * (hi[1] - lo[1])];
        let wi = m.w.eval_generic(&cell);
        let li = m.l.eval_generic(&cell);
        let wx = m.w.eval(&x);
        let lx = m.l.eval(&x);
        // The f64 evaluation has its own rounding (a few ulps of the terms): allow that much.
        let near = |e: &Interval, v: f64| {
            let tol = 1e-12 * e.mag().max(1.0);
            e.lo() - tol <= v && v <= e.hi() + tol
        };
        for (e, v) in wi.iter().zip(wx.iter()) {
            prop_assert!(near(e, *v), "W: {v} not in {e}");
        }
        for (e, v) in li.iter().zip(lx.iter()) {
            prop_assert!(near(e, *v), "L: {v} not in {e}");
        }
    }
}

/// Two plants written as equations that differ only in a parameter whose term vanishes at
/// every point the sampled part of the fingerprint looks at (the corners and the centre of
/// `X`) still get different fingerprints: the plant's identity is hashed too.
#[test]
fn equation_plants_that_differ_in_a_parameter_differ_in_the_fingerprint() {
    use ctmpc_metric::plant_fingerprint;
    use ctmpc_model::EquationPlant;
    let text = |k: f64| {
        format!(
            r#"name = "cubic"
            time = "discrete"
            states = ["x1", "x2"]
            inputs = ["u"]
            exogenous = ["nu"]
            parameters = {{ k = {k:?} }}
            next = ["0.9*x1 + k*(x1 - 0.5)*(x1 - 1)*(x1 - 1.5) + u + nu", "0.8*x2"]
            box = {{ x1 = [0.5, 1.5], x2 = [0.5, 1.5], u = [-1.0, 1.0], nu = [-0.1, 0.1] }}"#
        )
    };
    let a: EquationPlant<2, 1, 1> = EquationPlant::from_toml(&text(0.1)).unwrap();
    let b: EquationPlant<2, 1, 1> = EquationPlant::from_toml(&text(0.2)).unwrap();
    // The sampled steps agree (the cubic term is 0 at x1 = 0.5, 1, 1.5) ...
    let xb = a.state_box();
    let mut points = xb.corners();
    points.push(xb.centre());
    for p in &points {
        for (u, v) in [
            (a.input_box().lo(), a.exogenous_box().lo()),
            (a.input_box().hi(), a.exogenous_box().hi()),
        ] {
            assert_eq!(a.step_unchecked(p, u, v), b.step_unchecked(p, u, v));
        }
    }
    // ... but the plants differ, and so do their fingerprints.
    let x = Vector2::new(0.7, 1.0);
    assert_ne!(
        a.step_unchecked(&x, &SVector::zeros(), &SVector::zeros()),
        b.step_unchecked(&x, &SVector::zeros(), &SVector::zeros())
    );
    assert_ne!(plant_fingerprint(&a), plant_fingerprint(&b));
    assert_eq!(
        plant_fingerprint(&a),
        plant_fingerprint(&EquationPlant::<2, 1, 1>::from_toml(&text(0.1)).unwrap())
    );
    // The built-in plants have no identity: their fingerprints (stored in proven metric
    // files) do not change.
    assert!(LotkaVolterra::default().identity().is_none());
}

/// What a proof found, without its wall times (which differ from run to run).
fn untimed(out: &ProofOutcome) -> String {
    match out {
        ProofOutcome::Proven(r) => {
            let mut r = r.clone();
            r.time_s = 0.0;
            r.parts.iter_mut().for_each(|p| p.time_s = 0.0);
            format!("{r:?}")
        }
        ProofOutcome::NotProven(f) => {
            let mut f = f.clone();
            f.time_s = 0.0;
            format!("{f:?}")
        }
    }
}

/// The cells a proof evaluates, its bounds and its verdict do not depend on the number of
/// threads: the proven LV metric (every part, eq. LMI_dd included) and the refuted fixture
/// give the same outcome, bit for bit, with one thread and with two.
#[test]
fn the_outcome_is_the_same_with_one_and_two_threads() {
    let plant = LotkaVolterra::default();
    let proven =
        Metric::<2, 1>::from_json_unproven(include_str!("data/lv_metric_proven.json")).unwrap();
    for metric in [proven, fixture()] {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| prove(&plant, &metric, &ProofSettings::default()).unwrap())
        };
        let (one, two) = (run(1), run(2));
        assert_eq!(untimed(&one), untimed(&two));
    }
}

/// By default nothing but counts ends a proof (its outcome does not depend on the machine's
/// load); the wall-clock limit is opt-in and, when it stops a proof, the failure says so.
#[test]
fn a_wall_clock_limit_is_opt_in_and_named_when_it_stops_the_proof() {
    assert_eq!(ProofSettings::default().time_limit_s, 0.0);
    let plant = LotkaVolterra::default();
    let proven =
        Metric::<2, 1>::from_json_unproven(include_str!("data/lv_metric_proven.json")).unwrap();
    let hurried = ProofSettings {
        time_limit_s: 1e-9,
        ..ProofSettings::default()
    };
    let ProofOutcome::NotProven(f) = prove(&plant, &proven, &hurried).unwrap() else {
        panic!("a proof given a nanosecond cannot finish");
    };
    assert_eq!(f.stopped_by.as_deref(), Some("time_limit_s"), "{f}");
    assert!(f.to_string().contains("stopped by time_limit_s"), "{f}");
    assert!(!f.counterexample);
    // Without the limit the same metric is proven.
    assert!(matches!(
        prove(&plant, &proven, &ProofSettings::default()).unwrap(),
        ProofOutcome::Proven(_)
    ));
}
