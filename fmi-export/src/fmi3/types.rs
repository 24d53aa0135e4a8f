//! The C types of `fmi3PlatformTypes.h` / `fmi3FunctionTypes.h`, written out by hand so that no
//! binding crate (and none of its exported symbols) is linked into an FMU.
#![allow(non_camel_case_types)]

use std::os::raw::{c_char, c_void};

pub type fmi3Instance = *mut c_void;
pub type fmi3InstanceEnvironment = *mut c_void;
pub type fmi3FMUState = *mut c_void;
pub type fmi3ValueReference = u32;
pub type fmi3Float32 = f32;
pub type fmi3Float64 = f64;
pub type fmi3Int8 = i8;
pub type fmi3UInt8 = u8;
pub type fmi3Int16 = i16;
pub type fmi3UInt16 = u16;
pub type fmi3Int32 = i32;
pub type fmi3UInt32 = u32;
pub type fmi3Int64 = i64;
pub type fmi3UInt64 = u64;
/// C99 `bool`: one byte, 0 or 1. Read as `u8` so that a host passing another byte value is
/// not undefined behaviour on our side.
pub type fmi3Boolean = u8;
pub type fmi3Char = c_char;
pub type fmi3String = *const c_char;
pub type fmi3Byte = u8;
pub type fmi3Binary = *const u8;
pub type fmi3Clock = u8;

pub use crate::host::Status;

pub type LogMessage = unsafe extern "C" fn(fmi3InstanceEnvironment, Status, fmi3String, fmi3String);
pub type IntermediateUpdate = unsafe extern "C" fn(
    fmi3InstanceEnvironment,
    fmi3Float64,
    fmi3Boolean,
    fmi3Boolean,
    fmi3Boolean,
    fmi3Boolean,
    *mut fmi3Boolean,
    *mut fmi3Float64,
);
pub type ClockUpdate = unsafe extern "C" fn(fmi3InstanceEnvironment);
pub type LockPreemption = unsafe extern "C" fn();
pub type UnlockPreemption = unsafe extern "C" fn();
