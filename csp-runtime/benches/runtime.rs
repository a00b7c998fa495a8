//! Criterion benchmarks of parsing, compiling and evaluating the three policies of
//! `benches/policies/`, against fasteval and a candle MLP (see `common/mod.rs`).
//!
//! `cargo bench -p csp-runtime --bench runtime`; the MLP uses `RAYON_NUM_THREADS` threads
//! (2 by default through `.cargo/config.toml`; run again with `RAYON_NUM_THREADS=1`).
//! `benches/ratios.rs` prints the same comparisons as one table of medians and ratios.

mod common;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use csp_runtime::{Policy, Program};
use std::hint::black_box;
use std::time::Duration;

fn parse(c: &mut Criterion) {
    for case in common::cases() {
        let mut g = c.benchmark_group(format!("parse/{}", case.name));
        g.bench_function("text", |b| {
            b.iter(|| Policy::parse(black_box(case.text)).unwrap())
        });
        g.bench_function("json", |b| {
            b.iter(|| Policy::from_json(black_box(&case.json)).unwrap())
        });
        g.bench_function("compile f32", |b| {
            b.iter(|| black_box(&case.policy).compile::<f32>().unwrap())
        });
        g.finish();
    }
}

fn eval(c: &mut Criterion) {
    for case in common::cases() {
        let mut g = c.benchmark_group(format!("eval/{}", case.name));
        // One state per call here; the batch contender has its own group below.
        for mut contender in common::eval_contenders(&case, true) {
            if contender.states == 1 {
                g.bench_function(contender.name, |b| b.iter(&mut contender.run));
            }
        }
        g.finish();
    }
}

fn batch(c: &mut Criterion) {
    for case in common::cases() {
        let mut g = c.benchmark_group(format!("batch/{}", case.name));
        g.throughput(Throughput::Elements(common::N_OBS as u64));
        let flat: Vec<f32> = case.obs.concat().iter().map(|&v| v as f32).collect();
        let mut prog: Program<f32> = case.policy.compile().unwrap();
        let mut out = vec![0.0f32; common::N_OBS * case.policy.action_dim()];
        g.bench_function("csp compiled f32, 64 states", |b| {
            b.iter(|| prog.act_batch(black_box(&flat), &mut out))
        });
        g.finish();
    }
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(30)
}

criterion_group! {
    name = benches;
    config = config();
    targets = parse, eval, batch
}
criterion_main!(benches);
