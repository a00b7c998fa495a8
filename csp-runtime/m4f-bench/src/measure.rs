//! Instructions per call: a window of calls timed with the calibrated clock, minus the same
//! window with an empty body.
//!
//! A window runs `calls` calls of a body, cycling through a slice of inputs, between two clock
//! reads. The body is a closure, so [`window`] is compiled once per body with the body inlined
//! into the loop (what a caller in firmware gets too; whether the measured function itself is
//! inlined is up to the compiler, as it would be there). The empty window runs the same loop
//! with a body that only hands the input to `black_box`; subtracting it removes the loop, the
//! input indexing and the clock reads, and leaves the call (argument passing and result
//! included) and what it executes.
//!
//! The tick is about 40 instructions, so a window's count is uncertain by about 2 ticks; over
//! the thousands of calls of a window that is a few hundredths of an instruction per call.

use crate::timer;
use core::hint::black_box;

/// Converts tick counts to instructions with the calibrated factor.
#[derive(Clone, Copy)]
pub struct Meter {
    instructions_per_tick: f64,
}

impl Meter {
    pub fn new(instructions_per_tick: f64) -> Self {
        Self {
            instructions_per_tick,
        }
    }

    /// Instructions per call of `body`, over `calls` calls cycling through `inputs`, minus the
    /// same loop whose body is `empty` (all that `body` does besides the work measured).
    pub fn per_call_minus<I>(
        &self,
        inputs: &[I],
        calls: u32,
        body: impl FnMut(&I),
        empty: impl FnMut(&I),
    ) -> f64 {
        let full = window(inputs, calls, body);
        let base = window(inputs, calls, empty);
        (full as f64 - base as f64) * self.instructions_per_tick / f64::from(calls)
    }

    /// [`Meter::per_call_minus`] with the empty body that only reads the input.
    pub fn per_call<I>(&self, inputs: &[I], calls: u32, body: impl FnMut(&I)) -> f64 {
        self.per_call_minus(inputs, calls, body, |x| {
            black_box(x);
        })
    }
}

/// Ticks taken by `calls` calls of `body`, the `i`-th with `inputs[i % inputs.len()]`.
#[inline(never)]
fn window<I>(inputs: &[I], calls: u32, mut body: impl FnMut(&I)) -> u64 {
    assert!(!inputs.is_empty(), "a window needs inputs");
    let start = timer::now();
    let mut i = 0;
    for _ in 0..calls {
        body(&inputs[i]);
        i += 1;
        if i == inputs.len() {
            i = 0;
        }
    }
    timer::now() - start
}
