//! Speed-up of [`VecEnv`] stepping across cores over stepping the same environments on one
//! thread, per family the registry can build.
//!
//! `cargo bench -p csp-envs --bench vec_env` (add `--features mujoco` for the MuJoCo families).
//! For each family, `N` environments (train tasks, seeds `0..N`) step the open-loop probe
//! actions; an environment whose episode ends is reset with a new seed, as a collector would.
//! Serial and parallel rounds alternate, so both see the same machine load; the line
//! `vec_env <family> n <N> threads <T> serial_us_per_env_step <s> parallel_us_per_env_step <p>
//! speedup <s/p>` reports medians. Threads are rayon's (`RAYON_NUM_THREADS`, set to 2 in
//! `.cargo/config.toml`).
//!
//! Arguments (after `--`): `--n N` environments (default 32), `--round-ms MS` (default 300),
//! `--rounds R` (default 7), and family names to restrict the run.

use csp_envs::check::probe_action;
use csp_envs::vec_env::VecEnv;
use csp_envs::{EnvError, FAMILY_NAMES, family};
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let (mut n, mut round_ms, mut rounds) = (32usize, 300.0f64, 7usize);
    let mut only = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |flag: &str| -> String {
            args.next()
                .unwrap_or_else(|| panic!("{flag} needs a value"))
        };
        match a.as_str() {
            "--n" => n = value("--n").parse().expect("--n N"),
            "--round-ms" => round_ms = value("--round-ms").parse().expect("--round-ms MS"),
            "--rounds" => rounds = value("--rounds").parse().expect("--rounds R"),
            "--bench" => {}
            name if FAMILY_NAMES.contains(&name) => only.push(name.to_string()),
            other => panic!(
                "unknown argument `{other}`; families: {}",
                FAMILY_NAMES.join(", ")
            ),
        }
    }
    let threads = rayon::current_num_threads();
    println!(
        "# VecEnv of {n} envs, {threads} rayon threads, median of {rounds} rounds of ~{round_ms} ms"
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
        let tasks: Vec<_> = fam
            .sample_tasks(0)
            .train
            .iter()
            .cycle()
            .take(n)
            .cloned()
            .collect();
        let mut venv = VecEnv::new(fam.as_ref(), n).unwrap();
        venv.set_tasks(&tasks).unwrap();
        let a = venv.spec().action_dim;
        let mut actions = vec![0.0; n * a];
        let mut t = 0usize;
        let mut next_seed = n as u64;
        let seeds: Vec<u64> = (0..n as u64).collect();
        venv.reset_all(&seeds).unwrap();
        // Steps `steps` times; returns microseconds per environment step.
        let mut run = |venv: &mut VecEnv, steps: usize| -> f64 {
            let start = Instant::now();
            for _ in 0..steps {
                for (i, x) in actions.iter_mut().enumerate() {
                    *x = probe_action(t, i % a + i / a);
                }
                t += 1;
                let done: Vec<usize> = {
                    let b = venv.step_all(black_box(&actions)).unwrap();
                    (0..n)
                        .filter(|&i| b.terminated[i] || b.truncated[i])
                        .collect()
                };
                for i in done {
                    venv.reset_one(i, next_seed);
                    next_seed += 1;
                }
            }
            start.elapsed().as_secs_f64() * 1e6 / (steps * n) as f64
        };
        venv.set_parallel(false);
        let us = run(&mut venv, 20);
        let steps = ((round_ms * 1e3 / (us * n as f64)) as usize).max(20);
        let (mut serial, mut parallel) = (Vec::new(), Vec::new());
        for _ in 0..rounds {
            venv.set_parallel(false);
            serial.push(run(&mut venv, steps));
            venv.set_parallel(true);
            parallel.push(run(&mut venv, steps));
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let (s, p) = (median(&mut serial), median(&mut parallel));
        println!(
            "vec_env {name} n {n} threads {threads} serial_us_per_env_step {s:.4} \
             parallel_us_per_env_step {p:.4} speedup {:.2}",
            s / p
        );
    }
}
