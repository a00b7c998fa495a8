//! Dumps what csp-train's speed bench (`benches/step.rs`) feeds its gradient steps, and what
//! the steps report, so the PyTorch reference can run on identical weights and data.
//!
//! ```text
//! csp-torch-step-dump OUT_DIR [STEPS]
//! ```
//!
//! For the cart-pole and hopper paper sizes it builds the agent, the random replay buffers and
//! the batches exactly as the bench does (same seeds), and writes `OUT_DIR/<case>.safetensors`
//! (every initial parameter under its `ParamStore` name, and `batch<k>.<field>` for each step)
//! and `OUT_DIR/<case>.json` (the `StepStats` of each step). The step's own noise (z, masks,
//! actions) comes from csp-train's ChaCha stream and is not dumped.

use anyhow::{Context, Result};
use candle_core::Device;
use csp_envs::EnvSpec;
use csp_train::sac::learner::Learner;
use csp_train::rollout::collect::TaskBuffers;
use csp_train::config::{Setting, family_defaults};
use csp_train::nets::noise::Noise;
use csp_train::sac::step::{StepBatch, StepParams, StepStats};
use csp_train::sac::schedule;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::Path;


fn dump(case: &str, family: &str, obs: usize, act: usize, steps: usize, out: &Path) -> Result<()> {
    let cfg = family_defaults(family, Setting::Paper)?;
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut learner = Learner::new(&cfg, &EnvSpec::unbounded("bench", obs, act), &csp_envs::TaskSet { train: Vec::new(), test: Vec::new() }, &dev, &mut rng)?;
    let buffers = TaskBuffers::random(cfg.meta_batch.max(10), obs, act, 1000, &mut rng);
    let layout = learner.policy.encoder.as_ref().map(|e| e.layout());
    let params = StepParams::from_config(&cfg);
    let sched = schedule::at(
        5,
        cfg.schedule_iterations,
        cfg.temperature_target,
        cfg.l0_target_ratio,
    );
    let mut tensors = learner.ps.to_host("")?;
    let mut noise_rng = ChaCha8Rng::seed_from_u64(1);
    let mut stats: Vec<StepStats> = Vec::new();
    for k in 0..steps {
        let batch = StepBatch::sample(
            &buffers,
            cfg.meta_batch,
            cfg.batch_size,
            cfg.context_size,
            layout,
            &mut rng,
            &dev,
        )?;
        tensors.insert(&format!("batch{k}.obs"), &batch.obs)?;
        tensors.insert(&format!("batch{k}.actions"), &batch.actions)?;
        tensors.insert(&format!("batch{k}.rewards"), &batch.rewards)?;
        tensors.insert(&format!("batch{k}.next_obs"), &batch.next_obs)?;
        tensors.insert(&format!("batch{k}.terminated"), &batch.terminated)?;
        let ctx = batch.context.as_ref().context("the paper setting has an encoder")?;
        tensors.insert(&format!("batch{k}.context"), ctx)?;
        let mut noise = Noise {
            rng: &mut noise_rng,
            device: &dev,
        };
        stats.push(learner.train_step(&batch, &params, sched, &mut noise)?);
    }
    let meta = BTreeMap::from([("steps".to_string(), steps.to_string())]);
    tensors.save(&out.join(format!("{case}.safetensors")), &meta)?;
    let rows: Vec<serde_json::Value> = stats
        .iter()
        .map(|s| {
            StepStats::NAMES
                .iter()
                .zip(s.values())
                .map(|(n, v)| (n.to_string(), serde_json::json!(v)))
                .collect::<serde_json::Map<_, _>>()
                .into()
        })
        .collect();
    let json = serde_json::json!({
        "family": family,
        "temperature": sched.temperature,
        "l0_target": sched.l0_target,
        "stats": rows,
    });
    let path = out.join(format!("{case}.json"));
    std::fs::write(&path, serde_json::to_string_pretty(&json)?)
        .with_context(|| format!("writing {}", path.display()))?;
    println!("{case}: {steps} steps dumped to {}", out.display());
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let Some(out) = args.get(1) else {
        anyhow::bail!("usage: csp-torch-step-dump OUT_DIR [STEPS (default 3)]");
    };
    let steps: usize = match args.get(2) {
        Some(s) => s
            .parse()
            .with_context(|| format!("STEPS must be a count, got `{s}`"))?,
        None => 3,
    };
    let out = Path::new(out);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    dump("cartpole", "cartpole-fl-ood", 4, 1, steps, out)?;
    dump("hopper", "hopper-params", 11, 3, steps, out)?;
    Ok(())
}
