"""The scenario job, `heli2dof scenarios` (`python -m heli2dof.scenarios`): the paper's four
scenarios and their variants through the real FMUs (`job`), and what it writes: the CSVs, the
figures and metrics (`writer`, `figures`, `metrics`), the report with its claims (`report`,
`claims`), the report's section on the laboratory rig (`rig_report`; the rig model itself is
`heli/src/rig.rs`), the interface cross-runs (`interfaces`), the FMI Cross-Check set
(`crosscheck`) and the SSPs (`ssp`)."""
