// Shared by the two bare-metal Cortex-M4F images (examples/nostd-controller and
// csp-runtime/m4f-bench), through `#[path]`: what a reset handler does before any Rust code
// that touches statics or floats. Their linker scripts (`link.x`) define the symbols below.

unsafe extern "C" {
    static mut __sbss: u32;
    static mut __ebss: u32;
    static mut __sdata: u32;
    static mut __edata: u32;
    static __sidata: u32;
}

/// Coprocessor access control register: CP10 and CP11 are the FPU.
const CPACR: *mut u32 = 0xE000_ED88 as *mut u32;

/// Zeroes `.bss`, copies `.data`'s initial values from its load image, and turns the FPU on
/// (the `eabihf` target passes floats in FPU registers: any float instruction before this
/// faults).
///
/// # Safety
/// Call once, first thing in the reset handler, before any static is used.
pub unsafe fn prepare_ram_and_fpu() {
    // SAFETY: the linker script defines these symbols as word-aligned bounds of `.bss` and
    // `.data` in RAM and of `.data`'s load image; nothing has used RAM yet (the caller's
    // contract), and only raw pointers (no references) to the regions are formed.
    unsafe {
        let mut p = &raw mut __sbss;
        while p < &raw mut __ebss {
            p.write_volatile(0);
            p = p.add(1);
        }
        let (mut dst, mut src) = (&raw mut __sdata, &raw const __sidata);
        while dst < &raw mut __edata {
            dst.write_volatile(src.read());
            dst = dst.add(1);
            src = src.add(1);
        }
        // Full access to CP10 and CP11, then wait for it to take effect.
        CPACR.write_volatile(CPACR.read_volatile() | (0b1111 << 20));
        core::arch::asm!("dsb", "isb", options(nomem, nostack, preserves_flags));
    }
}
