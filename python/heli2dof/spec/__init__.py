"""Scenario files and specs, checked: `config` reads the built-in `scenarios.toml`, layers
`--scenario-file`s and `--set`s over it and turns it into immutable `RunSpec`s; `validate` holds
the checks every spec shares (names against the model descriptions, values against their
ranges, files and output folders before any work), each failing in one line that names the
value and what is allowed."""
