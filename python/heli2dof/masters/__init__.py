"""The closed-loop masters that couple the plant and controller FMUs: the fixed-step
Co-Simulation master and the native Rust engine's bindings (`cosim`), the Model Exchange master
with one solver over both models' states (`memaster`), the SSP master for any SSP of
Co-Simulation FMUs (`sspmaster`, the `heli2dof ssp` command), and the split of a two-way loop
across processes (`twoway`). They take a checked `spec.config.RunSpec` and return results; they
write no report."""
