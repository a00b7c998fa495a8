//! The compiled form of a policy: a flat register program, and its evaluation.
//!
//! A [`Program`] is a tape of [`Instr`]uctions over one register file laid out as
//! `[observations | constants | temporaries]`. Evaluating copies the observation into the first
//! registers and runs the tape once, front to back: no recursion, no allocation, no branches but
//! the instruction dispatch and the operators' own, and no bounds checks: every operand is
//! checked against the register file once, when the program is built ([`check_operands`]),
//! which is the crate's only `unsafe` besides calling the methods' AVX copies on a CPU that has
//! AVX ([`cpu_has_avx`]). The register file is allocated at compile time in a [`Scratch`]:
//! the program's own one for the one-call methods (`&mut self`), or one per caller for the
//! `_with` methods, which take `&self` so that one program serves several threads.
//!
//! The instruction set follows the network's shape: every operator reads linear combinations of
//! earlier values, so an operator instruction may compute its argument's linear combination
//! itself ([`Instr::ApplyAffine`], [`Instr::ApplyLin`], and the same for the outputs), and a
//! two- or three-argument instruction computes its one-term operands ([`Src`]), which saves a
//! dispatch and a round trip through the register file per operator. How the compiler
//! orders the tape (independent work side by side) is in [`crate::compile`].
//!
//! [`Program::act`] panics on slices of the wrong length, like `copy_from_slice`;
//! [`Program::act_checked`] returns an [`EvalError`] instead, and also reports non-finite
//! observations (which the clamps could otherwise hide: `mul(inf, 1)` is 100) and non-finite
//! actions. The batch variants take rows of observations and actions, row-major, and run the
//! same tape over blocks of [`LANES`] states at once (a second register file, also allocated at
//! compile time): one generic interpreter ([`run`]) serves both, over a [`Pack`] of one value or
//! of `LANES`. In a block, the kernels run in their lane forms ([`crate::kernels::lanes`]),
//! which compile to SIMD in `f32` and return the scalar kernels' bits.

use crate::error::EvalError;
use crate::ops::{self, Real};
use alloc::sync::Arc;
use alloc::vec::Vec;

/// A register index.
pub(crate) type Reg = u32;

/// A one-argument operator an instruction applies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Unary {
    Sin,
    Cos,
    /// Regularized `exp`.
    Exp,
    /// Regularized `log`.
    Log,
}

impl Unary {
    #[inline(always)]
    fn apply<T: Real>(self, x: T) -> T {
        match self {
            Unary::Sin => x.sin(),
            Unary::Cos => x.cos(),
            Unary::Exp => ops::exp(x),
            Unary::Log => ops::log(x),
        }
    }

    /// [`Unary::apply`] to every lane of a batch block, through the kernels' lane forms.
    #[inline(always)]
    fn apply_lanes<T: Real, const N: usize>(self, x: [T; N]) -> [T; N] {
        match self {
            Unary::Sin => T::sin_lanes(x),
            Unary::Cos => T::cos_lanes(x),
            Unary::Exp => ops::exp_lanes(x),
            Unary::Log => core::array::from_fn(|l| ops::log(x[l])),
        }
    }
}

/// An operand of a two- or three-argument instruction: `bias + w * regs[reg]`. A plain
/// register is `w = 1, bias = -0`, which reads it bit for bit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Src<T> {
    pub(crate) reg: Reg,
    pub(crate) w: T,
    pub(crate) bias: T,
}

/// One instruction. Each performs exactly the floating-point operations of the tree evaluator
/// for its node(s), in the same order. `start, len` index the program's shared term list.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Instr<T> {
    /// `dst = bias + w_0*r_0 + w_1*r_1 + ...`, added in order.
    Lin {
        dst: Reg,
        start: u32,
        len: u32,
        bias: T,
    },
    /// `dst = bias + w*src`: a linear combination of one term.
    Affine { dst: Reg, src: Reg, w: T, bias: T },
    /// `dst = op(src)`.
    Apply { op: Unary, dst: Reg, src: Reg },
    /// `dst = op(bias + w*src)`.
    ApplyAffine {
        op: Unary,
        dst: Reg,
        src: Reg,
        w: T,
        bias: T,
    },
    /// `dst = op(bias + w_0*r_0 + ...)`.
    ApplyLin {
        op: Unary,
        dst: Reg,
        start: u32,
        len: u32,
        bias: T,
    },
    /// Regularized `mul`.
    Mul { dst: Reg, a: Src<T>, b: Src<T> },
    /// Regularized `div`.
    Div { dst: Reg, a: Src<T>, b: Src<T> },
    /// Exact `a * b`.
    Product { dst: Reg, a: Src<T>, b: Src<T> },
    /// Exact `a / b`.
    Quotient { dst: Reg, a: Src<T>, b: Src<T> },
    Cond {
        dst: Reg,
        a: Src<T>,
        b: Src<T>,
        c: Src<T>,
    },
    /// `out[action] = transform(src)`, the output transform of [`crate::policy::output_transform`]
    /// with the action's bounds ([`OutMap`]).
    Out { action: u32, src: Reg },
    /// `out[action] = transform(bias + w*src)`.
    OutAffine {
        action: u32,
        src: Reg,
        w: T,
        bias: T,
    },
    /// `out[action] = transform(bias + w_0*r_0 + ...)`.
    OutLin {
        action: u32,
        start: u32,
        len: u32,
        bias: T,
    },
}

/// How an action's `tanh` maps to its bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum OutMap<T> {
    /// Bounds `[-1, 1]`: the action is `tanh(f)`.
    Tanh,
    /// `lo + (tanh(f) + 1) * 0.5 * range`, clamped to `[lo, hi]` (`range = hi - lo`).
    Scaled { lo: T, hi: T, range: T },
}

/// A compiled policy, evaluating in `T` (`f32` or `f64`). Made by [`crate::Policy::compile`].
///
/// A program is its plan (the tape, the weights of its sums, the output maps and the register
/// file's initial contents: observations, constants, temporaries), immutable and shared behind
/// an `Arc`, and a [`Scratch`] of its own: the register files one evaluation writes. Two ways to
/// serve several threads or controllers (`Program<T>` and `Scratch<T>` are `Send` and `Sync`):
///
/// * one `&Program` shared by all, each caller with its own [`Program::scratch`], through the
///   `_with` methods ([`Program::act_with`], ...): nothing of the plan is copied;
/// * `clone()` per caller, then the one-call methods ([`Program::act`], ...), which use the
///   program's own scratch: the clone shares the plan and copies only the register files.
///
/// Both give the same bits. (`Arc` needs atomic pointers: every target with `alloc` and a CAS,
/// the Cortex-M4F's included.)
#[derive(Clone, Debug)]
pub struct Program<T: Real> {
    plan: Arc<Plan<T>>,
    /// The scratch of the one-call methods.
    own: Scratch<T>,
}

/// The register files one evaluation of a [`Program`] writes, made by [`Program::scratch`].
///
/// It belongs to the program (the plan) that made it: its registers start with that plan's
/// constants, and the `_with` methods panic when handed another plan's scratch. Evaluating only
/// overwrites observations and temporaries, so a scratch needs no reset between calls.
#[derive(Clone, Debug)]
pub struct Scratch<T: Real> {
    plan: Arc<Plan<T>>,
    /// The plan's sizes, kept beside the registers: every call checks its slices against them.
    obs_dim: usize,
    action_dim: usize,
    /// The register file of single-state evaluation.
    regs: Vec<T>,
    /// The register file of batch evaluation: [`LANES`] states side by side per register.
    lanes: Vec<[T; LANES]>,
    /// The actions of one batch block, per action dimension.
    lane_out: Vec<[T; LANES]>,
}

/// What a program computes, without the registers it computes in.
#[derive(Debug)]
struct Plan<T: Real> {
    tape: Vec<Instr<T>>,
    terms: Vec<(T, Reg)>,
    out_map: Vec<OutMap<T>>,
    obs_dim: usize,
    /// The register file's initial contents (observations zero, constants, temporaries zero).
    init: Vec<T>,
}

/// States evaluated side by side by the batch methods. Each instruction is dispatched once per
/// block of `LANES` states and its operator applied to all of them, which amortises the dispatch
/// and lets the CPU overlap the independent operator calls.
pub const LANES: usize = 8;

impl<T: Real> Program<T> {
    pub(crate) fn new(
        obs_dim: usize,
        tape: Vec<Instr<T>>,
        terms: Vec<(T, Reg)>,
        out_map: Vec<OutMap<T>>,
        regs: Vec<T>,
    ) -> Self {
        check_operands(&tape, &terms, regs.len(), out_map.len());
        let plan = Arc::new(Plan {
            tape,
            terms,
            out_map,
            obs_dim,
            init: regs,
        });
        Self {
            own: Scratch::for_plan(&plan),
            plan,
        }
    }

    /// A new scratch for this program, for the `_with` methods: what each thread or controller
    /// sharing one `&Program` keeps of its own.
    pub fn scratch(&self) -> Scratch<T> {
        Scratch::for_plan(&self.plan)
    }

    /// Whether `other` shares this program's plan (a clone of it, or of one of its clones).
    pub fn shares_plan_with(&self, other: &Program<T>) -> bool {
        Arc::ptr_eq(&self.plan, &other.plan)
    }

    /// Number of observation values one state has.
    pub fn obs_dim(&self) -> usize {
        self.own.obs_dim
    }

    /// Number of action values one state gets.
    pub fn action_dim(&self) -> usize {
        self.own.action_dim
    }

    /// Number of instructions on the tape (outputs included).
    pub fn n_instructions(&self) -> usize {
        self.plan.tape.len()
    }

    /// Size of the register file (observations, constants and temporaries).
    pub fn n_registers(&self) -> usize {
        self.plan.init.len()
    }

    /// Writes the action for `obs` into `action`.
    ///
    /// # Panics
    /// If `obs.len() != obs_dim()` or `action.len() != action_dim()`.
    #[inline]
    pub fn act(&mut self, obs: &[T], action: &mut [T]) {
        self.own.act(obs, action);
    }

    /// [`Program::act`] in `scratch` instead of the program's own registers, so that one
    /// `&Program` serves any number of callers.
    ///
    /// # Panics
    /// As [`Program::act`], and if `scratch` was made by a program of another plan.
    #[inline]
    pub fn act_with(&self, scratch: &mut Scratch<T>, obs: &[T], action: &mut [T]) {
        self.check_scratch(scratch);
        scratch.act(obs, action);
    }

    /// [`Program::act`] that reports wrong lengths, non-finite observations (nothing is
    /// evaluated then) and non-finite actions (`action` holds them) as errors.
    pub fn act_checked(&mut self, obs: &[T], action: &mut [T]) -> Result<(), EvalError> {
        self.own.act_checked(obs, action)
    }

    /// [`Program::act_checked`] in `scratch` (see [`Program::act_with`]).
    ///
    /// # Panics
    /// If `scratch` was made by a program of another plan.
    pub fn act_checked_with(
        &self,
        scratch: &mut Scratch<T>,
        obs: &[T],
        action: &mut [T],
    ) -> Result<(), EvalError> {
        self.check_scratch(scratch);
        scratch.act_checked(obs, action)
    }

    /// Evaluates `obs.len() / obs_dim()` states: row `r` of `obs` (`obs_dim()` values) gives
    /// row `r` of `actions` (`action_dim()` values). The rows are evaluated in blocks of
    /// [`LANES`]; the results equal [`Program::act`]'s row by row, bit for bit.
    ///
    /// # Panics
    /// If the slices do not hold the same number of whole rows.
    pub fn act_batch(&mut self, obs: &[T], actions: &mut [T]) {
        self.own.act_batch(obs, actions);
    }

    /// [`Program::act_batch`] in `scratch` (see [`Program::act_with`]).
    ///
    /// # Panics
    /// As [`Program::act_batch`], and if `scratch` was made by a program of another plan.
    pub fn act_batch_with(&self, scratch: &mut Scratch<T>, obs: &[T], actions: &mut [T]) {
        self.check_scratch(scratch);
        scratch.act_batch(obs, actions);
    }

    /// [`Program::act_batch`] with the checks of [`Program::act_checked`], reporting the first
    /// offending row. All observations are checked before any row is evaluated.
    pub fn act_batch_checked(&mut self, obs: &[T], actions: &mut [T]) -> Result<(), EvalError> {
        self.own.act_batch_checked(obs, actions)
    }

    /// [`Program::act_batch_checked`] in `scratch` (see [`Program::act_with`]).
    ///
    /// # Panics
    /// If `scratch` was made by a program of another plan.
    pub fn act_batch_checked_with(
        &self,
        scratch: &mut Scratch<T>,
        obs: &[T],
        actions: &mut [T],
    ) -> Result<(), EvalError> {
        self.check_scratch(scratch);
        scratch.act_batch_checked(obs, actions)
    }

    /// The `_with` methods' guard: registers laid out for another plan would hold another
    /// program's constants (and, if smaller, break the bounds [`run`] relies on).
    #[inline(always)]
    fn check_scratch(&self, scratch: &Scratch<T>) {
        assert!(
            Arc::ptr_eq(&self.plan, &scratch.plan),
            "a scratch made by another program (use this program's `scratch()`)"
        );
    }
}

impl<T: Real> Scratch<T> {
    fn for_plan(plan: &Arc<Plan<T>>) -> Self {
        Self {
            plan: Arc::clone(plan),
            obs_dim: plan.obs_dim,
            action_dim: plan.out_map.len(),
            regs: plan.init.clone(),
            lanes: plan.init.iter().map(|&r| [r; LANES]).collect(),
            lane_out: alloc::vec![[T::ZERO; LANES]; plan.out_map.len()],
        }
    }

    #[inline]
    fn act(&mut self, obs: &[T], action: &mut [T]) {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if cpu_has_avx() {
            // SAFETY: the CPU has AVX.
            unsafe { self.act_avx(obs, action) };
            return;
        }
        self.act_body(obs, action);
    }

    /// [`Scratch::act`]'s body compiled for AVX (see [`cpu_has_avx`]).
    ///
    /// # Safety
    /// The CPU must have AVX.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx")]
    unsafe fn act_avx(&mut self, obs: &[T], action: &mut [T]) {
        self.act_body(obs, action);
    }

    /// [`Scratch::act`]'s body.
    #[inline(always)]
    fn act_body(&mut self, obs: &[T], action: &mut [T]) {
        assert_eq!(obs.len(), self.obs_dim, "observation length");
        assert_eq!(action.len(), self.action_dim, "action length");
        self.regs[..self.obs_dim].copy_from_slice(obs);
        // SAFETY: `Program::new` checked the plan's tape against a register file of
        // `init.len()` registers, this one's length, and `action_dim` actions, and `action`
        // has that length (asserted above).
        unsafe {
            run(
                &self.plan.tape,
                &self.plan.terms,
                &self.plan.out_map,
                &mut self.regs,
                action,
            )
        };
    }

    fn act_checked(&mut self, obs: &[T], action: &mut [T]) -> Result<(), EvalError> {
        self.check_lengths(obs.len(), action.len(), 1)?;
        check_finite_obs(obs, 0)?;
        self.act(obs, action);
        check_finite_actions(action, 0)
    }

    fn act_batch(&mut self, obs: &[T], actions: &mut [T]) {
        let (n, a) = (self.obs_dim, self.action_dim);
        let rows = actions.len() / a;
        assert_eq!(actions.len(), rows * a, "action length");
        assert_eq!(obs.len(), rows * n, "observation length");
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if cpu_has_avx() {
            // SAFETY: the CPU has AVX.
            unsafe { self.act_batch_avx(obs, actions, rows) };
            return;
        }
        self.act_batch_body(obs, actions, rows);
    }

    /// [`Scratch::act_batch`]'s body compiled for AVX (see [`cpu_has_avx`]).
    ///
    /// # Safety
    /// The CPU must have AVX.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx")]
    unsafe fn act_batch_avx(&mut self, obs: &[T], actions: &mut [T], rows: usize) {
        self.act_batch_body(obs, actions, rows);
    }

    /// [`Scratch::act_batch`] over `rows` rows, once the lengths are checked.
    #[inline(always)]
    fn act_batch_body(&mut self, obs: &[T], actions: &mut [T], rows: usize) {
        let (n, a) = (self.obs_dim, self.action_dim);
        for first in (0..rows).step_by(LANES) {
            let k = LANES.min(rows - first);
            for l in 0..k {
                let row = &obs[(first + l) * n..(first + l + 1) * n];
                for (i, &v) in row.iter().enumerate() {
                    self.lanes[i][l] = v;
                }
            }
            // SAFETY: `Program::new` checked the tape against `init.len() == lanes.len()`
            // registers and `action_dim` actions, the length of `lane_out`.
            unsafe {
                run(
                    &self.plan.tape,
                    &self.plan.terms,
                    &self.plan.out_map,
                    &mut self.lanes,
                    &mut self.lane_out,
                )
            };
            for l in 0..k {
                let row = &mut actions[(first + l) * a..(first + l + 1) * a];
                for (j, slot) in row.iter_mut().enumerate() {
                    *slot = self.lane_out[j][l];
                }
            }
        }
    }

    fn act_batch_checked(&mut self, obs: &[T], actions: &mut [T]) -> Result<(), EvalError> {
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

/// Whether the evaluation methods can run their AVX copies: this x86-64 CPU has AVX (the
/// `std` feature's runtime detection, cached after the first call). The copies are the same
/// code compiled for AVX (which includes SSE4.1 and the VEX encoding): on an AMD EPYC VM the
/// 58-node `f32` program took 0.85x the time per state and its batches 0.84x
/// (SSE4.1 alone gave about half of that). The same IEEE operations, so the same bits: no FMA
/// is enabled, and the tests compare them with the tree evaluator, which is compiled without
/// AVX. Without `std`, build for the CPU instead (`-C target-cpu=native` or
/// `-C target-feature=+avx`).
#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[inline]
fn cpu_has_avx() -> bool {
    std::arch::is_x86_feature_detected!("avx")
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

/// What one register holds: a single value (one state) or [`LANES`] of them (a batch block).
/// The interpreter is written once against this. Arithmetic is applied lane by lane; the
/// kernels (`unary`, `cond`, `transform`) go through their lane forms, which compile to SIMD.
trait Pack<T: Real>: Copy {
    fn splat(v: T) -> Self;
    fn map(self, f: impl Fn(T) -> T) -> Self;
    fn zip(self, other: Self, f: impl Fn(T, T) -> T) -> Self;
    fn unary(self, op: Unary) -> Self;
    fn cond(self, b: Self, c: Self) -> Self;
    /// The output transform of [`crate::policy::output_transform`] with the action's bounds.
    fn transform(self, map: OutMap<T>) -> Self;
}

impl<T: Real> Pack<T> for T {
    #[inline(always)]
    fn splat(v: T) -> Self {
        v
    }
    #[inline(always)]
    fn map(self, f: impl Fn(T) -> T) -> Self {
        f(self)
    }
    #[inline(always)]
    fn zip(self, other: Self, f: impl Fn(T, T) -> T) -> Self {
        f(self, other)
    }
    #[inline(always)]
    fn unary(self, op: Unary) -> Self {
        op.apply(self)
    }
    #[inline(always)]
    fn cond(self, b: Self, c: Self) -> Self {
        ops::cond(self, b, c)
    }
    #[inline(always)]
    fn transform(self, map: OutMap<T>) -> Self {
        // The same operations as the lanes' form below. With the `tanh` hoisted out of the
        // `match` as there, the single-state program was 2-7 % slower on x86 (A/B runs).
        match map {
            OutMap::Tanh => self.tanh(),
            OutMap::Scaled { lo, hi, range } => map_tanh(self.tanh(), lo, hi, range),
        }
    }
}

impl<T: Real> Pack<T> for [T; LANES] {
    #[inline(always)]
    fn splat(v: T) -> Self {
        [v; LANES]
    }
    #[inline(always)]
    fn map(self, f: impl Fn(T) -> T) -> Self {
        core::array::from_fn(|l| f(self[l]))
    }
    #[inline(always)]
    fn zip(self, other: Self, f: impl Fn(T, T) -> T) -> Self {
        core::array::from_fn(|l| f(self[l], other[l]))
    }
    #[inline(always)]
    fn unary(self, op: Unary) -> Self {
        op.apply_lanes(self)
    }
    #[inline(always)]
    fn cond(self, b: Self, c: Self) -> Self {
        ops::cond_lanes(self, b, c)
    }
    #[inline(always)]
    fn transform(self, map: OutMap<T>) -> Self {
        let t = T::tanh_lanes(self);
        match map {
            OutMap::Tanh => t,
            OutMap::Scaled { lo, hi, range } => t.map(|t| map_tanh(t, lo, hi, range)),
        }
    }
}

/// Checks that every operand of the tape is in range: registers below `n_regs`, term spans
/// inside `terms`, actions below `action_dim`. [`run`] relies on it to read and write the
/// register file without bounds checks, so a compiler bug that broke it is a panic here, when
/// the program is built, never an out-of-bounds access. The tape, terms and register files
/// never change after this.
fn check_operands<T: Real>(
    tape: &[Instr<T>],
    terms: &[(T, Reg)],
    n_regs: usize,
    action_dim: usize,
) {
    let reg_ok = |r: Reg| (r as usize) < n_regs;
    let span_ok = |start: u32, len: u32| {
        (start as usize)
            .checked_add(len as usize)
            .is_some_and(|end| end <= terms.len())
    };
    assert!(
        terms.iter().all(|t| reg_ok(t.1)),
        "a term reads past the register file"
    );
    for ins in tape {
        // Registers: every one `map_registers` visits (its one list of them per instruction).
        let regs_ok = core::cell::Cell::new(true);
        let mut visited = *ins;
        visited.map_registers(|r| {
            regs_ok.set(regs_ok.get() && reg_ok(r));
            r
        });
        let ok = regs_ok.get()
            && match *ins {
                Instr::Lin { start, len, .. } | Instr::ApplyLin { start, len, .. } => {
                    span_ok(start, len)
                }
                Instr::Out { action, .. } | Instr::OutAffine { action, .. } => {
                    (action as usize) < action_dim
                }
                Instr::OutLin {
                    action, start, len, ..
                } => (action as usize) < action_dim && span_ok(start, len),
                // The others have no term span and no action.
                _ => true,
            };
        assert!(ok, "instruction {ins:?} has an operand out of range");
    }
}

/// The register file (or the actions) during [`run`], indexed without bounds checks. Made only
/// in [`run`], over the slices of its safety contract.
struct Regs<'a, P>(&'a mut [P]);

/// `values[i]` without a bounds check, for the slices [`check_operands`] checked the tape
/// against (the register file, `out_map`), within [`run`] (whose contract that is).
#[inline(always)]
fn at<P: Copy>(values: &[P], i: Reg) -> P {
    debug_assert!((i as usize) < values.len());
    // SAFETY: every operand of the tape is below the length of the slice it indexes
    // (`check_operands`, when the program was built; `run`'s contract).
    unsafe { *values.get_unchecked(i as usize) }
}

impl<P: Copy> Regs<'_, P> {
    #[inline(always)]
    fn get(&self, r: Reg) -> P {
        at(self.0, r)
    }
    /// The operand `s`: `bias + w * regs[reg]`.
    #[inline(always)]
    fn src<T: Real>(&self, s: Src<T>) -> P
    where
        P: Pack<T>,
    {
        self.get(s.reg).map(|x| s.bias + s.w * x)
    }
    #[inline(always)]
    fn set(&mut self, r: Reg, v: P) {
        debug_assert!((r as usize) < self.0.len());
        // SAFETY: as in `at`.
        unsafe { *self.0.get_unchecked_mut(r as usize) = v }
    }
}

/// `bias + w_0*r_0 + w_1*r_1 + ...`, in order.
#[inline(always)]
fn linear<T: Real, P: Pack<T>>(terms: &[(T, Reg)], bias: T, regs: &Regs<'_, P>) -> P {
    let mut acc = P::splat(bias);
    for &(w, r) in terms {
        acc = acc.zip(regs.get(r), |a, x| a + w * x);
    }
    acc
}

/// `tanh(f)` mapped to the bounds `[lo, hi]`, `range = hi - lo`, as
/// [`crate::policy::output_transform`] (clamp included).
#[inline(always)]
fn map_tanh<T: Real>(t: T, lo: T, hi: T, range: T) -> T {
    ops::clamp(lo + (t + T::ONE) * T::from_f64(0.5) * range, lo, hi)
}

/// `out[action] = transform(f)` with the action's bounds (`out_map` has one entry per action,
/// like `out`, which [`check_operands`] checked `action` against).
#[inline(always)]
fn emit<T: Real, P: Pack<T>>(out: &mut Regs<'_, P>, out_map: &[OutMap<T>], action: u32, f: P) {
    out.set(action, f.transform(at(out_map, action)));
}

/// Runs the tape once. `regs` holds the observation in its first registers.
///
/// # Safety
/// `tape` and `terms` must have passed [`check_operands`] for `regs.len()` registers and
/// `out.len() == out_map.len()` actions: operands are not bounds-checked here.
#[inline(always)]
unsafe fn run<T: Real, P: Pack<T>>(
    tape: &[Instr<T>],
    terms: &[(T, Reg)],
    out_map: &[OutMap<T>],
    regs: &mut [P],
    out: &mut [P],
) {
    let mut regs = Regs(regs);
    let mut out = Regs(out);
    let span = |start: u32, len: u32| {
        let range = start as usize..start as usize + len as usize;
        debug_assert!(range.end <= terms.len());
        // SAFETY: `check_operands` proved every span of the tape inside `terms` (the
        // function's contract).
        unsafe { terms.get_unchecked(range) }
    };
    for ins in tape {
        match *ins {
            Instr::Lin {
                dst,
                start,
                len,
                bias,
            } => {
                let v = linear(span(start, len), bias, &regs);
                regs.set(dst, v);
            }
            Instr::Affine { dst, src, w, bias } => {
                regs.set(dst, regs.get(src).map(|x| bias + w * x));
            }
            Instr::Apply { op, dst, src } => {
                regs.set(dst, regs.get(src).unary(op));
            }
            Instr::ApplyAffine {
                op,
                dst,
                src,
                w,
                bias,
            } => regs.set(dst, regs.get(src).map(|x| bias + w * x).unary(op)),
            Instr::ApplyLin {
                op,
                dst,
                start,
                len,
                bias,
            } => {
                let v = linear(span(start, len), bias, &regs).unary(op);
                regs.set(dst, v);
            }
            Instr::Mul { dst, a, b } => {
                regs.set(dst, regs.src(a).zip(regs.src(b), ops::mul));
            }
            Instr::Div { dst, a, b } => {
                regs.set(dst, regs.src(a).zip(regs.src(b), ops::div));
            }
            Instr::Product { dst, a, b } => {
                regs.set(dst, regs.src(a).zip(regs.src(b), |x, y| x * y));
            }
            Instr::Quotient { dst, a, b } => {
                regs.set(dst, regs.src(a).zip(regs.src(b), |x, y| x / y));
            }
            Instr::Cond { dst, a, b, c } => {
                regs.set(dst, regs.src(a).cond(regs.src(b), regs.src(c)));
            }
            Instr::Out { action, src } => emit(&mut out, out_map, action, regs.get(src)),
            Instr::OutAffine {
                action,
                src,
                w,
                bias,
            } => emit(
                &mut out,
                out_map,
                action,
                regs.get(src).map(|x| bias + w * x),
            ),
            Instr::OutLin {
                action,
                start,
                len,
                bias,
            } => emit(
                &mut out,
                out_map,
                action,
                linear(span(start, len), bias, &regs),
            ),
        }
    }
}

impl<T> Instr<T> {
    /// Rewrites every register operand (not `terms`, which the caller rewrites).
    pub(crate) fn map_registers(&mut self, f: impl Fn(Reg) -> Reg) {
        match self {
            Instr::Lin { dst, .. } | Instr::ApplyLin { dst, .. } => *dst = f(*dst),
            Instr::Affine { dst, src, .. }
            | Instr::Apply { dst, src, .. }
            | Instr::ApplyAffine { dst, src, .. } => {
                *dst = f(*dst);
                *src = f(*src);
            }
            Instr::Mul { dst, a, b }
            | Instr::Div { dst, a, b }
            | Instr::Product { dst, a, b }
            | Instr::Quotient { dst, a, b } => {
                *dst = f(*dst);
                a.reg = f(a.reg);
                b.reg = f(b.reg);
            }
            Instr::Cond { dst, a, b, c } => {
                *dst = f(*dst);
                a.reg = f(a.reg);
                b.reg = f(b.reg);
                c.reg = f(c.reg);
            }
            Instr::Out { src, .. } | Instr::OutAffine { src, .. } => *src = f(*src),
            Instr::OutLin { .. } => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;

    /// `x0 + x1` into action 0, over two observation registers, as the compiler would emit it.
    fn program(tape: Vec<Instr<f64>>, terms: Vec<(f64, Reg)>) -> Program<f64> {
        Program::new(2, tape, terms, vec![OutMap::Tanh], vec![0.0; 2])
    }

    #[test]
    fn an_in_range_tape_is_accepted() {
        let mut p = program(
            vec![Instr::OutLin {
                action: 0,
                start: 0,
                len: 2,
                bias: 0.0,
            }],
            vec![(1.0, 0), (1.0, 1)],
        );
        let mut a = [0.0];
        p.act(&[0.25, 0.5], &mut a);
        assert_eq!(a[0], crate::kernels::tanh(0.75));
    }

    // Each operand `run` reads unchecked is checked when the program is built.
    #[test]
    #[should_panic(expected = "operand out of range")]
    fn a_register_past_the_file_is_refused() {
        program(vec![Instr::Out { action: 0, src: 2 }], vec![]);
    }

    #[test]
    #[should_panic(expected = "operand out of range")]
    fn an_action_past_the_outputs_is_refused() {
        program(vec![Instr::Out { action: 1, src: 0 }], vec![]);
    }

    #[test]
    #[should_panic(expected = "operand out of range")]
    fn a_span_past_the_terms_is_refused() {
        let tape = vec![Instr::Lin {
            dst: 1,
            start: 1,
            len: 1,
            bias: 0.0,
        }];
        program(tape, vec![(1.0, 0)]);
    }

    #[test]
    #[should_panic(expected = "reads past the register file")]
    fn a_term_past_the_file_is_refused() {
        program(vec![], vec![(1.0, 5)]);
    }
}
