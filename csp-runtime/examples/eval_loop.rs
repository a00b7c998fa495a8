//! Evaluates a policy file many times, for instruction counts that do not depend on the
//! machine's load (the single-state figures of the README's "This session's tape changes"):
//!
//! ```sh
//! cargo build --release -p csp-runtime --example eval_loop
//! valgrind --tool=callgrind target/release/examples/eval_loop \
//!     csp-runtime/benches/policies/hopper.csp f32 100000
//! ```
//!
//! Arguments: the policy (text format), `f32`, `f64`, `batch32` (`act_batch` over the 64
//! states, in `f32`; a repetition is one state), `parse` (parse the file each time) or `tape`
//! (print the compiled program once), and the number of repetitions.

use csp_runtime::{Policy, Program, Real};
use std::hint::black_box;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: eval_loop POLICY.csp f32|f64|batch32|parse|tape [REPETITIONS]";
    let (path, mode) = match (args.get(1), args.get(2)) {
        (Some(p), Some(m)) => (p, m.as_str()),
        _ => return Err(usage.into()),
    };
    let reps: usize = args.get(3).map_or(Ok(100_000), |r| r.parse())?;
    let text = std::fs::read_to_string(path)?;
    let policy = Policy::parse(&text)?;
    match mode {
        "f32" => evaluate(policy.compile::<f32>()?, reps),
        "f64" => evaluate(policy.compile::<f64>()?, reps),
        "batch32" => evaluate_batch(policy.compile::<f32>()?, reps),
        "parse" => {
            for _ in 0..reps {
                black_box(Policy::parse(black_box(&text))?);
            }
        }
        "tape" => println!("{:#?}", policy.compile::<f32>()?),
        _ => return Err(usage.into()),
    }
    Ok(())
}

/// 64 fixed observations in [-0.4, 0.5].
fn states<T: Real>(obs_dim: usize) -> Vec<Vec<T>> {
    (0..64)
        .map(|i| {
            (0..obs_dim)
                .map(|j| T::from_f64(((i * 7 + j * 3) % 11) as f64 / 11.0 - 0.4))
                .collect()
        })
        .collect()
}

/// `reps` states evaluated by `act_batch`, 64 at a time (rounded up to whole batches).
fn evaluate_batch(mut program: Program<f32>, reps: usize) {
    let flat = states::<f32>(program.obs_dim()).concat();
    let mut actions = vec![0.0; 64 * program.action_dim()];
    for _ in 0..reps.div_ceil(64) {
        program.act_batch(black_box(&flat), &mut actions);
        black_box(&actions);
    }
}

/// `reps` single-state evaluations, cycling through the 64 observations of [`states`].
fn evaluate<T: Real>(mut program: Program<T>, reps: usize) {
    let states = states::<T>(program.obs_dim());
    let mut action = vec![T::ZERO; program.action_dim()];
    for k in 0..reps {
        program.act(black_box(&states[k % states.len()]), &mut action);
        black_box(&action);
    }
}
