//! The actor loss's relaxed masks applied to the generated weights, as one candle operation
//! on the CPU.
//!
//! The actor loss draws `S` binary-concrete masks per task and multiplies them into the
//! weights: `w_masked = sigmoid((logit p + noise) / tau) * w`, with `logit p` and `w` of shape
//! `[T, A, n]` and the logistic noise `[S, T, A, n]`. Written with candle's operators that is
//! four passes forward (a broadcast add, the division by `tau`, the sigmoid, a broadcast
//! product) and about a dozen backward (each operator's gradient, the sums over the `S`
//! samples, a zeroed buffer per gradient that is then added to), each over the whole
//! `[S, T, A, n]` tensor: on Half-Cheetah-vel's CPU setting 270,000 elements. Here the forward
//! pass is one pass that keeps the masks, and the backward pass one more that reads them and
//! writes both gradients.
//!
//! Element by element the passes do candle's arithmetic in candle's order (the division is
//! `x * (1 / tau) + 0`, the sigmoid `1 / (exp(-x) + 1)`, its derivative `g * ((1 - m) * m)`,
//! the sums over samples from zero in sample order), so the result and both gradients equal
//! the operator path to the bit (tested below). Off the CPU, and for other dtypes or layouts,
//! [`relaxed_masked_weights`] falls back to the operators.

use crate::nets::fused::{float_map3, with_cpu_slices};
use anyhow::Result;
use candle_core::{CpuStorage, CustomOp3, DType, Layout, Shape, Tensor, WithDType};
use num_traits::Float;
use std::sync::{Mutex, PoisonError};

/// `sigmoid((logits + noise) / tau) * weights`: `logits`, `weights`: `[T, A, n]`; `noise`:
/// `[S, T, A, n]`; the result `[S, T, A, n]`. `fused = false` keeps candle's operators (the
/// reference, on every device).
pub fn relaxed_masked_weights(
    logits: &Tensor,
    weights: &Tensor,
    noise: &Tensor,
    tau: f64,
    fused: bool,
) -> Result<Tensor> {
    let fusable = fused
        && noise.device().is_cpu()
        && matches!(noise.dtype(), DType::F32 | DType::F64)
        && logits.dtype() == noise.dtype()
        && weights.dtype() == noise.dtype()
        && logits.dims() == weights.dims()
        && noise.rank() == logits.rank() + 1
        && noise.dims()[1..] == *logits.dims();
    if fusable {
        let op = RelaxedMask {
            inv_tau: 1.0 / tau,
            masks: Mutex::new(None),
        };
        return Ok(logits.contiguous()?.apply_op3(
            &weights.contiguous()?,
            &noise.contiguous()?,
            op,
        )?);
    }
    let x = (logits.unsqueeze(0)?.broadcast_add(noise)? / tau)?;
    Ok(candle_nn::ops::sigmoid(&x)?.broadcast_mul(&weights.unsqueeze(0)?)?)
}

/// The fused operation on `(logits, weights, noise)`; `bwd` is its hand-written gradient.
struct RelaxedMask {
    inv_tau: f64,
    /// The masks of the forward pass, `[S, T, A, n]`, kept for the backward pass (which would
    /// otherwise compute every sigmoid again).
    masks: Mutex<Option<CpuStorage>>,
}

/// candle's sigmoid of `(logit + noise) / tau`, operation by operation.
#[inline(always)]
fn mask<T: Float + WithDType>(logit: T, noise: T, inv_tau: T) -> T {
    let x = (logit + noise) * inv_tau + T::zero();
    ((-x).exp() + T::one()).recip()
}

impl RelaxedMask {
    /// The masked weights; the masks are kept in `self.masks`.
    fn forward<T: Float + WithDType>(&self, lg: &[T], w: &[T], noise: &[T]) -> Vec<T> {
        let inv_tau = T::from_f64(self.inv_tau);
        let n = lg.len();
        let (mut masks, mut out) = (
            Vec::with_capacity(noise.len()),
            Vec::with_capacity(noise.len()),
        );
        for sample in noise.chunks_exact(n) {
            masks.extend(sample.iter().zip(lg).map(|(&e, &l)| mask(l, e, inv_tau)));
        }
        for m in masks.chunks_exact(n) {
            out.extend(m.iter().zip(w).map(|(&m, &w)| m * w));
        }
        *self.masks.lock().unwrap_or_else(PoisonError::into_inner) =
            Some(T::to_cpu_storage_owned(masks));
        out
    }

    /// `(d logits, d weights)` for the result's gradient `grad`.
    fn backward<T: Float + WithDType>(
        &self,
        lg: &[T],
        w: &[T],
        noise: &[T],
        grad: &[T],
    ) -> (Vec<T>, Vec<T>) {
        let inv_tau = T::from_f64(self.inv_tau);
        let n = lg.len();
        let kept = self.masks.lock().unwrap_or_else(PoisonError::into_inner);
        let kept = kept.as_ref().and_then(|m| m.as_slice::<T>().ok());
        let mut d_logits = vec![T::zero(); n];
        let mut d_weights = vec![T::zero(); n];
        for (k, (sample, g)) in noise.chunks_exact(n).zip(grad.chunks_exact(n)).enumerate() {
            for i in 0..n {
                let m = match kept {
                    Some(m) => m[k * n + i],
                    None => mask(lg[i], sample[i], inv_tau),
                };
                d_weights[i] += g[i] * m;
                let dm = g[i] * w[i];
                let dx = dm * ((T::one() - m) * m);
                d_logits[i] += dx * inv_tau + T::zero();
            }
        }
        (d_logits, d_weights)
    }
}

impl CustomOp3 for RelaxedMask {
    fn name(&self) -> &'static str {
        "relaxed-mask"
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
        let storage = float_map3(
            "relaxed mask",
            [(s1, l1), (s2, l2), (s3, l3)],
            |lg, w, e| self.forward(lg, w, e),
            |lg, w, e| self.forward(lg, w, e),
        )?;
        Ok((storage, l3.shape().clone()))
    }

    fn bwd(
        &self,
        logits: &Tensor,
        weights: &Tensor,
        noise: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let args = [logits, weights, noise, &grad.contiguous()?];
        let (dl, dw) = match logits.dtype() {
            DType::F32 => self.backward_tensors::<f32>(args)?,
            DType::F64 => self.backward_tensors::<f64>(args)?,
            dt => candle_core::bail!("relaxed mask: unsupported dtype {dt:?}"),
        };
        Ok((Some(dl), Some(dw), None))
    }
}

impl RelaxedMask {
    /// [`Self::backward`] on the CPU storages of `[logits, weights, noise, grad]` (contiguous:
    /// the forward pass's inputs were made so, and `grad` is by the caller).
    fn backward_tensors<T: Float + WithDType>(
        &self,
        [lg, w, e, g]: [&Tensor; 4],
    ) -> candle_core::Result<(Tensor, Tensor)> {
        let (dl, dw) = with_cpu_slices("relaxed mask", [lg, w, e, g], |[a, b, c, d]| {
            self.backward::<T>(a, b, c, d)
        })?;
        Ok((
            Tensor::from_vec(dl, lg.shape(), lg.device())?,
            Tensor::from_vec(dw, w.shape(), w.device())?,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nets::fused::bits;
    use candle_core::{Device, Var};

    /// Logits, weights and noise with both signs and saturating values, `[S, T, A, n]`.
    fn inputs(dtype: DType) -> (Var, Var, Tensor, Tensor) {
        let dev = Device::Cpu;
        let (s, t, a, n) = (2, 3, 2, 7);
        let grid = |len: usize, k: usize, scale: f64| -> Vec<f64> {
            (0..len)
                .map(|i| (((i * k) % 29) as f64 - 14.0) * scale)
                .collect()
        };
        let mk = |v: Vec<f64>, shape: &[usize]| {
            Tensor::from_vec(v, shape, &dev)
                .unwrap()
                .to_dtype(dtype)
                .unwrap()
        };
        let logits = Var::from_tensor(&mk(grid(t * a * n, 7, 0.9), &[t, a, n])).unwrap();
        let weights = Var::from_tensor(&mk(grid(t * a * n, 11, 0.21), &[t, a, n])).unwrap();
        let noise = mk(grid(s * t * a * n, 5, 0.37), &[s, t, a, n]);
        let upstream = mk(grid(s * t * a * n, 13, 0.11), &[s, t, a, n]);
        (logits, weights, noise, upstream)
    }

    #[test]
    fn the_fused_masks_equal_candles_operators_bit_for_bit() {
        for dtype in [DType::F32, DType::F64] {
            let (logits, weights, noise, upstream) = inputs(dtype);
            let run = |fused: bool| {
                let out = relaxed_masked_weights(&logits, &weights, &noise, 0.7, fused).unwrap();
                // A second use of the logits, as the selection loss makes: the gradients add.
                let other = candle_nn::ops::sigmoid(logits.as_tensor())
                    .unwrap()
                    .sum_all()
                    .unwrap();
                let loss = ((&out * &upstream).unwrap().sum_all().unwrap() + other).unwrap();
                let grads = loss.backward().unwrap();
                (
                    out,
                    grads.get(logits.as_tensor()).unwrap().clone(),
                    grads.get(weights.as_tensor()).unwrap().clone(),
                )
            };
            let (fused, reference) = (run(true), run(false));
            assert_eq!(bits(&fused.0), bits(&reference.0), "{dtype:?} forward");
            assert_eq!(bits(&fused.1), bits(&reference.1), "{dtype:?} d logits");
            assert_eq!(bits(&fused.2), bits(&reference.2), "{dtype:?} d weights");
        }
    }

    #[test]
    fn shapes_the_kernel_does_not_take_fall_back_to_the_operators() {
        let (logits, weights, noise, _) = inputs(DType::F32);
        // The noise broadcast from one sample of a different layout: not fusable.
        let one = noise.narrow(0, 0, 1).unwrap().squeeze(0).unwrap();
        let got = relaxed_masked_weights(&logits, &weights, &one, 0.5, true).unwrap();
        let want = relaxed_masked_weights(&logits, &weights, &one, 0.5, false).unwrap();
        assert_eq!(bits(&got), bits(&want));
        assert_eq!(got.dims(), &[1, 3, 2, 7]);
    }
}
