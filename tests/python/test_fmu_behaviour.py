"""The FMUs through fmpy: direct feedthrough, variable steps, FMU state across instances,
reset, and bad input turned into fmi2Error with a message instead of a crash or a NaN."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from heli2dof.fmi.errors import FmuError
from heli2dof.fmi.fmi2 import Slave

H = 1e-3
MEAS = ["theta", "psi", "dtheta", "dpsi"]


def started(path: Path, name: str, stop: float | None = 10.0, **params: object) -> Slave:
    s = Slave(path, name)
    s.instantiate()
    s.raw.setupExperiment(startTime=0.0, stopTime=stop)
    s.enter_init()
    s.set(params)
    s.exit_init()
    return s


def closed_loop(plant: Slave, ctrl: Slave, k0: int, k1: int) -> np.ndarray:
    y_vr, c_vr, u_vr, p_vr = plant.vrs(MEAS), ctrl.vrs(MEAS), ctrl.vrs(["Vp", "Vy"]), plant.vrs(["Vp", "Vy"])
    rows = []
    for k in range(k0, k1):
        y = plant.get_real(y_vr)
        ctrl.set_real(c_vr, y)
        u = ctrl.get_real(u_vr)
        plant.set_real(p_vr, u)
        rows.append(y + u)
        ctrl.do_step(k * H, H)
        plant.do_step(k * H, H)
    return np.array(rows)


def test_controller_output_follows_inputs_at_the_same_point(controller_fmu: Path) -> None:
    with started(controller_fmu, "c") as c:
        vp = c.vrs(["Vp"])
        c.set_real(c.vrs(["theta"]), [0.0])
        a = c.get_real(vp)[0]
        c.set_real(c.vrs(["theta"]), [-0.2])
        b = c.get_real(vp)[0]
        assert b > a + 1.0, (a, b)  # pitch below target: more pitch voltage, before any step


def test_state_serialized_at_5s_continues_bit_identically_in_new_instances(plant_fmu: Path, controller_fmu: Path) -> None:
    params = dict(d_amp_theta=0.75, d_amp_psi=0.75, m=2.15, Jp=0.043)
    with started(plant_fmu, "p", **params) as p, started(controller_fmu, "c") as c:
        closed_loop(p, c, 0, 5000)
        blobs = []
        for s in (p, c):
            st = s.raw.getFMUstate()
            blobs.append(s.raw.serializeFMUstate(st))
            s.raw.freeFMUstate(st)
        reference = closed_loop(p, c, 5000, 10000)
    with Slave(plant_fmu, "p2") as p2, Slave(controller_fmu, "c2") as c2:
        for s, blob in ((p2, blobs[0]), (c2, blobs[1])):
            s.instantiate()
            st = s.raw.deSerializeFMUstate(blob)
            s.raw.setFMUstate(st)
            s.raw.freeFMUstate(st)
        resumed = closed_loop(p2, c2, 5000, 10000)
    assert resumed.tobytes() == reference.tobytes()
    assert abs(reference[-1, 0] - 0.3) < 0.01


def test_foreign_state_blob_is_refused(plant_fmu: Path, controller_fmu: Path) -> None:
    with started(plant_fmu, "p") as p, started(controller_fmu, "c") as c:
        st = c.raw.getFMUstate()
        blob = c.raw.serializeFMUstate(st)
        with pytest.raises(FMICallException):
            p.raw.deSerializeFMUstate(blob)
        assert "belongs to FMU" in p.log[-1]
        corrupt = bytearray(blob)
        corrupt[len(corrupt) // 2] ^= 0x10
        with pytest.raises(FMICallException):
            c.raw.deSerializeFMUstate(bytes(corrupt))
        assert "checksum" in c.log[-1]


def test_wrong_guid_is_refused_with_a_message(plant_fmu: Path) -> None:
    s = Slave(plant_fmu, "p")
    s.md.guid = "{00000000-0000-0000-0000-000000000000}"
    s._fmu.guid = s.md.guid
    with pytest.raises(FmuError, match="GUID"):
        s.instantiate()
    s.close()


@pytest.mark.parametrize("call", ["doStep", "exitInitializationMode", "terminate"])
def test_calls_in_the_wrong_state_are_errors_naming_function_and_state(plant_fmu: Path, call: str) -> None:
    with Slave(plant_fmu, "p") as s:
        s.instantiate()
        fn = getattr(s.raw, call)
        with pytest.raises(FMICallException) as e:
            fn(0.0, H) if call == "doStep" else fn()
        assert e.value.status == 3
        assert "not allowed in state Instantiated" in s.log[-1] and f"fmi2{call[0].upper()}{call[1:]}" in s.log[-1]


def test_unknown_reference_wrong_type_and_nan_are_refused_and_the_run_goes_on(plant_fmu: Path) -> None:
    with started(plant_fmu, "p") as s:
        with pytest.raises(FMICallException):
            s.raw.getReal([9999])
        assert "unknown value reference 9999" in s.log[-1]
        with pytest.raises(FMICallException):
            s.raw.getInteger(s.vrs(["theta"]))
        assert "is a Real" in s.log[-1]
        with pytest.raises(FMICallException):
            s.raw.setReal(s.vrs(["Vp", "Vy"]), [1.0, math.nan])
        assert "not a finite number" in s.log[-1]
        # Rejected calls change nothing: Vp was not half-applied.
        assert s.get_real(s.vrs(["Vp_applied"]))[0] == 0.0
        with pytest.raises(FMICallException):
            s.raw.setReal(s.vrs(["m"]), [2.0])  # fixed parameter after initialization
        assert "cannot be set in state StepComplete" in s.log[-1]
        s.do_step(0.0, H)
        assert all(math.isfinite(v) for v in s.get_real(s.vrs(MEAS)))


def test_nonpositive_inertia_is_refused(plant_fmu: Path) -> None:
    with Slave(plant_fmu, "p") as s:
        s.instantiate()
        for bad in (0.0, -0.02):
            with pytest.raises(FMICallException):
                s.raw.setReal(s.vrs(["Jp"]), [bad])
            assert "Jp" in s.log[-1]


def test_variable_steps_tolerant_points_and_partial_last_step(plant_fmu: Path) -> None:
    with started(plant_fmu, "p", stop=0.01) as s:
        s.set_real(s.vrs(["Vp", "Vy"]), [1.0, 3.0])
        t = 0.0
        for h in (1e-3, 2.5e-3, 0.3e-3, 4e-3):
            s.do_step(t, h)
            t += h
        s.do_step(t + 3e-15, 0.01 - t)  # accumulated rounding in the master's clock is accepted
        with pytest.raises(FMICallException):
            s.raw.doStep(0.01, 1e-3)  # past stopTime
        assert "past stopTime" in s.log[-1]
        with pytest.raises(FMICallException):
            s.raw.doStep(0.5, 1e-3)  # not the FMU's time
        assert "does not match" in s.log[-1]


def test_setup_without_stop_time_works(plant_fmu: Path) -> None:
    with started(plant_fmu, "p", stop=None) as s:
        for k in range(20000):
            s.do_step(k * H, H)


def test_reset_restores_start_values_exactly(plant_fmu: Path, controller_fmu: Path) -> None:
    for path in (plant_fmu, controller_fmu):
        with started(path, "x") as s:
            names = [v.name for v in s.md.modelVariables if v.type == "Real" and v.start is not None]
            vrs = s.vrs(names)
            first = s.get_real(vrs)
            s.set_real(s.vrs(["theta" if "Controller" in path.name else "Vp"]), [0.4])
            for k in range(100):
                s.do_step(k * H, H)
            s.raw.reset()
            s.enter_init()
            again = s.get_real(vrs)
            assert again == first
            assert again == [float(s.variables[n].start) for n in names]


@pytest.mark.parametrize("g_law", ["as_printed", "transposed"])
def test_extreme_adaptation_gains_never_output_nan(controller_fmu: Path, plant_fmu: Path, g_law: str) -> None:
    with started(plant_fmu, "p") as p, started(controller_fmu, "c", Gamma2_1=1e8, Gamma2_2=1e8, reference="step", g_law=g_law) as c:
        out = closed_loop(p, c, 0, 3000)
        assert np.isfinite(out).all()
        assert np.abs(out[:, 4:]).max() <= 24.0


def test_update_to_non_finite_estimates_is_refused_with_one_warning(controller_fmu: Path, plant_fmu: Path) -> None:
    gains = {f"Gamma1_{i}": 1e308 for i in range(1, 6)}
    with started(plant_fmu, "p") as p, started(controller_fmu, "c", reference="step", **gains) as c:
        out = closed_loop(p, c, 0, 2000)
        assert np.isfinite(out).all()
        refused = c.get_integer(c.vrs(["refused_updates"]))[0]
        assert refused > 0
        warnings = [line for line in c.log if "refused" in line]
        assert len(warnings) == 1 and "logStatusWarning" in warnings[0]
        est = c.get_real(c.vrs([f"W_hat_{i}_{j}" for i in range(1, 6) for j in (1, 2)]))
        assert all(math.isfinite(v) for v in est)


def test_update_through_a_singular_g_hat_is_refused(controller_fmu: Path) -> None:
    """The controller alone, held at a large constant error with the transposed law and a big
    Gamma2: each raw update would flip the sign of det(g_hat), i.e. pass through singularity."""
    with started(controller_fmu, "c", reference="external", g_law="transposed", Gamma2_1=100.0, Gamma2_2=100.0) as c:
        vr = c.vrs(["theta", "psi", "dtheta", "dpsi", "theta_ref", "psi_ref"])
        g_vr = c.vrs(["g_hat_1_1", "g_hat_2_1", "g_hat_1_2", "g_hat_2_2"])
        det0 = np.linalg.det(np.array(c.get_real(g_vr)).reshape(2, 2, order="F"))
        outputs = []
        for k in range(500):
            c.set_real(vr, [0.5, 0.5, 0.0, 0.0, 0.0, 0.0])
            outputs.append(c.get_real(c.vrs(["Vp", "Vy"])))
            c.do_step(k * H, H)
        assert np.isfinite(outputs).all()
        assert c.get_integer(c.vrs(["refused_updates"]))[0] > 0
        det = np.linalg.det(np.array(c.get_real(g_vr)).reshape(2, 2, order="F"))
        assert det * det0 > 0 and abs(det) >= 1e-3 * abs(det0)
        assert sum("refused" in line for line in c.log) == 1


@pytest.mark.parametrize("fmi", [2, 3])
def test_saturated_steps_counts_the_steps_taken_from_a_saturated_point(fmu_dir: Path, fmi: int) -> None:
    """`saturated_steps` is what a host gets by reading `saturated` at every point it steps from
    (the study engine reads it once per run instead): equal at every point, kept in an FMU state,
    and 0 again after a reset."""
    from heli2dof.fmi.fmi2 import open_instance

    with open_instance(fmu_dir, "Heli2DofPlant", "p", fmi) as p, open_instance(fmu_dir, "Heli2DofController", "c", fmi) as c:
        for s, params in ((p, {}), (c, {"reference": "step"})):
            s.instantiate()
            s.setup(0.0, 10.0)
            s.enter_init()
            s.set(params)
            s.exit_init()
        y_vr, c_vr, u_vr, p_vr = p.vrs(MEAS), c.vrs(MEAS), c.vrs(["Vp", "Vy"]), p.vrs(["Vp", "Vy"])
        sat_vr, n_vr = c.vrs(["saturated"]), c.vrs(["saturated_steps"])
        flags: list[bool] = []
        for k in range(3000):
            c.set_real(c_vr, p.get_real(y_vr))
            p.set_real(p_vr, c.get_real(u_vr))
            flags.append(bool(c.get_boolean(sat_vr)[0]))
            assert c.get_integer(n_vr)[0] == sum(flags[:-1]), k
            c.do_step(k * H, H)
            p.do_step(k * H, H)
        n = c.get_integer(n_vr)[0]
        assert n == sum(flags) and 0 < n < len(flags), (n, len(flags))
        if fmi == 2:
            state = c.raw.getFMUstate()
            for k in range(3000, 3100):
                c.set_real(c_vr, [0.5, 0.5, 0.0, 0.0])
                c.get_real(u_vr)
                c.do_step(k * H, H)
            assert c.get_integer(n_vr)[0] > n
            c.raw.setFMUstate(state)
            c.raw.freeFMUstate(state)
            assert c.get_integer(n_vr)[0] == n
            c.raw.reset()
            c.setup(0.0, 10.0)
            c.enter_init()
            c.exit_init()
            assert c.get_integer(n_vr)[0] == 0
