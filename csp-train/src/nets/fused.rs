//! The critics' element-wise steps, fused into one pass over a product's fresh output.
//!
//! A hidden layer of a critic is `relu(x W + b)` and its backward step `(g W^T) * sign(x)`.
//! Written with candle's operators, each costs the product plus two more full passes over a
//! `[rows, 300]` tensor, each reading it and writing a new one (`broadcast_add` then `relu`;
//! `sign` then `*`). On the paper sizes these tensors are 3 MB. Here the product's output,
//! which nothing else holds yet, is overwritten in place in one pass. `cargo bench -p
//! csp-train --bench fused` times one paper-size layer (2560 x 300) both ways: on the project's
//! 2-core machine the fused forward was 1.16x and the fused backward 1.08x
//! faster with 2 threads (5.67 against 4.90 ms, 6.11 against 5.64 ms), 1.05x and 1.03x with 1.
//!
//! [`bias_add`] is the bias of the layers that candle's autograd differentiates (the encoder,
//! the standard-deviation network, PEARL's actor, the generator and selector): its forward
//! pass is candle's `broadcast_add`, its backward pass sums the gradient over the rows in one
//! pass in row order, where candle's sum over a leading dimension computes an index per
//! element (20x slower on a `[1000, 128]` gradient); both add in the same order, so the bias
//! gradient is candle's to the bit. [`bias_add_relu`] is the same with the hidden layers' ReLU
//! in the same pass: candle's ReLU costs a pass forward, and backward four more over the
//! layer's output (`x >= 0` against a zeroed tensor, its conversion to floats, the product
//! with the gradient, the gradient's accumulation into a zeroed buffer); here the backward
//! pass is one pass that writes the masked gradient and sums it into the bias gradient.
//!
//! Each fused step computes, element by element, exactly candle's operations (`(y + b).max(0)`;
//! `g * (f32::from(x > 0) - f32::from(x < 0))`), so training is bit for bit what it was. Off
//! the CPU, and for layouts the kernels do not handle, they fall back to those operators.

use anyhow::Result;
use candle_core::{CpuStorage, CustomOp2, InplaceOp2, Layout, Shape, Tensor, WithDType, bail};

/// `relu(y + b)` for `y: [rows, out]` and `b: [out]`, overwriting `y` where it can.
///
/// `y` must be a tensor nothing else reads (a product's output): it is consumed.
pub fn bias_relu(y: Tensor, b: &Tensor) -> Result<Tensor> {
    if fusable(&y, b)? {
        y.inplace_op2(b, &BiasRelu)?;
        Ok(y)
    } else {
        Ok(y.broadcast_add(b)?.relu()?)
    }
}

/// `g * sign(x)`, the gradient through the ReLU whose output is `x` (both `[rows, out]`),
/// overwriting `g` where it can.
///
/// `g` must be a tensor nothing else reads (a product's output): it is consumed.
pub fn relu_grad(g: Tensor, x: &Tensor) -> Result<Tensor> {
    if fusable(&g, x)? && g.dims() == x.dims() {
        g.inplace_op2(x, &ReluGrad)?;
        Ok(g)
    } else {
        Ok((g * x.sign()?)?)
    }
}

/// `h + b` for `h: [rows, out]` (any leading shape) with `b: [out]`, or `h: [M, N, out]` with
/// `b: [M, 1, out]` (one bias row per ensemble member), tracked by autograd: candle's
/// `broadcast_add` with a fast bias gradient on the CPU (the module's doc).
pub fn bias_add(h: &Tensor, b: &Tensor) -> Result<Tensor> {
    bias_add_then(h, b, false)
}

/// `relu(h + b)`, shapes as [`bias_add`]'s, tracked by autograd: candle's `broadcast_add`
/// then `relu`, with both in one pass forward and backward on the CPU (the module's doc).
pub fn bias_add_relu(h: &Tensor, b: &Tensor) -> Result<Tensor> {
    bias_add_then(h, b, true)
}

fn bias_add_then(h: &Tensor, b: &Tensor, relu: bool) -> Result<Tensor> {
    let dims = h.dims();
    let out = dims.last().copied().unwrap_or(0);
    let members = match b.dims() {
        [o] if *o == out => Some(1),
        [m, 1, o] if dims.len() == 3 && dims[0] == *m && *o == out => Some(*m),
        _ => None,
    };
    let float = matches!(h.dtype(), candle_core::DType::F32 | candle_core::DType::F64);
    match members {
        Some(members) if h.device().is_cpu() && float && h.dtype() == b.dtype() && out > 0 => Ok(h
            .contiguous()?
            .apply_op2(&b.contiguous()?, BiasAdd { members, out, relu })?),
        _ if relu => Ok(h.broadcast_add(b)?.relu()?),
        _ => Ok(h.broadcast_add(b)?),
    }
}

/// [`bias_add`]'s and [`bias_add_relu`]'s operation: `members` blocks of rows, each with its
/// own bias row of `out`, then the ReLU if `relu`.
struct BiasAdd {
    members: usize,
    out: usize,
    relu: bool,
}

impl BiasAdd {
    fn forward<T: WithDType + num_traits::Float>(&self, h: &[T], b: &[T]) -> Vec<T> {
        let block = h.len() / self.members;
        let mut y = Vec::with_capacity(h.len());
        for (rows, b) in h.chunks_exact(block).zip(b.chunks_exact(self.out)) {
            for row in rows.chunks_exact(self.out) {
                if self.relu {
                    // candle's relu: `max(v, 0)`.
                    y.extend(
                        row.iter()
                            .zip(b)
                            .map(|(&v, &c)| num_traits::Float::max(v + c, T::zero())),
                    );
                } else {
                    y.extend(row.iter().zip(b).map(|(&v, &c)| v + c));
                }
            }
        }
        y
    }

    /// The gradient through the ReLU, `grad * [h + b >= 0]`, as candle's relu backward takes
    /// it (it passes the gradient at exactly 0), and the bias gradient: its rows summed per
    /// member, in the same pass, from zero and row after row as [`Self::bias_grad`] sums them.
    fn relu_grads<T: WithDType + num_traits::Float>(
        &self,
        [h, b, grad]: [&[T]; 3],
    ) -> (Vec<T>, Vec<T>) {
        let block = h.len() / self.members;
        let mut d = Vec::with_capacity(h.len());
        let mut db = vec![T::zero(); self.members * self.out];
        for (((rows, g), b), acc) in h
            .chunks_exact(block)
            .zip(grad.chunks_exact(block))
            .zip(b.chunks_exact(self.out))
            .zip(db.chunks_exact_mut(self.out))
        {
            for (row, g) in rows.chunks_exact(self.out).zip(g.chunks_exact(self.out)) {
                d.extend(row.iter().zip(g).zip(b).zip(acc.iter_mut()).map(
                    |(((&v, &g), &c), acc)| {
                        let on = if v + c >= T::zero() {
                            T::one()
                        } else {
                            T::zero()
                        };
                        let dv = g * on;
                        *acc += dv;
                        dv
                    },
                ));
            }
        }
        (d, db)
    }

    /// The bias gradient: each member's rows of `grad` summed from zero, row after row.
    fn bias_grad<T: WithDType>(&self, grad: &[T]) -> Vec<T> {
        let block = grad.len() / self.members;
        let mut db = vec![T::zero(); self.members * self.out];
        for (rows, d) in grad.chunks_exact(block).zip(db.chunks_exact_mut(self.out)) {
            for row in rows.chunks_exact(self.out) {
                for (acc, &g) in d.iter_mut().zip(row) {
                    *acc += g;
                }
            }
        }
        db
    }

    /// `(d h, d b)` for the result's gradient `grad` (contiguous CPU tensors).
    fn backward<T: WithDType + num_traits::Float>(
        &self,
        h: &Tensor,
        b: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        let (dh, db) = if self.relu {
            let (dh, db) = with_cpu_slices("bias add", [h, b, grad], |s| self.relu_grads::<T>(s))?;
            (Tensor::from_vec(dh, h.shape(), h.device())?, db)
        } else {
            let db = with_cpu_slices("bias add", [grad], |[g]| self.bias_grad::<T>(g))?;
            (grad.clone(), db)
        };
        Ok((dh, Tensor::from_vec(db, b.shape(), b.device())?))
    }
}

impl CustomOp2 for BiasAdd {
    fn name(&self) -> &'static str {
        "bias-add"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let storage = match (s1, s2) {
            (CpuStorage::F32(h), CpuStorage::F32(b)) => {
                CpuStorage::F32(self.forward(slice(h, l1)?, slice(b, l2)?))
            }
            (CpuStorage::F64(h), CpuStorage::F64(b)) => {
                CpuStorage::F64(self.forward(slice(h, l1)?, slice(b, l2)?))
            }
            _ => bail!("bias add: two f32 or two f64 tensors"),
        };
        Ok((storage, l1.shape().clone()))
    }

    fn bwd(
        &self,
        h: &Tensor,
        b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        let (dh, db) = match h.dtype() {
            candle_core::DType::F32 => self.backward::<f32>(h, b, &grad)?,
            candle_core::DType::F64 => self.backward::<f64>(h, b, &grad)?,
            dt => bail!("bias add: unsupported dtype {dt:?}"),
        };
        Ok((Some(dh), Some(db)))
    }
}

/// Whether the kernels below handle `dst` and `src`: both contiguous on the CPU, in the same
/// float dtype, `dst` two-dimensional with rows as long as `src`'s last dimension.
fn fusable(dst: &Tensor, src: &Tensor) -> Result<bool> {
    let float = matches!(
        dst.dtype(),
        candle_core::DType::F32 | candle_core::DType::F64
    );
    Ok(dst.device().is_cpu()
        && float
        && dst.dtype() == src.dtype()
        && dst.is_contiguous()
        && src.is_contiguous()
        && dst.rank() == 2
        && src.dims().last() == Some(&dst.dim(1)?))
}

/// The elements of a contiguous CPU tensor as `T`: how this crate's CPU operations
/// (here, `symbolic::kernel`, `optim`) read their inputs.
pub(crate) fn cpu_slice<'a, T: WithDType>(
    s: &'a CpuStorage,
    layout: &Layout,
) -> candle_core::Result<&'a [T]> {
    slice(s.as_slice::<T>()?, layout)
}

/// `f` on the elements of `N` contiguous CPU tensors of one type `T`, borrowed from their
/// storages (no copies): how this crate's backward passes read their inputs. `name` is the
/// operation's, for the error when a tensor is not on the CPU.
pub(crate) fn with_cpu_slices<T: WithDType, R, const N: usize>(
    name: &str,
    tensors: [&Tensor; N],
    f: impl FnOnce([&[T]; N]) -> R,
) -> candle_core::Result<R> {
    let storages = tensors.map(|t| t.storage_and_layout());
    let mut slices: [&[T]; N] = [&[]; N];
    for (slot, (storage, layout)) in slices.iter_mut().zip(&storages) {
        *slot = match &**storage {
            candle_core::Storage::Cpu(s) => cpu_slice::<T>(s, layout)?,
            _ => bail!("{name}: CPU tensors only"),
        };
    }
    Ok(f(slices))
}

/// A `CustomOp3`'s CPU forward pass on three inputs of one float type: `f32_op` or `f64_op`
/// on their contiguous elements, by the first input's type (`name` for the error otherwise).
pub(crate) fn float_map3(
    name: &str,
    [(s1, l1), (s2, l2), (s3, l3)]: [(&CpuStorage, &Layout); 3],
    f32_op: impl FnOnce(&[f32], &[f32], &[f32]) -> Vec<f32>,
    f64_op: impl FnOnce(&[f64], &[f64], &[f64]) -> Vec<f64>,
) -> candle_core::Result<CpuStorage> {
    Ok(match s1 {
        CpuStorage::F32(_) => CpuStorage::F32(f32_op(
            cpu_slice(s1, l1)?,
            cpu_slice(s2, l2)?,
            cpu_slice(s3, l3)?,
        )),
        CpuStorage::F64(_) => CpuStorage::F64(f64_op(
            cpu_slice(s1, l1)?,
            cpu_slice(s2, l2)?,
            cpu_slice(s3, l3)?,
        )),
        _ => bail!("{name}: f32 or f64 only"),
    })
}

/// The contiguous elements of a storage of one float type, to write in place.
pub(crate) fn slice_mut<'a, T>(
    data: &'a mut [T],
    layout: &Layout,
) -> candle_core::Result<&'a mut [T]> {
    match layout.contiguous_offsets() {
        Some((start, end)) => Ok(&mut data[start..end]),
        None => bail!("fused kernel: non-contiguous destination"),
    }
}

fn slice<'a, T>(data: &'a [T], layout: &Layout) -> candle_core::Result<&'a [T]> {
    match layout.contiguous_offsets() {
        Some((start, end)) => Ok(&data[start..end]),
        None => bail!("fused kernel: non-contiguous source"),
    }
}

/// Applies `f(dst_element, src_element)` with `src` repeated along `dst` (the same length, or
/// one row of it), in `f32` or `f64`.
fn zip_in_place(
    dst: &mut CpuStorage,
    dst_layout: &Layout,
    src: &CpuStorage,
    src_layout: &Layout,
    f32_op: impl Fn(f32, f32) -> f32,
    f64_op: impl Fn(f64, f64) -> f64,
) -> candle_core::Result<()> {
    fn run<T: Copy>(d: &mut [T], s: &[T], f: impl Fn(T, T) -> T) -> candle_core::Result<()> {
        if s.is_empty() || !d.len().is_multiple_of(s.len()) {
            bail!(
                "fused kernel: {} elements over rows of {}",
                d.len(),
                s.len()
            );
        }
        for row in d.chunks_exact_mut(s.len()) {
            for (v, &w) in row.iter_mut().zip(s) {
                *v = f(*v, w);
            }
        }
        Ok(())
    }
    match (dst, src) {
        (CpuStorage::F32(d), CpuStorage::F32(s)) => {
            run(slice_mut(d, dst_layout)?, slice(s, src_layout)?, f32_op)
        }
        (CpuStorage::F64(d), CpuStorage::F64(s)) => {
            run(slice_mut(d, dst_layout)?, slice(s, src_layout)?, f64_op)
        }
        _ => bail!("fused kernel: expected two f32 or two f64 tensors"),
    }
}

/// `y = (y + b).max(0)`, `b` one row.
struct BiasRelu;

impl InplaceOp2 for BiasRelu {
    fn name(&self) -> &'static str {
        "bias-relu"
    }

    fn cpu_fwd(
        &self,
        y: &mut CpuStorage,
        y_layout: &Layout,
        b: &CpuStorage,
        b_layout: &Layout,
    ) -> candle_core::Result<()> {
        zip_in_place(
            y,
            y_layout,
            b,
            b_layout,
            |v, w| (v + w).max(0.0),
            |v, w| (v + w).max(0.0),
        )
    }
}

/// `g = g * sign(x)`, `x` of `g`'s shape; `sign` as candle's (0 at 0).
struct ReluGrad;

impl InplaceOp2 for ReluGrad {
    fn name(&self) -> &'static str {
        "relu-grad"
    }

    fn cpu_fwd(
        &self,
        g: &mut CpuStorage,
        g_layout: &Layout,
        x: &CpuStorage,
        x_layout: &Layout,
    ) -> candle_core::Result<()> {
        zip_in_place(
            g,
            g_layout,
            x,
            x_layout,
            |v, x| v * (f32::from(x > 0.0) - f32::from(x < 0.0)),
            |v, x| v * (f64::from(x > 0.0) - f64::from(x < 0.0)),
        )
    }
}

/// The bit patterns of `t`'s elements, widened to `f64` (exact for `f32`): how the fused
/// operations' tests compare them with candle's.
#[cfg(test)]
pub(crate) fn bits(t: &Tensor) -> Vec<u64> {
    let v: Vec<f64> = t
        .flatten_all()
        .and_then(|t| t.to_dtype(candle_core::DType::F64))
        .and_then(|t| t.to_vec1())
        .unwrap();
    v.iter().map(|x| x.to_bits()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    /// Values with both signs, zeros of both signs, and a NaN.
    fn grid(rows: usize, cols: usize, dtype: DType) -> Tensor {
        let v: Vec<f64> = (0..rows * cols)
            .map(|i| match i % 7 {
                0 => 0.0,
                1 => -0.0,
                2 if i == 2 => f64::NAN,
                _ => ((i * 37 % 23) as f64 - 11.0) * 0.173,
            })
            .collect();
        Tensor::from_vec(v, (rows, cols), &Device::Cpu)
            .unwrap()
            .to_dtype(dtype)
            .unwrap()
    }

    fn same_bits(a: &Tensor, b: &Tensor) {
        assert_eq!(bits(a), bits(b));
    }

    #[test]
    fn fused_steps_equal_candles_operators_bit_for_bit() {
        for dtype in [DType::F32, DType::F64] {
            let y = grid(5, 6, dtype);
            let b = grid(1, 6, dtype)
                .squeeze(0)
                .unwrap()
                .affine(0.5, 0.1)
                .unwrap();
            let want = y.broadcast_add(&b).unwrap().relu().unwrap();
            same_bits(&bias_relu(y.copy().unwrap(), &b).unwrap(), &want);

            let g = grid(5, 6, dtype).affine(-1.3, 0.2).unwrap();
            let x = grid(5, 6, dtype);
            let want = (&g * x.sign().unwrap()).unwrap();
            same_bits(&relu_grad(g.copy().unwrap(), &x).unwrap(), &want);
        }
    }

    #[test]
    fn the_bias_add_and_its_gradients_equal_candles_to_the_bit() {
        use candle_core::Var;
        // A linear layer's bias, and an ensemble's (one row per member), in both float types,
        // without and with the ReLU. The bias has zeros of both signs, so some pre-activations
        // are exactly zero (where candle's relu passes the gradient) and one is NaN.
        let shapes = [(&[37, 6][..], &[6][..]), (&[3, 11, 5], &[3, 1, 5])];
        for ((h_shape, b_shape), relu) in shapes.into_iter().flat_map(|s| [(s, false), (s, true)]) {
            for dtype in [DType::F32, DType::F64] {
                let n: usize = h_shape.iter().product();
                let h = Var::from_tensor(&grid(1, n, dtype).reshape(h_shape).unwrap()).unwrap();
                let m: usize = b_shape.iter().product();
                let b = grid(1, m, dtype).affine(0.7, 0.0).unwrap();
                let b = Var::from_tensor(&b.reshape(b_shape).unwrap()).unwrap();
                let up = grid(1, n, dtype)
                    .affine(-0.4, 0.05)
                    .unwrap()
                    .reshape(h_shape)
                    .unwrap();
                let run = |fused: bool| {
                    let (ht, bt) = (h.as_tensor(), b.as_tensor());
                    let y = match (fused, relu) {
                        (true, false) => bias_add(ht, bt).unwrap(),
                        (true, true) => bias_add_relu(ht, bt).unwrap(),
                        (false, false) => ht.broadcast_add(bt).unwrap(),
                        (false, true) => ht.broadcast_add(bt).unwrap().relu().unwrap(),
                    };
                    // Other uses of h and b, whose gradients add to the bias add's.
                    let other = (h.as_tensor().sqr().unwrap().sum_all().unwrap()
                        + b.as_tensor().sum_all().unwrap())
                    .unwrap();
                    let loss = ((&y * &up).unwrap().sum_all().unwrap() + other).unwrap();
                    let g = loss.backward().unwrap();
                    let get = |v: &Var| bits(g.get(v.as_tensor()).unwrap());
                    (bits(&y), get(&h), get(&b))
                };
                assert_eq!(
                    run(true),
                    run(false),
                    "{h_shape:?} + {b_shape:?}, relu {relu}, {dtype:?}"
                );
            }
        }
    }

    #[test]
    fn the_fused_steps_write_into_their_input() {
        let y = grid(3, 4, DType::F32);
        let b = Tensor::ones(4, DType::F32, &Device::Cpu).unwrap();
        let out = bias_relu(y.clone(), &b).unwrap();
        // `y` and `out` are one storage: `y` now holds the result too.
        same_bits(&y, &out);
    }

    #[test]
    fn layouts_the_kernels_do_not_take_fall_back_to_candle() {
        let y = grid(4, 3, DType::F32).t().unwrap(); // not contiguous
        let b = Tensor::ones(4, DType::F32, &Device::Cpu).unwrap();
        let want = y.broadcast_add(&b).unwrap().relu().unwrap();
        same_bits(&bias_relu(y, &b).unwrap(), &want);
    }
}
