//! The memory ceiling of the parsers: every input within the size limits is refused or parsed
//! without ever holding more than [`csp_runtime::limits::MAX_PARSE_MEMORY`] bytes of heap at
//! once, measured by a counting global allocator (the peak of bytes allocated and not yet freed
//! while one call runs, its input excluded).
//!
//! The inputs are the shapes that make a reader allocate in proportion to its input: one
//! linear combination with a million arguments, wide and deep arrays where expressions belong,
//! a long escaped string, and the largest valid policy of each format.

use csp_runtime::Policy;
use csp_runtime::limits::{MAX_JSON_LEN, MAX_NODES, MAX_PARSE_MEMORY, MAX_TEXT_LEN};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, only counting.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(live, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, p: *mut u8, layout: Layout) {
        unsafe { System.dealloc(p, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// One test at a time: the counters count every thread, so each test holds this throughout.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// The peak heap `f` holds above what was live when it started, and whether it succeeded.
fn peak_of<T, E>(f: impl FnOnce() -> Result<T, E>) -> (usize, bool) {
    let base = LIVE.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let ok = f().is_ok();
    (PEAK.load(Ordering::Relaxed) - base, ok)
}

/// Parses `input` with `parse`, prints its peak heap and time, and asserts the outcome and
/// that the peak stays under the ceiling.
fn check<E>(
    format: &str,
    max_len: usize,
    parse: impl FnOnce() -> Result<Policy, E>,
    what: &str,
    input: &str,
    want_ok: bool,
) {
    assert!(input.len() <= max_len, "{what}: {} bytes", input.len());
    let start = std::time::Instant::now();
    let (peak, ok) = peak_of(parse);
    eprintln!(
        "{format} {what}: {} bytes, peak {:.2} MiB, ok {ok}, {:.1?}",
        input.len(),
        peak as f64 / (1 << 20) as f64,
        start.elapsed()
    );
    assert_eq!(ok, want_ok, "{what}");
    assert!(
        peak <= MAX_PARSE_MEMORY,
        "{what}: {peak} bytes at once, over the ceiling of {MAX_PARSE_MEMORY}"
    );
}

fn check_json(what: &str, json: &str, want_ok: bool) {
    check(
        "json",
        MAX_JSON_LEN,
        || Policy::from_json(json),
        what,
        json,
        want_ok,
    );
}

fn check_text(what: &str, text: &str, want_ok: bool) {
    check(
        "text",
        MAX_TEXT_LEN,
        || Policy::parse(text),
        what,
        text,
        want_ok,
    );
}

const HEAD: &str = r#"{"version": 1, "observations": [{}], "actions": ["#;

/// `n` copies of `item`, comma-separated.
fn list(item: &str, n: usize) -> String {
    let mut s = String::with_capacity((item.len() + 1) * n);
    for k in 0..n {
        if k > 0 {
            s.push(',');
        }
        s.push_str(item);
    }
    s
}

#[test]
fn json_inputs_within_the_size_limit_stay_under_the_memory_ceiling() {
    let _serial = serial();
    // One linear combination with 1.3 million arguments (about 16 MB).
    let n = 1_300_000;
    let wide = format!(
        r#"{HEAD}{{"op": "linear", "weights": [{}], "args": [{}]}}]}}"#,
        list("1", n),
        list(r#"{"var":0}"#, n)
    );
    check_json("one linear node of 1.3M args", &wide, false);
    // The same with the arguments first.
    let wide = format!(
        r#"{HEAD}{{"op": "linear", "args": [{}], "weights": [{}]}}]}}"#,
        list(r#"{"var":0}"#, n),
        list("1", n)
    );
    check_json("1.3M args before the weights", &wide, false);
    // Arrays where expressions and numbers belong, wide and nested.
    let arrays = format!(r#"{HEAD}{}]}}"#, list("[[[[0]]],[[[0]]]]", 900_000));
    check_json("nested arrays as actions", &arrays[..], false);
    let z = format!(
        r#"{{"version": 1, "observations": [], "z": [{}], "actions": [0]}}"#,
        list("[[],[[]]]", 1_600_000)
    );
    check_json("nested arrays as z", &z, false);
    let deep = format!(r#"{{"actions": {}"#, "[".repeat(MAX_JSON_LEN - 20));
    check_json("one deep array", &deep, false);
    // A long string that must be unescaped to be read.
    let escaped = format!(
        r#"{{"version": 1, "family": "{}", "observations": [], "actions": [0]}}"#,
        "\\n".repeat(MAX_JSON_LEN / 2 - 64)
    );
    check_json("a long escaped string", &escaped, false);
    // Long strings, with an escape at the end or none.
    for (what, tail) in [
        ("a long string ending in an escape", "\\n"),
        ("a long string", ""),
    ] {
        let long = format!(
            r#"{{"version": 1, "family": "{}{tail}", "observations": [], "actions": [0]}}"#,
            "a".repeat(MAX_JSON_LEN - 80)
        );
        check_json(what, &long, false);
    }
    // A long unknown key.
    let keys = format!(
        r#"{{"version": 1, "observations": [], "actions": [0], "{}": 1}}"#,
        "k".repeat(MAX_JSON_LEN - 80)
    );
    check_json("a long unknown key", &keys, false);
    // The largest valid policy: MAX_NODES nodes, each a wide linear combination's argument.
    let per = MAX_NODES / 64 - 1;
    let action = format!(
        r#"{{"op":"linear","weights":[{}],"args":[{}],"bias":0.5}}"#,
        list("0.123456789012345", per),
        list(r#"{"var":0}"#, per)
    );
    let valid = format!(r#"{HEAD}{}]}}"#, list(&action, 64));
    check_json("the largest valid policy", &valid, true);
    // The same number of nodes as calls: every formula a full binary tree of `mul`s.
    let mut tree = String::from(r#"{"var":0}"#);
    for _ in 0..9 {
        tree = format!(r#"{{"op":"mul","args":[{tree},{tree}]}}"#);
    }
    let calls = format!(r#"{HEAD}{}]}}"#, list(&tree, 64));
    check_json("the largest valid policy of calls", &calls, true);
}

#[test]
fn text_inputs_within_the_size_limit_stay_under_the_memory_ceiling() {
    let _serial = serial();
    let head = "version: 1\nobs x0\n";
    let sum = format!(
        "{head}a0 = tanh({})\n",
        list("x0", 1_300_000).replace(',', "+")
    );
    check_text("a sum of 1.3M terms", &sum, false);
    let sums = format!(
        "{head}a0 = tanh({})\n",
        list(
            &format!("sin({})", list("x0", 50_000).replace(',', "+")),
            26
        )
        .replace(',', "+")
    );
    check_text("26 sums of 50k terms", &sums, false);
    let args = format!("{head}a0 = tanh(sin({}))\n", list("x0", 1_300_000));
    check_text("a call of 1.3M arguments", &args, false);
    let zeros = format!(
        "{head}a0 = tanh({})\n",
        list("0*x0", 800_000).replace(',', "+")
    );
    check_text("800k zero-weight terms", &zeros, false);
    // The largest valid policy.
    let per = MAX_NODES / 64 - 1;
    let mut valid = String::from(head);
    for i in 0..64 {
        valid.push_str(&format!(
            "a{i} = tanh({} + 0.5)\n",
            list("0.123456789012345*x0", per).replace(',', " + ")
        ));
    }
    check_text("the largest valid policy", &valid, true);
    let mut tree = String::from("x0");
    for _ in 0..9 {
        tree = format!("mul({tree}, {tree})");
    }
    let mut calls = String::from(head);
    for i in 0..64 {
        calls.push_str(&format!("a{i} = tanh({tree})\n"));
    }
    check_text("the largest valid policy of calls", &calls, true);
}
