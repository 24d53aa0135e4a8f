//! The FMI 2.0 logger callback, which must be variadic, in C (cosim/csrc/logger.c).
fn main() {
    println!("cargo:rerun-if-changed=csrc/logger.c");
    cc::Build::new()
        .file("csrc/logger.c")
        .warnings(true)
        .compile("heli_cosim_logger");
}
