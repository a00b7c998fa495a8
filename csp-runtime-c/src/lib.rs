//! # csp-runtime-c
//!
//! The C ABI of csp-runtime, for controllers written in C or C++: parse a policy (text or
//! JSON) from a buffer, read its dimensions, names, bounds and task parameters, and evaluate it
//! in `double` or `float`, one state or a batch at a time. The header is
//! `include/csp_runtime.h`, generated from this file by cbindgen (`tests/header.rs` fails when
//! the checked-in copy is stale).
//!
//! ## Contract
//! - Every fallible function returns a [`CspStatus`] and, when its `err` argument is not null,
//!   fills that [`CspError`] (status, line and column of a parse error, a message). Errors never
//!   allocate: the message lives in the caller's struct.
//! - Pointer arguments are checked for null (a null buffer with length 0 is an empty buffer),
//!   lengths are checked against the policy's dimensions, and input and output arrays must not
//!   overlap (refused when they do).
//! - No panic crosses the boundary: every entry point runs under `catch_unwind` and reports a
//!   caught panic as [`CspStatus::Panic`] (a bug in this crate; the handle stays usable). This
//!   needs the default `panic = "unwind"`; a build with `panic = "abort"` aborts instead.
//! - Threads: a [`CspPolicy`] handle may be moved between threads but is not safe to use from
//!   two threads at once (evaluation writes its scratch registers): give each thread its own
//!   ([`csp_policy_clone`]) or guard it with a mutex. Different handles are independent, and
//!   the parse functions may run concurrently.
//! - Evaluation after parsing allocates nothing and equals csp-runtime's `Program::act` bit for
//!   bit (it is that function).
//!
//! Every entry point's `unsafe` contract is the usual C one: a non-null pointer points to as
//! many valid elements as its length argument says, and a handle comes from a parse function
//! or [`csp_policy_clone`] and is freed once.

use csp_runtime::{EvalError, ParseError, Policy, PolicyError, Program, Real};
use std::ffi::{CStr, CString, c_char, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// What a call did. `CSP_STATUS_OK` is 0; every other value is an error.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CspStatus {
    /// Success.
    Ok = 0,
    /// A required pointer argument was null.
    NullArgument = 1,
    /// The buffer is not a valid policy: a syntax error (with line and column), a limit, or an
    /// invalid policy (see the message).
    InvalidPolicy = 2,
    /// The policy is valid but has a constant that `float` cannot hold: evaluate it in `double`.
    NotRepresentableInFloat = 3,
    /// An array length does not match the policy's dimensions (times the batch size).
    WrongLength = 4,
    /// An observation is NaN or infinite (nothing was evaluated).
    NonFiniteObservation = 5,
    /// An action came out NaN (the output holds it); finite observations near the largest
    /// double can overflow a linear combination.
    NonFiniteAction = 6,
    /// An index or name that the policy does not have.
    NotFound = 7,
    /// An argument that is not null but unusable: overlapping input and output arrays, or an
    /// array too large to address.
    InvalidArgument = 8,
    /// A panic inside the runtime was caught (a bug: please report it with the input).
    Panic = 9,
}

/// Capacity of `CspError::message`, NUL included.
pub const CSP_ERROR_MESSAGE_LEN: usize = 256;

/// The details of a failed call, filled by the callee when the caller passes one.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct CspError {
    /// The status the call returned.
    pub status: CspStatus,
    /// 1-based line of a syntax error in the text or JSON, 0 when the error has no position.
    pub line: u32,
    /// 1-based column (characters) of a syntax error, 0 when the error has no position.
    pub column: u32,
    /// What went wrong, in English: NUL-terminated UTF-8, cut at a character boundary when
    /// longer than the buffer.
    pub message: [c_char; CSP_ERROR_MESSAGE_LEN],
}

impl CspError {
    /// An error struct to pass to the ABI (status `Ok`, empty message): for Rust callers.
    pub fn empty() -> Self {
        Self {
            status: CspStatus::Ok,
            line: 0,
            column: 0,
            message: [0; CSP_ERROR_MESSAGE_LEN],
        }
    }

    /// The message, as Rust text.
    pub fn message(&self) -> String {
        let bytes: Vec<u8> = self
            .message
            .iter()
            .take_while(|&&c| c != 0)
            .map(|&c| c as u8)
            .collect();
        String::from_utf8_lossy(&bytes).into_owned()
    }
}

/// A parsed, validated and compiled policy. Opaque to C: create it with
/// `csp_policy_from_text` or `csp_policy_from_json`, free it with `csp_policy_free`.
#[derive(Debug, Clone)]
pub struct CspPolicy {
    policy: Policy,
    f64: Program<f64>,
    /// `Err` with the reason when a constant does not fit in `f32`.
    f32: Result<Program<f32>, PolicyError>,
    family: Option<CString>,
    obs_names: Vec<CString>,
    task_names: Vec<CString>,
}

/// An error of this crate on its way to a `CspError`.
struct Failure {
    status: CspStatus,
    line: usize,
    column: usize,
    message: String,
}

impl Failure {
    fn new(status: CspStatus, message: impl Into<String>) -> Self {
        Self {
            status,
            line: 0,
            column: 0,
            message: message.into(),
        }
    }
}

impl From<ParseError> for Failure {
    fn from(e: ParseError) -> Self {
        Self {
            status: CspStatus::InvalidPolicy,
            line: e.line,
            column: e.column,
            message: e.to_string(),
        }
    }
}

impl From<PolicyError> for Failure {
    fn from(e: PolicyError) -> Self {
        let (line, column) = match e.kind {
            csp_runtime::ErrorKind::JsonSyntax { line, column, .. } => (line, column),
            _ => (0, 0),
        };
        Self {
            status: CspStatus::InvalidPolicy,
            line,
            column,
            message: e.to_string(),
        }
    }
}

impl From<EvalError> for Failure {
    fn from(e: EvalError) -> Self {
        let status = match e {
            EvalError::ObsLength { .. } | EvalError::ActionLength { .. } => CspStatus::WrongLength,
            EvalError::NonFiniteObservation { .. } => CspStatus::NonFiniteObservation,
            EvalError::NonFiniteAction { .. } => CspStatus::NonFiniteAction,
            _ => CspStatus::InvalidArgument,
        };
        Self::new(status, e.to_string())
    }
}

type Outcome = Result<(), Failure>;

/// Runs `f` with panics caught, writes its failure into `err` (when not null) and returns the
/// status.
///
/// # Safety
/// `err` is null or points to a writable `CspError`.
unsafe fn guarded(err: *mut CspError, f: impl FnOnce() -> Outcome) -> CspStatus {
    let failure = match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => return CspStatus::Ok,
        Ok(Err(failure)) => failure,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            Failure::new(CspStatus::Panic, format!("internal error (panic): {what}"))
        }
    };
    // SAFETY: the caller passes null or a writable CspError.
    if let Some(err) = unsafe { err.as_mut() } {
        fill(err, &failure);
    }
    failure.status
}

/// Copies `failure` into `err`, the message cut at a character boundary to fit with its NUL.
fn fill(err: &mut CspError, failure: &Failure) {
    err.status = failure.status;
    err.line = u32::try_from(failure.line).unwrap_or(u32::MAX);
    err.column = u32::try_from(failure.column).unwrap_or(u32::MAX);
    let mut end = failure.message.len().min(CSP_ERROR_MESSAGE_LEN - 1);
    while !failure.message.is_char_boundary(end) {
        end -= 1;
    }
    let bytes = &failure.message.as_bytes()[..end];
    for (slot, &b) in err.message.iter_mut().zip(bytes) {
        *slot = b as c_char;
    }
    err.message[end] = 0;
}

/// The slice behind a C array, checked: null is refused unless `len` is 0, and `len` elements
/// must be addressable.
///
/// # Safety
/// A non-null `ptr` points to `len` initialised elements that outlive `'a`.
unsafe fn input<'a, T>(ptr: *const T, len: usize, what: &str) -> Result<&'a [T], Failure> {
    if ptr.is_null() {
        if len == 0 {
            return Ok(&[]);
        }
        return Err(Failure::new(
            CspStatus::NullArgument,
            format!("{what} is null"),
        ));
    }
    check_size::<T>(len, what)?;
    // SAFETY: non-null, and the caller vouches for `len` elements.
    Ok(unsafe { std::slice::from_raw_parts(ptr, len) })
}

/// [`input`] for an output array.
///
/// # Safety
/// A non-null `ptr` points to `len` writable elements that outlive `'a` and nothing else refers
/// to them during the call.
unsafe fn output<'a, T>(ptr: *mut T, len: usize, what: &str) -> Result<&'a mut [T], Failure> {
    if ptr.is_null() {
        if len == 0 {
            return Ok(&mut []);
        }
        return Err(Failure::new(
            CspStatus::NullArgument,
            format!("{what} is null"),
        ));
    }
    check_size::<T>(len, what)?;
    // SAFETY: non-null, and the caller vouches for `len` writable, unaliased elements.
    Ok(unsafe { std::slice::from_raw_parts_mut(ptr, len) })
}

fn check_size<T>(len: usize, what: &str) -> Outcome {
    if len
        .checked_mul(size_of::<T>())
        .is_none_or(|b| b > isize::MAX as usize)
    {
        return Err(Failure::new(
            CspStatus::InvalidArgument,
            format!("{what}: {len} elements cannot be addressed"),
        ));
    }
    Ok(())
}

/// Refuses an output array that shares memory with the input array (the Rust slices made from
/// them must not alias).
fn check_disjoint<T>(obs: *const T, obs_len: usize, out: *mut T, out_len: usize) -> Outcome {
    let end = |p: usize, len: usize| p.saturating_add(len.saturating_mul(size_of::<T>()));
    let (a, b) = (obs as usize, out as usize);
    let (a_end, b_end) = (end(a, obs_len), end(b, out_len));
    if obs_len > 0 && out_len > 0 && a < b_end && b < a_end {
        return Err(Failure::new(
            CspStatus::InvalidArgument,
            "the observation and action arrays overlap",
        ));
    }
    Ok(())
}

/// The handle behind `policy`, or a null-argument failure.
///
/// # Safety
/// `policy` is null or a live handle with no other reference to it during the call.
unsafe fn handle<'a>(policy: *mut CspPolicy) -> Result<&'a mut CspPolicy, Failure> {
    // SAFETY: per the contract above.
    unsafe { policy.as_mut() }
        .ok_or_else(|| Failure::new(CspStatus::NullArgument, "policy is null"))
}

/// `count` of the handle behind `policy`, 0 for null.
///
/// # Safety
/// `policy` is null or a live handle.
unsafe fn count_of(policy: *const CspPolicy, count: impl FnOnce(&CspPolicy) -> usize) -> usize {
    // SAFETY: per the contract above.
    unsafe { handle_ref(policy) }.map_or(0, count)
}

/// The string `get` picks from the handle behind `policy`, or null (null handle, or none).
///
/// # Safety
/// `policy` is null or a live handle; the string lives as long as the handle.
unsafe fn string_of(
    policy: *const CspPolicy,
    get: impl FnOnce(&CspPolicy) -> Option<&CString>,
) -> *const c_char {
    // SAFETY: per the contract above.
    unsafe { handle_ref(policy) }
        .and_then(get)
        .map_or(std::ptr::null(), |s| s.as_ptr())
}

/// [`handle`], read-only.
///
/// # Safety
/// `policy` is null or a live handle.
unsafe fn handle_ref<'a>(policy: *const CspPolicy) -> Option<&'a CspPolicy> {
    // SAFETY: per the contract above.
    unsafe { policy.as_ref() }
}

impl CspPolicy {
    fn new(policy: Policy) -> Result<Self, Failure> {
        let f64 = policy.compile::<f64>()?;
        let f32 = policy.compile::<f32>();
        let c = |s: &str| CString::new(s).unwrap_or_default();
        Ok(Self {
            family: policy.meta.family.as_deref().map(c),
            obs_names: policy.meta.obs_names.iter().map(|s| c(s)).collect(),
            task_names: policy.meta.task.iter().map(|(s, _)| c(s)).collect(),
            f64,
            f32,
            policy,
        })
    }
}

/// Parses, then stores the handle in `*out` (null on failure).
///
/// # Safety
/// `out` is null or writable; `buf` as in [`input`].
unsafe fn parse_into(
    buf: *const c_char,
    len: usize,
    out: *mut *mut CspPolicy,
    parse: impl FnOnce(&[u8]) -> Result<Policy, Failure>,
) -> Outcome {
    if out.is_null() {
        return Err(Failure::new(CspStatus::NullArgument, "out is null"));
    }
    // SAFETY: checked non-null; the caller passes a writable pointer.
    unsafe { *out = std::ptr::null_mut() };
    // SAFETY: the caller vouches for `len` bytes at `buf`.
    let bytes = unsafe { input(buf.cast::<u8>(), len, "buf") }?;
    let handle = CspPolicy::new(parse(bytes)?)?;
    // SAFETY: as above.
    unsafe { *out = Box::into_raw(Box::new(handle)) };
    Ok(())
}

/// Parses a policy in the text format from `len` bytes at `buf` (UTF-8, no NUL needed) and
/// stores a new handle in `*out`; on failure `*out` is null and `err` (if not null) says where
/// (line and column) and what. The policy is validated and compiled for `double` and, when its
/// constants allow, `float`.
///
/// # Safety
/// `buf` points to `len` readable bytes (or is null with `len` 0); `out` is writable; `err` is
/// null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_from_text(
    buf: *const c_char,
    len: usize,
    out: *mut *mut CspPolicy,
    err: *mut CspError,
) -> CspStatus {
    // SAFETY: forwarded contract.
    unsafe {
        guarded(err, || {
            parse_into(buf, len, out, |bytes| {
                let text = std::str::from_utf8(bytes).map_err(|e| utf8_failure(bytes, &e))?;
                Ok(Policy::parse(text)?)
            })
        })
    }
}

/// Parses a policy in the JSON format from `len` bytes at `buf` (no NUL needed); otherwise as
/// `csp_policy_from_text`. Syntax errors carry a line and column; other errors name the JSON
/// path in the message (`at actions[0].args[1]: ...`).
///
/// # Safety
/// As `csp_policy_from_text`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_from_json(
    buf: *const c_char,
    len: usize,
    out: *mut *mut CspPolicy,
    err: *mut CspError,
) -> CspStatus {
    // SAFETY: forwarded contract.
    unsafe {
        guarded(err, || {
            parse_into(buf, len, out, |bytes| Ok(Policy::from_json_slice(bytes)?))
        })
    }
}

/// The failure for text that is not UTF-8, at the line and column of the first bad byte.
fn utf8_failure(bytes: &[u8], e: &std::str::Utf8Error) -> Failure {
    let good = &bytes[..e.valid_up_to()];
    let line = 1 + good.iter().filter(|&&b| b == b'\n').count();
    let line_start = good.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    // `good` is valid UTF-8, so its characters can be counted.
    let column = 1 + std::str::from_utf8(&good[line_start..]).map_or(0, |s| s.chars().count());
    Failure {
        status: CspStatus::InvalidPolicy,
        line,
        column,
        message: format!("line {line}, column {column}: invalid UTF-8"),
    }
}

/// A new handle with the same policy, for another thread. Returns null when `policy` is null
/// (or on an internal error).
///
/// # Safety
/// `policy` is null or a live handle not being used by another thread.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_clone(policy: *const CspPolicy) -> *mut CspPolicy {
    // SAFETY: per the contract.
    let Some(p) = (unsafe { handle_ref(policy) }) else {
        return std::ptr::null_mut();
    };
    catch_unwind(AssertUnwindSafe(|| Box::into_raw(Box::new(p.clone()))))
        .unwrap_or(std::ptr::null_mut())
}

/// Frees a handle. Null is allowed and does nothing; freeing twice is undefined.
///
/// # Safety
/// `policy` is null or a live handle, not used afterwards.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_free(policy: *mut CspPolicy) {
    if !policy.is_null() {
        // SAFETY: it came from Box::into_raw in this crate and is freed once.
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(policy) })));
    }
}

/// Number of observation values one state has (0 for a null handle).
///
/// # Safety
/// `policy` is null or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_obs_dim(policy: *const CspPolicy) -> usize {
    // SAFETY: per the contract.
    unsafe { count_of(policy, |p| p.policy.obs_dim()) }
}

/// Number of action values one state gets (0 for a null handle).
///
/// # Safety
/// `policy` is null or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_action_dim(policy: *const CspPolicy) -> usize {
    // SAFETY: per the contract.
    unsafe { count_of(policy, |p| p.policy.action_dim()) }
}

/// The name of observation `index` (`x<index>` when the policy names none), NUL-terminated and
/// owned by the handle; null when `index >= obs_dim` or the handle is null.
///
/// # Safety
/// `policy` is null or a live handle; the string lives as long as the handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_obs_name(
    policy: *const CspPolicy,
    index: usize,
) -> *const c_char {
    // SAFETY: per the contract.
    unsafe { string_of(policy, |p| p.obs_names.get(index)) }
}

/// The task family the policy was exported for (`cartpole-fl-ood`, ...), NUL-terminated and
/// owned by the handle; null when it names none or the handle is null.
///
/// # Safety
/// `policy` is null or a live handle; the string lives as long as the handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_family(policy: *const CspPolicy) -> *const c_char {
    // SAFETY: per the contract.
    unsafe { string_of(policy, |p| p.family.as_ref()) }
}

/// Writes the bounds of observation `index` (`-inf`/`inf` when unbounded) into `*low` and
/// `*high`.
///
/// # Safety
/// `policy` is null or a live handle; `low` and `high` are writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_obs_bounds(
    policy: *const CspPolicy,
    index: usize,
    low: *mut f64,
    high: *mut f64,
    err: *mut CspError,
) -> CspStatus {
    // SAFETY: per the contract.
    unsafe {
        bounds(policy, index, low, high, err, "observation", |m| {
            (&m.obs_low, &m.obs_high)
        })
    }
}

/// Writes the bounds of action `index` into `*low` and `*high`: every action the policy returns
/// lies in them.
///
/// # Safety
/// As `csp_policy_obs_bounds`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_action_bounds(
    policy: *const CspPolicy,
    index: usize,
    low: *mut f64,
    high: *mut f64,
    err: *mut CspError,
) -> CspStatus {
    // SAFETY: per the contract.
    unsafe {
        bounds(policy, index, low, high, err, "action", |m| {
            (&m.action_low, &m.action_high)
        })
    }
}

/// The bounds behind the two `_bounds` functions: entry `index` of the (low, high) lists
/// `lists` picks, written through `low` and `high`.
///
/// # Safety
/// As [`csp_policy_obs_bounds`].
unsafe fn bounds(
    policy: *const CspPolicy,
    index: usize,
    low: *mut f64,
    high: *mut f64,
    err: *mut CspError,
    what: &str,
    lists: fn(&csp_runtime::Metadata) -> (&Vec<f64>, &Vec<f64>),
) -> CspStatus {
    // SAFETY: forwarded contract.
    unsafe {
        guarded(err, || {
            let p = handle_ref(policy)
                .ok_or_else(|| Failure::new(CspStatus::NullArgument, "policy is null"))?;
            let (lo, hi) = lists(&p.policy.meta);
            let (Some(&lo), Some(&hi)) = (lo.get(index), hi.get(index)) else {
                return Err(Failure::new(
                    CspStatus::NotFound,
                    format!("no {what} {index}: the policy has {}", lo.len()),
                ));
            };
            if low.is_null() || high.is_null() {
                return Err(Failure::new(CspStatus::NullArgument, "low or high is null"));
            }
            *low = lo;
            *high = hi;
            Ok(())
        })
    }
}

/// Number of named task parameters the policy records (0 for a null handle).
///
/// # Safety
/// `policy` is null or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_task_count(policy: *const CspPolicy) -> usize {
    // SAFETY: per the contract.
    unsafe { count_of(policy, |p| p.task_names.len()) }
}

/// The name of task parameter `index` (`force_mag`, ...), NUL-terminated and owned by the
/// handle; null when out of range or the handle is null.
///
/// # Safety
/// `policy` is null or a live handle; the string lives as long as the handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_task_name(
    policy: *const CspPolicy,
    index: usize,
) -> *const c_char {
    // SAFETY: per the contract.
    unsafe { string_of(policy, |p| p.task_names.get(index)) }
}

/// Writes the value of the task parameter called `name` (NUL-terminated) into `*value`;
/// `CSP_STATUS_NOT_FOUND` when the policy has none by that name.
///
/// # Safety
/// `policy` is null or a live handle; `name` is null or NUL-terminated; `value` is writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_task_param(
    policy: *const CspPolicy,
    name: *const c_char,
    value: *mut f64,
    err: *mut CspError,
) -> CspStatus {
    // SAFETY: per the contract.
    unsafe {
        guarded(err, || {
            let p = handle_ref(policy)
                .ok_or_else(|| Failure::new(CspStatus::NullArgument, "policy is null"))?;
            if name.is_null() || value.is_null() {
                return Err(Failure::new(
                    CspStatus::NullArgument,
                    "name or value is null",
                ));
            }
            let name = CStr::from_ptr(name).to_string_lossy();
            let (_, v) = p
                .policy
                .meta
                .task
                .iter()
                .find(|(n, _)| *n == name)
                .ok_or_else(|| {
                    Failure::new(
                        CspStatus::NotFound,
                        format!("the policy has no task parameter `{name}`"),
                    )
                })?;
            *value = *v;
            Ok(())
        })
    }
}

/// Writes the policy in the text format (its formulas, bounds and metadata) into `buf` of
/// `cap` bytes, NUL-terminated, cut when it does not fit (like `snprintf`), and returns its
/// full length without the NUL: call with `cap` 0 to learn the size. Returns 0 for a null
/// handle.
///
/// # Safety
/// `policy` is null or a live handle; `buf` points to `cap` writable bytes (or is null with
/// `cap` 0).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_to_text(
    policy: *const CspPolicy,
    buf: *mut c_char,
    cap: usize,
) -> usize {
    // SAFETY: per the contract.
    let Some(p) = (unsafe { handle_ref(policy) }) else {
        return 0;
    };
    catch_unwind(AssertUnwindSafe(|| {
        let text = p.policy.to_text();
        if !buf.is_null() && cap > 0 {
            let n = text.len().min(cap - 1);
            // SAFETY: `buf` holds `cap > n` writable bytes.
            unsafe {
                std::ptr::copy_nonoverlapping(text.as_ptr(), buf.cast::<u8>(), n);
                *buf.add(n) = 0;
            }
        }
        text.len()
    }))
    .unwrap_or(0)
}

/// Which compiled program a precision uses.
trait Precision: Real {
    fn program(p: &mut CspPolicy) -> Result<&mut Program<Self>, Failure>;
}

impl Precision for f64 {
    fn program(p: &mut CspPolicy) -> Result<&mut Program<f64>, Failure> {
        Ok(&mut p.f64)
    }
}

impl Precision for f32 {
    fn program(p: &mut CspPolicy) -> Result<&mut Program<f32>, Failure> {
        p.f32.as_mut().map_err(|e| Failure {
            status: CspStatus::NotRepresentableInFloat,
            line: 0,
            column: 0,
            message: e.to_string(),
        })
    }
}

/// The checked single-state or batch evaluation behind the four `act` functions.
///
/// # Safety
/// As `csp_policy_act_f64`.
unsafe fn act<T: Precision>(
    policy: *mut CspPolicy,
    obs: *const T,
    obs_len: usize,
    action: *mut T,
    action_len: usize,
    batch: bool,
) -> Outcome {
    check_disjoint(obs, obs_len, action, action_len)?;
    // SAFETY: forwarded contract.
    let (p, obs, action) = unsafe {
        (
            handle(policy)?,
            input(obs, obs_len, "obs")?,
            output(action, action_len, "action")?,
        )
    };
    let program = T::program(p)?;
    if batch {
        program.act_batch_checked(obs, action)?;
    } else {
        program.act_checked(obs, action)?;
    }
    Ok(())
}

/// Evaluates the policy in `double` for one state: `obs` holds `obs_len == obs_dim` values,
/// `action` receives `action_len == action_dim` values, each within its action bounds.
/// Non-finite observations are refused (`CSP_STATUS_NON_FINITE_OBSERVATION`, nothing written).
/// Allocates nothing.
///
/// # Safety
/// `policy` is a live handle not used by another thread during the call; `obs` points to
/// `obs_len` readable values and `action` to `action_len` writable ones, not overlapping;
/// `err` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_act_f64(
    policy: *mut CspPolicy,
    obs: *const f64,
    obs_len: usize,
    action: *mut f64,
    action_len: usize,
    err: *mut CspError,
) -> CspStatus {
    // SAFETY: forwarded contract.
    unsafe { guarded(err, || act(policy, obs, obs_len, action, action_len, false)) }
}

/// `csp_policy_act_f64` in `float` (`CSP_STATUS_NOT_REPRESENTABLE_IN_FLOAT` when a constant
/// does not fit in `float`).
///
/// # Safety
/// As `csp_policy_act_f64`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_act_f32(
    policy: *mut CspPolicy,
    obs: *const f32,
    obs_len: usize,
    action: *mut f32,
    action_len: usize,
    err: *mut CspError,
) -> CspStatus {
    // SAFETY: forwarded contract.
    unsafe { guarded(err, || act(policy, obs, obs_len, action, action_len, false)) }
}

/// Evaluates `rows = action_len / action_dim` states in `double`: row `r` of `obs` (row-major,
/// `obs_dim` values per row, `obs_len == rows * obs_dim`) gives row `r` of `actions`. Equal to
/// `csp_policy_act_f64` row by row, bit for bit, and faster (rows are evaluated in blocks of 8).
/// Every observation is checked before any row is evaluated; the error message names the first
/// offending row.
///
/// # Safety
/// As `csp_policy_act_f64`, with `actions` for `action`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_act_batch_f64(
    policy: *mut CspPolicy,
    obs: *const f64,
    obs_len: usize,
    actions: *mut f64,
    actions_len: usize,
    err: *mut CspError,
) -> CspStatus {
    // SAFETY: forwarded contract.
    unsafe {
        guarded(err, || {
            act(policy, obs, obs_len, actions, actions_len, true)
        })
    }
}

/// `csp_policy_act_batch_f64` in `float`.
///
/// # Safety
/// As `csp_policy_act_f64`, with `actions` for `action`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn csp_policy_act_batch_f32(
    policy: *mut CspPolicy,
    obs: *const f32,
    obs_len: usize,
    actions: *mut f32,
    actions_len: usize,
    err: *mut CspError,
) -> CspStatus {
    // SAFETY: forwarded contract.
    unsafe {
        guarded(err, || {
            act(policy, obs, obs_len, actions, actions_len, true)
        })
    }
}

/// A short English description of a status code (static, NUL-terminated; "unknown status"
/// for a value that is not a `CspStatus`). Takes an `int` so that any value is safe to pass.
#[unsafe(no_mangle)]
pub extern "C" fn csp_status_str(status: c_int) -> *const c_char {
    CspStatus::ALL
        .into_iter()
        .find(|&s| s as c_int == status)
        .map_or(c"unknown status", CspStatus::describe)
        .as_ptr()
}

impl CspStatus {
    /// Every status, in code order.
    const ALL: [CspStatus; 10] = [
        CspStatus::Ok,
        CspStatus::NullArgument,
        CspStatus::InvalidPolicy,
        CspStatus::NotRepresentableInFloat,
        CspStatus::WrongLength,
        CspStatus::NonFiniteObservation,
        CspStatus::NonFiniteAction,
        CspStatus::NotFound,
        CspStatus::InvalidArgument,
        CspStatus::Panic,
    ];

    /// What `csp_status_str` says of this status.
    pub fn describe(self) -> &'static CStr {
        match self {
            CspStatus::Ok => c"ok",
            CspStatus::NullArgument => c"a required pointer argument is null",
            CspStatus::InvalidPolicy => c"not a valid policy",
            CspStatus::NotRepresentableInFloat => c"a constant of the policy does not fit in float",
            CspStatus::WrongLength => c"an array length does not match the policy's dimensions",
            CspStatus::NonFiniteObservation => c"an observation is NaN or infinite",
            CspStatus::NonFiniteAction => c"an action is NaN",
            CspStatus::NotFound => c"no such index or name",
            CspStatus::InvalidArgument => c"an argument is unusable",
            CspStatus::Panic => c"internal error (caught panic)",
        }
    }
}

/// The version of this library (`0.1.0`, ...), static and NUL-terminated.
#[unsafe(no_mangle)]
pub extern "C" fn csp_version() -> *const c_char {
    const VERSION: &CStr =
        match CStr::from_bytes_with_nul(concat!(env!("CARGO_PKG_VERSION"), "\0").as_bytes()) {
            Ok(v) => v,
            Err(_) => c"unknown",
        };
    VERSION.as_ptr()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_becomes_a_status_and_a_message() {
        let mut e = CspError::empty();
        // SAFETY: `e` is writable.
        let status = unsafe { guarded(&mut e, || panic!("boom at {}", 3)) };
        assert_eq!(status, CspStatus::Panic);
        assert_eq!(e.status, CspStatus::Panic);
        assert!(e.message().contains("boom at 3"), "{}", e.message());
    }

    #[test]
    fn long_messages_are_cut_at_a_character_boundary() {
        let mut e = CspError::empty();
        // 2-byte characters: 255 bytes of room hold 127 of them, not a half.
        fill(
            &mut e,
            &Failure::new(CspStatus::InvalidPolicy, "é".repeat(400)),
        );
        let m = e.message();
        assert_eq!(m, "é".repeat(127));
        assert_eq!(e.message[254], 0);
    }

    #[test]
    fn utf8_errors_point_at_the_bad_byte() {
        let bytes: &[u8] = std::hint::black_box(b"version: 1\nobs x0: \xc3\xa9t\xff\n");
        let e = std::str::from_utf8(bytes).unwrap_err();
        let f = utf8_failure(bytes, &e);
        assert_eq!((f.line, f.column), (2, 11));
    }
}
