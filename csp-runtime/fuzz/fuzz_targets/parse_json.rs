//! The JSON format: any bytes through `Policy::from_json_slice` and, when they parse, the JSON
//! round trip, the text format, compiling and evaluating (`tests/contract/mod.rs`).
#![no_main]

#[allow(dead_code, reason = "each target checks one of the two formats")]
#[path = "../../tests/contract/mod.rs"]
mod contract;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(broken) = contract::check_json(data) {
        panic!("{broken}");
    }
});
