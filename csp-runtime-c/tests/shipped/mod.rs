//! The shipped cart-pole policies the ABI tests and the C example test run on.
#![allow(dead_code, reason = "each test binary uses a part of this module")]

use csp_runtime::Policy;
use std::path::{Path, PathBuf};

/// One shipped policy: its file, its source, whether it is JSON, and the policy.
pub struct Shipped {
    pub path: PathBuf,
    pub source: String,
    pub is_json: bool,
    pub policy: Policy,
}

/// The ten shipped cart-pole policies in both formats (`examples/policies/cartpole`), sorted.
pub fn shipped() -> Vec<Shipped> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/policies/cartpole");
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            name.ends_with(".txt") || (name.ends_with(".json") && !name.ends_with(".ctx.json"))
        })
        .collect();
    files.sort();
    assert_eq!(files.len(), 20, "10 cart-pole policies in two formats");
    files
        .into_iter()
        .map(|path| {
            let source = std::fs::read_to_string(&path).unwrap();
            let is_json = path.extension().is_some_and(|e| e == "json");
            let policy = if is_json {
                Policy::from_json(&source).unwrap()
            } else {
                Policy::parse(&source).unwrap()
            };
            Shipped {
                path,
                source,
                is_json,
                policy,
            }
        })
        .collect()
}
