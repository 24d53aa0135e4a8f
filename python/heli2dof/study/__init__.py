"""Robustness studies over the FMUs: a TOML spec, a design of samples, chunks of closed-loop runs
on a Dask cluster (the native engine or fmpy), a Parquet dataset, figures and study.md."""
