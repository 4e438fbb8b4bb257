//! Plants written as equations (issue 22): a model given as text, checked, parsed once
//! into a tape and evaluated over every scalar of the crate.
//!
//! An [`EquationSpec`] holds the keys of a scenario file's `[plant.equations]` table:
//!
//! ```toml
//! name = "van_de_vusse"
//! time = "continuous"       # "continuous": `rhs` gives dx/dt; "discrete": `next` gives x+
//! dt = 0.002                # sample time (continuous only)
//! integrator = "euler"      # x+ = x + dt*rhs, affine in (u, nu)
//! states = ["cA", "cB"]
//! inputs = ["D"]
//! exogenous = ["dcA"]
//! parameters = { k1 = 50.0, k2 = 100.0, k3 = 10.0, cA_in = 10.0, D0 = 25.0 }
//! define = ["r1 = k1*cA", "r3 = k3*cA^2"]   # in order; each may use the ones before it
//! rhs = ["-r1 - r3 + D*(cA_in - cA) + D0*dcA", "r1 - k2*cB - D*cB"]
//!
//! [box]                     # every state, input and exogenous input needs [lo, hi]
//! cA = [1.5, 4.0]
//! cB = [0.6, 1.3]
//! D = [10.0, 50.0]
//! dcA = [-0.5, 0.5]
//! ```
//!
//! **Language.** Numbers (`1`, `2.5`, `1e-3`), names, `+ - * / ^`, unary minus,
//! parentheses, `exp ln sqrt sin cos tanh` and `pi`. `x^k` with an integer literal `k`
//! (also `x^-k`) is an integer power, sharp in interval arithmetic; any other power `a^b`
//! is `exp(b ln a)` and needs `a > 0` on the box. Nothing that branches (`abs`, `min`,
//! `max`, comparisons, ...): the proof encloses smooth straight-line code only.
//!
//! **What is built** ([`EquationModel::new`]), after every check of item 4 (each an
//! [`EquationError`] naming the equation, the column and what to change):
//! 1. the expression graph of all equations, each subexpression once (hash-consing),
//!    parameters and constant subexpressions folded in `f64`, with the enclosure of every
//!    node on the box (the domain checks);
//! 2. for `time = "continuous"`, explicit Euler `x+ = x + dt rhs(x, u, nu)`; for
//!    `"discrete"`, `x+ = next(x, u, nu)`;
//! 3. the control-affine split `x+ = f(x) + B_u(x) u + B_nu(x) nu` of paper eq.
//!    sys_dist_nom, derived symbolically from the graph (never sampled, never typed by the
//!    user; a term that is not affine is refused);
//! 4. tapes (straight-line code) for `(f, B_u, B_nu)` together and for each alone, run
//!    over any [`Real`] scalar with a fixed-capacity stack scratch (no heap
//!    allocation per evaluation).
//!
//! [`EquationPlant<N, M, P>`] is the checked conversion to a [`Plant`](crate::Plant) of
//! fixed shape.
//!
//! # Example
//! ```
//! use ctmpc_model::{EquationPlant, Plant};
//! use nalgebra::vector;
//! let plant: EquationPlant<2, 1, 1> = EquationPlant::from_toml(r#"
//!     name = "lv"
//!     time = "discrete"
//!     states = ["x1", "x2"]
//!     inputs = ["u"]
//!     exogenous = ["nu"]
//!     parameters = { tau = 0.1, alpha = 1.0, beta = 0.001 }
//!     next = ["x1 + tau*(alpha + beta)*x1 - tau*alpha*x1*x2 + u + nu",
//!             "x2 + tau*(beta - alpha)*x2 + tau*alpha*x1*x2"]
//!     box = { x1 = [0.1, 2.0], x2 = [0.1, 2.0], u = [-1.0, 1.0], nu = [-0.5, 0.5] }
//! "#).unwrap();
//! let jac = plant.jacobians(&vector![1.0, 1.0], &vector![0.0], &vector![0.0]);
//! assert_eq!(jac.b_u[(0, 0)], 1.0);
//! ```

mod affine;
mod error;
mod graph;
mod names;
mod parse;
mod plant;
mod tape;
#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

pub use error::{DomainKind, EquationError, NotAffineReason};
pub use plant::EquationPlant;
pub use tape::MAX_SLOTS;

use error::Where;
use graph::{Equation, Graph, NodeId, Origin};
use names::{Lowering, Scope, Sym};
use parse::BinOp;
use tape::Program;

use crate::{Interval, Real};

/// Whether the equations give `dx/dt` or `x+`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeKind {
    /// `rhs` gives `dx/dt`, discretised with sample time `dt` by `integrator`.
    Continuous,
    /// `next` gives `x+` directly.
    Discrete,
}

/// A plant written as equations: the keys of a scenario file's `[plant.equations]` table
/// (issue 22 item 1), see the [module documentation](self).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EquationSpec {
    /// A short name for reports and files.
    pub name: String,
    /// `continuous` (with `dt`, `integrator`, `rhs`) or `discrete` (with `next`).
    pub time: TimeKind,
    /// The sample time (continuous only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// The integrator (continuous only): `euler`, the default and the only one that keeps
    /// the step control-affine.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub integrator: Option<String>,
    /// The state names, in the order of every state vector.
    pub states: Vec<String>,
    /// The input names, in the order of every input vector.
    #[serde(default)]
    pub inputs: Vec<String>,
    /// The exogenous-input names, in the order of every exogenous vector.
    #[serde(default)]
    pub exogenous: Vec<String>,
    /// Named constants.
    #[serde(default)]
    pub parameters: BTreeMap<String, f64>,
    /// Definitions `name = expression`, in order; each may use the ones before it.
    #[serde(default)]
    pub define: Vec<String>,
    /// `dx/dt`, one expression per state (continuous).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rhs: Option<Vec<String>>,
    /// `x+`, one expression per state (discrete).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub next: Option<Vec<String>>,
    /// `[lo, hi]` of every state, input and exogenous input.
    #[serde(default, rename = "box")]
    pub bounds: BTreeMap<String, Vec<f64>>,
}

impl EquationSpec {
    /// Read a spec from TOML text holding the table's keys.
    ///
    /// # Errors
    /// [`EquationError::Toml`] with the deserialiser's message (an unknown key, a missing
    /// key or a value of the wrong type).
    pub fn from_toml(text: &str) -> Result<Self, EquationError> {
        toml::from_str(text).map_err(|e| EquationError::Toml(e.to_string()))
    }
}

/// A checked plant of equations with its shape `(n, m, p)` known at run time: the tapes of
/// `(f, B_u, B_nu)`, names, boxes and a stable identity. Build with
/// [`EquationModel::new`]; convert to a fixed-shape [`Plant`](crate::Plant) with
/// [`EquationModel::into_plant`].
#[derive(Debug, Clone, PartialEq)]
pub struct EquationModel {
    spec: EquationSpec,
    n: usize,
    m: usize,
    p: usize,
    bounds: Vec<[f64; 2]>,
    /// `f`, then `B_u` row by row, then `B_nu` row by row.
    full: Program,
    drift: Program,
    input: Program,
    exogenous: Program,
    identity: String,
}

/// Check a variable list's names and add them to the scope.
fn add_names(
    scope: &mut Scope,
    list: &'static str,
    kind: &str,
    names: &[String],
    first: usize,
) -> Result<(), EquationError> {
    for (i, name) in names.iter().enumerate() {
        scope.add(
            list,
            name,
            Sym::Var((first + i) as u32),
            format!("{kind} {name}"),
        )?;
    }
    Ok(())
}

impl EquationModel {
    /// Check and build a model (see the [module documentation](self) for the stages).
    ///
    /// # Errors
    /// Every check of issue 22 item 4, as an [`EquationError`]: an empty name or state
    /// list, invalid or duplicate names, a non-finite parameter, `time`/`dt`/`integrator`
    /// that do not fit ([`EquationError::Time`], [`EquationError::Integrator`]), the
    /// equation count, missing, empty or unknown box entries, parse errors, unknown names,
    /// branching functions, definitions used before they are defined, the domain on the
    /// box, terms that are not control-affine, and a model too large for the stack scratch.
    pub fn new(spec: &EquationSpec) -> Result<Self, EquationError> {
        if spec.name.trim().is_empty() {
            return Err(EquationError::Empty(
                "`name` is empty; give the plant a short name for reports and files".into(),
            ));
        }
        if spec.states.is_empty() {
            return Err(EquationError::Empty(
                "`states` is empty; list the state names".into(),
            ));
        }
        let (n, m, p) = (spec.states.len(), spec.inputs.len(), spec.exogenous.len());
        let mut scope = Scope::new();
        add_names(&mut scope, "states", "the state", &spec.states, 0)?;
        add_names(&mut scope, "inputs", "the input", &spec.inputs, n)?;
        add_names(
            &mut scope,
            "exogenous",
            "the exogenous input",
            &spec.exogenous,
            n + m,
        )?;
        for (name, &value) in &spec.parameters {
            if !value.is_finite() {
                return Err(EquationError::InvalidParameter {
                    name: name.clone(),
                    value,
                });
            }
            scope.add(
                "parameters",
                name,
                Sym::Param(value),
                format!("the parameter {name}"),
            )?;
        }
        let (key, equations) = time_and_equations(spec)?;
        if equations.len() != n {
            return Err(EquationError::EquationCount {
                key,
                got: equations.len(),
                states: n,
            });
        }
        let var_names: Vec<String> = spec
            .states
            .iter()
            .chain(&spec.inputs)
            .chain(&spec.exogenous)
            .cloned()
            .collect();
        let bounds = read_boxes(spec, &var_names, n, m)?;

        // Parse every equation (definitions first, so their names are known).
        let mut texts = Vec::new();
        let mut defines = Vec::new();
        for (i, text) in spec.define.iter().enumerate() {
            let at = Where {
                label: format!("define[{i}]"),
            };
            let (name, _, expr) = parse::parse_definition(text, &at)?;
            scope.add(
                "define",
                &name,
                Sym::Define(i),
                format!("the definition define[{i}]"),
            )?;
            texts.push(Equation {
                label: at.label,
                text: text.clone(),
            });
            defines.push(expr);
        }
        let mut exprs = Vec::new();
        for (i, text) in equations.iter().enumerate() {
            let at = Where {
                label: format!("{key}[{i}]"),
            };
            exprs.push(parse::parse_expr(text, &at)?);
            texts.push(Equation {
                label: at.label,
                text: text.clone(),
            });
        }
        let var_box = bounds.iter().map(|b| Interval::new(b[0], b[1])).collect();
        let mut graph = Graph::new(var_box, texts);
        let mut lowering = Lowering {
            graph: &mut graph,
            scope: &scope,
            defines: vec![None; defines.len()],
        };
        for (i, e) in defines.iter().enumerate() {
            let id = lowering.lower(i, e)?;
            lowering.defines[i] = Some(id);
        }
        let mut outputs: Vec<NodeId> = Vec::with_capacity(n);
        for (i, e) in exprs.iter().enumerate() {
            let eq = defines.len() + i;
            let rhs = lowering.lower(eq, e)?;
            let next = match spec.dt {
                Some(dt) if spec.time == TimeKind::Continuous => {
                    // Explicit Euler: x+ = x + dt * rhs.
                    let o = Origin {
                        eq,
                        start: 0,
                        end: e.end,
                    };
                    let x = lowering.graph.var(i as u32, o)?;
                    let h = lowering.graph.konst(dt, o)?;
                    let step = lowering.graph.bin(BinOp::Mul, h, rhs, o, o)?;
                    lowering.graph.bin(BinOp::Add, x, step, o, o)?
                }
                _ => rhs,
            };
            outputs.push(next);
        }
        let split = affine::split(&mut graph, &outputs, n, &var_names)?;
        let bu = |i: usize, j: usize| split.coeff[i][j];
        let bnu = |i: usize, j: usize| split.coeff[i][m + j];
        let f: Vec<Option<NodeId>> = split.f.clone();
        let b_u: Vec<Option<NodeId>> = (0..n).flat_map(|i| (0..m).map(move |j| bu(i, j))).collect();
        let b_nu: Vec<Option<NodeId>> = (0..n)
            .flat_map(|i| (0..p).map(move |j| bnu(i, j)))
            .collect();
        let all: Vec<Option<NodeId>> = f.iter().chain(&b_u).chain(&b_nu).copied().collect();
        Ok(Self {
            full: Program::build(&graph, &all)?,
            drift: Program::build(&graph, &f)?,
            input: Program::build(&graph, &b_u)?,
            exogenous: Program::build(&graph, &b_nu)?,
            identity: identity(spec),
            spec: spec.clone(),
            n,
            m,
            p,
            bounds,
        })
    }

    /// Read TOML text holding the table's keys and build the model.
    ///
    /// # Errors
    /// [`EquationError::Toml`], then as [`EquationModel::new`].
    pub fn from_toml(text: &str) -> Result<Self, EquationError> {
        Self::new(&EquationSpec::from_toml(text)?)
    }

    /// The shape `(n, m, p)`: states, inputs, exogenous inputs.
    pub fn shape(&self) -> (usize, usize, usize) {
        (self.n, self.m, self.p)
    }

    /// The spec the model was built from.
    pub fn spec(&self) -> &EquationSpec {
        &self.spec
    }

    /// The plant's name.
    pub fn name(&self) -> &str {
        &self.spec.name
    }

    /// The box `[lo, hi]` of every variable: states, then inputs, then exogenous inputs.
    pub fn bounds(&self) -> &[[f64; 2]] {
        &self.bounds
    }

    /// A canonical text of everything that defines the plant (name, time, `dt`, names,
    /// parameters and boxes as exact bit patterns, equations verbatim): two models with
    /// different identities may be different plants, two with the same identity are the
    /// same plant. The metric proof's plant fingerprint includes it.
    pub fn identity(&self) -> &str {
        &self.identity
    }

    /// The sizes of the tape of `(f, B_u, B_nu)`: instructions and slots (the
    /// intermediate values live at once, at most [`MAX_SLOTS`]).
    pub fn tape_size(&self) -> (usize, usize) {
        (self.full.len(), self.full.slots())
    }

    /// `f(x)`, `B_u(x)` and `B_nu(x)` (both row-major, `n x m` and `n x p`) at the states
    /// `x`, over any scalar. Allocation-free.
    ///
    /// # Errors
    /// [`EquationError::Length`] when a slice does not have the model's size.
    pub fn evaluate<T: Real>(
        &self,
        x: &[T],
        f: &mut [T],
        b_u: &mut [T],
        b_nu: &mut [T],
    ) -> Result<(), EquationError> {
        let (n, m, p) = self.shape();
        for (what, got, expected, per) in [
            ("x", x.len(), n, "state"),
            ("f", f.len(), n, "state"),
            ("b_u", b_u.len(), n * m, "state and input (row-major)"),
            (
                "b_nu",
                b_nu.len(),
                n * p,
                "state and exogenous input (row-major)",
            ),
        ] {
            if got != expected {
                return Err(EquationError::Length {
                    what,
                    expected,
                    got,
                    per,
                });
            }
        }
        self.full.run(x, |k, v| {
            if k < n {
                f[k] = v;
            } else if k < n + n * m {
                b_u[k - n] = v;
            } else {
                b_nu[k - n - n * m] = v;
            }
        });
        Ok(())
    }

    /// The fixed-shape plant.
    ///
    /// # Errors
    /// [`EquationError::Shape`] when `(N, M, P)` is not [`EquationModel::shape`].
    pub fn into_plant<const N: usize, const M: usize, const P: usize>(
        self,
    ) -> Result<EquationPlant<N, M, P>, EquationError> {
        EquationPlant::new(self)
    }
}

/// Check `time`, `dt`, `integrator`, `rhs`, `next`; the key and the equations.
fn time_and_equations(spec: &EquationSpec) -> Result<(&'static str, &[String]), EquationError> {
    match spec.time {
        TimeKind::Continuous => {
            if spec.next.is_some() {
                return Err(EquationError::Time("time = \"continuous\" takes `rhs` (dx/dt), not `next`; use time = \"discrete\" for a map x+ = next".into()));
            }
            let Some(rhs) = &spec.rhs else {
                return Err(EquationError::Time(
                    "time = \"continuous\" needs `rhs`, one expression dx/dt per state".into(),
                ));
            };
            match spec.dt {
                Some(dt) if dt.is_finite() && dt > 0.0 => {}
                Some(dt) => {
                    return Err(EquationError::Time(format!(
                        "dt = {dt}: the sample time must be a finite number > 0"
                    )));
                }
                None => {
                    return Err(EquationError::Time(
                        "time = \"continuous\" needs `dt`, the sample time (> 0)".into(),
                    ))
                }
            }
            match spec.integrator.as_deref() {
                None | Some("euler") => {}
                Some(other) => return Err(EquationError::Integrator(other.to_string())),
            }
            Ok(("rhs", rhs))
        }
        TimeKind::Discrete => {
            if spec.rhs.is_some() {
                return Err(EquationError::Time("time = \"discrete\" takes `next` (x+), not `rhs`; use time = \"continuous\" with `dt` for dx/dt".into()));
            }
            if spec.dt.is_some() || spec.integrator.is_some() {
                return Err(EquationError::Time("time = \"discrete\" has no `dt` or `integrator` (`next` is the step already); remove them".into()));
            }
            let Some(next) = &spec.next else {
                return Err(EquationError::Time(
                    "time = \"discrete\" needs `next`, one expression x+ per state".into(),
                ));
            };
            Ok(("next", next))
        }
    }
}

/// The box of every variable, checked.
fn read_boxes(
    spec: &EquationSpec,
    names: &[String],
    n: usize,
    m: usize,
) -> Result<Vec<[f64; 2]>, EquationError> {
    for key in spec.bounds.keys() {
        if !names.contains(key) {
            return Err(EquationError::UnknownBoxEntry {
                name: key.clone(),
                nearest: names::nearest(key, names.iter().map(String::as_str)),
            });
        }
    }
    names
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let kind = if i < n {
                "state"
            } else if i < n + m {
                "input"
            } else {
                "exogenous input"
            };
            let b = spec
                .bounds
                .get(name)
                .ok_or_else(|| EquationError::MissingBox {
                    kind,
                    name: name.clone(),
                })?;
            let bad = |reason| EquationError::InvalidBox {
                name: name.clone(),
                got: format!("{b:?}"),
                reason,
            };
            match b.as_slice() {
                [lo, hi] if !(lo.is_finite() && hi.is_finite()) => {
                    Err(bad("both ends must be finite numbers"))
                }
                [lo, hi] if lo > hi => {
                    Err(bad("it is empty (lo > hi); write [lo, hi] with lo <= hi"))
                }
                [lo, hi] => Ok([*lo, *hi]),
                _ => Err(bad("a box is two numbers [lo, hi]")),
            }
        })
        .collect()
}

/// The canonical identity text of a spec (see [`EquationModel::identity`]).
fn identity(spec: &EquationSpec) -> String {
    let mut s = String::from("ctmpc-equations/1\n");
    let mut line = |key: &str, values: &mut dyn Iterator<Item = String>| {
        let _ = write!(s, "{key}");
        for v in values {
            let _ = write!(s, "\u{1f}{v}");
        }
        s.push('\n');
    };
    let bits = |v: f64| format!("{:016x}", v.to_bits());
    line("name", &mut std::iter::once(spec.name.clone()));
    line("time", &mut std::iter::once(format!("{:?}", spec.time)));
    line("dt", &mut spec.dt.map(bits).into_iter());
    line("integrator", &mut spec.integrator.clone().into_iter());
    line("states", &mut spec.states.iter().cloned());
    line("inputs", &mut spec.inputs.iter().cloned());
    line("exogenous", &mut spec.exogenous.iter().cloned());
    line(
        "parameters",
        &mut spec
            .parameters
            .iter()
            .map(|(k, v)| format!("{k}={}", bits(*v))),
    );
    line("define", &mut spec.define.iter().cloned());
    line("rhs", &mut spec.rhs.iter().flatten().cloned());
    line("next", &mut spec.next.iter().flatten().cloned());
    line(
        "box",
        &mut spec.bounds.iter().map(|(k, v)| {
            format!(
                "{k}={}",
                v.iter().map(|x| bits(*x)).collect::<Vec<_>>().join(",")
            )
        }),
    );
    s
}
