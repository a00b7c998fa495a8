//! What the two parsers promise on any input, checked on one input at a time. Shared by the
//! property tests (`tests/robustness.rs`) and the coverage-guided fuzz targets
//! (`csp-runtime/fuzz/`), so both hold the crate to one contract:
//!
//! - nothing panics;
//! - an error points inside the input (text: a line that exists and a column within it, or
//!   just past its end) and prints;
//! - whatever parses is valid, prints to a fixed point (`print(parse(s))` is canonical), goes
//!   through the other format unchanged, compiles in `f64` and in `f32` (unless a number is
//!   beyond `f32`'s range), and evaluates: the checked evaluation gives the tree evaluator's
//!   actions bit for bit, or reports a non-finite action.

use csp_runtime::{ErrorKind, EvalError, ParseError, Policy, Real};

/// The contract of [`Policy::parse`] on `text`; `Err` says how it was broken.
pub fn check_text(text: &str) -> Result<(), String> {
    match Policy::parse(text) {
        Ok(p) => {
            p.validate()
                .map_err(|e| format!("parsed but invalid: {e}"))?;
            let printed = p.to_text();
            let again =
                Policy::parse(&printed).map_err(|e| format!("reprint fails: {e}\n{printed}"))?;
            if again != p {
                return Err(format!("reprint parses to another policy:\n{printed}"));
            }
            if again.to_text() != printed {
                return Err(format!("printing is not a fixed point:\n{printed}"));
            }
            check_policy(&p)
        }
        Err(ParseError { line, column, .. }) => {
            let lines: Vec<&str> = text.split('\n').collect();
            if !(line >= 1 && line <= lines.len() + 1) {
                return Err(format!("error line {line} of {} lines", lines.len()));
            }
            if let Some(l) = lines.get(line - 1)
                && !(column >= 1 && column <= l.chars().count() + 1)
            {
                return Err(format!("error column {column} of {l:?}"));
            }
            let _ = Policy::parse(text).unwrap_err().to_string();
            Ok(())
        }
    }
}

/// The contract of [`Policy::from_json_slice`] on `bytes`.
pub fn check_json(bytes: &[u8]) -> Result<(), String> {
    match Policy::from_json_slice(bytes) {
        Ok(p) => {
            let back = Policy::from_json(&p.to_json());
            if back.as_ref() != Ok(&p) {
                return Err(format!("JSON round trip gives {back:?}"));
            }
            Policy::parse(&p.to_text()).map_err(|e| format!("text of a JSON policy: {e}"))?;
            check_policy(&p)
        }
        Err(e) => {
            let _ = e.to_string();
            Ok(())
        }
    }
}

/// A valid policy compiles in both float types and evaluates, on a few states, to the tree
/// evaluator's actions.
fn check_policy(p: &Policy) -> Result<(), String> {
    evaluates::<f64>(p)?;
    evaluates::<f32>(p)
}

fn evaluates<T: Real>(p: &Policy) -> Result<(), String> {
    let mut program = match p.compile::<T>() {
        Ok(program) => program,
        // `f32` cannot hold every finite `f64` constant.
        Err(e) if matches!(e.kind, ErrorKind::OutOfRange { .. }) && T::NAME == "f32" => {
            return Ok(());
        }
        Err(e) => return Err(format!("valid but does not compile: {e}")),
    };
    let n = p.obs_dim();
    for state in [0.0, 1.0, -3.5] {
        let obs: Vec<T> = (0..n)
            .map(|i| T::from_f64(state * (1.0 + i as f64 / 7.0)))
            .collect();
        let mut got = vec![T::ZERO; p.action_dim()];
        let mut want = vec![T::ZERO; p.action_dim()];
        p.act_reference(&obs, &mut want);
        match program.act_checked(&obs, &mut got) {
            Ok(()) | Err(EvalError::NonFiniteAction { .. }) => {}
            Err(e) => return Err(format!("checked evaluation fails: {e}")),
        }
        let same = got.iter().zip(&want).all(|(g, w)| {
            g.to_f64().to_bits() == w.to_f64().to_bits()
                || (g.to_f64().is_nan() && w.to_f64().is_nan())
        });
        if !same {
            return Err(format!("compiled {got:?} against the tree's {want:?}"));
        }
    }
    Ok(())
}
