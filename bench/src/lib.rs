//! The criterion benchmarks live in `benches/` (`cargo bench -p heli-bench`): the FMUs through
//! their C ABI and the model functions called directly. This crate has no code of its own; it
//! exists so that criterion is a dev-dependency of the benchmarks alone, and `cargo test
//! --workspace` does not compile it.
