//! `csp_runtime::kernels` (`exp` and `tanh`, in `f64` and `f32`). The `f64` ones against
//! correctly rounded results (`tests/fixtures/kernels_reference.txt`, from
//! `tools/kernels_reference.py`), against two independent implementations, `libm` (musl's
//! algorithms) and the platform's `std` (glibc on Linux), on every range the algorithms treat
//! differently, and on the special values; the `f32` ones against the `f64` ones rounded to
//! `f32` and against `libm`'s `f32` functions.
//!
//! `sinf` and `cosf` against `std`'s `f64` functions over every `f32` they reduce in `f32`
//! (`|x| < 4096`; every 61st of them in the default run, all with `--ignored`).
//!
//! Measured (the tests print it with `--nocapture`): `exp` is within 1 ulp of the correctly
//! rounded result, like `libm::exp` and glibc's; `tanh` within 2, like `libm::tanh` and glibc's;
//! `expf` within 1 ulp of the reference and `tanhf` within 2, like libm's `expf` and `tanhf`;
//! `sinf` and `cosf` within 0.85 ulp of the exact result (libm's `f32` ones, computing in
//! `f64`, within 0.5).

use csp_runtime::kernels;

/// Distance in units in the last place: how many `f64` lie between `a` and `b` (0 when equal).
fn ulps(a: f64, b: f64) -> u64 {
    assert!(a.is_finite() && b.is_finite(), "{a} vs {b}");
    // Map the floats onto a line of integers that is monotonic across zero.
    let line = |v: f64| {
        let bits = v.to_bits() as i64;
        if bits < 0 { i64::MIN - bits } else { bits }
    };
    line(a).abs_diff(line(b))
}

/// Uniform samples in `[lo, hi]` from a fixed xorshift sequence, plus both ends.
fn samples(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut out: Vec<f64> = (0..n)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            lo + (hi - lo) * ((state >> 11) as f64 / (1u64 << 53) as f64)
        })
        .collect();
    out.extend([lo, hi]);
    out
}

/// The largest distance of `ours` from each reference over `xs`: `(vs libm, vs std)`.
fn worst(
    xs: &[f64],
    ours: fn(f64) -> f64,
    libm: fn(f64) -> f64,
    std: fn(f64) -> f64,
) -> (u64, u64) {
    xs.iter().fold((0, 0), |(l, s), &x| {
        let v = ours(x);
        (l.max(ulps(v, libm(x))), s.max(ulps(v, std(x))))
    })
}

/// The largest distance from the correctly rounded result of each function over the fixture:
/// `[(name, ours, libm, std)]`.
fn worst_against_exact() -> Vec<(&'static str, u64, u64, u64)> {
    let text = include_str!("fixtures/kernels_reference.txt");
    let mut worst = vec![("exp", 0, 0, 0), ("tanh", 0, 0, 0)];
    for (i, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split(' ').collect();
        let hex = |s: &str| f64::from_bits(u64::from_str_radix(s, 16).expect("hex bits"));
        assert_eq!(fields.len(), 3, "line {}: {line}", i + 1);
        let (x, exact) = (hex(fields[1]), hex(fields[2]));
        let (slot, got) = match fields[0] {
            "exp" => (0, [kernels::exp(x), libm::exp(x), x.exp()]),
            "tanh" => (1, [kernels::tanh(x), libm::tanh(x), x.tanh()]),
            other => panic!("line {}: unknown function {other}", i + 1),
        };
        let w = &mut worst[slot];
        w.1 = w.1.max(ulps(got[0], exact));
        w.2 = w.2.max(ulps(got[1], exact));
        w.3 = w.3.max(ulps(got[2], exact));
    }
    worst
}

#[test]
fn kernels_are_as_close_to_the_exact_results_as_libm() {
    let worst = worst_against_exact();
    for &(name, ours, libm, std) in &worst {
        eprintln!("{name}: {ours} ulp from the exact result (libm {libm}, std {std})");
    }
    assert!(worst[0].1 <= 1, "exp: {} ulp", worst[0].1);
    assert!(worst[1].1 <= 2, "tanh: {} ulp", worst[1].1);
}

#[test]
fn exp_is_within_one_ulp_of_libm_and_std_on_its_whole_range() {
    // The operator's clamped range, the sigmoid's, the hot path's ends, the subnormal range.
    for (lo, hi) in [
        (-10.0, 4.0),
        (-40.0, 40.0),
        (-708.0, 709.0),
        (709.0, 709.78),
        (-745.13, -708.0),
        (-1e-8, 1e-8),
    ] {
        let (vs_libm, vs_std) = worst(&samples(lo, hi, 200_000), kernels::exp, libm::exp, f64::exp);
        eprintln!("exp on [{lo}, {hi}]: {vs_libm} ulp from libm, {vs_std} from std");
        assert!(
            vs_libm <= 1 && vs_std <= 1,
            "exp on [{lo}, {hi}]: {vs_libm} / {vs_std} ulp"
        );
    }
}

#[test]
fn tanh_is_within_four_ulp_of_libm_and_std_on_its_whole_range() {
    // Both sides of the 0.55 switch, the tiny-argument shortcut, saturation at 22.
    for (lo, hi) in [
        (-0.55, 0.55),
        (0.5, 0.6),
        (-3.0, 3.0),
        (-25.0, 25.0),
        (-1e-6, 1e-6),
        (1e-9, 1e-8),
    ] {
        let (vs_libm, vs_std) = worst(
            &samples(lo, hi, 200_000),
            kernels::tanh,
            libm::tanh,
            f64::tanh,
        );
        eprintln!("tanh on [{lo}, {hi}]: {vs_libm} ulp from libm, {vs_std} from std");
        // Each of the three is within 2 ulp of the exact result.
        assert!(
            vs_libm <= 4 && vs_std <= 4,
            "tanh on [{lo}, {hi}]: {vs_libm} / {vs_std} ulp"
        );
    }
}

#[test]
fn special_values_are_those_of_libm() {
    let tiny = f64::from_bits(1); // the smallest subnormal
    for x in [
        0.0,
        -0.0,
        1.0,
        -1.0,
        f64::INFINITY,
        f64::NEG_INFINITY,
        709.782712893384,
        709.7827128933841,
        -745.1332191019411,
        -745.1332191019412,
        -1000.0,
        1000.0,
        tiny,
        -tiny,
        f64::MIN_POSITIVE,
    ] {
        let (e, want) = (kernels::exp(x), libm::exp(x));
        assert!(
            e == want || ulps(e, want) <= 1,
            "exp({x:e}) = {e:e}, libm {want:e}"
        );
        let (t, want) = (kernels::tanh(x), libm::tanh(x));
        assert_eq!(
            t.to_bits(),
            want.to_bits(),
            "tanh({x:e}) = {t:e}, libm {want:e}"
        );
    }
    assert!(kernels::exp(f64::NAN).is_nan());
    assert!(kernels::tanh(f64::NAN).is_nan());
    assert_eq!(kernels::exp(1.0), core::f64::consts::E);
    assert_eq!(kernels::exp(f64::NEG_INFINITY), 0.0);
    assert_eq!(kernels::exp(f64::INFINITY), f64::INFINITY);
    assert_eq!(kernels::tanh(-0.0).to_bits(), (-0.0f64).to_bits());
    assert_eq!(kernels::tanh(22.0), 1.0);
    assert_eq!(kernels::tanh(-22.0), -1.0);
}

/// Distance in units in the last place of `f32`.
fn ulps_f32(a: f32, b: f32) -> u32 {
    assert!(a.is_finite() && b.is_finite(), "{a} vs {b}");
    let line = |v: f32| {
        let bits = v.to_bits() as i32;
        if bits < 0 { i32::MIN - bits } else { bits }
    };
    line(a).abs_diff(line(b))
}

/// The largest distances over `xs`: of the `f32` kernel from the `f64` kernel rounded to `f32`
/// (a reference within 0.5 ulp of `f32` plus 2 ulp of `f64`), of the kernel from `libm`'s `f32`
/// function, and of `libm`'s from the reference.
fn worst_f32(
    xs: &[f64],
    ours: fn(f32) -> f32,
    wide: fn(f64) -> f64,
    libm: fn(f32) -> f32,
) -> (u32, u32, u32) {
    xs.iter().fold((0, 0, 0), |(r, l, lr), &x| {
        let x = x as f32;
        let (v, theirs) = (ours(x), libm(x));
        let reference = wide(f64::from(x)) as f32;
        (
            r.max(ulps_f32(v, reference)),
            l.max(ulps_f32(v, theirs)),
            lr.max(ulps_f32(theirs, reference)),
        )
    })
}

#[test]
fn f32_kernels_are_within_one_and_two_ulp_of_the_rounded_f64_results() {
    for (lo, hi) in [
        (-10.0, 4.0),
        (-86.0, 88.0),
        (-103.0, -86.0),
        (88.0, 88.72),
        (-1e-4, 1e-4),
    ] {
        let (vs_ref, vs_libm, libm_ref) = worst_f32(
            &samples(lo, hi, 200_000),
            kernels::expf,
            kernels::exp,
            libm::expf,
        );
        eprintln!(
            "expf on [{lo}, {hi}]: {vs_ref} ulp from the reference, {vs_libm} from libm \
             (libm {libm_ref} from the reference)"
        );
        assert!(
            vs_ref <= 1 && vs_libm <= 2,
            "expf on [{lo}, {hi}]: {vs_ref} / {vs_libm}"
        );
    }
    for (lo, hi) in [
        (-0.55, 0.55),
        (0.5, 0.6),
        (-3.0, 3.0),
        (-12.0, 12.0),
        (-1e-3, 1e-3),
    ] {
        let (vs_ref, vs_libm, libm_ref) = worst_f32(
            &samples(lo, hi, 200_000),
            kernels::tanhf,
            kernels::tanh,
            libm::tanhf,
        );
        eprintln!(
            "tanhf on [{lo}, {hi}]: {vs_ref} ulp from the reference, {vs_libm} from libm \
             (libm {libm_ref} from the reference)"
        );
        // libm's tanhf is itself up to 2 ulp from the reference.
        assert!(
            vs_ref <= 2 && vs_libm <= 4,
            "tanhf on [{lo}, {hi}]: {vs_ref} / {vs_libm}"
        );
    }
}

#[test]
fn f32_special_values_are_those_of_libm() {
    let tiny = f32::from_bits(1);
    for x in [
        0.0f32,
        -0.0,
        1.0,
        -1.0,
        f32::INFINITY,
        f32::NEG_INFINITY,
        88.72283,
        88.72284,
        -103.27893,
        -103.97207,
        -103.97208,
        -200.0,
        200.0,
        9.0,
        10.0,
        -10.0,
        tiny,
        -tiny,
        f32::MIN_POSITIVE,
    ] {
        let (e, want) = (kernels::expf(x), libm::expf(x));
        assert!(
            e == want || ulps_f32(e, want) <= 1,
            "expf({x:e}) = {e:e}, libm {want:e}"
        );
        let (t, want) = (kernels::tanhf(x), libm::tanhf(x));
        assert!(
            t.to_bits() == want.to_bits() || ulps_f32(t, want) <= 1,
            "tanhf({x:e}) = {t:e}, libm {want:e}"
        );
    }
    assert!(kernels::expf(f32::NAN).is_nan());
    assert!(kernels::tanhf(f32::NAN).is_nan());
    assert_eq!(kernels::tanhf(-0.0).to_bits(), (-0.0f32).to_bits());
    assert_eq!(kernels::tanhf(10.0), 1.0);
    assert_eq!(kernels::expf(f32::NEG_INFINITY), 0.0);
    assert_eq!(kernels::expf(f32::INFINITY), f32::INFINITY);
}

/// The error of `got` in `f32` ulps of the exact value `exact` (an `f64` reference, whose own
/// error is some 2^-29 of that ulp).
fn ulp_error_f32(got: f32, exact: f64) -> f64 {
    let nearest = (exact as f32).abs();
    let ulp = f64::from(f32::from_bits(nearest.to_bits() + 1)) - f64::from(nearest);
    (f64::from(got) - exact).abs() / ulp
}

/// The worst errors of `sinf` and `cosf` (with their arguments) over the non-negative `f32`
/// below 4096 whose bit patterns are multiples of `stride`, and checks the symmetries on them.
fn worst_trig_f32(stride: u32) -> [(f64, f32); 2] {
    let mut worst = [(0.0, 0.0); 2];
    let end = 4096.0f32.to_bits();
    for bits in (0..end).step_by(stride as usize) {
        let x = f32::from_bits(bits);
        let (s, c) = (kernels::sinf(x), kernels::cosf(x));
        for (slot, (got, exact)) in [(s, f64::from(x).sin()), (c, f64::from(x).cos())]
            .into_iter()
            .enumerate()
        {
            let e = ulp_error_f32(got, exact);
            if e > worst[slot].0 {
                worst[slot] = (e, x);
            }
        }
        assert_eq!(kernels::sinf(-x).to_bits(), (-s).to_bits(), "sinf(-{x:e})");
        assert_eq!(kernels::cosf(-x).to_bits(), c.to_bits(), "cosf(-{x:e})");
    }
    worst
}

fn assert_trig_within(worst: [(f64, f32); 2], bound: f64) {
    for (name, (e, x)) in ["sinf", "cosf"].into_iter().zip(worst) {
        eprintln!(
            "{name}: {e:.3} ulp from the exact result at {x:e} ({:#x})",
            x.to_bits()
        );
        assert!(e <= bound, "{name}({x:e}): {e:.3} ulp");
    }
}

#[test]
fn sinf_and_cosf_are_within_0_85_ulp_below_4096() {
    assert_trig_within(worst_trig_f32(61), 0.85);
}

/// Every `f32` of the reduction's range (about 40 s in release).
#[test]
#[ignore = "exhaustive: 1.16e9 arguments; run with --ignored"]
fn sinf_and_cosf_are_within_0_85_ulp_below_4096_exhaustively() {
    assert_trig_within(worst_trig_f32(1), 0.85);
}

#[test]
fn sinf_and_cosf_special_values() {
    // Outside the reduction range and for NaN and the infinities, they are libm's.
    for x in [
        4096.0f32,
        -4096.0,
        1e6,
        -3e7,
        f32::MAX,
        f32::INFINITY,
        f32::NEG_INFINITY,
    ] {
        let same = |a: f32, b: f32| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
        assert!(same(kernels::sinf(x), libm::sinf(x)), "sinf({x:e})");
        assert!(same(kernels::cosf(x), libm::cosf(x)), "cosf({x:e})");
    }
    assert!(kernels::sinf(f32::NAN).is_nan() && kernels::cosf(f32::NAN).is_nan());
    assert!(kernels::sinf(f32::INFINITY).is_nan() && kernels::cosf(f32::INFINITY).is_nan());
    // Signed zero, the shortcut below 2^-12 and its edge, both sides of π/4 and of 4096.
    assert_eq!(kernels::sinf(-0.0).to_bits(), (-0.0f32).to_bits());
    assert_eq!(kernels::sinf(0.0).to_bits(), 0.0f32.to_bits());
    assert_eq!(kernels::cosf(0.0), 1.0);
    assert_eq!(kernels::cosf(-0.0), 1.0);
    let tiny = f32::from_bits(1);
    assert_eq!(kernels::sinf(tiny), tiny);
    assert_eq!(kernels::cosf(tiny), 1.0);
    let pi_4 = core::f32::consts::FRAC_PI_4;
    let below_limit = f32::from_bits(4096.0f32.to_bits() - 1);
    for x in [
        2.441_406_3e-4,
        f32::from_bits(2.441_406_3e-4f32.to_bits() - 1),
        pi_4,
        f32::from_bits(pi_4.to_bits() + 1),
        core::f32::consts::FRAC_PI_2,
        core::f32::consts::PI,
        below_limit,
    ] {
        for (name, got, exact) in [
            ("sinf", kernels::sinf(x), f64::from(x).sin()),
            ("cosf", kernels::cosf(x), f64::from(x).cos()),
        ] {
            let e = ulp_error_f32(got, exact);
            assert!(e <= 0.85, "{name}({x:e}) = {got:e}: {e:.3} ulp");
        }
    }
}

/// The lane forms (`kernels::lanes`, used by batch evaluation) return the scalar kernels' bits
/// in every lane: on a sample of every `f32` bit pattern, and on the edges of each kernel's
/// fast range mixed into blocks of ordinary values (so a block that needs the scalar pass
/// also holds lanes that do not).
#[test]
fn lane_kernels_equal_the_scalar_kernels_bit_for_bit() {
    let edges = [
        0.0f32,
        -0.0,
        f32::from_bits(1),
        f32::MIN_POSITIVE,
        2.441_406_3e-4,
        -f32::from_bits(2.441_406_3e-4f32.to_bits() - 1),
        core::f32::consts::FRAC_PI_4,
        -86.0,
        f32::from_bits((-86.0f32).to_bits() - 1),
        88.0,
        f32::from_bits(88.0f32.to_bits() - 1),
        -103.972_08,
        88.722_84,
        10.0,
        -f32::from_bits(10.0f32.to_bits() - 1),
        4096.0,
        -f32::from_bits(4096.0f32.to_bits() - 1),
        1e30,
        f32::MAX,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NAN,
        -f32::NAN,
    ];
    let mut values: Vec<f32> = (0..=u32::MAX).step_by(1031).map(f32::from_bits).collect();
    for (i, &e) in edges.iter().enumerate() {
        // Each edge at each lane position, among ordinary arguments.
        for lane in 0..8 {
            let mut block = [0.3f32, -1.7, 2.5, 0.01, -7.0, 40.0, 3.0, -0.5];
            block[lane] = e;
            block[(lane + 1 + i) % 8] = edges[(i + 5) % edges.len()];
            values.extend_from_slice(&block);
        }
    }
    values.resize(values.len().next_multiple_of(8), 1.0);
    let same = |a: f32, b: f32| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
    type Pair = (&'static str, fn(f32) -> f32, fn([f32; 8]) -> [f32; 8]);
    let kernels: [Pair; 4] = [
        ("expf", kernels::expf, kernels::lanes::expf::<8>),
        ("tanhf", kernels::tanhf, kernels::lanes::tanhf::<8>),
        ("sinf", kernels::sinf, kernels::lanes::sinf::<8>),
        ("cosf", kernels::cosf, kernels::lanes::cosf::<8>),
    ];
    for (name, scalar, lanes) in kernels {
        for block in values.chunks_exact(8) {
            let block: [f32; 8] = block.try_into().unwrap();
            let got = lanes(block);
            for (x, g) in block.iter().zip(got) {
                let want = scalar(*x);
                assert!(
                    same(g, want),
                    "{name} lanes({x:e}) = {g:e}, scalar {want:e}, in block {block:?}"
                );
            }
        }
    }
}
