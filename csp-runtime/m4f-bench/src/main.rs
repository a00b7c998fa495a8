//! Instructions per call of csp-runtime on an emulated Cortex-M4F.
//!
//! A bare-metal image for QEMU's `mps2-an386` (a Cortex-M4 with FPU), run with
//! `-icount shift=0` so that virtual time counts executed instructions. It times, with SysTick
//! calibrated against loops of known length ([`timer`]):
//!
//! - for each benchmark policy of csp-runtime, parsing the text, `Program<f32>::act`,
//!   `Program<f64>::act` (`f64` is software floating point on the M4F) and the Rust
//!   csp-export generated for it ([`policies`]), whose actions must equal each other and the
//!   build machine's bit for bit;
//! - single float functions: libm's and csp-runtime's own kernels ([`functions`]);
//!
//! and prints one line per measurement over semihosting ([`semihosting`]), then exits QEMU.
//! Sanity checks first: the calibration's linearity, an empty body (must give 0) and a body of
//! ten `nop`s (must give 10).
//!
//! The counts are of executed instructions, not cycles: see README.md.
#![no_std]
#![no_main]

extern crate alloc;

mod functions;
mod heap;
mod measure;
mod observations;
mod policies;
mod semihosting;
mod startup;
mod timer;

use core::hint::black_box;
use measure::Meter;
use semihosting::{fail, println};

/// Largest distance (in instructions) a calibration point may lie from the fitted line.
const MAX_CALIBRATION_RESIDUAL: f64 = 100.0;

/// Everything after start-up (`startup::reset` calls it once the FPU is on).
pub fn run() -> ! {
    timer::start();
    println!(
        "m4f-bench: csp-runtime on QEMU mps2-an386 (Cortex-M4F), counting executed instructions (-icount shift=0)"
    );
    let calibration = timer::calibrate();
    let k = calibration.instructions_per_tick;
    println!(
        "calibration: {k:.6} instructions per SysTick tick (slope over subs/bne loops; intercept {:.1} instructions, largest deviation from the line {:.2})",
        calibration.overhead, calibration.max_residual
    );
    for (iterations, ticks) in calibration.points {
        println!(
            "  loop of {} instructions: {ticks} ticks ({:.6} instructions per tick)",
            2 * u64::from(iterations),
            2.0 * f64::from(iterations) / ticks as f64
        );
    }
    if calibration.max_residual > MAX_CALIBRATION_RESIDUAL || !k.is_finite() || k <= 0.0 {
        fail(format_args!("calibration is not linear"));
    }
    let meter = Meter::new(k);
    sanity_checks(&meter);
    policies::run_all(&meter);
    functions::run_all(&meter);
    println!(
        "heap: at most {} of {} bytes used",
        heap::HEAP.peak(),
        heap::HEAP.capacity()
    );
    println!("m4f-bench: done");
    semihosting::exit_success()
}

/// An empty body must count 0 instructions per call, and ten `nop`s 10.
fn sanity_checks(meter: &Meter) {
    let inputs = [0u32; 16];
    let calls = 4096;
    let empty = meter.per_call(&inputs, calls, |x| {
        black_box(x);
    });
    let nops = meter.per_call(&inputs, calls, |x| {
        black_box(x);
        // SAFETY: `nop`s do nothing.
        unsafe {
            core::arch::asm!(
                "nop",
                "nop",
                "nop",
                "nop",
                "nop",
                "nop",
                "nop",
                "nop",
                "nop",
                "nop",
                options(nomem, nostack, preserves_flags)
            );
        }
    });
    println!("check: empty body: {empty:.2} instructions per call (expected 0)");
    println!("check: 10 x nop body: {nops:.2} instructions per call (expected 10)");
    if libm::fabs(empty) > 0.5 || libm::fabs(nops - 10.0) > 0.5 {
        fail(format_args!("the empty or nop body measured wrong"));
    }
}

/// `panic = "abort"`: print the panic and exit QEMU with a failure status.
#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    fail(format_args!("{info}"))
}
