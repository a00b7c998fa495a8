//! Draws one episode of a family to an animated GIF or to PNG frames.
//!
//! ```text
//! cargo run -p csp-envs --example render_rollout -- --env cartpole-fl-ood --out /tmp/cp.gif
//! cargo run -p csp-envs --example render_rollout -- --env lunarlander-params \
//!     --task '{"gravity": -4.5}' --out /tmp/lander.gif
//! cargo run -p csp-envs --example render_rollout -- --env lunarlander-params --out /tmp/frames/
//! ```
//!
//! The policy is a simple scripted controller (a PD rule for the cart-pole, Gymnasium's
//! heuristic for the lander, the open-loop probe sinusoids otherwise), uniform random actions,
//! or zero actions. Add `--features mujoco` to draw the MuJoCo families.

use anyhow::{Context, Result, bail};
use clap::{Parser, ValueEnum};
use csp_envs::render::{Frame, GifWriter};
use csp_envs::{check::probe_action, family, lunar_lander};
use rand::{Rng, SeedableRng};
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Policy {
    /// PD rule (cart-pole), Gymnasium's heuristic (lander), probe sinusoids (others).
    Scripted,
    /// Uniform random actions in [-1, 1] (seeded by --seed).
    Random,
    /// All actions zero.
    Zero,
}

/// Draw one episode of a task family to an animated GIF or PNG frames.
#[derive(Debug, Parser)]
struct Args {
    /// Family name (cartpole-fl-ood, lunarlander-params, hopper-params, walker2d-params,
    /// invdoublependulum-params, cheetah-vel-ood).
    #[arg(long, default_value = "cartpole-fl-ood")]
    env: String,
    /// Output: a `.gif` file, or a directory for numbered PNG frames (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// The task: `train:N`, `test:N` (from the family's tasks drawn with --task-seed), or a JSON
    /// object of parameters such as '{"force_mag": 6.0, "length": 0.75}'.
    #[arg(long, default_value = "train:0")]
    task: String,
    /// Seed of the family's task sampler.
    #[arg(long, default_value_t = 0)]
    task_seed: u64,
    /// Reset seed of the episode (and of --policy random).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, value_enum, default_value_t = Policy::Scripted)]
    policy: Policy,
    /// Most steps to run (default: the family's horizon).
    #[arg(long)]
    steps: Option<usize>,
    /// Draw every Nth step.
    #[arg(long, default_value_t = 1)]
    every: usize,
    /// Frame width in pixels (the height follows the scene's aspect ratio).
    #[arg(long, default_value_t = 480)]
    width: u32,
    /// GIF frames per second.
    #[arg(long, default_value_t = 25.0)]
    fps: f64,
}

fn scripted(env: &str, t: usize, obs: &[f64], action: &mut [f64]) {
    match env {
        "cartpole-fl-ood" => {
            let (x, x_dot, th, th_dot) = (obs[0], obs[1], obs[2], obs[3]);
            action[0] = (10.0 * th + 2.0 * th_dot + 0.1 * x + 0.3 * x_dot).clamp(-1.0, 1.0);
        }
        "lunarlander-params" => lunar_lander::heuristic(obs, action),
        _ => {
            for (k, a) in action.iter_mut().enumerate() {
                *a = probe_action(t, k);
            }
        }
    }
}

enum Sink {
    Gif(GifWriter),
    Pngs(PathBuf),
}

fn main() -> Result<()> {
    let args = Args::parse();
    if args.every == 0 {
        bail!("--every must be at least 1");
    }
    let fam = family(&args.env)?;
    let spec = fam.spec();
    let task = fam.sample_tasks(args.task_seed).pick(&args.task)?;
    let mut env = fam.make_env()?;
    env.set_task(&task)?;
    let mut obs = vec![0.0; spec.obs_dim];
    let mut action = vec![0.0; spec.action_dim];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
    env.reset(args.seed, &mut obs);

    let first = Frame::render(&env.scene(), args.width)?;
    let is_gif = args
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gif"));
    let mut sink = if is_gif {
        Sink::Gif(GifWriter::create(
            &args.out,
            first.width,
            first.height,
            args.fps,
        )?)
    } else {
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("cannot create frame directory {}", args.out.display()))?;
        Sink::Pngs(args.out.clone())
    };
    let mut frames = 0usize;
    let mut emit = |frame: &Frame| -> Result<()> {
        match &mut sink {
            Sink::Gif(g) => g.push(frame)?,
            Sink::Pngs(dir) => frame.write_png(&dir.join(format!("frame_{frames:05}.png")))?,
        }
        frames += 1;
        Ok(())
    };
    emit(&first)?;

    let max_steps = args.steps.unwrap_or(spec.horizon);
    let (mut ret, mut steps, mut end) = (0.0, 0, "step limit");
    for t in 0..max_steps {
        match args.policy {
            Policy::Scripted => scripted(&args.env, t, &obs, &mut action),
            Policy::Random => action
                .iter_mut()
                .for_each(|a| *a = rng.random_range(-1.0..=1.0)),
            Policy::Zero => action.iter_mut().for_each(|a| *a = 0.0),
        }
        let r = env.step(&action, &mut obs);
        ret += r.reward;
        steps += 1;
        let done = r.terminated || r.truncated;
        if steps % args.every == 0 || done {
            emit(&Frame::render(&env.scene(), args.width)?)?;
        }
        if done {
            end = if r.terminated {
                "terminated"
            } else {
                "truncated at the horizon"
            };
            break;
        }
    }
    if let Sink::Gif(g) = sink {
        g.finish()?;
    }
    let mut params = serde_json::Value::Object(task.0.clone()).to_string();
    if params.len() > 120 {
        params = format!("{}...", &params[..params.floor_char_boundary(117)]);
    }
    println!(
        "{}: task {} ({params}), {steps} steps, return {ret:.2}, {end}; {frames} frames of {}x{} -> {}",
        args.env,
        args.task,
        first.width,
        first.height,
        args.out.display()
    );
    Ok(())
}
