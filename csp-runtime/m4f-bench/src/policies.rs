//! The three benchmark policies of csp-runtime (`benches/policies/*.csp`): parsing, the
//! compiled `Program<f32>` and `Program<f64>`, and the Rust csp-export generated from the same
//! files (`benches/generated/*.rs`), on the same observations.
//!
//! Observations: [`N_OBS`] vectors inside the bounds each `.csp` file declares
//! ([`observation_value`]). The image checks that the generated Rust equals the compiled
//! program, and that both equal the actions the build machine computed for the same vectors
//! (`build.rs`), bit for bit; a difference fails the run. The checksums printed are the
//! wrapping sums of the actions' bit patterns.

use crate::heap;
use crate::measure::Meter;
use crate::observations::{N_OBS, observation_value};
use crate::semihosting::{fail, println};
use alloc::vec::Vec;
use core::hint::black_box;
use csp_runtime::Policy;

/// Calls per evaluation window.
const ACT_CALLS: u32 = 4096;
/// Parses per parse window (each is tens of thousands of instructions or more).
const PARSE_CALLS: u32 = 64;
// `HOST_ACTIONS`, written by build.rs.
include!(concat!(env!("OUT_DIR"), "/host_actions.rs"));

/// csp-export's Rust for the benchmark policies, as `benches/ratios.rs` includes it.
mod generated {
    #[allow(
        dead_code,
        reason = "the benchmark calls policy_f32 and policy_f64 only"
    )]
    pub mod cartpole {
        include!("../../benches/generated/cartpole.rs");
    }
    #[allow(
        dead_code,
        reason = "the benchmark calls policy_f32 and policy_f64 only"
    )]
    pub mod hopper {
        include!("../../benches/generated/hopper.rs");
    }
    #[allow(
        dead_code,
        reason = "the benchmark calls policy_f32 and policy_f64 only"
    )]
    pub mod walker {
        include!("../../benches/generated/walker.rs");
    }
}

/// Times every policy.
pub fn run_all(meter: &Meter) {
    bench(
        meter,
        "cartpole",
        include_str!("../../benches/policies/cartpole.csp"),
        generated::cartpole::policy_f32,
        generated::cartpole::policy_f64,
    );
    bench(
        meter,
        "hopper",
        include_str!("../../benches/policies/hopper.csp"),
        generated::hopper::policy_f32,
        generated::hopper::policy_f64,
    );
    bench(
        meter,
        "walker",
        include_str!("../../benches/policies/walker.csp"),
        generated::walker::policy_f32,
        generated::walker::policy_f64,
    );
}

/// Wrapping sum of the bit patterns of `f32` actions.
fn checksum_f32<const A: usize>(actions: &[[f32; A]]) -> u32 {
    actions
        .iter()
        .flatten()
        .fold(0u32, |s, v| s.wrapping_add(v.to_bits()))
}

/// Wrapping sum of the bit patterns of `f64` actions.
fn checksum_f64<const A: usize>(actions: &[[f64; A]]) -> u64 {
    actions
        .iter()
        .flatten()
        .fold(0u64, |s, v| s.wrapping_add(v.to_bits()))
}

/// Times parsing `text`, `Program<f32>::act`, `Program<f64>::act`, and the generated
/// `policy_f32` and `policy_f64` of one policy with `N` observations and `A` actions, and
/// prints the checksums and first actions of each evaluator.
fn bench<const N: usize, const A: usize>(
    meter: &Meter,
    name: &str,
    text: &str,
    generated_f32: impl Fn(&[f32; N]) -> [f32; A],
    generated_f64: impl Fn(&[f64; N]) -> [f64; A],
) {
    let policy = Policy::parse(text).unwrap_or_else(|e| fail(format_args!("{name}: parse: {e:?}")));
    if policy.obs_dim() != N || policy.action_dim() != A {
        fail(format_args!(
            "{name}: the policy has {} observations and {} actions, the generated Rust {N} and {A}",
            policy.obs_dim(),
            policy.action_dim()
        ));
    }
    let (low, high) = (&policy.meta.obs_low, &policy.meta.obs_high);
    let obs64: Vec<[f64; N]> = (0..N_OBS)
        .map(|k| core::array::from_fn(|j| observation_value(k, j, low[j], high[j])))
        .collect();
    let obs32: Vec<[f32; N]> = obs64.iter().map(|o| o.map(|v| v as f32)).collect();

    // Parsing allocates; every parse's memory is handed back before the next one.
    let mark = heap::HEAP.mark();
    let texts = [text];
    let parse = meter.per_call_minus(
        &texts,
        PARSE_CALLS,
        |t| {
            core::mem::forget(black_box(Policy::parse(black_box(t))));
            // SAFETY: the parse result was forgotten, nothing allocated since `mark` is used.
            unsafe { heap::HEAP.release_to(mark) };
        },
        |t| {
            black_box(t);
            // SAFETY: nothing was allocated since `mark`.
            unsafe { heap::HEAP.release_to(mark) };
        },
    );
    println!("{name} parse: {parse:.1} instructions per call");

    let mut program32 = policy
        .compile::<f32>()
        .unwrap_or_else(|e| fail(format_args!("{name}: compile f32: {e:?}")));
    let mut program64 = policy
        .compile::<f64>()
        .unwrap_or_else(|e| fail(format_args!("{name}: compile f64: {e:?}")));

    let mut action32 = [0.0f32; A];
    let act32 = meter.per_call(&obs32, ACT_CALLS, |o| {
        program32.act(black_box(o), &mut action32);
        black_box(&mut action32);
    });
    println!("{name} Program<f32>::act: {act32:.1} instructions per call");

    // All observations in one call, row after row: the batch path (blocks of `LANES` states).
    let rows32: Vec<f32> = obs32.iter().flatten().copied().collect();
    let mut batch_out = alloc::vec![0.0f32; N_OBS * A];
    let batch32 = meter.per_call(&[()], ACT_CALLS / N_OBS as u32, |_| {
        program32.act_batch(black_box(&rows32), &mut batch_out);
        black_box(&mut batch_out);
    }) / N_OBS as f64;
    println!("{name} Program<f32>::act_batch of {N_OBS}: {batch32:.1} instructions per state");

    let mut action64 = [0.0f64; A];
    let act64 = meter.per_call(&obs64, ACT_CALLS, |o| {
        program64.act(black_box(o), &mut action64);
        black_box(&mut action64);
    });
    println!("{name} Program<f64>::act: {act64:.1} instructions per call");

    let gen32 = meter.per_call(&obs32, ACT_CALLS, |o| {
        black_box(generated_f32(black_box(o)));
    });
    println!("{name} generated policy_f32: {gen32:.1} instructions per call");

    let gen64 = meter.per_call(&obs64, ACT_CALLS, |o| {
        black_box(generated_f64(black_box(o)));
    });
    println!("{name} generated policy_f64: {gen64:.1} instructions per call");

    // The actions, untimed, for the checksums.
    let program32_actions: Vec<[f32; A]> = obs32
        .iter()
        .map(|o| {
            let mut a = [0.0; A];
            program32.act(o, &mut a);
            a
        })
        .collect();
    let program64_actions: Vec<[f64; A]> = obs64
        .iter()
        .map(|o| {
            let mut a = [0.0; A];
            program64.act(o, &mut a);
            a
        })
        .collect();
    let generated32_actions: Vec<[f32; A]> = obs32.iter().map(&generated_f32).collect();
    let generated64_actions: Vec<[f64; A]> = obs64.iter().map(&generated_f64).collect();
    let bits32 = |a: &[[f32; A]]| a.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
    let bits64 = |a: &[[f64; A]]| a.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
    let (_, host32, host64) = HOST_ACTIONS
        .iter()
        .find(|(n, _, _)| *n == name)
        .unwrap_or_else(|| fail(format_args!("{name}: build.rs computed no host actions")));
    let checks = [
        (
            "generated policy_f32 = Program<f32>",
            bits32(&generated32_actions) == bits32(&program32_actions),
        ),
        (
            "generated policy_f64 = Program<f64>",
            bits64(&generated64_actions) == bits64(&program64_actions),
        ),
        (
            "Program<f32>::act_batch = act",
            batch_out
                .iter()
                .map(|v| v.to_bits())
                .eq(bits32(&program32_actions)),
        ),
        ("Program<f32> = host", bits32(&program32_actions) == *host32),
        ("Program<f64> = host", bits64(&program64_actions) == *host64),
    ];
    println!(
        "{name} checksum Program<f32>: {:#010x}, Program<f64>: {:#018x}",
        checksum_f32(&program32_actions),
        checksum_f64(&program64_actions),
    );
    for (what, equal) in checks {
        if !equal {
            fail(format_args!("{name}: {what} does not hold bit for bit"));
        }
        println!("{name} bit for bit: {what}: yes");
    }
    println!("{name} first observation (f32): {:?}", obs32[0]);
    println!(
        "{name} first actions: Program<f32> {:?}, Program<f64> {:?}",
        program32_actions[0], program64_actions[0]
    );
    println!(
        "{name} program: {} instructions on the tape, {} registers",
        program32.n_instructions(),
        program32.n_registers()
    );
}
