//! What the benchmarks compare, set up once and shared by `runtime.rs` (criterion) and
//! `ratios.rs` (a side-by-side table).
//!
//! Every contender evaluates the same three policies of `benches/policies/` on the same 64
//! observations (drawn once inside the observation bounds), one action vector per call:
//! - csp-runtime's compiled [`Program`] (f64 and f32) and its tree evaluator;
//! - fasteval, compiled, on the same formulas written with its built-in functions (below), with
//!   its fastest variables (`unsafe-vars`: pointers read directly) and with its safe namespace
//!   callback;
//! - a candle MLP of PEARL's actor size `(n + 5) -> 300 -> 300 -> 300 -> 2A`, batch 1.
//!
//! `setup` asserts that fasteval's numbers equal the runtime's (relative 1e-12: fasteval's `^`
//! and `log(e(), x)` round differently from libm's `exp` and `log`), so the comparison is of
//! the same computation.
#![allow(dead_code, reason = "each bench target uses a different part")]

use candle_core::{DType, Device, Tensor};
use candle_nn::{Linear, Module, VarBuilder, VarMap};
use csp_runtime::{Expr, Op, Policy, Program};
use fasteval::{Compiler, Evaler};
use std::cell::Cell;
use std::hint::black_box;

pub const POLICIES: [(&str, &str); 3] = [
    ("cartpole_10", include_str!("../policies/cartpole.csp")),
    ("hopper_60", include_str!("../policies/hopper.csp")),
    ("walker_200", include_str!("../policies/walker.csp")),
];

/// Number of distinct observations each contender cycles through.
pub const N_OBS: usize = 64;

/// A benchmarked policy, parsed, with its observations.
pub struct Case {
    pub name: &'static str,
    pub text: &'static str,
    pub json: String,
    pub policy: Policy,
    pub nodes: usize,
    /// `N_OBS` rows of `obs_dim` values.
    pub obs: Vec<Vec<f64>>,
}

pub fn cases() -> Vec<Case> {
    POLICIES
        .iter()
        .map(|&(name, text)| {
            let policy = Policy::parse(text).expect("benchmark policy parses");
            let mut rng = 0x9E37_79B9_7F4A_7C15u64;
            let obs = (0..N_OBS)
                .map(|_| {
                    (0..policy.obs_dim())
                        .map(|i| {
                            let u = next_uniform(&mut rng);
                            let (lo, hi) = (policy.meta.obs_low[i], policy.meta.obs_high[i]);
                            if lo.is_finite() && hi.is_finite() {
                                lo + u * (hi - lo)
                            } else {
                                4.0 * u - 2.0
                            }
                        })
                        .collect()
                })
                .collect();
            Case {
                name,
                text,
                json: policy.to_json(),
                nodes: policy.actions.iter().map(Expr::node_count).sum(),
                policy,
                obs,
            }
        })
        .collect()
}

/// xorshift64*, mapped to [0, 1).
fn next_uniform(s: &mut u64) -> f64 {
    *s ^= *s >> 12;
    *s ^= *s << 25;
    *s ^= *s >> 27;
    (s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
}

// ---------------------------------------------------------------------------------------------
// fasteval

/// The formula of `e` in fasteval's language, with the regularized operators spelled out with
/// its built-ins: `mul` as `min(max(a,-100),100)*min(max(b,-100),100)`, `div` as
/// `(b>=0.01)*a/max(b,0.01)` (0 below the guard, `a/b` above), `exp` as `e()^min(max(a,-10),4)`,
/// `log` as `log(e(),max(a,0.001))`, `cond` as `s*b+(1-s)*c` with `s = 1/(1+e()^(-a))` written
/// out twice (fasteval has no local bindings), and the linear combination in the tree's order.
pub fn fasteval_formula(e: &Expr) -> String {
    let c = |x: f64| format!("({x:e})");
    match e {
        Expr::Const(x) => c(*x),
        Expr::Var(i) => format!("x{i}"),
        Expr::Linear { terms, bias } => {
            let mut s = format!("({}", c(*bias));
            for (w, t) in terms {
                s.push_str(&format!("+{}*{}", c(*w), fasteval_formula(t)));
            }
            s.push(')');
            s
        }
        Expr::Product(a, b) => format!("({}*{})", fasteval_formula(a), fasteval_formula(b)),
        Expr::Quotient(a, b) => format!("({}/{})", fasteval_formula(a), fasteval_formula(b)),
        Expr::Call(op, args) => {
            let a: Vec<String> = args.iter().map(fasteval_formula).collect();
            match op {
                Op::Mul => format!("(min(max({},-100),100)*min(max({},-100),100))", a[0], a[1]),
                Op::Div => format!("(({b}>=0.01)*{a}/max({b},0.01))", a = a[0], b = a[1]),
                Op::Exp => format!("(e()^min(max({},-10),4))", a[0]),
                Op::Log => format!("log(e(),max({},0.001))", a[0]),
                Op::Sin => format!("sin({})", a[0]),
                Op::Cos => format!("cos({})", a[0]),
                Op::Id => format!("({})", a[0]),
                Op::Cond => {
                    let s = format!("(1/(1+e()^(-{})))", a[0]);
                    format!("({s}*{}+(1-{s})*{})", a[1], a[2])
                }
            }
        }
    }
}

/// The action formula with its output transform.
fn fasteval_action(e: &Expr, low: f64, high: f64) -> String {
    let t = format!("tanh({})", fasteval_formula(e));
    if low == -1.0 && high == 1.0 {
        t
    } else {
        format!("(({low:e})+({t}+1)*0.5*(({high:e})-({low:e})))")
    }
}

/// A policy compiled by fasteval: one slab and instruction per action.
pub struct Fasteval {
    actions: Vec<(fasteval::Slab, fasteval::Instruction)>,
    /// The variables the `unsafe-vars` instructions read through pointers (`None` for the
    /// namespace variant).
    vars: Option<Box<[Cell<f64>]>>,
}

impl Fasteval {
    /// `unsafe_vars`: compile the variables as pointers into `vars` (fasteval's fastest form)
    /// instead of looking them up by name through a callback at each evaluation.
    pub fn new(p: &Policy, unsafe_vars: bool) -> Self {
        let mut parser = fasteval::Parser::new();
        parser.expr_len_limit = 1 << 20;
        parser.expr_depth_limit = 1 << 10;
        let vars: Option<Box<[Cell<f64>]>> =
            unsafe_vars.then(|| (0..p.obs_dim()).map(|_| Cell::new(0.0)).collect());
        let actions = p
            .actions
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let text = fasteval_action(e, p.meta.action_low[i], p.meta.action_high[i]);
                let mut slab = fasteval::Slab::with_capacity(4096);
                if let Some(vars) = &vars {
                    for (k, v) in vars.iter().enumerate() {
                        // SAFETY: `vars` is boxed and lives as long as the instructions that
                        // read through these pointers (both are fields of `self`); values are
                        // only written through the `Cell`s between evaluations, as fasteval's
                        // documentation prescribes for unsafe variables.
                        unsafe { slab.ps.add_unsafe_var(format!("x{k}"), &*v.as_ptr()) };
                    }
                }
                let instr = parser
                    .parse(&text, &mut slab.ps)
                    .expect("fasteval parses the formula")
                    .from(&slab.ps)
                    .compile(&slab.ps, &mut slab.cs);
                (slab, instr)
            })
            .collect();
        Self { actions, vars }
    }

    pub fn act(&mut self, obs: &[f64], out: &mut [f64]) {
        match &self.vars {
            Some(vars) => {
                for (v, &o) in vars.iter().zip(obs) {
                    v.set(o);
                }
                let mut ns = fasteval::EmptyNamespace;
                for ((slab, instr), o) in self.actions.iter().zip(out.iter_mut()) {
                    *o = instr.eval(slab, &mut ns).unwrap_or(f64::NAN);
                }
            }
            None => {
                let mut ns = |name: &str, _args: Vec<f64>| -> Option<f64> {
                    let i: usize = name.strip_prefix('x')?.parse().ok()?;
                    obs.get(i).copied()
                };
                for ((slab, instr), o) in self.actions.iter().zip(out.iter_mut()) {
                    *o = instr.eval(slab, &mut ns).unwrap_or(f64::NAN);
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// candle MLP

/// PEARL's actor: `(n + 5) -> 300 -> 300 -> 300 -> 2A`, ReLU, f32, random weights.
pub struct Mlp {
    layers: Vec<Linear>,
    input: Vec<f32>,
    n_actions: usize,
}

impl Mlp {
    pub fn new(obs_dim: usize, n_actions: usize) -> Self {
        let vm = VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
        let sizes = [obs_dim + 5, 300, 300, 300, 2 * n_actions];
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(k, w)| candle_nn::linear(w[0], w[1], vb.pp(format!("l{k}"))).unwrap())
            .collect();
        Self {
            layers,
            input: vec![0.1; obs_dim + 5],
            n_actions,
        }
    }

    /// The mean action (tanh of the first half of the output) for `obs` and a fixed z.
    pub fn act(&mut self, obs: &[f64], out: &mut [f64]) {
        for (slot, &o) in self.input.iter_mut().zip(obs) {
            *slot = o as f32;
        }
        let mut h = Tensor::from_slice(&self.input, (1, self.input.len()), &Device::Cpu).unwrap();
        for (k, l) in self.layers.iter().enumerate() {
            h = l.forward(&h).unwrap();
            if k + 1 < self.layers.len() {
                h = h.relu().unwrap();
            }
        }
        let v = h.to_vec2::<f32>().unwrap();
        for (o, m) in out.iter_mut().zip(&v[0][..self.n_actions]) {
            *o = f64::from(m.tanh());
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Contenders

/// One way of computing an action vector: each call evaluates the next observation.
pub struct Contender {
    pub name: &'static str,
    /// States one call evaluates (times are reported per state).
    pub states: usize,
    pub run: Box<dyn FnMut()>,
}

/// Cycles through the observations of a case.
fn cycling<T: Copy + Default + 'static>(
    rows: Vec<Vec<T>>,
    n_out: usize,
    mut f: impl FnMut(&[T], &mut [T]) + 'static,
) -> Box<dyn FnMut()> {
    let mut i = 0;
    let mut out = vec![T::default(); n_out];
    Box::new(move || {
        i = (i + 1) % rows.len();
        f(black_box(&rows[i]), &mut out);
        black_box(&out);
    })
}

/// The evaluation contenders for one case, after checking that they agree.
pub fn eval_contenders(case: &Case, with_mlp: bool) -> Vec<Contender> {
    let p = &case.policy;
    let a = p.action_dim();
    check_agreement(case);
    let rows32: Vec<Vec<f32>> = case
        .obs
        .iter()
        .map(|r| r.iter().map(|&v| v as f32).collect())
        .collect();
    let mut v = Vec::new();
    let mut prog64: Program<f64> = p.compile().unwrap();
    v.push(Contender {
        name: "csp compiled f64",
        states: 1,
        run: cycling(case.obs.clone(), a, move |o, out| prog64.act(o, out)),
    });
    let mut prog32: Program<f32> = p.compile().unwrap();
    v.push(Contender {
        name: "csp compiled f32",
        states: 1,
        run: cycling(rows32, a, move |o, out| prog32.act(o, out)),
    });
    let flat32: Vec<f32> = case.obs.concat().iter().map(|&v| v as f32).collect();
    let mut batch32: Program<f32> = p.compile().unwrap();
    let mut batch_out = vec![0.0f32; N_OBS * a];
    v.push(Contender {
        name: "csp compiled f32, batch of 64",
        states: N_OBS,
        run: Box::new(move || {
            batch32.act_batch(black_box(&flat32), &mut batch_out);
            black_box(&batch_out);
        }),
    });
    let tree = p.clone();
    v.push(Contender {
        name: "csp tree f64",
        states: 1,
        run: cycling(case.obs.clone(), a, move |o, out| {
            tree.act_reference(o, out)
        }),
    });
    let mut fe_unsafe = Fasteval::new(p, true);
    v.push(Contender {
        name: "fasteval compiled (unsafe-vars)",
        states: 1,
        run: cycling(case.obs.clone(), a, move |o, out| fe_unsafe.act(o, out)),
    });
    let mut fe_ns = Fasteval::new(p, false);
    v.push(Contender {
        name: "fasteval compiled (namespace)",
        states: 1,
        run: cycling(case.obs.clone(), a, move |o, out| fe_ns.act(o, out)),
    });
    if with_mlp {
        let mut mlp = Mlp::new(p.obs_dim(), a);
        v.push(Contender {
            name: "candle MLP batch 1",
            states: 1,
            run: cycling(case.obs.clone(), a, move |o, out| mlp.act(o, out)),
        });
    }
    v
}

/// Panics unless every evaluator gives the runtime's actions on every observation.
pub fn check_agreement(case: &Case) {
    let p = &case.policy;
    let a = p.action_dim();
    let mut prog64: Program<f64> = p.compile().unwrap();
    let mut prog32: Program<f32> = p.compile().unwrap();
    let mut fe = [Fasteval::new(p, true), Fasteval::new(p, false)];
    for obs in &case.obs {
        let mut want = vec![0.0; a];
        p.act_reference(obs, &mut want);
        let mut got = vec![0.0; a];
        prog64.act(obs, &mut got);
        assert_eq!(got, want, "compiled f64 differs from the tree");
        for f in &mut fe {
            f.act(obs, &mut got);
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    (g - w).abs() <= 1e-12 * w.abs().max(1.0),
                    "{}: fasteval {g} vs runtime {w}",
                    case.name
                );
            }
        }
        let o32: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
        let mut g32 = vec![0.0f32; a];
        prog32.act(&o32, &mut g32);
        for (g, w) in g32.iter().zip(&want) {
            assert!(
                (f64::from(*g) - w).abs() < 1e-4,
                "{}: f32 {g} vs {w}",
                case.name
            );
        }
    }
}
