//! Every check of issue 22 item 4 with a plant table that must fail and the message it
//! gives (printed with `--nocapture`), next to the item-1 table exactly as written, which
//! must work.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use ctmpc_model::{EquationError, EquationModel, EquationPlant, Plant};

/// The table of issue 22 item 1, as written (inside `[plant.equations]`).
const VAN_DE_VUSSE: &str = r#"
name = "van_de_vusse"
time = "continuous"       # "continuous": `rhs` gives dx/dt; "discrete": `next` gives x+
dt = 0.002                # sample time (continuous only)
integrator = "euler"      # explicit Euler keeps x+ affine in (u, nu); others: a clear error saying why
states = ["cA", "cB"]
inputs = ["D"]
exogenous = ["dcA"]
parameters = { k1 = 50.0, k2 = 100.0, k3 = 10.0, cA_in = 10.0, D0 = 25.0 }
define = ["r1 = k1*cA", "r3 = k3*cA^2"]   # in order; each may use the ones before it
rhs = ["-r1 - r3 + D*(cA_in - cA) + D0*dcA", "r1 - k2*cB - D*cB"]

[box]     # every state, input and exogenous input needs [lo, hi]
cA = [1.5, 4.0]
cB = [0.6, 1.3]
D = [10.0, 50.0]
dcA = [-0.5, 0.5]
"#;

fn with(from: &str, to: &str) -> String {
    assert!(VAN_DE_VUSSE.contains(from), "{from}");
    VAN_DE_VUSSE.replacen(from, to, 1)
}

/// Build, expect an error, print and return it.
fn fails(text: &str) -> (EquationError, String) {
    let e = EquationModel::from_toml(text).expect_err("this table must be refused");
    let msg = e.to_string();
    eprintln!("---\n{msg}");
    (e, msg)
}

fn assert_caret(msg: &str, column: usize) {
    let caret = msg.lines().last().unwrap();
    assert_eq!(
        caret.find('^'),
        Some(4 + column - 1),
        "caret under column {column}:\n{msg}"
    );
}

#[test]
fn the_item_1_table_works_as_written() {
    let plant: EquationPlant<2, 1, 1> = EquationPlant::from_toml(VAN_DE_VUSSE).unwrap();
    assert_eq!(plant.name(), "van_de_vusse");
    let x = nalgebra::vector![2.0, 1.0];
    let (u, nu) = (nalgebra::vector![20.0], nalgebra::vector![0.1]);
    let next = plant.step(&x, &u, &nu).unwrap();
    // By hand: dx/dt = (-50*2 - 10*4 + 20*(10 - 2) + 25*0.1, 50*2 - 100*1 - 20*1).
    let dt = 0.002;
    let want = [
        2.0 + dt * (-100.0 - 40.0 + 160.0 + 2.5),
        1.0 + dt * (100.0 - 100.0 - 20.0),
    ];
    for i in 0..2 {
        assert!(
            (next[i] - want[i]).abs() < 1e-14,
            "{} vs {}",
            next[i],
            want[i]
        );
    }
    // The split: B_u(x) = dt*(cA_in - cA, -cB), B_nu = dt*(D0, 0).
    let bu = plant.input_matrix(&x);
    assert!((bu[(0, 0)] - dt * 8.0).abs() < 1e-15 && (bu[(1, 0)] + dt).abs() < 1e-15);
    let bnu = plant.exogenous_matrix(&x);
    assert!((bnu[(0, 0)] - dt * 25.0).abs() < 1e-15 && bnu[(1, 0)] == 0.0);
    assert_eq!(plant.state_labels(), ["cA", "cB"]);
}

#[test]
fn a_parse_error_has_a_caret_under_its_column() {
    let (e, msg) = fails(&with("D*(cA_in - cA)", "D*(cA_in - cA"));
    assert!(
        matches!(e, EquationError::Parse { column: 34, .. }),
        "{e:?}"
    );
    assert!(msg.starts_with("rhs[0], column 34: expected `)` to close the `(` of column 14, found the end of the equation"), "{msg}");
    assert_caret(&msg, 34);
    let (_, msg) = fails(&with("r1 - k2*cB", "r1 - k2**cB"));
    assert!(
        msg.starts_with("rhs[1], column 9: expected a number, a name or `(`, found `*`"),
        "{msg}"
    );
    assert_caret(&msg, 9);
    let (_, msg) = fails(&with("r1 = k1*cA", "r1 = k1*cA $"));
    assert!(
        msg.contains("define[0], column 12: unexpected character `$`"),
        "{msg}"
    );
}

#[test]
fn an_unknown_name_gets_the_nearest_known_name() {
    let (e, msg) = fails(&with("- D*cB\"", "- D*cb\""));
    assert!(
        matches!(e, EquationError::UnknownName { ref nearest, .. } if nearest.as_deref() == Some("cB"))
    );
    assert!(
        msg.starts_with("rhs[1], column 16: unknown name `cb` (did you mean `cB`?)"),
        "{msg}"
    );
    assert_caret(&msg, 16);
    let (_, msg) = fails(&with("k2*cB", "k2*exq(cB)"));
    assert!(
        msg.contains("unknown function `exq` (did you mean `exp`?)"),
        "{msg}"
    );
}

#[test]
fn duplicate_names_are_refused() {
    let (_, msg) = fails(&with("D0 = 25.0 }", "D0 = 25.0, cA = 1.0 }"));
    assert_eq!(msg, "the name `cA` is used for the state cA and for the parameter cA; every name must be unique (rename one)");
    let (_, msg) = fails(&with("r3 = k3*cA^2", "r1 = k3*cA^2"));
    assert!(
        msg.starts_with(
            "the name `r1` is used for the definition define[0] and for the definition define[1]"
        ),
        "{msg}"
    );
    let (_, msg) = fails(&with("inputs = [\"D\"]", "inputs = [\"pi\"]"));
    assert!(
        msg.starts_with("the name `pi` is used for the constant pi and for the input pi"),
        "{msg}"
    );
    let (_, msg) = fails(&with("inputs = [\"D\"]", "inputs = [\"2D\"]"));
    assert!(msg.starts_with("inputs: `2D` is not a valid name"), "{msg}");
}

#[test]
fn a_definition_used_before_it_is_defined_is_refused() {
    let (_, msg) = fails(&with("\"r1 = k1*cA\"", "\"r1 = k1*cA + r3\""));
    assert!(msg.starts_with("define[0], column 14: `r3` is defined later, in define[1]; definitions are read in order, so move define[1] before this one"), "{msg}");
    assert_caret(&msg, 14);
    let (_, msg) = fails(&with("\"r1 = k1*cA\"", "\"r1 = k1*r1\""));
    assert!(msg.contains("`r1` is defined later, in define[0]"), "{msg}");
}

#[test]
fn the_equation_count_must_be_the_state_count() {
    let (_, msg) = fails(&with(", \"r1 - k2*cB - D*cB\"", ""));
    assert_eq!(msg, "`rhs` has 1 equations but there are 2 states; write one equation per state, in the order of `states`");
}

#[test]
fn a_missing_or_empty_box_is_refused() {
    let (_, msg) = fails(&with("dcA = [-0.5, 0.5]", ""));
    assert_eq!(
        msg,
        "exogenous input `dcA` has no box; add `dcA = [lo, hi]` to the box table"
    );
    let (_, msg) = fails(&with("D = [10.0, 50.0]", "D = [50.0, 10.0]"));
    assert_eq!(
        msg,
        "the box of `D` is [50.0, 10.0]: it is empty (lo > hi); write [lo, hi] with lo <= hi"
    );
    let (_, msg) = fails(&with("D = [10.0, 50.0]", "D = [10.0]"));
    assert!(msg.contains("a box is two numbers [lo, hi]"), "{msg}");
    let (_, msg) = fails(&with(
        "D = [10.0, 50.0]",
        "D = [10.0, 50.0]\ncC = [0.0, 1.0]",
    ));
    assert!(msg.starts_with("the box has an entry `cC`, which is no state, input or exogenous input (did you mean `cA`?)"), "{msg}");
    let (_, msg) = fails(&VAN_DE_VUSSE[..VAN_DE_VUSSE.find("[box]").unwrap()]);
    assert!(msg.starts_with("state `cA` has no box"), "{msg}");
}

#[test]
fn a_term_that_is_not_control_affine_is_refused_exactly() {
    // The flow-driven term of item 8: the input times the exogenous input.
    let (e, msg) = fails(&with("D0*dcA", "D*dcA"));
    assert!(
        matches!(e, EquationError::NotAffine { ref variables, ref term, .. } if variables == &["D", "dcA"] && term == "D*dcA")
    );
    assert!(
        msg.starts_with(
            "rhs[0] is not affine in (D, dcA): D*dcA; a product of inputs or exogenous inputs."
        ),
        "{msg}"
    );
    assert_caret(&msg, 29);
    // Hidden in a definition and a product of sums: still found, no sampling involved.
    let (_, msg) = fails(
        &with(
            "\"r3 = k3*cA^2\"",
            "\"r3 = k3*cA^2\", \"q = (cA + D)*(1 + dcA)\"",
        )
        .replace("r1 - k2*cB", "r1 + q - k2*cB"),
    );
    assert!(
        msg.starts_with("define[2] is not affine in (D, dcA): (cA + D)*(1 + dcA)"),
        "{msg}"
    );
    let (_, msg) = fails(&with("D*cB\"", "D^2*cB\""));
    assert!(
        msg.starts_with("rhs[1] is not affine in (D): D^2; a power of an input"),
        "{msg}"
    );
    let (_, msg) = fails(&with("D*cB\"", "exp(D)*cB\""));
    assert!(
        msg.starts_with(
            "rhs[1] is not affine in (D): exp(D); an input or exogenous input inside a function"
        ),
        "{msg}"
    );
    let (_, msg) = fails(&with("D*cB\"", "cB/D\""));
    assert!(
        msg.starts_with(
            "rhs[1] is not affine in (D): cB/D; an input or exogenous input in a denominator"
        ),
        "{msg}"
    );
    // Affine after all: an input times a state-only factor, divided by a constant.
    EquationModel::from_toml(&with("D*cB\"", "D*cB*exp(cA)/(2*k2)\"")).unwrap();
}

#[test]
fn the_domain_is_checked_on_the_whole_box() {
    // cA in [1.5, 4]: cA - 2 crosses 0 inside the box, where no corner sees it.
    let (e, msg) = fails(&with("k2*cB", "k2*cB/(cA - 2)"));
    assert!(matches!(e, EquationError::Domain { .. }));
    assert!(msg.starts_with("rhs[1], column 12: the denominator `(cA - 2)` lies in [-5.000000000000001e-1, 2.0000000000000004e0] on the box, which contains 0"), "{msg}");
    assert_caret(&msg, 12);
    let (_, msg) = fails(&with("k2*cB", "k2*ln(cA - 2)"));
    assert!(msg.contains("the argument of ln `cA - 2` lies in [-5.000000000000001e-1, 2.0000000000000004e0] on the box, but ln needs an argument > 0"), "{msg}");
    let (_, msg) = fails(&with("k2*cB", "k2*sqrt(cB - 0.6)"));
    assert!(msg.contains("the argument of sqrt `cB - 0.6` lies in [0e0, 7.000000000000002e-1] on the box, but sqrt needs an argument > 0"), "{msg}");
    let (_, msg) = fails(&with("k2*cB", "k2*(cA - 2)^0.5"));
    assert!(
        msg.contains("the base of a real power `(cA - 2)` lies in"),
        "{msg}"
    );
    let (_, msg) = fails(&with("k2*cB", "k2*(cA - 2)^-2"));
    assert!(
        msg.contains("the base of a negative power `(cA - 2)`"),
        "{msg}"
    );
    let (_, msg) = fails(&with("k2*cB", "k2*exp(exp(cA*100))"));
    assert!(msg.contains("can overflow"), "{msg}");
    // Safe on the box: no error.
    EquationModel::from_toml(&with(
        "k2*cB",
        "k2*cB/(cA - 1) + ln(cA - 1) + sqrt(cB - 0.5) + (cA - 1)^0.5",
    ))
    .unwrap();
}

#[test]
fn branching_is_refused_with_the_reason() {
    for (from, to, what) in [
        ("k2*cB", "k2*abs(cB)", "`abs`"),
        ("k2*cB", "k2*max(cB, 1)", "`max`"),
        ("k2*cB", "k2*min(cB, 1)", "`min`"),
        ("k2*cB", "k2*(cB < 1)", "the comparison `<`"),
        ("k2*cB", "k2*(cB >= 1)", "the comparison `>=`"),
        ("k2*cB", "k2*(cB == 1)", "the comparison `==`"),
    ] {
        let (e, msg) = fails(&with(from, to));
        assert!(matches!(e, EquationError::Branching { .. }), "{e:?}");
        assert!(
            msg.contains(&format!(
                "{what} branches, and the proof needs branch-free plants"
            )),
            "{msg}"
        );
    }
}

#[test]
fn time_and_integrator_are_checked() {
    let (e, msg) = fails(&with("integrator = \"euler\"", "integrator = \"rk4\""));
    assert!(matches!(e, EquationError::Integrator(_)));
    assert!(msg.starts_with("integrator `rk4` is not supported: only \"euler\" (x+ = x + dt*rhs) keeps the step affine in (u, nu)"), "{msg}");
    let (_, msg) = fails(&with("dt = 0.002", "dt = -0.002"));
    assert!(
        msg.contains("the sample time must be a finite number > 0"),
        "{msg}"
    );
    let (_, msg) = fails(&with("time = \"continuous\"", "time = \"discrete\""));
    assert!(
        msg.starts_with("time = \"discrete\" takes `next` (x+), not `rhs`"),
        "{msg}"
    );
    let (_, msg) = fails(&with("time = \"continuous\"", "time = \"hybrid\""));
    assert!(
        msg.contains("unknown variant `hybrid`, expected `continuous` or `discrete`"),
        "{msg}"
    );
    let (_, msg) = fails(&with("dt = 0.002", "dt = 0.002\nsolver = 1"));
    assert!(msg.contains("unknown field `solver`"), "{msg}");
}

#[test]
fn a_shape_mismatch_is_a_typed_error() {
    let model = EquationModel::from_toml(VAN_DE_VUSSE).unwrap();
    assert_eq!(model.shape(), (2, 1, 1));
    let e = model.into_plant::<3, 1, 1>().unwrap_err();
    assert!(matches!(
        e,
        EquationError::Shape {
            expected: (3, 1, 1),
            got: (2, 1, 1)
        }
    ));
    assert!(e
        .to_string()
        .starts_with("the equations have (n, m, p) = (2, 1, 1)"));
}

#[test]
fn parameters_must_be_finite() {
    let (_, msg) = fails(&with("k1 = 50.0", "k1 = nan"));
    assert_eq!(
        msg,
        "parameter `k1` = NaN is not a finite number; give it a finite value"
    );
}
