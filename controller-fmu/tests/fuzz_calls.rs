//! Random FMI call sequences against this FMU's exported functions (driver shared with the
//! other FMU crate: tests/fuzz/call_sequences.rs).
#![allow(clippy::unwrap_used)]

#[path = "../../tests/fuzz/call_sequences.rs"]
#[macro_use]
mod driver;

use driver::*;
use proptest::prelude::*;

fuzz_tests!(heli2dofcontroller);
