//! The clock: SysTick, extended past its 24 bits by counting wraps, and its calibration in
//! executed instructions.
//!
//! Under `qemu-system-arm -icount shift=0` QEMU's virtual clock advances 1 ns per executed
//! guest instruction, and SysTick (clock source: the processor clock, 25 MHz on `mps2-an386`)
//! counts down in that virtual time, so a tick is a fixed number of instructions (nominally
//! 40). [`calibrate`] measures that number instead of trusting it: it times loops of a known
//! instruction count written in assembly (`subs; bne`, 2 instructions per iteration) at
//! several lengths and takes the slope, which also cancels the fixed cost of reading the
//! clock.
//!
//! The counter is 24 bits (about 671 million instructions at 40 per tick); its interrupt
//! counts wraps ([`on_systick`]), so [`now`] is a 64-bit tick count and windows of any length
//! are fine. Each wrap costs the handler's few instructions once per 2^24 ticks: negligible.

use core::sync::atomic::{AtomicU32, Ordering};

/// SysTick control and status: bit 0 enable, bit 1 interrupt on wrap, bit 2 processor clock.
const SYST_CSR: *mut u32 = 0xE000_E010 as *mut u32;
/// SysTick reload value: the counter restarts from it after reaching 0.
const SYST_RVR: *mut u32 = 0xE000_E014 as *mut u32;
/// SysTick current value (counts down; any write clears it).
const SYST_CVR: *mut u32 = 0xE000_E018 as *mut u32;

/// The largest reload value: a full 24-bit period of `RELOAD + 1` ticks.
const RELOAD: u32 = 0x00FF_FFFF;

/// Completed periods of the counter since [`start`].
static WRAPS: AtomicU32 = AtomicU32::new(0);

/// Starts SysTick from the processor clock with the wrap interrupt on.
pub fn start() {
    // SAFETY: the SysTick registers are architecturally defined on every Armv7-M core and
    // writing them has no effect beyond the timer.
    unsafe {
        SYST_CSR.write_volatile(0);
        SYST_RVR.write_volatile(RELOAD);
        SYST_CVR.write_volatile(0);
        SYST_CSR.write_volatile(0b111);
    }
}

/// Called by the SysTick exception (see `startup.rs`): the counter wrapped.
pub fn on_systick() {
    // Only this handler writes `WRAPS`, and it cannot preempt itself: a load and a store do.
    WRAPS.store(WRAPS.load(Ordering::Relaxed) + 1, Ordering::Relaxed);
}

/// Ticks since [`start`]. Reads the wrap count on both sides of the counter and retries if a
/// wrap came between (QEMU takes the pending interrupt right after the counter read, which
/// ends its translation block, so the second read sees it).
#[inline(always)]
pub fn now() -> u64 {
    loop {
        let before = WRAPS.load(Ordering::Relaxed);
        // SAFETY: reading SYST_CVR has no side effect.
        let count = unsafe { SYST_CVR.read_volatile() } & RELOAD;
        let after = WRAPS.load(Ordering::Relaxed);
        if before == after {
            return u64::from(before) * (u64::from(RELOAD) + 1) + u64::from(RELOAD - count);
        }
    }
}

/// Runs `subs r, #1; bne` `iterations` times (`2 * iterations` instructions, `iterations >= 1`)
/// and returns the ticks it took, clock reads included.
#[inline(never)]
fn time_loop(iterations: u32) -> u64 {
    let start = now();
    // SAFETY: a register count-down loop: touches no memory, only the flags and its register.
    unsafe {
        core::arch::asm!(
            "2:",
            "subs r0, #1",
            "bne 2b",
            inout("r0") iterations => _,
            options(nomem, nostack),
        );
    }
    now() - start
}

/// The result of [`calibrate`].
pub struct Calibration {
    /// Executed instructions per SysTick tick.
    pub instructions_per_tick: f64,
    /// `(iterations, ticks)` of each loop timed.
    pub points: [(u32, u64); 4],
    /// Largest distance of a point from the fitted line, in instructions.
    pub max_residual: f64,
    /// Instructions outside the loop (clock reads, call), the line's intercept.
    pub overhead: f64,
}

/// Loop lengths timed by [`calibrate`]: from 200 thousand to a billion instructions (the
/// longest crosses a wrap of the 24-bit counter, which checks the wrap counting).
const ITERATIONS: [u32; 4] = [100_000, 1_000_000, 10_000_000, 500_000_000];

/// Measures instructions per tick from loops of known length: the slope between the shortest
/// and the longest, and how far the other two lie from that line (a non-linear clock, or a
/// wrong wrap count, would show there).
pub fn calibrate() -> Calibration {
    let points = ITERATIONS.map(|n| (n, time_loop(n)));
    let (n0, t0) = points[0];
    let (n1, t1) = points[points.len() - 1];
    let instructions_per_tick = 2.0 * f64::from(n1 - n0) / (t1 - t0) as f64;
    let overhead = t0 as f64 * instructions_per_tick - 2.0 * f64::from(n0);
    let max_residual = points
        .iter()
        .map(|&(n, t)| libm::fabs(t as f64 * instructions_per_tick - overhead - 2.0 * f64::from(n)))
        .fold(0.0, f64::max);
    Calibration {
        instructions_per_tick,
        points,
        max_residual,
        overhead,
    }
}
