//! The text format: any bytes, read as UTF-8 (lossily), through `Policy::parse` and, when it
//! parses, printing, re-parsing, JSON, compiling and evaluating (`tests/contract/mod.rs`).
#![no_main]

#[allow(dead_code, reason = "each target checks one of the two formats")]
#[path = "../../tests/contract/mod.rs"]
mod contract;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Err(broken) = contract::check_text(&text) {
        panic!("{broken}");
    }
});
