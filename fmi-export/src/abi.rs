//! What both C ABI layers share: turning raw pointers into safe values, and running a call on an
//! instance under `catch_unwind` with its state checked and its failure logged.

use crate::host::Status;
use crate::instance::{Fail, Instance, Res, CAT_CALLS, CAT_ERROR, CAT_FATAL, CAT_WARNING};
use crate::model::{FmuModel, Interface};
use crate::state::State;
use std::ffi::CStr;
use std::os::raw::{c_char, c_void};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Upper bound on array arguments: far above any real use, and it keeps a garbage length from
/// turning into an out-of-bounds slice.
const MAX_ARRAY: usize = 1 << 24;

/// # Safety
/// `c` is NULL or a pointer the host received from this library's instantiate functions.
pub unsafe fn instance<'a, M: FmuModel>(c: *mut c_void) -> Option<&'a mut Instance<M>> {
    if c.is_null() || (c as usize) % std::mem::align_of::<Instance<M>>() != 0 {
        return None;
    }
    // SAFETY: non-null and aligned; the magic check below rejects freed and foreign instances
    // produced by this library. The host promises `c` came from our instantiate functions.
    let inst = unsafe { &mut *(c as *mut Instance<M>) };
    (inst.magic == Instance::<M>::MAGIC).then_some(inst)
}

/// Whether an array argument of length `n` can be turned into a slice (NULL is fine only for
/// an empty array; a garbage length is refused).
#[inline(always)]
fn check_array(is_null: bool, n: usize, what: &str) -> Res {
    if is_null || n > MAX_ARRAY {
        return Err(bad_array(is_null, n, what));
    }
    Ok(())
}

#[cold]
#[inline(never)]
fn bad_array(is_null: bool, n: usize, what: &str) -> Fail {
    if is_null {
        Fail::refuse(format!("{what} is NULL but its length is {n}"))
    } else {
        Fail::refuse(format!("{what} length {n} is implausibly large"))
    }
}

/// # Safety
/// `p` points to `n` readable elements (or `n` is 0).
#[inline(always)]
pub unsafe fn slice<'a, T>(p: *const T, n: usize, what: &str) -> Res<&'a [T]> {
    if n == 0 {
        return Ok(&[]);
    }
    check_array(p.is_null(), n, what)?;
    // SAFETY: non-null, length bounded; the host guarantees n readable elements.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

/// # Safety
/// `p` points to `n` writable elements (or `n` is 0).
#[inline(always)]
pub unsafe fn slice_mut<'a, T>(p: *mut T, n: usize, what: &str) -> Res<&'a mut [T]> {
    if n == 0 {
        return Ok(&mut []);
    }
    check_array(p.is_null(), n, what)?;
    // SAFETY: as above, for n writable elements.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// Whether the two arrays of an FMI 2.0 getter or setter (`vr[]` and `value[]`, which share
/// one length `n`) hold anything: the length and both pointers checked at once.
#[inline(always)]
fn check_pair(vr_null: bool, v_null: bool, n: usize) -> Res<bool> {
    if n == 0 {
        return Ok(false);
    }
    if vr_null || v_null || n > MAX_ARRAY {
        return Err(bad_pair(vr_null, v_null, n));
    }
    Ok(true)
}

/// A setter's references and values.
///
/// # Safety
/// `vr` and `v` each point to `n` readable elements (or `n` is 0).
#[inline(always)]
pub unsafe fn slice_pair<'a, T, U>(vr: *const T, v: *const U, n: usize) -> Res<(&'a [T], &'a [U])> {
    if !check_pair(vr.is_null(), v.is_null(), n)? {
        return Ok((&[], &[]));
    }
    // SAFETY: both non-null, the length bounded; the host guarantees n elements each.
    Ok(unsafe {
        (
            std::slice::from_raw_parts(vr, n),
            std::slice::from_raw_parts(v, n),
        )
    })
}

/// A getter's references and the array the values go to.
///
/// # Safety
/// `vr` points to `n` readable elements and `v` to `n` writable ones (or `n` is 0).
#[inline(always)]
pub unsafe fn slice_pair_mut<'a, T, U>(
    vr: *const T,
    v: *mut U,
    n: usize,
) -> Res<(&'a [T], &'a mut [U])> {
    if !check_pair(vr.is_null(), v.is_null(), n)? {
        return Ok((&[], &mut []));
    }
    // SAFETY: as above, the values writable.
    Ok(unsafe {
        (
            std::slice::from_raw_parts(vr, n),
            std::slice::from_raw_parts_mut(v, n),
        )
    })
}

#[cold]
#[inline(never)]
fn bad_pair(vr_null: bool, v_null: bool, n: usize) -> Fail {
    match (vr_null, v_null) {
        (true, _) => bad_array(true, n, "vr[]"),
        (_, true) => bad_array(true, n, "value[]"),
        _ => bad_array(false, n, "vr[]"),
    }
}

/// # Safety
/// `p` is NULL or a NUL-terminated string.
pub unsafe fn string(p: *const c_char) -> Option<String> {
    if p.is_null() {
        return None;
    }
    // SAFETY: the host passes NUL-terminated strings.
    Some(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
}

/// Write through an out-pointer, refusing NULL.
///
/// # Safety
/// `p` is NULL or valid for a write of `T`.
pub unsafe fn put<T>(p: *mut T, v: T, what: &str) -> Res {
    if p.is_null() {
        return Err(Fail::refuse(format!("{what} is NULL")));
    }
    // SAFETY: non-null out-pointer supplied by the host for this value.
    unsafe { p.write(v) };
    Ok(())
}

fn category(status: Status) -> &'static str {
    match status {
        Status::Fatal => CAT_FATAL,
        Status::Error => CAT_ERROR,
        _ => CAT_WARNING,
    }
}

/// Run `f` on the instance behind `c`: refused if the function belongs to the other interface
/// (`only`) or is not allowed in the instance's state (`mask`); a failure is logged and, if it
/// was a failed computation, puts the instance into the Error state; a panic is caught and makes
/// the instance Fatal.
///
/// # Safety
/// As [`instance`].
#[inline(always)]
pub unsafe fn call<M: FmuModel>(
    c: *mut c_void,
    fname: &str,
    only: Option<Interface>,
    mask: u32,
    f: impl FnOnce(&mut Instance<M>) -> Res,
) -> Status {
    // SAFETY: see `instance`.
    let inst = match unsafe { instance::<M>(c) } {
        Some(inst) => inst,
        // Nothing to log through: without a valid instance there is no logger.
        None => return Status::Error,
    };
    if inst.tracing() {
        trace(inst, fname);
    }
    // The failure is turned into a status inside the guard, so that only the status comes
    // out of it: the success path moves no `Fail` around (and a panic while logging a failure
    // is caught like any other).
    let r = catch_unwind(AssertUnwindSafe(|| {
        let result = match only.filter(|w| *w != inst.core.interface) {
            Some(want) => Err(wrong_interface(fname, want, inst.core.interface)),
            None => inst.check_state(fname, mask).and_then(|()| f(inst)),
        };
        match result {
            Ok(()) => Status::Ok,
            Err(fail) => failed(inst, fname, fail),
        }
    }));
    match r {
        Ok(status) => status,
        Err(_) => panicked(inst, fname),
    }
}

// The success path above stays small enough to inline into every exported function; what
// formats or logs lives out of line.

#[cold]
#[inline(never)]
fn trace<M: FmuModel>(inst: &Instance<M>, fname: &str) {
    inst.log(
        Status::Ok,
        CAT_CALLS,
        &format!(
            "{fname} (state {}, t = {})",
            inst.state_name(inst.core.state),
            inst.time()
        ),
    );
}

#[cold]
#[inline(never)]
fn wrong_interface(fname: &str, want: Interface, have: Interface) -> Fail {
    Fail::refuse(format!(
        "{fname} is a {want:?} function; this instance was instantiated for {have:?}"
    ))
}

#[cold]
#[inline(never)]
fn failed<M: FmuModel>(inst: &mut Instance<M>, fname: &str, fail: Fail) -> Status {
    inst.log(
        fail.status,
        category(fail.status),
        &format!("{fname}: {}", fail.msg),
    );
    if fail.enter_error {
        inst.core.state = State::Error;
    }
    fail.status
}

#[cold]
#[inline(never)]
fn panicked<M: FmuModel>(inst: &mut Instance<M>, fname: &str) -> Status {
    inst.core.state = State::Fatal;
    inst.log(
        Status::Fatal,
        CAT_FATAL,
        &format!(
            "{fname}: internal error (a panic was caught); this instance is unusable, free it"
        ),
    );
    Status::Fatal
}

/// Free an instance allocated by one of the instantiate functions (checked by its magic).
///
/// # Safety
/// As [`instance`].
pub unsafe fn free<M: FmuModel>(c: *mut c_void) {
    // SAFETY: see `instance`.
    if let Some(inst) = unsafe { instance::<M>(c) } {
        inst.magic = 0;
        // SAFETY: allocated by Box::into_raw at instantiation, and only freed once (magic).
        let boxed = unsafe { Box::from_raw(c as *mut Instance<M>) };
        let _ = catch_unwind(AssertUnwindSafe(move || drop(boxed)));
    }
}

// ---- FMU state, the same in both standards ------------------------------------------------

/// `fmi2GetFMUstate` / `fmi3GetFMUState`.
///
/// # Safety
/// As [`instance`]; `s` is NULL or valid for reads and writes of a pointer.
pub unsafe fn get_fmu_state<M: FmuModel>(
    c: *mut c_void,
    fname: &str,
    s: *mut *mut c_void,
) -> Status {
    unsafe {
        call::<M>(c, fname, None, crate::state::FMU_STATE, |i| {
            if s.is_null() {
                return Err(Fail::refuse("the FMU state pointer is NULL"));
            }
            let h = i.get_fmu_state(*s as usize)?;
            *s = h as *mut c_void;
            Ok(())
        })
    }
}

/// # Safety
/// As [`instance`].
pub unsafe fn set_fmu_state<M: FmuModel>(c: *mut c_void, fname: &str, s: *mut c_void) -> Status {
    unsafe {
        call::<M>(c, fname, None, crate::state::FMU_STATE, |i| {
            i.set_fmu_state(s as usize)
        })
    }
}

/// # Safety
/// As [`get_fmu_state`].
pub unsafe fn free_fmu_state<M: FmuModel>(
    c: *mut c_void,
    fname: &str,
    s: *mut *mut c_void,
) -> Status {
    unsafe {
        call::<M>(c, fname, None, crate::state::FMU_STATE, |i| {
            if s.is_null() {
                return Ok(());
            }
            i.free_fmu_state(*s as usize)?;
            *s = std::ptr::null_mut();
            Ok(())
        })
    }
}

/// # Safety
/// As [`instance`]; `size` is NULL or writable.
pub unsafe fn serialized_size<M: FmuModel>(
    c: *mut c_void,
    fname: &str,
    s: *mut c_void,
    size: *mut usize,
) -> Status {
    unsafe {
        call::<M>(c, fname, None, crate::state::FMU_STATE, |i| {
            let n = i.serialize_fmu_state(s as usize)?.len();
            put(size, n, "size")
        })
    }
}

/// # Safety
/// As [`instance`]; `buf` holds `size` writable bytes.
pub unsafe fn serialize<M: FmuModel>(
    c: *mut c_void,
    fname: &str,
    s: *mut c_void,
    buf: *mut u8,
    size: usize,
) -> Status {
    unsafe {
        call::<M>(c, fname, None, crate::state::FMU_STATE, |i| {
            let bytes = i.serialize_fmu_state(s as usize)?;
            if size < bytes.len() {
                return Err(Fail::refuse(format!(
                    "buffer of {size} bytes is smaller than the state ({} bytes)",
                    bytes.len()
                )));
            }
            slice_mut(buf, bytes.len(), "serializedState")?.copy_from_slice(&bytes);
            Ok(())
        })
    }
}

/// # Safety
/// As [`get_fmu_state`]; `buf` holds `size` readable bytes.
pub unsafe fn deserialize<M: FmuModel>(
    c: *mut c_void,
    fname: &str,
    buf: *const u8,
    size: usize,
    s: *mut *mut c_void,
) -> Status {
    unsafe {
        call::<M>(c, fname, None, crate::state::FMU_STATE, |i| {
            if s.is_null() {
                return Err(Fail::refuse("the FMU state pointer is NULL"));
            }
            if size == 0 {
                return Err(Fail::refuse("serialized FMU state of 0 bytes"));
            }
            let h = i.deserialize_fmu_state(slice(buf, size, "serializedState")?, *s as usize)?;
            *s = h as *mut c_void;
            Ok(())
        })
    }
}
