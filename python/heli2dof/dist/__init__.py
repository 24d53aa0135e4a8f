"""The release archive, `cargo xtask dist` (`python -m heli2dof.dist`): both FMUs in both
standards, the SSPs, the cross-check set and the docs, with checksums and a manifest
(`archive`)."""
