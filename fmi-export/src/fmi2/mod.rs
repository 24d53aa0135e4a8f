//! The FMI 2.0 ABI: C types and entry points over the core.

pub mod ffi;
pub mod types;
