//! A bare-metal cart-pole controller around a generated closed-form CSP policy.
//!
//! The control law is the Rust module csp-export generated for one test task
//! (`../policies/cartpole/test-task-00.rs`, compiled in with `include!`): a few additions,
//! multiplications and one `sin`, in `f32`, through csp-kernels (the runtime's arithmetic, no
//! allocation). Around it:
//!
//! - [`controller`]: the part that would ship on a real board: checks the sensor values,
//!   evaluates the policy, checks and clamps the command;
//! - [`plant`]: a cart-pole model with the task's force magnitude and pole length (from the
//!   policy's JSON twin, read by `build.rs`). It stands in for the physical cart and motor so
//!   the firmware has something to balance; on hardware, sensor reads and a motor driver take
//!   its place. It is csp-envs' cart-pole equations in `f32` (csp-envs itself needs std);
//! - the entry point: on the bare-metal target (`target_os = "none"`, e.g.
//!   `thumbv7em-none-eabihf`) the reset handler and vector table of [`cortex_m`], which run one
//!   episode and leave the outcome in statics for a debugger; on the host (the fallback check)
//!   a C `main` that runs the same episode and prints the outcome through libc's `write`.
//!
//! `#![no_std]` with its own `#[panic_handler]`: if `std` slipped in through any dependency,
//! the build fails with "found duplicate lang item `panic_impl`" on the host, and cannot
//! build at all on the bare-metal target.
#![no_std]
#![no_main]

mod controller;
#[cfg(target_os = "none")]
mod cortex_m;
#[cfg(not(target_os = "none"))]
mod host;
mod plant;

/// The generated policy (csp-export's Rust output, unchanged).
#[expect(
    dead_code,
    reason = "the generated module also has f64 and pre-tanh functions this firmware does not use"
)]
mod policy {
    include!("../../policies/cartpole/test-task-00.rs");
}

/// The task the policy was exported for (written by `build.rs` from the policy's JSON twin).
mod task {
    include!(concat!(env!("OUT_DIR"), "/task.rs"));
}

/// What one closed-loop episode did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    /// Control steps until the pole fell, the cart left the track, or the horizon.
    pub steps: u32,
    /// Return of the episode: +1 per step, as in the task family.
    pub ret: f32,
    /// Steps where the controller refused a non-finite sensor value or command.
    pub faults: u32,
}

/// Steps per episode (the task family's horizon).
pub const HORIZON: u32 = 200;

/// One episode: the controller balancing the plant from a small initial offset.
pub fn run_episode() -> Outcome {
    let mut plant = plant::CartPole::new(task::FORCE_MAG, task::LENGTH, [0.02, -0.03, 0.04, 0.01]);
    let mut ctrl = controller::Controller::new();
    let mut ret = 0.0;
    let mut steps = 0;
    while steps < HORIZON {
        let obs = plant.observe();
        let action = ctrl.action(&obs);
        let alive = plant.step(action);
        ret += 1.0;
        steps += 1;
        if !alive {
            break;
        }
    }
    Outcome {
        steps,
        ret,
        faults: ctrl.faults(),
    }
}

/// `panic = "abort"`: nothing in this crate panics on purpose; should anything, stop here.
#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    loop {
        core::hint::spin_loop();
    }
}
