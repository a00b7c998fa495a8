//! A bare-metal controller's view of csp-runtime: parse a policy (text and JSON), compile it,
//! and evaluate it, with nothing but `core` and `alloc`.
//!
//! Built as a static library so no linker script or entry point is needed; the point is that it
//! compiles and links its own panic handler and allocator (see `Cargo.toml`).
#![no_std]

use csp_runtime::Policy;

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    loop {}
}

#[path = "../../../build-support/bump_heap.rs"]
#[allow(
    dead_code,
    reason = "the check needs only the allocator, not its rewind and peak"
)]
mod bump;

/// The allocator (memory is never reused: enough for a check).
#[global_allocator]
static ALLOCATOR: bump::Bump<{ 64 * 1024 }> = bump::Bump::new();

const TEXT: &str = "version: 1
obs x0: pole_angle in [-0.42, 0.42]
obs x1: pole_velocity
action a0: in [-10, 10]
a0 = tanh(2.5*x0 + 0.4*sin(x1) + mul(x0, x1) - div(x1, exp(x0)))
";

const JSON: &str = r#"{"version": 1, "observations": [{"name": "a"}, {"name": "b"}],
  "actions": [{"op": "linear", "weights": [2.5, 0.4], "bias": 0.0,
               "args": [{"var": 0}, {"op": "sin", "args": [{"var": 1}]}]}]}"#;

/// The action of the built-in text policy for `(x0, x1)` in f32, or NaN if anything failed.
#[unsafe(no_mangle)]
pub extern "C" fn csp_check_text_action(x0: f32, x1: f32) -> f32 {
    let Ok(policy) = Policy::parse(TEXT) else {
        return f32::NAN;
    };
    let Ok(mut program) = policy.compile::<f32>() else {
        return f32::NAN;
    };
    let mut action = [0.0f32];
    match program.act_checked(&[x0, x1], &mut action) {
        Ok(()) => action[0],
        Err(_) => f32::NAN,
    }
}

/// The action of the built-in JSON policy for `(x0, x1)` in f64, or NaN if anything failed.
#[unsafe(no_mangle)]
pub extern "C" fn csp_check_json_action(x0: f64, x1: f64) -> f64 {
    let Ok(policy) = Policy::from_json(JSON) else {
        return f64::NAN;
    };
    let Ok(mut program) = policy.compile::<f64>() else {
        return f64::NAN;
    };
    let mut action = [0.0f64];
    program.act(&[x0, x1], &mut action);
    // Printing is part of the runtime too.
    if policy.to_text().is_empty() || policy.to_json().is_empty() {
        return f64::NAN;
    }
    action[0]
}
