//! Metric files are verified on load (issue 14, item 2): every mutated fixture below is
//! refused with a typed error naming the key, and the unmutated fixtures load.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::Path;

use ctmpc_metric::{BoundVerdict, Metric, MetricError, RiemannianMetric};
use serde_json::{json, Value};

fn data(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data")
            .join(name),
    )
    .unwrap()
}

fn qt_text() -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../ctmpc-mpc/tests/data/quadruple_tank_metric.json"),
    )
    .unwrap()
}

/// The LV fixture (proven, `W(x_2)` of degree 4) with `edit` applied to its JSON.
fn lv_with(edit: impl FnOnce(&mut Value)) -> String {
    let mut v: Value = serde_json::from_str(&data("lv_metric_proven.json")).unwrap();
    edit(&mut v);
    serde_json::to_string_pretty(&v).unwrap()
}

/// Both the file's and its proof record's bound (so that the record check does not hide
/// the bound check).
fn set_bound(v: &mut Value, key: &str, value: f64) {
    v[key] = json!(value);
    v["proof"][key] = json!(value);
}

fn claim_error(text: &str) -> (&'static str, f64, BoundVerdict) {
    match Metric::<2, 1>::from_json_unproven(text) {
        Err(MetricError::BoundClaim {
            key,
            claimed,
            verdict,
        }) => (key, claimed, verdict),
        other => panic!("expected a BoundClaim error, got {other:?}"),
    }
}

#[test]
fn shipped_metric_files_load_and_keep_their_bounds() {
    let m = Metric::<2, 1>::from_json(&data("lv_metric_proven.json")).unwrap();
    assert!(m.w_lo > 0.9 && m.w_hi < 160.0);
    let m = Metric::<2, 1>::from_json(&data("cstr_metric_proven.json")).unwrap();
    assert!(m.w_lo > 0.9);
    // A constant W (one point cell): the claim is the proven bound itself, accepted within
    // the rounding slack.
    let m = Metric::<4, 2>::from_json(&qt_text()).unwrap();
    assert!((m.w_lo - 1.0).abs() < 1e-9 && (m.w_hi - 1.0).abs() < 1e-9);
    // The sampled (violating) fixture has no proof; its bounds are true (rounded outwards to
    // w_lo = 0.9999, w_hi = 152.39: the sampled synthesis wrote 0.9999135735210183, which W
    // undercuts by 4e-9 at x2 = 0.478, and 152.38127614212098, which W exceeds by 1e-6 at
    // x2 = 1.80; both are refused): it loads unproven.
    let m = Metric::<2, 1>::from_json_unproven(&data("lv_metric_sampled_violating.json")).unwrap();
    assert!(m.check_proof_record().is_err());
    let sampled = data("lv_metric_sampled_violating.json").replacen(
        "\"w_lo\": 0.9999,",
        "\"w_lo\": 0.9999135735210183,",
        1,
    );
    match Metric::<2, 1>::from_json_unproven(&sampled) {
        Err(MetricError::BoundClaim {
            key: "w_lo",
            verdict: BoundVerdict::False { eigenvalue, .. },
            ..
        }) => assert!(eigenvalue < 0.9999135735210183 * (1.0 - 1e-9)),
        other => panic!("{other:?}"),
    }
    let sampled = data("lv_metric_sampled_violating.json").replacen(
        "\"w_hi\": 152.39,",
        "\"w_hi\": 152.38127614212098,",
        1,
    );
    match Metric::<2, 1>::from_json_unproven(&sampled) {
        Err(MetricError::BoundClaim {
            key: "w_hi",
            verdict: BoundVerdict::False { eigenvalue, .. },
            ..
        }) => assert!(eigenvalue > 152.38127614212098 * (1.0 + 1e-9)),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_vacuous_w_lo_is_refused() {
    // w_lo = 5e-324 makes m_hi = 1 / w_lo = inf: every bound check would pass.
    let text = lv_with(|v| set_bound(v, "w_lo", 5e-324));
    let (key, claimed, verdict) = claim_error(&text);
    assert_eq!((key, claimed), ("w_lo", 5e-324));
    assert!(
        matches!(verdict, BoundVerdict::Vacuous { .. }),
        "{verdict:?}"
    );
    let msg = Metric::<2, 1>::from_json(&text).unwrap_err().to_string();
    assert!(
        msg.contains("`w_lo`") && msg.contains("re-run `ctmpc synthesize`"),
        "{msg}"
    );
    // Half the proven bound is still accepted (loose by less than the factor 2).
    let text = lv_with(|v| set_bound(v, "w_lo", 0.6));
    Metric::<2, 1>::from_json(&text).unwrap();
}

#[test]
fn a_false_w_lo_is_refused_with_the_point() {
    let text = lv_with(|v| set_bound(v, "w_lo", 100.0));
    let (key, _, verdict) = claim_error(&text);
    assert_eq!(key, "w_lo");
    let BoundVerdict::False { point, eigenvalue } = verdict else {
        panic!("{verdict:?}")
    };
    assert_eq!(point.len(), 2);
    assert!(eigenvalue < 100.0, "{eigenvalue}");
    let msg = Metric::<2, 1>::from_json_unproven(&text)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("`w_lo` = 1e2 is false"), "{msg}");
}

#[test]
fn a_false_or_vacuous_w_hi_is_refused() {
    let (key, _, verdict) = claim_error(&lv_with(|v| set_bound(v, "w_hi", 10.0)));
    assert_eq!(key, "w_hi");
    assert!(matches!(verdict, BoundVerdict::False { eigenvalue, .. } if eigenvalue > 10.0));
    let (key, _, verdict) = claim_error(&lv_with(|v| set_bound(v, "w_hi", 1e308)));
    assert_eq!(key, "w_hi");
    assert!(
        matches!(verdict, BoundVerdict::Vacuous { .. }),
        "{verdict:?}"
    );
    // f64::MAX: the soundness shift overflows, the claim is true, and vacuous.
    let (key, _, verdict) = claim_error(&lv_with(|v| set_bound(v, "w_hi", f64::MAX)));
    assert_eq!(key, "w_hi");
    assert!(
        matches!(verdict, BoundVerdict::Vacuous { .. }),
        "{verdict:?}"
    );
}

/// `W(x) = 1 + 100 (x - x0)^2` on `[0, 1]` with its minimum 1 at `x0 = 1/30`, midway
/// between the first two points of the 16-point grid the loader samples: the grid sees
/// `lambda(W) >= 1.111`, so a sampled check accepts `w_lo = 1.1`. It is false.
fn dip_metric(w_lo: f64) -> String {
    let x0 = 1.0 / 30.0;
    let c = 100.0;
    json!({
        "version": 1,
        "w": {
            "basis": { "n_states": 1, "vars": [0], "degree": 2, "exponents": [[0], [1], [2]] },
            "coeffs": [[1.0 + c * x0 * x0], [-2.0 * c * x0], [c]]
        },
        "l": {
            "basis": { "n_states": 1, "vars": [], "degree": 0, "exponents": [[]] },
            "coeffs": [[0.0]]
        },
        "beta": 0.1,
        "domain": { "lo": [0.0], "hi": [1.0] },
        "w_lo": w_lo,
        "w_hi": 95.0,
        "alpha": null
    })
    .to_string()
}

#[test]
fn a_dip_between_sample_points_does_not_fool_the_check() {
    // Every grid point of the loader's sample is above the false claim ...
    let grid_min = (0..16)
        .map(|i| {
            let x = i as f64 / 15.0;
            1.0 + 100.0 * (x - 1.0 / 30.0).powi(2)
        })
        .fold(f64::INFINITY, f64::min);
    assert!(grid_min > 1.1, "{grid_min}");
    // ... and the interval search refutes it near x0.
    match Metric::<1, 1>::from_json_unproven(&dip_metric(1.1)) {
        Err(MetricError::BoundClaim {
            key: "w_lo",
            verdict: BoundVerdict::False { point, eigenvalue },
            ..
        }) => {
            assert!((point[0] - 1.0 / 30.0).abs() < 0.03, "{point:?}");
            assert!(eigenvalue < 1.1);
        }
        other => panic!("{other:?}"),
    }
    // The true bound loads, and feeds m_hi = 1 / w_lo.
    let m = Metric::<1, 1>::from_json_unproven(&dip_metric(0.999)).unwrap();
    assert_eq!(m.bounds().m_hi, 1.0 / 0.999);
}

#[test]
fn a_negative_alpha_is_refused() {
    for a in [-1.0, 0.0] {
        let text = lv_with(|v| v["alpha"] = json!(a));
        match Metric::<2, 1>::from_json_unproven(&text) {
            Err(MetricError::FileValue { key, reason }) => {
                assert_eq!(key, "alpha");
                assert!(reason.contains("finite and positive"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn a_swapped_domain_is_refused_with_the_key() {
    let text = lv_with(|v| {
        v["domain"]["lo"][1] = json!(2.0);
        v["domain"]["hi"][1] = json!(0.1);
    });
    for result in [
        Metric::<2, 1>::from_json_unproven(&text),
        Metric::<2, 1>::from_json(&text),
    ] {
        match result {
            Err(MetricError::FileValue { key, reason }) => {
                assert_eq!(key, "domain.lo[1]");
                assert!(reason.contains("swap"), "{reason}");
                assert!(!reason.contains("NaN"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn another_plants_dimensions_are_refused_with_the_key() {
    // The LV file (2 states, 1 input) for the quadruple tank (4 states, 2 inputs) ...
    let err = Metric::<4, 2>::from_json_unproven(&data("lv_metric_proven.json")).unwrap_err();
    assert!(
        matches!(&err, MetricError::FileValue { key, .. } if key == "w.basis.n_states"),
        "{err}"
    );
    assert!(err.to_string().contains("this plant has 4"), "{err}");
    // ... the quadruple tank's for LV, and the LV file for a 2-input plant.
    let err = Metric::<2, 1>::from_json(&qt_text()).unwrap_err();
    assert!(err.to_string().contains("a plant with 4 states"), "{err}");
    let err = Metric::<2, 2>::from_json(&data("lv_metric_proven.json")).unwrap_err();
    assert!(
        matches!(&err, MetricError::FileValue { key, .. } if key == "l.coeffs"),
        "{err}"
    );
}

#[test]
fn another_basis_is_refused() {
    // W over x1 instead of x2 (a consistent basis, so only the proof record can tell).
    let text = lv_with(|v| v["w"]["basis"]["vars"] = json!([0]));
    let err = Metric::<2, 1>::from_json(&text).unwrap_err();
    assert!(matches!(err, MetricError::Unproven { .. }), "{err}");
    // An inconsistent basis (exponents that do not match the degree), a state index
    // beyond the plant's, and an absurd degree are refused without work.
    for edit in [
        json!({ "degree": 3 }),
        json!({ "vars": [7] }),
        json!({ "degree": 4_294_967_295u32 }),
        json!({ "vars": [], "degree": 4_294_967_295u32 }),
    ] {
        let text = lv_with(|v| {
            for (k, x) in edit.as_object().unwrap() {
                v["w"]["basis"][k] = x.clone();
            }
        });
        let t0 = std::time::Instant::now();
        let err = Metric::<2, 1>::from_json_unproven(&text).unwrap_err();
        assert!(
            t0.elapsed().as_secs_f64() < 1.0,
            "{edit}: {:?}",
            t0.elapsed()
        );
        assert!(
            matches!(
                err,
                MetricError::InvalidSettings(_) | MetricError::DimensionMismatch { .. }
            ),
            "{edit}: {err}"
        );
    }
}

#[test]
fn unknown_keys_are_refused_at_every_level() {
    for edit in [
        &(|v: &mut Value| v["extra"] = json!(1)) as &dyn Fn(&mut Value),
        &|v: &mut Value| v["w"]["extra"] = json!(1),
        &|v: &mut Value| v["w"]["basis"]["extra"] = json!(1),
        &|v: &mut Value| v["proof"]["extra"] = json!(1),
    ] {
        let text = lv_with(edit);
        let err = Metric::<2, 1>::from_json_unproven(&text).unwrap_err();
        assert!(err.to_string().contains("unknown field `extra`"), "{err}");
    }
}
