"""The benchmarks `cargo xtask bench` runs: the closed loop through fmpy and the native engine
(`closed_loop`, `python -m heli2dof.bench`), the plant's FMI call path against a C floor
(`callpath`) and the Windows DLL under wine beside the Linux binaries (`hostbench`). Speed is
measured here, never asserted in the tests."""
