"""Bad arguments and bad values through the raw C ABI: each gets fmi2Error (or the documented
status) with a clear message, nothing crashes, and the instance stays usable where the standard
says it does."""

from __future__ import annotations

import ctypes as C
import math
from pathlib import Path

import pytest
from fmi2_abi import ERROR, OK, Callbacks, Fmu, Instance, LOGGER, ALLOC, FREE, STEP_FINISHED

BAD_NUMBERS = [math.nan, math.inf, -math.inf]


@pytest.fixture(scope="module", params=["Heli2DofPlant", "Heli2DofController"])
def fmu(request: pytest.FixtureRequest, fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Fmu:
    return Fmu(fmu_dir / f"{request.param}.fmu", tmp_path_factory.mktemp(request.param))


def stepping(fmu: Fmu, stop: float = 10.0) -> Instance:
    i = fmu.instance()
    assert fmu.lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 1, stop) == OK
    assert fmu.lib.fmi2EnterInitializationMode(i.c) == OK
    assert fmu.lib.fmi2ExitInitializationMode(i.c) == OK
    return i


def first_input(fmu: Fmu) -> str:
    return next(v.name for v in fmu.md.modelVariables if v.causality == "input")


def still_works(i: Instance, t: float = 0.0) -> None:
    assert i.do_step(t, 1e-3) == OK, i.log[-3:]
    st, vals = i.get_real([0, 1])
    assert st == OK and all(math.isfinite(v) for v in vals)


def test_null_component_is_an_error_not_a_crash(fmu: Fmu) -> None:
    lib = fmu.lib
    vr, val = (C.c_uint * 1)(0), (C.c_double * 1)()
    assert lib.fmi2GetReal(None, vr, 1, val) == ERROR
    assert lib.fmi2DoStep(None, 0.0, 1e-3, 1) == ERROR
    assert lib.fmi2Reset(None) == ERROR
    lib.fmi2FreeInstance(None)


def test_null_arrays(fmu: Fmu) -> None:
    i = stepping(fmu)
    lib = fmu.lib
    assert lib.fmi2GetReal(i.c, None, 1, (C.c_double * 1)()) == ERROR and "vr[] is NULL" in i.last
    assert lib.fmi2GetReal(i.c, (C.c_uint * 1)(0), 1, None) == ERROR and "value[] is NULL" in i.last
    assert lib.fmi2SetReal(i.c, None, 2, None) == ERROR
    assert lib.fmi2GetReal(i.c, None, 0, None) == OK
    assert lib.fmi2SetReal(i.c, None, 0, None) == OK
    assert lib.fmi2GetFMUstate(i.c, None) == ERROR and "NULL" in i.last
    assert lib.fmi2SerializedFMUstateSize(i.c, None, None) == ERROR
    assert lib.fmi2GetRealStatus(i.c, 2, None) == ERROR
    still_works(i)
    i.free()


def test_unknown_and_mistyped_references(fmu: Fmu) -> None:
    i = stepping(fmu)
    n = len(fmu.md.modelVariables)
    for vr in (n, n + 1, 2**31, 2**32 - 1):
        st, _ = i.get_real([vr])
        assert st == ERROR and f"unknown value reference {vr}" in i.last
    integer = next(v for v in fmu.md.modelVariables if v.type in ("Integer", "Enumeration"))
    st, _ = i.get_real([integer.valueReference])
    assert st == ERROR and f"{integer.name}" in i.last and "not a Real" in i.last
    assert fmu.lib.fmi2GetString(i.c, (C.c_uint * 1)(0), 1, (C.c_char_p * 1)()) == ERROR and "String" in i.last
    still_works(i)
    i.free()


@pytest.mark.parametrize("bad", BAD_NUMBERS + [1e300])
def test_non_finite_inputs_and_parameters_are_refused(fmu: Fmu, bad: float) -> None:
    i = fmu.instance()
    name = first_input(fmu)
    param = "m" if "Plant" in fmu.path.name else "m_nom"
    if math.isfinite(bad):
        # Huge but finite: accepted as a value, the computation reports the failure.
        assert i.set_real([fmu.vr[param]], [bad]) == OK
        assert fmu.lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 0, 0.0) == OK
        assert fmu.lib.fmi2EnterInitializationMode(i.c) == OK
        st = fmu.lib.fmi2ExitInitializationMode(i.c)
        if st == OK:
            st = i.do_step(0.0, 1e-3)
            vals = i.get_real([0, 1, 2, 3])[1]
            assert st == ERROR or all(math.isfinite(v) for v in vals)
        i.free()
        return
    assert i.set_real([fmu.vr[param]], [bad]) == ERROR and "not a finite number" in i.last
    assert i.set_real([fmu.vr[name]], [bad]) == ERROR and name in i.last
    i.free()
    i = stepping(fmu)
    assert i.set_real([fmu.vr[name]], [bad]) == ERROR
    still_works(i)
    i.free()


def test_nonpositive_masses_and_inertias(fmu: Fmu) -> None:
    names = ["m", "Jp", "Jy"] if "Plant" in fmu.path.name else ["m_nom", "Jp_nom", "Jy_nom"]
    i = fmu.instance()
    for n in names:
        for bad in (0.0, -1.0):
            assert i.set_real([fmu.vr[n]], [bad]) == ERROR and n in i.last
    i.free()


def test_out_of_range_enumeration(fmu: Fmu) -> None:
    name = "integrator" if "Plant" in fmu.path.name else "reference"
    i = fmu.instance()
    for bad in (0, 99, -1):
        assert i.set_integer([fmu.vr[name]], [bad]) == ERROR and "outside" in i.last
    i.free()


def test_fixed_parameter_after_initialization_and_outputs_never_settable(fmu: Fmu) -> None:
    i = stepping(fmu)
    fixed = next(v for v in fmu.md.modelVariables if v.variability == "fixed" and v.type == "Real")
    assert i.set_real([fixed.valueReference], [0.5]) == ERROR and "cannot be set in state StepComplete" in i.last
    out = next(v for v in fmu.md.modelVariables if v.causality == "output")
    assert i.set_real([out.valueReference], [0.5]) == ERROR and out.name in i.last
    local = next(v for v in fmu.md.modelVariables if v.causality == "local" and v.type == "Real")
    assert i.set_real([local.valueReference], [0.5]) == ERROR
    tunable = next(v for v in fmu.md.modelVariables if v.variability == "tunable" and v.type == "Real")
    assert i.set_real([tunable.valueReference], [float(tunable.start)]) == OK
    still_works(i)
    i.free()


def test_partially_bad_set_changes_nothing(fmu: Fmu) -> None:
    i = stepping(fmu)
    name = first_input(fmu)
    before = i.get_real([fmu.vr[name]])[1]
    assert i.set_real([fmu.vr[name], 9999], [0.123, 1.0]) == ERROR
    assert i.get_real([fmu.vr[name]])[1] == before
    i.free()


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf])
def test_bad_step_sizes(fmu: Fmu, h: float) -> None:
    i = stepping(fmu)
    assert i.do_step(0.0, h) == ERROR and "communicationStepSize" in i.last
    still_works(i)
    i.free()


def test_communication_point_mismatch_and_step_past_stop(fmu: Fmu) -> None:
    i = stepping(fmu, stop=0.002)
    assert i.do_step(0.5, 1e-3) == ERROR and "does not match" in i.last
    assert i.do_step(0.0, 0.01) == ERROR and "past stopTime" in i.last
    still_works(i)
    assert i.do_step(0.001, 1e-3 + 1e-13) == OK  # rounding at the stop time is tolerated
    i.free()


def test_setup_experiment_rejects_bad_times(fmu: Fmu) -> None:
    i = fmu.instance()
    assert fmu.lib.fmi2SetupExperiment(i.c, 0, 0.0, math.nan, 0, 0.0) == ERROR
    assert fmu.lib.fmi2SetupExperiment(i.c, 0, 0.0, 1.0, 1, 0.5) == ERROR and "stopTime" in i.last
    assert fmu.lib.fmi2SetupExperiment(i.c, 0, 0.0, 1.0, 1, 2.0) == OK
    i.free()


def test_instantiate_refusals(fmu: Fmu) -> None:
    logs: list[str] = []
    logger = LOGGER(lambda env, name, st, cat, fmt, msg: logs.append(msg.decode()))
    cb = Callbacks(logger, ALLOC(lambda n, s: None), FREE(lambda p: None), STEP_FINISHED(0), None)
    lib = fmu.lib
    guid = fmu.guid.encode()
    assert not lib.fmi2Instantiate(b"x", 1, b"{wrong}", None, C.byref(cb), 0, 0)
    assert "GUID" in logs[-1]
    assert not lib.fmi2Instantiate(b"x", 2, guid, None, C.byref(cb), 0, 0)
    assert "fmuType 2" in logs[-1] and "fmi2ModelExchange (0) and fmi2CoSimulation (1)" in logs[-1]
    assert not lib.fmi2Instantiate(b"", 1, guid, None, C.byref(cb), 0, 0)
    assert not lib.fmi2Instantiate(None, 1, guid, None, C.byref(cb), 0, 0)
    assert "instanceName" in logs[-1]
    assert not lib.fmi2Instantiate(b"x", 1, None, None, C.byref(cb), 0, 0)
    assert not lib.fmi2Instantiate(b"x", 1, guid, None, None, 0, 0)
    nolog = Callbacks(LOGGER(0), ALLOC(0), FREE(0), STEP_FINISHED(0), None)
    assert not lib.fmi2Instantiate(b"x", 1, guid, None, C.byref(nolog), 0, 0)
    # visible=true, loggingOn=true and a NULL resource location are fine (OMSimulator does this).
    c = lib.fmi2Instantiate(b"x", 1, guid, None, C.byref(cb), 1, 1)
    assert c
    lib.fmi2FreeInstance(c)


def test_debug_logging_categories(fmu: Fmu) -> None:
    i = fmu.instance()
    bad = (C.c_char_p * 2)(b"logEvents", b"logNoSuchThing")
    assert fmu.lib.fmi2SetDebugLogging(i.c, 1, 2, bad) == ERROR and "logNoSuchThing" in i.last
    good = (C.c_char_p * 1)(b"logFmiCalls")
    assert fmu.lib.fmi2SetDebugLogging(i.c, 1, 1, good) == OK
    n = len(i.log)
    fmu.lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 0, 0.0)
    assert any("fmi2SetupExperiment" in m for _, cat, m in i.log[n:] if cat == "logFmiCalls")
    assert fmu.lib.fmi2SetDebugLogging(i.c, 0, 0, None) == OK
    n = len(i.log)
    fmu.lib.fmi2EnterInitializationMode(i.c)
    assert len(i.log) == n
    assert fmu.lib.fmi2SetDebugLogging(i.c, 1, 1, (C.c_char_p * 1)(None)) == ERROR
    i.free()


def test_percent_signs_are_never_interpreted(fmu: Fmu) -> None:
    i = fmu.instance()
    cats = (C.c_char_p * 1)(b"%s%n%x")
    assert fmu.lib.fmi2SetDebugLogging(i.c, 1, 1, cats) == ERROR
    assert "%s%n%x" in i.last and i.formats == {b"%s"}
    i.free()


def test_unsupported_input_derivatives(fmu: Fmu) -> None:
    i = stepping(fmu)
    vr = (C.c_uint * 1)(fmu.vr[first_input(fmu)])
    assert fmu.lib.fmi2SetRealInputDerivatives(i.c, vr, 1, (C.c_int * 1)(1), (C.c_double * 1)(1.0)) == ERROR
    assert "canInterpolateInputs" in i.last
    still_works(i)
    i.free()
