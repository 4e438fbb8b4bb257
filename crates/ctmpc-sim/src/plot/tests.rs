use super::comparison::*;
use super::decimate::*;
use super::run::*;
use super::style::*;
use crate::run::{Outcome, Run, StepRecord};
use ctmpc_model::ForecastModel;
use ctmpc_mpc::{Applied, Status};
use nalgebra::SVector;
use plotters::prelude::*;

/// A completed run with one record per step index of `ks` (a slow oscillation around
/// a constant reference, distances that decay).
pub(crate) fn run_at(ks: impl IntoIterator<Item = usize>) -> Run<2, 1, 1> {
    let record = |k: usize| {
        let s = (0.05 * k as f64).sin();
        StepRecord {
            k,
            state: SVector::from([1.0 + 0.1 * s, 1.0 - 0.1 * s]),
            reference: SVector::from([1.0, 1.0]),
            input: SVector::from([0.5 * s]),
            reference_input: SVector::zeros(),
            disturbance: SVector::from([0.1 * s]),
            deterministic: SVector::from([0.1 * s]),
            price: f64::NAN,
            predicted: SVector::from([0.1 * s]),
            distance: 0.1 * (-0.01 * k as f64).exp() + 1e-6,
            error_norm: 0.1 * s.abs() + 1e-6,
            state_in_box: true,
            input_in_box: true,
            status: Status::Solved,
            applied: Applied::Optimal,
            fallback: k.is_multiple_of(97),
            iterations: 3,
            kkt_residual: 1e-9,
            contraction_residual: -1e-3,
            step_time: 1e-4,
            faults: ctmpc_mpc::Faults::NONE,
            note: None,
        }
    };
    let steps: Vec<_> = ks.into_iter().map(record).collect();
    Run {
        scenario: "test".into(),
        controller: "ccmpc".into(),
        plant: "plant".into(),
        distance_measure: "riemannian".into(),
        forecast_model: ForecastModel::Deterministic,
        horizon: 1,
        input_lo: SVector::from([-1.0]),
        input_hi: SVector::from([1.0]),
        state_labels: vec!["x1".into(), "x2".into()],
        measured: Vec::new(),
        forecasts: steps.iter().map(|r| r.disturbance).collect(),
        final_state: SVector::from([1.0, 1.0]),
        final_state_in_box: true,
        final_reference: SVector::from([1.0, 1.0]),
        final_distance: 1e-6,
        outcome: Outcome::Completed,
        steps,
    }
}

/// Every plot of `run` (the four, the overview and the comparison with itself) as SVG
/// text.
pub(crate) fn svgs(run: &Run<2, 1, 1>) -> Vec<String> {
    register_fonts();
    let mut out = Vec::new();
    for which in [
        Which::States,
        Which::Input,
        Which::Disturbance,
        Which::Distance,
        Which::Overview,
    ] {
        let mut text = String::new();
        draw_on(
            SVGBackend::with_string(&mut text, (900, 420)).into_drawing_area(),
            which,
            run,
            Some(0.1),
        )
        .unwrap();
        out.push(text);
    }
    let mut text = String::new();
    comparison_on(
        SVGBackend::with_string(&mut text, (900, 840)).into_drawing_area(),
        &[run, run],
    )
    .unwrap();
    out.push(text);
    out
}

/// The number of points of each polyline in an SVG.
pub(crate) fn polyline_lengths(svg: &str) -> Vec<usize> {
    svg.split("<polyline")
        .skip(1)
        .filter_map(|p| p.split("points=\"").nth(1))
        .filter_map(|p| p.split('"').next())
        .map(|p| p.split_whitespace().count())
        .collect()
}

/// A noisy series of `n` points (`y` in `[-1, 1]`) at `x = 0, 1, ...`.
pub(crate) fn noise(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| (i as f64, ((i * 7919) % 1000) as f64 / 500.0 - 1.0))
        .collect()
}

#[test]
pub(crate) fn short_series_pass_unchanged() {
    let mut series = noise(2 * PLOT_BUCKETS);
    series[10].1 = f64::NAN;
    series[11].1 = f64::NAN;
    series[20].1 = series[21].1;
    let out = decimate(series.iter().copied(), series.len(), PLOT_BUCKETS);
    assert_eq!(out.len(), series.len());
    for (a, b) in out.iter().zip(&series) {
        assert_eq!(a.0, b.0);
        assert!(a.1 == b.1 || (a.1.is_nan() && b.1.is_nan()));
    }
    assert!(decimate(std::iter::empty(), 0, PLOT_BUCKETS).is_empty());
    assert_eq!(decimate([(0.0, 1.0)], 1, PLOT_BUCKETS), vec![(0.0, 1.0)]);
}

#[test]
pub(crate) fn spikes_survive_decimation_and_the_output_is_bounded_and_ordered() {
    let mut series = noise(100_000);
    series[54_321].1 = 100.0;
    series[77_777].1 = -50.0;
    let out = decimate(series.iter().copied(), series.len(), PLOT_BUCKETS);
    assert!(out.len() <= 2 * PLOT_BUCKETS, "{} points", out.len());
    assert!(out.len() > PLOT_BUCKETS, "{} points", out.len());
    assert!(out.contains(&(54_321.0, 100.0)));
    assert!(out.contains(&(77_777.0, -50.0)));
    assert!(out.windows(2).all(|w| w[0].0 < w[1].0), "x order");
    // Every point is one of the series, and each stretch of 50 keeps its extremes.
    assert!(out.iter().all(|p| series[p.0 as usize] == *p));
    for bucket in series.chunks(50) {
        let lo = bucket.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        let hi = bucket.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        let (x0, x1) = (bucket[0].0, bucket[bucket.len() - 1].0);
        let kept: Vec<f64> = out
            .iter()
            .filter(|p| (x0..=x1).contains(&p.0))
            .map(|p| p.1)
            .collect();
        assert!(kept.contains(&lo) && kept.contains(&hi), "bucket at {x0}");
    }
    // A `len` that is too small (or too large) still gives a bounded output.
    let out = decimate(series.iter().copied(), 5_000, PLOT_BUCKETS);
    assert!(out.len() <= 2 * PLOT_BUCKETS, "{} points", out.len());
    let out = decimate(series.iter().copied(), 10, PLOT_BUCKETS);
    assert!(out.len() <= 2 * PLOT_BUCKETS, "{} points", out.len());
    assert!(out.contains(&(54_321.0, 100.0)));
    let out = decimate(series.iter().copied().take(3_000), 100_000, PLOT_BUCKETS);
    assert!(out.len() <= 3_000 && out.contains(&(0.0, series[0].1)));
}

#[test]
pub(crate) fn flat_stretches_keep_both_ends_and_nan_stays_in_place() {
    // Constant: each bucket keeps its first and its last point.
    let flat: Vec<(f64, f64)> = (0..100_000).map(|i| (i as f64, 0.5)).collect();
    let out = decimate(flat.iter().copied(), flat.len(), PLOT_BUCKETS);
    assert_eq!(out.len(), 2 * PLOT_BUCKETS);
    assert_eq!(out.first(), Some(&(0.0, 0.5)));
    assert_eq!(out.last(), Some(&(99_999.0, 0.5)));
    // NaN is never an extreme; a bucket's first NaN is kept in order.
    let mut series = noise(100_000);
    for p in series.iter_mut().skip(40_000).take(3) {
        p.1 = f64::NAN;
    }
    series[40_010].1 = 10.0;
    let out = decimate(series.iter().copied(), series.len(), PLOT_BUCKETS);
    let nan: Vec<f64> = out.iter().filter(|p| p.1.is_nan()).map(|p| p.0).collect();
    assert_eq!(nan, vec![40_000.0]);
    assert!(out.contains(&(40_010.0, 10.0)));
    assert!(out.windows(2).all(|w| w[0].0 < w[1].0), "x order");
    // All NaN: one point per bucket, the bound holds.
    let out = decimate(
        (0..100_000).map(|i| (i as f64, f64::NAN)),
        100_000,
        PLOT_BUCKETS,
    );
    assert_eq!(out.len(), PLOT_BUCKETS);
}

#[test]
pub(crate) fn plots_of_long_runs_hold_a_bounded_number_of_points() {
    // 300 steps: drawn exactly (301 points with the final state).
    let short = svgs(&run_at(0..300));
    assert!(polyline_lengths(&short[0]).contains(&301));
    let long = run_at(0..100_000);
    for (i, svg) in svgs(&long).iter().enumerate() {
        let most = polyline_lengths(svg).into_iter().max().unwrap_or(0);
        assert!(
            (PLOT_BUCKETS..=2 * PLOT_BUCKETS).contains(&most),
            "plot {i}: {most} points"
        );
        assert!(svg.len() < 2_000_000, "plot {i}: {} bytes", svg.len());
    }
}

#[test]
pub(crate) fn the_time_axis_comes_from_the_step_indices() {
    // Steps 5000..5300: positions 0..300 in `run.steps`.
    let run = run_at(5000..5300);
    assert_eq!(time_span(&run), (5000.0, 5300.0));
    assert_eq!(time_span(&run_at(0..0)), (0.0, 0.0));
    for (i, svg) in svgs(&run).iter().enumerate() {
        // A tick label at k = 5000 and none at k = 0 or 100 (positions).
        let labels: Vec<&str> = svg.lines().map(str::trim).collect();
        assert!(labels.contains(&"5000"), "plot {i}: no tick at k = 5000");
        assert!(!labels.contains(&"100"), "plot {i}: ticks at positions");
    }
}

#[test]
pub(crate) fn axis_ranges_ignore_unbounded_box_sides() {
    // An input box of +-1e308 (an "unbounded" input) and data in [-0.3, 0.4].
    let sides = [-1e308, 1e308, f64::INFINITY];
    let (lo, hi) = range_with_headroom([-0.3, 0.4].into_iter().chain(box_sides(sides.iter())), 0.2);
    assert!(lo.is_finite() && hi.is_finite() && hi > lo);
    assert!(lo > -1.0 && hi < 1.0, "[{lo}, {hi}]");
    // Nothing finite: the default axis.
    assert_eq!(
        range_with_headroom(box_sides([1e308].iter()).chain([f64::NAN]), 0.2),
        (-1.0, 1.0)
    );
    // Data are never left out: a diverging run's states set the axis.
    let (_, hi) = range_with_headroom([0.5, 1e300].into_iter(), 0.2);
    assert!(hi >= 1e300);
}

#[test]
pub(crate) fn huge_input_bounds_are_drawn_without_overflow() {
    // `u_max = 1e308` reached plotters' pixel arithmetic through the dashed bound lines
    // and overflowed (a panic with overflow checks); every finite bound must plot.
    for side in [1e12, 1e13, 1e300, 1e308, f64::MAX] {
        let mut run = run_at(0..50);
        run.input_lo = SVector::from([-side]);
        run.input_hi = SVector::from([side]);
        let texts = svgs(&run);
        assert!(texts.iter().all(|t| t.contains("<svg")), "side {side}");
    }
}
