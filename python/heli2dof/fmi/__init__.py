"""The FMI access: one instance of an FMU through fmpy for FMI 2.0 (`fmi2`) and FMI 3.0 (`fmi3`),
with names instead of value references and every failure one `errors.FmuError` that names the
FMU, the call and the time; the unpacking of an FMU into a temporary folder that is gone once its
binary is loaded (`unpack`); and our C host (`host`, `fmuhost.c`), which drives the binaries of
every platform (x86-64 Linux, Windows under wine, ARM64 Linux under qemu-user) with one script of
FMI calls. Nothing here knows the helicopter."""
