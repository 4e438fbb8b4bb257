//! Geodesic solver against independent references: closed-form distances, the metric
//! bounds, the straight-line length by fine quadrature, finite differences, and the metric
//! axioms (symmetry, triangle inequality).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::*;
use ctmpc_geodesic::{GeodesicSettings, GeodesicSolver, GeodesicStatus, WarmStart};
use ctmpc_metric::{ConstantMetric, RiemannianMetric};
use ctmpc_model::BoxSet;
use nalgebra::{matrix, vector, Vector1, Vector2};
use proptest::prelude::*;

fn solver(d: usize) -> GeodesicSolver<2> {
    GeodesicSolver::new(GeodesicSettings::with_degree(d)).unwrap()
}

fn distance(
    s: &mut GeodesicSolver<2>,
    m: &impl RiemannianMetric<2>,
    a: Vector2<f64>,
    b: Vector2<f64>,
) -> f64 {
    let r = s.solve(m, &a, &b, WarmStart::Cold).unwrap();
    assert_eq!(r.status, GeodesicStatus::Converged, "{a:?} -> {b:?}: {r:?}");
    r.distance
}

fn lv_point() -> impl Strategy<Value = Vector2<f64>> {
    (0.1f64..2.0, 0.1f64..2.0).prop_map(|(a, b)| vector![a, b])
}

#[test]
fn constant_metric_gives_the_straight_line_in_one_iteration() {
    let domain = BoxSet::cube("X", -3.0, 3.0).unwrap();
    let w = matrix![2.0, 0.3; 0.3, 0.5];
    let metric = ConstantMetric::<2, 1>::new(w, matrix![0.0, 0.0], 0.5, domain).unwrap();
    let m = w.try_inverse().unwrap();
    for d in [2, 4, 7, 10] {
        let mut s = solver(d);
        let (a, b) = (vector![-1.0, 2.0], vector![2.5, -2.0]);
        let r = s.solve(&metric, &a, &b, WarmStart::Cold).unwrap();
        let dx = b - a;
        assert_eq!(r.status, GeodesicStatus::Converged);
        assert_eq!(r.iterations, 1);
        assert!((r.energy - dx.dot(&(m * dx))).abs() < 1e-12 * r.energy);
        for (j, p) in s.node_values().iter().enumerate() {
            let sj = s.interpolation_nodes()[j];
            assert!((p - (a + dx * sj)).norm() < 1e-14);
        }
        for v in s.path_derivative() {
            assert!((v - dx).norm() < 1e-11);
        }
        // First variations of E = dx^T M dx: 2 M dx and -2 M dx.
        assert!((r.de_dx - 2.0 * m * dx).norm() < 1e-10);
        assert!((r.de_dx_star + 2.0 * m * dx).norm() < 1e-10);
    }
}

#[test]
fn equal_endpoints_give_zero_distance() {
    let lv = lv_fixture();
    let mut s = solver(8);
    let x = vector![0.7, 1.3];
    let r = s.solve(&lv, &x, &x, WarmStart::Cold).unwrap();
    assert_eq!(r.status, GeodesicStatus::Converged);
    assert!(r.distance < 1e-12);
    assert!(r.de_dx.norm() < 1e-12);
}

#[test]
fn one_dimensional_closed_form_to_1e_8() {
    let mut s = GeodesicSolver::<1>::new(GeodesicSettings::with_degree(16)).unwrap();
    for (a, b) in [(-2.0, 2.0), (1.5, -0.5), (0.0, 0.3), (-1.9, -1.2)] {
        let r = s
            .solve(
                &ExpMetric,
                &Vector1::new(a),
                &Vector1::new(b),
                WarmStart::Cold,
            )
            .unwrap();
        let exact = exp_distance(a, b);
        assert!(
            (r.distance - exact).abs() < 1e-8,
            "{a} {b}: {} vs {exact}",
            r.distance
        );
    }
}

#[test]
fn hyperbolic_plane_far_pair_to_1e_8() {
    // Strong curvature: the geodesic is a semicircle rising to x2 = 2.2.
    let h = hyperbolic();
    let mut s = solver(16);
    let (a, b) = (vector![-1.0, 0.5], vector![1.5, 3.0]);
    let d = distance(&mut s, &h, a, b);
    assert!((d - hyperbolic_distance(&a, &b)).abs() < 1e-8);
    // The geodesic is the arc of the circle centred at (2, 0) through both points.
    let radius = (a - vector![2.0, 0.0]).norm();
    for t in [0.1, 0.3, 0.5, 0.7, 0.9] {
        let p = s.path_at(t);
        assert!(
            ((p - vector![2.0, 0.0]).norm() - radius).abs() < 1e-6,
            "{t}: {p:?}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 24,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20261213),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn closed_form_distances_to_1e_8(
        a in (-1.0f64..1.0, 0.5f64..2.0), b in (-1.0f64..1.0, 0.5f64..2.0),
        c in (-1.9f64..1.9, -1.9f64..1.9), e in (-1.9f64..1.9, -1.9f64..1.9),
    ) {
        let mut s = solver(16);
        let (a, b) = (vector![a.0, a.1], vector![b.0, b.1]);
        let dh = distance(&mut s, &hyperbolic(), a, b);
        prop_assert!((dh - hyperbolic_distance(&a, &b)).abs() < 1e-8, "hyperbolic {dh}");
        let (c, e) = (vector![c.0, c.1], vector![e.0, e.1]);
        let ds = distance(&mut s, &separable(), c, e);
        prop_assert!((ds - separable_distance(&c, &e)).abs() < 1e-8, "separable {ds}");
    }

    #[test]
    fn symmetric_and_within_metric_bounds(a in lv_point(), b in lv_point()) {
        let lv = lv_fixture();
        let mut s = solver(10);
        let dab = distance(&mut s, &lv, a, b);
        let dba = distance(&mut s, &lv, b, a);
        prop_assert!((dab - dba).abs() <= 1e-9 * (1.0 + dab), "{dab} vs {dba}");
        let bounds = lv.bounds();
        let e = (a - b).norm();
        prop_assert!(dab >= bounds.m_lo.sqrt() * e * (1.0 - 1e-9), "{dab} < lower {}", bounds.m_lo.sqrt() * e);
        prop_assert!(dab <= bounds.m_hi.sqrt() * e * (1.0 + 1e-9), "{dab} > upper {}", bounds.m_hi.sqrt() * e);
    }

    #[test]
    fn not_longer_than_the_straight_line(a in lv_point(), b in lv_point()) {
        let lv = lv_fixture();
        let mut s = solver(8);
        let d = distance(&mut s, &lv, a, b);
        // Independent reference: composite 5-point Gauss on 64 panels of the straight line.
        let line = length_of(&lv, |t| a + (b - a) * t, 64);
        prop_assert!(d <= line * (1.0 + 1e-9) + 1e-12, "{d} > straight line {line}");
    }

    #[test]
    fn triangle_inequality(a in lv_point(), b in lv_point(), c in lv_point()) {
        let lv = lv_fixture();
        let mut s = solver(12);
        let dac = distance(&mut s, &lv, a, c);
        let dab = distance(&mut s, &lv, a, b);
        let dbc = distance(&mut s, &lv, b, c);
        // Tolerance: the discretisation error of paths that run along the box boundary
        // (about 1e-3 relative at D = 12, see the accuracy study).
        prop_assert!(dac <= (dab + dbc) * (1.0 + 2e-3), "{dac} > {dab} + {dbc}");
    }

    #[test]
    fn first_variation_matches_finite_differences(a in lv_point(), b in lv_point()) {
        let lv = lv_fixture();
        let mut s = solver(8);
        let r = s.solve(&lv, &a, &b, WarmStart::Cold).unwrap();
        prop_assume!(r.status == GeodesicStatus::Converged);
        let h = 1e-6;
        // Differentiate the local branch: each perturbed solve is warm-started from the
        // base geodesic (far pairs have several local minima).
        let energy = |s: &mut GeodesicSolver<2>, xs: Vector2<f64>, x: Vector2<f64>| {
            s.solve(&lv, &a, &b, WarmStart::Previous).unwrap();
            let r = s.solve(&lv, &xs, &x, WarmStart::Previous).unwrap();
            assert_eq!(r.start, WarmStart::Previous);
            r.energy
        };
        let dom = lv.domain();
        for i in 0..2 {
            let e = Vector2::from_fn(|r, _| if r == i { h } else { 0.0 });
            // One-sided where the endpoint sits at the boundary.
            let (bp, bm) = (dom.project(&(b + e)), dom.project(&(b - e)));
            let fd_x = (energy(&mut s, a, bp) - energy(&mut s, a, bm)) / (bp[i] - bm[i]);
            let (ap, am) = (dom.project(&(a + e)), dom.project(&(a - e)));
            let fd_xs = (energy(&mut s, ap, b) - energy(&mut s, am, b)) / (ap[i] - am[i]);
            let scale = 1.0 + r.de_dx.norm() + r.de_dx_star.norm();
            prop_assert!((fd_x - r.de_dx[i]).abs() < 1e-5 * scale, "dE/dx_{i}: fd {fd_x} vs {}", r.de_dx[i]);
            prop_assert!((fd_xs - r.de_dx_star[i]).abs() < 1e-5 * scale, "dE/dx*_{i}: fd {fd_xs} vs {}", r.de_dx_star[i]);
        }
    }

    #[test]
    fn warm_start_agrees_with_cold(
        a in (0.5f64..1.5, 0.5f64..1.5), db in (-0.3f64..0.3, -0.3f64..0.3),
        da in (-0.05f64..0.05, -0.05f64..0.05),
    ) {
        // Tracking-like pairs. (Far pairs under the LV metric have several local minima
        // running along different parts of the box boundary; a warm start may then keep
        // a different one than the straight line reaches.)
        let lv = lv_fixture();
        let a = vector![a.0, a.1];
        let b = a + vector![db.0, db.1];
        let mut s = solver(8);
        s.solve(&lv, &a, &b, WarmStart::Cold).unwrap();
        let b2 = lv.domain().project(&(b + vector![da.0, da.1]));
        let warm = s.solve(&lv, &a, &b2, WarmStart::Previous).unwrap();
        prop_assert_eq!(warm.start, WarmStart::Previous);
        let cold = s.solve(&lv, &a, &b2, WarmStart::Cold).unwrap();
        prop_assert!(warm.iterations <= cold.iterations + 1);
        // Same local minimiser (paths along the boundary may have nearby competitors).
        prop_assert!((warm.distance - cold.distance).abs() < 1e-7 * (1.0 + cold.distance), "{} vs {}", warm.distance, cold.distance);
    }
}

#[test]
fn first_variation_is_2_m_gamma_s_at_the_ends() {
    // Interior geodesic: the discrete envelope gradient converges to 2 M(x) gamma_s(1).
    let lv = lv_fixture();
    let mut s = solver(16);
    let (xs, x) = (vector![0.8, 1.1], vector![1.2, 0.9]);
    let r = s.solve(&lv, &xs, &x, WarmStart::Cold).unwrap();
    let vs = s.path_derivative();
    let (v0, v1) = (vs[0], vs[vs.len() - 1]);
    let cont_x = 2.0 * lv.m(&x).unwrap() * v1;
    let cont_xs = -2.0 * lv.m(&xs).unwrap() * v0;
    assert!(
        (cont_x - r.de_dx).norm() < 1e-8 * r.de_dx.norm(),
        "{cont_x} vs {}",
        r.de_dx
    );
    assert!((cont_xs - r.de_dx_star).norm() < 1e-8 * r.de_dx.norm());
    // d d/dx = dE/dx / (2 d) is a unit covector in the metric: |dd/dx|_W = 1.
    let g = r.dd_dx();
    let wn = g.dot(&(lv.w(&x) * g)).sqrt();
    assert!((wn - 1.0).abs() < 1e-8, "{wn}");
}

#[test]
fn converges_in_degree_for_interior_pairs() {
    let lv = lv_fixture();
    let pairs = [
        (vector![0.9, 1.0], vector![1.1, 1.05]),
        (vector![0.7, 1.3], vector![1.2, 0.9]),
        (vector![1.3, 0.7], vector![1.0, 1.2]),
    ];
    for (a, b) in pairs {
        let r = solver(14).solve(&lv, &a, &b, WarmStart::Cold).unwrap();
        assert_eq!(r.active_bounds, 0, "{a:?} {b:?} is not an interior pair");
        let d10 = distance(&mut solver(10), &lv, a, b);
        let d12 = distance(&mut solver(12), &lv, a, b);
        let d14 = distance(&mut solver(14), &lv, a, b);
        assert!((d12 - d14).abs() < 1e-8, "{a:?} {b:?}: {d12} vs {d14}");
        assert!((d10 - d12).abs() < 1e-7, "{a:?} {b:?}: {d10} vs {d12}");
    }
}

#[test]
fn far_pair_stays_in_the_domain_and_converges_slowly() {
    // The far pair: the geodesic runs along the box boundary.
    let lv = lv_fixture();
    let (a, b) = (vector![0.5, 0.5], vector![1.8, 1.8]);
    let dom = lv.domain();
    let mut last = 0.0;
    for d in [8, 16, 32] {
        let mut s = solver(d);
        let r = s.solve(&lv, &a, &b, WarmStart::Cold).unwrap();
        println!("far pair D = {d}: {r:?}");
        assert_eq!(r.status, GeodesicStatus::Converged);
        assert!(r.active_bounds > 0);
        assert!(s.node_values().iter().all(|p| dom.contains(p)));
        assert!(r.domain_excursion < 0.05, "{}", r.domain_excursion);
        last = r.distance;
    }
    // Against the straight line (which stays in the box): strictly shorter.
    let line = length_of(&lv, |t| a + (b - a) * t, 64);
    assert!(last < line);
}

#[test]
fn iteration_cap_is_a_status_with_the_best_path() {
    let lv = lv_fixture();
    let settings = GeodesicSettings {
        max_iterations: 2,
        ..GeodesicSettings::with_degree(8)
    };
    let mut s = GeodesicSolver::<2>::new(settings).unwrap();
    let (a, b) = (vector![0.5, 0.5], vector![1.8, 1.8]);
    let r = s.solve(&lv, &a, &b, WarmStart::Cold).unwrap();
    assert_eq!(r.status, GeodesicStatus::MaxIterations);
    assert_eq!(r.iterations, 2);
    // Energy of the straight line at constant parameter speed (the cold start), by an
    // independent fine quadrature: the capped solve must have decreased it.
    let line_energy = energy_of(&lv, |t| a + (b - a) * t, 64);
    assert!(r.energy < line_energy, "{} vs {line_energy}", r.energy);
    assert!(r.gradient_norm > 0.0);
}

#[test]
fn over_integration_and_high_degree_work() {
    let h = hyperbolic();
    let (a, b) = (vector![-1.0, 0.5], vector![1.5, 3.0]);
    let exact = hyperbolic_distance(&a, &b);
    let over = GeodesicSettings {
        nodes: 25,
        ..GeodesicSettings::with_degree(12)
    };
    let r = GeodesicSolver::<2>::new(over)
        .unwrap()
        .solve(&h, &a, &b, WarmStart::Cold)
        .unwrap();
    assert_eq!(r.status, GeodesicStatus::Converged);
    assert!((r.distance - exact).abs() < 1e-9, "{}", r.distance - exact);
    assert_eq!(r.domain_excursion, 0.0);
    let high = GeodesicSolver::<2>::new(GeodesicSettings::with_degree(64))
        .unwrap()
        .solve(&h, &a, &b, WarmStart::Cold)
        .unwrap();
    assert_eq!(high.status, GeodesicStatus::Converged);
    assert!((high.distance - exact).abs() < 1e-12);
}

#[test]
fn feedback_integral_matches_fine_quadrature_along_the_path() {
    // eq. pre ctl int: u - u* = int_0^1 K(gamma) gamma_s ds, recomputed independently by
    // composite 5-point Gauss on 200 panels along the solver's interpolated path.
    use ctmpc_geodesic::ContractingFeedback;
    use ctmpc_metric::ContractionMetric;
    let lv = lv_fixture();
    let mut fb = ContractingFeedback::<2, 1>::new(GeodesicSettings::with_degree(14)).unwrap();
    for (x, xs) in [
        (vector![1.3, 0.8], vector![1.0, 1.0]),
        (vector![0.6, 1.5], vector![0.9, 1.1]),
    ] {
        let (u, _) = fb.control(&lv, &xs, &x, &Vector1::new(0.25), None).unwrap();
        let path = |t: f64| fb.solver().path_at(t);
        let gl_x = [
            -0.906_179_845_938_664,
            -0.538_469_310_105_683,
            0.0,
            0.538_469_310_105_683,
            0.906_179_845_938_664,
        ];
        let gl_w = [
            0.236_926_885_056_189,
            0.478_628_670_499_366,
            0.568_888_888_888_889,
            0.478_628_670_499_366,
            0.236_926_885_056_189,
        ];
        let panels = 200;
        let h = 1.0 / panels as f64;
        let mut integral = 0.0;
        for p in 0..panels {
            for (gx, gw) in gl_x.iter().zip(gl_w) {
                let t = h * (p as f64 + 0.5 * (gx + 1.0));
                let e = 1e-6;
                let v = (path((t + e).min(1.0)) - path((t - e).max(0.0)))
                    / ((t + e).min(1.0) - (t - e).max(0.0));
                integral += 0.5 * h * gw * (lv.gain(&path(t)).unwrap() * v)[0];
            }
        }
        assert!(
            (u[0] - 0.25 - integral).abs() < 1e-7,
            "{} vs {integral}",
            u[0] - 0.25
        );
    }
}

/// `int_0^1 e^T M(x* + s e) e ds` for the straight line, `e = x - x*` (exact derivative,
/// [`gauss_legendre`] on 20 panels): an independent reference for nearby endpoints, where
/// the geodesic energy is below it by a relative `O(|e|^2)`.
fn straight_line_energy(
    m: &impl RiemannianMetric<2>,
    x_star: Vector2<f64>,
    e: Vector2<f64>,
) -> f64 {
    gauss_legendre(20, |s| e.dot(&(m.m(&(x_star + e * s)).unwrap() * e)))
}

/// Nearby endpoints keep their relative accuracy: distance and first variation at
/// `|x - x*|` from `1e-3` down to `1e-11`, cold and warm-started from a strongly bent far
/// geodesic (whose bend the warm start carries over and Newton must remove), against the
/// straight-line energy and `2 M(x) (x - x*)`. With an absolute gradient tolerance the
/// warm solve stops with a leftover bend of ~1e-9 and the distance is wrong by O(1) at
/// `1e-9`.
#[test]
fn nearby_endpoints_keep_relative_accuracy() {
    let lv = lv_fixture();
    let mut s = solver(10);
    let x_star = vector![1.05, 1.2];
    let h = vector![0.6, -0.8];
    for &eps in &[1e-3, 1e-5, 1e-7, 1e-9, 1e-11] {
        let x = x_star + h * eps;
        let e = x - x_star;
        let e_ref = straight_line_energy(&lv, x_star, e);
        let g_ref = lv.m(&x).unwrap() * e * 2.0;
        for warm in [false, true] {
            let start = if warm {
                // A far, bending geodesic first: the warm start inherits its shape.
                s.solve(&lv, &vector![0.5, 0.5], &vector![1.6, 1.4], WarmStart::Cold)
                    .unwrap();
                WarmStart::Previous
            } else {
                WarmStart::Cold
            };
            let r = s.solve(&lv, &x_star, &x, start).unwrap();
            assert_eq!(
                r.status,
                GeodesicStatus::Converged,
                "eps {eps}, warm {warm}: {r:?}"
            );
            assert_eq!(r.start, start, "eps {eps}");
            // Geodesic below the straight line by a relative O(eps^2), never above it.
            let rel_e = (r.energy - e_ref) / e_ref;
            assert!(
                rel_e <= 1e-12 && rel_e > -(1e-9 + 10.0 * eps * eps),
                "eps {eps}, warm {warm}: E {} vs straight line {e_ref} ({rel_e:e})",
                r.energy
            );
            let rel_g = (r.de_dx - g_ref).norm() / g_ref.norm();
            assert!(
                rel_g < 1e-7 + 100.0 * eps,
                "eps {eps}, warm {warm}: dE/dx {:?} vs {g_ref:?} ({rel_g:e})",
                r.de_dx
            );
            // dE/dx* = -dE/dx to first order for nearby endpoints.
            let rel_sym = (r.de_dx_star + r.de_dx).norm() / g_ref.norm();
            assert!(rel_sym < 1e-7 + 100.0 * eps, "eps {eps}: {rel_sym:e}");
        }
    }
    // x = x*: zero path, zero energy, one iteration, warm or cold.
    for start in [WarmStart::Cold, WarmStart::Previous] {
        let r = s.solve(&lv, &x_star, &x_star, start).unwrap();
        assert_eq!((r.energy, r.iterations), (0.0, 1), "{r:?}");
        assert_eq!(r.de_dx, Vector2::zeros());
    }
}

/// The polynomial metric's batched derivative forms (`dw_apply`, `d2w_quadratic`, one
/// pass over the basis) equal the trait defaults built from `dw` and `d2w` (the wrapper
/// `NanGain` implements only those), and a solve gives the same geodesic either way.
#[test]
fn batched_metric_derivatives_match_the_defaults() {
    let lv = lv_fixture();
    let plain = NanGain(&lv);
    for (a, b) in [(0.3, 0.4), (1.0, 1.2), (1.7, 0.25), (0.9, 1.85)] {
        let x = vector![a, b];
        let y = vector![0.7 - b, a - 0.2];
        let (q1, q0) = (lv.dw_apply(&x, &y), plain.dw_apply(&x, &y));
        assert!(
            (q1 - q0).amax() <= 1e-12 * (1.0 + q0.amax()),
            "{q1} vs {q0}"
        );
        let (h1, h0) = (lv.d2w_quadratic(&x, &y), plain.d2w_quadratic(&x, &y));
        assert!(
            (h1 - h0).amax() <= 1e-12 * (1.0 + h0.amax()),
            "{h1} vs {h0}"
        );
    }
    let (xs, x) = (vector![0.5, 0.5], vector![1.6, 1.4]);
    let r1 = solver(10).solve(&lv, &xs, &x, WarmStart::Cold).unwrap();
    let r0 = solver(10).solve(&plain, &xs, &x, WarmStart::Cold).unwrap();
    assert_eq!(r1.iterations, r0.iterations);
    assert!((r1.energy - r0.energy).abs() <= 1e-13 * r0.energy);
    assert!((r1.de_dx - r0.de_dx).amax() <= 1e-9 * r0.de_dx.amax());
}

/// Small endpoint moves, as between SQP iterates: a warm solve that starts close reuses the
/// previous solve's Hessian factor (no factorisation of its own), and every result agrees
/// with a fresh cold solve (energy to 1e-12 relative, first variation to 1e-7).
#[test]
fn close_warm_starts_reuse_the_factor_and_agree_with_cold_solves() {
    let lv = lv_fixture();
    let mut warm = solver(10);
    let mut cold = solver(10);
    let x_star = vector![1.0, 1.1];
    let mut x = vector![1.3, 0.85];
    warm.solve(&lv, &x_star, &x, WarmStart::Cold).unwrap();
    let mut reused = 0;
    for k in 0..40 {
        x += vector![2e-5 * (k as f64).cos(), -1.5e-5];
        let w = warm.solve(&lv, &x_star, &x, WarmStart::Previous).unwrap();
        let c = cold.solve(&lv, &x_star, &x, WarmStart::Cold).unwrap();
        assert_eq!(w.status, GeodesicStatus::Converged, "{k}: {w:?}");
        assert!(w.factorizations < w.iterations, "{k}: {w:?}");
        if w.factorizations == 0 {
            reused += 1;
        }
        assert!(
            (w.energy - c.energy).abs() <= 1e-12 * c.energy,
            "{k}: {} vs {}",
            w.energy,
            c.energy
        );
        assert!((w.de_dx - c.de_dx).norm() <= 1e-7 * c.de_dx.norm(), "{k}");
    }
    // Cold solves of the same pairs factor at least once each.
    assert!(
        cold.solve(&lv, &x_star, &x, WarmStart::Cold)
            .unwrap()
            .factorizations
            >= 1
    );
    assert!(
        reused >= 30,
        "only {reused} of 40 close warm solves reused the factor"
    );
    // After reset() the next warm request starts cold and factors again.
    warm.reset();
    let r = warm.solve(&lv, &x_star, &x, WarmStart::Previous).unwrap();
    assert_eq!(r.start, WarmStart::Cold);
    assert!(r.factorizations >= 1);
}
