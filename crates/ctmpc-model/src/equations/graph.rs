//! The expression graph: every subexpression of every equation once (hash-consing), with
//! constants folded in `f64` and the enclosure of every node on the box in outward-rounded
//! interval arithmetic. The domain checks of issue 22 item 4 run here, as each node is
//! built: a denominator whose enclosure contains 0, `ln` or a real power of an argument
//! that can reach `<= 0`, `sqrt` of one that can reach `<= 0` (its derivative is unbounded
//! at 0), or a value that can overflow.

use std::collections::HashMap;

use num_dual::DualNum;

use super::error::{DomainKind, EquationError};
use super::parse::{BinOp, Func};
use crate::Interval;

/// The index of a node of the graph.
pub(crate) type NodeId = u32;

/// A unary operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum UnOp {
    Neg,
    F(Func),
}

/// A node: a constant, a variable (state, input or exogenous input, in that order) or an
/// operation on earlier nodes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Node {
    Const(f64),
    Var(u32),
    Un(UnOp, NodeId),
    Bin(BinOp, NodeId, NodeId),
    PowI(NodeId, i32),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Key {
    Const(u64),
    Var(u32),
    Un(UnOp, NodeId),
    Bin(BinOp, NodeId, NodeId),
    PowI(NodeId, i32),
}

/// Where a node was first written: the equation (an index into [`Graph::equations`]) and
/// the columns `[start, end)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Origin {
    pub(crate) eq: usize,
    pub(crate) start: usize,
    pub(crate) end: usize,
}

/// One equation's label (`rhs[1]`) and text.
#[derive(Debug, Clone)]
pub(crate) struct Equation {
    pub(crate) label: String,
    pub(crate) text: String,
}

/// The hash-consed expression graph. Nodes are in topological order (operands first).
#[derive(Debug, Clone)]
pub(crate) struct Graph {
    pub(crate) nodes: Vec<Node>,
    pub(crate) enclosure: Vec<Interval>,
    pub(crate) origin: Vec<Origin>,
    pub(crate) equations: Vec<Equation>,
    /// The box of each variable.
    var_box: Vec<Interval>,
    map: HashMap<Key, NodeId>,
}

impl Graph {
    /// A graph over variables with the given boxes.
    pub(crate) fn new(var_box: Vec<Interval>, equations: Vec<Equation>) -> Self {
        Self {
            nodes: Vec::new(),
            enclosure: Vec::new(),
            origin: Vec::new(),
            equations,
            var_box,
            map: HashMap::new(),
        }
    }

    /// The text of the columns `[start, end)` of an equation.
    pub(crate) fn term(&self, o: Origin) -> String {
        self.equations[o.eq]
            .text
            .chars()
            .skip(o.start)
            .take(o.end.saturating_sub(o.start))
            .collect()
    }

    pub(crate) fn constant(&self, id: NodeId) -> Option<f64> {
        match self.nodes[id as usize] {
            Node::Const(c) => Some(c),
            _ => None,
        }
    }

    fn insert(
        &mut self,
        node: Node,
        enclosure: Interval,
        origin: Origin,
    ) -> Result<NodeId, EquationError> {
        let key = match node {
            Node::Const(c) => Key::Const((c + 0.0).to_bits()),
            Node::Var(i) => Key::Var(i),
            Node::Un(op, a) => Key::Un(op, a),
            Node::Bin(op, a, b) => Key::Bin(op, a, b),
            Node::PowI(a, k) => Key::PowI(a, k),
        };
        if let Some(&id) = self.map.get(&key) {
            return Ok(id);
        }
        if !enclosure.is_finite() || enclosure.is_nai() {
            return Err(self.domain_error(origin, DomainKind::Overflow, enclosure));
        }
        let id = NodeId::try_from(self.nodes.len()).map_err(|_| EquationError::TooLarge {
            needed: self.nodes.len(),
            max: u32::MAX as usize,
        })?;
        self.nodes.push(node);
        self.enclosure.push(enclosure);
        self.origin.push(origin);
        self.map.insert(key, id);
        Ok(id)
    }

    fn domain_error(&self, o: Origin, kind: DomainKind, e: Interval) -> EquationError {
        let eq = &self.equations[o.eq];
        EquationError::Domain {
            equation: eq.label.clone(),
            column: o.start + 1,
            kind,
            term: self.term(o),
            lo: e.lo(),
            hi: e.hi(),
            text: eq.text.clone(),
        }
    }

    /// Check the requirement `kind` of the argument `a` (written at `o`) on the box.
    fn require(&self, a: NodeId, kind: DomainKind, o: Origin) -> Result<(), EquationError> {
        let e = self.enclosure[a as usize];
        let constant = self.constant(a).is_some();
        let ok = match kind {
            DomainKind::Denominator | DomainKind::NegativePower => !e.contains(0.0),
            DomainKind::Ln | DomainKind::RealPower => e.lo() > 0.0,
            // A constant's derivative is not needed: sqrt(0) is fine there.
            DomainKind::Sqrt => e.lo() > 0.0 || (constant && e.lo() >= 0.0),
            DomainKind::Overflow => e.is_finite() && !e.is_nai(),
        };
        if ok {
            Ok(())
        } else {
            Err(self.domain_error(o, kind, e))
        }
    }

    pub(crate) fn konst(&mut self, c: f64, o: Origin) -> Result<NodeId, EquationError> {
        self.insert(Node::Const(c), Interval::point(c), o)
    }

    pub(crate) fn var(&mut self, i: u32, o: Origin) -> Result<NodeId, EquationError> {
        let e = self.var_box[i as usize];
        self.insert(Node::Var(i), e, o)
    }

    /// `op(a)`, written at `o`, with the argument written at `arg`.
    pub(crate) fn un(
        &mut self,
        op: UnOp,
        a: NodeId,
        o: Origin,
        arg: Origin,
    ) -> Result<NodeId, EquationError> {
        match op {
            UnOp::F(Func::Ln) => self.require(a, DomainKind::Ln, arg)?,
            UnOp::F(Func::Sqrt) => self.require(a, DomainKind::Sqrt, arg)?,
            _ => {}
        }
        if let Some(c) = self.constant(a) {
            return self.konst(apply_un(op, c), o);
        }
        if let (UnOp::Neg, Node::Un(UnOp::Neg, inner)) = (op, self.nodes[a as usize]) {
            return Ok(inner);
        }
        let e = apply_un(op, self.enclosure[a as usize]);
        self.insert(Node::Un(op, a), e, o)
    }

    /// `ln(a)` for the real power `a^b`: the requirement names the power.
    pub(crate) fn ln_of_base(
        &mut self,
        a: NodeId,
        o: Origin,
        base: Origin,
    ) -> Result<NodeId, EquationError> {
        self.require(a, DomainKind::RealPower, base)?;
        self.un(UnOp::F(Func::Ln), a, o, base)
    }

    /// `a op b`, written at `o`, with the denominator (for `/`) written at `den`.
    pub(crate) fn bin(
        &mut self,
        op: BinOp,
        a: NodeId,
        b: NodeId,
        o: Origin,
        den: Origin,
    ) -> Result<NodeId, EquationError> {
        if op == BinOp::Div {
            self.require(b, DomainKind::Denominator, den)?;
        }
        let (ca, cb) = (self.constant(a), self.constant(b));
        if let (Some(x), Some(y)) = (ca, cb) {
            return self.konst(apply_bin(op, x, y), o);
        }
        match (op, ca, cb) {
            (BinOp::Add, Some(0.0), _) | (BinOp::Mul, Some(1.0), _) => return Ok(b),
            (BinOp::Add | BinOp::Sub, _, Some(0.0)) | (BinOp::Mul | BinOp::Div, _, Some(1.0)) => {
                return Ok(a)
            }
            (BinOp::Sub, None, None) if a == b => return self.konst(0.0, o),
            (BinOp::Mul, Some(0.0), _)
            | (BinOp::Mul, _, Some(0.0))
            | (BinOp::Div, Some(0.0), _) => return self.konst(0.0, o),
            _ => {}
        }
        // Commutative operations in a canonical order, so `a*b` and `b*a` are one node.
        let (a, b) = if matches!(op, BinOp::Add | BinOp::Mul) && b < a {
            (b, a)
        } else {
            (a, b)
        };
        let e = apply_bin(op, self.enclosure[a as usize], self.enclosure[b as usize]);
        self.insert(Node::Bin(op, a, b), e, o)
    }

    /// `a^k` for an integer literal `k`, written at `o` with the base at `base`.
    pub(crate) fn powi(
        &mut self,
        a: NodeId,
        k: i32,
        o: Origin,
        base: Origin,
    ) -> Result<NodeId, EquationError> {
        if k < 0 {
            self.require(a, DomainKind::NegativePower, base)?;
        }
        if let Some(c) = self.constant(a) {
            return self.konst(c.powi(k), o);
        }
        match k {
            0 => self.konst(1.0, o),
            1 => Ok(a),
            _ => {
                let e = self.enclosure[a as usize].powi(k);
                self.insert(Node::PowI(a, k), e, o)
            }
        }
    }
}

/// A unary operation over any scalar.
pub(crate) fn apply_un<T: crate::Real>(op: UnOp, a: T) -> T {
    match op {
        UnOp::Neg => -a,
        UnOp::F(f) => apply_func(f, a),
    }
}

/// A function of the language over any scalar.
pub(crate) fn apply_func<T: crate::Real>(f: Func, a: T) -> T {
    match f {
        Func::Exp => a.exp(),
        Func::Ln => a.ln(),
        Func::Sqrt => a.sqrt(),
        Func::Sin => a.sin(),
        Func::Cos => a.cos(),
        Func::Tanh => a.tanh(),
    }
}

/// A binary operation over any scalar.
pub(crate) fn apply_bin<T: crate::Real>(op: BinOp, a: T, b: T) -> T {
    match op {
        BinOp::Add => a + b,
        BinOp::Sub => a - b,
        BinOp::Mul => a * b,
        BinOp::Div => a / b,
    }
}
