//! The C header compiles as C99 and as C++17 with warnings as errors, and returns
//! csp-runtime's `Program<f64>` and `Program<f32>` actions bit for bit (any NaN counts as the
//! same NaN), for the shipped policies (`examples/policies`), the runtime benchmark's policies,
//! the fixtures and random policies covering every operator, on thousands of states with
//! values at and next to every guard, huge arguments, subnormals, zeros of both signs,
//! infinities and NaN. Its kernels are compared with csp-runtime's and libm's one by one on
//! wide sweeps (libm's through `csp_runtime::ops::Real`, which uses them; libm's `sinf` and
//! `cosf` through csp-runtime's, which call them from 4096 on, a range the sweeps cover).
//!
//! Compilers: `cc -std=c99 -Wall -Wextra -Werror -pedantic -ffp-contract=off`,
//! `c++ -std=c++17 -Wall -Wextra -Werror`, and `c++ -std=c++17 -march=native
//! -ffp-contract=fast`, where only the header's own pragma keeps fused multiply-adds out (on a
//! CPU with FMA). The files are written to `target/tmp/csp-export-c-check`.

use csp_export::interval::Interval;
use csp_export::print::Document;
use csp_export::print::c::{self, COptions};
use csp_export::reprint;
use csp_runtime::ops::Real;
use csp_runtime::policy::{Metadata, output_transform};
use csp_runtime::{Expr, Op, Policy};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

mod common;

fn check_dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("csp-export-c-check");
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `name`, after checking that it runs; a missing compiler fails with the package to install.
fn compiler(name: &str, package: &str) -> String {
    match Command::new(name).arg("--version").output() {
        Ok(o) if o.status.success() => name.to_string(),
        _ => panic!(
            "the C compiler `{name}` is missing: install it (Debian: `apt-get install {package}`, \
             or build-essential); this test compiles the C headers csp-export prints"
        ),
    }
}

/// The compiler configurations every header is built with: (label, compiler, flags, source
/// extension).
fn configs() -> Vec<(&'static str, String, Vec<&'static str>, &'static str)> {
    let cc = compiler("cc", "gcc");
    let cxx = compiler("c++", "g++");
    vec![
        (
            "C99",
            cc,
            vec![
                "-std=c99",
                "-Wall",
                "-Wextra",
                "-Werror",
                "-pedantic",
                "-ffp-contract=off",
                "-O2",
            ],
            "c",
        ),
        (
            "C++17",
            cxx.clone(),
            vec!["-std=c++17", "-Wall", "-Wextra", "-Werror", "-O2"],
            "cpp",
        ),
        (
            "C++17 -march=native -ffp-contract=fast",
            cxx,
            vec![
                "-std=c++17",
                "-Wall",
                "-Wextra",
                "-Werror",
                "-O2",
                "-march=native",
                "-ffp-contract=fast",
            ],
            "cpp",
        ),
    ]
}

fn build(cc: &str, flags: &[&str], source: &Path, exe: &Path) {
    let out = Command::new(cc)
        .args(flags)
        .arg("-I")
        .arg(source.parent().unwrap())
        .arg(source)
        .arg("-o")
        .arg(exe)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{cc} {} {} failed:\n{}",
        flags.join(" "),
        source.display(),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Runs `exe` with `input` on stdin and returns its stdout.
fn run(exe: &Path, input: &[u8]) -> Vec<u8> {
    let mut child = Command::new(exe)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let data = input.to_vec();
    let writer = std::thread::spawn(move || stdin.write_all(&data).unwrap());
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap();
    assert!(
        out.status.success(),
        "{} exited with {}",
        exe.display(),
        out.status
    );
    out.stdout
}

fn document(p: &Policy) -> Document<'_> {
    Document {
        policy: p,
        title: "C compile test".into(),
        facts: vec!["fixture".into()],
        domain: Vec::<Interval>::new(),
    }
}

fn header(p: &Policy, prefix: &str) -> String {
    c::print(
        &document(p),
        &COptions {
            prefix: prefix.into(),
        },
    )
}

/// The shipped policies (`examples/policies/*/*.json`, context files aside) and the runtime
/// benchmark's (`csp-runtime/benches/policies/*.csp`), by file name.
fn shipped() -> Vec<(String, Policy)> {
    let mut files = Vec::new();
    let examples = root().join("examples/policies");
    for dir in std::fs::read_dir(&examples).unwrap() {
        let dir = dir.unwrap().path();
        if !dir.is_dir() {
            continue;
        }
        for f in std::fs::read_dir(&dir).unwrap() {
            let f = f.unwrap().path();
            let name = f.file_name().unwrap().to_string_lossy().into_owned();
            if name.ends_with(".json") && !name.ends_with(".ctx.json") {
                files.push(f);
            }
        }
    }
    for f in std::fs::read_dir(root().join("csp-runtime/benches/policies")).unwrap() {
        let f = f.unwrap().path();
        if f.extension().is_some_and(|e| e == "csp") {
            files.push(f);
        }
    }
    files.sort();
    assert!(
        files.len() >= 13,
        "expected the shipped policies, found {files:?}"
    );
    files
        .into_iter()
        .map(|f| {
            let p = reprint::load(&f).unwrap();
            (f.display().to_string(), p)
        })
        .collect()
}

/// Weights and biases: plain ones, zeros of both signs, ±1 (printed without a product),
/// tiny and huge ones (one near the f32 limit, one subnormal in f32).
fn coefficient(rng: &mut ChaCha8Rng) -> f64 {
    match rng.random_range(0..16) {
        0 => 1.0,
        1 => -1.0,
        2 => 0.0,
        3 => -0.0,
        4 => 3e38,
        5 => -1e-40,
        6 => rng.random_range(-1e-6..1e-6),
        7 => 100.0,
        _ => rng.random_range(-3.0..3.0),
    }
}

fn random_expr(rng: &mut ChaCha8Rng, n: usize, depth: usize) -> Expr {
    if depth == 0 || rng.random_bool(0.2) {
        return if rng.random_bool(0.8) {
            Expr::Var(rng.random_range(0..n))
        } else {
            Expr::Const(coefficient(rng))
        };
    }
    let sub = |rng: &mut ChaCha8Rng| random_expr(rng, n, depth - 1);
    match rng.random_range(0..10) {
        0..=2 => {
            let k = rng.random_range(1..=3);
            let terms = (0..k).map(|_| (coefficient(rng), sub(rng))).collect();
            Expr::Linear {
                terms,
                bias: coefficient(rng),
            }
        }
        3 => Expr::Product(Box::new(sub(rng)), Box::new(sub(rng))),
        4 => Expr::Quotient(Box::new(sub(rng)), Box::new(sub(rng))),
        _ => {
            let op = Op::ALL[rng.random_range(0..Op::ALL.len())];
            let args = (0..op.arity()).map(|_| sub(rng)).collect();
            Expr::Call(op, args)
        }
    }
}

fn kinds(e: &Expr, out: &mut BTreeSet<String>) {
    let k = match e {
        Expr::Call(op, _) => op.name().to_string(),
        Expr::Product(..) => "product".into(),
        Expr::Quotient(..) => "quotient".into(),
        Expr::Linear { .. } => "linear".into(),
        Expr::Const(_) => "const".into(),
        Expr::Var(_) => "var".into(),
    };
    out.insert(k);
    for c in e.children() {
        kinds(c, out);
    }
}

/// Valid random policies, together using every node kind and operator.
fn random_policies() -> Vec<(String, Policy)> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut out = Vec::new();
    let mut seen = BTreeSet::new();
    while out.len() < 16 {
        let n = rng.random_range(1..=4);
        let a = rng.random_range(1..=3);
        let mut meta = Metadata::unbounded(n, a);
        for i in 0..a {
            if rng.random_bool(0.5) {
                meta.action_low[i] = rng.random_range(-3.0..0.0);
                meta.action_high[i] = rng.random_range(0.1..4.0);
            }
        }
        let actions = (0..a).map(|_| random_expr(&mut rng, n, 5)).collect();
        let p = Policy { meta, actions };
        if p.validate().is_err() || p.compile::<f64>().is_err() {
            continue;
        }
        for e in &p.actions {
            kinds(e, &mut seen);
        }
        out.push((format!("random policy {}", out.len()), p));
    }
    let want: BTreeSet<String> = Op::ALL
        .iter()
        .map(|op| op.name().to_string())
        .chain(["product", "quotient", "linear", "const", "var"].map(String::from))
        .collect();
    assert!(
        seen.is_superset(&want),
        "random policies miss {:?}",
        want.difference(&seen)
    );
    out
}

/// Every operator reading observations directly, so that the states' guard values meet the
/// guards themselves.
fn guard_policy() -> (String, Policy) {
    let v = Expr::Var;
    let call = |op, args| Expr::Call(op, args);
    let mut meta = Metadata::unbounded(4, 9);
    meta.action_low[8] = -0.25;
    meta.action_high[8] = 3.0;
    let actions = vec![
        call(Op::Mul, vec![v(0), v(1)]),
        call(Op::Div, vec![v(1), v(2)]),
        call(Op::Exp, vec![v(0)]),
        call(Op::Log, vec![v(2)]),
        call(Op::Cond, vec![v(0), v(1), v(2)]),
        call(Op::Sin, vec![v(3)]),
        call(Op::Cos, vec![v(3)]),
        Expr::Product(Box::new(v(0)), Box::new(v(1))),
        Expr::Quotient(Box::new(v(1)), Box::new(v(2))),
    ];
    ("guard policy".into(), Policy { meta, actions })
}

/// Values where operators and kernels change branch: clamps and guards, the kernels' range
/// limits, multiples of pi/2 (argument reduction), overflow thresholds.
const GUARDS: &[f64] = &[
    0.0,
    100.0,
    0.01,
    10.0,
    4.0,
    0.001,
    4096.0,
    0.55,
    22.0,
    709.0,
    708.0,
    709.782712893384,
    745.1332191019412,
    88.0,
    86.0,
    88.72284,
    103.97208,
    2.44140625e-4,
    3.725290298461914e-9,
    std::f64::consts::FRAC_PI_4,
    std::f64::consts::FRAC_PI_2,
    3.0 * std::f64::consts::FRAC_PI_4,
    std::f64::consts::PI,
    5.0 * std::f64::consts::FRAC_PI_4,
    3.0 * std::f64::consts::FRAC_PI_2,
    7.0 * std::f64::consts::FRAC_PI_4,
    std::f64::consts::TAU,
    9.0 * std::f64::consts::FRAC_PI_4,
    1647099.3291652855,
    421657428.2663131,
    1e17,
    1e300,
    f64::MAX,
    f64::MIN_POSITIVE,
    5e-324,
    1.0,
];

/// `g` moved by `k` units in the last place (toward larger magnitudes for positive `k`, not
/// past zero or infinity).
fn nudge64(g: f64, k: i64) -> f64 {
    let m = (g.abs().to_bits() as i64).saturating_add(k).max(0) as u64;
    let v = f64::from_bits(m);
    let v = if v.is_nan() { g.abs() } else { v };
    if g.is_sign_negative() { -v } else { v }
}

fn nudge32(g: f32, k: i32) -> f32 {
    let m = (g.abs().to_bits() as i32).saturating_add(k).max(0) as u32;
    let v = f32::from_bits(m);
    let v = if v.is_nan() { g.abs() } else { v };
    if g.is_sign_negative() { -v } else { v }
}

/// One observation value, in f64 and in f32 (near a guard: near its f32 rounding).
fn value(rng: &mut ChaCha8Rng) -> (f64, f32) {
    let sign = if rng.random_bool(0.5) { -1.0 } else { 1.0 };
    match rng.random_range(0..20) {
        0..=7 => {
            let scale = [0.1, 1.0, 10.0, 50.0, 1e3, 1e6][rng.random_range(0..6)];
            let x = rng.random_range(-scale..scale);
            (x, x as f32)
        }
        8..=15 => {
            let g = GUARDS[rng.random_range(0..GUARDS.len())] * sign;
            let k = rng.random_range(-3..=3);
            (nudge64(g, k), nudge32(g as f32, k as i32))
        }
        16..=18 => {
            let x = sign * 10f64.powf(rng.random_range(-320.0..308.0));
            (x, x as f32)
        }
        _ => {
            let x = [0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN][rng.random_range(0..5)];
            (x, x as f32)
        }
    }
}

fn same64(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

fn same32(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// The driver: reads `(policy index, obs as f64, obs as f32)` records from stdin, writes each
/// policy's f64 and f32 actions and pre-tanh values.
fn driver(policies: &[(String, Policy)]) -> String {
    let mut d = String::from("#include <stdio.h>\n#include <stdint.h>\n");
    for k in 0..policies.len() {
        let _ = writeln!(d, "#include \"p{k}.h\"");
    }
    d.push_str("#include \"p0.h\" /* twice: the include guard */\n\n");
    let n = policies.iter().map(|p| p.1.obs_dim()).max().unwrap();
    let a = policies.iter().map(|p| p.1.action_dim()).max().unwrap();
    let _ = write!(
        d,
        "int main(void) {{
    uint32_t k;
    double obs[{n}], act[{a}], pre[{a}];
    float obs32[{n}], act32[{a}], pre32[{a}];
    while (fread(&k, sizeof k, 1, stdin) == 1) {{
        switch (k) {{
"
    );
    for k in 0..policies.len() {
        let _ = write!(
            d,
            "        case {k}:
            if (fread(obs, sizeof obs[0], P{k}_OBS_DIM, stdin) != P{k}_OBS_DIM) return 2;
            if (fread(obs32, sizeof obs32[0], P{k}_OBS_DIM, stdin) != P{k}_OBS_DIM) return 2;
            p{k}_act(obs, act);
            p{k}_pre_tanh(obs, pre);
            p{k}_act_f32(obs32, act32);
            p{k}_pre_tanh_f32(obs32, pre32);
            fwrite(act, sizeof act[0], P{k}_ACTION_DIM, stdout);
            fwrite(pre, sizeof pre[0], P{k}_ACTION_DIM, stdout);
            fwrite(act32, sizeof act32[0], P{k}_ACTION_DIM, stdout);
            fwrite(pre32, sizeof pre32[0], P{k}_ACTION_DIM, stdout);
            break;
"
        );
    }
    d.push_str("        default:\n            return 3;\n        }\n    }\n    return 0;\n}\n");
    d
}

struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn f64(&mut self) -> f64 {
        let (h, t) = self.0.split_at(8);
        self.0 = t;
        f64::from_le_bytes(h.try_into().unwrap())
    }
    fn f32(&mut self) -> f32 {
        let (h, t) = self.0.split_at(4);
        self.0 = t;
        f32::from_le_bytes(h.try_into().unwrap())
    }
}

#[test]
fn c_headers_compile_as_c_and_cpp_and_match_the_runtime_bit_for_bit() {
    let mut policies = shipped();
    policies.extend(
        common::fixture_policies()
            .into_iter()
            .enumerate()
            .map(|(k, p)| (format!("fixture {k}"), p)),
    );
    policies.push(guard_policy());
    policies.extend(random_policies());
    let dir = check_dir().join("policies");
    std::fs::create_dir_all(&dir).unwrap();
    for (k, (_, p)) in policies.iter().enumerate() {
        std::fs::write(dir.join(format!("p{k}.h")), header(p, &format!("p{k}"))).unwrap();
    }
    let source = driver(&policies);

    // The states, and the runtime's results for them.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut input = Vec::new();
    let mut states = Vec::new();
    for (k, (_, p)) in policies.iter().enumerate() {
        for _ in 0..2000 {
            let (s64, s32): (Vec<f64>, Vec<f32>) =
                (0..p.obs_dim()).map(|_| value(&mut rng)).unzip();
            input.extend((k as u32).to_le_bytes());
            for x in &s64 {
                input.extend(x.to_le_bytes());
            }
            for x in &s32 {
                input.extend(x.to_le_bytes());
            }
            states.push((k, s64, s32));
        }
    }
    let mut progs: Vec<_> = policies
        .iter()
        .map(|(_, p)| (p.compile::<f64>().unwrap(), p.compile::<f32>().unwrap()))
        .collect();

    for (label, cc, flags, ext) in configs() {
        let src = dir.join(format!("driver.{ext}"));
        std::fs::write(&src, &source).unwrap();
        let exe = dir.join(format!("driver-{}", label.replace([' ', '='], "_")));
        build(&cc, &flags, &src, &exe);
        let out = run(&exe, &input);
        let mut r = Reader(&out);
        let mut mismatches = 0usize;
        let mut first = None;
        for (k, s64, s32) in &states {
            let (name, p) = &policies[*k];
            let a = p.action_dim();
            let (prog64, prog32) = &mut progs[*k];
            let mut want64 = vec![0.0; a];
            prog64.act(s64, &mut want64);
            let mut want32 = vec![0.0f32; a];
            prog32.act(s32, &mut want32);
            let got64: Vec<f64> = (0..a).map(|_| r.f64()).collect();
            let pre64: Vec<f64> = (0..a).map(|_| r.f64()).collect();
            let got32: Vec<f32> = (0..a).map(|_| r.f32()).collect();
            let pre32: Vec<f32> = (0..a).map(|_| r.f32()).collect();
            for i in 0..a {
                // The pre-tanh values against the tree evaluator, which differs from the
                // program only in the sign of a zero (`1*e + 0`).
                let e64: f64 = p.actions[i].eval(s64);
                let e32: f32 = p.actions[i].eval(s32);
                let checks = [
                    (
                        same64(got64[i], want64[i]),
                        "f64 action",
                        got64[i].to_bits(),
                        want64[i].to_bits(),
                    ),
                    (
                        same32(got32[i], want32[i]),
                        "f32 action",
                        got32[i].to_bits().into(),
                        want32[i].to_bits().into(),
                    ),
                    (
                        pre64[i] == e64 || same64(pre64[i], e64),
                        "f64 pre-tanh",
                        pre64[i].to_bits(),
                        e64.to_bits(),
                    ),
                    (
                        pre32[i] == e32 || same32(pre32[i], e32),
                        "f32 pre-tanh",
                        pre32[i].to_bits().into(),
                        e32.to_bits().into(),
                    ),
                ];
                for (ok, what, got, want) in checks {
                    if !ok {
                        mismatches += 1;
                        first.get_or_insert_with(|| {
                            format!(
                                "{name}, {what} {i} at state {s64:?} (f32: {s32:?}): C gives \
                                 {got:#x}, csp-runtime {want:#x}"
                            )
                        });
                    }
                }
                // The runtime's own action is the output transform of its formula.
                let t: f64 = output_transform(e64, p.meta.action_low[i], p.meta.action_high[i]);
                assert!(t == want64[i] || same64(t, want64[i]));
            }
        }
        assert!(r.0.is_empty(), "{label}: trailing output");
        assert!(
            mismatches == 0,
            "{label}: {mismatches} values differ from csp-runtime; first: {}",
            first.unwrap()
        );
    }
}

/// Values for the kernel sweep: random bit patterns, uniform ranges, guard neighbourhoods,
/// multiples of pi/2 up to huge ones, specials.
fn sweep64(rng: &mut ChaCha8Rng, count: usize) -> Vec<f64> {
    let mut v: Vec<f64> = Vec::with_capacity(count + 1000);
    for &g in GUARDS {
        for k in -4..=4 {
            v.push(nudge64(g, k));
            v.push(-nudge64(g, k));
        }
    }
    for m in [1.0, 3.0, 7.0, 1e3, 12345.0, 1e6, 1e9, 1e15, 1e20] {
        for k in -2..=2 {
            v.push(nudge64(m * std::f64::consts::FRAC_PI_2, k));
        }
    }
    v.extend([
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
        -f64::NAN,
        0.0,
        -0.0,
    ]);
    while v.len() < count {
        let x = match rng.random_range(0..4) {
            0 => f64::from_bits(rng.random::<u64>()),
            1 => rng.random_range(-10.0..10.0),
            2 => rng.random_range(-800.0..800.0),
            _ => rng.random_range(-1e7..1e7),
        };
        v.push(x);
    }
    v
}

fn sweep32(rng: &mut ChaCha8Rng, count: usize) -> Vec<f32> {
    let mut v: Vec<f32> = Vec::with_capacity(count + 1000);
    for &g in GUARDS {
        for k in -4..=4 {
            v.push(nudge32(g as f32, k));
            v.push(-nudge32(g as f32, k));
        }
    }
    v.extend([f32::INFINITY, f32::NEG_INFINITY, f32::NAN, 0.0, -0.0]);
    while v.len() < count {
        let x = match rng.random_range(0..4) {
            0 => f32::from_bits(rng.random::<u32>()),
            1 => rng.random_range(-10.0..10.0),
            2 => rng.random_range(-5000.0..5000.0),
            _ => rng.random_range(-1e9..1e9),
        };
        v.push(x);
    }
    v
}

type F64Fn = fn(&[f64]) -> f64;
type F32Fn = fn(&[f32]) -> f32;

#[test]
fn c_kernels_and_operators_match_the_runtime_and_libm_bit_for_bit() {
    let f64_fns: Vec<(&str, usize, F64Fn)> = vec![
        ("csp_rt_kernel_exp", 1, |x| csp_runtime::kernels::exp(x[0])),
        ("csp_rt_kernel_tanh", 1, |x| {
            csp_runtime::kernels::tanh(x[0])
        }),
        ("csp_rt_libm_sin", 1, |x| <f64 as Real>::sin(x[0])),
        ("csp_rt_libm_cos", 1, |x| <f64 as Real>::cos(x[0])),
        ("csp_rt_libm_log", 1, |x| <f64 as Real>::ln(x[0])),
        ("csp_rt_tanh_f64", 1, |x| <_ as Real>::tanh(x[0])),
        ("csp_rt_sin_f64", 1, |x| Op::Sin.apply(x)),
        ("csp_rt_cos_f64", 1, |x| Op::Cos.apply(x)),
        ("csp_rt_exp_f64", 1, |x| Op::Exp.apply(x)),
        ("csp_rt_log_f64", 1, |x| Op::Log.apply(x)),
        ("csp_rt_mul_f64", 2, |x| Op::Mul.apply(x)),
        ("csp_rt_div_f64", 2, |x| Op::Div.apply(x)),
        ("csp_rt_cond_f64", 3, |x| Op::Cond.apply(x)),
    ];
    let f32_fns: Vec<(&str, usize, F32Fn)> = vec![
        ("csp_rt_kernel_expf", 1, |x| {
            csp_runtime::kernels::expf(x[0])
        }),
        ("csp_rt_kernel_tanhf", 1, |x| {
            csp_runtime::kernels::tanhf(x[0])
        }),
        ("csp_rt_kernel_sinf", 1, |x| {
            csp_runtime::kernels::sinf(x[0])
        }),
        ("csp_rt_kernel_cosf", 1, |x| {
            csp_runtime::kernels::cosf(x[0])
        }),
        ("csp_rt_libm_logf", 1, |x| <f32 as Real>::ln(x[0])),
        ("csp_rt_tanh_f32", 1, |x| <_ as Real>::tanh(x[0])),
        ("csp_rt_sin_f32", 1, |x| Op::Sin.apply(x)),
        ("csp_rt_cos_f32", 1, |x| Op::Cos.apply(x)),
        ("csp_rt_exp_f32", 1, |x| Op::Exp.apply(x)),
        ("csp_rt_log_f32", 1, |x| Op::Log.apply(x)),
        ("csp_rt_mul_f32", 2, |x| Op::Mul.apply(x)),
        ("csp_rt_div_f32", 2, |x| Op::Div.apply(x)),
        ("csp_rt_cond_f32", 3, |x| Op::Cond.apply(x)),
    ];
    let dir = check_dir().join("kernels");
    std::fs::create_dir_all(&dir).unwrap();
    let p = Policy {
        meta: Metadata::unbounded(1, 1),
        actions: vec![Expr::Var(0)],
    };
    std::fs::write(dir.join("k.h"), header(&p, "k")).unwrap();
    // The driver: function index, count, then the arguments; writes the results.
    let mut d = String::from(
        "#include <stdio.h>\n#include <stdint.h>\n#include \"k.h\"\n\n\
         static double a64[3][1 << 20], r64[1 << 20];\nstatic float a32[3][1 << 20], r32[1 << 20];\n\n\
         int main(void) {\n    uint32_t f, n, i, j;\n    while (fread(&f, 4, 1, stdin) == 1) {\n\
         \x20       if (fread(&n, 4, 1, stdin) != 1 || n > (1u << 20)) return 2;\n        switch (f) {\n",
    );
    let args = |arity: usize, c: &str| {
        (0..arity)
            .map(|j| format!("a{c}[{j}][i]"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    for (k, (name, arity, _)) in f64_fns.iter().enumerate() {
        let _ = writeln!(
            d,
            "        case {k}:\n            for (j = 0; j < {arity}; j++) if (fread(a64[j], 8, n, stdin) != n) return 2;\n\
             \x20           for (i = 0; i < n; i++) r64[i] = {name}({});\n            fwrite(r64, 8, n, stdout);\n            break;",
            args(*arity, "64")
        );
    }
    for (k, (name, arity, _)) in f32_fns.iter().enumerate() {
        let _ = writeln!(
            d,
            "        case {}:\n            for (j = 0; j < {arity}; j++) if (fread(a32[j], 4, n, stdin) != n) return 2;\n\
             \x20           for (i = 0; i < n; i++) r32[i] = {name}({});\n            fwrite(r32, 4, n, stdout);\n            break;",
            100 + k,
            args(*arity, "32")
        );
    }
    d.push_str("        default:\n            return 3;\n        }\n    }\n    return 0;\n}\n");

    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut input = Vec::new();
    let mut cases64 = Vec::new();
    for (k, (_, arity, _)) in f64_fns.iter().enumerate() {
        let cols: Vec<Vec<f64>> = (0..*arity)
            .map(|j| {
                let mut v = sweep64(&mut rng, 60_000);
                if j > 0 {
                    // Pair every value with others, not with itself.
                    v.rotate_left(j * 7919);
                }
                v
            })
            .collect();
        let n = cols[0].len();
        input.extend((k as u32).to_le_bytes());
        input.extend((n as u32).to_le_bytes());
        for c in &cols {
            for x in c {
                input.extend(x.to_le_bytes());
            }
        }
        cases64.push(cols);
    }
    let mut cases32 = Vec::new();
    for (k, (_, arity, _)) in f32_fns.iter().enumerate() {
        let cols: Vec<Vec<f32>> = (0..*arity)
            .map(|j| {
                let mut v = sweep32(&mut rng, 200_000);
                if j > 0 {
                    v.rotate_left(j * 7919);
                }
                v
            })
            .collect();
        let n = cols[0].len();
        input.extend((100 + k as u32).to_le_bytes());
        input.extend((n as u32).to_le_bytes());
        for c in &cols {
            for x in c {
                input.extend(x.to_le_bytes());
            }
        }
        cases32.push(cols);
    }

    for (label, cc, flags, ext) in configs() {
        let src = dir.join(format!("kernels.{ext}"));
        std::fs::write(&src, &d).unwrap();
        let exe = dir.join(format!("kernels-{}", label.replace([' ', '='], "_")));
        build(&cc, &flags, &src, &exe);
        let out = run(&exe, &input);
        let mut r = Reader(&out);
        for ((name, _, f), cols) in f64_fns.iter().zip(&cases64) {
            let mut bad = Vec::new();
            for i in 0..cols[0].len() {
                let x: Vec<f64> = cols.iter().map(|c| c[i]).collect();
                let (got, want) = (r.f64(), f(&x));
                if !same64(got, want) {
                    bad.push(format!(
                        "{x:?}: C {:#018x}, Rust {:#018x}",
                        got.to_bits(),
                        want.to_bits()
                    ));
                }
            }
            assert!(
                bad.is_empty(),
                "{label}: {name} differs on {} values, first {}",
                bad.len(),
                bad[0]
            );
        }
        for ((name, _, f), cols) in f32_fns.iter().zip(&cases32) {
            let mut bad = Vec::new();
            for i in 0..cols[0].len() {
                let x: Vec<f32> = cols.iter().map(|c| c[i]).collect();
                let (got, want) = (r.f32(), f(&x));
                if !same32(got, want) {
                    bad.push(format!(
                        "{x:?}: C {:#010x}, Rust {:#010x}",
                        got.to_bits(),
                        want.to_bits()
                    ));
                }
            }
            assert!(
                bad.is_empty(),
                "{label}: {name} differs on {} values, first {}",
                bad.len(),
                bad[0]
            );
        }
        assert!(r.0.is_empty(), "{label}: trailing output");
    }
}

/// The code outside comments and string literals.
fn code_only(h: &str) -> String {
    let mut out = String::new();
    let mut rest = h;
    while let Some(start) = rest.find(['/', '"']) {
        out.push_str(&rest[..start]);
        let tail = &rest[start..];
        if tail.starts_with("/*") {
            rest = &tail[tail.find("*/").unwrap() + 2..];
        } else if let Some(literal) = tail.strip_prefix('"') {
            rest = &literal[literal.find('"').unwrap() + 1..];
        } else {
            out.push('/');
            rest = &tail[1..];
        }
    }
    out.push_str(rest);
    out
}

#[test]
fn the_header_documents_the_policy_and_writes_every_constant_exactly() {
    let (_, p) = shipped()
        .into_iter()
        .find(|(name, _)| name.ends_with("test-task-00.json"))
        .unwrap();
    let h = header(&p, "cartpole");
    for want in [
        "#ifndef CARTPOLE_H\n#define CARTPOLE_H\n",
        "#define CARTPOLE_OBS_DIM 4\n",
        "#define CARTPOLE_ACTION_DIM 1\n",
        "#define CARTPOLE_OBS_NAMES {\"x\", \"x_dot\", \"theta\", \"theta_dot\"}\n",
        " * a0 = tanh(f0)\n * f0 = ",
        " * obs[2]  theta      in [-0.42, 0.42]\n",
        "static inline void cartpole_act(const double *obs, double *action) {",
        "static inline void cartpole_act_f32(const float *obs, float *action) {",
        "static inline void cartpole_pre_tanh(const double *obs, double *f) {",
        "#if !defined(FLT_EVAL_METHOD) || FLT_EVAL_METHOD != 0\n#error",
        "#pragma GCC optimize(\"fp-contract=off\")",
        "#endif /* CARTPOLE_H */\n",
    ] {
        assert!(h.contains(want), "missing {want:?} in\n{h}");
    }
    // Every number in the code is an integer or an exact hexadecimal float.
    let code = code_only(&h);
    let bytes = code.as_bytes();
    let mut i = 0;
    let mut numbers = 0;
    while i < bytes.len() {
        let ident = |b: u8| b.is_ascii_alphanumeric() || b == b'_';
        if bytes[i].is_ascii_digit() && (i == 0 || !ident(bytes[i - 1])) {
            let start = i;
            while i < bytes.len()
                && (ident(bytes[i])
                    || bytes[i] == b'.'
                    || (matches!(bytes[i], b'+' | b'-')
                        && matches!(bytes[i - 1], b'p' | b'P' | b'e' | b'E')))
            {
                i += 1;
            }
            let token = &code[start..i];
            let float = token.contains('.')
                || token.contains(['p', 'P'])
                || (!token.starts_with("0x") && token.contains(['e', 'E']));
            assert!(
                !float || token.starts_with("0x"),
                "decimal float literal {token}"
            );
            numbers += 1;
        } else {
            i += 1;
        }
    }
    assert!(numbers > 100, "{numbers}");
}

#[test]
fn headers_with_different_kernels_in_one_translation_unit_are_an_error() {
    let dir = check_dir().join("mix");
    std::fs::create_dir_all(&dir).unwrap();
    let p = &common::fixture_policies()[0];
    let a = header(p, "first");
    let b = header(p, "second");
    let id = a
        .lines()
        .find_map(|l| l.strip_prefix("#define CSP_RT_KERNELS "))
        .unwrap()
        .to_string();
    std::fs::write(dir.join("first.h"), &a).unwrap();
    std::fs::write(dir.join("second.h"), b.replace(&id, "0x00000000u")).unwrap();
    let src = dir.join("mix.c");
    std::fs::write(
        &src,
        "#include \"first.h\"\n#include \"second.h\"\nint main(void) { return 0; }\n",
    )
    .unwrap();
    let out = Command::new(compiler("cc", "gcc"))
        .args(["-std=c99", "-I"])
        .arg(&dir)
        .arg(&src)
        .arg("-o")
        .arg(dir.join("mix"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("different kernels"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The same kernels twice are fine.
    std::fs::write(dir.join("second.h"), &b).unwrap();
    build(
        &compiler("cc", "gcc"),
        &["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"],
        &src,
        &dir.join("mix"),
    );
}

#[test]
fn the_cli_prints_c_by_format_or_extension_with_a_prefix() {
    let exe = env!("CARGO_BIN_EXE_csp-export");
    let policy = root().join("examples/policies/cartpole/test-task-00.json");
    let by_format = Command::new(exe)
        .arg("--policy")
        .arg(&policy)
        .args(["--format", "c", "--c-prefix", "cartpole"])
        .output()
        .unwrap();
    assert!(
        by_format.status.success(),
        "{}",
        String::from_utf8_lossy(&by_format.stderr)
    );
    let text = String::from_utf8(by_format.stdout).unwrap();
    assert!(text.contains("static inline void cartpole_act(const double *obs, double *action)"));
    assert!(text.contains("#define CARTPOLE_OBS_DIM 4"));

    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("policy.h");
    let by_extension = Command::new(exe)
        .arg("--policy")
        .arg(&policy)
        .args(["--c-prefix", "cartpole", "-o"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(by_extension.status.success());
    assert_eq!(std::fs::read_to_string(&file).unwrap(), text);

    let default = Command::new(exe)
        .arg("--policy")
        .arg(&policy)
        .args(["--format", "c"])
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&default.stdout)
            .contains("csp_policy_act_f32(const float *obs, float *action)")
    );

    let bad = Command::new(exe)
        .arg("--policy")
        .arg(&policy)
        .args(["--format", "c", "--c-prefix", "Bad-Name"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--c-prefix"));

    let help = Command::new(exe).arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        help.contains("--c-prefix") && help.contains("header-only C99"),
        "{help}"
    );
}
