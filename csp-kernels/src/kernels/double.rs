// csp-runtime's `f64` `exp` and `tanh` (its module `kernels` says how and why).

/// `1 / ln 2`.
const INV_LN2: f64 = core::f64::consts::LOG2_E;
/// `ln 2` to 32 significant bits: `k * LN2_HI` is exact for `|k| < 2^21`.
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
/// `ln 2 - LN2_HI`, rounded.
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// `1.5 * 2^52`: adding it rounds a float below 2^51 in magnitude to an integer.
const ROUND_SHIFT: f64 = 6_755_399_441_055_744.0;
/// Sign bit of an `f64`.
const SIGN: u64 = 1 << 63;

/// `2^(j/64)` for `j = 0..64`, each the `f64` nearest the exact value (computed with 60 decimal
/// digits by `csp-runtime/tools/exp2_table.py`).
#[allow(clippy::approx_constant)] // entry 32 is sqrt(2), as the table's script prints it
#[rustfmt::skip]
const EXP2_TABLE: [f64; 64] = [
    1.0, 1.0108892860517005, 1.0218971486541166, 1.0330248790212284,
    1.0442737824274138, 1.0556451783605572, 1.0671404006768237, 1.0787607977571199,
    1.0905077326652577, 1.102382583307841, 1.1143867425958924, 1.1265216186082418,
    1.1387886347566916, 1.1511892299529827, 1.1637248587775775, 1.1763969916502812,
    1.189207115002721, 1.202156731452703, 1.215247359980469, 1.22848053610687,
    1.241857812073484, 1.255380757024691, 1.2690509571917332, 1.2828700160787783,
    1.2968395546510096, 1.3109612115247644, 1.3252366431597413, 1.339667524053303,
    1.3542555469368927, 1.3690024229745905, 1.383909881963832, 1.3989796725383112,
    1.4142135623730951, 1.42961333839197, 1.4451808069770467, 1.460917794180647,
    1.4768261459394993, 1.4929077282912648, 1.5091644275934228, 1.5255981507445384,
    1.5422108254079407, 1.559004400237837, 1.5759808451078865, 1.593142151342267,
    1.6104903319492543, 1.6280274218573478, 1.645755478153965, 1.6636765803267364,
    1.681792830507429, 1.7001063537185235, 1.718619298122478, 1.7373338352737062,
    1.7562521603732995, 1.7753764925265212, 1.7947090750031072, 1.8142521755003989,
    1.8340080864093424, 1.8539791250833855, 1.8741676341103, 1.8945759815869656,
    1.9152065613971474, 1.9360617934922943, 1.9571441241754002, 1.978456026387951,
];

/// `e^x`: NaN for NaN, `inf` above 709.78, `0` below -745.13 (subnormal results in between).
#[inline]
pub fn exp(x: f64) -> f64 {
    // Results stay normal and finite inside this range, so the exponent can be added to the
    // table entry's bits directly.
    if !(x > -708.0 && x < 709.0) {
        return exp_outside_normal_range(x);
    }
    let (r, j, k) = exp_reduce(x);
    let s = f64::from_bits(EXP2_TABLE[j].to_bits().wrapping_add((k as u64) << 52));
    s + s * expm1_near_zero(r)
}

/// `x = (64 k + j) ln2/64 + r`: returns `(r, j, k)`, `|r| <= ln2/128` (plus rounding).
#[inline(always)]
fn exp_reduce(x: f64) -> (f64, usize, i64) {
    let shifted = x * (64.0 * INV_LN2) + ROUND_SHIFT;
    let n = shifted - ROUND_SHIFT;
    let r = (x - n * (LN2_HI / 64.0)) - n * (LN2_LO / 64.0);
    let n = n as i64;
    (r, (n & 63) as usize, n >> 6)
}

/// `e^r - 1` for `|r| <= ln2/128`: Taylor to degree 5.
#[inline(always)]
fn expm1_near_zero(r: f64) -> f64 {
    let r2 = r * r;
    let q = (0.5 + r * (1.0 / 6.0)) + r2 * (1.0 / 24.0 + r * (1.0 / 120.0));
    r + r2 * q
}

/// [`exp`] where the result overflows, is subnormal or zero, or `x` is NaN.
#[cold]
fn exp_outside_normal_range(x: f64) -> f64 {
    if x.is_nan() {
        return x;
    }
    if x > 709.782_712_893_384 {
        return f64::INFINITY;
    }
    if x < -745.133_219_101_941_2 {
        return 0.0;
    }
    // Scale in two steps so that neither the table entry nor the scale factor overflows or
    // leaves the normal range.
    let (r, j, k) = exp_reduce(x);
    let (k, last) = if k > 0 {
        (k - 1, 2.0)
    } else {
        (k + 1000, pow2(-1000))
    };
    let s = f64::from_bits(EXP2_TABLE[j].to_bits().wrapping_add((k as u64) << 52));
    (s + s * expm1_near_zero(r)) * last
}

/// `2^k` for `-1022 <= k <= 1023`.
#[inline(always)]
fn pow2(k: i64) -> f64 {
    f64::from_bits(((k + 1023) as u64) << 52)
}

/// `tanh(x)`: NaN for NaN, `±1` for `|x| >= 22` (where `1 - tanh` is below half an ulp of 1),
/// `x` itself for `|x| < 2^-28` (signed zero kept).
#[inline]
pub fn tanh(x: f64) -> f64 {
    let a = f64::from_bits(x.to_bits() & !SIGN);
    let t = if a <= 0.55 {
        if a < 3.725_290_298_461_914e-9 {
            return x;
        }
        let m = expm1_up_to_1_1(2.0 * a);
        m / (m + 2.0)
    } else if a < 22.0 {
        1.0 - 2.0 / (exp(2.0 * a) + 1.0)
    } else if a.is_nan() {
        return x;
    } else {
        1.0
    };
    f64::from_bits(t.to_bits() | (x.to_bits() & SIGN))
}

/// `e^y - 1` for `0 < y <= 1.1`: `y = k ln2 + r` with `k` in 0..=2 and `|r| <= ln2/2`, then
/// `(2^k - 1) + 2^k (e^r - 1)`, `e^r - 1` by Taylor to degree 13 (remainder below 2^-56).
#[inline(always)]
fn expm1_up_to_1_1(y: f64) -> f64 {
    let n = (y * INV_LN2 + ROUND_SHIFT) - ROUND_SHIFT;
    let r = (y - n * LN2_HI) - n * LN2_LO;
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let low = (1.0 / 2.0 + r * (1.0 / 6.0)) + r2 * (1.0 / 24.0 + r * (1.0 / 120.0));
    let mid = (1.0 / 720.0 + r * (1.0 / 5040.0)) + r2 * (1.0 / 40320.0 + r * (1.0 / 362880.0));
    let high = (1.0 / 3628800.0 + r * (1.0 / 39916800.0))
        + r2 * (1.0 / 479001600.0 + r * (1.0 / 6227020800.0));
    let p = r + r2 * (low + r4 * mid + r8 * high);
    let s = pow2(n as i64);
    (s - 1.0) + s * p
}
