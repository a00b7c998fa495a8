//! The symbolic network's forward and backward pass as one candle operation on the CPU.
//!
//! Written with candle's tensor operations ([`super::network`]'s autograd path), one forward
//! pass of the symbolic network is a few dozen small operations per layer (a weight reorder,
//! a batched product, a `narrow` per operator argument, a clamp and its masks per regularized
//! argument, the penalties, a `cat`), and candle's autograd adds about three times as many in
//! the backward pass, each allocating its output and each batched product looping over
//! hundreds of tiny matrices. On the CPU setting's sizes that overhead, not arithmetic, is
//! what the network costs (on Half-Cheetah-vel, about a third of a gradient step). Here one
//! [`CustomOp3`] evaluates every group's network in one pass over its own small working set
//! (the inputs, each layer's pre-activations and outputs, `B` states wide), keeps the working
//! sets when a gradient will be asked for, and its backward pass walks them back (recomputing
//! a working set only where none was kept; the operators' values, the sines and logarithms
//! among them, are then not evaluated twice):
//!
//! ```text
//! forward : h_l = W_l x_l + b_l ; x_{l+1} = [x_l, ops(h_l)] ; f = w_out . x_L + b_out
//! backward: dx_L = w_out df ; per layer, last first:
//!           dh = dout * op'(h) + dpenalty * penalty'(h) ; dW_l = dh x_l^T ; db_l = sum dh ;
//!           dx_l += W_l^T dh
//! ```
//!
//! Values are the runtime's operators (`csp_runtime::ops`, the deployed formula's own
//! arithmetic); derivatives are those candle's autograd takes of the autograd path (a clamp's
//! gradient is its inside mask, a ReLU's is `x >= 0`, `abs`'s is `x >= 0 ? 1 : -1`). Only the
//! order of the sums differs, so the two paths agree to rounding (tested below against
//! autograd and finite differences). The gradient with respect to the network inputs is not
//! computed: they are observations, never trained.
//!
//! Group `g` reads input `(g / inner) % n_inputs_sets`: the actor evaluates `S x T x A` groups
//! (mask sample, task, action dimension) on the `T` tasks' states without copying each task's
//! states `S x A` times.

use crate::nets::fused::{float_map3, with_cpu_slices};
use anyhow::Result;
use candle_core::{CpuStorage, CustomOp3, DType, Layout, Shape, Tensor, WithDType};
use csp_runtime::ops::{
    self as rt, DIV_MIN_DENOMINATOR, EXP_MAX, EXP_MIN, LOG_MIN, MUL_CLAMP, Real,
};
use csp_runtime::{Op, SymbolicArch};
use rayon::prelude::*;
use std::sync::{Arc, Mutex, PoisonError};

/// One layer of the network in the runtime's flat layout.
#[derive(Clone, Debug)]
struct Layer {
    ops: Vec<Op>,
    in_width: usize,
    slots: usize,
    weight_offset: usize,
    bias_offset: usize,
    /// First row of this layer's pre-activations in a group's `h` buffer.
    h_offset: usize,
}

/// The network's shape, shared by the forward and backward operations.
#[derive(Debug)]
pub struct Plan {
    layers: Vec<Layer>,
    n_inputs: usize,
    final_width: usize,
    output_offset: usize,
    n_weights: usize,
    n_biases: usize,
    total_slots: usize,
}

impl Plan {
    pub fn new(arch: &SymbolicArch) -> Self {
        let mut h_offset = 0;
        let layers = arch
            .layers()
            .iter()
            .zip(arch.layer_layouts())
            .map(|(ops, l)| {
                let layer = Layer {
                    ops: ops.clone(),
                    in_width: l.in_width,
                    slots: l.slots,
                    weight_offset: l.weight_offset,
                    bias_offset: l.bias_offset,
                    h_offset,
                };
                h_offset += l.slots;
                layer
            })
            .collect();
        Self {
            layers,
            n_inputs: arch.n_inputs(),
            final_width: arch.final_width(),
            output_offset: arch.output_weight_offset(),
            n_weights: arch.n_weights(),
            n_biases: arch.n_biases(),
            total_slots: h_offset,
        }
    }
}

/// `f` and the penalty sum of `G` networks: `weights: [G, n_weights]` (already masked),
/// `biases: [G, n_biases]`, `x: [X, n_inputs, B]` read by group `g` at `(g / inner) % X`.
/// Returns `[G, B + 1]`: each group's `B` outputs, then its summed operator penalties (zero
/// unless `with_penalty`). CPU tensors of `f32` or `f64` only.
pub fn forward(
    plan: &Arc<Plan>,
    weights: &Tensor,
    biases: &Tensor,
    x: &Tensor,
    inner: usize,
    with_penalty: bool,
) -> Result<Tensor> {
    let op = SymbolicOp {
        plan: plan.clone(),
        inner,
        with_penalty,
        keep: weights.track_op() || biases.track_op(),
        kept: Mutex::new(None),
    };
    Ok(weights
        .contiguous()?
        .apply_op3(&biases.contiguous()?, &x.contiguous()?, op)?)
}

/// The forward operation; its `bwd` is the hand-written backward pass.
struct SymbolicOp {
    plan: Arc<Plan>,
    inner: usize,
    with_penalty: bool,
    /// Whether the forward pass keeps every group's working set for the backward pass: when
    /// a gradient can flow to the weights or biases (the actor loss), not for the targets'
    /// actions, which are never differentiated.
    keep: bool,
    /// The kept working sets, `[G, (final_width + total_slots) * B]` (each group's `x` rows,
    /// then its `h` rows): the backward pass reads them instead of evaluating every operator
    /// again, and takes them (a second backward pass recomputes).
    kept: Mutex<Option<CpuStorage>>,
}

/// Sizes of one call, checked against the plan.
#[derive(Clone, Copy, Debug)]
struct Dims {
    groups: usize,
    input_sets: usize,
    batch: usize,
}

impl SymbolicOp {
    fn dims(&self, w: &Shape, b: &Shape, x: &Shape) -> candle_core::Result<Dims> {
        let p = &self.plan;
        let (g, nw) = w.dims2()?;
        let (g2, nb) = b.dims2()?;
        let (sets, n, batch) = x.dims3()?;
        if nw != p.n_weights || nb != p.n_biases || g2 != g || n != p.n_inputs {
            candle_core::bail!(
                "fused symbolic network: weights {w:?}, biases {b:?}, inputs {x:?} do not fit an architecture of {} weights, {} biases, {} inputs",
                p.n_weights,
                p.n_biases,
                p.n_inputs
            );
        }
        if sets == 0 || self.inner == 0 {
            candle_core::bail!("fused symbolic network: no input sets");
        }
        Ok(Dims {
            groups: g,
            input_sets: sets,
            batch,
        })
    }

    fn input_of(&self, g: usize, d: Dims) -> usize {
        (g / self.inner) % d.input_sets
    }
}

impl CustomOp3 for SymbolicOp {
    fn name(&self) -> &'static str {
        "symbolic-network"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let d = self.dims(l1.shape(), l2.shape(), l3.shape())?;
        let shape = Shape::from((d.groups, d.batch + 1));
        let storage = float_map3(
            "fused symbolic network",
            [(s1, l1), (s2, l2), (s3, l3)],
            |w, b, x| self.forward_all(w, b, x, d),
            |w, b, x| self.forward_all(w, b, x, d),
        )?;
        Ok((storage, shape))
    }

    fn bwd(
        &self,
        weights: &Tensor,
        biases: &Tensor,
        x: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let d = self.dims(weights.shape(), biases.shape(), x.shape())?;
        let dev = weights.device();
        let (dw, db) = match weights.dtype() {
            DType::F32 => {
                let (dw, db) = self.backward_all::<f32>(weights, biases, x, grad, d)?;
                (
                    Tensor::from_vec(dw, weights.shape(), dev)?,
                    Tensor::from_vec(db, biases.shape(), dev)?,
                )
            }
            DType::F64 => {
                let (dw, db) = self.backward_all::<f64>(weights, biases, x, grad, d)?;
                (
                    Tensor::from_vec(dw, weights.shape(), dev)?,
                    Tensor::from_vec(db, biases.shape(), dev)?,
                )
            }
            dt => candle_core::bail!("fused symbolic network: unsupported dtype {dt:?}"),
        };
        Ok((Some(dw), Some(db), None))
    }
}

/// The length of one group's working set: every layer's inputs and outputs (`x`, rows of `B`)
/// and pre-activations (`h`), in one buffer, `x`'s rows first.
fn working_set_len(p: &Plan, batch: usize) -> usize {
    (p.final_width + p.total_slots) * batch
}

/// A group's working set, split into its `x` and `h` rows.
fn split_working_set<'a, T>(p: &Plan, batch: usize, ws: &'a mut [T]) -> (&'a mut [T], &'a mut [T]) {
    ws.split_at_mut(p.final_width * batch)
}

/// The backward pass's per-thread buffers: a working set (recomputed when none was kept) and
/// the gradients of its rows.
struct Scratch<T> {
    ws: Vec<T>,
    dx: Vec<T>,
    dh: Vec<T>,
}

impl<T: Real> Scratch<T> {
    fn new(p: &Plan, batch: usize, recompute: bool) -> Self {
        let ws = if recompute {
            working_set_len(p, batch)
        } else {
            0
        };
        Self {
            ws: vec![T::ZERO; ws],
            dx: vec![T::ZERO; p.final_width * batch],
            dh: vec![T::ZERO; p.total_slots * batch],
        }
    }
}

impl SymbolicOp {
    fn forward_all<T: Real + WithDType>(&self, w: &[T], b: &[T], x: &[T], d: Dims) -> Vec<T> {
        let p = &*self.plan;
        let (nw, nb, batch) = (p.n_weights, p.n_biases, d.batch);
        let set = p.n_inputs * batch;
        let len = working_set_len(p, batch);
        let mut out = vec![T::ZERO; d.groups * (batch + 1)];
        let run = |g: usize, ws: &mut [T], row: &mut [T]| {
            let k = self.input_of(g, d);
            let group = (&w[g * nw..][..nw], &b[g * nb..][..nb], &x[k * set..][..set]);
            let ws = split_working_set(p, batch, ws);
            row[batch] = dispatch::forward(p, group, batch, self.with_penalty, ws, row);
        };
        if self.keep {
            let mut sets = vec![T::ZERO; d.groups * len];
            out.par_chunks_mut(batch + 1)
                .zip(sets.par_chunks_mut(len))
                .enumerate()
                .for_each(|(g, (row, ws))| run(g, ws, row));
            *self.kept.lock().unwrap_or_else(PoisonError::into_inner) =
                Some(T::to_cpu_storage_owned(sets));
        } else {
            out.par_chunks_mut(batch + 1)
                .enumerate()
                .for_each_init(|| vec![T::ZERO; len], |ws, (g, row)| run(g, ws, row));
        }
        out
    }

    fn backward_all<T: Real + WithDType>(
        &self,
        weights: &Tensor,
        biases: &Tensor,
        x: &Tensor,
        grad: &Tensor,
        d: Dims,
    ) -> candle_core::Result<(Vec<T>, Vec<T>)> {
        let grad = grad.contiguous()?;
        let tensors = [weights, biases, x, &grad];
        with_cpu_slices("fused symbolic network", tensors, |[w, b, xv, gv]| {
            self.backward_slices(w, b, xv, gv, d)
        })?
    }

    /// [`Self::backward_all`] on the inputs' elements.
    fn backward_slices<T: Real + WithDType>(
        &self,
        w: &[T],
        b: &[T],
        xv: &[T],
        gv: &[T],
        d: Dims,
    ) -> candle_core::Result<(Vec<T>, Vec<T>)> {
        let p = &*self.plan;
        let (nw, nb, batch) = (p.n_weights, p.n_biases, d.batch);
        let kept = self
            .kept
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take();
        let kept = kept.as_ref().map(|s| s.as_slice::<T>()).transpose()?;
        let set = p.n_inputs * batch;
        let len = working_set_len(p, batch);
        let mut dw = vec![T::ZERO; d.groups * nw];
        let mut db = vec![T::ZERO; d.groups * nb];
        let kept = kept.filter(|sets| sets.len() == d.groups * len);
        dw.par_chunks_mut(nw)
            .zip(db.par_chunks_mut(nb))
            .enumerate()
            .for_each_init(
                || Scratch::new(p, batch, kept.is_none()),
                |s, (g, grads)| {
                    let k = self.input_of(g, d);
                    let gg = &gv[g * (batch + 1)..][..batch + 1];
                    let group = (
                        &w[g * nw..][..nw],
                        &b[g * nb..][..nb],
                        &xv[k * set..][..set],
                    );
                    let dpen = if self.with_penalty {
                        gg[batch]
                    } else {
                        T::ZERO
                    };
                    let ws = match kept {
                        Some(sets) => WorkingSet::Kept(&sets[g * len..][..len]),
                        None => WorkingSet::Recompute(&mut s.ws),
                    };
                    let dws = (&mut s.dx[..], &mut s.dh[..]);
                    dispatch::backward(p, group, (&gg[..batch], dpen), batch, ws, dws, grads);
                },
            );
        Ok((dw, db))
    }
}

/// Lanes of the partial sums below: eight independent accumulators let the compiler keep
/// them in one SIMD register (a single running sum cannot be reordered, so it would not).
const LANES: usize = 8;

/// Dot products computed together in [`dots_with_rows`]: as many independent sums in flight.
const DOTS: usize = 4;

/// `out[c] = sum_i a[i] * rows[c * B + i]` for every `c < out.len()`, [`DOTS`] rows at a time
/// (each summed as it would be alone, without one sum waiting on the last).
#[inline(always)]
fn dots_with_rows<T: Real>(a: &[T], rows: &[T], batch: usize, out: &mut [T]) {
    let row = |c: usize| &rows[c * batch..][..batch];
    let full = out.len() - out.len() % DOTS;
    for c in (0..full).step_by(DOTS) {
        let d: [T; DOTS] = dots(a, [row(c), row(c + 1), row(c + 2), row(c + 3)]);
        out[c..c + DOTS].copy_from_slice(&d);
    }
    for (c, o) in out.iter_mut().enumerate().skip(full) {
        *o = dots(a, [row(c)])[0];
    }
}

/// `sum_i a[i] * b_k[i]` for each `b_k` of `b`, in [`LANES`] partial sums: the order of the
/// additions does not depend on `N`.
#[inline(always)]
fn dots<T: Real, const N: usize>(a: &[T], b: [&[T]; N]) -> [T; N] {
    let n = a.len();
    let full = n - n % LANES;
    let mut acc = [[T::ZERO; LANES]; N];
    for i in (0..full).step_by(LANES) {
        let x = &a[i..i + LANES];
        for k in 0..N {
            let y = &b[k][i..i + LANES];
            for l in 0..LANES {
                acc[k][l] = acc[k][l] + x[l] * y[l];
            }
        }
    }
    let mut out = [T::ZERO; N];
    for k in 0..N {
        let tail = a[full..]
            .iter()
            .zip(&b[k][full..n])
            .fold(T::ZERO, |s, (&x, &y)| s + x * y);
        out[k] = acc[k].iter().fold(tail, |s, &v| s + v);
    }
    out
}

/// `sum_i a[i]`, in [`LANES`] partial sums.
#[inline(always)]
fn sum<T: Real>(a: &[T]) -> T {
    let mut acc = [T::ZERO; LANES];
    let ac = a.chunks_exact(LANES);
    let tail = ac.remainder().iter().fold(T::ZERO, |s, &x| s + x);
    for x in ac {
        for l in 0..LANES {
            acc[l] = acc[l] + x[l];
        }
    }
    acc.iter().fold(tail, |s, &v| s + v)
}

#[inline(always)]
fn relu<T: Real>(v: T) -> T {
    if v > T::ZERO { v } else { T::ZERO }
}

/// `1` where `v >= 0` (the ReLU's gradient as candle takes it), else `0`.
#[inline(always)]
fn step<T: Real>(v: T) -> T {
    if v >= T::ZERO { T::ONE } else { T::ZERO }
}

/// `1` where `lo <= v <= hi` (a clamp's gradient), else `0`.
#[inline(always)]
fn inside<T: Real>(v: T, lo: T, hi: T) -> T {
    if v >= lo && v <= hi { T::ONE } else { T::ZERO }
}

/// Fills one group's working set, `x` (inputs, then every operator output) and `h`; returns
/// the group's penalty sum when asked (else zero).
#[inline(always)]
fn forward_group<T: Real>(
    p: &Plan,
    w: &[T],
    b: &[T],
    x0: &[T],
    batch: usize,
    with_penalty: bool,
    (x, h_all): (&mut [T], &mut [T]),
) -> T {
    x[..x0.len()].copy_from_slice(x0);
    let mut penalty = T::ZERO;
    for l in &p.layers {
        let (xs, outs) = x.split_at_mut(l.in_width * batch);
        let h = &mut h_all[l.h_offset * batch..][..l.slots * batch];
        for (r, hr) in h.chunks_exact_mut(batch).enumerate() {
            let wr = &w[l.weight_offset + r * l.in_width..][..l.in_width];
            combine(hr, b[l.bias_offset + r], wr, xs, batch);
        }
        let h = &*h;
        let mut slot = 0;
        for (k, &op) in l.ops.iter().enumerate() {
            let out = &mut outs[k * batch..][..batch];
            let first = &h[slot * batch..][..batch];
            penalty =
                penalty + apply_rows(op, first, arg_or(h, slot, op, batch), out, with_penalty);
            slot += op.arity();
        }
    }
    penalty
}

/// The second and third argument rows of `op` at `slot` (empty for unary operators).
fn arg_or<T>(h: &[T], slot: usize, op: Op, batch: usize) -> (&[T], &[T]) {
    let row = |j: usize| {
        if j < op.arity() {
            &h[(slot + j) * batch..][..batch]
        } else {
            &h[..0]
        }
    };
    (row(1), row(2))
}

/// `out = op(a, b, c)` row-wise with the runtime's operators; returns the summed penalty.
#[inline(always)]
fn apply_rows<T: Real>(op: Op, a: &[T], (b, c): (&[T], &[T]), out: &mut [T], pen: bool) -> T {
    // Slices of the output's length, so that the loops below carry no bounds checks and
    // vectorize.
    let n = out.len();
    let a = &a[..n];
    let f = T::from_f64;
    let mut p = T::ZERO;
    match op {
        Op::Mul => {
            let b = &b[..n];
            for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
                *o = rt::mul(x, y);
            }
            if pen {
                let m = f(MUL_CLAMP);
                let excess = |v: T| relu(abs(v) - m);
                p = sum_of(a, excess) + sum_of(b, excess);
            }
        }
        Op::Div => {
            let b = &b[..n];
            for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
                *o = rt::div(x, y);
            }
            if pen {
                let m = f(DIV_MIN_DENOMINATOR);
                p = sum_of(b, |v| relu(m - v));
            }
        }
        Op::Sin => a.iter().zip(out).for_each(|(&v, o)| *o = v.sin()),
        Op::Cos => a.iter().zip(out).for_each(|(&v, o)| *o = v.cos()),
        Op::Exp => {
            a.iter().zip(out).for_each(|(&v, o)| *o = rt::exp(v));
            if pen {
                let (lo, hi) = (f(EXP_MIN), f(EXP_MAX));
                p = sum_of(a, |v| relu(v - hi) + relu(lo - v));
            }
        }
        Op::Log => {
            a.iter().zip(out).for_each(|(&v, o)| *o = rt::log(v));
            if pen {
                let lo = f(LOG_MIN);
                p = sum_of(a, |v| relu(lo - v));
            }
        }
        Op::Id => out.copy_from_slice(a),
        Op::Cond => {
            let (b, c) = (&b[..n], &c[..n]);
            for (((o, &x), &y), &z) in out.iter_mut().zip(a).zip(b).zip(c) {
                *o = rt::cond(x, y, z);
            }
        }
    }
    p
}

/// `sum_i g(a[i])`, in [`LANES`] partial sums (as [`sum`]).
#[inline(always)]
fn sum_of<T: Real>(a: &[T], g: impl Fn(T) -> T) -> T {
    let mut acc = [T::ZERO; LANES];
    let chunks = a.chunks_exact(LANES);
    let tail = chunks.remainder().iter().fold(T::ZERO, |s, &x| s + g(x));
    for x in chunks {
        for l in 0..LANES {
            acc[l] = acc[l] + g(x[l]);
        }
    }
    acc.iter().fold(tail, |s, &v| s + v)
}

#[inline(always)]
fn abs<T: Real>(v: T) -> T {
    if v < T::ZERO { -v } else { v }
}

/// `row[..B] = w_out . x + b_out`.
#[inline(always)]
fn output<T: Real>(p: &Plan, w: &[T], b_out: T, x: &[T], batch: usize, row: &mut [T]) {
    let wo = &w[p.output_offset..][..p.final_width];
    combine(&mut row[..batch], b_out, wo, x, batch);
}

/// States per block of [`combine`] and [`combine_transposed`]: the accumulators held in
/// registers across a whole weighted sum. Each state's sum adds its terms in the same order
/// whatever the block, so the width changes the speed, never the bits. A wide block first
/// (four AVX-512 or eight AVX registers of `f32`: as many independent additions in flight, so
/// the sum is not held up by each addition's latency), then narrow ones, then single states.
const WIDE_BLOCK: usize = 64;
const BLOCK: usize = 16;

/// `out[j] = bias + sum_c w[c] * x[c * B + j]` for every state `j`: the sum runs in
/// registers, a block of states at a time, reading each input row once per block.
#[inline(always)]
fn combine<T: Real>(out: &mut [T], bias: T, w: &[T], x: &[T], batch: usize) {
    let mut j = 0;
    while j + WIDE_BLOCK <= batch {
        combine_block::<T, WIDE_BLOCK>(out, bias, w, x, (batch, j));
        j += WIDE_BLOCK;
    }
    while j + BLOCK <= batch {
        combine_block::<T, BLOCK>(out, bias, w, x, (batch, j));
        j += BLOCK;
    }
    for j in j..batch {
        out[j] = w
            .iter()
            .enumerate()
            .fold(bias, |s, (c, &wv)| s + wv * x[c * batch + j]);
    }
}

/// [`combine`] for the `N` states from `j`.
#[inline(always)]
fn combine_block<T: Real, const N: usize>(
    out: &mut [T],
    bias: T,
    w: &[T],
    x: &[T],
    (batch, j): (usize, usize),
) {
    let mut acc = [bias; N];
    for (c, &wv) in w.iter().enumerate() {
        let xc = &x[c * batch + j..][..N];
        for l in 0..N {
            acc[l] = acc[l] + wv * xc[l];
        }
    }
    out[j..j + N].copy_from_slice(&acc);
}

/// `dx[c * B + j] += sum_r w[r * stride + c] * dh[r * B + j]` for `c < in_width`: the input
/// gradient of one layer, in registers as [`combine`].
#[inline(always)]
fn combine_transposed<T: Real>(
    dx: &mut [T],
    w: &[T],
    dh: &[T],
    (slots, in_width): (usize, usize),
    batch: usize,
) {
    for c in 0..in_width {
        let row = &mut dx[c * batch..][..batch];
        let mut j = 0;
        while j + WIDE_BLOCK <= batch {
            transposed_block::<T, WIDE_BLOCK>(row, w, dh, (slots, in_width), (batch, c, j));
            j += WIDE_BLOCK;
        }
        while j + BLOCK <= batch {
            transposed_block::<T, BLOCK>(row, w, dh, (slots, in_width), (batch, c, j));
            j += BLOCK;
        }
        for j in j..batch {
            row[j] = (0..slots).fold(row[j], |s, r| s + w[r * in_width + c] * dh[r * batch + j]);
        }
    }
}

/// [`combine_transposed`] for input `c` and the `N` states from `j`.
#[inline(always)]
fn transposed_block<T: Real, const N: usize>(
    row: &mut [T],
    w: &[T],
    dh: &[T],
    (slots, in_width): (usize, usize),
    (batch, c, j): (usize, usize, usize),
) {
    // A copy, not `array::from_fn`, which is not inlined here and spills the block.
    let mut acc = [T::ZERO; N];
    acc.copy_from_slice(&row[j..j + N]);
    for r in 0..slots {
        let wv = w[r * in_width + c];
        let d = &dh[r * batch + j..][..N];
        for l in 0..N {
            acc[l] = acc[l] + wv * d[l];
        }
    }
    row[j..j + N].copy_from_slice(&acc);
}

/// The gradients of one group's weights and biases from `df` (the outputs' gradient) and
/// `dpen` (the penalty sum's), from the working set `(x, h)` that [`forward_group`] filled;
/// `(dx, dh)` are the buffers for the gradients of its rows.
#[expect(clippy::too_many_arguments, reason = "one group's backward pass")]
#[inline(always)]
fn backward_group<T: Real>(
    p: &Plan,
    w: &[T],
    df: &[T],
    dpen: T,
    batch: usize,
    (x, h_all): (&[T], &[T]),
    (dx, dh_all): (&mut [T], &mut [T]),
    (dw, db): (&mut [T], &mut [T]),
) {
    dots_with_rows(df, x, batch, &mut dw[p.output_offset..][..p.final_width]);
    for c in 0..p.final_width {
        let wv = w[p.output_offset + c];
        for (d, &g) in dx[c * batch..][..batch].iter_mut().zip(df) {
            *d = wv * g;
        }
    }
    db[p.n_biases - 1] = sum(df);
    for l in p.layers.iter().rev() {
        let h = &h_all[l.h_offset * batch..][..l.slots * batch];
        let dh = &mut dh_all[..l.slots * batch];
        let (dxs, douts) = dx.split_at_mut(l.in_width * batch);
        let mut slot = 0;
        for (k, &op) in l.ops.iter().enumerate() {
            let dout = &douts[k * batch..][..batch];
            let n = op.arity();
            op_grad(
                op,
                &h[slot * batch..][..n * batch],
                dout,
                dpen,
                &mut dh[slot * batch..][..n * batch],
                batch,
            );
            slot += n;
        }
        let xs = &x[..l.in_width * batch];
        for (r, dhr) in dh.chunks_exact(batch).enumerate() {
            db[l.bias_offset + r] = sum(dhr);
            let base = l.weight_offset + r * l.in_width;
            dots_with_rows(dhr, xs, batch, &mut dw[base..][..l.in_width]);
        }
        let wl = &w[l.weight_offset..][..l.slots * l.in_width];
        combine_transposed(dxs, wl, dh, (l.slots, l.in_width), batch);
    }
}

/// The gradient of `op`'s arguments (`h`: its `arity` rows of pre-activations) from its
/// output's gradient `dout` and the penalty sum's gradient `dpen`, into `dh` (same rows).
#[inline(always)]
fn op_grad<T: Real>(op: Op, h: &[T], dout: &[T], dpen: T, dh: &mut [T], batch: usize) {
    let f = T::from_f64;
    // Slices of known length `batch`: no bounds checks in the loops below.
    let dout = &dout[..batch];
    let (h0, rest) = h.split_at(batch);
    let (d0, drest) = dh.split_at_mut(batch);
    match op {
        Op::Mul => {
            let (h1, d1) = (&rest[..batch], &mut drest[..batch]);
            let m = f(MUL_CLAMP);
            for i in 0..batch {
                let (a, b) = (h0[i], h1[i]);
                let (ac, bc) = (rt::clamp(a, -m, m), rt::clamp(b, -m, m));
                // d relu(|x| - m) / dx = step(|x| - m) * (x >= 0 ? 1 : -1).
                let pen = |x: T| step(abs(x) - m) * if x >= T::ZERO { T::ONE } else { -T::ONE };
                d0[i] = dout[i] * bc * inside(a, -m, m) + dpen * pen(a);
                d1[i] = dout[i] * ac * inside(b, -m, m) + dpen * pen(b);
            }
        }
        Op::Div => {
            let (h1, d1) = (&rest[..batch], &mut drest[..batch]);
            let m = f(DIV_MIN_DENOMINATOR);
            for i in 0..batch {
                let (a, b) = (h0[i], h1[i]);
                if b >= m {
                    d0[i] = dout[i] / b;
                    d1[i] = -(dout[i] * a / (b * b)) - dpen * step(m - b);
                } else {
                    d0[i] = T::ZERO;
                    d1[i] = -(dpen * step(m - b));
                }
            }
        }
        Op::Sin => (0..batch).for_each(|i| d0[i] = dout[i] * h0[i].cos()),
        Op::Cos => (0..batch).for_each(|i| d0[i] = -(dout[i] * h0[i].sin())),
        Op::Exp => {
            let (lo, hi) = (f(EXP_MIN), f(EXP_MAX));
            for i in 0..batch {
                let x = h0[i];
                d0[i] =
                    dout[i] * rt::exp(x) * inside(x, lo, hi) + dpen * (step(x - hi) - step(lo - x));
            }
        }
        Op::Log => {
            let lo = f(LOG_MIN);
            for i in 0..batch {
                let x = h0[i];
                let g = if x >= lo { dout[i] / x } else { T::ZERO };
                d0[i] = g - dpen * step(lo - x);
            }
        }
        Op::Id => d0.copy_from_slice(dout),
        Op::Cond => {
            let (h1, h2) = rest.split_at(batch);
            let (d1, d2) = drest.split_at_mut(batch);
            for i in 0..batch {
                let s = rt::sigmoid(h0[i]);
                d0[i] = dout[i] * (h1[i] - h2[i]) * s * (T::ONE - s);
                d1[i] = dout[i] * s;
                d2[i] = dout[i] * (T::ONE - s);
            }
        }
    }
}

/// Where the backward pass finds a group's working set.
pub(super) enum WorkingSet<'a, T> {
    /// Kept by the forward pass.
    Kept(&'a [T]),
    /// Not kept: computed again into this buffer.
    Recompute(&'a mut [T]),
}

/// One group's forward pass (with its outputs into `row`) and backward pass, compiled three
/// times: for the baseline x86-64 the crate is built for, with AVX2 (eight `f32` lanes instead
/// of four) and with AVX-512 (sixteen), the widest the CPU has taken. All compute the same
/// operations in the same order, so they give the same bits (tested).
mod dispatch {
    use super::{Plan, Real, WorkingSet, backward_group, forward_group, output};

    type Group<'a, T> = (&'a [T], &'a [T], &'a [T]);
    type Rows<'a, T> = (&'a mut [T], &'a mut [T]);

    #[inline(always)]
    pub(super) fn forward_generic<T: Real>(
        p: &Plan,
        (w, b, x0): Group<'_, T>,
        batch: usize,
        with_penalty: bool,
        (x, h): Rows<'_, T>,
        row: &mut [T],
    ) -> T {
        let pen = forward_group(p, w, b, x0, batch, with_penalty, (&mut *x, h));
        output(p, w, b[p.n_biases - 1], x, batch, row);
        pen
    }

    #[inline(always)]
    pub(super) fn backward_generic<T: Real>(
        p: &Plan,
        (w, b, x0): Group<'_, T>,
        (df, dpen): (&[T], T),
        batch: usize,
        ws: WorkingSet<'_, T>,
        d_rows: Rows<'_, T>,
        grads: Rows<'_, T>,
    ) {
        let ws: &[T] = match ws {
            WorkingSet::Kept(ws) => ws,
            WorkingSet::Recompute(ws) => {
                let (x, h) = super::split_working_set(p, batch, ws);
                forward_group(p, w, b, x0, batch, false, (x, h));
                ws
            }
        };
        let (x, h) = ws.split_at(p.final_width * batch);
        backward_group(p, w, df, dpen, batch, (x, h), d_rows, grads);
    }

    /// `$forward` and `$backward`: the generic passes compiled with the instruction set
    /// `$feature` (the same operations in the same order: the same bits, wider vectors).
    macro_rules! compiled_for {
        ($feature:literal, $forward:ident, $backward:ident) => {
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = $feature)]
            pub(super) fn $forward<T: Real>(
                p: &Plan,
                group: Group<'_, T>,
                batch: usize,
                with_penalty: bool,
                ws: Rows<'_, T>,
                row: &mut [T],
            ) -> T {
                forward_generic(p, group, batch, with_penalty, ws, row)
            }

            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = $feature)]
            pub(super) fn $backward<T: Real>(
                p: &Plan,
                group: Group<'_, T>,
                df: (&[T], T),
                batch: usize,
                ws: WorkingSet<'_, T>,
                d_rows: Rows<'_, T>,
                grads: Rows<'_, T>,
            ) {
                backward_generic(p, group, df, batch, ws, d_rows, grads)
            }
        };
    }
    compiled_for!("avx512f", forward_avx512, backward_avx512);
    compiled_for!("avx2", forward_avx2, backward_avx2);

    pub(super) fn forward<T: Real>(
        p: &Plan,
        group: Group<'_, T>,
        batch: usize,
        with_penalty: bool,
        ws: Rows<'_, T>,
        row: &mut [T],
    ) -> T {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512 (checked on the line above).
            return unsafe { forward_avx512(p, group, batch, with_penalty, ws, row) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked on the line above).
            return unsafe { forward_avx2(p, group, batch, with_penalty, ws, row) };
        }
        forward_generic(p, group, batch, with_penalty, ws, row)
    }

    /// `df`: the outputs' gradient and the penalty sum's; `d_rows`: buffers for the gradients
    /// of the working set's `x` and `h` rows; `grads`: the group's weight and bias gradients.
    pub(super) fn backward<T: Real>(
        p: &Plan,
        group: Group<'_, T>,
        df: (&[T], T),
        batch: usize,
        ws: WorkingSet<'_, T>,
        d_rows: Rows<'_, T>,
        grads: Rows<'_, T>,
    ) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512 (checked on the line above).
            return unsafe { backward_avx512(p, group, df, batch, ws, d_rows, grads) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked on the line above).
            return unsafe { backward_avx2(p, group, df, batch, ws, d_rows, grads) };
        }
        backward_generic(p, group, df, batch, ws, d_rows, grads)
    }
}

#[cfg(test)]
mod tests {
    use crate::nets::symbolic::network::SymbolicNet;
    use candle_core::{DType, Device, Tensor, Var};
    use csp_runtime::SymbolicArch;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Weights with a third masked to exactly zero, scaled so that many operator inputs land
    /// beyond the clamps (mul's 100, exp's [-10, 4], log's 0.001, div's 0.01).
    fn case(
        arch: &SymbolicArch,
        (g, sets, batch): (usize, usize, usize),
        scale: f64,
        seed: u64,
    ) -> [Vec<f64>; 3] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let w = (0..g * arch.n_weights())
            .map(|_| {
                if rng.random_bool(0.3) {
                    0.0
                } else {
                    scale * rng.random_range(-1.0..1.0)
                }
            })
            .collect();
        let b = (0..g * arch.n_biases())
            .map(|_| rng.random_range(-2.0..2.0))
            .collect();
        let x = (0..sets * arch.n_inputs() * batch)
            .map(|_| rng.random_range(-3.0..3.0))
            .collect();
        [w, b, x]
    }

    /// One group's forward and backward pass with each instruction set the CPU has, against
    /// the baseline build: the same bits (outputs, penalty, working set, every gradient).
    #[test]
    fn every_instruction_set_gives_the_baselines_bits() {
        use super::{Plan, WorkingSet, dispatch, split_working_set, working_set_len};
        let arch = SymbolicArch::architecture_b(5);
        let plan = Plan::new(&arch);
        // A wide block, a narrow one and a tail of states; in-widths not a multiple of four.
        let batch = 85;
        let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let [w, b, x] = case(&arch, (1, 1, batch), 4.0, 9).map(|v| f32s(&v));
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        let df: Vec<f32> = (0..batch).map(|_| rng.random_range(-1.0..1.0)).collect();
        // Everything one pass writes: (penalty, outputs, working set, dx, dh, dW, db).
        type Pass = (
            f32,
            Vec<f32>,
            Vec<f32>,
            Vec<f32>,
            Vec<f32>,
            Vec<f32>,
            Vec<f32>,
        );
        let run = |isa: usize| -> Pass {
            let mut ws = vec![0.0; working_set_len(&plan, batch)];
            let mut row = vec![0.0; batch + 1];
            let mut dx = vec![0.0; plan.final_width * batch];
            let mut dh = vec![0.0; plan.total_slots * batch];
            let (mut dw, mut db) = (vec![0.0; plan.n_weights], vec![0.0; plan.n_biases]);
            let group = (&w[..], &b[..], &x[..]);
            let pen = {
                let rows = split_working_set(&plan, batch, &mut ws);
                match isa {
                    // SAFETY (both): called only when the CPU has the instruction set.
                    #[cfg(target_arch = "x86_64")]
                    1 => unsafe {
                        dispatch::forward_avx2(&plan, group, batch, true, rows, &mut row)
                    },
                    #[cfg(target_arch = "x86_64")]
                    2 => unsafe {
                        dispatch::forward_avx512(&plan, group, batch, true, rows, &mut row)
                    },
                    _ => dispatch::forward_generic(&plan, group, batch, true, rows, &mut row),
                }
            };
            let d = (&df[..], 0.5);
            let kept = WorkingSet::Kept(&ws);
            let (rows, grads) = ((&mut dx[..], &mut dh[..]), (&mut dw[..], &mut db[..]));
            match isa {
                #[cfg(target_arch = "x86_64")]
                1 => unsafe { dispatch::backward_avx2(&plan, group, d, batch, kept, rows, grads) },
                #[cfg(target_arch = "x86_64")]
                2 => unsafe {
                    dispatch::backward_avx512(&plan, group, d, batch, kept, rows, grads)
                },
                _ => dispatch::backward_generic(&plan, group, d, batch, kept, rows, grads),
            }
            (pen, row, ws, dx, dh, dw, db)
        };
        let bits = |p: &Pass| {
            let all = [&p.1, &p.2, &p.3, &p.4, &p.5, &p.6];
            let mut v = vec![p.0.to_bits()];
            v.extend(all.iter().flat_map(|s| s.iter().map(|x| x.to_bits())));
            v
        };
        let baseline = run(0);
        assert!(baseline.5.iter().any(|&g| g != 0.0), "no weight gradient");
        let mut tried = 0;
        #[cfg(target_arch = "x86_64")]
        for (isa, has) in [
            (1, std::arch::is_x86_feature_detected!("avx2")),
            (2, std::arch::is_x86_feature_detected!("avx512f")),
        ] {
            if has {
                assert!(
                    bits(&run(isa)) == bits(&baseline),
                    "instruction set {isa} differs"
                );
                tried += 1;
            }
        }
        eprintln!("compared {tried} instruction set(s) with the baseline build");
    }

    /// A tensor's elements as `f64`, in order.
    fn flat(t: &Tensor) -> Vec<f64> {
        t.flatten_all()
            .unwrap()
            .to_dtype(DType::F64)
            .unwrap()
            .to_vec1::<f64>()
            .unwrap()
    }

    /// Outputs, penalty and the gradients of `sum(f * r) + 0.7 * penalty` for a random `r`,
    /// through `net`.
    fn run(
        net: &SymbolicNet,
        arch: &SymbolicArch,
        data: &[Vec<f64>; 3],
        dims: (usize, usize, usize, usize),
        dtype: DType,
    ) -> (Vec<f64>, f64, Vec<f64>, Vec<f64>) {
        let (g, sets, inner, batch) = dims;
        let dev = Device::Cpu;
        let wv = Var::from_tensor(
            &Tensor::from_vec(data[0].clone(), (g, arch.n_weights()), &dev)
                .unwrap()
                .to_dtype(dtype)
                .unwrap(),
        )
        .unwrap();
        let bv = Var::from_tensor(
            &Tensor::from_vec(data[1].clone(), (g, arch.n_biases()), &dev)
                .unwrap()
                .to_dtype(dtype)
                .unwrap(),
        )
        .unwrap();
        let x = Tensor::from_vec(data[2].clone(), (sets, arch.n_inputs(), batch), &dev)
            .unwrap()
            .to_dtype(dtype)
            .unwrap();
        let out = net
            .forward_grouped(wv.as_tensor(), bv.as_tensor(), &x, inner, true)
            .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        let r: Vec<f64> = (0..g * batch)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let r = Tensor::from_vec(r, (g, batch), &dev)
            .unwrap()
            .to_dtype(dtype)
            .unwrap();
        let pen = out.penalty_sum.unwrap();
        let loss = ((&out.f * &r).unwrap().sum_all().unwrap() + (&pen * 0.7).unwrap()).unwrap();
        let grads = loss.backward().unwrap();
        (
            flat(&out.f),
            pen.to_dtype(DType::F64)
                .unwrap()
                .to_scalar::<f64>()
                .unwrap(),
            flat(grads.get(wv.as_tensor()).unwrap()),
            flat(grads.get(bv.as_tensor()).unwrap()),
        )
    }

    /// Every element within `tol` of the largest magnitude in `want`: the sums of huge
    /// operator values the case provokes cancel, so element-wise relative error is no measure.
    fn assert_close(what: &str, got: &[f64], want: &[f64], tol: f64) {
        assert_eq!(got.len(), want.len(), "{what}: lengths");
        let scale = want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let worst = got
            .iter()
            .zip(want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f64, f64::max);
        eprintln!(
            "{what}: worst difference {:.2e} of scale {scale:.2e}",
            worst
        );
        for (i, (a, b)) in got.iter().zip(want).enumerate() {
            assert!(
                (a - b).abs() <= tol * scale,
                "{what}[{i}]: fused {a} vs autograd {b} (scale {scale})"
            );
        }
    }

    /// `scale` multiplies the weights: 4 drives many operator inputs past their clamps and
    /// the sums to 1e8 and more, where the two sides' different but equally valid roundings
    /// (autograd takes `cond`'s gradient as `dout * b - dout * c`, the kernel as
    /// `dout * (b - c)`) differ by up to 1e-8 of the largest gradient even in f64; a bug
    /// differs by much more. f32 is checked at 0.25, away from the values where a rounding
    /// moves a division's denominator across its 0.01 threshold.
    fn fused_matches_autograd(arch: SymbolicArch, dtype: DType, scale: f64, tol: f64) {
        // 2 samples x 3 tasks x 2 actions, 85 states: a wide block of 64, a block of 16 and a tail.
        let (sets, inner, batch) = (3, 2, 85);
        let g = 2 * sets * inner;
        let data = case(&arch, (g, sets, batch), scale, 4);
        let fused = SymbolicNet::new(&arch);
        let reference = SymbolicNet::new(&arch).autograd_only();
        let dims = (g, sets, inner, batch);
        let (f1, p1, dw1, db1) = run(&fused, &arch, &data, dims, dtype);
        let (f2, p2, dw2, db2) = run(&reference, &arch, &data, dims, dtype);
        if scale >= 4.0 {
            assert!(p2 > 0.0, "the case must reach the penalties");
        }
        assert_close("f", &f1, &f2, tol);
        assert_close("penalty", &[p1], &[p2], tol);
        assert_close("dW", &dw1, &dw2, tol);
        assert_close("db", &db1, &db2, tol);
    }

    /// Both regimes of [`fused_matches_autograd`] in f64, the trained range in f32.
    fn fused_matches_autograd_in_every_regime(arch: impl Fn() -> SymbolicArch) {
        fused_matches_autograd(arch(), DType::F64, 4.0, 1e-7);
        fused_matches_autograd(arch(), DType::F64, 1.0, 1e-7);
        fused_matches_autograd(arch(), DType::F32, 0.25, 1e-3);
    }

    #[test]
    fn architecture_a_equals_the_autograd_path_in_f64_and_f32() {
        fused_matches_autograd_in_every_regime(|| SymbolicArch::architecture_a(4));
    }

    #[test]
    fn architecture_b_equals_the_autograd_path_in_f64_and_f32() {
        fused_matches_autograd_in_every_regime(|| SymbolicArch::architecture_b(5));
    }

    /// The backward pass reads the working set the forward pass kept and takes it, so a
    /// second backward pass over the same graph recomputes it: both must give the same bits,
    /// in both architectures and both dtypes, penalties included.
    #[test]
    fn the_kept_working_set_gives_the_recomputed_ones_bits() {
        for (arch, dtype) in [
            (SymbolicArch::architecture_a(4), DType::F64),
            (SymbolicArch::architecture_b(5), DType::F32),
        ] {
            let (sets, inner, batch) = (3, 2, 85);
            let g = 2 * sets * inner;
            let data = case(&arch, (g, sets, batch), 4.0, 6);
            let dev = Device::Cpu;
            let tensor = |v: &[f64], shape: (usize, usize)| {
                Tensor::from_vec(v.to_vec(), shape, &dev)
                    .unwrap()
                    .to_dtype(dtype)
                    .unwrap()
            };
            let wv = Var::from_tensor(&tensor(&data[0], (g, arch.n_weights()))).unwrap();
            let bv = Var::from_tensor(&tensor(&data[1], (g, arch.n_biases()))).unwrap();
            let x = tensor(&data[2], (sets, arch.n_inputs() * batch))
                .reshape((sets, arch.n_inputs(), batch))
                .unwrap();
            let net = SymbolicNet::new(&arch);
            let out = net
                .forward_grouped(wv.as_tensor(), bv.as_tensor(), &x, inner, true)
                .unwrap();
            let loss = ((out.f.sqr().unwrap().sum_all().unwrap())
                + (out.penalty_sum.unwrap() * 0.3).unwrap())
            .unwrap();
            let bits = |t: &Tensor| flat(t).iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            let (kept, recomputed) = (loss.backward().unwrap(), loss.backward().unwrap());
            for v in [&wv, &bv] {
                let (a, b) = (kept.get(v).unwrap(), recomputed.get(v).unwrap());
                assert_eq!(bits(a), bits(b), "{dtype:?}: kept and recomputed differ");
                assert!(
                    bits(a).iter().any(|&b| b != 0),
                    "the gradient must not vanish"
                );
            }
        }
    }

    /// The weight gradient against central differences of the runtime's own evaluation, so
    /// the two paths cannot agree on a shared mistake.
    #[test]
    fn weight_gradients_equal_finite_differences_of_the_runtime() {
        let arch = SymbolicArch::architecture_a(3);
        let (nw, nb, batch) = (arch.n_weights(), arch.n_biases(), 6);
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let w: Vec<f64> = (0..nw).map(|_| rng.random_range(-0.8..0.8)).collect();
        let b: Vec<f64> = (0..nb).map(|_| rng.random_range(0.1..1.0)).collect();
        let x: Vec<f64> = (0..3 * batch)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let dev = Device::Cpu;
        let wv = Var::from_vec(w.clone(), (1, nw), &dev).unwrap();
        let bt = Tensor::from_vec(b.clone(), (1, nb), &dev).unwrap();
        let xt = Tensor::from_vec(x.clone(), (1, 3, batch), &dev).unwrap();
        let net = SymbolicNet::new(&arch);
        let out = net.forward(wv.as_tensor(), &bt, &xt, false).unwrap();
        let grads = out.f.sum_all().unwrap().backward().unwrap();
        let gw = grads.get(wv.as_tensor()).unwrap().to_vec2::<f64>().unwrap();
        let ones = vec![1.0; nw];
        let total = |w: &[f64]| -> f64 {
            (0..batch)
                .map(|s| {
                    let input: Vec<f64> = (0..3).map(|i| x[i * batch + s]).collect();
                    arch.forward(w, &ones, &b, &input)
                })
                .sum()
        };
        let h = 1e-6;
        let mut checked = 0;
        for k in (0..nw).step_by(7) {
            let (mut lo, mut hi) = (w.clone(), w.clone());
            lo[k] -= h;
            hi[k] += h;
            let fd = (total(&hi) - total(&lo)) / (2.0 * h);
            assert!(
                (gw[0][k] - fd).abs() <= 1e-5 * fd.abs().max(1.0),
                "w[{k}]: {} vs {fd}",
                gw[0][k]
            );
            checked += 1;
        }
        assert!(checked > 10);
    }
}
