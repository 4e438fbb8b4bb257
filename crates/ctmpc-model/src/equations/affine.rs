//! The control-affine split `x+ = f(x) + B_u(x) u + B_nu(x) nu` (paper eq. sys_dist_nom),
//! derived symbolically from the graph (issue 22 items 3 and 4).
//!
//! Every node reachable from the outputs is written as a linear form in the inputs and
//! exogenous inputs `w = (u, nu)`: `c_0(x) + sum_j c_j(x) w_j`, each coefficient a node of
//! the graph in `x` alone (or exactly zero). The rules are those of degree propagation:
//! a sum adds the forms, a product needs one factor free of `w`, a quotient a denominator
//! free of `w`, and a power or a function an argument free of `w`. Anything else is
//! refused with [`EquationError::NotAffine`]. The check is exact on the expression as
//! written (no sampling), and it is sound: a form it accepts is the expression,
//! identically on the whole box. An expression that is affine only after cancellation
//! (`(u + x)^2 - u^2 - 2*u*x`) is refused; expand it.

use std::collections::BTreeSet;

use super::error::{EquationError, NotAffineReason};
use super::graph::{Graph, Node, NodeId, Origin, UnOp};
use super::parse::BinOp;

/// A linear form `c_0 + sum_j c_j w_j` (coefficients `None` are exactly zero).
#[derive(Debug, Clone, Default)]
struct Lin {
    c0: Option<NodeId>,
    /// `(j, c_j)` sorted by `j`, no zero coefficient.
    w: Vec<(u32, NodeId)>,
}

/// The split of every output: `f`, then the coefficients of each `w_j`.
pub(crate) struct Split {
    /// `f_i(x)` for each output `i`.
    pub(crate) f: Vec<Option<NodeId>>,
    /// `coeff[i][j]`: the coefficient of `w_j` in output `i`.
    pub(crate) coeff: Vec<Vec<Option<NodeId>>>,
}

struct Splitter<'a> {
    g: &'a mut Graph,
    n: u32,
    names: &'a [String],
    memo: Vec<Option<Lin>>,
}

/// Split the outputs `outputs` of the graph, whose variables are `n` states followed by
/// `names.len() - n` inputs and exogenous inputs (all named in `names`).
pub(crate) fn split(
    g: &mut Graph,
    outputs: &[NodeId],
    n: usize,
    names: &[String],
) -> Result<Split, EquationError> {
    let reach = reachable(g, outputs);
    let mut s = Splitter {
        n: n as u32,
        names,
        memo: vec![None; g.nodes.len()],
        g,
    };
    // Operands come before their uses: one pass in index order over the reachable nodes.
    for id in 0..reach.len() {
        if reach[id] {
            let lin = s.node(id as NodeId)?;
            s.memo[id] = Some(lin);
        }
    }
    let nw = names.len() - n;
    let mut f = Vec::with_capacity(outputs.len());
    let mut coeff = Vec::with_capacity(outputs.len());
    for &o in outputs {
        let lin = s.memo[o as usize].clone().unwrap_or_default();
        f.push(lin.c0);
        let mut row = vec![None; nw];
        for (j, c) in lin.w {
            row[j as usize] = Some(c);
        }
        coeff.push(row);
    }
    Ok(Split { f, coeff })
}

/// Which nodes the outputs depend on.
pub(crate) fn reachable(g: &Graph, outputs: &[NodeId]) -> Vec<bool> {
    let mut seen = vec![false; g.nodes.len()];
    let mut stack: Vec<NodeId> = outputs.to_vec();
    while let Some(id) = stack.pop() {
        if std::mem::replace(&mut seen[id as usize], true) {
            continue;
        }
        match g.nodes[id as usize] {
            Node::Const(_) | Node::Var(_) => {}
            Node::Un(_, a) | Node::PowI(a, _) => stack.push(a),
            Node::Bin(_, a, b) => {
                stack.push(a);
                stack.push(b);
            }
        }
    }
    seen
}

impl Splitter<'_> {
    fn lin(&self, id: NodeId) -> &Lin {
        // Operands are reachable and earlier, so already split.
        static EMPTY: Lin = Lin {
            c0: None,
            w: Vec::new(),
        };
        self.memo[id as usize].as_ref().unwrap_or(&EMPTY)
    }

    fn refuse(&self, id: NodeId, parts: &[NodeId], reason: NotAffineReason) -> EquationError {
        let o = self.g.origin[id as usize];
        let mut vars = BTreeSet::new();
        for &p in parts {
            vars.extend(self.lin(p).w.iter().map(|(j, _)| *j));
        }
        let eq = &self.g.equations[o.eq];
        EquationError::NotAffine {
            equation: eq.label.clone(),
            column: o.start + 1,
            variables: vars
                .into_iter()
                .map(|j| self.names[(self.n + j) as usize].clone())
                .collect(),
            term: self.g.term(o),
            reason,
            text: eq.text.clone(),
        }
    }

    fn mul(
        &mut self,
        a: Option<NodeId>,
        b: Option<NodeId>,
        o: Origin,
    ) -> Result<Option<NodeId>, EquationError> {
        match (a, b) {
            (Some(a), Some(b)) => Ok(Some(self.g.bin(BinOp::Mul, a, b, o, o)?)),
            _ => Ok(None),
        }
    }

    fn add(
        &mut self,
        op: BinOp,
        a: Option<NodeId>,
        b: Option<NodeId>,
        o: Origin,
    ) -> Result<Option<NodeId>, EquationError> {
        Ok(match (a, b) {
            (Some(a), Some(b)) => Some(self.g.bin(op, a, b, o, o)?),
            (Some(a), None) => Some(a),
            (None, Some(b)) if op == BinOp::Sub => Some(self.g.un(UnOp::Neg, b, o, o)?),
            (None, b) => b,
        })
    }

    /// `scale * form` for a `w`-free `scale`.
    fn scale(
        &mut self,
        scale: Option<NodeId>,
        form: &Lin,
        o: Origin,
    ) -> Result<Lin, EquationError> {
        let mut out = Lin {
            c0: self.mul(scale, form.c0, o)?,
            w: Vec::new(),
        };
        for &(j, c) in &form.w {
            if let Some(c) = self.mul(scale, Some(c), o)? {
                out.w.push((j, c));
            }
        }
        Ok(out)
    }

    fn node(&mut self, id: NodeId) -> Result<Lin, EquationError> {
        let o = self.g.origin[id as usize];
        Ok(match self.g.nodes[id as usize] {
            Node::Const(c) => Lin {
                c0: (c != 0.0).then_some(id),
                w: Vec::new(),
            },
            Node::Var(i) if i < self.n => Lin {
                c0: Some(id),
                w: Vec::new(),
            },
            Node::Var(i) => {
                let one = self.g.konst(1.0, o)?;
                Lin {
                    c0: None,
                    w: vec![(i - self.n, one)],
                }
            }
            Node::Un(op, a) => {
                let la = self.lin(a).clone();
                if la.w.is_empty() {
                    return Ok(Lin {
                        c0: Some(id),
                        w: Vec::new(),
                    });
                }
                match op {
                    UnOp::Neg => {
                        let mut out = Lin {
                            c0: None,
                            w: Vec::new(),
                        };
                        if let Some(c) = la.c0 {
                            out.c0 = Some(self.g.un(UnOp::Neg, c, o, o)?);
                        }
                        for &(j, c) in &la.w {
                            out.w.push((j, self.g.un(UnOp::Neg, c, o, o)?));
                        }
                        out
                    }
                    UnOp::F(_) => {
                        return Err(self.refuse(id, &[a], NotAffineReason::InsideFunction));
                    }
                }
            }
            Node::PowI(a, _) => {
                if !self.lin(a).w.is_empty() {
                    return Err(self.refuse(id, &[a], NotAffineReason::Power));
                }
                Lin {
                    c0: Some(id),
                    w: Vec::new(),
                }
            }
            Node::Bin(op, a, b) => {
                let (la, lb) = (self.lin(a).clone(), self.lin(b).clone());
                if la.w.is_empty() && lb.w.is_empty() {
                    return Ok(Lin {
                        c0: Some(id),
                        w: Vec::new(),
                    });
                }
                match op {
                    BinOp::Add | BinOp::Sub => {
                        let c0 = self.add(op, la.c0, lb.c0, o)?;
                        let mut w = Vec::new();
                        let (mut i, mut j) = (0, 0);
                        while i < la.w.len() || j < lb.w.len() {
                            let ka = la.w.get(i).map_or(u32::MAX, |t| t.0);
                            let kb = lb.w.get(j).map_or(u32::MAX, |t| t.0);
                            let k = ka.min(kb);
                            let ca = (ka == k).then(|| la.w[i].1);
                            let cb = (kb == k).then(|| lb.w[j].1);
                            i += usize::from(ka == k);
                            j += usize::from(kb == k);
                            if let Some(c) = self.add(op, ca, cb, o)? {
                                if self.g.constant(c) != Some(0.0) {
                                    w.push((k, c));
                                }
                            }
                        }
                        Lin { c0, w }
                    }
                    BinOp::Mul if la.w.is_empty() => self.scale(la.c0, &lb, o)?,
                    BinOp::Mul if lb.w.is_empty() => self.scale(lb.c0, &la, o)?,
                    BinOp::Mul => {
                        return Err(self.refuse(id, &[a, b], NotAffineReason::Product));
                    }
                    BinOp::Div if lb.w.is_empty() => {
                        let Some(den) = lb.c0 else {
                            return Err(self.refuse(id, &[b], NotAffineReason::Denominator));
                        };
                        let mut out = Lin {
                            c0: match la.c0 {
                                Some(c) => Some(self.g.bin(BinOp::Div, c, den, o, o)?),
                                None => None,
                            },
                            w: Vec::new(),
                        };
                        for &(j, c) in &la.w {
                            out.w.push((j, self.g.bin(BinOp::Div, c, den, o, o)?));
                        }
                        out
                    }
                    BinOp::Div => {
                        return Err(self.refuse(id, &[b], NotAffineReason::Denominator));
                    }
                }
            }
        })
    }
}
