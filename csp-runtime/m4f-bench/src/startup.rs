//! Start-up on the Cortex-M4F: the vector table, the reset handler, the fault handlers.
//!
//! At reset the core loads the stack pointer from word 0 of the code memory and jumps to the
//! reset vector (`link.x` places the table at address 0, where QEMU's `mps2-an386` has its code
//! SRAM). [`reset`] prepares RAM (copies `.data`, zeroes `.bss`) and turns the FPU on (the
//! `eabihf` target passes floats in FPU registers; any float instruction before this faults),
//! then runs [`crate::run`]. SysTick's interrupt extends the 24-bit timer
//! ([`crate::timer::on_systick`]); any other exception prints what it was and exits QEMU with a
//! failure status, so a fault shows as an error instead of a hang.

use crate::semihosting;

/// Zeroing `.bss`, copying `.data`, the FPU on: shared with the other Cortex-M4F image.
#[path = "../../../build-support/cortex_m_start.rs"]
mod start;

/// The reset vector (entry 1 of the table; entry 0 is the initial stack pointer from `link.x`).
#[unsafe(link_section = ".vector_table.reset_vector")]
#[unsafe(no_mangle)]
pub static RESET_VECTOR: unsafe extern "C" fn() -> ! = reset;

/// Entries 2-15: NMI, HardFault, MemManage, BusFault, UsageFault, four reserved, SVCall,
/// DebugMonitor, reserved, PendSV, SysTick.
#[unsafe(link_section = ".vector_table.exceptions")]
#[unsafe(no_mangle)]
pub static EXCEPTIONS: [Option<unsafe extern "C" fn()>; 14] = [
    Some(nmi),
    Some(hard_fault),
    Some(mem_manage),
    Some(bus_fault),
    Some(usage_fault),
    None,
    None,
    None,
    None,
    Some(unexpected),
    Some(unexpected),
    None,
    Some(unexpected),
    Some(systick),
];

/// Prepares RAM and the FPU, then runs the benchmark.
///
/// # Safety
/// Only the hardware calls this, once, at reset (the vector table names it).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn reset() -> ! {
    // SAFETY: the hardware runs this once, at reset, before anything else (our contract).
    unsafe { start::prepare_ram_and_fpu() };
    crate::run()
}

/// SysTick: one more wrap of the 24-bit counter.
unsafe extern "C" fn systick() {
    crate::timer::on_systick();
}

unsafe extern "C" fn nmi() {
    semihosting::fail(format_args!("exception: NMI"));
}

unsafe extern "C" fn hard_fault() {
    semihosting::fail(format_args!("exception: HardFault"));
}

unsafe extern "C" fn mem_manage() {
    semihosting::fail(format_args!("exception: MemManage"));
}

unsafe extern "C" fn bus_fault() {
    semihosting::fail(format_args!("exception: BusFault"));
}

unsafe extern "C" fn usage_fault() {
    semihosting::fail(format_args!("exception: UsageFault"));
}

unsafe extern "C" fn unexpected() {
    semihosting::fail(format_args!(
        "exception: SVCall, DebugMonitor or PendSV (none is used)"
    ));
}
