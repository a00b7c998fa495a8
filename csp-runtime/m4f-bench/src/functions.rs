//! Single float functions: libm's `f32` functions and csp-runtime's own `f32` kernels.
//!
//! Each is called through a function pointer hidden from the optimiser, so every row is a real
//! call (not inlined into the loop, whatever its size) and the rows are comparable; the row
//! `call overhead` (a function that returns its argument) is what the call itself costs.
//! Inputs: [`N_INPUTS`] values evenly spread over `[-3, 3]`, or over `(0.01, 10]` for `log`.

use crate::measure::Meter;
use crate::semihosting::println;
use core::hint::black_box;

/// A function timed: its name and the function.
type Function = (&'static str, fn(f32) -> f32);

/// csp-runtime's own `f32` kernels, the ones its `f32` evaluation calls instead of libm's.
const OWN_KERNELS: &[Function] = &[
    ("csp_runtime::kernels::sinf", csp_runtime::kernels::sinf),
    ("csp_runtime::kernels::cosf", csp_runtime::kernels::cosf),
    ("csp_runtime::kernels::expf", csp_runtime::kernels::expf),
    ("csp_runtime::kernels::tanhf", csp_runtime::kernels::tanhf),
];

/// Input values per function.
const N_INPUTS: usize = 64;
/// Calls per window (each input 64 times).
const CALLS: u32 = 4096;

/// Returns its argument: the cost of a call and nothing else.
#[inline(never)]
fn identity(x: f32) -> f32 {
    x
}

/// libm's functions timed, by name.
const LIBM: &[Function] = &[
    ("libm::sinf", libm::sinf),
    ("libm::cosf", libm::cosf),
    ("libm::logf", libm::logf),
    ("libm::expf", libm::expf),
    ("libm::tanhf", libm::tanhf),
];

/// `N_INPUTS` values evenly spread over the domain of the function named `name`: `[-3, 3]`,
/// or `(0.01, 10]` for a logarithm (and anything else only defined for positive arguments).
fn inputs(name: &str) -> [f32; N_INPUTS] {
    let positive = name.contains("log") || name.contains("sqrt");
    core::array::from_fn(|k| {
        let k = k as f64;
        let n = N_INPUTS as f64;
        let x = if positive {
            0.01 + (10.0 - 0.01) * (k + 1.0) / n
        } else {
            -3.0 + 6.0 * k / (n - 1.0)
        };
        x as f32
    })
}

/// Instructions per call of `f` over the inputs for `name`.
fn time(meter: &Meter, name: &str, f: fn(f32) -> f32) -> f64 {
    let f = black_box(f);
    meter.per_call(&inputs(name), CALLS, |&x| {
        black_box(f(x));
    })
}

/// Times every function.
pub fn run_all(meter: &Meter) {
    let overhead = time(meter, "identity", identity);
    println!(
        "call overhead (fn pointer to a function returning its argument): {overhead:.1} instructions per call"
    );
    for &(name, f) in LIBM.iter().chain(OWN_KERNELS) {
        println!("{name}: {:.1} instructions per call", time(meter, name, f));
    }
}
