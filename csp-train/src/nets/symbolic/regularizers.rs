//! Two of the actor loss's weight regularizers as one candle operation each on the CPU.
//!
//! The actor loss adds the mean absolute generated weight, `mean |w|`, and the hinge that
//! keeps the selector's scores in `[-c, c]`, `mean_T sum_{A, n} relu(|s| - c)`, both over
//! `[T, A, n]` tensors (on Half-Cheetah-vel's CPU setting 136,000 elements each). Written with
//! candle's operators they are two and five passes forward, and backward each `abs` and
//! `relu` is four or five more (a zeroed tensor to compare with, the comparison, its
//! conversion or a `where`, the product, the accumulation into a zeroed buffer), plus the
//! broadcasts of the sums' gradients: about thirty passes over the whole tensor, each with its
//! own buffer. Here each regularizer is one pass forward (a sum) and one backward (the
//! gradient written once).
//!
//! The gradient is candle's element by element: the mean's `g * (1 / N) + 0`, the hinge's
//! `((g * (1 / T) + 0) * [|s| - c >= 0]) * 1 + 0`, times `abs`'s `s >= 0 ? 1 : -1`, so a
//! training step's parameters are the operators' to the bit (tested here, and 60 training
//! steps of lunar lander and Half-Cheetah-vel left every parameter as before). The forward value is summed in `f64` in one pass (candle sums in
//! the tensor's type, in another order): it equals the operators' to rounding, and only the
//! reported loss reads it. Off the CPU and for other dtypes [`mean_abs`] and [`hinge_sum`]
//! fall back to the operators.

use crate::nets::fused::{cpu_slice, with_cpu_slices};
use anyhow::Result;
use candle_core::{CpuStorage, CustomOp1, DType, Layout, Shape, Tensor, WithDType};
use num_traits::Float;

/// `mean |x|` over all elements, a scalar. `fused = false` keeps candle's operators.
pub fn mean_abs(x: &Tensor, fused: bool) -> Result<Tensor> {
    if fusable(x, fused) {
        let n = x.elem_count();
        let op = ElementSum {
            kind: Kind::Abs,
            scale: 1.0 / n as f64,
        };
        return Ok(x.contiguous()?.apply_op1(op)?);
    }
    Ok(x.abs()?.mean_all()?)
}

/// `mean over the first axis of (sum over the others of relu(|x| - bound))`, a scalar: the
/// selector scores' range hinge, `x: [T, ...]`. `fused = false` keeps candle's operators.
pub fn hinge_sum(x: &Tensor, bound: f64, fused: bool) -> Result<Tensor> {
    let tasks = x.dim(0)?;
    if fusable(x, fused) && x.rank() == 3 {
        let op = ElementSum {
            kind: Kind::Hinge { bound },
            scale: 1.0 / tasks as f64,
        };
        return Ok(x.contiguous()?.apply_op1(op)?);
    }
    let per_task: Vec<usize> = (1..x.rank()).collect();
    Ok((x.abs()? - bound)?.relu()?.sum(per_task)?.mean_all()?)
}

fn fusable(x: &Tensor, fused: bool) -> bool {
    fused && x.device().is_cpu() && matches!(x.dtype(), DType::F32 | DType::F64)
}

/// The element-wise function that is summed.
#[derive(Clone, Copy, Debug)]
enum Kind {
    /// `|x|`.
    Abs,
    /// `relu(|x| - bound)`.
    Hinge { bound: f64 },
}

/// `scale * sum_i f(x_i)` as a scalar; `bwd` writes `g * scale * f'(x_i)` in candle's order.
struct ElementSum {
    kind: Kind,
    scale: f64,
}

/// `abs`'s gradient as candle takes it: `1` at `x >= 0`, else `-1`.
#[inline(always)]
fn sign<T: Float>(x: T) -> T {
    if x >= T::zero() { T::one() } else { -T::one() }
}

/// The hinge's input, `|v| - bound`, as candle's affine step computes it (`|v| * 1 + (-bound)`):
/// what the forward value clips and the gradient's ReLU step tests.
#[inline(always)]
fn past_bound<T: Float + WithDType>(v: T, neg_bound: T) -> T {
    Float::abs(v) * T::one() + neg_bound
}

impl ElementSum {
    fn value<T: Float + WithDType>(&self, x: &[T]) -> T {
        let f = |v: T| -> f64 {
            WithDType::to_f64(match self.kind {
                Kind::Abs => Float::abs(v),
                Kind::Hinge { bound } => {
                    Float::max(past_bound(v, <T as WithDType>::from_f64(-bound)), T::zero())
                }
            })
        };
        // Eight partial sums, so the additions do not wait on one another.
        let mut lanes = [0.0f64; 8];
        let chunks = x.chunks_exact(8);
        let tail: f64 = chunks.remainder().iter().map(|&v| f(v)).sum();
        for c in chunks {
            for (lane, &v) in lanes.iter_mut().zip(c) {
                *lane += f(v);
            }
        }
        <T as WithDType>::from_f64((lanes.iter().sum::<f64>() + tail) * self.scale)
    }

    fn gradient<T: Float + WithDType>(&self, x: &[T], g: T) -> Vec<T> {
        // The mean's affine step, `g * scale + 0`, broadcast over every element.
        let d = g * <T as WithDType>::from_f64(self.scale) + T::zero();
        match self.kind {
            Kind::Abs => x.iter().map(|&v| d * sign(v)).collect(),
            Kind::Hinge { bound } => {
                let neg_bound = <T as WithDType>::from_f64(-bound);
                x.iter()
                    .map(|&v| {
                        // relu's gradient at its input, then the affine step's `* 1 + 0`,
                        // then abs's sign.
                        let relu = if past_bound(v, neg_bound) >= T::zero() {
                            T::one()
                        } else {
                            T::zero()
                        };
                        ((d * relu) * T::one() + T::zero()) * sign(v)
                    })
                    .collect()
            }
        }
    }
}

impl CustomOp1 for ElementSum {
    fn name(&self) -> &'static str {
        match self.kind {
            Kind::Abs => "mean-abs",
            Kind::Hinge { .. } => "hinge-sum",
        }
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let out = match s {
            CpuStorage::F32(_) => CpuStorage::F32(vec![self.value(cpu_slice(s, l)?)]),
            CpuStorage::F64(_) => CpuStorage::F64(vec![self.value(cpu_slice(s, l)?)]),
            _ => candle_core::bail!("{}: f32 or f64 only", self.name()),
        };
        Ok((out, Shape::from(())))
    }

    fn bwd(&self, x: &Tensor, _res: &Tensor, grad: &Tensor) -> candle_core::Result<Option<Tensor>> {
        let g = grad.to_dtype(DType::F64)?.to_scalar::<f64>()?;
        let d = match x.dtype() {
            DType::F32 => {
                let v = with_cpu_slices(self.name(), [x], |[x]| self.gradient::<f32>(x, g as f32))?;
                Tensor::from_vec(v, x.shape(), x.device())?
            }
            DType::F64 => {
                let v = with_cpu_slices(self.name(), [x], |[x]| self.gradient::<f64>(x, g))?;
                Tensor::from_vec(v, x.shape(), x.device())?
            }
            dt => candle_core::bail!("{}: unsupported dtype {dt:?}", self.name()),
        };
        Ok(Some(d))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nets::fused::bits;
    use candle_core::{Device, Var};

    /// `[T, A, n]` values of both signs, zeros, and values exactly at the hinge's bound.
    fn input(dtype: DType, bound: f64) -> Var {
        let v: Vec<f64> = (0..3 * 2 * 11)
            .map(|i| match i % 9 {
                0 => 0.0,
                1 => bound,
                2 => -bound,
                k => ((i * 7) % 23) as f64 * 0.61 - 7.0 + k as f64 * 0.01,
            })
            .collect();
        let t = Tensor::from_vec(v, (3, 2, 11), &Device::Cpu)
            .unwrap()
            .to_dtype(dtype)
            .unwrap();
        Var::from_tensor(&t).unwrap()
    }

    #[test]
    fn the_fused_regularizers_take_candles_gradients_bit_for_bit() {
        let bound = 4.27;
        for dtype in [DType::F32, DType::F64] {
            let x = input(dtype, bound);
            let run = |fused: bool| {
                let l1 = mean_abs(x.as_tensor(), fused).unwrap();
                let hinge = hinge_sum(x.as_tensor(), bound, fused).unwrap();
                // A third use of x, as the masks make: the gradients add.
                let other = x.as_tensor().sqr().unwrap().sum_all().unwrap();
                let loss = (((l1.clone() * 0.37).unwrap() + (hinge.clone() * 1.9).unwrap())
                    .unwrap()
                    + other)
                    .unwrap();
                let g = loss.backward().unwrap();
                (l1, hinge, g.get(x.as_tensor()).unwrap().clone())
            };
            let (fused, reference) = (run(true), run(false));
            assert_eq!(bits(&fused.2), bits(&reference.2), "{dtype:?} gradient");
            for (a, b) in [(&fused.0, &reference.0), (&fused.1, &reference.1)] {
                let (a, b) = (
                    a.to_dtype(DType::F64).unwrap().to_scalar::<f64>().unwrap(),
                    b.to_dtype(DType::F64).unwrap().to_scalar::<f64>().unwrap(),
                );
                assert!((a - b).abs() <= 1e-6 * b.abs().max(1.0), "{a} vs {b}");
                assert!(b != 0.0, "the input must reach past the bound");
            }
        }
    }

    #[test]
    fn the_hinge_is_zero_inside_its_bound() {
        let hinge = |v: [f32; 4]| {
            let x = Tensor::from_slice(&v, (2, 1, 2), &Device::Cpu).unwrap();
            hinge_sum(&x, 2.0, true)
                .unwrap()
                .to_scalar::<f32>()
                .unwrap()
        };
        assert_eq!(hinge([0.5, -2.0, 1.0, 0.0]), 0.0);
        // One element 1.5 past the bound in one of two tasks: 1.5 / 2.
        assert_eq!(hinge([3.5, -2.0, 1.0, 0.0]), 0.75);
    }
}
