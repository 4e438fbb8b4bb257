//! The tape: straight-line code over the graph's nodes that the outputs need, evaluated
//! over any scalar [`Real`] (`f64`, dual numbers, [`Interval`](crate::Interval) and dual
//! numbers of intervals) without touching the heap.
//!
//! Build: dead nodes are dropped, constants and variables become immediate operands, and
//! the intermediate values get *slots* by linear-scan register allocation (a slot is
//! reused as soon as its value's last use has been read), so an evaluation needs as many
//! scratch values as are live at once, not one per node. Run: the slots are a stack array
//! of the smallest capacity among 16, 64, 256 and [`MAX_SLOTS`] that holds them; each
//! instruction reads its operands and writes one slot, and `Out` instructions hand the
//! outputs to a sink as soon as they are computed.

use super::affine::reachable;
use super::error::EquationError;
use super::graph::{apply_bin, apply_un, Graph, Node, NodeId, UnOp};
use super::parse::BinOp;
use crate::Real;

/// The most intermediate values an evaluation holds at once (checked when a model is
/// built: [`EquationError::TooLarge`]).
pub const MAX_SLOTS: usize = 1024;

/// An operand: a slot, a state or a constant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Arg {
    Slot(u32),
    X(u32),
    C(f64),
}

/// One instruction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Ins {
    Un(UnOp, Arg, u32),
    Bin(BinOp, Arg, Arg, u32),
    PowI(Arg, i32, u32),
    /// Output `k` is the operand.
    Out(u32, Arg),
}

/// Straight-line code computing a list of outputs from the states.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Program {
    code: Vec<Ins>,
    slots: usize,
}

#[derive(Clone, Copy)]
enum Pre {
    Node(NodeId),
    X(u32),
    C(f64),
}

impl Program {
    /// The program computing `outputs` (`None`: exactly zero) of the graph, whose
    /// reachable variables must all be states (`Var(i)` with `i < n`).
    pub(crate) fn build(g: &Graph, outputs: &[Option<NodeId>]) -> Result<Self, EquationError> {
        let roots: Vec<NodeId> = outputs.iter().flatten().copied().collect();
        let live = reachable(g, &roots);
        let pre = |id: NodeId| match g.nodes[id as usize] {
            Node::Const(c) => Pre::C(c),
            Node::Var(i) => Pre::X(i),
            _ => Pre::Node(id),
        };
        let mut outs_of: Vec<Vec<u32>> = vec![Vec::new(); g.nodes.len()];
        // Instructions over node names first; slots are assigned below.
        let mut code: Vec<(Option<NodeId>, PreIns)> = Vec::new();
        for (k, o) in outputs.iter().enumerate() {
            let k = k as u32;
            match o.map(pre) {
                None => code.push((None, PreIns::Out(k, Pre::C(0.0)))),
                Some(Pre::Node(id)) => outs_of[id as usize].push(k),
                Some(p) => code.push((None, PreIns::Out(k, p))),
            }
        }
        for id in 0..live.len() {
            if !live[id] {
                continue;
            }
            let ins = match g.nodes[id] {
                Node::Const(_) | Node::Var(_) => continue,
                Node::Un(op, a) => PreIns::Un(op, pre(a)),
                Node::Bin(op, a, b) => PreIns::Bin(op, pre(a), pre(b)),
                Node::PowI(a, k) => PreIns::PowI(pre(a), k),
            };
            code.push((Some(id as NodeId), ins));
            for &k in &outs_of[id] {
                code.push((None, PreIns::Out(k, Pre::Node(id as NodeId))));
            }
        }
        // Last use of each node's value.
        let mut last = vec![usize::MAX; g.nodes.len()];
        for (pos, (_, ins)) in code.iter().enumerate() {
            ins.each(|p| {
                if let Pre::Node(id) = p {
                    last[id as usize] = pos;
                }
            });
        }
        let mut slot = vec![u32::MAX; g.nodes.len()];
        let mut free: Vec<u32> = Vec::new();
        let mut slots = 0usize;
        let mut out = Vec::with_capacity(code.len());
        for (pos, (dst, ins)) in code.iter().enumerate() {
            let arg = |p: Pre| match p {
                Pre::Node(id) => Arg::Slot(slot[id as usize]),
                Pre::X(i) => Arg::X(i),
                Pre::C(c) => Arg::C(c),
            };
            let mut ins_out = match *ins {
                PreIns::Un(op, a) => Ins::Un(op, arg(a), 0),
                PreIns::Bin(op, a, b) => Ins::Bin(op, arg(a), arg(b), 0),
                PreIns::PowI(a, k) => Ins::PowI(arg(a), k, 0),
                PreIns::Out(k, a) => Ins::Out(k, arg(a)),
            };
            // Operands read here for the last time free their slots (the result may reuse
            // one: operands are read before the result is written).
            let mut seen = [u32::MAX; 2];
            ins.each(|p| {
                if let Pre::Node(id) = p {
                    if last[id as usize] == pos && !seen.contains(&id) {
                        free.push(slot[id as usize]);
                        seen[usize::from(seen[0] != u32::MAX)] = id;
                    }
                }
            });
            if let Some(id) = dst {
                let s = free.pop().unwrap_or_else(|| {
                    slots += 1;
                    (slots - 1) as u32
                });
                slot[*id as usize] = s;
                match &mut ins_out {
                    Ins::Un(_, _, d) | Ins::Bin(_, _, _, d) | Ins::PowI(_, _, d) => *d = s,
                    Ins::Out(..) => {}
                }
            }
            out.push(ins_out);
        }
        if slots > MAX_SLOTS {
            return Err(EquationError::TooLarge {
                needed: slots,
                max: MAX_SLOTS,
            });
        }
        Ok(Self { code: out, slots })
    }

    /// The number of instructions.
    pub(crate) fn len(&self) -> usize {
        self.code.len()
    }

    /// The number of slots (intermediate values live at once).
    pub(crate) fn slots(&self) -> usize {
        self.slots
    }

    /// Evaluate at the states `x`, handing output `k` to `sink(k, value)`. Allocation-free.
    /// `x` must hold at least as many states as the model (the callers check it).
    #[inline]
    pub(crate) fn run<T: Real>(&self, x: &[T], sink: impl FnMut(usize, T)) {
        match self.slots {
            0..=16 => self.run_in::<T, 16>(x, sink),
            17..=64 => self.run_in::<T, 64>(x, sink),
            65..=256 => self.run_in::<T, 256>(x, sink),
            _ => self.run_in::<T, MAX_SLOTS>(x, sink),
        }
    }

    fn run_in<T: Real, const S: usize>(&self, x: &[T], mut sink: impl FnMut(usize, T)) {
        let mut reg = [T::from(0.0); S];
        for ins in &self.code {
            let get = |a: Arg, reg: &[T; S]| match a {
                Arg::Slot(s) => reg[s as usize],
                Arg::X(i) => x[i as usize],
                Arg::C(c) => T::from(c),
            };
            match *ins {
                Ins::Bin(op, a, b, d) => {
                    let v = match (a, b) {
                        (_, Arg::C(c)) => {
                            let a = get(a, &reg);
                            match op {
                                BinOp::Add => a + c,
                                BinOp::Sub => a - c,
                                BinOp::Mul => a * c,
                                BinOp::Div => a / c,
                            }
                        }
                        (Arg::C(c), _) => {
                            let b = get(b, &reg);
                            match op {
                                BinOp::Add => b + c,
                                // c - b = -(b - c) exactly in IEEE 754 (and as sets).
                                BinOp::Sub => -(b - c),
                                BinOp::Mul => b * c,
                                // 1/b as the reciprocal (as hand-written plants
                                // write it; equal in f64 and in intervals).
                                BinOp::Div if c == 1.0 => b.recip(),
                                BinOp::Div => T::from(c) / b,
                            }
                        }
                        _ => apply_bin(op, get(a, &reg), get(b, &reg)),
                    };
                    reg[d as usize] = v;
                }
                Ins::Un(op, a, d) => reg[d as usize] = apply_un(op, get(a, &reg)),
                Ins::PowI(a, k, d) => reg[d as usize] = get(a, &reg).powi(k),
                Ins::Out(k, a) => sink(k as usize, get(a, &reg)),
            }
        }
    }
}

#[derive(Clone, Copy)]
enum PreIns {
    Un(UnOp, Pre),
    Bin(BinOp, Pre, Pre),
    PowI(Pre, i32),
    Out(u32, Pre),
}

impl PreIns {
    fn each(&self, mut f: impl FnMut(Pre)) {
        match *self {
            PreIns::Un(_, a) | PreIns::PowI(a, _) | PreIns::Out(_, a) => f(a),
            PreIns::Bin(_, a, b) => {
                f(a);
                f(b);
            }
        }
    }
}
