//! From expression trees to a flat register program ([`Program`]).
//!
//! Compilation is three passes over all formulas of a policy at once:
//!
//! 1. **Lowering** (recursive; [`Policy::compile`] validates the depth first) turns each tree
//!    into a list of value-producing nodes, one per operator, with these rewrites:
//!    - *Constant folding.* A sub-tree without variables is evaluated once, in the program's
//!      float type, with the tree evaluator itself, so the folded value is bit for bit what
//!      [`Expr::eval`] computes at run time. Leading constant terms of a linear combination fold
//!      into its bias (in the order the tree evaluator adds them).
//!    - *Leaves cost nothing.* Observations live in the first registers and constants in the
//!      next ones (written once, at compile time), so `x3` or `0.5` as an operand costs no
//!      instruction; `1*e + 0` is the register of `e` and `id(e)` is `e`.
//!    - *Fusion.* A linear combination read by a one-argument operator or by an output is
//!      computed by that instruction (`Instr::ApplyLin`, `Instr::OutAffine`, ... in
//!      `program.rs`): one dispatch and one register round trip less per operator. So is a
//!      one-term combination `bias + w*v` read by a two- or three-argument operator (each of
//!      their operands is a `Src`, a plain value being `-0 + 1*v`).
//! 2. **Scheduling.** Nodes are ordered by level (leaves are level 0, a node is one above its
//!    deepest operand), stably, across all actions. A single state is otherwise a few chains of
//!    dependent transcendental calls, evaluated one after the other; side by side on the tape,
//!    the independent calls of all formulas overlap in the CPU's out-of-order window.
//! 3. **Register allocation** over the schedule: a temporary is freed at its one reader (the
//!    trees have no shared sub-expressions), so the register file is `obs_dim + constants +
//!    (most temporaries alive at once)` values.
//!
//! Every instruction performs exactly the floating-point operations of the tree evaluator, in
//! the same order, so the program's actions equal [`Policy::act_reference`]'s bit for bit (up to
//! the sign of a zero, from `1*e + 0 = e`); `tests/compiled.rs` checks this on random trees and
//! inputs.

use crate::error::{ErrorKind, PolicyError};
use crate::expr::Expr;
use crate::ops::{Op, Real};
use crate::policy::Policy;
use crate::program::{Instr, OutMap, Program, Reg, Src, Unary};
use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;
use core::fmt::Write;

/// Refuses a policy with a number that `T` cannot hold (a constant, weight or bias of a
/// formula, or an action bound, beyond `T::MAX` once rounded): the program would compute with
/// an infinity where the policy has a finite number (`sin(1e39*x0)` is NaN in `f32`), and
/// diverge from the policy's value in `f64` instead of approximating it. The error names the
/// number and its JSON path.
fn check_range<T: Real>(policy: &Policy) -> Result<(), PolicyError> {
    let error = |value: f64, path: String| {
        let kind = ErrorKind::OutOfRange {
            value,
            float: T::NAME,
        };
        Err(PolicyError::new(kind, path))
    };
    for i in 0..policy.action_dim() {
        for (end, v) in [
            ("low", policy.meta.action_low[i]),
            ("high", policy.meta.action_high[i]),
        ] {
            if !fits::<T>(v) {
                return error(v, format!("action_bounds[{i}].{end}"));
            }
        }
    }
    for (i, e) in policy.actions.iter().enumerate() {
        if let Some((value, mut args, at)) = out_of_range::<T>(e) {
            let mut path = format!("actions[{i}]");
            args.reverse();
            for k in args {
                let _ = write!(path, ".args[{k}]");
            }
            match at {
                Place::Node => {}
                Place::Weight(k) => {
                    let _ = write!(path, ".weights[{k}]");
                }
                Place::Bias => path.push_str(".bias"),
            }
            return error(value, path);
        }
    }
    Ok(())
}

/// Whether `T` holds `v` as a finite number.
fn fits<T: Real>(v: f64) -> bool {
    T::from_f64(v).is_finite()
}

/// Where in a node [`out_of_range`] found its number.
enum Place {
    /// The node is the constant.
    Node,
    Weight(usize),
    Bias,
}

/// The first number of `e` that `T` does not hold, with the argument indices from it up to
/// `e` (innermost first) and its place in its node. Recursive: the tree's depth is validated.
fn out_of_range<T: Real>(e: &Expr) -> Option<(f64, Vec<usize>, Place)> {
    let in_child = |k: usize, child: &Expr| {
        out_of_range::<T>(child).map(|(v, mut args, at)| {
            args.push(k);
            (v, args, at)
        })
    };
    match e {
        Expr::Const(c) if !fits::<T>(*c) => Some((*c, Vec::new(), Place::Node)),
        Expr::Const(_) => None,
        Expr::Var(_) => None,
        Expr::Linear { terms, bias } => {
            if !fits::<T>(*bias) {
                return Some((*bias, Vec::new(), Place::Bias));
            }
            terms.iter().enumerate().find_map(|(k, (w, t))| {
                if fits::<T>(*w) {
                    in_child(k, t)
                } else {
                    Some((*w, Vec::new(), Place::Weight(k)))
                }
            })
        }
        Expr::Call(_, args) => args.iter().enumerate().find_map(|(k, a)| in_child(k, a)),
        Expr::Product(a, b) | Expr::Quotient(a, b) => in_child(0, a).or_else(|| in_child(1, b)),
    }
}

/// A value while compiling: a known constant, an observation, or a node's result.
#[derive(Clone, Copy, Debug)]
enum Val<T> {
    Known(T),
    Obs(Reg),
    Node(usize),
}

/// A linear combination `bias + sum w_k v_k`, as an operator reads it.
#[derive(Clone, Debug)]
enum Input<T> {
    /// A plain value (no arithmetic).
    Val(Val<T>),
    /// One term.
    Affine { src: Val<T>, w: T, bias: T },
    /// Several terms (or none: a sum of constants after the bias).
    Lin { terms: Vec<(T, Val<T>)>, bias: T },
}

/// An operand of a two- or three-argument operator, `bias + w*src`, computed by the operator's
/// instruction. A plain value is `-0 + 1*v`, which is `v` bit for bit (`1*x` is `x`, and so
/// is `-0 + x` for every `x`, zeros included).
#[derive(Clone, Copy, Debug)]
struct Operand<T> {
    src: Val<T>,
    w: T,
    bias: T,
}

impl<T: Real> Operand<T> {
    fn plain(src: Val<T>) -> Self {
        Self {
            src,
            w: T::ONE,
            bias: -T::ZERO,
        }
    }
}

/// What a node computes.
#[derive(Clone, Debug)]
enum Kind<T> {
    /// A linear combination not fused into its reader: one of several terms read by a two- or
    /// three-argument operator, or one no operator reads (the argument of `id`).
    Linear(Input<T>),
    Apply(Unary, Input<T>),
    Mul(Operand<T>, Operand<T>),
    Div(Operand<T>, Operand<T>),
    Product(Operand<T>, Operand<T>),
    Quotient(Operand<T>, Operand<T>),
    Cond(Operand<T>, Operand<T>, Operand<T>),
    Out(u32, Input<T>),
}

impl<T: Copy> Input<T> {
    fn for_each(&self, mut f: impl FnMut(Val<T>)) {
        match self {
            Input::Val(v) | Input::Affine { src: v, .. } => f(*v),
            Input::Lin { terms, .. } => terms.iter().for_each(|t| f(t.1)),
        }
    }
}

impl<T: Copy> Kind<T> {
    /// Calls `f` on every operand.
    fn for_each(&self, mut f: impl FnMut(Val<T>)) {
        match self {
            Kind::Linear(i) | Kind::Apply(_, i) | Kind::Out(_, i) => i.for_each(f),
            Kind::Mul(a, b) | Kind::Div(a, b) | Kind::Product(a, b) | Kind::Quotient(a, b) => {
                f(a.src);
                f(b.src);
            }
            Kind::Cond(a, b, c) => {
                f(a.src);
                f(b.src);
                f(c.src);
            }
        }
    }
}

/// Pass 1: the nodes of all formulas, operands before their readers.
struct Lowering<T> {
    nodes: Vec<Kind<T>>,
}

impl<T: Real> Lowering<T> {
    fn push(&mut self, k: Kind<T>) -> Val<T> {
        self.nodes.push(k);
        Val::Node(self.nodes.len() - 1)
    }

    fn value(&mut self, e: &Expr) -> Val<T> {
        if e.max_var().is_none() {
            return Val::Known(e.eval::<T>(&[]));
        }
        match e {
            Expr::Const(c) => Val::Known(T::from_f64(*c)),
            Expr::Var(i) => Val::Obs(*i as Reg),
            Expr::Linear { .. } => match self.input(e) {
                Input::Val(v) => v,
                i => self.push(Kind::Linear(i)),
            },
            Expr::Call(Op::Id, args) => self.value(&args[0]),
            Expr::Call(op, args) => {
                let unary = match op {
                    Op::Sin => Some(Unary::Sin),
                    Op::Cos => Some(Unary::Cos),
                    Op::Exp => Some(Unary::Exp),
                    Op::Log => Some(Unary::Log),
                    _ => None,
                };
                if let Some(u) = unary {
                    let i = self.input(&args[0]);
                    return self.push(Kind::Apply(u, i));
                }
                let a = self.operand(&args[0]);
                let b = self.operand(&args[1]);
                let k = match op {
                    Op::Mul => Kind::Mul(a, b),
                    Op::Div => Kind::Div(a, b),
                    _ => Kind::Cond(a, b, self.operand(&args[2])),
                };
                self.push(k)
            }
            Expr::Product(x, y) => {
                let (a, b) = (self.operand(x), self.operand(y));
                self.push(Kind::Product(a, b))
            }
            Expr::Quotient(x, y) => {
                let (a, b) = (self.operand(x), self.operand(y));
                self.push(Kind::Quotient(a, b))
            }
        }
    }

    /// `e` as an argument of a two- or three-argument operator: a linear combination of one
    /// term is fused into the operator's instruction, one of several is a node of its own.
    fn operand(&mut self, e: &Expr) -> Operand<T> {
        match self.input(e) {
            Input::Val(v) => Operand::plain(v),
            Input::Affine { src, w, bias } => Operand { src, w, bias },
            lin @ Input::Lin { .. } => Operand::plain(self.push(Kind::Linear(lin))),
        }
    }

    /// `e` as an operator's argument: its linear combination, if it is one, to be fused.
    fn input(&mut self, e: &Expr) -> Input<T> {
        let Expr::Linear { terms, bias } = e else {
            return Input::Val(self.value(e));
        };
        if e.max_var().is_none() {
            return Input::Val(self.value(e));
        }
        // Leading constant terms fold into the bias, in the tree evaluator's order.
        let mut acc = T::from_f64(*bias);
        let mut k = 0;
        while k < terms.len() && terms[k].1.max_var().is_none() {
            acc = acc + T::from_f64(terms[k].0) * terms[k].1.eval::<T>(&[]);
            k += 1;
        }
        let rest = &terms[k..];
        if let [(w, e)] = rest
            && *w == 1.0
            && *bias == 0.0
            && k == 0
        {
            // `0 + 1*e` is `e` (up to the sign of a zero).
            return Input::Val(self.value(e));
        }
        let vals: Vec<(T, Val<T>)> = rest
            .iter()
            .map(|(w, e)| (T::from_f64(*w), self.value(e)))
            .collect();
        match vals[..] {
            [(w, src)] => Input::Affine { src, w, bias: acc },
            _ => Input::Lin {
                terms: vals,
                bias: acc,
            },
        }
    }
}

/// Pass 2: node indices ordered by level, stably.
fn schedule<T: Copy>(nodes: &[Kind<T>]) -> Vec<usize> {
    let mut level = Vec::with_capacity(nodes.len());
    for k in nodes {
        let mut l = 0u32;
        k.for_each(|v| {
            if let Val::Node(j) = v {
                l = l.max(level[j]);
            }
        });
        level.push(l + 1);
    }
    let mut order: Vec<usize> = (0..nodes.len()).collect();
    order.sort_by_key(|&i| level[i]);
    order
}

/// An operator's argument in registers.
enum In<T> {
    Reg(Reg),
    Affine(Reg, T, T),
    Lin(u32, u32, T),
}

/// Pass 3 and emission: registers for constants and temporaries, and the tape.
struct Emitter<T> {
    consts: Vec<T>,
    /// The register of each node's result (tagged, see [`TEMP`]).
    node_reg: Vec<Reg>,
    free: Vec<Reg>,
    temps: Reg,
    terms: Vec<(T, Reg)>,
    tape: Vec<Instr<T>>,
}

/// Tags of registers while emitting, resolved at the end (when the number of constants is
/// known): temporaries and constants; observations are untagged.
const TEMP: Reg = 1 << 31;
const CONST: Reg = 1 << 30;
const INDEX: Reg = CONST - 1;

impl<T: Real> Emitter<T> {
    fn reg(&mut self, v: Val<T>) -> Reg {
        match v {
            Val::Obs(i) => i,
            Val::Node(j) => self.node_reg[j],
            Val::Known(c) => {
                self.consts.push(c);
                CONST | (self.consts.len() as Reg - 1)
            }
        }
    }

    fn src(&mut self, o: Operand<T>) -> Src<T> {
        Src {
            reg: self.reg(o.src),
            w: o.w,
            bias: o.bias,
        }
    }

    fn input(&mut self, i: &Input<T>) -> In<T> {
        match i {
            Input::Val(v) => In::Reg(self.reg(*v)),
            Input::Affine { src, w, bias } => In::Affine(self.reg(*src), *w, *bias),
            Input::Lin { terms, bias } => {
                let start = self.terms.len() as u32;
                for &(w, v) in terms {
                    let r = self.reg(v);
                    self.terms.push((w, r));
                }
                In::Lin(start, terms.len() as u32, *bias)
            }
        }
    }

    /// The destination of `node`: operands are read before the destination is written, so it
    /// may reuse an operand's register, which are freed first.
    fn dst(&mut self, node: usize, kind: &Kind<T>) -> Reg {
        kind.for_each(|v| {
            if let Val::Node(j) = v {
                self.free.push(self.node_reg[j]);
            }
        });
        let d = self.free.pop().unwrap_or_else(|| {
            self.temps += 1;
            TEMP | (self.temps - 1)
        });
        self.node_reg[node] = d;
        d
    }

    fn emit(&mut self, node: usize, kind: &Kind<T>) {
        let ins = match kind {
            Kind::Out(action, input) => {
                let action = *action;
                match self.input(input) {
                    In::Reg(src) => Instr::Out { action, src },
                    In::Affine(src, w, bias) => Instr::OutAffine {
                        action,
                        src,
                        w,
                        bias,
                    },
                    In::Lin(start, len, bias) => Instr::OutLin {
                        action,
                        start,
                        len,
                        bias,
                    },
                }
            }
            Kind::Linear(input) => {
                let input = self.input(input);
                let dst = self.dst(node, kind);
                match input {
                    In::Affine(src, w, bias) => Instr::Affine { dst, src, w, bias },
                    In::Lin(start, len, bias) => Instr::Lin {
                        dst,
                        start,
                        len,
                        bias,
                    },
                    In::Reg(_) => unreachable!("a plain value is not a node"),
                }
            }
            Kind::Apply(op, input) => {
                let (op, input) = (*op, self.input(input));
                let dst = self.dst(node, kind);
                match input {
                    In::Reg(src) => Instr::Apply { op, dst, src },
                    In::Affine(src, w, bias) => Instr::ApplyAffine {
                        op,
                        dst,
                        src,
                        w,
                        bias,
                    },
                    In::Lin(start, len, bias) => Instr::ApplyLin {
                        op,
                        dst,
                        start,
                        len,
                        bias,
                    },
                }
            }
            Kind::Mul(a, b) | Kind::Div(a, b) | Kind::Product(a, b) | Kind::Quotient(a, b) => {
                let (a, b) = (self.src(*a), self.src(*b));
                let dst = self.dst(node, kind);
                match kind {
                    Kind::Mul(..) => Instr::Mul { dst, a, b },
                    Kind::Div(..) => Instr::Div { dst, a, b },
                    Kind::Product(..) => Instr::Product { dst, a, b },
                    _ => Instr::Quotient { dst, a, b },
                }
            }
            Kind::Cond(a, b, c) => {
                let (a, b, c) = (self.src(*a), self.src(*b), self.src(*c));
                let dst = self.dst(node, kind);
                Instr::Cond { dst, a, b, c }
            }
        };
        self.tape.push(ins);
    }
}

impl Policy {
    /// Compiles the policy into a [`Program`] evaluating in `T` (`f32` or `f64`), after
    /// [`Policy::validate`]; see [`crate::compile`] for what the compiler does.
    pub fn compile<T: Real>(&self) -> Result<Program<T>, PolicyError> {
        self.validate()?;
        check_range::<T>(self)?;
        let obs_dim = self.obs_dim();
        let mut low = Lowering::<T> { nodes: Vec::new() };
        for (i, e) in self.actions.iter().enumerate() {
            let input = low.input(e);
            low.nodes.push(Kind::Out(i as u32, input));
        }
        let mut em = Emitter::<T> {
            consts: Vec::new(),
            node_reg: alloc::vec![0; low.nodes.len()],
            free: Vec::new(),
            temps: 0,
            terms: Vec::new(),
            tape: Vec::with_capacity(low.nodes.len()),
        };
        for j in schedule(&low.nodes) {
            em.emit(j, &low.nodes[j]);
        }
        // Resolve tagged registers: observations, then constants, then temporaries.
        let n_consts = em.consts.len() as Reg;
        let resolve = |r: Reg| -> Reg {
            if r & TEMP != 0 {
                obs_dim as Reg + n_consts + (r & !TEMP)
            } else if r & CONST != 0 {
                obs_dim as Reg + (r & INDEX)
            } else {
                r
            }
        };
        for ins in &mut em.tape {
            ins.map_registers(resolve);
        }
        for t in &mut em.terms {
            t.1 = resolve(t.1);
        }
        let mut regs = alloc::vec![T::ZERO; obs_dim + em.consts.len() + em.temps as usize];
        regs[obs_dim..obs_dim + em.consts.len()].copy_from_slice(&em.consts);
        let out_map = (0..self.action_dim())
            .map(|i| {
                let (low, high) = (self.meta.action_low[i], self.meta.action_high[i]);
                if low == -1.0 && high == 1.0 {
                    OutMap::Tanh
                } else {
                    let (lo, hi) = (T::from_f64(low), T::from_f64(high));
                    OutMap::Scaled {
                        lo,
                        hi,
                        range: hi - lo,
                    }
                }
            })
            .collect();
        Ok(Program::new(obs_dim, em.tape, em.terms, out_map, regs))
    }
}
