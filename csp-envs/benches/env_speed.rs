//! Single-threaded microseconds per step of every family the registry can build.
//!
//! `cargo bench -p csp-envs --bench env_speed` (add `--features mujoco` for the MuJoCo
//! families). Each family replays a table of `PERIOD` open-loop actions from
//! `csp_envs::check::probe_action` (`sin(0.37 t + 1.3 k)` for step `t mod PERIOD`, component
//! `k`, computed before timing), starting a new episode with the next seed whenever one ends,
//! and reports the median over timed rounds of about `--round-ms` each. Resets are included,
//! amortised over the episodes, exactly as `tools/bench_gym.py` times Gymnasium's
//! environments with the same actions; that script reads the lines
//! `env_speed <family> us_per_step <median> ...` printed here and gives the ratio.
//!
//! Arguments (after `--`): `--round-ms MS` (default 300), `--rounds R` (default 7), and family
//! names to restrict the run.

use csp_envs::check::probe_action;
use csp_envs::{EnvError, FAMILY_NAMES, family};
use std::hint::black_box;
use std::time::Instant;

/// Length of the action table (both here and in `tools/bench_gym.py`).
const PERIOD: usize = 1000;

fn main() {
    let mut round_ms = 300.0f64;
    let mut rounds = 7usize;
    let mut only = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--round-ms" => {
                round_ms = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .expect("--round-ms MS")
            }
            "--rounds" => {
                rounds = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .expect("--rounds R")
            }
            "--bench" => {}
            name if FAMILY_NAMES.contains(&name) => only.push(name.to_string()),
            other => panic!(
                "unknown argument `{other}`; families: {}",
                FAMILY_NAMES.join(", ")
            ),
        }
    }
    println!(
        "# single-threaded us/step, median of {rounds} rounds of ~{round_ms} ms \
         (resets included, {PERIOD}-step action table)"
    );
    for name in FAMILY_NAMES {
        if !only.is_empty() && !only.iter().any(|o| o == name) {
            continue;
        }
        let fam = match family(name) {
            Ok(f) => f,
            Err(e @ EnvError::MujocoDisabled { .. }) => {
                println!("# skip {name}: {e}");
                continue;
            }
            Err(e) => panic!("{e}"),
        };
        let spec = fam.spec();
        let task = fam.sample_tasks(0).train[0].clone();
        let mut env = fam.make_env().unwrap();
        env.set_task(&task).unwrap();
        let mut obs = vec![0.0; spec.obs_dim];
        let a = spec.action_dim;
        let table: Vec<f64> = (0..PERIOD * a)
            .map(|i| probe_action(i / a, i % a))
            .collect();
        let mut run = |steps: usize| -> (f64, u64) {
            let mut seed = 0u64;
            env.reset(seed, &mut obs);
            let start = Instant::now();
            for t in 0..steps {
                let i = t % PERIOD;
                let r = env.step(black_box(&table[i * a..(i + 1) * a]), &mut obs);
                if r.terminated || r.truncated {
                    seed += 1;
                    env.reset(seed, &mut obs);
                }
            }
            black_box(&obs);
            (start.elapsed().as_secs_f64() * 1e6 / steps as f64, seed + 1)
        };
        // Calibration (also the warm-up): steps for one round of about `round_ms`.
        let (us, _) = run(PERIOD);
        let steps = ((round_ms * 1e3 / us) as usize).max(PERIOD);
        let mut times = Vec::new();
        let mut episodes = 0;
        for _ in 0..rounds {
            let (us, e) = run(steps);
            times.push(us);
            episodes = e;
        }
        times.sort_by(f64::total_cmp);
        let median = times[times.len() / 2];
        println!(
            "env_speed {name} us_per_step {median:.4} min {:.4} max {:.4} steps_per_round {steps} \
             episodes_per_round {episodes}",
            times[0],
            times[times.len() - 1]
        );
    }
}
