//! `exp` in `f64`: table-driven, no division, within 0.52 ulp.
//!
//! The algorithm is the one of ARM's optimized-routines (also glibc's `exp` since 2.28), written
//! here for baseline x86-64 and Cortex-M, which have no double-precision FMA:
//!
//! 1. `x = k ln2 / N + r` with `N = 128`, `k = round(x N / ln2)`, `|r| <= ln2 / 256`. The
//!    rounding is the shift trick (`z + 1.5 * 2^52` leaves `k` in the low bits); `ln2 / N` is
//!    split so that `k * NEG_LN2_HI_N` is exact (36 significant bits, `|k| < 2^17`) and
//!    `x + k * NEG_LN2_HI_N` is exact too (the two nearly cancel).
//! 2. `2^(k/N) = 2^(k div N) * 2^(j/N)` with `j = k mod N` from a 128-entry table that stores
//!    `2^(j/N)` as a double `T_j` and a relative tail (`2^(j/N) = T_j (1 + tail_j)` to 2^-105),
//!    the exponent `k div N` is added to `T_j`'s bits directly.
//! 3. `exp(r) - 1 ~ r + C2 r^2 + C3 r^3 + C4 r^4 + C5 r^5`, error `<= 1.56 * 2^-66` on the
//!    reduced interval (`tools/math_tables.py check` prints it).
//! 4. `exp(x) = s + s * tmp` with `s = 2^(k div N) T_j` and `tmp = tail_j + (exp(r) - 1)`.
//!
//! Error: the final addition rounds once (0.5 ulp); everything before it is accurate to about
//! 2^-60 relative (reduction 2^-61, polynomial 2^-65.5, the dropped `tail_j * (exp(r) - 1)`
//! 2^-61), which is 0.01 ulp more. `tests/math.rs` measures the error against a double-double
//! reference on millions of arguments (worst seen: about 0.51 ulp).
//!
//! Special cases as in C: `exp(NaN)` is NaN, `exp(inf) = inf`, `exp(-inf) = 0`, overflow gives
//! `inf` (`x > 709.78`), underflow goes gradually through the subnormals to 0 (`x < -745.13`).

use super::exp_table::EXP_TABLE;

/// `log2` of the table size.
const TABLE_BITS: u32 = 7;
const N: u64 = 1 << TABLE_BITS;
/// `N / ln2` (`0x1.71547652b82fep0 * 128`).
const INV_LN2_N: f64 = f64::from_bits(0x40671547652b82fe);
/// `1.5 * 2^52`: adding it rounds to an integer and leaves it in the low bits.
const SHIFT: f64 = f64::from_bits(0x4338000000000000);
/// `-ln2 / N` in two parts: `-0x1.62e42fefa0000p-8` (36 significant bits) and the rest.
const NEG_LN2_HI_N: f64 = f64::from_bits(0xbf762e42fefa0000);
const NEG_LN2_LO_N: f64 = f64::from_bits(0xbd0cf79abc9e3b3a);
/// The polynomial `exp(r) - 1 - r ~ C2 r^2 + ... + C5 r^5` (`0x1.ffffffffffdbdp-2`, ...).
const C2: f64 = f64::from_bits(0x3fdffffffffffdbd);
const C3: f64 = f64::from_bits(0x3fc555555555543c);
const C4: f64 = f64::from_bits(0x3fa55555cf172b91);
const C5: f64 = f64::from_bits(0x3f81111167a4d017);

/// The exponent field (and sign) of `x`.
#[inline(always)]
fn top12(x: f64) -> u32 {
    (x.to_bits() >> 52) as u32
}

/// Steps 1-3 for `|x| < 1024`: `(bits of s, tmp, k)` with `exp(x) ~ s (1 + tmp)`, where the bits
/// of `s` may have an exponent out of range for `|x| >= 512` (see [`special`]).
#[inline(always)]
pub(super) fn kernel(x: f64) -> (u64, f64, u64) {
    let z = INV_LN2_N * x;
    let kd = z + SHIFT;
    let ki = kd.to_bits();
    let kd = kd - SHIFT;
    let r = x + kd * NEG_LN2_HI_N + kd * NEG_LN2_LO_N;
    let idx = 2 * (ki % N) as usize;
    let top = ki << (52 - TABLE_BITS);
    let tail = f64::from_bits(EXP_TABLE[idx]);
    let sbits = EXP_TABLE[idx + 1].wrapping_add(top);
    let r2 = r * r;
    // Without FMA the worst-case error is 0.25 / N ulp larger than with it.
    let tmp = tail + r + r2 * (C2 + r * C3) + r2 * r2 * (C4 + r * C5);
    (sbits, tmp, ki)
}

/// `e^x`, within 0.52 ulp; see the module documentation.
#[inline]
pub fn exp(x: f64) -> f64 {
    const TINY: f64 = f64::from_bits(0x3c90000000000000); // 2^-54
    let mut abstop = top12(x) & 0x7ff;
    if abstop.wrapping_sub(top12(TINY)) >= top12(512.0) - top12(TINY) {
        if abstop < top12(TINY) {
            // |x| < 2^-54 (zero and subnormals included): 1 + x rounds correctly.
            return 1.0 + x;
        }
        if abstop >= top12(1024.0) {
            if x == f64::NEG_INFINITY {
                return 0.0;
            }
            if abstop >= top12(f64::INFINITY) {
                return 1.0 + x; // NaN, +inf
            }
            return if x < 0.0 { 0.0 } else { f64::INFINITY };
        }
        // 512 <= |x| < 1024: the result may overflow or be subnormal.
        abstop = 0;
    }
    let (sbits, tmp, ki) = kernel(x);
    if abstop == 0 {
        return special(tmp, sbits, ki);
    }
    let scale = f64::from_bits(sbits);
    scale + scale * tmp
}

/// The last step for `512 <= |x| < 1024`, where the exponent of `s` may be out of range.
#[cold]
fn special(tmp: f64, sbits: u64, ki: u64) -> f64 {
    if ki & 0x8000_0000 == 0 {
        // k > 0: the exponent of s overflowed by at most 460; scale it back afterwards.
        let scale = f64::from_bits(sbits.wrapping_sub(1009u64 << 52));
        return f64::from_bits(0x7f00000000000000) * (scale + scale * tmp); // 2^1009 * ...
    }
    // k < 0: compute 2^1022 exp(x), then scale into the subnormal range.
    let scale = f64::from_bits(sbits.wrapping_add(1022u64 << 52));
    let mut y = scale + scale * tmp;
    if y < 1.0 {
        // Round y to the precision the subnormal result keeps before scaling, so that it is
        // rounded once (a double rounding could add up to 0.5 ulp).
        let lo = scale - y + scale * tmp;
        let hi = 1.0 + y;
        let lo = 1.0 - hi + y + lo;
        y = (hi + lo) - 1.0;
    }
    f64::from_bits(0x0010000000000000) * y // 2^-1022 * y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_points_and_special_cases() {
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-0.0), 1.0);
        assert_eq!(exp(1e-300), 1.0);
        assert_eq!(exp(1.0), core::f64::consts::E);
        assert_eq!(exp(f64::INFINITY), f64::INFINITY);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
        assert!(exp(f64::NAN).is_nan());
        assert_eq!(exp(709.78), 1.7928227943945155e308);
        assert_eq!(exp(709.79), f64::INFINITY);
        assert_eq!(exp(1e5), f64::INFINITY);
        assert_eq!(exp(-746.0), 0.0);
        assert_eq!(exp(-1e5), 0.0);
        // Subnormal results: 2^-1074 is the smallest.
        assert_eq!(exp(-744.5), f64::from_bits(1));
        assert!(exp(-730.0) > 0.0 && exp(-730.0) < f64::MIN_POSITIVE);
        // ln(2^k) reads back as 2^k within the error bound.
        assert_eq!(exp(core::f64::consts::LN_2), 2.0);
    }
}
