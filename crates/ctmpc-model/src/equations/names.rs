//! Names and their checks (issue 22 item 4): valid and unique names, the nearest known
//! name for an unknown one, definitions in order, and the lowering of a parsed equation
//! into the expression graph.

use std::collections::HashMap;

use super::error::EquationError;
use super::graph::{Graph, NodeId, Origin, UnOp};
use super::parse::{BinOp, Expr, ExprKind, Func, BRANCHING, FUNCTIONS};

/// What a name stands for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Sym {
    /// A state, input or exogenous input (index into `(x, u, nu)`).
    Var(u32),
    /// A parameter's value.
    Param(f64),
    /// The definition `define[i]`.
    Define(usize),
    /// The constant pi.
    Pi,
    /// A function name (never a value; the parser reads it only as a call).
    Reserved,
}

/// The names of a model and what each stands for.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scope {
    map: HashMap<String, (Sym, String)>,
    order: Vec<String>,
}

/// Is `name` an identifier of the language?
pub(crate) fn is_identifier(name: &str) -> bool {
    let mut chars = name.chars();
    chars.next().is_some_and(|c| c.is_alphabetic() || c == '_')
        && chars.all(|c| c.is_alphanumeric() || c == '_')
}

impl Scope {
    /// A scope holding the reserved names (`pi`, the functions and the refused branching
    /// functions).
    pub(crate) fn new() -> Self {
        let mut s = Self::default();
        s.map
            .insert("pi".into(), (Sym::Pi, "the constant pi".into()));
        for f in FUNCTIONS {
            s.map
                .insert(f.into(), (Sym::Reserved, format!("the function {f}")));
        }
        for f in BRANCHING {
            s.map.insert(
                f.into(),
                (Sym::Reserved, format!("the refused branching function {f}")),
            );
        }
        s.order.push("pi".into());
        s
    }

    /// Add a name; `what` describes it for the duplicate error (`the state cA`).
    pub(crate) fn add(
        &mut self,
        list: &'static str,
        name: &str,
        sym: Sym,
        what: String,
    ) -> Result<(), EquationError> {
        if !is_identifier(name) {
            return Err(EquationError::InvalidName {
                list,
                name: name.into(),
            });
        }
        if let Some((_, first)) = self.map.get(name) {
            return Err(EquationError::DuplicateName {
                name: name.into(),
                first: first.clone(),
                second: what,
            });
        }
        self.map.insert(name.into(), (sym, what));
        self.order.push(name.into());
        Ok(())
    }

    fn get(&self, name: &str) -> Option<Sym> {
        self.map.get(name).map(|(s, _)| *s)
    }

    /// The known names, in the order they were added (`pi` first).
    pub(crate) fn names(&self) -> impl Iterator<Item = &str> {
        self.order.iter().map(String::as_str)
    }
}

/// The Levenshtein distance between two names.
fn distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur.push(sub.min(prev[j + 1] + 1).min(cur[j] + 1));
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The known name nearest to `name` (smallest edit distance, the first on a tie).
///
/// A name equal but for case counts as nearer than any other at the same distance.
pub(crate) fn nearest<'a>(name: &str, known: impl Iterator<Item = &'a str>) -> Option<String> {
    let lower = name.to_lowercase();
    known
        .map(|k| (distance(name, k), k.to_lowercase() != lower, k))
        .min_by_key(|(d, case, _)| (*d, *case))
        .map(|(_, _, k)| k.to_string())
}

/// Lowers parsed equations into the graph, resolving names.
pub(crate) struct Lowering<'a> {
    pub(crate) graph: &'a mut Graph,
    pub(crate) scope: &'a Scope,
    /// The nodes of the definitions lowered so far (`None`: not yet defined).
    pub(crate) defines: Vec<Option<NodeId>>,
}

impl Lowering<'_> {
    fn origin(eq: usize, e: &Expr) -> Origin {
        Origin {
            eq,
            start: e.start,
            end: e.end,
        }
    }

    /// Lower `e`, written in equation `eq` of the graph.
    pub(crate) fn lower(&mut self, eq: usize, e: &Expr) -> Result<NodeId, EquationError> {
        let o = Self::origin(eq, e);
        match &e.kind {
            ExprKind::Num(v, _) => self.graph.konst(*v, o),
            ExprKind::Name(name) => match self.scope.get(name) {
                Some(Sym::Var(i)) => self.graph.var(i, o),
                Some(Sym::Param(v)) => self.graph.konst(v, o),
                Some(Sym::Pi) => self.graph.konst(std::f64::consts::PI, o),
                Some(Sym::Define(j)) => match self.defines.get(j).copied().flatten() {
                    Some(id) => Ok(id),
                    None => {
                        let q = &self.graph.equations[eq];
                        Err(EquationError::UsedBeforeDefined {
                            equation: q.label.clone(),
                            column: e.start + 1,
                            name: name.clone(),
                            defined_at: j,
                            text: q.text.clone(),
                        })
                    }
                },
                None | Some(Sym::Reserved) => {
                    let q = &self.graph.equations[eq];
                    Err(EquationError::UnknownName {
                        equation: q.label.clone(),
                        column: e.start + 1,
                        name: name.clone(),
                        nearest: nearest(name, self.scope.names()),
                        text: q.text.clone(),
                    })
                }
            },
            ExprKind::Neg(a) => {
                let x = self.lower(eq, a)?;
                self.graph.un(UnOp::Neg, x, o, Self::origin(eq, a))
            }
            ExprKind::Call(f, a) => {
                let x = self.lower(eq, a)?;
                self.graph.un(UnOp::F(*f), x, o, Self::origin(eq, a))
            }
            ExprKind::Bin(op, a, b) => {
                let x = self.lower(eq, a)?;
                let y = self.lower(eq, b)?;
                self.graph.bin(*op, x, y, o, Self::origin(eq, b))
            }
            ExprKind::Pow(a, b) => {
                let x = self.lower(eq, a)?;
                let base = Self::origin(eq, a);
                if let Some(k) = b.integer_literal() {
                    return self.graph.powi(x, k, o, base);
                }
                // a^b = exp(b ln a), a > 0.
                let y = self.lower(eq, b)?;
                let ln = self.graph.ln_of_base(x, o, base)?;
                let prod = self.graph.bin(BinOp::Mul, y, ln, o, o)?;
                self.graph.un(UnOp::F(Func::Exp), prod, o, o)
            }
        }
    }
}
