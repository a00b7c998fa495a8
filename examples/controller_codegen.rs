//! The cart-pole controller of `controller_json`, with the policy compiled in: the Rust module
//! csp-export generated (`examples/policies/cartpole/test-task-00.rs`, `include!`d below).
//!
//! ```text
//! cargo run --release --example controller_codegen
//! ```
//!
//! The control law is then plain Rust arithmetic and `libm` calls that the compiler inlines and
//! schedules: no parser, no interpreter, no allocation, not even `csp-runtime`. To control
//! another task, export it (`csp-export --task ctx.json --format rust > policy.rs`) and point
//! the `include!` at that file.
//!
//! The plant (csp-envs' cart-pole, standing in for the physical system) takes its task
//! parameters from the policy's JSON twin, `test-task-00.json`. For each episode it prints the
//! return; at the end the per-call latency of the policy (median and 99th percentile, each
//! call timed with `Instant`, whose own cost is included), and a check that the compiled-in
//! formula and csp-runtime's evaluation of the JSON twin give the same actions.

use anyhow::{Result, bail};
use clap::Parser;
use csp_runtime::Policy;
use std::time::Instant;

/// The generated policy, unchanged.
#[allow(
    dead_code,
    reason = "the generated module also has f32 and pre-tanh functions"
)]
mod policy {
    include!("policies/cartpole/test-task-00.rs");
}

/// The generated file's JSON twin (same export): the plant's task and the cross-check.
const POLICY_JSON: &str = include_str!("policies/cartpole/test-task-00.json");

/// Runs the cart-pole closed loop with the generated policy compiled in.
#[derive(Parser, Debug)]
struct Args {
    /// Episodes to run (reset seeds 0, 1, ...)
    #[arg(long, default_value_t = 5)]
    episodes: u64,
}

/// The deployed part: the generated function, with the sensor check a controller makes.
fn act(obs: &[f64; policy::OBS_DIM]) -> Result<[f64; policy::ACTION_DIM]> {
    if obs.iter().any(|v| !v.is_finite()) {
        bail!("non-finite sensor value in {obs:?}");
    }
    Ok(policy::policy_f64(obs))
}

fn main() -> Result<()> {
    let args = Args::parse();
    let twin = Policy::from_json(POLICY_JSON)?;
    let mut reference = twin.compile::<f64>()?;

    let family = csp_envs::family("cartpole-fl-ood")?;
    let mut plant = family.make_env()?;
    let task = csp::closed_loop::task_of(&twin.meta);
    plant.set_task(&task)?;
    let horizon = plant.spec().horizon;
    println!(
        "generated policy test-task-00.rs (task: {})",
        serde_json::to_string(&task.0)?
    );

    let mut obs = [0.0; policy::OBS_DIM];
    let mut expected = [0.0; policy::ACTION_DIM];
    let mut latencies_ns: Vec<f64> = Vec::new();
    let mut max_diff: f64 = 0.0;
    let mut total = 0.0;
    for episode in 0..args.episodes {
        plant.reset(episode, &mut obs);
        let (mut ret, mut steps) = (0.0, 0);
        for _ in 0..horizon {
            let start = Instant::now();
            let action = act(&obs)?;
            latencies_ns.push(start.elapsed().as_nanos() as f64);
            reference.act(&obs, &mut expected);
            for (a, e) in action.iter().zip(&expected) {
                max_diff = max_diff.max((a - e).abs());
            }
            let step = plant.step(&action, &mut obs);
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
        "mean return {:.1} over {} episodes; policy latency median {:.0} ns, p99 {:.0} ns ({} calls)",
        total / args.episodes.max(1) as f64,
        args.episodes,
        median,
        p99,
        latencies_ns.len()
    );
    println!("largest difference from csp-runtime on the JSON twin: {max_diff:e}");
    Ok(())
}
