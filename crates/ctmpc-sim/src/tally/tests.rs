use super::summary::{quantile, quantile_of_sorted, FaultCounts, Summary};
use super::theory::TheoryCheck;
use super::times::StepTimes;
use crate::run::{Outcome, Run, StepRecord};
use ctmpc_metric::MetricBounds;
use ctmpc_model::ForecastModel;
use ctmpc_mpc::{Applied, Fault, Faults, Status};
use nalgebra::SVector;
use proptest::prelude::*;

/// The chains of steps the bounds apply to: `(j, end)` for each maximal run of steps
/// `j, ..., end - 1` without a theory-breaking fault (`valid`), so that the values at
/// `j + 1, ..., end` (of `len` values) follow from the value at `j` by the theory. A
/// faulty step ends a chain; the next chain starts at the next valid step.
pub(crate) fn chains(valid: &[bool], len: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut j = 0;
    while j < valid.len() && j < len {
        if !valid[j] {
            j += 1;
            continue;
        }
        let mut end = j;
        while end < valid.len() && valid[end] && end + 1 < len {
            end += 1;
        }
        if end > j {
            out.push((j, end));
        }
        j = end.max(j) + 1;
    }
    out
}

// The batch check the online `TheoryBuilder` replaced, kept as its oracle.
/// Check a run against the bounds with the economic band `rho = band`
/// (docs/theory.md, "The economic band"): `d_k <= max((1-beta)^{k/2} d_0, rho)`, and its
/// Euclidean consequence with `rho / sqrt(m_lo)`; `band = 0` is [`TheoryCheck::with_tolerance`].
pub(crate) fn batch_theory<const N: usize, const M: usize, const P: usize>(
    run: &Run<N, M, P>,
    beta: f64,
    bounds: MetricBounds,
    alpha: Option<f64>,
    abs_tol: f64,
    band: f64,
) -> TheoryCheck {
    let band = band.max(0.0);
    let e_band = band / bounds.m_lo.sqrt();
    let overshoot = (bounds.m_hi / bounds.m_lo).sqrt();
    let rate = (1.0 - beta).max(0.0).sqrt();
    let e0 = run.steps.first().map_or(f64::NAN, |r| r.error_norm);
    // `|x_k - x*_k|` and `d_k` for k = 0..=T (T - 1 for a run that stopped), read
    // from the record (no copies of length T).
    let len = run.steps.len() + usize::from(run.completed());
    let error = |k: usize| {
        run.steps
            .get(k)
            .map_or((run.final_state - run.final_reference).norm(), |r| {
                r.error_norm
            })
    };
    let distance = |k: usize| run.steps.get(k).map_or(run.final_distance, |r| r.distance);
    let valid: Vec<bool> = run
        .steps
        .iter()
        .map(|r| !r.faults.breaks_theory())
        .collect();
    let chains = chains(&valid, len);
    // Bound checks along each chain: `value(m) <= max(rate^(m - j) scale value(j),
    // floor)` for m in j + 1 ..= end; a chain with a zero start and no band (an
    // exact start: the bound is 0) or a NaN start is not checked.
    let check = |value: &dyn Fn(usize) -> f64, scale: f64, floor: f64, rel: f64| {
        let (mut ratio, mut violations) = (f64::NAN, 0);
        for &(j, end) in &chains {
            let base = value(j);
            if base.is_nan() || !(base > 0.0 || band > 0.0) {
                continue;
            }
            for m in j + 1..=end {
                let v = value(m);
                let bound = (rate.powi((m - j) as i32) * scale * base).max(floor);
                if bound > 0.0 && v > abs_tol {
                    // f64::max ignores the initial NaN.
                    ratio = f64::max(ratio, v / bound);
                }
                if v > bound * (1.0 + rel) + abs_tol {
                    violations += 1;
                }
            }
        }
        (ratio, violations)
    };
    let (e_ratio, e_viol) = check(&error, overshoot, e_band, 1e-9);
    let d0 = if len > 0 { distance(0) } else { f64::NAN };
    let (d_ratio, d_viol) = check(&distance, 1.0, band, 1e-6);
    let checked_steps: usize = chains.iter().map(|(j, end)| end - j).sum();
    let in_chain = |k: usize| valid.get(k).copied().unwrap_or(false);
    let fe: f64 = run
        .steps
        .iter()
        .enumerate()
        .filter(|(k, _)| in_chain(*k))
        .map(|(_, r)| (r.disturbance - r.predicted).norm())
        .sum::<f64>()
        + 0.0;
    let tracking: f64 = run
        .steps
        .iter()
        .enumerate()
        .filter(|(k, _)| in_chain(*k))
        .map(|(_, r)| r.error_norm)
        .sum::<f64>()
        + 0.0;
    TheoryCheck {
        beta,
        overshoot,
        euclidean_bound_ratio: e_ratio,
        euclidean_violations: e_viol,
        distance_bound_ratio: d_ratio,
        distance_violations: d_viol,
        abs_tol,
        forecast_error_sum: fe,
        l2_ratio: if fe > 0.0 { tracking / fe } else { f64::NAN },
        alpha,
        checked_steps,
        skipped_steps: valid.iter().filter(|v| !**v).count(),
        chains: chains.len(),
        e0,
        d0,
        band,
        unmatched_channel: None,
    }
}

/// The batch summary the online `SummaryBuilder` replaced, kept as its oracle.
pub(crate) fn batch_summary<const N: usize, const M: usize, const P: usize>(
    run: &Run<N, M, P>,
) -> Summary {
    let s = &run.steps;
    let mut times: Vec<f64> = s
        .iter()
        .map(|r| r.step_time)
        .filter(|t| !t.is_nan())
        .collect();
    times.sort_by(f64::total_cmp);
    let final_error = if run.completed() {
        (run.final_state - run.final_reference).norm()
    } else {
        s.last().map_or(f64::NAN, |r| r.error_norm)
    };
    Summary {
        steps: s.len(),
        completed: run.completed(),
        tracking: s.iter().map(|r| r.error_norm).sum::<f64>() + 0.0,
        input_energy: s.iter().map(|r| r.input.norm_squared()).sum::<f64>() + 0.0,
        input_deviation: s
            .iter()
            .map(|r| (r.input - r.reference_input).norm_squared())
            .sum::<f64>()
            + 0.0,
        cost: f64::NAN,
        max_abs_input: s.iter().map(|r| r.input.amax()).fold(0.0, f64::max),
        fallback_share: if s.is_empty() {
            0.0
        } else {
            s.iter().filter(|r| r.fallback).count() as f64 / s.len() as f64
        },
        median_step_time: quantile_of_sorted(&times, 0.5),
        p95_step_time: quantile_of_sorted(&times, 0.95),
        final_error,
        inputs_in_box: s.iter().all(|r| r.input_in_box),
        states_in_box: s.iter().all(|r| r.state_in_box) && run.final_state_in_box,
        max_contraction_residual: s
            .iter()
            .map(|r| r.contraction_residual)
            .fold(f64::NAN, f64::max),
        degraded_steps: s.iter().filter(|r| !r.faults.is_empty()).count(),
        deadline_hits: s
            .iter()
            .filter(|r| r.status == ctmpc_mpc::Status::TimeBudget)
            .count(),
        nonfinite_values: s
            .iter()
            .map(|r| {
                r.input
                    .iter()
                    .chain(r.state.iter())
                    .filter(|v| !v.is_finite())
                    .count()
            })
            .sum::<usize>()
            + run.final_state.iter().filter(|v| !v.is_finite()).count(),
        inputs_outside_box: s.iter().filter(|r| !r.input_in_box).count(),
        faults: s.iter().fold(FaultCounts::default(), |mut c, r| {
            c.add(r.faults);
            c
        }),
    }
}

/// A step of a synthetic run: `(error, distance, fault)` with a fault code 0 (none),
/// 1 (noise: keeps the theory) or 2 (domain: breaks it), plus a step time and flags.
pub(crate) fn record(
    k: usize,
    e: f64,
    d: f64,
    fault: u8,
    time: f64,
    flags: u8,
) -> StepRecord<2, 1, 1> {
    let faults = match fault {
        1 => Faults::NONE.with(Fault::Noise),
        2 => Faults::NONE.with(Fault::Domain),
        _ => Faults::NONE,
    };
    StepRecord {
        k,
        state: SVector::from([1.0 + e, if flags & 8 != 0 { f64::NAN } else { 1.0 }]),
        reference: SVector::from([1.0, 1.0]),
        input: SVector::from([0.3 * e - 0.1 * d]),
        reference_input: SVector::from([0.05]),
        disturbance: SVector::from([0.01 * k as f64 % 0.3]),
        deterministic: SVector::zeros(),
        price: f64::NAN,
        predicted: SVector::from([0.02 * e]),
        distance: d,
        error_norm: e,
        state_in_box: flags & 1 == 0,
        input_in_box: flags & 2 == 0,
        status: if flags & 32 != 0 {
            Status::TimeBudget
        } else {
            Status::Solved
        },
        applied: Applied::Optimal,
        fallback: flags & 4 != 0,
        faults,
        iterations: 2,
        kkt_residual: 1e-9,
        contraction_residual: if flags & 16 != 0 { f64::NAN } else { -e },
        step_time: time,
        note: None,
    }
}

pub(crate) fn synthetic(
    steps: &[(f64, f64, u8, f64, u8)],
    completed: bool,
    final_e: f64,
    final_d: f64,
) -> Run<2, 1, 1> {
    let steps: Vec<_> = steps
        .iter()
        .enumerate()
        .map(|(k, &(e, d, f, t, flags))| record(k, e, d, f, t, flags))
        .collect();
    Run {
        scenario: "synthetic".into(),
        controller: "c".into(),
        plant: "p".into(),
        distance_measure: "d".into(),
        forecast_model: ForecastModel::Deterministic,
        horizon: 1,
        input_lo: SVector::from([-1.0]),
        input_hi: SVector::from([1.0]),
        state_labels: vec!["x1".into(), "x2".into()],
        measured: Vec::new(),
        forecasts: steps.iter().map(|r| r.disturbance).collect(),
        final_state: SVector::from([1.0 + final_e, 1.0]),
        final_state_in_box: final_e < 0.5,
        final_reference: SVector::from([1.0, 1.0]),
        final_distance: final_d,
        outcome: if completed {
            Outcome::Completed
        } else {
            Outcome::Stopped {
                step: steps.len(),
                message: "stopped".into(),
            }
        },
        steps,
    }
}

/// Bit-for-bit equality of two summaries or checks, NaN equal to NaN (via JSON, where
/// NaN is `null`, and the debug text of every float).
pub(crate) fn same<T: std::fmt::Debug>(a: &T, b: &T) -> bool {
    format!("{a:?}") == format!("{b:?}")
}

pub(crate) fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => 0.0..1.0f64,
        1 => Just(0.0),
        1 => Just(f64::NAN),
        1 => 1e-8..1e-5f64,
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    /// The online builders equal the batch computations they replaced, bit for bit,
    /// on runs with faults of both kinds, NaN and zero values, stopped or completed.
    #[test]
    fn builders_equal_the_batch_computations(
        steps in prop::collection::vec(
            (value(), value(), 0u8..3, prop_oneof![1e-6..1e-3f64, Just(f64::NAN)], 0u8..64),
            0..60,
        ),
        completed in any::<bool>(),
        final_e in value(),
        final_d in value(),
        beta in 0.01..0.5f64,
        band in prop_oneof![Just(0.0), 0.0..0.2f64],
    ) {
        let completed = completed && !steps.is_empty();
        let run = synthetic(&steps, completed, final_e, final_d);
        let bounds = MetricBounds { m_lo: 0.5, m_hi: 4.0 };
        let online = TheoryCheck::with_band(&run, beta, bounds, Some(1.2), 1e-6, band);
        let batch = batch_theory(&run, beta, bounds, Some(1.2), 1e-6, band);
        prop_assert!(same(&online, &batch), "{online:?}\n{batch:?}");
        let (a, b) = (Summary::of(&run), batch_summary(&run));
        prop_assert!(same(&a, &b), "{a:?}\n{b:?}");
    }
}

#[test]
pub(crate) fn step_times_are_exact_then_within_the_bin_width() {
    let mut t = StepTimes::default();
    assert!(t.quantile(0.5).is_nan());
    // Times 1..=n microseconds in a scrambled order.
    let n = StepTimes::EXACT + 50_001;
    let time = |i: usize| 1e-6 * (1 + (i * 7919) % n) as f64;
    let mut all = Vec::with_capacity(n);
    for i in 0..n {
        if i == StepTimes::EXACT {
            // Exact while the list holds every time.
            assert_eq!(t.quantile(0.5), quantile(&all, 0.5));
            assert_eq!(t.quantile(0.95), quantile(&all, 0.95));
        }
        t.push(time(i));
        all.push(time(i));
    }
    t.push(f64::NAN);
    for q in [0.0, 0.5, 0.95, 1.0] {
        let (approx, exact) = (t.quantile(q), quantile(&all, q));
        // One bin is 2^(1/64) - 1 = 1.09 % wide; its centre is within 0.55 %.
        assert!(
            (approx / exact - 1.0).abs() < 0.0055,
            "q = {q}: {approx} vs {exact}"
        );
    }
}

#[test]
pub(crate) fn chains_restart_after_each_faulty_step() {
    // Steps 0..6, a completed run: 7 values (x_0..x_6).
    let t = true;
    let f = false;
    assert_eq!(chains(&[t; 6], 7), vec![(0, 6)]);
    // Step 2 faulty: x_1, x_2 follow from x_0; x_3 is not bounded (step 2 faulty);
    // the next chain starts at x_3.
    assert_eq!(chains(&[t, t, f, t, t, t], 7), vec![(0, 2), (3, 6)]);
    // A stopped run (no final value): 6 values.
    assert_eq!(chains(&[t, t, f, t, t, t], 6), vec![(0, 2), (3, 5)]);
    assert_eq!(chains(&[f, f, f], 4), vec![]);
    assert_eq!(chains(&[f, t, f, t], 5), vec![(1, 2), (3, 4)]);
    assert_eq!(chains(&[t], 1), vec![]);
}

#[test]
pub(crate) fn quantiles_interpolate() {
    let v = [3.0, 1.0, 2.0, 4.0, 5.0];
    assert_eq!(quantile(&v, 0.5), 3.0);
    assert_eq!(quantile(&v, 0.0), 1.0);
    assert_eq!(quantile(&v, 1.0), 5.0);
    assert!((quantile(&v, 0.95) - 4.8).abs() < 1e-12);
    assert!(quantile(&[], 0.5).is_nan());
}
