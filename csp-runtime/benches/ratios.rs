//! The side-by-side comparison table of the README: every contender of `common/mod.rs` timed in
//! interleaved rounds (so machine noise hits all of them alike), medians, and ratios.
//!
//! `cargo bench -p csp-runtime --bench ratios` (`-- --rounds 41` for more rounds). Run it with
//! `RAYON_NUM_THREADS=1` and `=2` for the MLP's two settings; the other contenders are single
//! threaded.

mod common;

use csp_runtime::Policy;
use std::hint::black_box;
use std::time::Instant;

/// Mean time of one call over `iters` calls, in ns.
fn sample(f: &mut dyn FnMut(), iters: u64) -> f64 {
    let t = Instant::now();
    for _ in 0..iters {
        f();
    }
    t.elapsed().as_nanos() as f64 / iters as f64
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rounds: usize = args
        .iter()
        .position(|a| a == "--rounds")
        .and_then(|i| args.get(i + 1)?.parse().ok())
        .unwrap_or(21);
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "unset".into());
    println!("RAYON_NUM_THREADS={threads}, {rounds} interleaved rounds, ~5 ms per sample\n");
    println!("| policy | nodes | contender | median | vs csp compiled f64 |");
    println!("|---|---|---|---|---|");
    let mut summary = Vec::new();
    for case in common::cases() {
        let mut contenders = common::eval_contenders(&case, true);
        let text = case.text;
        let json = case.json.clone();
        contenders.push(common::Contender {
            name: "csp parse text",
            run: Box::new(move || {
                black_box(Policy::parse(black_box(text)).unwrap());
            }),
        });
        contenders.push(common::Contender {
            name: "csp parse json",
            run: Box::new(move || {
                black_box(Policy::from_json(black_box(&json)).unwrap());
            }),
        });
        // Calibrate: iterations for about 5 ms per sample.
        let iters: Vec<u64> = contenders
            .iter_mut()
            .map(|c| {
                let ns = sample(&mut c.run, 10).max(sample(&mut c.run, 10));
                ((5e6 / ns) as u64).clamp(1, 5_000_000)
            })
            .collect();
        let mut times = vec![Vec::with_capacity(rounds); contenders.len()];
        for _ in 0..rounds {
            for (k, c) in contenders.iter_mut().enumerate() {
                times[k].push(sample(&mut c.run, iters[k]));
            }
        }
        let medians: Vec<f64> = times.into_iter().map(median).collect();
        let base = medians[0];
        for (c, m) in contenders.iter().zip(&medians) {
            println!(
                "| {} | {} | {} | {} | {:.2}x |",
                case.name,
                case.nodes,
                c.name,
                human(*m),
                m / base
            );
        }
        let by = |name: &str| {
            contenders
                .iter()
                .position(|c| c.name == name)
                .map(|k| medians[k])
                .unwrap_or(f64::NAN)
        };
        summary.push((
            case.name,
            by("csp compiled f64"),
            by("csp compiled f32"),
            by("fasteval compiled (unsafe-vars)"),
            by("csp tree f64"),
            by("csp parse text"),
            by("candle MLP batch 1"),
        ));
    }
    println!(
        "\n| policy | compiled f64 | compiled f32 | fasteval (unsafe-vars) / compiled f64 | tree f64 | parse text | MLP / compiled f64 |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (name, c64, c32, fe, tree, parse, mlp) in summary {
        println!(
            "| {name} | {} | {} | {:.1}x | {} | {} | {:.0}x |",
            human(c64),
            human(c32),
            fe / c64,
            human(tree),
            human(parse),
            mlp / c64
        );
    }
}

fn human(ns: f64) -> String {
    if ns < 1e3 {
        format!("{ns:.1} ns")
    } else if ns < 1e6 {
        format!("{:.2} us", ns / 1e3)
    } else {
        format!("{:.2} ms", ns / 1e6)
    }
}
