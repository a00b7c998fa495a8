//! A cart-pole controller that loads an exported `policy.json` at start-up.
//!
//! ```text
//! cargo run --release --example controller_json
//! cargo run --release --example controller_json -- --policy runs/quickstart/policies/test-task-03.json
//! ```
//!
//! Two parts, kept apart on purpose:
//! - [`Controller`] is what ships: it uses only `csp-runtime`. It parses the JSON policy once,
//!   compiles it to a register program (no allocation afterwards) and turns each observation
//!   into a command.
//! - The plant is csp-envs' cart-pole with the task parameters stored in the policy file
//!   (force magnitude, pole length): it stands in for the physical cart and motor.
//!
//! It prints each episode's return and the latency of the controller's `act` call (median and
//! 99th percentile over every control step, each call timed with `Instant`, whose own cost of
//! a few tens of nanoseconds is included).

use anyhow::{Context, Result, bail};
use clap::Parser;
use csp_runtime::{Policy, Program};
use std::path::PathBuf;
use std::time::Instant;

/// Runs the cart-pole closed loop with an exported JSON policy (csp-runtime only).
#[derive(Parser, Debug)]
struct Args {
    /// Exported policy (csp-export --format json)
    #[arg(long, default_value = "examples/policies/cartpole/test-task-00.json")]
    policy: PathBuf,
    /// Episodes to run (reset seeds 0, 1, ...)
    #[arg(long, default_value_t = 5)]
    episodes: u64,
}

/// The deployed part: a compiled policy and the checks a controller makes around it.
struct Controller {
    program: Program<f64>,
    action: Vec<f64>,
}

impl Controller {
    /// Parses and compiles the policy (the only allocations the controller makes).
    fn load(json: &str) -> Result<Controller> {
        let policy = Policy::from_json(json)?;
        let program = policy.compile::<f64>()?;
        Ok(Controller {
            action: vec![0.0; policy.action_dim()],
            program,
        })
    }

    /// The command for one observation. Non-finite sensor values are refused rather than
    /// passed through (the operators' clamps would otherwise turn them into finite commands).
    fn act(&mut self, obs: &[f64]) -> Result<&[f64]> {
        self.program.act_checked(obs, &mut self.action)?;
        Ok(&self.action)
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    let json = std::fs::read_to_string(&args.policy)
        .with_context(|| format!("reading {}", args.policy.display()))?;
    let mut controller =
        Controller::load(&json).with_context(|| format!("loading {}", args.policy.display()))?;

    // The plant: the task the policy was exported for, from the policy's own metadata.
    let meta = Policy::from_json(&json)?.meta;
    let family_name = meta.family.clone().unwrap_or_default();
    if family_name != "cartpole-fl-ood" {
        bail!(
            "{}: a cartpole-fl-ood policy was expected, this one is for `{family_name}`",
            args.policy.display()
        );
    }
    let family = csp_envs::family(&family_name)?;
    let mut plant = family.make_env()?;
    let task = csp::closed_loop::task_of(&meta);
    plant.set_task(&task)?;
    let spec = plant.spec().clone();

    println!(
        "policy {} ({} task: {})",
        args.policy.display(),
        family_name,
        task_text(&meta.task)
    );
    let mut obs = vec![0.0; spec.obs_dim];
    let mut latencies_ns: Vec<f64> = Vec::new();
    let mut total = 0.0;
    for episode in 0..args.episodes {
        plant.reset(episode, &mut obs);
        let mut ret = 0.0;
        let mut steps = 0;
        for _ in 0..spec.horizon {
            let start = Instant::now();
            let action = controller.act(&obs)?;
            latencies_ns.push(start.elapsed().as_nanos() as f64);
            let step = plant.step(action, &mut obs);
            ret += step.reward;
            steps += 1;
            if step.terminated || step.truncated {
                break;
            }
        }
        total += ret;
        println!("episode {episode}: return {ret:.1} ({steps} steps)");
    }
    let (median, p99) = csp::closed_loop::median_and_p99(&mut latencies_ns);
    println!(
        "mean return {:.1} over {} episodes; act() latency median {:.0} ns, p99 {:.0} ns ({} calls)",
        total / args.episodes.max(1) as f64,
        args.episodes,
        median,
        p99,
        latencies_ns.len()
    );
    Ok(())
}

/// `force_mag = 5.21, length = 0.297`.
fn task_text(task: &[(String, f64)]) -> String {
    task.iter()
        .map(|(k, v)| format!("{k} = {v:.3}"))
        .collect::<Vec<_>>()
        .join(", ")
}
