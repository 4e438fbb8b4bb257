//! Property tests of the tape against an independent recursive evaluator, of the dual
//! numbers against central differences and of the interval enclosures against points.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{vector, SMatrix, SVector};
use num_dual::DualSVec;
use proptest::prelude::*;

use super::{EquationError, EquationModel, EquationPlant, EquationSpec};
use crate::{Interval, Plant};

/// An expression tree, printed in the language with as few parentheses as its precedence
/// allows and evaluated independently of the parser, graph and tape.
#[derive(Debug, Clone)]
enum Tree {
    Num(f64),
    X(usize),
    A,
    Pi,
    Neg(Box<Tree>),
    Bin(char, Box<Tree>, Box<Tree>),
    PowI(Box<Tree>, i32),
    Pow(Box<Tree>, Box<Tree>),
    F(&'static str, Box<Tree>),
}

const A: f64 = 1.3;

impl Tree {
    fn prec(&self) -> u8 {
        match self {
            Tree::Bin('+' | '-', ..) => 1,
            Tree::Bin(..) => 2,
            Tree::Neg(_) => 3,
            Tree::PowI(..) | Tree::Pow(..) => 4,
            _ => 5,
        }
    }

    fn wrap(&self, parens: bool) -> String {
        if parens {
            format!("({})", self.print())
        } else {
            self.print()
        }
    }

    fn print(&self) -> String {
        match self {
            Tree::Num(v) => format!("{v:.3}"),
            Tree::X(i) => format!("x{}", i + 1),
            Tree::A => "a".into(),
            Tree::Pi => "pi".into(),
            Tree::Neg(t) => format!("-{}", t.wrap(t.prec() < 3)),
            Tree::Bin(op, l, r) => {
                let p = self.prec();
                format!("{} {op} {}", l.wrap(l.prec() < p), r.wrap(r.prec() <= p))
            }
            Tree::PowI(b, k) => format!("{}^{k}", b.wrap(b.prec() < 5)),
            Tree::Pow(b, e) => format!("{}^{}", b.wrap(b.prec() < 5), e.wrap(e.prec() < 3)),
            Tree::F(f, t) => format!("{f}({})", t.print()),
        }
    }

    fn eval(&self, x: &[f64]) -> f64 {
        match self {
            Tree::Num(v) => *v,
            Tree::X(i) => x[*i],
            Tree::A => A,
            Tree::Pi => std::f64::consts::PI,
            Tree::Neg(t) => -t.eval(x),
            Tree::Bin(op, l, r) => {
                let (a, b) = (l.eval(x), r.eval(x));
                match op {
                    '+' => a + b,
                    '-' => a - b,
                    '*' => a * b,
                    _ => a / b,
                }
            }
            Tree::PowI(b, k) => b.eval(x).powi(*k),
            Tree::Pow(b, e) => b.eval(x).powf(e.eval(x)),
            Tree::F(f, t) => {
                let v = t.eval(x);
                match *f {
                    "exp" => v.exp(),
                    "ln" => v.ln(),
                    "sqrt" => v.sqrt(),
                    "sin" => v.sin(),
                    "cos" => v.cos(),
                    _ => v.tanh(),
                }
            }
        }
    }
}

fn leaf() -> impl Strategy<Value = Tree> {
    prop_oneof![
        (0usize..2).prop_map(Tree::X),
        Just(Tree::A),
        Just(Tree::Pi),
        (0.1f64..3.0).prop_map(|v| Tree::Num((v * 1000.0).round() / 1000.0)),
    ]
}

/// Expressions in `x1, x2` that are defined on the box `[0.5, 2]^2`: every denominator,
/// argument of `ln` and `sqrt` and base of a real power is positive by construction
/// (`exp(e)`, `e^2 + c`, a state or a positive literal).
fn expr() -> impl Strategy<Value = Tree> {
    leaf().prop_recursive(4, 32, 2, |inner| {
        let pos = prop_oneof![
            inner
                .clone()
                .prop_map(|t| Tree::F("exp", Box::new(Tree::F("tanh", Box::new(t))))),
            (inner.clone(), 0.2f64..2.0).prop_map(|(t, c)| Tree::Bin(
                '+',
                Box::new(Tree::PowI(Box::new(t), 2)),
                Box::new(Tree::Num((c * 100.0).round() / 100.0))
            )),
            (0usize..2).prop_map(Tree::X),
        ];
        let op = prop_oneof![Just('+'), Just('-'), Just('*')];
        let func = prop_oneof![Just("exp"), Just("sin"), Just("cos"), Just("tanh")];
        let posf = prop_oneof![Just("ln"), Just("sqrt")];
        prop_oneof![
            (op, inner.clone(), inner.clone()).prop_map(|(o, a, b)| Tree::Bin(
                o,
                Box::new(a),
                Box::new(b)
            )),
            (inner.clone(), pos.clone()).prop_map(|(a, b)| Tree::Bin(
                '/',
                Box::new(a),
                Box::new(b)
            )),
            inner.clone().prop_map(|t| Tree::Neg(Box::new(t))),
            (inner.clone(), 0i32..4)
                .prop_map(|(t, k)| Tree::PowI(Box::new(Tree::F("tanh", Box::new(t))), k)),
            (pos.clone(), -2i32..0).prop_map(|(t, k)| Tree::PowI(Box::new(t), k)),
            (pos.clone(), 0.1f64..1.5).prop_map(|(b, e)| Tree::Pow(
                Box::new(b),
                Box::new(Tree::Num((e * 100.0).round() / 100.0))
            )),
            (func, inner.clone())
                .prop_map(|(f, t)| Tree::F(f, Box::new(Tree::F("tanh", Box::new(t))))),
            (posf, pos).prop_map(|(f, t)| Tree::F(f, Box::new(t))),
        ]
    })
}

/// A discrete model `x1+ = e0 + e1 u + e2 v`, `x2+ = d + x2 e3` with `d = e4` defined.
fn model_text(e: &[Tree]) -> String {
    format!(
        r#"
        name = "random"
        time = "discrete"
        states = ["x1", "x2"]
        inputs = ["u"]
        exogenous = ["v"]
        parameters = {{ a = {A} }}
        define = ["d = {}"]
        next = ["({}) + ({})*u + ({})*v", "d + x2*({})"]
        box = {{ x1 = [0.5, 2.0], x2 = [0.5, 2.0], u = [-1.0, 1.0], v = [-0.5, 0.5] }}
        "#,
        e[4].print(),
        e[0].print(),
        e[1].print(),
        e[2].print(),
        e[3].print()
    )
}

/// The independent step and the scale of its terms (for the tolerance).
fn reference_step(e: &[Tree], x: &[f64], u: f64, v: f64) -> ([f64; 2], [f64; 2]) {
    let t: Vec<f64> = e.iter().map(|t| t.eval(x)).collect();
    (
        [t[0] + t[1] * u + t[2] * v, t[4] + x[1] * t[3]],
        [
            t[0].abs() + (t[1] * u).abs() + (t[2] * v).abs(),
            t[4].abs() + (x[1] * t[3]).abs(),
        ],
    )
}

fn build(e: &[Tree]) -> Option<EquationPlant<2, 1, 1>> {
    match EquationPlant::from_toml(&model_text(e)) {
        Ok(p) => Some(p),
        // Enclosures that overflow on the box (exp of exp) are refused; skip those.
        Err(EquationError::Domain { .. }) => None,
        Err(other) => panic!("{other}\n{}", model_text(e)),
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, max_global_rejects: 3000, ..ProptestConfig::default() })]

    #[test]
    fn tape_equals_the_recursive_evaluator(
        e in prop::collection::vec(expr(), 5),
        x in prop::array::uniform2(0.5f64..2.0),
        u in -1.0f64..1.0,
        v in -0.5f64..0.5,
    ) {
        let plant = build(&e);
        prop_assume!(plant.is_some());
        let plant = plant.unwrap();
        let got = plant.step(&vector![x[0], x[1]], &vector![u], &vector![v]).unwrap();
        let (want, scale) = reference_step(&e, &x, u, v);
        for i in 0..2 {
            prop_assert!(close(got[i], want[i], 1e-12 * (1.0 + scale[i])),
                "x{}+: tape {} vs evaluator {} in\n{}", i + 1, got[i], want[i], model_text(&e));
        }
        // The split: B_u and B_nu are the coefficients e1 and e2, f is the rest.
        let xs = vector![x[0], x[1]];
        let bu = plant.input_matrix(&xs);
        let bnu = plant.exogenous_matrix(&xs);
        prop_assert!(close(bu[(0, 0)], e[1].eval(&x), 1e-12 * (1.0 + e[1].eval(&x).abs())));
        prop_assert!(close(bnu[(0, 0)], e[2].eval(&x), 1e-12 * (1.0 + e[2].eval(&x).abs())));
        prop_assert_eq!(bu[(1, 0)], 0.0);
        prop_assert_eq!(bnu[(1, 0)], 0.0);
        let f = plant.drift(&xs);
        prop_assert!(close(f[0], e[0].eval(&x), 1e-12 * (1.0 + e[0].eval(&x).abs())));
    }

    #[test]
    fn dual_derivatives_equal_central_differences(
        e in prop::collection::vec(expr(), 5),
        x in prop::array::uniform2(0.6f64..1.9),
        u in -1.0f64..1.0,
        v in -0.5f64..0.5,
    ) {
        let plant = build(&e);
        prop_assume!(plant.is_some());
        let plant = plant.unwrap();
        let (xs, us, vs) = (vector![x[0], x[1]], vector![u], vector![v]);
        let jac = plant.jacobians(&xs, &us, &vs);
        let step = |x: SVector<f64, 2>, u: f64, v: f64| plant.step_unchecked(&x, &vector![u], &vector![v]);
        // Richardson-extrapolated central differences (error O(h^4)).
        let d = |g: &dyn Fn(f64) -> SVector<f64, 2>, h: f64| {
            let c = |h: f64| (g(h) - g(-h)) / (2.0 * h);
            (c(h / 2.0) * 4.0 - c(h)) / 3.0
        };
        let h = 1e-3;
        let mut fd = SMatrix::<f64, 2, 2>::zeros();
        for c in 0..2 {
            let col = d(&|t| { let mut y = xs; y[c] += t; step(y, u, v) }, h);
            fd.set_column(c, &col);
        }
        let fu = d(&|t| step(xs, u + t, v), h);
        let fv = d(&|t| step(xs, u, v + t), h);
        let size = step(xs, u, v).amax() + 1.0;
        for r in 0..2 {
            for c in 0..2 {
                prop_assert!(close(jac.a[(r, c)], fd[(r, c)], 1e-6 * (size + jac.a[(r, c)].abs())),
                    "A[{r},{c}] = {} vs {} in\n{}", jac.a[(r, c)], fd[(r, c)], model_text(&e));
            }
            prop_assert!(close(jac.b_u[(r, 0)], fu[r], 1e-6 * (size + fu[r].abs())));
            prop_assert!(close(jac.b_nu[(r, 0)], fv[r], 1e-6 * (size + fv[r].abs())));
        }
    }

    #[test]
    fn interval_enclosures_contain_the_points(
        e in prop::collection::vec(expr(), 5),
        points in prop::collection::vec((prop::array::uniform2(0.0f64..=1.0), 0.0f64..=1.0, 0.0f64..=1.0), 8),
        lo in prop::array::uniform2(0.5f64..1.2),
        width in prop::array::uniform2(0.0f64..0.8),
    ) {
        let plant = build(&e);
        prop_assume!(plant.is_some());
        let plant = plant.unwrap();
        // A sub-box of the state box (the enclosures of a sub-box are the sharper test),
        // and the whole of U and V.
        let xb = SVector::<Interval, 2>::from_fn(|i, _| Interval::new(lo[i], lo[i] + width[i]));
        let ub = vector![Interval::new(-1.0, 1.0)];
        let vb = vector![Interval::new(-0.5, 0.5)];
        let next = plant.step_over(&xb, &ub, &vb);
        let drift = plant.drift(&xb);
        // Derivatives enclosed too: dual numbers of intervals.
        let xd = SVector::<DualSVec<Interval, 2>, 2>::from_fn(|i, _| DualSVec::from_re(xb[i]).derivative(i));
        let dd = plant.drift(&xd);
        for (s, t, w) in points {
            let x = vector![lo[0] + s[0] * width[0], lo[1] + s[1] * width[1]];
            let (u, v) = (-1.0 + 2.0 * t, -0.5 + w);
            let p = plant.step(&x, &vector![u], &vector![v]).unwrap();
            let f = plant.drift(&x);
            let jf = crate::state_jacobian(|y| plant.drift(y), &x);
            for i in 0..2 {
                prop_assert!(next[i].contains(p[i]), "x{}+ = {} not in {} in\n{}", i + 1, p[i], next[i], model_text(&e));
                prop_assert!(drift[i].contains(f[i]));
                let eps = dd[i].eps.unwrap_generic(nalgebra::Const::<2>, nalgebra::U1);
                for c in 0..2 {
                    // num-dual's formulas over intervals (tanh as sinh/cosh, negative
                    // powers by products) can overflow to NaI on wide boxes: no enclosure,
                    // which the proof treats as a failure. Where there is one, it holds.
                    prop_assert!(eps[c].is_nai() || eps[c].contains(jf[(i, c)]), "df{i}/dx{c} = {} not in {}", jf[(i, c)], eps[c]);
                }
            }
        }
    }
}

#[test]
fn printing_respects_the_grammar_precedence() {
    // The printer above leaves out parentheses the grammar does not need; the evaluator
    // reads the tree, so a parser that got precedence wrong fails the property tests.
    let t = Tree::Bin(
        '-',
        Box::new(Tree::Neg(Box::new(Tree::PowI(Box::new(Tree::X(0)), 2)))),
        Box::new(Tree::Bin('-', Box::new(Tree::A), Box::new(Tree::X(1)))),
    );
    assert_eq!(t.print(), "-x1^2 - (a - x2)");
    let spec = EquationSpec::from_toml(&format!(
        r#"name = "p"
        time = "discrete"
        states = ["x1", "x2"]
        parameters = {{ a = {A} }}
        next = ["{}", "2^3^2 + x2*0 - -x1 + 2*-x2 + x1^-2"]
        box = {{ x1 = [0.5, 2.0], x2 = [0.5, 2.0] }}"#,
        t.print()
    ))
    .unwrap();
    let model = EquationModel::new(&spec).unwrap();
    let mut f = [0.0; 2];
    model
        .evaluate(&[1.5, 0.7], &mut f, &mut [], &mut [])
        .unwrap();
    assert_eq!(f[0], -(1.5f64 * 1.5) - (A - 0.7));
    // 2^3^2 = 2^(3^2) is a real power (the exponent is no literal): exp(9 ln 2).
    let want = 512.0 + 1.5 + 2.0 * -0.7 + 1.5f64.powi(-2);
    assert!((f[1] - want).abs() < 1e-12 * want, "{} vs {want}", f[1]);
}
