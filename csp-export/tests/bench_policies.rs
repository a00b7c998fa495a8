//! csp-runtime's benchmark compares its evaluators with the Rust that csp-export generates for
//! the same three policies (`csp-runtime/benches/generated/`, compiled into the benchmark).
//! Those files must be what `csp-export --policy` prints today: this test fails when they are
//! stale, and rewrites them with `CSP_UPDATE_GENERATED=1`:
//!
//! ```text
//! CSP_UPDATE_GENERATED=1 cargo test -p csp-export --test bench_policies
//! ```
//!
//! (the same as `csp-export --policy csp-runtime/benches/policies/NAME.csp -o
//! csp-runtime/benches/generated/NAME.rs` run from the repository root).

use csp_export::print::{Format, rust::RustOptions};
use csp_export::reprint;
use std::path::Path;

const NAMES: [&str; 3] = ["cartpole", "hopper", "walker"];

#[test]
fn the_benchmarks_generated_rust_is_current() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let update = std::env::var_os("CSP_UPDATE_GENERATED").is_some();
    let mut stale = Vec::new();
    for name in NAMES {
        let source = format!("csp-runtime/benches/policies/{name}.csp");
        let policy = reprint::load(&root.join(&source)).unwrap();
        // The default form, calling csp-kernels (a dependency of csp-runtime, whose benches and
        // Cortex-M4F image compile these in).
        let opts = RustOptions::default();
        let rust = reprint::print(&policy, &source, Format::Rust, opts);
        let target = root.join(format!("csp-runtime/benches/generated/{name}.rs"));
        let current = std::fs::read_to_string(&target).unwrap_or_default();
        if current != rust {
            if update {
                std::fs::write(&target, &rust).unwrap();
            } else {
                stale.push(target.display().to_string());
            }
        }
    }
    assert!(
        stale.is_empty(),
        "stale generated Rust (rerun with CSP_UPDATE_GENERATED=1): {stale:?}"
    );
}
