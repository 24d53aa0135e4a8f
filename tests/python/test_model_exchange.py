"""Model Exchange through the raw C ABI and through fmpy: exact directional derivatives against
central differences, events, FMU state, refusals, and importers' solvers against Co-Simulation."""

from __future__ import annotations

import ctypes as C
import math
from pathlib import Path

import numpy as np
import pytest
from fmi2_abi import ERROR, OK, Fmu, Instance, bring_to

FMUS = ["Heli2DofPlant", "Heli2DofController"]


@pytest.fixture(scope="module", params=FMUS)
def fmu(request: pytest.FixtureRequest, fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Fmu:
    return Fmu(fmu_dir / f"{request.param}.fmu", tmp_path_factory.mktemp(request.param))


def never(i: Instance) -> None:
    raise AssertionError("not used")


def reals(n: int, values: list[float] | None = None) -> C.Array:
    return (C.c_double * n)(*(values or []))


def states(i: Instance, n: int) -> list[float]:
    x = reals(n)
    assert i.lib.fmi2GetContinuousStates(i.c, x, n) == OK, i.last
    return list(x)


def set_states(i: Instance, x: list[float]) -> None:
    assert i.lib.fmi2SetContinuousStates(i.c, reals(len(x), x), len(x)) == OK, i.last


def derivatives(i: Instance, n: int) -> list[float]:
    dx = reals(n)
    assert i.lib.fmi2GetDerivatives(i.c, dx, n) == OK, i.last
    return list(dx)


def knowns_and_unknowns(fmu: Fmu) -> tuple[list[str], list[str]]:
    md = fmu.md
    state_names = [d.variable.derivative.name for d in md.derivatives]
    der_names = [d.variable.name for d in md.derivatives]
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    unknowns = list(dict.fromkeys(outputs + der_names))
    return inputs + state_names, unknowns


def moving_point(fmu: Fmu, i: Instance) -> None:
    """Away from rest, saturation and the dead zone, with the adaptation on."""
    rng = np.random.default_rng(5)
    if "Plant" in fmu.path.name:
        assert i.set_real([fmu.vr[n] for n in ("Vp", "Vy", "d_theta", "d_psi")], [2.0, 3.5, 0.1, -0.2]) == OK
        set_states(i, [0.4, 0.3, -0.7, 1.3, 0.0, 0.0])  # the motor lag states (unused without a lag)
    else:
        assert i.set_real([fmu.vr[n] for n in ("theta", "psi", "dtheta", "dpsi")], [0.01, 0.02, 0.03, -0.02]) == OK
        x = np.array(states(i, fmu.n_states))
        set_states(i, list(x + 0.02 * rng.standard_normal(len(x))))
        sat = (C.c_int * 1)()
        assert i.lib.fmi2GetBoolean(i.c, (C.c_uint * 1)(fmu.vr["saturated"]), 1, sat) == OK and not sat[0]


def jacobian_fd(fmu: Fmu, i: Instance, knowns: list[str], unknowns: list[str]) -> tuple[np.ndarray, np.ndarray]:
    lib, c = i.lib, i.c
    state_names = [d.variable.derivative.name for d in fmu.md.derivatives]
    der_names = [d.variable.name for d in fmu.md.derivatives]
    uvr = [fmu.vr[u] for u in unknowns]

    def read() -> np.ndarray:
        st, y = i.get_real(uvr)
        assert st == OK, i.last
        return np.array(y)

    exact = np.empty((len(unknowns), len(knowns)))
    fd = np.empty_like(exact)
    x0 = states(i, fmu.n_states)
    for k, name in enumerate(knowns):
        seed = reals(1, [1.0])
        out = reals(len(uvr))
        assert lib.fmi2GetDirectionalDerivative(c, (C.c_uint * len(uvr))(*uvr), len(uvr),
                                                (C.c_uint * 1)(fmu.vr[name]), 1, seed, out) == OK, i.last
        exact[:, k] = list(out)
        if name in state_names:
            j = state_names.index(name)
            h = 1e-6 * max(1.0, abs(x0[j]))
            xp, xm = list(x0), list(x0)
            xp[j] += h
            xm[j] -= h
            set_states(i, xp)
            yp = read()
            set_states(i, xm)
            ym = read()
            set_states(i, x0)
        else:
            st, (v0,) = i.get_real([fmu.vr[name]])
            h = 1e-6 * max(1.0, abs(v0))
            assert i.set_real([fmu.vr[name]], [v0 + h]) == OK
            yp = read()
            assert i.set_real([fmu.vr[name]], [v0 - h]) == OK
            ym = read()
            assert i.set_real([fmu.vr[name]], [v0]) == OK
        fd[:, k] = (yp - ym) / (2 * h)
    assert der_names  # the derivatives are among the unknowns
    return exact, fd


def test_directional_derivatives_match_central_differences(fmu: Fmu) -> None:
    i = bring_to(fmu, "ContinuousTimeMode", never, me=True)
    try:
        moving_point(fmu, i)
        knowns, unknowns = knowns_and_unknowns(fmu)
        exact, fd = jacobian_fd(fmu, i, knowns, unknowns)
        scale = 1.0 + np.abs(fd)
        worst = np.unravel_index(np.argmax(np.abs(exact - fd) / scale), exact.shape)
        assert np.all(np.abs(exact - fd) <= 1e-5 * scale), (
            f"d {unknowns[worst[0]]} / d {knowns[worst[1]]}: exact {exact[worst]}, central difference {fd[worst]}")
        # Not a trivial Jacobian: every unknown but the built-in reference depends on something here
        # (the motor lag's and the augmented error's states are 0 with those options off; their
        # partials are tested where they are on: test_rig_effects.py, test_augmented_error.py).
        for r, name in enumerate(unknowns):
            assert np.any(exact[r] != 0.0) or name in ("theta_d", "psi_d", "der_Vp_lag", "der_Vy_lag", "der_xi_theta",
                                                       "der_xi_psi"), name
        # A seed vector is the matching linear combination of columns.
        uvr = [fmu.vr[u] for u in unknowns]
        kvr = [fmu.vr[k] for k in knowns]
        seed = np.linspace(-1.0, 1.0, len(kvr))
        out = reals(len(uvr))
        assert i.lib.fmi2GetDirectionalDerivative(i.c, (C.c_uint * len(uvr))(*uvr), len(uvr), (C.c_uint * len(kvr))(*kvr),
                                                  len(kvr), reals(len(kvr), list(seed)), out) == OK
        assert np.allclose(list(out), exact @ seed, rtol=1e-12, atol=1e-12)
    finally:
        i.free()


def test_declared_dependencies_cover_every_nonzero_partial(fmu: Fmu) -> None:
    """ModelStructure is what a host builds its sparse Jacobian from: a partial that is non-zero
    where the declaration says none would be silently dropped by the host."""
    i = bring_to(fmu, "ContinuousTimeMode", never, me=True)
    try:
        moving_point(fmu, i)
        knowns, unknowns = knowns_and_unknowns(fmu)
        exact, _ = jacobian_fd(fmu, i, knowns, unknowns)
        index = {v.name: n for n, v in enumerate(fmu.md.modelVariables, start=1)}
        declared: dict[str, set[str]] = {}
        for u in list(fmu.md.outputs) + list(fmu.md.derivatives):
            deps = u.dependencies
            declared[u.variable.name] = {d.name for d in deps} if deps is not None else set(knowns)
        for r, name in enumerate(unknowns):
            for k, kn in enumerate(knowns):
                if exact[r, k] != 0.0:
                    assert kn in declared[name], f"d {name} / d {kn} = {exact[r, k]} but {kn} (index {index[kn]}) is not declared"
    finally:
        i.free()


def test_cosimulation_knowns_are_the_inputs_only(fmu: Fmu) -> None:
    i = bring_to(fmu, "StepComplete", never)
    try:
        state = fmu.md.derivatives[0].variable.derivative.name
        out = "theta" if "Plant" in fmu.path.name else "Vp"
        du = reals(1)
        st = i.lib.fmi2GetDirectionalDerivative(i.c, (C.c_uint * 1)(fmu.vr[out]), 1, (C.c_uint * 1)(fmu.vr[state]), 1,
                                                reals(1, [1.0]), du)
        if state in [v.name for v in fmu.md.modelVariables if v.causality == "input"]:
            pytest.fail("a state is an input")
        assert st == ERROR and "not a known" in i.last and "the knowns are the inputs" in i.last
        name = "Vp" if "Plant" in fmu.path.name else "theta"
        st = i.lib.fmi2GetDirectionalDerivative(i.c, (C.c_uint * 1)(fmu.vr[out]), 1, (C.c_uint * 1)(fmu.vr[name]), 1,
                                                reals(1, [1.0]), du)
        assert st == OK, i.last
        # The plant has no direct feedthrough; the controller's voltage depends on theta.
        assert (du[0] == 0.0) == ("Plant" in fmu.path.name)
        st = i.lib.fmi2GetDirectionalDerivative(i.c, (C.c_uint * 1)(fmu.vr[name]), 1, (C.c_uint * 1)(fmu.vr[name]), 1,
                                                reals(1, [1.0]), du)
        assert st == ERROR and "not an unknown" in i.last
        st = i.lib.fmi2GetDirectionalDerivative(i.c, (C.c_uint * 1)(fmu.vr[out]), 1, (C.c_uint * 1)(fmu.vr[name]), 1,
                                                reals(1, [math.nan]), du)
        assert st == ERROR and "not a finite number" in i.last
    finally:
        i.free()


def test_wrong_counts_and_values_are_refused(fmu: Fmu) -> None:
    i = bring_to(fmu, "ContinuousTimeMode", never, me=True)
    try:
        n = fmu.n_states
        x = states(i, n)
        assert i.lib.fmi2SetContinuousStates(i.c, reals(n + 1, x + [0.0]), n + 1) == ERROR and f"but this FMU has {n}" in i.last
        bad = list(x)
        bad[0] = math.inf
        assert i.lib.fmi2SetContinuousStates(i.c, reals(n, bad), n) == ERROR and "not a finite number" in i.last
        assert states(i, n) == x  # nothing changed
        assert i.lib.fmi2GetDerivatives(i.c, reals(n), n - 1) == ERROR
        nz = fmu.n_indicators
        assert i.lib.fmi2GetEventIndicators(i.c, reals(nz + 1), nz + 1) == ERROR and "event indicators" in i.last
        assert i.lib.fmi2SetTime(i.c, math.nan) == ERROR and "not finite" in i.last
    finally:
        i.free()


def test_fmu_state_restores_a_model_exchange_instance_exactly(fmu: Fmu) -> None:
    i = bring_to(fmu, "ContinuousTimeMode", never, me=True)
    try:
        moving_point(fmu, i)
        assert i.lib.fmi2SetTime(i.c, 0.25) == OK
        before = derivatives(i, fmu.n_states)
        st, s = i.get_state()
        st2, blob = i.serialize(s)
        assert st == OK and st2 == OK
        set_states(i, [1.1 * x + 0.01 for x in states(i, fmu.n_states)])
        assert i.lib.fmi2SetTime(i.c, 3.0) == OK
        assert derivatives(i, fmu.n_states) != before
        st, s2 = i.deserialize(blob)
        assert st == OK and i.lib.fmi2SetFMUstate(i.c, s2) == OK
        assert derivatives(i, fmu.n_states) == before
        # A Model Exchange state does not go into a Co-Simulation instance.
        cs = bring_to(fmu, "StepComplete", never)
        st, _ = cs.deserialize(blob)
        assert st == ERROR and "ModelExchange instance" in cs.last
        cs.free()
    finally:
        i.free()


def test_controller_events(fmu_dir: Path, tmp_path: Path) -> None:
    fmu = Fmu(fmu_dir / "Heli2DofController.fmu", tmp_path)
    lib = fmu.lib
    # The minimum-jerk move's corners are time events: at its start and at its end.
    i = fmu.instance(fmu_type=0)
    assert lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 1, 10.0) == OK
    assert lib.fmi2EnterInitializationMode(i.c) == OK
    assert i.set_real([fmu.vr["ref_start"], fmu.vr["ref_duration"]], [0.5, 2.0]) == OK
    assert lib.fmi2ExitInitializationMode(i.c) == OK

    class EventInfo(C.Structure):
        _fields_ = [("newDiscreteStatesNeeded", C.c_int), ("terminateSimulation", C.c_int),
                    ("nominalsChanged", C.c_int), ("valuesChanged", C.c_int),
                    ("nextEventTimeDefined", C.c_int), ("nextEventTime", C.c_double)]

    info = EventInfo()
    assert lib.fmi2NewDiscreteStates(i.c, C.byref(info)) == OK
    assert info.nextEventTimeDefined and info.nextEventTime == 0.5 and not info.newDiscreteStatesNeeded
    assert lib.fmi2SetTime(i.c, 0.5) == OK
    assert lib.fmi2NewDiscreteStates(i.c, C.byref(info)) == OK
    assert info.nextEventTimeDefined and info.nextEventTime == 2.5
    assert lib.fmi2SetTime(i.c, 2.5) == OK
    assert lib.fmi2NewDiscreteStates(i.c, C.byref(info)) == OK
    assert not info.nextEventTimeDefined
    # The dead-zone indicator is ||s|| - sigma only for the hard dead zone (dead_zone_ramp = 0).
    z = reals(4)
    assert lib.fmi2GetEventIndicators(i.c, z, 4) == OK and z[0] == 1.0
    i.free()
    i = fmu.instance(fmu_type=0)
    assert lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 1, 10.0) == OK
    assert lib.fmi2EnterInitializationMode(i.c) == OK
    assert i.set_real([fmu.vr["dead_zone_ramp"], fmu.vr["sigma"]], [0.0, 0.02]) == OK
    assert i.set_real([fmu.vr["theta"]], [0.01]) == OK
    assert lib.fmi2ExitInitializationMode(i.c) == OK
    assert lib.fmi2NewDiscreteStates(i.c, C.byref(info)) == OK
    assert lib.fmi2GetEventIndicators(i.c, z, 4) == OK
    st, (s1, s2) = i.get_real([fmu.vr["s_theta"], fmu.vr["s_psi"]])
    assert z[0] == pytest.approx(math.hypot(s1, s2) - 0.02, abs=1e-15)
    i.free()


def test_smc_is_refused_in_model_exchange_with_the_reason(fmu_dir: Path, tmp_path: Path) -> None:
    fmu = Fmu(fmu_dir / "Heli2DofController.fmu", tmp_path)
    i = fmu.instance(fmu_type=0)
    lib = fmu.lib
    assert lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 1, 10.0) == OK
    assert lib.fmi2EnterInitializationMode(i.c) == OK
    assert i.set_integer([fmu.vr["law"]], [2]) == OK
    assert lib.fmi2ExitInitializationMode(i.c) == ERROR
    assert "law = smc is not available in Model Exchange" in i.last and "Co-Simulation" in i.last
    i.free()


@pytest.mark.parametrize("fmi", ["2", "3"])
@pytest.mark.parametrize("solver", ["CVode", "Euler"])
@pytest.mark.parametrize("name", FMUS)
def test_fmpy_integrates_each_fmu_like_its_cosimulation(fmu_dir: Path, name: str, solver: str, fmi: str) -> None:
    """fmpy's own Model Exchange loop (CVODE with root finding, or explicit Euler at 0.1 ms)
    against the FMU's FMI 2.0 Co-Simulation interface, open loop, through FMI 2.0 and 3.0."""
    from fmpy import simulate_fmu

    fmu = str(fmu_dir / ("fmi3" if fmi == "3" else "") / f"{name}.fmu")
    cs_fmu = str(fmu_dir / f"{name}.fmu")
    if name == "Heli2DofPlant":
        start, out, bound = {"Vp": 0.5, "Vy": 3.0}, ["theta", "psi", "dtheta", "dpsi"], {"CVode": 1e-7, "Euler": 1e-3}
    else:
        # Open loop the adaptation runs away; one second shows it through both interfaces.
        start, out, bound = {"theta": 0.1}, ["Vp", "Vy"], {"CVode": 0.2, "Euler": 0.2}
    kw = {"step_size": 1e-4} if solver == "Euler" else {"relative_tolerance": 1e-8}
    me = simulate_fmu(fmu, fmi_type="ModelExchange", solver=solver, stop_time=1.0, output_interval=1e-3,
                      start_values=start, output=out, **kw)
    cs = simulate_fmu(cs_fmu, fmi_type="CoSimulation", stop_time=1.0, output_interval=1e-3, start_values=start, output=out)
    for name_ in out:
        a = np.interp(cs["time"], me["time"], me[name_])
        scale = max(1.0, float(np.max(np.abs(cs[name_]))))
        assert np.max(np.abs(a - cs[name_])) <= bound[solver] * scale, name_
