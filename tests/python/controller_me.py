"""The controller in Model Exchange for the adaptation options' tests: an instance in continuous
time at a given measurement (through fmpy, or through the raw FMI 2.0 ABI for directional
derivatives), and the comparison of exact partials with central differences."""

from __future__ import annotations

import ctypes as C
from pathlib import Path
from typing import Any

import numpy as np
from fmi2_abi import OK, Fmu, Instance

MEASURED = ["theta", "psi", "dtheta", "dpsi"]


def buf(n: int) -> tuple[np.ndarray, Any]:
    a = np.zeros(n)
    return a, a.ctypes.data_as(C.POINTER(C.c_double))


def me_instance(fmu_dir: Path, fmi: int, params: dict[str, Any], point: list[float]) -> Any:
    """Through fmpy: `params` and the measurement `point` set in initialization, so that the
    first event decides the adaptation mode there."""
    from heli2dof.fmi.fmi2 import open_instance

    c = open_instance(fmu_dir, "Heli2DofController", "controller", fmi, True)
    c.instantiate()
    c.setup(0.0, 10.0)
    c.enter_init()
    c.set(params)
    c.set_real(c.vrs(MEASURED), point)
    c.exit_init()
    c.update_discrete_states()
    c.enter_continuous_time_mode()
    return c


def abi_instance(fmu: Fmu, booleans: list[str], reals: dict[str, float], point: list[float]) -> Instance:
    """Through the raw FMI 2.0 ABI, the same way."""
    i = fmu.instance(fmu_type=0)
    lib, c = i.lib, i.c
    assert lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 1, 10.0) == OK
    assert lib.fmi2EnterInitializationMode(c) == OK
    for name in booleans:
        assert lib.fmi2SetBoolean(c, (C.c_uint * 1)(fmu.vr[name]), 1, (C.c_int * 1)(1)) == OK
    assert i.set_real([fmu.vr[k] for k in reals], list(reals.values())) == OK, i.last
    assert i.set_real([fmu.vr[n] for n in MEASURED], point) == OK
    assert lib.fmi2ExitInitializationMode(c) == OK, i.last
    assert lib.fmi2NewDiscreteStates(c, C.create_string_buffer(64)) == OK
    assert lib.fmi2EnterContinuousTimeMode(c) == OK
    return i


def assert_partials_match(exact: np.ndarray, fd: np.ndarray, knowns: list[str], unknowns: list[str]) -> None:
    scale = 1.0 + np.abs(fd)
    worst = np.unravel_index(np.argmax(np.abs(exact - fd) / scale), exact.shape)
    assert np.all(np.abs(exact - fd) <= 1e-5 * scale), (
        f"d {unknowns[worst[0]]} / d {knowns[worst[1]]}: exact {exact[worst]}, central difference {fd[worst]}")
