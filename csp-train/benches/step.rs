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
//! the cart-pole CPU setting. The PyTorch reference (spec section 10, measured on the project's
//! 2-core machine with the authors' code) is printed alongside as a ratio. Collection speed is
//! the real collector with an untrained CSP policy on cart-pole and lunar lander.
//!
//! Elementwise candle ops are kept single-threaded (`CANDLE_NUM_THREADS=1`, set for the
//! child): candle's spinning barrier pool costs more than it saves on these sizes, badly so
//! on a shared, loaded machine. Matrix products use `RAYON_NUM_THREADS` threads.

use anyhow::Result;
use candle_core::Device;
use csp_envs::EnvSpec;
use csp_train::agent::Agent;
use csp_train::collect::{TaskBuffers, ZSource, collect};
use csp_train::config::{Setting, TrainConfig, family_defaults};
use csp_train::noise::Noise;
use csp_train::replay::Step;
use csp_train::sac::{PhaseTimes, StepBatch, StepParams};
use csp_train::schedule;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// The allocator of the `csp-train` binary, so the bench times what runs
/// (`csp_train::allocator`).
#[global_allocator]
static ALLOCATOR: csp_train::allocator::Allocator = csp_train::allocator::Allocator;

/// PyTorch ms per step (1 thread, 2 threads), spec section 10.
const TORCH_CARTPOLE: (f64, f64) = (282.0, 212.0);
const TORCH_HOPPER: (f64, f64) = (609.0, 399.0);

fn spec(obs: usize, act: usize) -> EnvSpec {
    EnvSpec {
        name: "bench",
        obs_dim: obs,
        action_dim: act,
        obs_names: (0..obs).map(|i| format!("x{i}")).collect(),
        obs_latex: (0..obs).map(|i| format!("x_{i}")).collect(),
        obs_low: vec![f64::NEG_INFINITY; obs],
        obs_high: vec![f64::INFINITY; obs],
        action_low: vec![-1.0; act],
        action_high: vec![1.0; act],
        horizon: 200,
    }
}

fn random_buffers(tasks: usize, obs: usize, act: usize, rng: &mut ChaCha8Rng) -> TaskBuffers {
    let mut b = TaskBuffers::new(tasks, obs, act, 10_000);
    for t in 0..tasks {
        for _ in 0..1000 {
            let o: Vec<f32> = (0..obs).map(|_| rng.random_range(-1.0..1.0)).collect();
            let n: Vec<f32> = (0..obs).map(|_| rng.random_range(-1.0..1.0)).collect();
            let a: Vec<f32> = (0..act).map(|_| rng.random_range(-1.0..1.0)).collect();
            let s = Step {
                obs: &o,
                action: &a,
                reward: rng.random_range(-1.0..1.0),
                next_obs: &n,
                terminated: rng.random_bool(0.05),
                truncated: false,
            };
            b.rl[t].push(&s);
            b.enc[t].push(&s);
        }
    }
    b
}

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
) -> Result<(f64, PhaseTimes)> {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut agent = Agent::new(cfg, &spec(obs, act), &no_tasks(), &dev, &mut rng)?;
    let buffers = random_buffers(cfg.meta_batch.max(10), obs, act, &mut rng);
    let layout = agent.model.encoder.as_ref().map(|e| e.layout());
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
            cfg.context_size,
            layout,
            &mut rng,
            &dev,
        )?;
        if k == 3 {
            agent.timer = Some(PhaseTimes::default());
        }
        let t0 = Instant::now();
        let mut noise = Noise {
            rng: &mut noise_rng,
            device: &dev,
        };
        agent.train_step(&batch, &params, sched, &mut noise)?;
        if k >= 3 {
            times.push(t0.elapsed().as_secs_f64() * 1000.0);
        }
    }
    Ok((median(&mut times), agent.timer.take().unwrap_or_default()))
}

fn collection_speed(family: &str) -> Result<f64> {
    let fam = csp_envs::family(family)?;
    let spec = fam.spec();
    let mut cfg = family_defaults(family, Setting::Cpu)?;
    cfg.seed = 0;
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let tasks = fam.sample_tasks(0);
    let agent = Agent::new(&cfg, &spec, &tasks, &dev, &mut rng)?;
    let mut env = fam.make_env()?;
    env.set_task(&tasks.train[0])?;
    let mut buffers = TaskBuffers::new(1, spec.obs_dim, spec.action_dim, 100_000);
    let t0 = Instant::now();
    let mut steps = 0;
    while t0.elapsed().as_secs_f64() < 2.0 {
        let c = collect(
            &agent.model,
            env.as_mut(),
            &mut buffers,
            0,
            2000,
            ZSource::Prior,
            true,
            100,
            None,
            &mut rng,
        )?;
        steps += c.steps;
        let c = collect(
            &agent.model,
            env.as_mut(),
            &mut buffers,
            0,
            2000,
            ZSource::Posterior,
            false,
            100,
            None,
            &mut rng,
        )?;
        steps += c.steps;
    }
    Ok(steps as f64 / t0.elapsed().as_secs_f64())
}

fn child() -> Result<()> {
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "?".into());
    let steps: usize = std::env::var("CSP_BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(15);
    let paper_cp = family_defaults("cartpole-fl-ood", Setting::Paper)?;
    let paper_hop = family_defaults("hopper-params", Setting::Paper)?;
    let cpu_cp = family_defaults("cartpole-fl-ood", Setting::Cpu)?;
    let cases = [
        (
            "cart-pole, paper sizes",
            &paper_cp,
            4,
            1,
            Some(TORCH_CARTPOLE),
        ),
        ("hopper, paper sizes", &paper_hop, 11, 3, Some(TORCH_HOPPER)),
        ("cart-pole, CPU setting", &cpu_cp, 4, 1, None),
    ];
    println!("RAYON_NUM_THREADS={threads} (matrix products), {steps} timed steps per case");
    for (name, cfg, obs, act, torch) in cases {
        let (ms, prof) = bench_steps(cfg, obs, act, steps)?;
        let reference = match (torch, threads.as_str()) {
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
        println!(
            "  {name}: {ms:.1} ms per gradient step (meta-batch {} x {}, critics {:?}){reference}",
            cfg.meta_batch, cfg.batch_size, cfg.critic_hidden
        );
        let total: f64 = prof.phases.iter().map(|(_, s)| s).sum();
        for (phase, s) in &prof.phases {
            println!("      {phase:<28} {:5.1}%", 100.0 * s / total);
        }
    }
    for fam in ["cartpole-fl-ood", "lunarlander-params"] {
        match collection_speed(fam) {
            Ok(sps) => println!(
                "  collection, {fam}: {sps:.0} env steps/s (untrained CSP policy, prior + posterior)"
            ),
            Err(e) => println!("  collection, {fam}: unavailable ({e})"),
        }
    }
    Ok(())
}

fn main() -> Result<()> {
    csp_train::allocator::keep_freed_memory();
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
