//! Random numbers for training, drawn on the host from a seeded ChaCha stream and uploaded.
//!
//! candle's CPU and CUDA generators differ and the CPU one is not seedable per call site, so
//! every random tensor the trainer uses (z reparameterisation, action noise, mask noise) comes
//! from here: the same seed gives the same numbers on every device and thread count.

use anyhow::Result;
use candle_core::{Device, Tensor};
use rand::{Rng, RngCore};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// A uniform sample in the open interval (0, 1), never exactly 0 or 1.
pub fn open_unit(rng: &mut impl RngCore) -> f64 {
    (rng.next_u32() as f64 + 0.5) / 4_294_967_296.0
}

/// Standard logistic noise `log(u) - log(1 - u)`, as one logarithm of `u / (1 - u)`: the
/// relaxed masks draw one per weight, task and mask sample every step (130,000 on
/// Half-Cheetah-vel), and the second logarithm was a visible share of a step.
pub fn logistic(rng: &mut impl RngCore) -> f64 {
    let u = open_unit(rng);
    (u / (1.0 - u)).ln()
}

/// Tensors of noise from one RNG stream.
#[derive(Debug)]
pub struct Noise<'a> {
    pub rng: &'a mut ChaCha8Rng,
    pub device: &'a Device,
}

impl Noise<'_> {
    pub fn normal(&mut self, shape: &[usize]) -> Result<Tensor> {
        let n: usize = shape.iter().product();
        let v: Vec<f32> = (0..n)
            .map(|_| self.rng.sample::<f32, _>(StandardNormal))
            .collect();
        Ok(Tensor::from_vec(v, shape, self.device)?)
    }

    pub fn uniform(&mut self, shape: &[usize]) -> Result<Tensor> {
        let n: usize = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|_| open_unit(self.rng) as f32).collect();
        Ok(Tensor::from_vec(v, shape, self.device)?)
    }

    pub fn logistic(&mut self, shape: &[usize]) -> Result<Tensor> {
        let n: usize = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|_| logistic(self.rng) as f32).collect();
        Ok(Tensor::from_vec(v, shape, self.device)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn logistic_noise_is_the_difference_of_the_two_logarithms() {
        let mut a = ChaCha8Rng::seed_from_u64(4);
        let mut b = ChaCha8Rng::seed_from_u64(4);
        let mut sum = 0.0;
        for _ in 0..100_000 {
            let l = logistic(&mut a);
            let u = open_unit(&mut b);
            let want = u.ln() - (1.0 - u).ln();
            assert!(
                (l - want).abs() <= 1e-12 * want.abs().max(1.0),
                "{l} vs {want}"
            );
            sum += l;
        }
        // The standard logistic distribution has mean 0 and variance pi^2 / 3.
        assert!((sum / 100_000.0).abs() < 0.03);
    }
}
