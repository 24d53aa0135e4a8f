"""Robust tuning of the controller's gains and options over the FMUs: a TOML spec, Optuna's
NSGA-II (or TPE) asking for candidates in batches, each candidate's closed-loop runs on the
study engine's Dask cluster, a Parquet table of every trial, the Pareto front, the chosen design
written where users need it, and its verification."""
