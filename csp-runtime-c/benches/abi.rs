//! What the C ABI costs over calling csp-runtime from Rust: `csp_policy_act_f64` (pointer and
//! length checks, finite-observation check, `catch_unwind`) against `Program::act` and
//! `Program::act_checked`, on the runtime benchmark's policies, timed in interleaved rounds
//! (machine noise hits every contender alike); medians and ratios.
//!
//! `cargo bench -p csp-runtime-c --bench abi` (`-- --rounds 41` for more rounds).

use csp_runtime::Policy;
use csp_runtime_c::{CspStatus, csp_policy_act_f64, csp_policy_free, csp_policy_from_text};
use std::hint::black_box;
use std::time::Instant;

const POLICIES: [(&str, &str); 3] = [
    (
        "cartpole",
        include_str!("../../csp-runtime/benches/policies/cartpole.csp"),
    ),
    (
        "hopper",
        include_str!("../../csp-runtime/benches/policies/hopper.csp"),
    ),
    (
        "walker",
        include_str!("../../csp-runtime/benches/policies/walker.csp"),
    ),
];

/// Mean ns of one call over `iters` calls.
fn sample(f: &mut dyn FnMut(), iters: u32) -> f64 {
    let t = Instant::now();
    for _ in 0..iters {
        f();
    }
    t.elapsed().as_nanos() as f64 / f64::from(iters)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rounds = args
        .iter()
        .position(|a| a == "--rounds")
        .and_then(|i| args.get(i + 1))
        .map_or(21, |r| r.parse().expect("--rounds N"));
    println!(
        "| policy | Program::act (ns) | act_checked (ns) | csp_policy_act_f64 (ns) | C ABI / act |"
    );
    println!("|---|---|---|---|---|");
    for (name, text) in POLICIES {
        let policy = Policy::parse(text).expect("benchmark policy");
        let (n, a) = (policy.obs_dim(), policy.action_dim());
        let mut program = policy.compile::<f64>().unwrap();
        let mut handle = std::ptr::null_mut();
        // SAFETY: `text` is live; `handle` writable.
        let s = unsafe {
            csp_policy_from_text(
                text.as_ptr().cast(),
                text.len(),
                &mut handle,
                std::ptr::null_mut(),
            )
        };
        assert_eq!(s, CspStatus::Ok);
        let states: Vec<Vec<f64>> = (0..64)
            .map(|k| (0..n).map(|i| ((k * n + i) as f64 * 0.37).sin()).collect())
            .collect();
        let mut out = vec![0.0; a];
        let mut k = 0;
        let mut next = || {
            k = (k + 1) % states.len();
            black_box(&states[k])
        };
        let (mut t_act, mut t_checked, mut t_abi) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..rounds {
            t_act.push(sample(&mut || program.act(next(), &mut out), 20_000));
            t_checked.push(sample(
                &mut || program.act_checked(next(), &mut out).unwrap(),
                20_000,
            ));
            t_abi.push(sample(
                &mut || {
                    let obs = next();
                    // SAFETY: live handle; arrays of the lengths passed.
                    unsafe {
                        csp_policy_act_f64(
                            handle,
                            obs.as_ptr(),
                            n,
                            out.as_mut_ptr(),
                            a,
                            std::ptr::null_mut(),
                        )
                    };
                },
                20_000,
            ));
        }
        let (act, chk, abi) = (median(t_act), median(t_checked), median(t_abi));
        println!(
            "| {name} ({n} obs, {a} actions) | {act:.1} | {chk:.1} | {abi:.1} | {:.2} |",
            abi / act
        );
        // SAFETY: the handle from above, freed once.
        unsafe { csp_policy_free(handle) };
    }
}
