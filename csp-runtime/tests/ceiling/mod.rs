//! What the memory-ceiling tests share: a counting global allocator and the inputs within the
//! size limits that make a reader allocate in proportion to their length. Used by
//! csp-runtime's `tests/memory.rs` (the parsers) and csp-runtime-c's (the C ABI's parse
//! functions, which also compile the policy), each declaring [`Counting`] its allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The system allocator, counting the bytes live and their peak.
pub struct Counting;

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

/// One test at a time: the counters count every thread, so each test holds this throughout.
static SERIAL: Mutex<()> = Mutex::new(());

pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// The peak heap `f` holds above what was live when it started, and whether it succeeded.
pub fn peak_of(f: impl FnOnce() -> bool) -> (usize, bool) {
    let base = LIVE.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let ok = f();
    (PEAK.load(Ordering::Relaxed) - base, ok)
}

/// The two formats.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Format {
    Json,
    Text,
}

/// One input: its format, what it is, a builder (each is up to 16 MB, so they are built one at
/// a time) and whether it is a valid policy.
pub struct Case {
    pub format: Format,
    pub what: &'static str,
    pub build: fn() -> String,
    pub valid: bool,
}

/// Runs `parse` on every case under the counting allocator and asserts its outcome and that its
/// peak heap (input excluded) stays within `ceiling` bytes, printing both.
pub fn check_all(ceiling: usize, mut parse: impl FnMut(Format, &str) -> bool) {
    let _serial = serial();
    for case in cases() {
        let input = (case.build)();
        let limit = match case.format {
            Format::Json => csp_runtime::limits::MAX_JSON_LEN,
            Format::Text => csp_runtime::limits::MAX_TEXT_LEN,
        };
        assert!(input.len() <= limit, "{}: {} bytes", case.what, input.len());
        let start = std::time::Instant::now();
        let (peak, ok) = peak_of(|| parse(case.format, &input));
        eprintln!(
            "{:?} {}: {} bytes, peak {:.2} MiB, ok {ok}, {:.1?}",
            case.format,
            case.what,
            input.len(),
            peak as f64 / (1 << 20) as f64,
            start.elapsed()
        );
        assert_eq!(ok, case.valid, "{}", case.what);
        assert!(
            peak <= ceiling,
            "{}: {peak} bytes at once, over the ceiling of {ceiling}",
            case.what
        );
    }
}

const HEAD: &str = r#"{"version": 1, "observations": [{}], "actions": ["#;
const TEXT_HEAD: &str = "version: 1\nobs x0\n";
/// Arguments of the wide inputs: 1.3 million, about 16 MB of JSON.
const WIDE: usize = 1_300_000;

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

/// A full binary tree of `mul`s, 9 levels: 1023 nodes.
fn mul_tree(leaf: &str, call: fn(&str) -> String) -> String {
    let mut tree = String::from(leaf);
    for _ in 0..9 {
        tree = call(&tree);
    }
    tree
}

/// The arguments of each formula in the largest valid policy: 64 formulas of `MAX_NODES` nodes
/// in all.
const PER_FORMULA: usize = csp_runtime::limits::MAX_NODES / 64 - 1;

/// Every input: the JSON ones, then the text ones.
pub fn cases() -> Vec<Case> {
    use Format::{Json, Text};
    let case = |format, what, build, valid| Case {
        format,
        what,
        build,
        valid,
    };
    vec![
        case(
            Json,
            "one linear node of 1.3M args",
            || {
                format!(
                    r#"{HEAD}{{"op": "linear", "weights": [{}], "args": [{}]}}]}}"#,
                    list("1", WIDE),
                    list(r#"{"var":0}"#, WIDE)
                )
            },
            false,
        ),
        case(
            Json,
            "1.3M args before the weights",
            || {
                format!(
                    r#"{HEAD}{{"op": "linear", "args": [{}], "weights": [{}]}}]}}"#,
                    list(r#"{"var":0}"#, WIDE),
                    list("1", WIDE)
                )
            },
            false,
        ),
        case(
            Json,
            "nested arrays as actions",
            || format!(r#"{HEAD}{}]}}"#, list("[[[[0]]],[[[0]]]]", 900_000)),
            false,
        ),
        case(
            Json,
            "nested arrays as z",
            || {
                format!(
                    r#"{{"version": 1, "observations": [], "z": [{}], "actions": [0]}}"#,
                    list("[[],[[]]]", 1_600_000)
                )
            },
            false,
        ),
        case(
            Json,
            "one deep array",
            || {
                format!(
                    r#"{{"actions": {}"#,
                    "[".repeat(csp_runtime::limits::MAX_JSON_LEN - 20)
                )
            },
            false,
        ),
        case(
            Json,
            "a long escaped string",
            || {
                format!(
                    r#"{{"version": 1, "family": "{}", "observations": [], "actions": [0]}}"#,
                    "\\n".repeat(csp_runtime::limits::MAX_JSON_LEN / 2 - 64)
                )
            },
            false,
        ),
        case(
            Json,
            "a long string ending in an escape",
            || long_string("\\n"),
            false,
        ),
        case(Json, "a long string", || long_string(""), false),
        case(
            Json,
            "a long unknown key",
            || {
                format!(
                    r#"{{"version": 1, "observations": [], "actions": [0], "{}": 1}}"#,
                    "k".repeat(csp_runtime::limits::MAX_JSON_LEN - 80)
                )
            },
            false,
        ),
        case(
            Json,
            "the largest valid policy",
            || {
                let action = format!(
                    r#"{{"op":"linear","weights":[{}],"args":[{}],"bias":0.5}}"#,
                    list("0.123456789012345", PER_FORMULA),
                    list(r#"{"var":0}"#, PER_FORMULA)
                );
                format!(r#"{HEAD}{}]}}"#, list(&action, 64))
            },
            true,
        ),
        case(
            Json,
            "the largest valid policy of calls",
            || {
                let tree = mul_tree(r#"{"var":0}"#, |t| {
                    format!(r#"{{"op":"mul","args":[{t},{t}]}}"#)
                });
                format!(r#"{HEAD}{}]}}"#, list(&tree, 64))
            },
            true,
        ),
        case(
            Text,
            "a sum of 1.3M terms",
            || {
                format!(
                    "{TEXT_HEAD}a0 = tanh({})\n",
                    list("x0", WIDE).replace(',', "+")
                )
            },
            false,
        ),
        case(
            Text,
            "26 sums of 50k terms",
            || {
                let sum = format!("sin({})", list("x0", 50_000).replace(',', "+"));
                format!(
                    "{TEXT_HEAD}a0 = tanh({})\n",
                    list(&sum, 26).replace(',', "+")
                )
            },
            false,
        ),
        case(
            Text,
            "a call of 1.3M arguments",
            || format!("{TEXT_HEAD}a0 = tanh(sin({}))\n", list("x0", WIDE)),
            false,
        ),
        case(
            Text,
            "800k zero-weight terms",
            || {
                format!(
                    "{TEXT_HEAD}a0 = tanh({})\n",
                    list("0*x0", 800_000).replace(',', "+")
                )
            },
            false,
        ),
        case(
            Text,
            "the largest valid policy",
            || {
                let sum = list("0.123456789012345*x0", PER_FORMULA).replace(',', " + ");
                let mut text = String::from(TEXT_HEAD);
                for i in 0..64 {
                    text.push_str(&format!("a{i} = tanh({sum} + 0.5)\n"));
                }
                text
            },
            true,
        ),
        case(
            Text,
            "the largest valid policy of calls",
            || {
                let tree = mul_tree("x0", |t| format!("mul({t}, {t})"));
                let mut text = String::from(TEXT_HEAD);
                for i in 0..64 {
                    text.push_str(&format!("a{i} = tanh({tree})\n"));
                }
                text
            },
            true,
        ),
    ]
}

/// A string field of nearly `MAX_JSON_LEN` bytes ending in `tail`.
fn long_string(tail: &str) -> String {
    format!(
        r#"{{"version": 1, "family": "{}{tail}", "observations": [], "actions": [0]}}"#,
        "a".repeat(csp_runtime::limits::MAX_JSON_LEN - 80)
    )
}
