"""Calibrating the plant to a real rig: the parameters of eq. (1) and of the rig's motors fitted
to a lab's recorded experiments (voltages applied, encoder angles), through the plant FMU and the
native engine, on the studies' Dask cluster. Multiple shooting over short windows (the pitch is
open-loop unstable, the yaw integrates), scipy's least_squares with multi-start, the
identifiable and the unidentifiable directions found from the data, the encoders' bias and the
intervals from a parametric bootstrap, and the calibrated plant written where the scenario job,
the tuning and the SSP take it."""
