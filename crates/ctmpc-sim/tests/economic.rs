//! Economic operation end to end: the `[cost]` table, the price forecast, the realised
//! cost, the economic band and its closed-loop bound (with negative controls), the band
//! sweep.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::Path;
use std::sync::OnceLock;

use ctmpc_metric::{Metric, RiemannianMetric};
use ctmpc_model::{Cstr, LotkaVolterra};
use ctmpc_sim::app::CommonOptions;
use ctmpc_sim::scenario::ControllerKind;
use ctmpc_sim::{obtain_metric, Prepared, Scenario, SimError, TheoryCheck};
use proptest::prelude::*;

fn dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios")
}

fn scenario(file: &str, steps: usize) -> Scenario {
    let mut s = Scenario::load(&dir().join(file)).unwrap();
    s.steps = steps;
    s
}

fn lv_metric() -> &'static Metric<2, 1> {
    static METRIC: OnceLock<Metric<2, 1>> = OnceLock::new();
    METRIC.get_or_init(|| {
        let s = scenario("lotka_volterra.toml", 1);
        obtain_metric(&s, &s.lotka_volterra().unwrap()).unwrap().0
    })
}

fn cstr_metric() -> &'static Metric<2, 1> {
    static METRIC: OnceLock<Metric<2, 1>> = OnceLock::new();
    METRIC.get_or_init(|| {
        let s = scenario("cstr_economic.toml", 1);
        obtain_metric(&s, &s.cstr().unwrap()).unwrap().0
    })
}

fn lv_band(steps: usize) -> Prepared<LotkaVolterra, 2, 1, 1> {
    let s = scenario("lotka_volterra_band.toml", steps);
    let plant = s.lotka_volterra().unwrap();
    Prepared::new(s, plant, Some(lv_metric().clone())).unwrap()
}

fn cstr_economic(steps: usize) -> Prepared<Cstr, 2, 1, 1> {
    let s = scenario("cstr_economic.toml", steps);
    let plant = s.cstr().unwrap();
    Prepared::new(s, plant, Some(cstr_metric().clone())).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4, ..ProptestConfig::default() })]

    /// The banded CCMPC obeys `d_k <= max((1-beta)^{k/2} d_0, rho)` over random noise
    /// seeds of the paper's disturbance, and uses no more input energy than the paper's
    /// CCMPC (the band only adds freedom).
    #[test]
    fn banded_ccmpc_obeys_the_band_over_random_seeds(seed in 0u64..10_000) {
        let p = lv_band(150);
        let banded = p.run(ControllerKind::CcmpcBand, Some(seed), None).unwrap();
        prop_assert!(banded.run.completed());
        let t = banded.theory.unwrap();
        prop_assert_eq!(t.band, 0.05);
        prop_assert_eq!(t.distance_violations, 0, "{}", t.report());
        prop_assert_eq!(t.euclidean_violations, 0, "{}", t.report());
        prop_assert!(t.distance_bound_ratio <= 1.0 + 1e-6);
        prop_assert!(banded.summary.max_contraction_residual <= 1e-6);
        let paper = p.run(ControllerKind::Ccmpc, Some(seed), None).unwrap();
        prop_assert_eq!(paper.theory.unwrap().band, 0.0);
        prop_assert!(banded.summary.cost < paper.summary.cost, "{} vs {}", banded.summary.cost, paper.summary.cost);
    }
}

/// Negative controls: a controller that ignores the band (the EMPC) is reported as
/// violating it, and the banded CCMPC's own run checked against a band half as wide is
/// reported as violating that one.
#[test]
fn band_violations_are_reported() {
    let p = lv_band(150);
    let empc = p.run(ControllerKind::Empc, None, None).unwrap();
    let t = empc.theory.unwrap();
    assert_eq!(t.band, 0.05);
    assert!(t.distance_violations > 10, "{}", t.report());
    assert!(t.distance_bound_ratio > 2.0);
    let banded = p.run(ControllerKind::CcmpcBand, None, None).unwrap();
    let m = lv_metric();
    let tight = TheoryCheck::with_band(
        &banded.run,
        m.beta,
        m.bounds(),
        None,
        TheoryCheck::DEFAULT_ABS_TOL,
        0.025,
    );
    assert!(tight.distance_violations > 10, "{}", tight.report());
    assert!(tight.distance_bound_ratio > 1.5);
}

/// The economic CSTR: the realised cost is the money sum_k price_k a (T_k - T_c,k)
/// recomputed from the record; the banded CCMPC cuts it by more than 10 % against
/// feedback + feedforward within its band (0 violations), the paper's CCMPC has no freedom
/// on the reference (equal cost), and the EMPC without the constraint leaves the band.
#[test]
fn economic_cstr_saves_money_within_the_band() {
    let p = cstr_economic(200);
    let ff = p.run(ControllerKind::FeedbackFf, None, None).unwrap();
    let cc = p.run(ControllerKind::Ccmpc, None, None).unwrap();
    let band = p.run(ControllerKind::CcmpcBand, None, None).unwrap();
    let empc = p.run(ControllerKind::Empc, None, None).unwrap();
    let a = 2.3148e-4;
    for r in [&ff, &cc, &band, &empc] {
        assert!(r.run.completed());
        let money: f64 = r
            .run
            .steps
            .iter()
            .map(|s| s.price * a * (s.state[1] - s.input[0]))
            .sum();
        assert!(
            (money - r.summary.cost).abs() < 1e-12,
            "{money} vs {}",
            r.summary.cost
        );
        assert!(r
            .run
            .steps
            .iter()
            .all(|s| s.price.is_finite() && s.price > 0.0));
    }
    // The actual price is the forecast's element 0: it is noisy, the signal is not.
    let s0 = &band.run.steps[10];
    let signal = 0.30 + 0.15 * (0.0628319f64 * 10.0).sin();
    assert!((s0.price - signal).abs() > 1e-6 && (s0.price - signal).abs() < 0.2);
    assert!((cc.summary.cost - ff.summary.cost).abs() < 1e-9 * ff.summary.cost);
    let saving = 1.0 - band.summary.cost / ff.summary.cost;
    assert!(saving > 0.10, "banded CCMPC saves {:.1} %", 100.0 * saving);
    let t = band.theory.unwrap();
    assert!(t.band > 0.0);
    assert_eq!(t.distance_violations, 0, "{}", t.report());
    assert_eq!(t.euclidean_violations, 0, "{}", t.report());
    let te = empc.theory.unwrap();
    assert!(te.distance_violations > 100, "{}", te.report());
    assert!(empc.summary.cost < band.summary.cost);
}

/// `[cost]` and the band are validated before any work, naming the key.
#[test]
fn cost_and_band_keys_are_validated() {
    let base = std::fs::read_to_string(dir().join("cstr_economic.toml")).unwrap();
    let bad = |from: &str, to: &str| {
        assert!(base.contains(from), "{from}");
        let text = base.replacen(from, to, 1);
        Scenario::parse(&text, "test", &dir()).err()
    };
    let key_of = |e: Option<SimError>| match e {
        Some(SimError::Invalid { key, .. }) => key,
        Some(SimError::Dimension { key, .. }) => key,
        other => panic!("expected a keyed error, got {other:?}"),
    };
    assert_eq!(
        key_of(bad("kind = \"economic\"", "kind = \"input_energy\"")),
        "cost.input_weights"
    );
    assert_eq!(
        key_of(bad("kind = \"economic\"", "kind = \"tracking\"")),
        "cost.price_input"
    );
    assert_eq!(
        key_of(bad(
            "band_fraction = 0.1",
            "band_fraction = 0.1\nband = 0.2"
        )),
        "controller.band_fraction"
    );
    assert_eq!(
        key_of(bad("band_fraction = 0.1", "band_fraction = 1.5")),
        "controller.band_fraction"
    );
    assert_eq!(key_of(bad("band_fraction = 0.1", "")), "controller.kind");
    assert_eq!(
        key_of(bad("band_fraction = 0.1", "band = -1.0")),
        "controller.band"
    );
    let price_table = "[cost.price]\nnoise_std = 0.03\nsignal = { kind = \"sine\", amplitude = 0.15, frequency = 0.0628319, offset = 0.30 }\n";
    assert!(base.contains(price_table));
    assert_eq!(key_of(bad(price_table, "")), "cost.price");
    // Dimensions are checked when the plant is known, before synthesis.
    let text = base.replace(
        "price_state = [0.0, 2.3148e-4]",
        "price_state = [2.3148e-4]",
    );
    let s = Scenario::parse(&text, "test", &dir()).unwrap();
    let e = Prepared::new(s.clone(), s.cstr().unwrap(), None).err();
    assert!(
        matches!(e, Some(SimError::Dimension { ref key, .. }) if key == "cost.price_state"),
        "{e:?}"
    );
    let text = base.replace("input_weights = [1e-7]", "input_weights = [-1.0]");
    let s = Scenario::parse(&text, "test", &dir()).unwrap();
    let e = Prepared::new(s.clone(), s.cstr().unwrap(), None).err();
    assert!(
        matches!(e, Some(SimError::Invalid { ref key, .. }) if key == "cost.input_weights"),
        "{e:?}"
    );
}

/// The band sweep: cost falls and the largest distance stays within max(d_0, rho) as
/// the band grows; its files are written.
#[test]
fn band_sweep_trades_cost_for_distance() {
    let out = std::env::temp_dir().join(format!("ctmpc_sweep_{}", std::process::id()));
    let mut s = scenario("lotka_volterra_band.toml", 100);
    s.output.dir = out.clone();
    s.output.png = false;
    let opts = CommonOptions {
        out: None,
        steps: None,
        metric: None,
        allow_unproven_metric: false,
        quiet: true,
        command: "test".into(),
        ..CommonOptions::default()
    };
    let (report, sweep) =
        ctmpc_sim::sweep::sweep_command(&s, &[0.0, 0.02, 0.05], 1, &opts).unwrap();
    assert_eq!(sweep.points.len(), 3, "{report}");
    let c: Vec<f64> = sweep.points.iter().map(|p| p.cost.mean).collect();
    assert!(c[0] > c[1] && c[1] > c[2], "{c:?}");
    let d0 = sweep.points[0].max_distance.mean;
    for p in &sweep.points {
        assert_eq!(p.band_violations, 0);
        assert!(p.max_distance.mean <= d0.max(p.band) * (1.0 + 1e-6));
    }
    assert!(out.join("lotka_volterra_band_band_sweep.csv").exists());
    assert!(out.join("lotka_volterra_band_band_sweep.svg").exists());
    assert!(ctmpc_sim::sweep::sweep_command(&s, &[], 1, &opts).is_err());
    assert!(ctmpc_sim::sweep::sweep_command(&s, &[f64::NAN], 1, &opts).is_err());
    let _ = std::fs::remove_dir_all(&out);
}
