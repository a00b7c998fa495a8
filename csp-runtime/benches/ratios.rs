//! The side-by-side comparison table of the README: every contender of `common/mod.rs` timed in
//! interleaved rounds (so machine noise hits all of them alike), medians, and ratios.
//!
//! Each sample records wall time and, on Linux, the thread's CPU time
//! (`CLOCK_THREAD_CPUTIME_ID`): on a shared, oversubscribed machine the wall time includes
//! the time other processes held the core, the CPU time does not (it still includes a busy
//! hyperthread sibling's slowdown). Ratios are of CPU-time medians where available.
//!
//! `cargo bench -p csp-runtime --bench ratios` (`-- --rounds 41` for more rounds). Run it with
//! `RAYON_NUM_THREADS=1` and `=2` for the MLP's two settings; the other contenders are single
//! threaded. `-- --profile hopper_60 "csp compiled f64"` instead runs that one contender for
//! 10 s, for `perf record`.

mod common;

use csp_runtime::Policy;
use std::hint::black_box;
use std::time::Instant;

/// The thread's CPU time in ns, if the OS tells.
#[cfg(target_os = "linux")]
fn cpu_ns() -> Option<f64> {
    #[repr(C)]
    struct Timespec {
        sec: i64,
        nsec: i64,
    }
    unsafe extern "C" {
        fn clock_gettime(clock: i32, tp: *mut Timespec) -> i32;
    }
    const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
    let mut t = Timespec { sec: 0, nsec: 0 };
    // SAFETY: `t` is a valid, writable timespec (two 64-bit fields on the 64-bit Linux targets
    // this bench runs on), and the clock id is Linux's thread CPU-time clock.
    let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut t) };
    (rc == 0).then_some(t.sec as f64 * 1e9 + t.nsec as f64)
}

#[cfg(not(target_os = "linux"))]
fn cpu_ns() -> Option<f64> {
    None
}

/// Mean wall and CPU time of one call over `iters` calls, in ns (CPU time NaN if unknown).
fn sample(f: &mut dyn FnMut(), iters: u64) -> (f64, f64) {
    let c = cpu_ns();
    let t = Instant::now();
    for _ in 0..iters {
        f();
    }
    let wall = t.elapsed().as_nanos() as f64 / iters as f64;
    let cpu = match (c, cpu_ns()) {
        (Some(a), Some(b)) => (b - a) / iters as f64,
        _ => f64::NAN,
    };
    (wall, cpu)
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
    if let Some(i) = args.iter().position(|a| a == "--profile") {
        let (policy, name) = (&args[i + 1], &args[i + 2]);
        let case = common::cases()
            .into_iter()
            .find(|c| c.name == policy.as_str())
            .expect("a policy name of the table");
        let mut c = common::eval_contenders(&case, true)
            .into_iter()
            .find(|c| c.name == name.as_str())
            .expect("a contender name of the table");
        let t = Instant::now();
        let mut calls = 0u64;
        while t.elapsed().as_secs() < 10 {
            sample(&mut c.run, 1000);
            calls += 1000;
        }
        println!("{calls} calls of {name} on {policy}");
        return;
    }
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "unset".into());
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let load = load.split_whitespace().next().unwrap_or("?").to_string();
    println!(
        "RAYON_NUM_THREADS={threads}, {rounds} interleaved rounds, ~5 ms per sample, \
         load average {load} at the start\n"
    );
    println!(
        "| policy | nodes | contender | median CPU time | median wall time | CPU time vs csp compiled f64 |"
    );
    println!("|---|---|---|---|---|---|");
    let mut summary = Vec::new();
    for case in common::cases() {
        let mut contenders = common::eval_contenders(&case, true);
        let text = case.text;
        let json = case.json.clone();
        contenders.push(common::Contender {
            name: "csp parse text",
            states: 1,
            run: Box::new(move || {
                black_box(Policy::parse(black_box(text)).unwrap());
            }),
        });
        contenders.push(common::Contender {
            name: "csp parse json",
            states: 1,
            run: Box::new(move || {
                black_box(Policy::from_json(black_box(&json)).unwrap());
            }),
        });
        // Calibrate: iterations for about 5 ms per sample.
        let iters: Vec<u64> = contenders
            .iter_mut()
            .map(|c| {
                let ns = sample(&mut c.run, 10).0.max(sample(&mut c.run, 10).0);
                ((5e6 / ns) as u64).clamp(1, 5_000_000)
            })
            .collect();
        let mut walls = vec![Vec::with_capacity(rounds); contenders.len()];
        let mut cpus = vec![Vec::with_capacity(rounds); contenders.len()];
        for _ in 0..rounds {
            for (k, c) in contenders.iter_mut().enumerate() {
                let (w, cpu) = sample(&mut c.run, iters[k]);
                walls[k].push(w / c.states as f64);
                cpus[k].push(cpu / c.states as f64);
            }
        }
        let wall: Vec<f64> = walls.into_iter().map(median).collect();
        let cpu: Vec<f64> = cpus.into_iter().map(median).collect();
        // CPU time where the OS gives it, wall time otherwise.
        let medians: Vec<f64> = cpu
            .iter()
            .zip(&wall)
            .map(|(c, w)| if c.is_nan() { *w } else { *c })
            .collect();
        let base = medians[0];
        for (k, c) in contenders.iter().enumerate() {
            println!(
                "| {} | {} | {} | {} | {} | {:.2}x |",
                case.name,
                case.nodes,
                c.name,
                human(cpu[k]),
                human(wall[k]),
                medians[k] / base
            );
        }
        let by = |name: &str, of: &[f64]| {
            contenders
                .iter()
                .position(|c| c.name == name)
                .map(|k| of[k])
                .unwrap_or(f64::NAN)
        };
        let c64 = by("csp compiled f64", &medians);
        summary.push(SummaryRow {
            policy: case.name,
            compiled_f64: c64,
            compiled_f32: by("csp compiled f32", &medians),
            generated_f64: by("generated Rust f64", &medians),
            fasteval_ratio: by("fasteval compiled (unsafe-vars)", &medians) / c64,
            tree_f64: by("csp tree f64", &medians),
            parse_text: by("csp parse text", &medians),
            mlp_ratio: by("candle MLP batch 1", &medians) / c64,
            // The MLP may run on several threads (RAYON_NUM_THREADS): wall time too.
            mlp_ratio_wall: by("candle MLP batch 1", &wall) / by("csp compiled f64", &wall),
        });
    }
    println!("\nSummary (CPU-time medians; the last column wall-time medians):\n");
    println!(
        "| policy | compiled f64 | compiled f32 | generated Rust f64 | compiled f64 / generated \
         | fasteval (unsafe-vars) / compiled f64 | tree f64 | parse text | MLP / compiled f64 \
         | MLP / compiled f64, wall |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for r in summary {
        println!(
            "| {} | {} | {} | {} | {:.2}x | {:.1}x | {} | {} | {:.0}x | {:.0}x |",
            r.policy,
            human(r.compiled_f64),
            human(r.compiled_f32),
            human(r.generated_f64),
            r.compiled_f64 / r.generated_f64,
            r.fasteval_ratio,
            human(r.tree_f64),
            human(r.parse_text),
            r.mlp_ratio,
            r.mlp_ratio_wall,
        );
    }
}

/// One policy's line of the summary table (times in ns, ratios as factors).
struct SummaryRow {
    policy: &'static str,
    compiled_f64: f64,
    compiled_f32: f64,
    generated_f64: f64,
    fasteval_ratio: f64,
    tree_f64: f64,
    parse_text: f64,
    mlp_ratio: f64,
    mlp_ratio_wall: f64,
}

fn human(ns: f64) -> String {
    if ns.is_nan() {
        "n/a".into()
    } else if ns < 1e3 {
        format!("{ns:.1} ns")
    } else if ns < 1e6 {
        format!("{:.2} us", ns / 1e3)
    } else {
        format!("{:.2} ms", ns / 1e6)
    }
}
