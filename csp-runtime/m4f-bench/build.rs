//! Build script of the M4F benchmark image (runs on the build machine, so it has std).
//!
//! - Bare-metal target (`target_os = "none"`): links with `link.x` (vector table, QEMU
//!   `mps2-an386` memory map).
//! - Computes the host's actions of the three benchmark policies, `Program<f32>` and
//!   `Program<f64>`, on the image's observation vectors (`src/observations.rs`, shared), into
//!   `$OUT_DIR/host_actions.rs`: the image checks its own actions against them bit for bit, so
//!   a run shows that the Cortex-M4F computes what the build machine does.

use std::fmt::Write;
use std::path::PathBuf;

#[path = "src/observations.rs"]
mod observations;

/// The policies the image evaluates, by the name it prints, relative to this crate.
const POLICIES: [(&str, &str); 3] = [
    ("cartpole", "../benches/policies/cartpole.csp"),
    ("hopper", "../benches/policies/hopper.csp"),
    ("walker", "../benches/policies/walker.csp"),
];

fn main() {
    let dir = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"));
    println!("cargo:rerun-if-changed=link.x");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=src/observations.rs");
    if std::env::var("CARGO_CFG_TARGET_OS").is_ok_and(|os| os == "none") {
        println!("cargo:rustc-link-search={}", dir.display());
        println!("cargo:rustc-link-arg-bins=-Tlink.x");
    }

    let mut code = String::from(
        "/// The build machine's actions (`f32` and `f64` bit patterns, state after state) of \
         each policy.\npub const HOST_ACTIONS: &[(&str, &[u32], &[u64])] = &[\n",
    );
    for (name, file) in POLICIES {
        let path = dir.join(file);
        println!("cargo:rerun-if-changed={}", path.display());
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
        let policy =
            csp_runtime::Policy::parse(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let (low, high) = (&policy.meta.obs_low, &policy.meta.obs_high);
        let mut f32_program = policy.compile::<f32>().expect("the policy compiles");
        let mut f64_program = policy.compile::<f64>().expect("the policy compiles");
        let (mut bits32, mut bits64) = (Vec::new(), Vec::new());
        for k in 0..observations::N_OBS {
            let obs: Vec<f64> = (0..policy.obs_dim())
                .map(|j| observations::observation_value(k, j, low[j], high[j]))
                .collect();
            let obs32: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
            let mut a32 = vec![0.0f32; policy.action_dim()];
            let mut a64 = vec![0.0f64; policy.action_dim()];
            f32_program.act(&obs32, &mut a32);
            f64_program.act(&obs, &mut a64);
            bits32.extend(a32.iter().map(|v| v.to_bits()));
            bits64.extend(a64.iter().map(|v| v.to_bits()));
        }
        let _ = writeln!(code, "    (\"{name}\", &{bits32:?}, &{bits64:?}),");
    }
    code += "];\n";
    let out =
        PathBuf::from(std::env::var("OUT_DIR").expect("set by cargo")).join("host_actions.rs");
    std::fs::write(&out, code).unwrap_or_else(|e| panic!("writing {}: {e}", out.display()));
}
