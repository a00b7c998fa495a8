//! Accuracy of `csp_runtime::math`, in ulps, against a double-double reference (about 104
//! correct bits), and of its `f32` functions against `libm`'s `f64` ones.
//!
//! The reference is plain series arithmetic on double-double numbers: Taylor series after an
//! exact reduction by `ln2` or `pi/2` (both to 150+ bits), and `atanh` series for the logarithm.
//! It is itself checked against 200-bit values from mpmath (`tools/math_tables.py golden`).
//!
//! `cargo test -p csp-runtime --test math -- --nocapture` prints the worst error per function
//! for the runtime and, for comparison, for `libm`. More cases: `CSP_MATH_CASES=10000000`.
//! Every `f32` in a range: `cargo test --release -p csp-runtime --test math -- --ignored`.

use csp_runtime::math;

// ---------------------------------------------------------------------------------------------
// Double-double arithmetic

/// `hi + lo` with `|lo| <= ulp(hi) / 2`.
#[derive(Clone, Copy, Debug)]
struct Dd(f64, f64);

fn two_sum(a: f64, b: f64) -> Dd {
    let s = a + b;
    let bb = s - a;
    Dd(s, (a - (s - bb)) + (b - bb))
}

fn fast_two_sum(a: f64, b: f64) -> Dd {
    let s = a + b;
    Dd(s, b - (s - a))
}

/// Veltkamp's split: `a = hi + lo` with 26-bit halves (for |a| < 2^995).
fn split(a: f64) -> (f64, f64) {
    let c = 134_217_729.0 * a;
    let hi = c - (c - a);
    (hi, a - hi)
}

/// Dekker's exact product (no FMA needed).
fn two_prod(a: f64, b: f64) -> Dd {
    let p = a * b;
    let (ah, al) = split(a);
    let (bh, bl) = split(b);
    Dd(p, ((ah * bh - p) + ah * bl + al * bh) + al * bl)
}

impl Dd {
    fn from(a: f64) -> Dd {
        Dd(a, 0.0)
    }
    fn add(self, y: Dd) -> Dd {
        let s = two_sum(self.0, y.0);
        let t = two_sum(self.1, y.1);
        let s = fast_two_sum(s.0, s.1 + t.0);
        fast_two_sum(s.0, s.1 + t.1)
    }
    fn neg(self) -> Dd {
        Dd(-self.0, -self.1)
    }
    fn sub(self, y: Dd) -> Dd {
        self.add(y.neg())
    }
    fn mul(self, y: Dd) -> Dd {
        let p = two_prod(self.0, y.0);
        fast_two_sum(p.0, p.1 + (self.0 * y.1 + self.1 * y.0))
    }
    fn mul_f(self, y: f64) -> Dd {
        let p = two_prod(self.0, y);
        fast_two_sum(p.0, p.1 + self.1 * y)
    }
    fn div(self, y: Dd) -> Dd {
        let q1 = self.0 / y.0;
        let r = self.sub(y.mul_f(q1));
        let q2 = r.0 / y.0;
        let r = r.sub(y.mul_f(q2));
        let q3 = r.0 / y.0;
        fast_two_sum(q1, q2).add(Dd::from(q3))
    }
    fn scale(self, k: i32) -> Dd {
        // 2^k for normal results (the tests stay away from overflow and subnormals).
        let s = f64::from_bits(((k + 1023) as u64) << 52);
        Dd(self.0 * s, self.1 * s)
    }
}

const LN2: [f64; 3] = [
    std::f64::consts::LN_2,
    2.3190468138462996e-17,
    5.707708438416212e-34,
];
const PIO2: [f64; 4] = [
    std::f64::consts::FRAC_PI_2,
    6.123233995736766e-17,
    -1.4973849048591698e-33,
    5.562271104316826e-50,
];

/// `x - k c` for `c` given in parts, exactly enough (`k < 2^21`, so each `k c_i` is exact).
fn reduce(x: f64, k: f64, c: &[f64]) -> Dd {
    let mut r = Dd::from(x);
    for (i, &ci) in c.iter().enumerate() {
        let t = if i + 1 < c.len() {
            two_prod(k, ci)
        } else {
            Dd::from(k * ci)
        };
        r = r.sub(t);
    }
    r
}

/// `sum_{n>=0} r^n / n!` (|r| <= 0.35).
fn exp_series(r: Dd) -> Dd {
    let mut p = Dd::from(1.0);
    for n in (1..=28).rev() {
        p = Dd::from(1.0).add(r.mul(p).div(Dd::from(n as f64)));
    }
    p
}

fn ref_exp(x: f64) -> Dd {
    let k = (x / LN2[0]).round();
    exp_series(reduce(x, k, &LN2)).scale(k as i32)
}

/// `e^x - 1` for `|x| <= 1`, without cancellation.
fn ref_expm1(x: f64) -> Dd {
    let x = Dd::from(x);
    let mut p = Dd::from(1.0);
    for n in (2..=32).rev() {
        p = Dd::from(1.0).add(x.mul(p).div(Dd::from(n as f64)));
    }
    x.mul(p)
}

fn ref_tanh(x: f64) -> Dd {
    let a = x.abs();
    let t = if a < 0.5 {
        let m = ref_expm1(2.0 * a);
        m.div(m.add(Dd::from(2.0)))
    } else if a < 300.0 {
        let e = ref_exp(2.0 * a);
        e.sub(Dd::from(1.0)).div(e.add(Dd::from(1.0)))
    } else {
        Dd::from(1.0)
    };
    if x < 0.0 { t.neg() } else { t }
}

/// `(sin r, cos r)` for `|r| <= 0.8`.
fn sin_cos_series(r: Dd) -> (Dd, Dd) {
    let z = r.mul(r);
    let one = Dd::from(1.0);
    let (mut s, mut c) = (one, one);
    for n in (1..=15).rev() {
        let n = n as f64;
        s = one.sub(z.mul(s).div(Dd::from((2.0 * n) * (2.0 * n + 1.0))));
        c = one.sub(z.mul(c).div(Dd::from((2.0 * n - 1.0) * (2.0 * n))));
    }
    (r.mul(s), c)
}

/// `(sin x, cos x)` for `|x| < 2^20 pi/2`.
fn ref_sin_cos(x: f64) -> (Dd, Dd) {
    let k = (x / PIO2[0]).round();
    let (s, c) = sin_cos_series(reduce(x, k, &PIO2));
    match (k as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, s.neg()),
        2 => (s.neg(), c.neg()),
        _ => (c.neg(), s),
    }
}

/// `ln x` for positive normal `x`: `e ln2 + 2 atanh((m - 1) / (m + 1))`, `m` in `[1/sqrt2, sqrt2)`.
fn ref_ln(x: f64) -> Dd {
    let bits = x.to_bits();
    let mut e = ((bits >> 52) & 0x7ff) as i32 - 1023;
    let mut m = f64::from_bits((bits & ((1 << 52) - 1)) | (1023 << 52));
    if m > core::f64::consts::SQRT_2 {
        m /= 2.0;
        e += 1;
    }
    let s = Dd::from(m - 1.0).div(two_sum(m, 1.0));
    let z = s.mul(s);
    let mut p = Dd::from(1.0).div(Dd::from(51.0));
    for n in (0..25).rev() {
        p = Dd::from(1.0)
            .div(Dd::from((2 * n + 1) as f64))
            .add(z.mul(p));
    }
    let e = e as f64;
    two_prod(e, LN2[0])
        .add(two_prod(e, LN2[1]))
        .add(s.mul(p).mul_f(2.0))
}

/// `|y - r|` in ulps of the exact value `r` (ulps of `f64`).
fn ulp_error(y: f64, r: Dd) -> f64 {
    if y.is_nan() || r.0.is_nan() {
        return f64::INFINITY;
    }
    let a = r.0.abs();
    let exp = ((a.to_bits() >> 52) as i32).max(1);
    // 2^(exp - 1075), built from bits (subnormal below exp = 53).
    let mut ulp = if exp > 52 {
        f64::from_bits(((exp - 52) as u64) << 52)
    } else {
        f64::from_bits(1 << (exp - 1))
    };
    // Just below a power of two the ulp is half as large.
    if a.to_bits() & ((1 << 52) - 1) == 0 && (r.1 != 0.0 && (r.1 < 0.0) == (r.0 > 0.0)) {
        ulp /= 2.0;
    }
    (((y - r.0) - r.1) / ulp).abs()
}

// ---------------------------------------------------------------------------------------------
// Arguments

/// xorshift64*
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (self.next() >> 11) as f64 / (1u64 << 53) as f64 * (hi - lo)
    }
    /// A magnitude spread evenly over the binades between `2^lo` and `2^hi`, random sign.
    fn log_uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let v = 2f64.powf(self.uniform(lo, hi));
        if self.next() & 1 == 0 { v } else { -v }
    }
}

fn cases() -> usize {
    std::env::var("CSP_MATH_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200_000)
}

/// Worst error of `f` and of `libm_f` over the arguments `args` draws, printed and returned.
fn worst(
    name: &str,
    args: impl Fn(&mut Rng, usize) -> f64,
    f: impl Fn(f64) -> f64,
    libm_f: impl Fn(f64) -> f64,
    reference: impl Fn(f64) -> Dd,
) -> f64 {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15 ^ name.len() as u64);
    let (mut ours, mut theirs) = ((0.0f64, 0.0), (0.0f64, 0.0));
    let n = cases();
    for i in 0..n {
        let x = args(&mut rng, i);
        let r = reference(x);
        let e = ulp_error(f(x), r);
        if e > ours.0 {
            ours = (e, x);
        }
        let e = ulp_error(libm_f(x), r);
        if e > theirs.0 {
            theirs = (e, x);
        }
    }
    println!(
        "{name:<34} csp {:.4} ulp (at {:e}), libm {:.4} ulp (at {:e}), {n} arguments",
        ours.0, ours.1, theirs.0, theirs.1
    );
    ours.0
}

// ---------------------------------------------------------------------------------------------
// Tests

#[test]
fn the_reference_agrees_with_mpmath() {
    // (function, x, f(x) as hi + lo), from `python3 tools/math_tables.py golden`.
    #[rustfmt::skip]
    let golden: &[(&str, f64, f64, f64)] = &[
        ("exp", -20.5, 1.2501528663867426e-09, 6.448235878237776e-26),
        ("exp", -1.0, 0.36787944117144233, -1.2428753672788363e-17),
        ("exp", 0.3, 1.3498588075760032, -9.447314673432387e-17),
        ("exp", 4.0, 54.598150033144236, 2.8741578015844115e-15),
        ("exp", 700.0, 1.0142320547350045e+304, 1.6666571920734673e+287),
        ("tanh", -1e-09, -1e-09, 3.3333333333333338e-28),
        ("tanh", 0.3, 0.2913126124515909, -6.4602656586469586e-18),
        ("tanh", 0.5493, 0.49999539173530155, 1.9603202408498122e-17),
        ("tanh", 2.0, 0.9640275800758169, -1.9413550547557176e-17),
        ("tanh", 19.5, 1.0, -2.3096448346031572e-17),
        ("sin", 0.3, 0.29552020666133955, 1.8315357276792536e-17),
        ("sin", 9.42477, 7.960769379095271e-06, -5.578260487271961e-22),
        ("sin", 12345.678, -0.7040813137533816, -1.9646969196301474e-17),
        ("cos", 1.0, 0.5403023058681398, -4.760954612604417e-17),
        ("cos", 10.0, -0.8390715290764524, -1.4147119988953418e-17),
        ("cos", 100.0, 0.8623188722876839, 4.334809858136501e-17),
        ("ln", 0.001, -6.907755278982137, -2.1613487097372872e-16),
        ("ln", 0.7, -0.35667494393873245, 4.82556379937662e-18),
        ("ln", 1.0, 0.0, 0.0),
        ("ln", 12345.678, 9.421061321291832, -1.9085650743481053e-16),
    ];
    for &(name, x, hi, lo) in golden {
        let r = match name {
            "exp" => ref_exp(x),
            "tanh" => ref_tanh(x),
            "sin" => ref_sin_cos(x).0,
            "cos" => ref_sin_cos(x).1,
            _ => ref_ln(x),
        };
        let diff = ((r.0 - hi) + (r.1 - lo)).abs();
        assert!(
            diff <= 1e-30 * hi.abs().max(1e-300),
            "reference {name}({x}) = {r:?}, mpmath {hi} + {lo}"
        );
    }
}

#[test]
fn exp_is_within_0_52_ulp() {
    let args = |rng: &mut Rng, i: usize| match i % 4 {
        0 => rng.uniform(-10.0, 4.0), // the range of the regularized exp
        1 => rng.uniform(-708.0, 709.0),
        2 => rng.log_uniform(-60.0, 3.0),
        _ => rng.uniform(-1.0, 1.0),
    };
    let e = worst("exp", args, math::exp, libm::exp, ref_exp);
    assert!(e <= 0.52, "exp: {e} ulp");
}

#[test]
fn tanh_is_within_1_ulp() {
    let args = |rng: &mut Rng, i: usize| match i % 5 {
        0 => rng.log_uniform(-30.0, 4.4),
        1 => rng.uniform(-0.55, 0.55),
        2 => rng.uniform(-3.0, 3.0),
        // both sides of the switch between the rational and the exponential form
        3 => 0.55 * (1.0 + rng.uniform(-1e-3, 1e-3)),
        _ => rng.uniform(-20.5, 20.5),
    };
    let e = worst("tanh", args, math::tanh, libm::tanh, ref_tanh);
    assert!(e <= 1.0, "tanh: {e} ulp");
    let above = |rng: &mut Rng, _: usize| rng.uniform(0.55, 20.0);
    let e = worst(
        "tanh on [0.55, 20)",
        above,
        math::tanh,
        libm::tanh,
        ref_tanh,
    );
    assert!(e <= 0.76, "tanh above 0.55: {e} ulp");
}

/// Arguments for `sin` and `cos`: the policy range, wide ranges, and near multiples of pi/2,
/// where the reduction cancels most.
fn trig_args(rng: &mut Rng, i: usize) -> f64 {
    match i % 5 {
        0 => rng.uniform(-20.0, 20.0),
        1 => rng.uniform(-1e6, 1e6),
        2 => rng.log_uniform(-30.0, 0.0),
        3 => {
            let k = (rng.next() % 200_000) as f64 - 100_000.0;
            let x = k * std::f64::consts::FRAC_PI_2;
            f64::from_bits((x.to_bits() as i64 + (rng.next() % 64) as i64 - 32) as u64)
        }
        _ => rng.uniform(
            -std::f64::consts::FRAC_PI_4 * 1.1,
            std::f64::consts::FRAC_PI_4 * 1.1,
        ),
    }
}

#[test]
fn sin_and_cos_are_within_1_ulp() {
    let e = worst("sin", trig_args, math::sin, libm::sin, |x| ref_sin_cos(x).0);
    assert!(e < 1.0, "sin: {e} ulp");
    let e = worst("cos", trig_args, math::cos, libm::cos, |x| ref_sin_cos(x).1);
    assert!(e < 1.0, "cos: {e} ulp");
}

#[test]
fn ln_is_within_1_ulp() {
    let args = |rng: &mut Rng, i: usize| match i % 3 {
        0 => rng.uniform(0.001, 10.0),
        1 => rng.uniform(0.9, 1.1),
        _ => rng.log_uniform(-1000.0, 1000.0).abs(),
    };
    let e = worst("ln", args, math::ln, libm::log, ref_ln);
    assert!(e < 1.0, "ln: {e} ulp");
}

/// `|y - r|` in ulps of `f32`, `r` an `f64` reference.
fn ulp_error_f32(y: f32, r: f64) -> f64 {
    if y.is_infinite() && y == r as f32 {
        return 0.0; // overflow, rounded correctly
    }
    let a = (r as f32).abs();
    let e = ((a.to_bits() >> 23) as i32).max(1);
    let mut ulp = 2f64.powi(e - 127 - 23);
    if a.to_bits() & ((1 << 23) - 1) == 0 && (r.abs() < a as f64) {
        ulp /= 2.0;
    }
    ((y as f64 - r) / ulp).abs()
}

/// Worst `f32` error of each function over `xs`, against `libm`'s `f64` function (whose own
/// error is below 2^-28 ulp of `f32`).
fn worst_f32(xs: impl Iterator<Item = f32> + Clone) -> [(f64, f32); 4] {
    type Pair = (fn(f32) -> f32, fn(f64) -> f64);
    let fs: [Pair; 4] = [
        (math::expf, libm::exp),
        (math::tanhf, libm::tanh),
        (math::sinf, libm::sin),
        (math::cosf, libm::cos),
    ];
    fs.map(|(f, reference)| {
        let mut w = (0.0, 0.0);
        for x in xs.clone() {
            let e = ulp_error_f32(f(x), reference(x as f64));
            if e > w.0 {
                w = (e, x);
            }
        }
        w
    })
}

/// The bound of the `f32` functions: the `f64` result rounded once, so correctly rounded but
/// for near-ties (plus the reference's own error).
const F32_BOUND: f64 = 0.5 + 1e-6;

#[test]
fn f32_functions_are_correctly_rounded_f64_results() {
    let mut rng = Rng(7);
    let xs: Vec<f32> = (0..cases())
        .map(|i| match i % 3 {
            0 => rng.uniform(-12.0, 12.0) as f32,
            1 => rng.log_uniform(-30.0, 6.4) as f32,
            _ => f32::from_bits(rng.next() as u32 & 0x42ff_ffff), // |x| < 128, every bit pattern
        })
        .collect();
    for (name, (e, x)) in ["expf", "tanhf", "sinf", "cosf"]
        .iter()
        .zip(worst_f32(xs.iter().copied()))
    {
        println!("{name:<34} csp {e:.6} ulp (at {x:e})");
        assert!(e <= F32_BOUND, "{name}({x}): {e} ulp");
    }
}

/// Every `f32` of magnitude below 128 (2.2 billion arguments; about 10 minutes in release).
#[test]
#[ignore = "exhaustive: run with --release -- --ignored"]
fn f32_functions_are_correctly_rounded_on_every_argument_below_128() {
    let xs = (0..0x4300_0000u32).flat_map(|b| [f32::from_bits(b), -f32::from_bits(b)]);
    for (name, (e, x)) in ["expf", "tanhf", "sinf", "cosf"].iter().zip(worst_f32(xs)) {
        println!("{name:<34} csp {e:.6} ulp (at {x:e})");
        assert!(e <= F32_BOUND, "{name}({x}): {e} ulp");
    }
}
