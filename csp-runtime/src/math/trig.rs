//! `sin` and `cos` in `f64`: fdlibm's kernels and its medium-size argument reduction.
//!
//! This is FreeBSD msun's algorithm (`k_sin.c`, `k_cos.c`, `e_rem_pio2.c`, as ported to Rust
//! by the `libm` crate), less its ladder of special cases:
//!
//! - `|x| <= pi/4`: the kernels directly (`sin(x) = x` below `2^-26`, `cos(x) = 1` below
//!   `2^-27`).
//! - `pi/4 < |x| < 2^20 pi/2`: `n = round(x 2/pi)` and `x - n pi/2 = y0 + y1` (a double-double)
//!   with `pi/2` in three 33-bit parts and their tails (fdlibm's `medium`: a second and a third
//!   round run only when the first one cancels more than 16 or 49 bits, so `y0 + y1` is good to
//!   85-151 bits), then the sine or cosine kernel of `y0 + y1` by the quadrant `n mod 4`.
//!   libm instead special-cases `|x| < 9 pi/4` by comparing the high word against constants;
//!   choosing `n` by rounding gives `|y0| <= pi/4 (1 + 2^-52)`, inside the kernels' range.
//! - Larger arguments, infinities and NaN: `libm`'s `sin`/`cos` (Payne-Hanek reduction).
//!
//! The kernels approximate `sin` on `[-pi/4, pi/4]` by a degree-13 odd polynomial (error
//! `<= 2^-58`) and `cos` by a degree-14 even one (`<= 2^-58`), evaluated so that the leading
//! term is added last; fdlibm's analysis bounds the result's error below 1 ulp, and
//! `tests/math.rs` measures it against a double-double reference.
//
// The kernels and the reduction constants are from FreeBSD's msun:
// ====================================================
// Copyright (C) 1993 by Sun Microsystems, Inc. All rights reserved.
//
// Developed at SunPro, a Sun Microsystems, Inc. business.
// Permission to use, copy, modify, and distribute this
// software is freely granted, provided that this notice
// is preserved.
// ====================================================

const S1: f64 = f64::from_bits(0xbfc55555_55555549); // -0.16666666666666632
const S2: f64 = f64::from_bits(0x3f811111_1110f8a6); // 0.00833333333332249
const S3: f64 = f64::from_bits(0xbf2a01a0_19c161d5); // -0.0001984126982985795
const S4: f64 = f64::from_bits(0x3ec71de3_57b1fe7d); // 2.7557313707070068e-06
const S5: f64 = f64::from_bits(0xbe5ae5e6_8a2b9ceb); // -2.5050760253406863e-08
const S6: f64 = f64::from_bits(0x3de5d93a_5acfd57c); // 1.58969099521155e-10

const C1: f64 = f64::from_bits(0x3fa55555_5555554c); // 0.0416666666666666
const C2: f64 = f64::from_bits(0xbf56c16c_16c15177); // -0.001388888888887411
const C3: f64 = f64::from_bits(0x3efa01a0_19cb1590); // 2.480158728947673e-05
const C4: f64 = f64::from_bits(0xbe927e4f_809c52ad); // -2.7557314351390663e-07
const C5: f64 = f64::from_bits(0x3e21ee9e_bdb4b1c4); // 2.087572321298175e-09
const C6: f64 = f64::from_bits(0xbda8fae9_be8838d4); // -1.1359647557788195e-11

/// `1.5 * 2^52`: adding it rounds to an integer.
const TO_INT: f64 = 6755399441055744.0;
const INV_PIO2: f64 = f64::from_bits(0x3fe45f30_6dc9c883); // 0.6366197723675814
const PIO2_1: f64 = f64::from_bits(0x3ff921fb_54400000); // 1.5707963267341256
const PIO2_1T: f64 = f64::from_bits(0x3dd0b461_1a626331); // 6.077100506506192e-11
const PIO2_2: f64 = f64::from_bits(0x3dd0b461_1a600000); // 6.077100506303966e-11
const PIO2_2T: f64 = f64::from_bits(0x3ba3198a_2e037073); // 2.0222662487959506e-21
const PIO2_3: f64 = f64::from_bits(0x3ba3198a_2e000000); // 2.0222662487111665e-21
const PIO2_3T: f64 = f64::from_bits(0x397b839a_252049c1); // 8.4784276603689e-32

/// High word of `pi/4` (`|x|` at or below it needs no reduction).
const PIO4_HIGH: u32 = 0x3fe921fb;
/// High word of `2^20 pi/2`: from here on, `libm`'s large-argument reduction.
const MEDIUM_LIMIT_HIGH: u32 = 0x413921fb;

/// `sin(x + y)` for `|x| <= pi/4`, `|y| <= ulp(x) / 2` (`y` is ignored when `iy == 0`).
#[inline(always)]
fn k_sin(x: f64, y: f64, iy: i32) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    if iy == 0 {
        x + v * (S1 + z * r)
    } else {
        x - ((z * (0.5 * y - v * r) - y) - v * S1)
    }
}

/// `cos(x + y)` for `|x| <= pi/4`, `|y| <= ulp(x) / 2`.
#[inline(always)]
fn k_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
}

/// `x - n pi/2 = y0 + y1` for `pi/4 < |x| < 2^20 pi/2`, `n = round(x 2/pi)`; `ix` is the high
/// word of `|x|`.
#[inline(always)]
fn reduce(x: f64, ix: u32) -> (i32, f64, f64) {
    let f_n = (x * INV_PIO2 + TO_INT) - TO_INT;
    let n = f_n as i32;
    let mut r = x - f_n * PIO2_1;
    let mut w = f_n * PIO2_1T; // 1st round, good to 85 bits
    let mut y0 = r - w;
    let ex = (ix >> 20) as i32;
    let ey = (y0.to_bits() >> 52) as i32 & 0x7ff;
    if ex - ey > 16 {
        // 2nd round, good to 118 bits
        let t = r;
        w = f_n * PIO2_2;
        r = t - w;
        w = f_n * PIO2_2T - ((t - r) - w);
        y0 = r - w;
        let ey = (y0.to_bits() >> 52) as i32 & 0x7ff;
        if ex - ey > 49 {
            // 3rd round, good to 151 bits, covers all cases
            let t = r;
            w = f_n * PIO2_3;
            r = t - w;
            w = f_n * PIO2_3T - ((t - r) - w);
            y0 = r - w;
        }
    }
    let y1 = (r - y0) - w;
    (n, y0, y1)
}

/// The sine; see the module documentation.
#[inline]
pub fn sin(x: f64) -> f64 {
    let ix = (x.to_bits() >> 32) as u32 & 0x7fff_ffff;
    if ix <= PIO4_HIGH {
        if ix < 0x3e50_0000 {
            return x; // |x| < 2^-26
        }
        return k_sin(x, 0.0, 0);
    }
    if ix >= MEDIUM_LIMIT_HIGH {
        return libm::sin(x);
    }
    let (n, y0, y1) = reduce(x, ix);
    match n & 3 {
        0 => k_sin(y0, y1, 1),
        1 => k_cos(y0, y1),
        2 => -k_sin(y0, y1, 1),
        _ => -k_cos(y0, y1),
    }
}

/// The cosine; see the module documentation.
#[inline]
pub fn cos(x: f64) -> f64 {
    let ix = (x.to_bits() >> 32) as u32 & 0x7fff_ffff;
    if ix <= PIO4_HIGH {
        if ix < 0x3e46_a09e {
            return 1.0; // |x| < 2^-27 sqrt(2)
        }
        return k_cos(x, 0.0);
    }
    if ix >= MEDIUM_LIMIT_HIGH {
        return libm::cos(x);
    }
    let (n, y0, y1) = reduce(x, ix);
    match n & 3 {
        0 => k_cos(y0, y1),
        1 => -k_sin(y0, y1, 1),
        2 => -k_cos(y0, y1),
        _ => k_sin(y0, y1, 1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_libm_and_handles_special_cases() {
        assert_eq!(sin(0.0), 0.0);
        assert!(sin(-0.0).is_sign_negative());
        assert_eq!(cos(0.0), 1.0);
        assert!(sin(f64::NAN).is_nan() && cos(f64::INFINITY).is_nan());
        assert_eq!(sin(1e300), libm::sin(1e300));
        assert_eq!(cos(-1e7), libm::cos(-1e7));
        // The same kernels and reduction as libm: equal away from quadrant boundaries.
        for i in 0..2000 {
            let x = -50.0 + 0.0501 * i as f64;
            assert_eq!(sin(x), libm::sin(x), "sin({x})");
            assert_eq!(cos(x), libm::cos(x), "cos({x})");
        }
    }
}
