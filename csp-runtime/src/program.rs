//! The compiled form of a policy: a flat register program, and its evaluation.
//!
//! A [`Program`] is a tape of [`Instr`]uctions over one register file laid out as
//! `[observations | constants | temporaries]`. Evaluating copies the observation into the first
//! registers and runs the tape once, front to back: no recursion, no allocation, no branches but
//! the instruction dispatch and the operators' own clamps. The register file is allocated at
//! compile time and lives in the program, which is why the evaluation methods take `&mut self`;
//! for several threads, clone the program (it is small: a few hundred bytes for a pruned policy).
//!
//! [`Program::act`] panics on slices of the wrong length, like `copy_from_slice`;
//! [`Program::act_checked`] returns an [`EvalError`] instead, and also reports non-finite
//! observations (which the clamps could otherwise hide: `mul(inf, 1)` is 100) and non-finite
//! actions. The batch variants take rows of observations and actions, row-major, and run the
//! tape over blocks of [`LANES`] states at once (a second register file, also allocated at
//! compile time).

use crate::error::EvalError;
use crate::ops::{self, Real};
use alloc::vec::Vec;

/// A register index.
pub(crate) type Reg = u32;

/// One instruction. Each performs exactly the operations of the tree evaluator for its node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Instr<T> {
    /// `dst = bias + w_0*r_0 + w_1*r_1 + ...` over `terms[start..start + len]`, added in order.
    Lin {
        dst: Reg,
        start: u32,
        len: u32,
        bias: T,
    },
    /// `dst = bias + w*src`: a linear combination of one term.
    Affine {
        dst: Reg,
        src: Reg,
        w: T,
        bias: T,
    },
    /// Regularized `mul`.
    Mul {
        dst: Reg,
        a: Reg,
        b: Reg,
    },
    /// Regularized `div`.
    Div {
        dst: Reg,
        a: Reg,
        b: Reg,
    },
    /// Exact `a * b`.
    Product {
        dst: Reg,
        a: Reg,
        b: Reg,
    },
    /// Exact `a / b`.
    Quotient {
        dst: Reg,
        a: Reg,
        b: Reg,
    },
    Sin {
        dst: Reg,
        a: Reg,
    },
    Cos {
        dst: Reg,
        a: Reg,
    },
    /// Regularized `exp`.
    Exp {
        dst: Reg,
        a: Reg,
    },
    /// Regularized `log`.
    Log {
        dst: Reg,
        a: Reg,
    },
    /// The identity operator.
    Copy {
        dst: Reg,
        a: Reg,
    },
    Cond {
        dst: Reg,
        a: Reg,
        b: Reg,
        c: Reg,
    },
    /// `out[action] = tanh(src)` (action bounds `[-1, 1]`).
    OutTanh {
        action: u32,
        src: Reg,
    },
    /// `out[action] = lo + (tanh(src) + 1) * 0.5 * range`.
    OutScaled {
        action: u32,
        src: Reg,
        lo: T,
        range: T,
    },
}

impl<T> Instr<T> {
    /// Rewrites every register operand (not `terms`, which the caller rewrites).
    pub(crate) fn map_registers(&mut self, f: impl Fn(Reg) -> Reg) {
        match self {
            Instr::Lin { dst, .. } => *dst = f(*dst),
            Instr::Affine { dst, src, .. } => {
                *dst = f(*dst);
                *src = f(*src);
            }
            Instr::Mul { dst, a, b }
            | Instr::Div { dst, a, b }
            | Instr::Product { dst, a, b }
            | Instr::Quotient { dst, a, b } => {
                *dst = f(*dst);
                *a = f(*a);
                *b = f(*b);
            }
            Instr::Sin { dst, a }
            | Instr::Cos { dst, a }
            | Instr::Exp { dst, a }
            | Instr::Log { dst, a }
            | Instr::Copy { dst, a } => {
                *dst = f(*dst);
                *a = f(*a);
            }
            Instr::Cond { dst, a, b, c } => {
                *dst = f(*dst);
                *a = f(*a);
                *b = f(*b);
                *c = f(*c);
            }
            Instr::OutTanh { src, .. } | Instr::OutScaled { src, .. } => *src = f(*src),
        }
    }
}

/// A compiled policy, evaluating in `T` (`f32` or `f64`). Made by [`crate::Policy::compile`].
#[derive(Clone, Debug)]
pub struct Program<T: Real> {
    obs_dim: usize,
    action_dim: usize,
    tape: Vec<Instr<T>>,
    terms: Vec<(T, Reg)>,
    /// The register file of single-state evaluation.
    regs: Vec<T>,
    /// The register file of batch evaluation: [`LANES`] states side by side per register.
    lanes: Vec<[T; LANES]>,
    /// The actions of one batch block, per action dimension.
    lane_out: Vec<[T; LANES]>,
}

/// States evaluated side by side by the batch methods. Each instruction is dispatched once per
/// block of `LANES` states and its operator applied to all of them, which amortises the dispatch
/// and lets the CPU overlap the independent operator calls (a single state is a chain of
/// dependent calls, bound by their latency).
pub const LANES: usize = 8;

impl<T: Real> Program<T> {
    pub(crate) fn new(
        obs_dim: usize,
        action_dim: usize,
        tape: Vec<Instr<T>>,
        terms: Vec<(T, Reg)>,
        regs: Vec<T>,
    ) -> Self {
        let lanes = regs.iter().map(|&r| [r; LANES]).collect();
        Self {
            obs_dim,
            action_dim,
            tape,
            terms,
            regs,
            lanes,
            lane_out: alloc::vec![[T::ZERO; LANES]; action_dim],
        }
    }

    /// Number of observation values one state has.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Number of action values one state gets.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Number of instructions on the tape (outputs included).
    pub fn n_instructions(&self) -> usize {
        self.tape.len()
    }

    /// Size of the register file (observations, constants and temporaries).
    pub fn n_registers(&self) -> usize {
        self.regs.len()
    }

    /// Writes the action for `obs` into `action`.
    ///
    /// # Panics
    /// If `obs.len() != obs_dim()` or `action.len() != action_dim()`.
    #[inline]
    pub fn act(&mut self, obs: &[T], action: &mut [T]) {
        assert_eq!(obs.len(), self.obs_dim, "observation length");
        assert_eq!(action.len(), self.action_dim, "action length");
        self.regs[..self.obs_dim].copy_from_slice(obs);
        run(&self.tape, &self.terms, &mut self.regs, action);
    }

    /// [`Program::act`] that reports wrong lengths, non-finite observations (nothing is
    /// evaluated then) and non-finite actions (`action` holds them) as errors.
    pub fn act_checked(&mut self, obs: &[T], action: &mut [T]) -> Result<(), EvalError> {
        self.check_lengths(obs.len(), action.len(), 1)?;
        check_finite_obs(obs, 0)?;
        self.act(obs, action);
        check_finite_actions(action, 0)
    }

    /// Evaluates `obs.len() / obs_dim()` states: row `r` of `obs` (`obs_dim()` values) gives
    /// row `r` of `actions` (`action_dim()` values). The rows are evaluated in blocks of
    /// [`LANES`]; the results equal [`Program::act`]'s row by row, bit for bit.
    ///
    /// # Panics
    /// If the slices do not hold the same number of whole rows.
    pub fn act_batch(&mut self, obs: &[T], actions: &mut [T]) {
        let (n, a) = (self.obs_dim, self.action_dim);
        let rows = actions.len() / a;
        assert_eq!(actions.len(), rows * a, "action length");
        assert_eq!(obs.len(), rows * n, "observation length");
        for first in (0..rows).step_by(LANES) {
            let k = LANES.min(rows - first);
            for l in 0..k {
                let row = &obs[(first + l) * n..(first + l + 1) * n];
                for (i, &v) in row.iter().enumerate() {
                    self.lanes[i][l] = v;
                }
            }
            run_lanes(&self.tape, &self.terms, &mut self.lanes, &mut self.lane_out);
            for l in 0..k {
                let row = &mut actions[(first + l) * a..(first + l + 1) * a];
                for (j, slot) in row.iter_mut().enumerate() {
                    *slot = self.lane_out[j][l];
                }
            }
        }
    }

    /// [`Program::act_batch`] with the checks of [`Program::act_checked`], reporting the first
    /// offending row. All observations are checked before any row is evaluated.
    pub fn act_batch_checked(&mut self, obs: &[T], actions: &mut [T]) -> Result<(), EvalError> {
        let rows = actions.len() / self.action_dim;
        if actions.len() != rows * self.action_dim {
            return Err(EvalError::ActionLength {
                expected: rows * self.action_dim,
                found: actions.len(),
            });
        }
        self.check_lengths(obs.len(), actions.len(), rows)?;
        for r in 0..rows {
            check_finite_obs(&obs[r * self.obs_dim..(r + 1) * self.obs_dim], r)?;
        }
        self.act_batch(obs, actions);
        for r in 0..rows {
            check_finite_actions(&actions[r * self.action_dim..(r + 1) * self.action_dim], r)?;
        }
        Ok(())
    }

    fn check_lengths(&self, obs: usize, action: usize, rows: usize) -> Result<(), EvalError> {
        if obs != rows * self.obs_dim {
            return Err(EvalError::ObsLength {
                expected: rows * self.obs_dim,
                found: obs,
            });
        }
        if action != rows * self.action_dim {
            return Err(EvalError::ActionLength {
                expected: rows * self.action_dim,
                found: action,
            });
        }
        Ok(())
    }
}

fn check_finite_obs<T: Real>(obs: &[T], row: usize) -> Result<(), EvalError> {
    match obs.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(EvalError::NonFiniteObservation {
            row,
            index,
            value: obs[index].to_f64(),
        }),
        None => Ok(()),
    }
}

fn check_finite_actions<T: Real>(action: &[T], row: usize) -> Result<(), EvalError> {
    match action.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(EvalError::NonFiniteAction { row, index }),
        None => Ok(()),
    }
}

/// Runs the tape once. `regs` holds the observation in its first registers.
#[inline(always)]
fn run<T: Real>(tape: &[Instr<T>], terms: &[(T, Reg)], regs: &mut [T], out: &mut [T]) {
    for ins in tape {
        match *ins {
            Instr::Lin {
                dst,
                start,
                len,
                bias,
            } => {
                let mut acc = bias;
                for &(w, r) in &terms[start as usize..(start + len) as usize] {
                    acc = acc + w * regs[r as usize];
                }
                regs[dst as usize] = acc;
            }
            Instr::Affine { dst, src, w, bias } => {
                regs[dst as usize] = bias + w * regs[src as usize];
            }
            Instr::Mul { dst, a, b } => {
                regs[dst as usize] = ops::mul(regs[a as usize], regs[b as usize]);
            }
            Instr::Div { dst, a, b } => {
                regs[dst as usize] = ops::div(regs[a as usize], regs[b as usize]);
            }
            Instr::Product { dst, a, b } => {
                regs[dst as usize] = regs[a as usize] * regs[b as usize];
            }
            Instr::Quotient { dst, a, b } => {
                regs[dst as usize] = regs[a as usize] / regs[b as usize];
            }
            Instr::Sin { dst, a } => regs[dst as usize] = regs[a as usize].sin(),
            Instr::Cos { dst, a } => regs[dst as usize] = regs[a as usize].cos(),
            Instr::Exp { dst, a } => regs[dst as usize] = ops::exp(regs[a as usize]),
            Instr::Log { dst, a } => regs[dst as usize] = ops::log(regs[a as usize]),
            Instr::Copy { dst, a } => regs[dst as usize] = regs[a as usize],
            Instr::Cond { dst, a, b, c } => {
                regs[dst as usize] =
                    ops::cond(regs[a as usize], regs[b as usize], regs[c as usize]);
            }
            Instr::OutTanh { action, src } => out[action as usize] = regs[src as usize].tanh(),
            Instr::OutScaled {
                action,
                src,
                lo,
                range,
            } => {
                let t = regs[src as usize].tanh();
                out[action as usize] = lo + (t + T::ONE) * T::from_f64(0.5) * range;
            }
        }
    }
}

/// Runs the tape once over a block of [`LANES`] states; `regs[i][l]` is register `i` of state
/// `l`. The same operations as [`run`], lane by lane.
fn run_lanes<T: Real>(
    tape: &[Instr<T>],
    terms: &[(T, Reg)],
    regs: &mut [[T; LANES]],
    out: &mut [[T; LANES]],
) {
    let lanes2 = |x: [T; LANES], y: [T; LANES], f: fn(T, T) -> T| {
        core::array::from_fn::<T, LANES, _>(|l| f(x[l], y[l]))
    };
    for ins in tape {
        match *ins {
            Instr::Lin {
                dst,
                start,
                len,
                bias,
            } => {
                let mut acc = [bias; LANES];
                for &(w, r) in &terms[start as usize..(start + len) as usize] {
                    let x = regs[r as usize];
                    for l in 0..LANES {
                        acc[l] = acc[l] + w * x[l];
                    }
                }
                regs[dst as usize] = acc;
            }
            Instr::Affine { dst, src, w, bias } => {
                regs[dst as usize] = regs[src as usize].map(|x| bias + w * x);
            }
            Instr::Mul { dst, a, b } => {
                regs[dst as usize] = lanes2(regs[a as usize], regs[b as usize], ops::mul);
            }
            Instr::Div { dst, a, b } => {
                regs[dst as usize] = lanes2(regs[a as usize], regs[b as usize], ops::div);
            }
            Instr::Product { dst, a, b } => {
                regs[dst as usize] = lanes2(regs[a as usize], regs[b as usize], |x, y| x * y);
            }
            Instr::Quotient { dst, a, b } => {
                regs[dst as usize] = lanes2(regs[a as usize], regs[b as usize], |x, y| x / y);
            }
            Instr::Sin { dst, a } => regs[dst as usize] = regs[a as usize].map(T::sin),
            Instr::Cos { dst, a } => regs[dst as usize] = regs[a as usize].map(T::cos),
            Instr::Exp { dst, a } => regs[dst as usize] = regs[a as usize].map(ops::exp),
            Instr::Log { dst, a } => regs[dst as usize] = regs[a as usize].map(ops::log),
            Instr::Copy { dst, a } => regs[dst as usize] = regs[a as usize],
            Instr::Cond { dst, a, b, c } => {
                let (x, y, z) = (regs[a as usize], regs[b as usize], regs[c as usize]);
                regs[dst as usize] = core::array::from_fn(|l| ops::cond(x[l], y[l], z[l]));
            }
            Instr::OutTanh { action, src } => {
                out[action as usize] = regs[src as usize].map(T::tanh)
            }
            Instr::OutScaled {
                action,
                src,
                lo,
                range,
            } => {
                out[action as usize] =
                    regs[src as usize].map(|x| lo + (x.tanh() + T::ONE) * T::from_f64(0.5) * range);
            }
        }
    }
}
