//! Build script of the bare-metal controller (runs on the build machine, so it has std).
//!
//! - Reads the task parameters (force magnitude, pole half-length) of the exported policy the
//!   firmware compiles in from its JSON twin, so the simulated plant is the task the policy was
//!   exported for: `$OUT_DIR/task.rs`.
//! - Bare-metal target (`target_os = "none"`): links with `link.x` (vector table, memory map).
//! - Host fallback: links libc, which provides the process entry point and `write` (the crate
//!   itself stays `#![no_std]`).

use std::path::PathBuf;

/// The exported policy compiled in (src/main.rs includes the `.rs` of the same name).
const POLICY_JSON: &str = "../policies/cartpole/test-task-00.json";

fn main() {
    let dir = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"));
    println!("cargo:rerun-if-changed={POLICY_JSON}");
    println!("cargo:rerun-if-changed=link.x");
    let json_path = dir.join(POLICY_JSON);
    let json = std::fs::read_to_string(&json_path)
        .unwrap_or_else(|e| panic!("reading {}: {e}", json_path.display()));
    let force_mag = task_value(&json, "force_mag", &json_path.display().to_string());
    let length = task_value(&json, "length", &json_path.display().to_string());
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("set by cargo")).join("task.rs");
    let code = format!(
        "/// Force magnitude of the task (N per unit action), from `{POLICY_JSON}`.\n\
         pub const FORCE_MAG: f32 = {force_mag:?};\n\
         /// Pole half-length of the task (m), from `{POLICY_JSON}`.\n\
         pub const LENGTH: f32 = {length:?};\n"
    );
    std::fs::write(&out, code).unwrap_or_else(|e| panic!("writing {}: {e}", out.display()));

    let bare_metal = std::env::var("CARGO_CFG_TARGET_OS").is_ok_and(|os| os == "none");
    if bare_metal {
        println!("cargo:rustc-link-search={}", dir.display());
        println!("cargo:rustc-link-arg-bins=-Tlink.x");
    } else {
        println!("cargo:rustc-link-arg-bins=-lc");
    }
}

/// The value of task parameter `name` in csp-runtime's JSON policy format:
/// `"task":[{"name":"force_mag","value":5.21},...]`.
fn task_value(json: &str, name: &str, file: &str) -> f32 {
    let json: String = json.chars().filter(|c| !c.is_whitespace()).collect();
    let key = format!("{{\"name\":\"{name}\",\"value\":");
    let start = json.find(&key).map(|i| i + key.len()).unwrap_or_else(|| {
        panic!("{file}: no task parameter `{name}` (expected `{key}...}}` in the `task` field)")
    });
    let rest = &json[start..];
    let end = rest.find('}').unwrap_or(rest.len());
    let text = rest[..end].trim();
    text.parse::<f64>().unwrap_or_else(|e| {
        panic!("{file}: task parameter `{name}`: `{text}` is not a number: {e}")
    }) as f32
}
