//! From expression trees to a flat register program ([`Program`]).
//!
//! The compiler walks each formula once (recursion is fine here: [`Policy::compile`] validates
//! the depth first) and emits one instruction per operator node into a single tape for all
//! actions, so evaluation is one loop without recursion. What it does on the way:
//!
//! - **Constant folding.** A sub-tree without variables is evaluated once, in the program's
//!   float type, with the tree evaluator itself; so the folded value is bit-for-bit what
//!   [`Expr::eval`] computes at run time. Constant leading terms of a linear combination fold
//!   into its bias (in the same order the tree evaluator adds them).
//! - **No copies for leaves.** Observations live in the first registers and constants in the next
//!   ones (written once, at compile time), so `x3` or `0.5` as an operand costs nothing; `1*e + 0`
//!   is the register of `e`.
//! - **Register reuse.** Temporaries are freed as soon as their one reader has been emitted; the
//!   register file is `obs_dim + constants + (most temporaries alive at once)` values.
//!
//! Every instruction performs exactly the floating-point operations of the tree evaluator, in
//! the same order, so the program's actions equal [`Policy::act_reference`]'s bit for bit (up to
//! the sign of a zero); `tests/compiled.rs` checks this on random trees and inputs.

use crate::error::PolicyError;
use crate::expr::Expr;
use crate::ops::{Op, Real};
use crate::policy::Policy;
use crate::program::{Instr, Program, Reg};
use alloc::vec::Vec;

/// Operand tags while compiling, resolved to absolute registers at the end (the number of
/// constants is only known then).
const TEMP: Reg = 1 << 31;
const CONST: Reg = 1 << 30;
const INDEX: Reg = CONST - 1;

/// A compiled operand: a known constant (not yet given a register) or a tagged register.
#[derive(Clone, Copy)]
enum Val<T> {
    Known(T),
    Reg(Reg),
}

struct Compiler<T: Real> {
    consts: Vec<T>,
    tape: Vec<Instr<T>>,
    terms: Vec<(T, Reg)>,
    free: Vec<Reg>,
    temps: Reg,
}

impl<T: Real> Compiler<T> {
    fn temp(&mut self) -> Reg {
        self.free.pop().unwrap_or_else(|| {
            self.temps += 1;
            TEMP | (self.temps - 1)
        })
    }

    fn release(&mut self, v: Reg) {
        if v & TEMP != 0 {
            self.free.push(v);
        }
    }

    /// A register holding `v`: a constant gets one of its own.
    fn reg(&mut self, v: Val<T>) -> Reg {
        match v {
            Val::Reg(r) => r,
            Val::Known(c) => {
                self.consts.push(c);
                CONST | (self.consts.len() as Reg - 1)
            }
        }
    }

    fn node(&mut self, e: &Expr) -> Val<T> {
        if e.max_var().is_none() {
            return Val::Known(e.eval::<T>(&[]));
        }
        match e {
            Expr::Const(c) => Val::Known(T::from_f64(*c)),
            Expr::Var(i) => Val::Reg(*i as Reg),
            Expr::Linear { terms, bias } => self.linear(terms, *bias),
            Expr::Call(op, args) => {
                let mut regs = [0 as Reg; 3];
                for (slot, a) in regs.iter_mut().zip(args) {
                    let v = self.node(a);
                    *slot = self.reg(v);
                }
                for &r in &regs[..args.len()] {
                    self.release(r);
                }
                let dst = self.temp();
                let [a, b, c] = regs;
                self.tape.push(match op {
                    Op::Mul => Instr::Mul { dst, a, b },
                    Op::Div => Instr::Div { dst, a, b },
                    Op::Sin => Instr::Sin { dst, a },
                    Op::Cos => Instr::Cos { dst, a },
                    Op::Exp => Instr::Exp { dst, a },
                    Op::Log => Instr::Log { dst, a },
                    Op::Cond => Instr::Cond { dst, a, b, c },
                    Op::Id => Instr::Copy { dst, a },
                });
                Val::Reg(dst)
            }
            Expr::Product(x, y) | Expr::Quotient(x, y) => {
                let vx = self.node(x);
                let a = self.reg(vx);
                let vy = self.node(y);
                let b = self.reg(vy);
                self.release(a);
                self.release(b);
                let dst = self.temp();
                self.tape.push(if matches!(e, Expr::Product(..)) {
                    Instr::Product { dst, a, b }
                } else {
                    Instr::Quotient { dst, a, b }
                });
                Val::Reg(dst)
            }
        }
    }

    fn linear(&mut self, terms: &[(f64, Expr)], bias: f64) -> Val<T> {
        // Leading constant terms fold into the bias, in the tree evaluator's order.
        let mut acc = T::from_f64(bias);
        let mut k = 0;
        while k < terms.len() && terms[k].1.max_var().is_none() {
            acc = acc + T::from_f64(terms[k].0) * terms[k].1.eval::<T>(&[]);
            k += 1;
        }
        let rest = &terms[k..];
        if let [(w, e)] = rest
            && *w == 1.0
            && bias == 0.0
            && k == 0
        {
            // `0 + 1*e` is `e` (up to the sign of a zero).
            return self.node(e);
        }
        // Sub-expressions append their own terms while compiling, so collect ours apart.
        let mut ours = Vec::with_capacity(rest.len());
        for (w, e) in rest {
            let v = self.node(e);
            let r = self.reg(v);
            ours.push((T::from_f64(*w), r));
        }
        for &(_, r) in &ours {
            self.release(r);
        }
        let dst = self.temp();
        if let [(w, src)] = ours[..] {
            self.tape.push(Instr::Affine {
                dst,
                src,
                w,
                bias: acc,
            });
        } else {
            self.tape.push(Instr::Lin {
                dst,
                start: self.terms.len() as u32,
                len: ours.len() as u32,
                bias: acc,
            });
            self.terms.extend(ours);
        }
        Val::Reg(dst)
    }
}

impl Policy {
    /// Compiles the policy into a [`Program`] evaluating in `T` (`f32` or `f64`), after
    /// [`Policy::validate`]; see [`crate::compile`] for what the compiler does.
    pub fn compile<T: Real>(&self) -> Result<Program<T>, PolicyError> {
        self.validate()?;
        let obs_dim = self.obs_dim();
        let mut c = Compiler::<T> {
            consts: Vec::new(),
            tape: Vec::new(),
            terms: Vec::new(),
            free: Vec::new(),
            temps: 0,
        };
        for (i, e) in self.actions.iter().enumerate() {
            let v = c.node(e);
            let src = c.reg(v);
            c.release(src);
            let (low, high) = (self.meta.action_low[i], self.meta.action_high[i]);
            let action = i as u32;
            c.tape.push(if low == -1.0 && high == 1.0 {
                Instr::OutTanh { action, src }
            } else {
                let lo = T::from_f64(low);
                Instr::OutScaled {
                    action,
                    src,
                    lo,
                    range: T::from_f64(high) - lo,
                }
            });
        }
        // Resolve tagged operands: observations, then constants, then temporaries.
        let n_consts = c.consts.len() as Reg;
        let resolve = |r: Reg| -> Reg {
            if r & TEMP != 0 {
                obs_dim as Reg + n_consts + (r & !TEMP)
            } else if r & CONST != 0 {
                obs_dim as Reg + (r & INDEX)
            } else {
                r
            }
        };
        for ins in &mut c.tape {
            ins.map_registers(resolve);
        }
        for t in &mut c.terms {
            t.1 = resolve(t.1);
        }
        let n_regs = obs_dim + c.consts.len() + c.temps as usize;
        let mut regs = alloc::vec![T::ZERO; n_regs];
        regs[obs_dim..obs_dim + c.consts.len()].copy_from_slice(&c.consts);
        Ok(Program::new(
            obs_dim,
            self.action_dim(),
            c.tape,
            c.terms,
            regs,
        ))
    }
}
