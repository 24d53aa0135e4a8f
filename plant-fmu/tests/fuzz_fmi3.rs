//! Random FMI 3.0 call sequences against this FMU's exported functions (driver shared with the
//! other FMU crate: tests/fuzz/fmi3_sequences.rs).
#![allow(clippy::unwrap_used, clippy::indexing_slicing)]

#[path = "../../tests/fuzz/fmi3_sequences.rs"]
#[macro_use]
mod driver;

use driver::*;
use proptest::prelude::*;

fuzz_fmi3_tests!(heli2dofplant);
