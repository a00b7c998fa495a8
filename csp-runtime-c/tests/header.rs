//! The checked-in `include/csp_runtime.h` is what cbindgen generates from `src/lib.rs` with
//! `cbindgen.toml`; a stale header fails here. Regenerate it with
//! `CSP_BLESS=1 cargo test -p csp-runtime-c --test header`.

use std::path::Path;

#[test]
fn checked_in_header_is_current() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(root.join("cbindgen.toml")).expect("cbindgen.toml");
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_config(config)
        .with_src(root.join("src/lib.rs"))
        .generate()
        .expect("cbindgen reads src/lib.rs")
        .write(&mut generated);
    let generated = String::from_utf8(generated).expect("the header is UTF-8");
    let path = root.join("include/csp_runtime.h");
    if std::env::var_os("CSP_BLESS").is_some() {
        std::fs::write(&path, &generated).expect("writing include/csp_runtime.h");
        return;
    }
    let checked_in = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        checked_in == generated,
        "include/csp_runtime.h is stale (or missing): regenerate it with \
         `CSP_BLESS=1 cargo test -p csp-runtime-c --test header` and commit it"
    );
}
