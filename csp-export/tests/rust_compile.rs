//! The emitted Rust compiles as a `no_std` module (through `include!` and as a file module,
//! warnings denied) in a temporary crate depending only on `libm`, and returns csp-runtime's
//! numbers bit for bit, in f64 and f32, on states where every clamp and guard binds somewhere.
//!
//! The crate is built with `cargo build --offline` (libm is in the local registry cache) into
//! `target/csp-export-rust-check`, shared between runs so only the first one compiles libm.

use csp_export::interval::Interval;
use csp_export::print::Document;
use csp_export::print::rust::{self, RustOptions};
mod common;

use common::fixture_policies as policies;
use csp_runtime::Policy;
use csp_runtime::policy::output_transform;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::fmt::Write;
use std::path::PathBuf;
use std::process::Command;

fn states(n: usize, count: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|k| {
            (0..n)
                .map(|_| {
                    let scale = [0.1, 1.0, 10.0, 50.0][k % 4];
                    rng.random_range(-scale..scale)
                })
                .collect()
        })
        .collect()
}

fn document(p: &Policy) -> Document<'_> {
    Document {
        policy: p,
        title: "compile test".into(),
        facts: vec!["fixture".into()],
        domain: Vec::<Interval>::new(),
    }
}

fn check_dir() -> PathBuf {
    // CARGO_TARGET_TMPDIR is under the workspace target directory.
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("csp-export-rust-check")
}

#[test]
fn emitted_rust_compiles_no_std_and_matches_the_runtime_bit_for_bit() {
    let policies = policies();
    let root = check_dir();
    let src = root.join("crate/src");
    std::fs::create_dir_all(&src).unwrap();
    std::fs::write(
        root.join("crate/Cargo.toml"),
        "[package]\nname = \"policy-check\"\nversion = \"0.0.0\"\nedition = \"2024\"\n\
         publish = false\n\n[dependencies]\nlibm = \"0.2\"\n\n[workspace]\n",
    )
    .unwrap();
    // The library: no_std, warnings denied, policy 0 as a file module, the others included.
    let mut lib = String::from("#![no_std]\n#![deny(warnings)]\n\npub mod p0;\n");
    let mut main = String::from("use policy_check::*;\n\nfn main() {\n");
    let mut statics = String::new();
    let mut all_states = Vec::new();
    for (k, p) in policies.iter().enumerate() {
        let code = rust::print(&document(p), RustOptions::default());
        std::fs::write(src.join(format!("p{k}.rs")), &code).unwrap();
        if k > 0 {
            let _ = writeln!(lib, "pub mod p{k} {{\n    include!(\"p{k}.rs\");\n}}");
        }
        let st = states(p.obs_dim(), 400, k as u64);
        let n = p.obs_dim();
        let rows64: Vec<String> = st
            .iter()
            .map(|s| {
                format!(
                    "[{}]",
                    s.iter()
                        .map(|x| format!("{x:?}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })
            .collect();
        let rows32: Vec<String> = st
            .iter()
            .map(|s| {
                let r: Vec<String> = s.iter().map(|x| format!("{:?}", *x as f32)).collect();
                format!("[{}]", r.join(", "))
            })
            .collect();
        let _ = writeln!(
            statics,
            "static S{k}_64: [[f64; {n}]; {len}] = [{}];\nstatic S{k}_32: [[f32; {n}]; {len}] = [{}];",
            rows64.join(", "),
            rows32.join(", "),
            len = st.len()
        );
        let _ = writeln!(
            main,
            "    for (o, q) in S{k}_64.iter().zip(&S{k}_32) {{\n        \
             for x in p{k}::pre_tanh_f64(o).iter().chain(&p{k}::policy_f64(o)) {{ println!(\"{{:016x}}\", x.to_bits()); }}\n        \
             for x in p{k}::pre_tanh_f32(q).iter().chain(&p{k}::policy_f32(q)) {{ println!(\"{{:08x}}\", x.to_bits()); }}\n    }}"
        );
        all_states.push(st);
    }
    main.push_str("}\n\n");
    main.push_str(&statics);
    std::fs::write(src.join("lib.rs"), lib).unwrap();
    std::fs::write(src.join("main.rs"), main).unwrap();

    let build = Command::new(env!("CARGO"))
        .args(["build", "--offline", "--quiet", "--manifest-path"])
        .arg(root.join("crate/Cargo.toml"))
        .env("CARGO_TARGET_DIR", root.join("target"))
        .env_remove("RUSTFLAGS")
        // `cargo xtask test` lints the workspace through clippy-driver as it builds; the
        // generated crate is compiled as users compile it.
        .env_remove("RUSTC_WORKSPACE_WRAPPER")
        .env_remove("CLIPPY_ARGS")
        .output()
        .unwrap();
    assert!(
        build.status.success(),
        "the emitted Rust does not compile:\n{}",
        String::from_utf8_lossy(&build.stderr)
    );
    let run = Command::new(root.join("target/debug/policy-check"))
        .output()
        .unwrap();
    assert!(run.status.success());
    let out = String::from_utf8(run.stdout).unwrap();
    let mut lines = out.lines();

    let same64 = |a: f64, b: f64| a == b || (a.is_nan() && b.is_nan());
    let same32 = |a: f32, b: f32| a == b || (a.is_nan() && b.is_nan());
    for (p, st) in policies.iter().zip(&all_states) {
        let mut prog64 = p.compile::<f64>().unwrap();
        let mut prog32 = p.compile::<f32>().unwrap();
        for s in st {
            let s32: Vec<f32> = s.iter().map(|&x| x as f32).collect();
            let mut want64: Vec<f64> = p.actions.iter().map(|e| e.eval(s)).collect();
            let acts: Vec<f64> = want64
                .iter()
                .enumerate()
                .map(|(i, &f)| output_transform(f, p.meta.action_low[i], p.meta.action_high[i]))
                .collect();
            want64.extend(acts);
            let mut want32: Vec<f32> = p.actions.iter().map(|e| e.eval(&s32)).collect();
            let acts: Vec<f32> = want32
                .iter()
                .enumerate()
                .map(|(i, &f)| output_transform(f, p.meta.action_low[i], p.meta.action_high[i]))
                .collect();
            want32.extend(acts);
            // The runtime's compiled program gives the same actions.
            let a = p.action_dim();
            let mut act64 = vec![0.0; a];
            prog64.act(s, &mut act64);
            let mut act32 = vec![0.0f32; a];
            prog32.act(&s32, &mut act32);
            for i in 0..a {
                assert!(same64(act64[i], want64[a + i]), "Program<f64> at {s:?}");
                assert!(same32(act32[i], want32[a + i]), "Program<f32> at {s:?}");
            }
            for w in want64 {
                let got = f64::from_bits(u64::from_str_radix(lines.next().unwrap(), 16).unwrap());
                assert!(same64(got, w), "f64 at {s:?}: compiled {got}, runtime {w}");
            }
            for w in want32 {
                let got = f32::from_bits(u32::from_str_radix(lines.next().unwrap(), 16).unwrap());
                assert!(same32(got, w), "f32 at {s:?}: compiled {got}, runtime {w}");
            }
        }
    }
    assert!(lines.next().is_none());
}

#[test]
fn the_module_documents_its_formula_and_needs_only_libm() {
    let p = &policies()[0];
    let code = rust::print(&document(p), RustOptions::default());
    assert!(
        code.contains("/// f0 = 0.83 * x - 1.2 * sin(0.4 * theta - 0.1)"),
        "{code}"
    );
    assert!(code.contains("pub fn policy_f32(obs: &[f32; 3]) -> [f32; 2]"));
    assert!(code.contains("pub fn policy_f64(obs: &[f64; 3]) -> [f64; 2]"));
    assert!(code.contains("pub const OBS_DIM: usize = 3;"));
    let paths: Vec<&str> = code
        .split(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
        .filter(|w| w.contains("::"))
        .collect();
    assert!(
        paths.iter().all(|w| w.starts_with("libm::")
            || w.starts_with("csp_runtime::ops")
            || w.starts_with("csp_kernels::")
            || w.starts_with("f64::")
            || w.starts_with("f32::")
            || w.starts_with("core::f64::consts::")
            || w.starts_with("core::f32::consts::")
            || w.starts_with("clippy::")
            || w.starts_with("rustfmt::")),
        "{paths:?}"
    );
    let only64 = rust::print(
        &document(p),
        RustOptions {
            f64: true,
            f32: false,
        },
    );
    assert!(!only64.contains("f32"));
}
