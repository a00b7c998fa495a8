//! Inference cost of one decision (one state in, every action out), CSP against PEARL, per
//! family, side by side in one criterion run:
//!
//! ```text
//! cargo bench --bench inference          # everything, then the ratios; writes results/inference.csv
//! cargo bench --bench inference -- cartpole   # a criterion filter (the CSV is then not written)
//! ```
//!
//! For every family in `results/policies/mod.rs` (one exported CSP policy of a finished run
//! per family, written by `csp-results`):
//!
//! * `csp-runtime-f32`, `csp-runtime-f64`: the policy's JSON through csp-runtime, compiled to
//!   a `Program<T>`, `Program::act` per state;
//! * `csp-rust-f32`, `csp-rust-f64`: csp-export's generated Rust for the same policy,
//!   compiled into this benchmark (`policy_f32` / `policy_f64`);
//! * `pearl-candle-1thread`, `pearl-candle-2threads`: PEARL's actor `(n + latent) -> 300 ->
//!   300 -> 300 -> 2A` as csp-train builds and runs it in candle (`MlpActor`, its `Mlp`
//!   forward, the mean head's tanh), batch 1: the observation and z go in as a tensor and the
//!   action comes back as a `Vec`, as a controller would call it. Sizes (latent dimension,
//!   hidden layers) are the family's CPU-setting configuration; the weights are csp-train's
//!   initialisation (a dense product costs the same whatever the values).
//!
//! Thread counts: candle reads `RAYON_NUM_THREADS` on every matrix product, so the process
//! runs everything with 1 and then starts itself again with 2 for the last variant
//! (`CSP_INFERENCE_CHILD=1`). Afterwards it reads criterion's estimates of this run
//! (`target/criterion/<family>/<variant>/new/estimates.json`), prints the medians with ratios,
//! and, when every variant of every family was measured, writes them to
//! `results/inference.csv` for the table (`src/results/inference.rs` is the format).
//!
//! Before timing, each family's generated Rust is checked against csp-runtime's programs on
//! the benchmark states (bit for bit, as csp-export guarantees): stale files fail loudly.

#[path = "../results/policies/mod.rs"]
mod policies;

#[expect(
    dead_code,
    reason = "the benchmark writes the CSV; reading it is csp-results'"
)]
#[path = "../src/results/inference.rs"]
mod inference;

use candle_core::{Device, Tensor};
use criterion::Criterion;
use csp_runtime::{Policy, Program};
use csp_train::actor::MlpActor;
use csp_train::config::{Setting, family_defaults};
use csp_train::params::ParamStore;
use inference::{Timing, VARIANTS};
use policies::{GeneratedPolicy, POLICIES};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Set in the child process that measures the 2-thread variant.
const CHILD_ENV: &str = "CSP_INFERENCE_CHILD";
/// States cycled through per family.
const STATES: usize = 64;

/// PEARL's actor at one family's sizes.
struct Pearl {
    actor: MlpActor,
    input: Vec<f32>,
    latent: usize,
    device: Device,
}

impl Pearl {
    fn new(family: &str, obs_dim: usize, action_dim: usize) -> Pearl {
        let cfg = family_defaults(family, Setting::Cpu).expect("a registry family");
        let device = Device::Cpu;
        let mut ps = ParamStore::new(&device);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let latent = cfg.latent_dim;
        let actor = MlpActor::new(
            &mut ps,
            obs_dim,
            action_dim,
            latent,
            &cfg.mlp_hidden,
            &mut rng,
        )
        .expect("PEARL actor");
        Pearl {
            actor,
            input: vec![0.1; obs_dim + latent],
            latent,
            device,
        }
    }

    /// One decision: `[obs, z]` in, `tanh(mean)` out.
    fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        let n = obs.len();
        self.input[..n].copy_from_slice(obs);
        let x = Tensor::from_slice(&self.input, (1, n + self.latent), &self.device).unwrap();
        let out = self.actor.mlp.forward(&x, false).unwrap();
        let a = action.len();
        let mean = out.narrow(1, 0, a).unwrap().tanh().unwrap();
        let v = mean.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        action.copy_from_slice(&v);
    }
}

/// Everything one family's benchmarks need.
struct Case {
    generated: &'static GeneratedPolicy,
    f32: Program<f32>,
    f64: Program<f64>,
    states64: Vec<Vec<f64>>,
    states32: Vec<Vec<f32>>,
    action_dim: usize,
    pearl: Pearl,
}

/// States inside the policy's observation bounds (half their range around the centre where
/// finite, uniform in [-1, 1] where not).
fn states(p: &Policy, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..STATES)
        .map(|_| {
            (0..p.obs_dim())
                .map(|i| {
                    let (lo, hi) = (p.meta.obs_low[i], p.meta.obs_high[i]);
                    if lo.is_finite() && hi.is_finite() {
                        let c = 0.5 * (lo + hi);
                        let r = 0.25 * (hi - lo);
                        rng.random_range(c - r..=c + r)
                    } else {
                        rng.random_range(-1.0..=1.0)
                    }
                })
                .collect()
        })
        .collect()
}

fn case(g: &'static GeneratedPolicy) -> Case {
    let policy = Policy::from_json(g.json)
        .unwrap_or_else(|e| panic!("results/policies/{}.json: {e}", g.family));
    let f32 = policy.compile::<f32>().expect("compiles");
    let f64 = policy.compile::<f64>().expect("compiles");
    let states64 = states(&policy, 1);
    let states32: Vec<Vec<f32>> = states64
        .iter()
        .map(|s| s.iter().map(|&v| v as f32).collect())
        .collect();
    let a = policy.action_dim();
    let mut c = Case {
        generated: g,
        f32,
        f64,
        states64,
        states32,
        action_dim: a,
        pearl: Pearl::new(g.family, policy.obs_dim(), a),
    };
    // The generated code and the runtime are the same policy, bit for bit.
    let (mut x, mut y) = (vec![0.0f64; a], vec![0.0f64; a]);
    let (mut u, mut v) = (vec![0.0f32; a], vec![0.0f32; a]);
    for k in 0..STATES {
        c.f64.act(&c.states64[k], &mut x);
        (g.policy_f64)(&c.states64[k], &mut y);
        c.f32.act(&c.states32[k], &mut u);
        (g.policy_f32)(&c.states32[k], &mut v);
        let same64 = x.iter().zip(&y).all(|(p, q)| p.to_bits() == q.to_bits());
        let same32 = u.iter().zip(&v).all(|(p, q)| p.to_bits() == q.to_bits());
        assert!(
            same64 && same32,
            "results/policies/{f}.rs and {f}.json disagree at state {:?} ({x:?} / {y:?}, \
             {u:?} / {v:?}): regenerate them with csp-results",
            c.states64[k],
            f = g.family
        );
    }
    c
}

fn bench_one_thread(c: &mut Criterion, cases: &mut [Case]) {
    for case in cases.iter_mut() {
        let a = case.action_dim;
        let mut g = c.benchmark_group(case.generated.family);
        let (s32, s64) = (&case.states32, &case.states64);
        let mut out32 = vec![0.0f32; a];
        let mut out64 = vec![0.0f64; a];
        let mut k = 0usize;
        let prog32 = &mut case.f32;
        g.bench_function("csp-runtime-f32", |b| {
            b.iter(|| {
                k = (k + 1) % STATES;
                prog32.act(black_box(&s32[k]), &mut out32);
                black_box(&out32);
            })
        });
        let prog64 = &mut case.f64;
        g.bench_function("csp-runtime-f64", |b| {
            b.iter(|| {
                k = (k + 1) % STATES;
                prog64.act(black_box(&s64[k]), &mut out64);
                black_box(&out64);
            })
        });
        let gen32 = case.generated.policy_f32;
        g.bench_function("csp-rust-f32", |b| {
            b.iter(|| {
                k = (k + 1) % STATES;
                gen32(black_box(&s32[k]), &mut out32);
                black_box(&out32);
            })
        });
        let gen64 = case.generated.policy_f64;
        g.bench_function("csp-rust-f64", |b| {
            b.iter(|| {
                k = (k + 1) % STATES;
                gen64(black_box(&s64[k]), &mut out64);
                black_box(&out64);
            })
        });
        let pearl = &mut case.pearl;
        g.bench_function("pearl-candle-1thread", |b| {
            b.iter(|| {
                k = (k + 1) % STATES;
                pearl.act(black_box(&s32[k]), &mut out32);
                black_box(&out32);
            })
        });
        g.finish();
    }
}

fn bench_two_threads(c: &mut Criterion, cases: &mut [Case]) {
    for case in cases.iter_mut() {
        let mut g = c.benchmark_group(case.generated.family);
        let s32 = &case.states32;
        let mut out32 = vec![0.0f32; case.action_dim];
        let mut k = 0usize;
        let pearl = &mut case.pearl;
        g.bench_function("pearl-candle-2threads", |b| {
            b.iter(|| {
                k = (k + 1) % STATES;
                pearl.act(black_box(&s32[k]), &mut out32);
                black_box(&out32);
            })
        });
        g.finish();
    }
}

/// Criterion's output directory: `target/criterion` of this workspace.
fn criterion_dir() -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(t) => PathBuf::from(t).join("criterion"),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/criterion"),
    }
}

/// Criterion's median estimate of `family/variant` and its confidence interval, if this run
/// (started at `since`) wrote it.
fn estimate(family: &str, variant: &str, since: SystemTime) -> Option<Timing> {
    let path = criterion_dir()
        .join(family)
        .join(variant)
        .join("new/estimates.json");
    let modified = std::fs::metadata(&path).ok()?.modified().ok()?;
    if modified < since {
        return None;
    }
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).ok()?).ok()?;
    let m = &v["median"];
    Some(Timing {
        family: family.to_string(),
        variant: variant.to_string(),
        median_ns: m["point_estimate"].as_f64()?,
        low_ns: m["confidence_interval"]["lower_bound"].as_f64()?,
        high_ns: m["confidence_interval"]["upper_bound"].as_f64()?,
    })
}

fn fmt_ns(v: f64) -> String {
    if v >= 1e6 {
        format!("{:.2} ms", v / 1e6)
    } else if v >= 1e3 {
        format!("{:.2} µs", v / 1e3)
    } else {
        format!("{v:.1} ns")
    }
}

/// Prints the medians and ratios of this run; returns every timing found.
fn report(cases: &[Case], since: SystemTime) -> (Vec<Timing>, bool) {
    let mut all = Vec::new();
    let mut complete = true;
    println!(
        "\ninference per decision, criterion medians of this run (one state -> every action):"
    );
    for case in cases {
        let family = case.generated.family;
        let found: Vec<Option<Timing>> = VARIANTS
            .iter()
            .map(|(v, _)| estimate(family, v, since))
            .collect();
        let get = |v: &str| {
            let i = VARIANTS.iter().position(|(n, _)| *n == v)?;
            found[i].as_ref().map(|t| t.median_ns)
        };
        println!(
            "\n{family}: policy of {} test task {}, {} FLOPs per decision",
            case.generated.run, case.generated.test_task, case.generated.flops
        );
        let fastest = found
            .iter()
            .flatten()
            .map(|t| t.median_ns)
            .fold(f64::INFINITY, f64::min);
        for ((v, what), t) in VARIANTS.iter().zip(&found) {
            match t {
                Some(t) => println!(
                    "  {v:<22} {:>10}  ({:.1}x the fastest)  {what}",
                    fmt_ns(t.median_ns),
                    t.median_ns / fastest
                ),
                None => {
                    complete = false;
                    println!("  {v:<22} {:>10}  (not measured in this run)", "-");
                }
            }
        }
        let ratio = |a: &str, b: &str| match (get(a), get(b)) {
            (Some(x), Some(y)) => format!("{:.0}x", x / y),
            _ => "-".into(),
        };
        println!(
            "  PEARL 1 thread / CSP runtime f32: {}; / generated Rust f32: {}; PEARL 2 threads / \
             1 thread: {}; runtime f32 / generated Rust f32: {}",
            ratio("pearl-candle-1thread", "csp-runtime-f32"),
            ratio("pearl-candle-1thread", "csp-rust-f32"),
            match (get("pearl-candle-2threads"), get("pearl-candle-1thread")) {
                (Some(x), Some(y)) => format!("{:.2}", x / y),
                _ => "-".into(),
            },
            match (get("csp-runtime-f32"), get("csp-rust-f32")) {
                (Some(x), Some(y)) => format!("{:.2}", x / y),
                _ => "-".into(),
            },
        );
        all.extend(found.into_iter().flatten());
    }
    (all, complete)
}

fn write_csv(path: &Path, rows: &[Timing]) -> std::io::Result<()> {
    let tmp = path.with_extension("csv.tmp");
    std::fs::write(&tmp, inference::to_csv(rows))?;
    std::fs::rename(&tmp, path)
}

fn main() {
    let child = std::env::var_os(CHILD_ENV).is_some();
    if !child {
        // SAFETY: first thing in `main`, before any other thread exists, so nothing reads the
        // environment concurrently. candle reads RAYON_NUM_THREADS on every matrix product.
        unsafe {
            std::env::set_var("RAYON_NUM_THREADS", "1");
            std::env::set_var("CANDLE_NUM_THREADS", "1");
        }
    }
    let since = SystemTime::now();
    let mut cases: Vec<Case> = POLICIES.iter().map(case).collect();
    if cases.is_empty() {
        println!(
            "results/policies/mod.rs lists no exported policy yet: run `cargo run --release \
             --features mujoco --bin csp-results -- runs/matrix --out results/` first"
        );
        return;
    }
    let mut c = Criterion::default()
        .output_directory(&criterion_dir())
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    if child {
        bench_two_threads(&mut c, &mut cases);
        c.final_summary();
        return;
    }
    bench_one_thread(&mut c, &mut cases);
    c.final_summary();
    let exe = std::env::current_exe().expect("the benchmark's own path");
    let status = std::process::Command::new(exe)
        .args(std::env::args_os().skip(1))
        .env(CHILD_ENV, "1")
        .env("RAYON_NUM_THREADS", "2")
        .env("CANDLE_NUM_THREADS", "1")
        .status()
        .expect("starting the 2-thread run");
    assert!(status.success(), "the 2-thread run failed: {status}");
    let (rows, complete) = report(&cases, since);
    let csv = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("results/inference.csv");
    if complete {
        write_csv(&csv, &rows).unwrap_or_else(|e| panic!("writing {}: {e}", csv.display()));
        println!("\nwrote {}", csv.display());
    } else {
        println!(
            "\n{} not written: not every variant of every family was measured in this run \
             (a filter, or criterion's test mode)",
            csv.display()
        );
    }
}
