//! A bare-metal controller's view of csp-runtime: parse a policy (text and JSON), compile it,
//! and evaluate it, with nothing but `core` and `alloc`.
//!
//! Built as a static library so no linker script or entry point is needed; the point is that it
//! compiles and links its own panic handler and allocator (see `Cargo.toml`).
#![no_std]

use core::alloc::{GlobalAlloc, Layout};
use core::cell::UnsafeCell;
use core::sync::atomic::{AtomicUsize, Ordering};
use csp_runtime::Policy;

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    loop {}
}

/// A bump allocator over a static arena (memory is never reused: enough for a check).
struct Bump {
    arena: UnsafeCell<[u8; ARENA]>,
    next: AtomicUsize,
}

const ARENA: usize = 64 * 1024;

// SAFETY: the arena is only handed out in disjoint pieces, claimed atomically through `next`.
unsafe impl Sync for Bump {}

// SAFETY: every returned block lies inside the arena, is aligned as asked, and is never handed
// out twice; `dealloc` does nothing, which is allowed.
unsafe impl GlobalAlloc for Bump {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let base = self.arena.get() as usize;
        let mut start = 0;
        let claimed = self
            .next
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |next| {
                start = (base + next).next_multiple_of(layout.align()) - base;
                let end = start.checked_add(layout.size())?;
                (end <= ARENA).then_some(end)
            });
        match claimed {
            Ok(_) => self.arena.get().cast::<u8>().wrapping_add(start),
            Err(_) => core::ptr::null_mut(),
        }
    }

    unsafe fn dealloc(&self, _ptr: *mut u8, _layout: Layout) {}
}

#[global_allocator]
static ALLOCATOR: Bump = Bump {
    arena: UnsafeCell::new([0; ARENA]),
    next: AtomicUsize::new(0),
};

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
