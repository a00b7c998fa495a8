//! Evaluates a policy file many times, for instruction counts that do not depend on the
//! machine's load (the single-state figures of the README's "This session's tape changes"):
//!
//! ```sh
//! cargo build --release -p csp-runtime --example eval_loop
//! valgrind --tool=callgrind target/release/examples/eval_loop \
//!     csp-runtime/benches/policies/hopper.csp f32 100000
//! ```
//!
//! Arguments: the policy (text format), `f32`, `f64`, `parse` (parse the file each time) or
//! `tape` (print the compiled program once), and the number of repetitions.

use csp_runtime::{Policy, Program, Real};
use std::hint::black_box;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: eval_loop POLICY.csp f32|f64|parse|tape [REPETITIONS]";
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

/// `reps` single-state evaluations, cycling through 64 fixed observations in [-0.4, 0.5].
fn evaluate<T: Real>(mut program: Program<T>, reps: usize) {
    let n = program.obs_dim();
    let states: Vec<Vec<T>> = (0..64)
        .map(|i| {
            (0..n)
                .map(|j| T::from_f64(((i * 7 + j * 3) % 11) as f64 / 11.0 - 0.4))
                .collect()
        })
        .collect();
    let mut action = vec![T::ZERO; program.action_dim()];
    for k in 0..reps {
        program.act(black_box(&states[k % states.len()]), &mut action);
        black_box(&action);
    }
}
