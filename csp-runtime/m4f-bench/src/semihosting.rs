//! ARM semihosting: the image's only output, and how it ends QEMU.
//!
//! A `bkpt 0xab` with an operation number in `r0` and its argument in `r1` is a call to the
//! debugger, here QEMU (`-semihosting-config enable=on,target=native`): `SYS_WRITE0` prints a
//! NUL-terminated string on QEMU's console, `SYS_EXIT` ends QEMU with an exit status (0 for
//! `ADP_Stopped_ApplicationExit`, 1 for any other reason). On a board without a debugger
//! attached the `bkpt` would fault; this image is only for QEMU.

use core::fmt::{self, Write};

/// `SYS_WRITE0`: `r1` points to a NUL-terminated string.
const SYS_WRITE0: u32 = 0x04;
/// `SYS_EXIT`: `r1` is the reason (on 32-bit targets the value itself, not a pointer).
const SYS_EXIT: u32 = 0x18;
/// Reason "the application exited normally": QEMU exits with status 0.
const ADP_STOPPED_APPLICATION_EXIT: u32 = 0x2_0026;
/// Reason "unknown run-time error": QEMU exits with status 1.
const ADP_STOPPED_RUN_TIME_ERROR_UNKNOWN: u32 = 0x2_0023;

/// One semihosting call.
///
/// # Safety
/// `arg` must be what operation `op` expects (for `SYS_WRITE0`, a pointer to a NUL-terminated
/// string that stays valid during the call).
unsafe fn call(op: u32, arg: u32) -> u32 {
    let mut r0 = op;
    // SAFETY: `bkpt 0xab` traps to QEMU's semihosting, which reads `r0` and `r1` (and the
    // memory `r1` points to, per the caller's contract) and writes the result to `r0`.
    unsafe {
        core::arch::asm!("bkpt 0xab", inout("r0") r0, in("r1") arg, options(nostack));
    }
    r0
}

/// Prints `bytes`, which must end in a NUL and contain no other.
fn write0(bytes: &[u8]) {
    debug_assert_eq!(bytes.iter().position(|&b| b == 0), Some(bytes.len() - 1));
    // SAFETY: `bytes` is NUL-terminated (checked by callers) and borrowed for the call.
    unsafe { call(SYS_WRITE0, bytes.as_ptr() as u32) };
}

/// Ends QEMU with exit status 0.
pub fn exit_success() -> ! {
    // SAFETY: `SYS_EXIT` takes the reason code by value.
    unsafe { call(SYS_EXIT, ADP_STOPPED_APPLICATION_EXIT) };
    halt()
}

/// Prints `message` on a line of its own and ends QEMU with exit status 1.
pub fn fail(message: fmt::Arguments<'_>) -> ! {
    let mut line = Line::new();
    let _ = write!(line, "m4f-bench: FAILED: {message}");
    line.print();
    exit_failure()
}

/// Ends QEMU with exit status 1.
pub fn exit_failure() -> ! {
    // SAFETY: `SYS_EXIT` takes the reason code by value.
    unsafe { call(SYS_EXIT, ADP_STOPPED_RUN_TIME_ERROR_UNKNOWN) };
    halt()
}

/// Where the core stays if the debugger ignored `SYS_EXIT`.
fn halt() -> ! {
    loop {
        core::hint::spin_loop();
    }
}

/// One line of output, formatted with `core::fmt` into a stack buffer (text past its capacity
/// is cut off) and printed with [`Line::print`], which adds the newline.
pub struct Line {
    bytes: [u8; Line::CAPACITY + 2],
    len: usize,
}

impl Line {
    /// Text bytes a line holds (the buffer has room for the newline and the NUL besides).
    pub const CAPACITY: usize = 510;

    pub fn new() -> Self {
        Self {
            bytes: [0; Self::CAPACITY + 2],
            len: 0,
        }
    }

    /// Prints the line and a newline.
    pub fn print(mut self) {
        self.bytes[self.len] = b'\n';
        self.bytes[self.len + 1] = 0;
        write0(&self.bytes[..self.len + 2]);
    }
}

impl Default for Line {
    fn default() -> Self {
        Self::new()
    }
}

impl Write for Line {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        // A NUL would end the string early: print it as `?`.
        for &b in s.as_bytes() {
            if self.len == Self::CAPACITY {
                break;
            }
            self.bytes[self.len] = if b == 0 { b'?' } else { b };
            self.len += 1;
        }
        Ok(())
    }
}

/// Prints one line formatted like `format!` (e.g. `println!("{x}: {y:.1}")`).
macro_rules! println {
    ($($arg:tt)*) => {{
        let mut line = $crate::semihosting::Line::new();
        let _ = core::fmt::Write::write_fmt(&mut line, format_args!($($arg)*));
        line.print();
    }};
}
pub(crate) use println;
