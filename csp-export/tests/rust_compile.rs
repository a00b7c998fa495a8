//! The emitted Rust compiles as a `no_std` module (through `include!` and as a file module,
//! warnings denied) in a temporary crate, and returns csp-runtime's numbers bit for bit, in
//! f64 and f32, on states where every clamp and guard binds somewhere: in both forms, the
//! default one in a crate depending only on csp-kernels (this workspace's, by path), the
//! standalone one in a crate depending only on `libm`.
//!
//! The crates are built with `cargo build --offline` (libm is in the local registry cache) into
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
fn emitted_rust_links_csp_kernels_and_matches_the_runtime_bit_for_bit() {
    compiles_and_matches_the_runtime(false);
}

#[test]
fn standalone_rust_needs_only_libm_and_matches_the_runtime_bit_for_bit() {
    compiles_and_matches_the_runtime(true);
}

fn compiles_and_matches_the_runtime(standalone: bool) {
    let policies = policies();
    let root = check_dir();
    let name = if standalone { "standalone" } else { "linked" };
    let krate = root.join(format!("crate-{name}"));
    let src = krate.join("src");
    std::fs::create_dir_all(&src).unwrap();
    let dependency = if standalone {
        "libm = \"0.2\"".to_string()
    } else {
        let kernels = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../csp-kernels");
        format!(
            "csp-kernels = {{ path = {:?} }}",
            kernels.display().to_string()
        )
    };
    std::fs::write(
        krate.join("Cargo.toml"),
        format!(
            "[package]\nname = \"policy-check\"\nversion = \"0.0.0\"\nedition = \"2024\"\n\
             publish = false\n\n[dependencies]\n{dependency}\n\n[workspace]\n"
        ),
    )
    .unwrap();
    let opts = RustOptions {
        standalone,
        ..RustOptions::default()
    };
    // The library: no_std, warnings denied, policy 0 as a file module, the others included.
    let mut lib = String::from("#![no_std]\n#![deny(warnings)]\n\npub mod p0;\n");
    let mut main = String::from("use policy_check::*;\n\nfn main() {\n");
    let mut statics = String::new();
    let mut all_states = Vec::new();
    for (k, p) in policies.iter().enumerate() {
        let code = rust::print(&document(p), opts);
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
        .arg(krate.join("Cargo.toml"))
        .env("CARGO_TARGET_DIR", root.join(format!("target-{name}")))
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
    let run = Command::new(root.join(format!("target-{name}/debug/policy-check")))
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
fn the_module_documents_its_formula_and_names_only_what_it_links() {
    let p = &policies()[0];
    for standalone in [false, true] {
        let opts = RustOptions {
            standalone,
            ..RustOptions::default()
        };
        let code = rust::print(&document(p), opts);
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
        // Linked: csp-kernels and nothing else; standalone: libm and the module it carries.
        let allowed: &[&str] = if standalone {
            &[
                "libm::",
                "csp_kernels::",
                "f64::",
                "f32::",
                "core::f64::consts::",
                "core::f32::consts::",
                "clippy::",
                "rustfmt::",
            ]
        } else {
            &["csp_kernels::"]
        };
        let mentioned = ["csp_runtime::ops"];
        assert!(
            paths
                .iter()
                .all(|w| allowed.iter().chain(&mentioned).any(|a| w.starts_with(a))),
            "{paths:?}"
        );
        assert_eq!(code.contains("mod csp_kernels"), standalone);
    }
    let linked = rust::print(&document(p), RustOptions::default())
        .lines()
        .count();
    let standalone = rust::print(
        &document(p),
        RustOptions {
            standalone: true,
            ..RustOptions::default()
        },
    )
    .lines()
    .count();
    assert!(4 * linked < standalone, "{linked} and {standalone} lines");
    let only64 = rust::print(
        &document(p),
        RustOptions {
            f32: false,
            ..RustOptions::default()
        },
    );
    assert!(!only64.contains("f32"));
}
