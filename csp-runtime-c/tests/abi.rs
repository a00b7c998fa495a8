//! The C ABI called as C calls it: results equal csp-runtime's own (bit for bit), every error is
//! a status with a message (and a line and column for syntax errors), null and length arguments
//! are refused, and no input makes a call panic. Random policies come from csp-runtime's
//! property-test strategies (`csp-runtime/tests/common`).

use csp_runtime::Policy;
use csp_runtime_c::*;
use proptest::prelude::*;
use std::ffi::{CStr, c_char};
use std::ptr::{null, null_mut};

#[path = "../../csp-runtime/tests/common/mod.rs"]
mod common;
mod shipped;
use shipped::shipped;

/// A handle freed on drop.
struct Handle(*mut CspPolicy);

impl Drop for Handle {
    fn drop(&mut self) {
        // SAFETY: null or a live handle, freed once.
        unsafe { csp_policy_free(self.0) }
    }
}

type ParseFn =
    unsafe extern "C" fn(*const c_char, usize, *mut *mut CspPolicy, *mut CspError) -> CspStatus;

fn parse_with(parse: ParseFn, bytes: &[u8]) -> Result<Handle, Box<CspError>> {
    let mut out = std::ptr::dangling_mut::<CspPolicy>(); // not null: a failure must reset it
    let mut err = CspError::empty();
    // SAFETY: `bytes` is live; `out` and `err` are writable.
    let status = unsafe { parse(bytes.as_ptr().cast(), bytes.len(), &mut out, &mut err) };
    if status == CspStatus::Ok {
        assert!(!out.is_null());
        Ok(Handle(out))
    } else {
        assert!(out.is_null(), "a failed parse leaves *out null");
        assert_eq!(err.status, status);
        assert_ne!(status, CspStatus::Panic, "{}", err.message());
        Err(Box::new(err))
    }
}

fn text(s: &str) -> Result<Handle, Box<CspError>> {
    parse_with(csp_policy_from_text, s.as_bytes())
}

fn json(s: &str) -> Result<Handle, Box<CspError>> {
    parse_with(csp_policy_from_json, s.as_bytes())
}

/// Equal bits, any NaN counting as the same NaN.
fn same_bits(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// The ABI's single-state, batch, f64 and f32 actions on `states` equal `Program`'s bit for bit.
fn assert_same_actions(h: &Handle, policy: &Policy, states: &[Vec<f64>]) {
    let (n, a) = (policy.obs_dim(), policy.action_dim());
    let mut p64 = policy.compile::<f64>().unwrap();
    let mut p32 = policy.compile::<f32>().ok();
    let flat: Vec<f64> = states.iter().flatten().copied().collect();
    let flat32: Vec<f32> = flat.iter().map(|&v| v as f32).collect();
    let mut batch = vec![0.0; states.len() * a];
    let mut batch32 = vec![0.0f32; states.len() * a];
    // SAFETY: live handle, arrays of the stated lengths.
    let (s64, s32) = unsafe {
        (
            csp_policy_act_batch_f64(
                h.0,
                flat.as_ptr(),
                flat.len(),
                batch.as_mut_ptr(),
                batch.len(),
                null_mut(),
            ),
            csp_policy_act_batch_f32(
                h.0,
                flat32.as_ptr(),
                flat32.len(),
                batch32.as_mut_ptr(),
                batch32.len(),
                null_mut(),
            ),
        )
    };
    let all_finite = states.iter().all(|obs| {
        let mut want = vec![0.0; a];
        p64.act(obs, &mut want);
        want.iter().all(|v| v.is_finite())
    });
    assert_eq!(s64 == CspStatus::Ok, all_finite, "{s64:?}");
    if p32.is_none() {
        assert_eq!(s32, CspStatus::NotRepresentableInFloat);
    }
    for (r, obs) in states.iter().enumerate() {
        let mut want = vec![0.0; a];
        let mut got = vec![0.0; a];
        p64.act(obs, &mut want);
        // SAFETY: as above.
        let s =
            unsafe { csp_policy_act_f64(h.0, obs.as_ptr(), n, got.as_mut_ptr(), a, null_mut()) };
        let ok = want.iter().all(|v| v.is_finite());
        assert_eq!(s == CspStatus::Ok, ok, "{s:?} for {obs:?}");
        for j in 0..a {
            assert!(same_bits(got[j], want[j]), "{} vs {}", got[j], want[j]);
            assert!(same_bits(batch[r * a + j], want[j]), "batch row {r}");
        }
        if let Some(p32) = p32.as_mut() {
            let o32: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
            let mut want32 = vec![0.0f32; a];
            let mut got32 = vec![0.0f32; a];
            p32.act(&o32, &mut want32);
            // SAFETY: as above.
            unsafe { csp_policy_act_f32(h.0, o32.as_ptr(), n, got32.as_mut_ptr(), a, null_mut()) };
            for j in 0..a {
                assert!(same_bits(got32[j].into(), want32[j].into()));
                assert!(
                    same_bits(batch32[r * a + j].into(), want32[j].into()),
                    "batch row {r}"
                );
            }
        }
    }
}

#[test]
fn shipped_policies_act_as_the_runtime_in_both_formats_and_precisions() {
    let states: Vec<Vec<f64>> = (0..500)
        .map(|i| {
            let t = i as f64;
            vec![
                (t * 0.37).sin() * 2.4,
                (t * 0.11).cos() * 3.0,
                (t * 0.53).sin() * 0.4,
                (t * 0.29).cos() * 4.0,
            ]
        })
        .collect();
    for s in shipped() {
        let h = if s.is_json {
            json(&s.source)
        } else {
            text(&s.source)
        }
        .unwrap_or_else(|e| panic!("{}: {}", s.path.display(), e.message()));
        assert_same_actions(&h, &s.policy, &states);
    }
}

#[test]
fn queries_report_the_policy() {
    let files = shipped();
    let first = files.iter().find(|s| !s.is_json).unwrap();
    let (source, policy) = (&first.source, &first.policy);
    let h = text(source).unwrap();
    // SAFETY: live handle throughout; returned strings live as long as it.
    unsafe {
        assert_eq!(csp_policy_obs_dim(h.0), 4);
        assert_eq!(csp_policy_action_dim(h.0), 1);
        assert_eq!(
            CStr::from_ptr(csp_policy_family(h.0)).to_str(),
            Ok("cartpole-fl-ood")
        );
        for i in 0..4 {
            let name = CStr::from_ptr(csp_policy_obs_name(h.0, i))
                .to_str()
                .unwrap();
            assert_eq!(name, policy.meta.obs_names[i]);
            let (mut lo, mut hi) = (0.0, 0.0);
            assert_eq!(
                csp_policy_obs_bounds(h.0, i, &mut lo, &mut hi, null_mut()),
                CspStatus::Ok
            );
            assert_eq!((lo, hi), (policy.meta.obs_low[i], policy.meta.obs_high[i]));
        }
        assert!(csp_policy_obs_name(h.0, 4).is_null());
        let (mut lo, mut hi) = (0.0, 0.0);
        assert_eq!(
            csp_policy_action_bounds(h.0, 0, &mut lo, &mut hi, null_mut()),
            CspStatus::Ok
        );
        assert_eq!((lo, hi), (-1.0, 1.0));
        let mut err = CspError::empty();
        assert_eq!(
            csp_policy_action_bounds(h.0, 1, &mut lo, &mut hi, &mut err),
            CspStatus::NotFound
        );
        assert_eq!(err.message(), "no action 1: the policy has 1");
        assert_eq!(csp_policy_task_count(h.0), 2);
        for (i, (name, value)) in policy.meta.task.iter().enumerate() {
            assert_eq!(
                CStr::from_ptr(csp_policy_task_name(h.0, i)).to_str(),
                Ok(name.as_str())
            );
            let mut v = 0.0;
            let cname = std::ffi::CString::new(name.as_str()).unwrap();
            assert_eq!(
                csp_policy_task_param(h.0, cname.as_ptr(), &mut v, null_mut()),
                CspStatus::Ok
            );
            assert_eq!(v, *value);
        }
        let mut v = 0.0;
        assert_eq!(
            csp_policy_task_param(h.0, c"gravity".as_ptr(), &mut v, &mut err),
            CspStatus::NotFound
        );
        assert_eq!(err.message(), "the policy has no task parameter `gravity`");
        // The text, snprintf-style: the full length, a cut copy with its NUL.
        let full = policy.to_text();
        assert_eq!(csp_policy_to_text(h.0, null_mut(), 0), full.len());
        let mut buf = vec![1 as c_char; full.len() + 1];
        assert_eq!(
            csp_policy_to_text(h.0, buf.as_mut_ptr(), buf.len()),
            full.len()
        );
        assert_eq!(CStr::from_ptr(buf.as_ptr()).to_str(), Ok(full.as_str()));
        let mut small = [1 as c_char; 11];
        assert_eq!(
            csp_policy_to_text(h.0, small.as_mut_ptr(), small.len()),
            full.len()
        );
        assert_eq!(CStr::from_ptr(small.as_ptr()).to_str(), Ok(&full[..10]));
        assert_eq!(
            CStr::from_ptr(csp_version()).to_str(),
            Ok(env!("CARGO_PKG_VERSION"))
        );
    }
}

#[test]
fn syntax_errors_carry_line_and_column() {
    let e = text("version: 1\nobs x0\na0 = tanh(x0 +* 2)\n")
        .err()
        .unwrap();
    assert_eq!(
        (e.status, e.line, e.column),
        (CspStatus::InvalidPolicy, 3, 15)
    );
    assert!(
        e.message().starts_with("line 3, column 15: "),
        "{}",
        e.message()
    );
    // The same error as the runtime's, in the same words.
    let want = Policy::parse("version: 1\nobs x0\na0 = tanh(x0 +* 2)\n").unwrap_err();
    assert_eq!(e.message(), want.to_string());
    let e = json("{\"version\": 1,\n \"actions\": [}").err().unwrap();
    assert_eq!((e.line, e.column), (2, 14), "{}", e.message());
    // Empty input: a position on the (only) line, not past it.
    let e = text("").err().unwrap();
    assert_eq!((e.line, e.column), (1, 1), "{}", e.message());
    let e = json("").err().unwrap();
    assert_eq!((e.line, e.column), (1, 1), "{}", e.message());
    // Invalid UTF-8: where the first bad byte is.
    let e = parse_with(csp_policy_from_text, b"version: 1\nobs x0: \xff\n")
        .err()
        .unwrap();
    assert_eq!((e.line, e.column), (2, 9), "{}", e.message());
    // Semantic errors of JSON name the path and have no position.
    let e = json(r#"{"version": 1, "observations": [{}], "actions": [{"var": 3}]}"#)
        .err()
        .unwrap();
    assert_eq!((e.line, e.column), (0, 0));
    assert!(e.message().starts_with("at actions[0]"), "{}", e.message());
}

#[test]
fn null_and_length_arguments_are_refused() {
    let h = text("version: 1\nobs x0\nobs x1\na0 = tanh(x0 - x1)\na1 = tanh(x1)\n").unwrap();
    let obs = [0.5, -0.25];
    let mut act = [0.0; 2];
    let mut err = CspError::empty();
    // SAFETY: every pointer is null, live or writable, as each call's case says.
    unsafe {
        let mut out = null_mut();
        assert_eq!(
            csp_policy_from_text(null(), 5, &mut out, &mut err),
            CspStatus::NullArgument
        );
        assert_eq!(err.message(), "buf is null");
        assert_eq!(
            csp_policy_from_text(c"version: 1".as_ptr(), 10, null_mut(), &mut err),
            CspStatus::NullArgument
        );
        // A null buffer of length 0 is an empty policy, refused as one.
        assert_eq!(
            csp_policy_from_json(null(), 0, &mut out, &mut err),
            CspStatus::InvalidPolicy
        );
        assert_eq!(
            csp_policy_act_f64(null_mut(), obs.as_ptr(), 2, act.as_mut_ptr(), 2, &mut err),
            CspStatus::NullArgument
        );
        assert_eq!(err.message(), "policy is null");
        assert_eq!(
            csp_policy_act_f64(h.0, null(), 2, act.as_mut_ptr(), 2, &mut err),
            CspStatus::NullArgument
        );
        assert_eq!(
            csp_policy_act_f64(h.0, obs.as_ptr(), 2, null_mut(), 2, &mut err),
            CspStatus::NullArgument
        );
        assert_eq!(
            csp_policy_act_f64(h.0, obs.as_ptr(), 1, act.as_mut_ptr(), 2, &mut err),
            CspStatus::WrongLength
        );
        assert_eq!(err.message(), "observation slice of 1 values, expected 2");
        assert_eq!(
            csp_policy_act_f64(h.0, obs.as_ptr(), 2, act.as_mut_ptr(), 1, &mut err),
            CspStatus::WrongLength
        );
        // Batches: whole rows only, and as many of each.
        let rows = [0.0; 6];
        let mut outs = [0.0; 6];
        assert_eq!(
            csp_policy_act_batch_f64(h.0, rows.as_ptr(), 6, outs.as_mut_ptr(), 6, &mut err),
            CspStatus::Ok
        );
        assert_eq!(
            csp_policy_act_batch_f64(h.0, rows.as_ptr(), 5, outs.as_mut_ptr(), 6, &mut err),
            CspStatus::WrongLength
        );
        assert_eq!(
            csp_policy_act_batch_f64(h.0, rows.as_ptr(), 6, outs.as_mut_ptr(), 5, &mut err),
            CspStatus::WrongLength
        );
        // An empty batch is fine, with null arrays too.
        assert_eq!(
            csp_policy_act_batch_f64(h.0, null(), 0, null_mut(), 0, &mut err),
            CspStatus::Ok
        );
        // Overlapping input and output.
        let mut both = [0.5, -0.25, 0.0];
        let p = both.as_mut_ptr();
        assert_eq!(
            csp_policy_act_f64(h.0, p, 2, p.add(1), 2, &mut err),
            CspStatus::InvalidArgument
        );
        assert_eq!(err.message(), "the observation and action arrays overlap");
        // Lengths that cannot be addressed.
        assert_eq!(
            csp_policy_act_batch_f64(
                h.0,
                obs.as_ptr(),
                usize::MAX / 4,
                act.as_mut_ptr(),
                2,
                &mut err
            ),
            CspStatus::InvalidArgument
        );
        // Non-finite observations: nothing is written.
        let nan = [f64::NAN, 0.0];
        act = [7.0, 7.0];
        assert_eq!(
            csp_policy_act_f64(h.0, nan.as_ptr(), 2, act.as_mut_ptr(), 2, &mut err),
            CspStatus::NonFiniteObservation
        );
        assert_eq!(act, [7.0, 7.0]);
        // Queries on null handles answer "nothing".
        assert_eq!(csp_policy_obs_dim(null()), 0);
        assert_eq!(csp_policy_action_dim(null()), 0);
        assert!(
            csp_policy_family(h.0).is_null(),
            "this policy names no family"
        );
        assert!(csp_policy_family(null()).is_null());
        assert!(csp_policy_obs_name(null(), 0).is_null());
        assert!(csp_policy_clone(null()).is_null());
        assert_eq!(csp_policy_to_text(null(), null_mut(), 0), 0);
        let (mut lo, mut hi) = (0.0, 0.0);
        assert_eq!(
            csp_policy_obs_bounds(null(), 0, &mut lo, &mut hi, &mut err),
            CspStatus::NullArgument
        );
        assert_eq!(
            csp_policy_obs_bounds(h.0, 0, null_mut(), &mut hi, &mut err),
            CspStatus::NullArgument
        );
        assert_eq!(
            csp_policy_task_param(h.0, null(), &mut lo, &mut err),
            CspStatus::NullArgument
        );
        csp_policy_free(null_mut());
        // Without an error struct the status alone comes back.
        assert_eq!(
            csp_policy_act_f64(h.0, obs.as_ptr(), 3, act.as_mut_ptr(), 2, null_mut()),
            CspStatus::WrongLength
        );
    }
}

#[test]
fn constants_beyond_float_are_refused_for_float_only() {
    let h = text("version: 1\nobs x0\na0 = tanh(sin(1e39*x0))\n").unwrap();
    let (obs, obs32) = ([0.3], [0.3f32]);
    let (mut a, mut a32) = ([0.0], [0.0f32]);
    let mut err = CspError::empty();
    // SAFETY: live handle and arrays.
    unsafe {
        assert_eq!(
            csp_policy_act_f64(h.0, obs.as_ptr(), 1, a.as_mut_ptr(), 1, &mut err),
            CspStatus::Ok
        );
        assert_eq!(
            csp_policy_act_f32(h.0, obs32.as_ptr(), 1, a32.as_mut_ptr(), 1, &mut err),
            CspStatus::NotRepresentableInFloat
        );
    }
    assert!(err.message().contains("f32"), "{}", err.message());
}

#[test]
fn status_strings_cover_every_code() {
    let mut seen = std::collections::BTreeSet::new();
    for code in 0..10 {
        // SAFETY: the strings are static and NUL-terminated.
        let s = unsafe { CStr::from_ptr(csp_status_str(code)) }
            .to_str()
            .unwrap();
        assert_ne!(s, "unknown status", "code {code}");
        seen.insert(s);
    }
    assert_eq!(seen.len(), 10, "one description per status");
    for code in [-1, 10, i32::MAX] {
        // SAFETY: as above.
        assert_eq!(
            unsafe { CStr::from_ptr(csp_status_str(code)) }.to_str(),
            Ok("unknown status")
        );
    }
}

#[test]
fn clones_act_independently_on_other_threads() {
    let files = shipped();
    let s = files
        .iter()
        .find(|s| s.path.ends_with("test-task-03.txt"))
        .unwrap();
    let h = text(&s.source).unwrap();
    let obs = [0.1, -0.2, 0.05, 0.3];
    let mut want = [0.0];
    // SAFETY: live handle and arrays.
    unsafe { csp_policy_act_f64(h.0, obs.as_ptr(), 4, want.as_mut_ptr(), 1, null_mut()) };
    /// A handle moved to another thread (the ABI's contract: one thread at a time per handle).
    struct Sendable(Handle);
    // SAFETY: a handle owns its data and is used by one thread at a time.
    unsafe impl Send for Sendable {}
    let threads: Vec<_> = (0..4)
        .map(|_| {
            // SAFETY: live handle.
            let c = Sendable(Handle(unsafe { csp_policy_clone(h.0) }));
            std::thread::spawn(move || {
                let c = c;
                let mut got = [0.0];
                for _ in 0..10_000 {
                    // SAFETY: this thread owns the clone.
                    unsafe {
                        csp_policy_act_f64(c.0.0, obs.as_ptr(), 4, got.as_mut_ptr(), 1, null_mut())
                    };
                }
                got[0].to_bits()
            })
        })
        .collect();
    for t in threads {
        assert_eq!(t.join().unwrap(), want[0].to_bits());
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(common::cases(256)))]

    /// Random policies through both formats: parsed as the runtime parses them, acting as the
    /// runtime acts.
    #[test]
    fn random_policies_act_as_the_runtime(policy in common::policy(), seed in 0u64..1000) {
        let canonical = Policy::parse(&policy.to_text());
        // Not every random tree is a valid policy (a constant can fold to infinity); the ABI's
        // refusals are `any_bytes_get_a_status`'s concern.
        prop_assume!(canonical.is_ok() && policy.validate().is_ok());
        let canonical = canonical.unwrap();
        let n = canonical.obs_dim();
        let states: Vec<Vec<f64>> = (0..9u64)
            .map(|r| (0..n).map(|i| (((seed + r) * 31 + i as u64) as f64 * 0.77).sin() * 3.0).collect())
            .collect();
        let h = text(&policy.to_text()).unwrap();
        assert_same_actions(&h, &canonical, &states);
        let h = json(&policy.to_json()).unwrap();
        assert_same_actions(&h, &policy, &states);
    }

    /// Arbitrary bytes, and valid policies with bytes changed: both parse functions answer a
    /// status (never a panic), and accept exactly what the runtime accepts.
    #[test]
    fn any_bytes_get_a_status(
        policy in common::policy(),
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..4),
        noise in prop::collection::vec(any::<u8>(), 0..200),
    ) {
        for (mut bytes, is_json) in [(policy.to_text().into_bytes(), false), (policy.to_json().into_bytes(), true), (noise.clone(), false), (noise, true)] {
            for (at, b) in &edits {
                if !bytes.is_empty() {
                    let i = at.index(bytes.len());
                    bytes[i] = *b;
                }
            }
            let got = parse_with(if is_json { csp_policy_from_json } else { csp_policy_from_text }, &bytes).is_ok();
            let want = if is_json {
                Policy::from_json_slice(&bytes).is_ok_and(|p| p.compile::<f64>().is_ok())
            } else {
                std::str::from_utf8(&bytes).ok().is_some_and(|s| Policy::parse(s).is_ok_and(|p| p.compile::<f64>().is_ok()))
            };
            prop_assert_eq!(got, want);
        }
    }
}
