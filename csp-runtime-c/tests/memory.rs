//! The memory ceiling of the C ABI's parse functions: every input within the size limits is
//! refused or parsed, validated and compiled (for `double` and `float`) without holding more
//! than `csp_runtime::limits::MAX_PARSE_MEMORY` (16 MiB) of heap at once, the handle included.
//! The inputs and the counting allocator are csp-runtime's (`csp-runtime/tests/ceiling`).

use csp_runtime::limits::MAX_PARSE_MEMORY;
use csp_runtime_c::{CspStatus, csp_policy_free, csp_policy_from_json, csp_policy_from_text};

#[path = "../../csp-runtime/tests/ceiling/mod.rs"]
mod ceiling;
use ceiling::{Counting, Format};

#[global_allocator]
static ALLOCATOR: Counting = Counting;

#[test]
fn inputs_within_the_size_limit_stay_under_the_memory_ceiling() {
    ceiling::check_all(MAX_PARSE_MEMORY, |format, input| {
        let parse = match format {
            Format::Json => csp_policy_from_json,
            Format::Text => csp_policy_from_text,
        };
        let mut policy = std::ptr::null_mut();
        // SAFETY: `input` is live for the call; `policy` is writable; no error struct.
        let status = unsafe {
            parse(
                input.as_ptr().cast(),
                input.len(),
                &mut policy,
                std::ptr::null_mut(),
            )
        };
        assert_eq!(status == CspStatus::Ok, !policy.is_null());
        // SAFETY: null or a handle from the parse above, freed once (inside the measured call,
        // so the peak includes the whole handle).
        unsafe { csp_policy_free(policy) };
        status == CspStatus::Ok
    });
}
