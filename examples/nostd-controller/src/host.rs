//! The host fallback: a C `main` (libc's start-up code calls it) that runs one episode and
//! prints its outcome with libc's `write`. Still `#![no_std]`: no `std`, no allocator; text is
//! formatted into a stack buffer with `core::fmt`.

use core::fmt::Write;

unsafe extern "C" {
    /// POSIX `write(2)`.
    fn write(fd: i32, buf: *const u8, count: usize) -> isize;
}

/// A fixed-size text buffer for `core::fmt` (output past its end is cut off).
struct Buffer {
    bytes: [u8; 256],
    len: usize,
}

impl Write for Buffer {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let n = s.len().min(self.bytes.len() - self.len);
        self.bytes[self.len..self.len + n].copy_from_slice(&s.as_bytes()[..n]);
        self.len += n;
        Ok(())
    }
}

/// Runs one episode; exit status 0 when no fault occurred.
#[unsafe(no_mangle)]
pub extern "C" fn main(_argc: i32, _argv: *const *const u8) -> i32 {
    let outcome = crate::run_episode();
    let mut out = Buffer {
        bytes: [0; 256],
        len: 0,
    };
    let _ = writeln!(
        out,
        "nostd-controller: task force_mag = {}, length = {}: return {} in {} steps (horizon {}), {} faults",
        crate::task::FORCE_MAG,
        crate::task::LENGTH,
        outcome.ret,
        outcome.steps,
        crate::HORIZON,
        outcome.faults
    );
    // SAFETY: `out.bytes[..out.len]` is initialised memory owned by this frame; fd 1 is stdout.
    unsafe { write(1, out.bytes.as_ptr(), out.len) };
    i32::from(outcome.faults != 0)
}

/// Referenced by the precompiled `core` of unwinding host targets; with `panic = "abort"`
/// nothing ever unwinds, so it is never called.
#[unsafe(no_mangle)]
pub extern "C" fn rust_eh_personality() {}
