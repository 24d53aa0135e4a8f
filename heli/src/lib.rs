//! The 2-DOF helicopter of Dao Van Ba & Nguyen Viet Phuong (JMST 107, 2025) and its two controllers.
//!
//! Names follow the paper's symbols. Everything here is plain arithmetic on nalgebra fixed-size
//! types: no FFI, no I/O, no allocation in the step functions, so the FMU crates, the benchmarks
//! and the no-FMI floor all run the same code.
#![forbid(unsafe_code)]
// Indices here are constants into fixed-size nalgebra vectors (x[0] is theta): they cannot fail.
#![allow(clippy::indexing_slicing)]

pub mod closed_loop;
pub mod compensation;
pub mod continuous;
pub mod control;
pub mod integrator;
pub mod plant;
pub mod projection;
pub mod reference;
pub mod rig;

pub use nalgebra;

/// A 2-vector `[pitch, yaw]` (the paper's `x`, `u`, `s`, `e`, ...).
pub type Vec2 = nalgebra::SVector<f64, 2>;
/// The regressor `phi` of eq. (5).
pub type Vec5 = nalgebra::SVector<f64, 5>;
/// The control-gain matrix `g0` and its estimate.
pub type Mat2 = nalgebra::SMatrix<f64, 2, 2>;
/// The parameter matrix `W` of eq. (5) and its estimate.
pub type Mat5x2 = nalgebra::SMatrix<f64, 5, 2>;

/// An entry of a small matrix, 0 outside it: for code that may not index (the FMU crates deny
/// indexing that could panic inside a host process).
pub fn at<const R: usize, const C: usize>(
    m: &nalgebra::SMatrix<f64, R, C>,
    i: usize,
    k: usize,
) -> f64 {
    m.get((i, k)).copied().unwrap_or(0.0)
}
