//! The C ABI's parse functions (csp-runtime-c): any bytes through `csp_policy_from_text` and
//! `csp_policy_from_json` get a status, never a caught panic, and a handle exactly when
//! csp-runtime itself accepts the bytes; a handle answers its queries and acts on a few states
//! in both precisions without a caught panic.
#![no_main]

use csp_runtime::Policy;
use csp_runtime_c::*;
use std::ptr::null_mut;

type ParseFn = unsafe extern "C" fn(
    *const std::ffi::c_char,
    usize,
    *mut *mut CspPolicy,
    *mut CspError,
) -> CspStatus;

fn exercise(parse: ParseFn, data: &[u8], accepted: bool) {
    let mut policy = null_mut();
    // SAFETY: `data` is live for the call, `policy` writable, no error struct.
    let status = unsafe { parse(data.as_ptr().cast(), data.len(), &mut policy, null_mut()) };
    assert_ne!(status, CspStatus::Panic, "a panic was caught");
    assert_eq!(status == CspStatus::Ok, accepted, "{status:?}");
    assert_eq!(policy.is_null(), !accepted);
    if policy.is_null() {
        return;
    }
    // SAFETY: a live handle, arrays of the lengths passed, freed once at the end.
    unsafe {
        let (n, a) = (csp_policy_obs_dim(policy), csp_policy_action_dim(policy));
        for i in 0..n {
            assert!(!csp_policy_obs_name(policy, i).is_null());
        }
        let len = csp_policy_to_text(policy, null_mut(), 0);
        assert!(len > 0);
        let obs: Vec<f64> = (0..3 * n).map(|i| (i as f64 * 0.7).sin() * 5.0).collect();
        let obs32: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
        let mut act = vec![0.0; 3 * a];
        let mut act32 = vec![0.0f32; 3 * a];
        for s in [
            csp_policy_act_f64(policy, obs.as_ptr(), n, act.as_mut_ptr(), a, null_mut()),
            csp_policy_act_f32(policy, obs32.as_ptr(), n, act32.as_mut_ptr(), a, null_mut()),
            csp_policy_act_batch_f64(
                policy,
                obs.as_ptr(),
                3 * n,
                act.as_mut_ptr(),
                3 * a,
                null_mut(),
            ),
            csp_policy_act_batch_f32(
                policy,
                obs32.as_ptr(),
                3 * n,
                act32.as_mut_ptr(),
                3 * a,
                null_mut(),
            ),
        ] {
            assert_ne!(s, CspStatus::Panic, "a panic was caught");
        }
        csp_policy_free(policy);
    }
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let text_ok = std::str::from_utf8(data)
        .is_ok_and(|s| Policy::parse(s).is_ok_and(|p| p.compile::<f64>().is_ok()));
    exercise(csp_policy_from_text, data, text_ok);
    let json_ok = Policy::from_json_slice(data).is_ok_and(|p| p.compile::<f64>().is_ok());
    exercise(csp_policy_from_json, data, json_ok);
});
