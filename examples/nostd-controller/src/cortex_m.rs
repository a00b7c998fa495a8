//! Start-up on a Cortex-M4F: the vector table, the reset handler, and where the outcome goes.
//!
//! At power-up the core loads the stack pointer from the first word of flash and jumps to the
//! reset vector (`link.x` places the table there). [`reset`] prepares RAM (copies `.data`,
//! zeroes `.bss`), turns the FPU on (the `eabihf` target uses hardware floats; any float
//! instruction before this would fault), runs one closed-loop episode and stores the outcome in
//! [`OUTCOME_STEPS`] and [`OUTCOME_RETURN_BITS`] (read them with a debugger), then sleeps.

use core::sync::atomic::{AtomicU32, Ordering};

/// Steps of the last episode (0 until it finished).
#[unsafe(no_mangle)]
pub static OUTCOME_STEPS: AtomicU32 = AtomicU32::new(0);
/// `f32::to_bits` of the last episode's return.
#[unsafe(no_mangle)]
pub static OUTCOME_RETURN_BITS: AtomicU32 = AtomicU32::new(0);
/// Faults counted by the controller in the last episode.
#[unsafe(no_mangle)]
pub static OUTCOME_FAULTS: AtomicU32 = AtomicU32::new(0);

/// Zeroing `.bss`, copying `.data`, the FPU on: shared with the other Cortex-M4F image.
#[path = "../../../build-support/cortex_m_start.rs"]
mod start;

/// The reset vector (entry 1 of the table; entry 0 is the initial stack pointer from `link.x`).
#[unsafe(link_section = ".vector_table.reset_vector")]
#[unsafe(no_mangle)]
pub static RESET_VECTOR: unsafe extern "C" fn() -> ! = reset;

/// Entries 2-15: NMI, HardFault, MemManage, BusFault, UsageFault, four reserved, SVCall,
/// DebugMonitor, reserved, PendSV, SysTick. None is expected; each stops in [`fault`].
#[unsafe(link_section = ".vector_table.exceptions")]
#[unsafe(no_mangle)]
pub static EXCEPTIONS: [Option<unsafe extern "C" fn() -> !>; 14] = [
    Some(fault),
    Some(fault),
    Some(fault),
    Some(fault),
    Some(fault),
    None,
    None,
    None,
    None,
    Some(fault),
    Some(fault),
    None,
    Some(fault),
    Some(fault),
];

/// Prepares RAM and the FPU, then runs the firmware.
///
/// # Safety
/// Only the hardware calls this, once, at reset (the vector table names it).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn reset() -> ! {
    // SAFETY: the hardware runs this once, at reset, before anything else (our contract).
    unsafe { start::prepare_ram_and_fpu() };
    firmware()
}

/// Everything that uses floats, kept out of [`reset`] so no float instruction can run before
/// the FPU is on.
#[inline(never)]
fn firmware() -> ! {
    let outcome = crate::run_episode();
    OUTCOME_STEPS.store(outcome.steps, Ordering::Relaxed);
    OUTCOME_RETURN_BITS.store(outcome.ret.to_bits(), Ordering::Relaxed);
    OUTCOME_FAULTS.store(outcome.faults, Ordering::Relaxed);
    loop {
        // SAFETY: `wfi` only waits for an interrupt.
        unsafe { core::arch::asm!("wfi", options(nomem, nostack, preserves_flags)) };
    }
}

/// Any unexpected exception stops here (a debugger shows where).
unsafe extern "C" fn fault() -> ! {
    loop {
        core::hint::spin_loop();
    }
}
