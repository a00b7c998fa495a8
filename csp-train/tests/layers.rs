//! The crate's layering (`src/lib.rs`, "Map of the crate") holds: a module imports only from
//! its own layer or the layers listed before it, so the folders never form a cycle.

use std::path::Path;

/// The layers, bottom first: a folder, or a file at the top of `src/`.
const LAYERS: &[&[&str]] = &[
    &["config", "transition", "task_space"],
    &["support"],
    &["nets"],
    &["checkpoint"],
    &["rollout"],
    &["sac"],
    &["inference"],
    &["run"],
    &["lib", "main"],
];

fn layer_of(top: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&top))
}

/// Every `crate::<name>` in `src`'s code (comments left out).
fn crate_imports(src: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in src.lines() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + "crate::".len()..];
            let name: String = rest
                .chars()
                .take_while(|c| c.is_ascii_lowercase() || *c == '_')
                .collect();
            if !name.is_empty() {
                out.push(name);
            }
        }
    }
    out
}

/// `(file, its top-level module, the module it imports)` for every import under `dir`.
fn visit(dir: &Path, src_root: &Path, found: &mut Vec<(String, String, String)>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            visit(&path, src_root, found);
        } else if path.extension().is_some_and(|e| e == "rs") {
            let rel = path.strip_prefix(src_root).unwrap();
            let first = rel.components().next().unwrap().as_os_str();
            let top = first.to_str().unwrap().trim_end_matches(".rs").to_string();
            let text = std::fs::read_to_string(&path).unwrap();
            for import in crate_imports(&text) {
                found.push((rel.display().to_string(), top.clone(), import));
            }
        }
    }
}

#[test]
fn no_module_imports_from_a_layer_above_its_own() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut imports = Vec::new();
    visit(&src, &src, &mut imports);
    assert!(imports.len() > 100, "found only {} imports", imports.len());
    let mut wrong = Vec::new();
    for (file, top, import) in &imports {
        let own = layer_of(top).unwrap_or_else(|| panic!("{file}: `{top}` is in no layer"));
        let theirs =
            layer_of(import).unwrap_or_else(|| panic!("{file}: `crate::{import}` is in no layer"));
        if theirs > own {
            wrong.push(format!("{file} imports crate::{import}"));
        }
    }
    assert!(
        wrong.is_empty(),
        "imports from a higher layer:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn the_scanner_sees_imports_and_skips_comments() {
    let src = "use crate::nets::actor::Actor; // crate::run\n/// [`crate::sac`]\nlet x = crate::config::X;";
    assert_eq!(crate_imports(src), ["nets", "config"]);
}
