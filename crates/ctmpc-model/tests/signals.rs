//! `sum` signals (issue 14, item 4): the value is the sum of the parts, recorded series
//! keep their end inside a sum, and the limits that keep a scenario from nesting or
//! listing parts without bound are enforced with a message that names the part.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use ctmpc_model::{Channel, Disturbance, ModelError, Signal};

fn sine(amplitude: f64, frequency: f64) -> Signal {
    Signal::Sine {
        amplitude,
        frequency,
        phase: 0.0,
        offset: 0.0,
    }
}

fn step(at: usize, before: f64, after: f64) -> Signal {
    Signal::Step { at, before, after }
}

/// A sum nested `depth` sums deep (1: a sum of one constant).
fn nested(depth: usize) -> Signal {
    let mut s = Signal::Constant { value: 1.0 };
    for _ in 0..depth {
        s = Signal::Sum { parts: vec![s] };
    }
    s
}

#[test]
fn a_sum_is_the_sum_of_its_parts() {
    // The paper's sine plus a step of +0.2 at k = 150, a ramp and a constant.
    let s = Signal::Sum {
        parts: vec![
            sine(0.1, 0.1),
            step(150, 0.0, 0.2),
            Signal::Ramp {
                start: 10,
                initial: -0.05,
                slope: 1e-3,
            },
            Signal::Constant { value: 0.01 },
        ],
    };
    s.validate().unwrap();
    assert_eq!(s.defined_steps(), None);
    for k in [0usize, 7, 10, 11, 149, 150, 151, 299] {
        let kf = k as f64;
        let step = if k < 150 { 0.0 } else { 0.2 };
        let ramp = if k <= 10 {
            -0.05
        } else {
            -0.05 + 1e-3 * (kf - 10.0)
        };
        let hand = 0.1 * (0.1 * kf).sin() + step + ramp + 0.01;
        let got = s.value(k).unwrap();
        assert!((got - hand).abs() < 1e-15, "k = {k}: {got} vs {hand}");
    }
    // Nested sums add up too: (1 + (2 + 3)) + 0 = 6 at every step.
    let c = |value| Signal::Constant { value };
    let n = Signal::Sum {
        parts: vec![
            Signal::Sum {
                parts: vec![
                    c(1.0),
                    Signal::Sum {
                        parts: vec![c(2.0), c(3.0)],
                    },
                ],
            },
            Signal::Zero,
        ],
    };
    n.validate().unwrap();
    assert_eq!(n.value(12345).unwrap(), 6.0);
}

#[test]
fn a_disturbance_channel_of_a_sum_realises_the_sum_plus_noise() {
    let parts = Signal::Sum {
        parts: vec![sine(0.1, 0.1), step(150, 0.0, 0.2)],
    };
    let d = Disturbance {
        channels: vec![Channel {
            signal: parts,
            noise_std: 0.1,
        }],
        seed: 3,
    };
    let r = d.realise::<1>(305).unwrap();
    // The same noise as the paper's disturbance of the same seed: only the step is added.
    let paper = Disturbance::paper(3).realise::<1>(305).unwrap();
    for k in [0usize, 149, 150, 304] {
        let jump = if k < 150 { 0.0 } else { 0.2 };
        let det = 0.1 * (0.1 * k as f64).sin() + jump;
        assert!((r.deterministic[k][0] - det).abs() < 1e-15, "k = {k}");
        assert!((r.actual[k][0] - (paper.actual[k][0] + jump)).abs() < 1e-15);
    }
}

#[test]
fn a_recorded_series_inside_a_sum_keeps_its_end() {
    let s = Signal::Sum {
        parts: vec![
            sine(0.1, 0.1),
            Signal::Sum {
                parts: vec![
                    Signal::Series {
                        values: vec![1.0, 2.0, 3.0, 4.0],
                    },
                    Signal::Series {
                        values: vec![0.5, 0.5, 0.5],
                    },
                ],
            },
        ],
    };
    s.validate().unwrap();
    assert_eq!(s.defined_steps(), Some(3));
    assert!((s.value(2).unwrap() - (0.1 * 0.2f64.sin() + 3.5)).abs() < 1e-15);
    assert!(matches!(
        s.value(3),
        Err(ModelError::TooShort {
            needed: 4,
            got: 3,
            ..
        })
    ));
    let d = Disturbance {
        channels: vec![Channel {
            signal: s,
            noise_std: 0.0,
        }],
        seed: 0,
    };
    assert!(d.realise::<1>(3).is_ok());
    assert!(matches!(
        d.realise::<1>(4),
        Err(ModelError::TooShort { got: 3, .. })
    ));
}

#[test]
fn an_empty_sum_is_refused_naming_the_part() {
    let e = Signal::Sum { parts: vec![] }.validate().unwrap_err();
    assert!(
        matches!(&e, ModelError::InvalidSignal { path, .. } if path.is_empty()),
        "{e:?}"
    );
    assert!(e.to_string().contains("at least one"), "{e}");
    let inner = Signal::Sum {
        parts: vec![Signal::Zero, Signal::Sum { parts: vec![] }],
    };
    let e = inner.validate().unwrap_err();
    assert!(
        matches!(&e, ModelError::InvalidSignal { path, .. } if path == ".parts[1]"),
        "{e:?}"
    );
    // Evaluating an unchecked empty sum is harmless: 0.
    assert_eq!(Signal::Sum { parts: vec![] }.value(3).unwrap(), 0.0);
}

#[test]
fn parts_that_add_up_beyond_f64_are_an_error_not_an_infinity() {
    let huge = Signal::Sum {
        parts: vec![Signal::Constant { value: 1e308 }; 2],
    };
    huge.validate().unwrap();
    let e = huge.value(0).unwrap_err();
    assert!(e.to_string().contains("add up to inf at step 0"), "{e}");
    let d = Disturbance {
        channels: vec![Channel {
            signal: huge,
            noise_std: 0.0,
        }],
        seed: 0,
    };
    assert!(matches!(
        d.realise::<1>(1),
        Err(ModelError::InvalidSignal { .. })
    ));
}

#[test]
fn sums_nested_too_deep_or_too_large_are_refused() {
    nested(Signal::MAX_SUM_DEPTH).validate().unwrap();
    let e = nested(Signal::MAX_SUM_DEPTH + 1).validate().unwrap_err();
    let ModelError::InvalidSignal { path, reason } = &e else {
        panic!("{e:?}")
    };
    assert_eq!(path, &".parts[0]".repeat(Signal::MAX_SUM_DEPTH));
    assert!(reason.contains("nested more than 4 deep"), "{reason}");
    // A deep nest is refused at the limit, not after walking all of it.
    let deep = nested(2000);
    assert!(matches!(
        deep.validate(),
        Err(ModelError::InvalidSignal { .. })
    ));
    // Parts are counted over every sum in the signal.
    let flat = |n| Signal::Sum {
        parts: vec![Signal::Zero; n],
    };
    flat(Signal::MAX_SUM_PARTS).validate().unwrap();
    let e = flat(Signal::MAX_SUM_PARTS + 1).validate().unwrap_err();
    assert!(e.to_string().contains("more than 64 parts"), "{e}");
    let split = Signal::Sum {
        parts: vec![flat(40), flat(40)],
    };
    let e = split.validate().unwrap_err();
    assert!(
        matches!(&e, ModelError::InvalidSignal { path, .. } if path == ".parts[1]"),
        "{e:?}"
    );
}

#[test]
fn an_invalid_part_is_named_by_its_path() {
    let s = Signal::Sum {
        parts: vec![
            sine(0.1, 0.1),
            Signal::Sum {
                parts: vec![step(3, 0.0, f64::NAN)],
            },
        ],
    };
    let e = s.validate().unwrap_err();
    assert_eq!(
        e.to_string(),
        "signal.parts[1].parts[0]: parameter `after` = NaN is invalid: must be finite"
    );
    // Outside a sum the error stays the parameter's own.
    assert!(matches!(
        step(3, 0.0, f64::NAN).validate(),
        Err(ModelError::InvalidParameter { name: "after", .. })
    ));
}

#[test]
fn sums_read_from_text_and_refuse_unknown_keys() {
    let s: Signal = serde_json::from_str(
        r#"{ "kind": "sum", "parts": [
            { "kind": "sine", "amplitude": 0.1, "frequency": 0.1 },
            { "kind": "step", "at": 150, "before": 0.0, "after": 0.2 } ] }"#,
    )
    .unwrap();
    assert_eq!(
        s,
        Signal::Sum {
            parts: vec![sine(0.1, 0.1), step(150, 0.0, 0.2)]
        }
    );
    let e =
        serde_json::from_str::<Signal>(r#"{ "kind": "sum", "parts": [], "part": 1 }"#).unwrap_err();
    assert!(e.to_string().contains("unknown field `part`"), "{e}");
}

#[test]
fn a_value_that_is_not_finite_is_an_error_naming_the_step() {
    // Finite parameters, valid signal: sin(-1e308 k) is defined at k = 0 and 1 only
    // (-1e308 * 2 overflows to -inf, whose sine is NaN).
    let s = Signal::Sine {
        amplitude: 1.0,
        frequency: -1e308,
        phase: 0.0,
        offset: 0.0,
    };
    s.validate().unwrap();
    assert!(s.value(1).unwrap().is_finite());
    let e = s.value(2).unwrap_err().to_string();
    assert!(e.contains("NaN at step 2"), "{e}");
    assert!(s.check_over(2).is_ok());
    let e = s.check_over(3).unwrap_err().to_string();
    assert!(e.contains("step 2"), "{e}");
    // A ramp whose slope * (k - start) overflows.
    let r = Signal::Ramp {
        start: 0,
        initial: 0.0,
        slope: 1e308,
    };
    assert!(r.value(1).is_ok());
    assert!(r
        .value(2)
        .unwrap_err()
        .to_string()
        .contains("inf at step 2"));
    // Signals that stay finite pass over any length.
    assert!(Signal::Constant { value: 1e308 }.check_over(10_000).is_ok());
}
