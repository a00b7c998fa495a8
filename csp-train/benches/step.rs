//! Speed benchmark: milliseconds per gradient step and environment steps per second.
//!
//! ```text
//! cargo bench -p csp-train --bench step            # both thread counts (re-runs itself)
//! RAYON_NUM_THREADS=1 cargo bench -p csp-train --bench step -- --child
//! ```
//!
//! Gradient steps use the paper's network sizes (critics 300-300-300, encoder 200-200-200,
//! generator 64-64), meta-batch 10 x 256 transitions, context 100, architecture A, on random
//! replay data, for the cart-pole (obs 4, action 1) and hopper (obs 11, action 3) sizes, plus
//! the cart-pole CPU setting. The PyTorch reference (the authors' code, measured on the project's
//! 2-core machine with the authors' code) is printed alongside as a ratio. Collection speed is
//! the real collector with an untrained CSP policy on cart-pole and lunar lander.
//!
//! Elementwise candle ops are kept single-threaded (`CANDLE_NUM_THREADS=1`, set for the
//! child): candle's spinning barrier pool costs more than it saves on these sizes, badly so
//! on a shared, loaded machine. Matrix products use `RAYON_NUM_THREADS` threads.

use anyhow::Result;
use candle_core::{Device, Tensor};
use csp_envs::EnvSpec;
use csp_train::config::{
    ConfigOverrides, PolicyKind, Setting, TrainConfig, family_defaults, resolve,
};
use csp_train::nets::actor::Actor;
use csp_train::nets::noise::Noise;
use csp_train::rollout::collect::{TaskBuffers, ZSource, collect};
use csp_train::sac::learner::Learner;
use csp_train::sac::phase_times::PhaseTimes;
use csp_train::sac::schedule;
use csp_train::sac::step::{StepBatch, StepParams};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// The allocator of the `csp-train` binary, so the bench times what runs
/// (`csp_train::support::allocator`).
#[global_allocator]
static ALLOCATOR: csp_train::support::allocator::Allocator =
    csp_train::support::allocator::Allocator;

/// PyTorch ms per step (1 thread, 2 threads) of the authors' code, measured once.
const TORCH_CARTPOLE: (f64, f64) = (282.0, 212.0);
const TORCH_HOPPER: (f64, f64) = (609.0, 399.0);

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

/// Median ms per gradient step of `cfg` at sizes `obs`/`act`, and the phase profile.
/// The task set of a bench on random replay data (its encoder context needs none).
fn no_tasks() -> csp_envs::TaskSet {
    csp_envs::TaskSet {
        train: Vec::new(),
        test: Vec::new(),
    }
}

fn bench_steps(
    cfg: &TrainConfig,
    obs: usize,
    act: usize,
    steps: usize,
) -> Result<(f64, PhaseTimes, Flops)> {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut learner = Learner::new(
        cfg,
        &EnvSpec::unbounded("bench", obs, act),
        &no_tasks(),
        &dev,
        &mut rng,
    )?;
    let flops = step_flops(cfg, &learner, obs, act);
    let buffers = TaskBuffers::random(cfg.meta_batch.max(10), obs, act, 1000, &mut rng);
    let layout = learner.policy.encoder.as_ref().map(|e| e.layout());
    let params = StepParams::from_config(cfg);
    let sched = schedule::at(
        5,
        cfg.schedule_iterations,
        cfg.temperature_target,
        cfg.l0_target_ratio,
    );
    let mut noise_rng = ChaCha8Rng::seed_from_u64(1);
    let mut times = Vec::new();
    for k in 0..steps + 3 {
        let batch = StepBatch::sample(
            &buffers,
            cfg.meta_batch,
            cfg.batch_size,
            cfg.context_draw(),
            layout,
            &mut rng,
            &dev,
        )?;
        if k == 3 {
            learner.timer = Some(PhaseTimes::default());
        }
        let t0 = Instant::now();
        let mut noise = Noise {
            rng: &mut noise_rng,
            device: &dev,
        };
        learner.train_step(&batch, &params, sched, &mut noise)?;
        if k >= 3 {
            times.push(t0.elapsed().as_secs_f64() * 1000.0);
        }
    }
    let profile = learner.timer.take().unwrap_or_default();
    Ok((median(&mut times), profile, flops))
}

/// Floating-point work of one gradient step, per phase, counted from the model's sizes:
/// matrix products exactly (`2 m k n` each; a backward pass through a layer is its input's
/// and its weights' gradients, twice the forward), element-wise work as one operation per
/// element and step (bias, activation, mask, Adam's ten or so per parameter), which is the
/// part that is approximate. The phases are those of `phase_times::PhaseTimes`.
#[derive(Default)]
struct Flops {
    phases: Vec<(&'static str, f64)>,
}

impl Flops {
    fn add(&mut self, phase: &'static str, flops: f64) {
        match self.phases.iter_mut().find(|(p, _)| *p == phase) {
            Some((_, f)) => *f += flops,
            None => self.phases.push((phase, flops)),
        }
    }

    fn get(&self, phase: &str) -> f64 {
        self.phases
            .iter()
            .find(|(p, _)| *p == phase)
            .map_or(0.0, |(_, f)| *f)
    }
}

/// Forward FLOPs of an MLP with layer widths `widths` on `rows` rows: its products plus a
/// bias and an activation per hidden or output element.
fn mlp_forward(rows: usize, widths: &[usize]) -> f64 {
    widths
        .windows(2)
        .map(|w| (2 * rows * w[0] * w[1] + 2 * rows * w[1]) as f64)
        .sum()
}

fn widths(input: usize, hidden: &[usize], output: usize) -> Vec<usize> {
    let mut w = vec![input];
    w.extend_from_slice(hidden);
    w.push(output);
    w
}

/// Adam's element-wise operations per parameter and step (two moments, bias corrections,
/// the square root, the update).
const ADAM_OPS: f64 = 12.0;

fn step_flops(cfg: &TrainConfig, learner: &Learner, obs: usize, act: usize) -> Flops {
    let (t, b, c) = (cfg.meta_batch, cfg.batch_size, cfg.context_size);
    let l = cfg.latent_dim;
    let rows = t * b;
    let critic = widths(obs + act + l, &cfg.critic_hidden, 1);
    let critic_params: usize = critic.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
    let mut f = Flops::default();
    // The actor's forward FLOPs on `rows` states with `samples` masks per task, and its
    // parameter count.
    let (actor_forward, samples, actor_params): (Box<dyn Fn(usize) -> f64>, usize, usize) =
        match &learner.policy.actor {
            Actor::Symbolic(sym) => {
                let arch = sym.net.arch();
                let (nw, nb) = (arch.n_weights(), arch.n_biases());
                let ops: usize = arch.layers().iter().map(Vec::len).sum();
                let std_w = widths(obs + l, &cfg.std_hidden, act);
                let gen_w = |out| widths(l, &cfg.generator_hidden, out);
                let gen_params: usize = [nw, nb, nw]
                    .iter()
                    .map(|&o| {
                        gen_w(o)
                            .windows(2)
                            .map(|w| w[0] * w[1] + w[1])
                            .sum::<usize>()
                    })
                    .sum::<usize>()
                    * act;
                let std_params: usize = std_w.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
                let s = cfg.mask_samples;
                let fwd = move |samples: usize| {
                    let groups = samples * t * act;
                    // generator and selector: one MLP per action dimension on T rows
                    let generator = act as f64
                        * (mlp_forward(t, &gen_w(nw)) * 2.0 + mlp_forward(t, &gen_w(nb)));
                    // masks (noise, sigmoid, product) and the network: a multiply-add per
                    // weight and an operation per operator, per state
                    let masks = (groups * nw * 4) as f64;
                    let network = (groups * b * (2 * nw + nb + 4 * ops)) as f64;
                    // the std network on every state once, the tanh-Gaussian per action
                    let std = mlp_forward(rows, &std_w) + (samples * rows * act * 12) as f64;
                    generator + masks + network + std
                };
                (Box::new(fwd), s, gen_params + std_params)
            }
            Actor::Mlp(_) => {
                let w = widths(obs + l, &cfg.mlp_hidden, 2 * act);
                let p: usize = w.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
                let fwd = move |_| mlp_forward(rows, &w) + (rows * act * 12) as f64;
                (Box::new(fwd), 1, p)
            }
        };
    if let Some(enc) = &learner.policy.encoder {
        let w = widths(enc.layout().width(), &cfg.encoder_hidden, 2 * l);
        let p: usize = w.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
        let fwd = mlp_forward(t * c, &w);
        f.add("encoder forward", fwd);
        f.add(
            "actor backward | encoder backward+adam",
            2.0 * fwd + ADAM_OPS * p as f64,
        );
    }
    let critic_fwd = |r: usize| mlp_forward(r, &critic);
    // target actions, both target critics; both critics' taped forward pass
    f.add(
        "target | critic forward",
        actor_forward(1) + 4.0 * critic_fwd(rows),
    );
    f.add(
        "critic backward | actor forward",
        4.0 * critic_fwd(rows) + actor_forward(samples),
    );
    f.add(
        "critic adam+target update",
        2.0 * (ADAM_OPS + 3.0) * critic_params as f64,
    );
    // both critics on every sampled action, the input gradient through one of them per row
    f.add("dQ/da", 3.0 * critic_fwd(samples * rows));
    f.add(
        "actor backward | encoder backward+adam",
        2.0 * actor_forward(samples),
    );
    f.add("actor adam", ADAM_OPS * actor_params as f64);
    f
}

/// candle's single-product rate here, now: a critic's hidden layer on the CPU setting's
/// meta-batch (`[1280 x 128] x [128 x 128]`), median of 200 products, in FLOP/s.
fn matmul_rate() -> Result<f64> {
    let dev = Device::Cpu;
    let (m, k, n) = (1280, 128, 128);
    let a = Tensor::randn(0f32, 1.0, (m, k), &dev)?;
    let w = Tensor::randn(0f32, 1.0, (k, n), &dev)?;
    let mut times = Vec::new();
    for _ in 0..200 {
        let t0 = Instant::now();
        let y = a.matmul(&w)?;
        std::hint::black_box(y);
        times.push(t0.elapsed().as_secs_f64());
    }
    Ok((2 * m * k * n) as f64 / median(&mut times))
}

fn collection_speed(family: &str) -> Result<f64> {
    let fam = csp_envs::family(family)?;
    let spec = fam.spec();
    let mut cfg = family_defaults(family, Setting::Cpu)?;
    cfg.seed = 0;
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let tasks = fam.sample_tasks(0);
    let learner = Learner::new(&cfg, &spec, &tasks, &dev, &mut rng)?;
    let mut env = fam.make_env()?;
    env.set_task(&tasks.train[0])?;
    let mut buffers = TaskBuffers::new(1, spec.obs_dim, spec.action_dim, 100_000);
    let t0 = Instant::now();
    let mut steps = 0;
    while t0.elapsed().as_secs_f64() < 2.0 {
        let c = collect(
            &learner.policy,
            env.as_mut(),
            &mut buffers,
            0,
            2000,
            ZSource::Prior,
            true,
            cfg.context_draw(),
            None,
            &mut rng,
        )?;
        steps += c.steps;
        let c = collect(
            &learner.policy,
            env.as_mut(),
            &mut buffers,
            0,
            2000,
            ZSource::Posterior,
            false,
            cfg.context_draw(),
            None,
            &mut rng,
        )?;
        steps += c.steps;
    }
    Ok(steps as f64 / t0.elapsed().as_secs_f64())
}

/// Observation and action sizes of the six families (their `EnvSpec`s; the MuJoCo ones are
/// behind csp-envs' `mujoco` feature, which the bench does not need for random replay data).
const FAMILY_SIZES: [(&str, usize, usize); 6] = [
    ("cartpole-fl-ood", 4, 1),
    ("lunarlander-params", 8, 2),
    ("hopper-params", 11, 3),
    ("walker2d-params", 17, 6),
    ("invdoublependulum-params", 11, 1),
    ("cheetah-vel-ood", 20, 6),
];

/// One timed configuration.
struct Case {
    name: String,
    cfg: TrainConfig,
    obs: usize,
    act: usize,
    torch: Option<(f64, f64)>,
}

/// The paper-size cases with their PyTorch references, then every family at the CPU setting
/// with both actors, each with its default `actor_z_grad` (`CSP_BENCH_ACTOR_Z_GRAD=false`
/// detaches z for both). `CSP_BENCH_CASES="lunar|cheetah"` keeps the cases whose name contains
/// one of the `|`-separated strings (`"CPU setting, CSP"`: every family's CSP case).
fn cases() -> Result<Vec<Case>> {
    let mut out = vec![
        Case {
            name: "cart-pole, paper sizes".into(),
            cfg: family_defaults("cartpole-fl-ood", Setting::Paper)?,
            obs: 4,
            act: 1,
            torch: Some(TORCH_CARTPOLE),
        },
        Case {
            name: "hopper, paper sizes".into(),
            cfg: family_defaults("hopper-params", Setting::Paper)?,
            obs: 11,
            act: 3,
            torch: Some(TORCH_HOPPER),
        },
    ];
    for (family, obs, act) in FAMILY_SIZES {
        for policy in [PolicyKind::Symbolic, PolicyKind::Mlp] {
            // Resolved as `csp-train --env F --policy P` would be, so each actor gets its own
            // defaults. The PyTorch comparison (tools/torch_step/compare.py) detaches z, as its
            // PyTorch steps do.
            let flags = ConfigOverrides {
                env: Some(family.into()),
                policy: Some(policy),
                actor_z_grad: (std::env::var("CSP_BENCH_ACTOR_Z_GRAD").as_deref() == Ok("false"))
                    .then_some(false),
                ..ConfigOverrides::default()
            };
            let cfg = resolve(&flags, None)?;
            let actor = match policy {
                PolicyKind::Symbolic => "CSP",
                PolicyKind::Mlp => "PEARL",
            };
            out.push(Case {
                name: format!("{family}, CPU setting, {actor}"),
                cfg,
                obs,
                act,
                torch: None,
            });
        }
    }
    if let Ok(filter) = std::env::var("CSP_BENCH_CASES") {
        let words: Vec<&str> = filter.split('|').filter(|w| !w.is_empty()).collect();
        out.retain(|c| words.iter().any(|w| c.name.contains(w)));
    }
    Ok(out)
}

fn child() -> Result<()> {
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "?".into());
    let steps: usize = std::env::var("CSP_BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(15);
    let rate = matmul_rate()?;
    println!(
        "RAYON_NUM_THREADS={threads} (matrix products), {steps} timed steps per case; \
         matmul rate {:.1} GFLOP/s ([1280 x 128] x [128 x 128], measured now)",
        rate / 1e9
    );
    for case in cases()? {
        let (ms, prof, flops) = bench_steps(&case.cfg, case.obs, case.act, steps)?;
        let reference = match (case.torch, threads.as_str()) {
            (Some((one, _)), "1") => format!(
                "  (PyTorch reference {one:.0} ms; reference / ours = {:.2})",
                one / ms
            ),
            (Some((_, two)), "2") => format!(
                "  (PyTorch reference {two:.0} ms; reference / ours = {:.2})",
                two / ms
            ),
            _ => String::new(),
        };
        let total_flops: f64 = flops.phases.iter().map(|(_, f)| f).sum();
        let floor_ms = 1e3 * total_flops / rate;
        println!(
            "  {}: {ms:.1} ms per gradient step (meta-batch {} x {}, critics {:?}); \
             {:.3} GFLOP, floor {floor_ms:.1} ms, measured / floor {:.2}{reference}",
            case.name,
            case.cfg.meta_batch,
            case.cfg.batch_size,
            case.cfg.critic_hidden,
            total_flops / 1e9,
            ms / floor_ms
        );
        // Phase times are sums over the timed steps; scale them to the median step.
        let total: f64 = prof.phases.iter().map(|(_, s)| s).sum();
        println!(
            "      {:<40} {:>6} {:>8} {:>9} {:>8}",
            "phase", "share", "ms", "MFLOP", "/ floor"
        );
        for (phase, s) in &prof.phases {
            let phase_ms = ms * s / total;
            let mflop = flops.get(phase) / 1e6;
            let floor = 1e3 * flops.get(phase) / rate;
            let ratio = if floor > 0.0 {
                format!("{:8.1}", phase_ms / floor)
            } else {
                format!("{:>8}", "-")
            };
            println!(
                "      {phase:<40} {:5.1}% {phase_ms:8.2} {mflop:9.1} {ratio}",
                100.0 * s / total
            );
        }
    }
    if std::env::var("CSP_BENCH_CASES").is_err() {
        for fam in ["cartpole-fl-ood", "lunarlander-params"] {
            match collection_speed(fam) {
                Ok(sps) => println!(
                    "  collection, {fam}: {sps:.0} env steps/s (untrained CSP policy, prior + posterior)"
                ),
                Err(e) => println!("  collection, {fam}: unavailable ({e})"),
            }
        }
    }
    Ok(())
}

fn main() -> Result<()> {
    csp_train::support::allocator::keep_freed_memory();
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--child") {
        return child();
    }
    let exe = std::env::current_exe()?;
    for threads in ["1", "2"] {
        let status = std::process::Command::new(&exe)
            .arg("--child")
            .env("RAYON_NUM_THREADS", threads)
            .env("CANDLE_NUM_THREADS", "1")
            .status()?;
        if !status.success() {
            anyhow::bail!("benchmark child with {threads} thread(s) failed");
        }
    }
    Ok(())
}
