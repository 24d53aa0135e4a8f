//! What the core needs from the host, whichever standard it came through: a status type and a
//! place to send messages.

use std::ffi::CStr;

/// The status of a call. The values are those of `fmi2Status` and `fmi3Status` (identical up to
/// Fatal; Pending exists in FMI 2.0 only and is never produced: steps are synchronous).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Status {
    Ok = 0,
    Warning = 1,
    Discard = 2,
    Error = 3,
    Fatal = 4,
    Pending = 5,
}

/// The host's logger, behind the standard's calling convention. `emit` is only called with
/// valid NUL-terminated strings.
pub trait LogSink {
    fn emit(&self, status: Status, category: &CStr, message: &CStr);
}

/// Which standard an instance was created through (state names and messages differ).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Standard {
    Fmi2,
    Fmi3,
}
