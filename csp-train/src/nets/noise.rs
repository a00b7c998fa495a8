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

/// `2^-32`: one 32-bit draw's step on the unit interval.
const UNIT: f64 = 1.0 / 4_294_967_296.0;

/// The point `(k + 1/2) / 2^32` of the open interval (0, 1) for one 32-bit draw `k`.
#[inline(always)]
fn unit_of(k: u32) -> f64 {
    (k as f64 + 0.5) * UNIT
}

/// A uniform sample in the open interval (0, 1), never exactly 0 or 1.
pub fn open_unit(rng: &mut impl RngCore) -> f64 {
    unit_of(rng.next_u32())
}

/// Standard logistic noise `log(u) - log(1 - u)` for one 32-bit draw `k`, `u = unit_of(k)`,
/// as one logarithm of `u / (1 - u)`.
#[inline(always)]
fn logistic_of(k: u32) -> f64 {
    let u = unit_of(k);
    ln_normal(u / (1.0 - u))
}

/// One standard logistic sample.
pub fn logistic(rng: &mut impl RngCore) -> f64 {
    logistic_of(rng.next_u32())
}

/// fdlibm's coefficients of `ln(1 + f)` on `[sqrt(2)/2 - 1, sqrt(2) - 1]`, in `s = f / (2 +
/// f)`, and `ln 2` split so that `k ln 2` is exact for the exponents `k` of an `f64`; given by
/// their bits, as fdlibm gives them.
const LG: [f64; 7] = [
    f64::from_bits(0x3fe5_5555_5555_5593),
    f64::from_bits(0x3fd9_9999_9997_fa04),
    f64::from_bits(0x3fd2_4924_9422_9359),
    f64::from_bits(0x3fcc_71c5_1d8e_78af),
    f64::from_bits(0x3fc7_4664_96cb_03de),
    f64::from_bits(0x3fc3_9a09_d078_c69f),
    f64::from_bits(0x3fc2_f112_df3e_5244),
];
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);

/// `ln x` for a positive normal `x` (no zeros, subnormals, infinities or NaNs: the ratios
/// `u / (1 - u)` of [`logistic_of`] lie in `[2^-33, 2^33]`), fdlibm's method without its
/// branches for the other cases: `x = 2^k m` with `m` in `[sqrt(2)/2, sqrt(2))` by integer
/// operations on the bits, then the polynomial in `s`. Within one unit in the last place of
/// `f64::ln` (tested); rounded to `f32` it gave glibc's value on every one of the test's draws.
///
/// Why not `f64::ln`: the relaxed masks draw one logistic sample per weight, task and mask
/// sample every gradient step (270,000 on Half-Cheetah-vel's CPU setting), and the C library's
/// logarithm, one call per sample, was some 5 % of that step. This one has no branches and no
/// calls, so the compiler vectorizes the loop of [`fill_logistic`], and it uses only
/// additions, products, one division and bit operations, so every instruction set gives the
/// same bits.
#[inline(always)]
fn ln_normal(x: f64) -> f64 {
    // Adding `1 - sqrt(2)/2`'s offset to the high word moves the exponent step to sqrt(2).
    let ix = x
        .to_bits()
        .wrapping_add((0x3ff0_0000u64 - 0x3fe6_a09e) << 32);
    let k = ((ix >> 52) as i32 - 0x3ff) as f64;
    let hx = ((ix >> 32) & 0x000f_ffff) + 0x3fe6_a09e;
    let m = f64::from_bits((hx << 32) | (ix & 0xffff_ffff));
    let f = m - 1.0;
    let hfsq = 0.5 * f * f;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let odd = w * (LG[1] + w * (LG[3] + w * LG[5]));
    let even = z * (LG[0] + w * (LG[2] + w * (LG[4] + w * LG[6])));
    s * (hfsq + even + odd) + k * LN2_LO - hfsq + f + k * LN2_HI
}

/// `out[i] = logistic_of(bits[i])` as `f32`, compiled for the baseline, AVX2 and AVX-512 (the
/// widest the CPU has is taken; the same operations in the same order, so the same bits).
fn fill_logistic(bits: &[u32], out: &mut [f32]) {
    #[inline(always)]
    fn generic(bits: &[u32], out: &mut [f32]) {
        for (o, &k) in out.iter_mut().zip(bits) {
            *o = logistic_of(k) as f32;
        }
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn avx512(bits: &[u32], out: &mut [f32]) {
        generic(bits, out)
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn avx2(bits: &[u32], out: &mut [f32]) {
        generic(bits, out)
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512 (checked on the line above).
        return unsafe { avx512(bits, out) };
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked on the line above).
        return unsafe { avx2(bits, out) };
    }
    generic(bits, out)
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
        let bits: Vec<u32> = (0..n).map(|_| self.rng.next_u32()).collect();
        let mut v = vec![0.0f32; n];
        fill_logistic(&bits, &mut v);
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

    #[test]
    fn the_logarithm_is_within_one_ulp_of_the_c_librarys_at_every_draw() {
        // Both ends of the draws, the middle (ratios next to 1, where ln is near 0), and a
        // stream of random draws.
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let edges = [0, 1, 2, (1 << 31) - 1, 1 << 31, u32::MAX - 1, u32::MAX];
        let draws: Vec<u32> = edges
            .into_iter()
            .chain((0..300_000).map(|_| rng.next_u32()))
            .collect();
        let mut fast = vec![0.0f32; draws.len()];
        fill_logistic(&draws, &mut fast);
        let mut differ = 0;
        for (&k, &got) in draws.iter().zip(&fast) {
            let u = unit_of(k);
            let x = u / (1.0 - u);
            let (mine, libc) = (ln_normal(x), x.ln());
            let ulp = f64::EPSILON * libc.abs().max(f64::MIN_POSITIVE);
            assert!((mine - libc).abs() <= ulp, "draw {k}: {mine} vs {libc}");
            assert_eq!(got, mine as f32, "the vectorized loop's value for draw {k}");
            differ += usize::from(got != libc as f32);
        }
        // Rounded to f32 the two differ only where the f64 values straddle a rounding
        // boundary: about once in 2^29 draws.
        assert!(
            differ <= 1,
            "{differ} draws differ from the C library's in f32"
        );
    }

    #[test]
    fn the_tensor_of_logistic_noise_reads_the_stream_as_the_scalar_draws_do() {
        let dev = Device::Cpu;
        let mut a = ChaCha8Rng::seed_from_u64(5);
        let mut b = ChaCha8Rng::seed_from_u64(5);
        let t = Noise {
            rng: &mut a,
            device: &dev,
        }
        .logistic(&[3, 7])
        .unwrap();
        let want: Vec<f32> = (0..21).map(|_| logistic(&mut b) as f32).collect();
        assert_eq!(t.flatten_all().unwrap().to_vec1::<f32>().unwrap(), want);
    }
}
