"""The rig effects on the FMUs themselves: off by default and then bit for bit today's results;
each effect doing what its model description says; noise reproducible per seed, independent
across seeds and carried by the FMU state; sampled controllers restoring mid-hold; out-of-range
values refused by name; Model Exchange refusing what it cannot integrate."""

from __future__ import annotations

import ctypes as C
import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmi2_abi import ERROR, OK, Fmu, Instance

from heli2dof.cmdline.output import read_csv

# About 150 s on 2 cores: started first (conftest.py).
pytestmark = pytest.mark.long(150)

H = 1e-3
DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def plant(fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Fmu:
    return Fmu(fmu_dir / "Heli2DofPlant.fmu", tmp_path_factory.mktemp("plant"))


@pytest.fixture(scope="module")
def ctrl(fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Fmu:
    return Fmu(fmu_dir / "Heli2DofController.fmu", tmp_path_factory.mktemp("ctrl"))


def set_values(fmu: Fmu, i: Instance, values: dict[str, Any]) -> list[int]:
    """Sets each value by its type; the statuses in order."""
    out = []
    for name, v in values.items():
        vr = (C.c_uint * 1)(fmu.vr[name])
        kind = fmu.vars[name].type
        if kind == "Real":
            out.append(i.lib.fmi2SetReal(i.c, vr, 1, (C.c_double * 1)(float(v))))
        elif kind == "Boolean":
            out.append(i.lib.fmi2SetBoolean(i.c, vr, 1, (C.c_int * 1)(int(bool(v)))))
        else:
            out.append(i.lib.fmi2SetInteger(i.c, vr, 1, (C.c_int * 1)(int(v))))
    return out


def started(fmu: Fmu, values: dict[str, Any], me: bool = False) -> Instance:
    """An instance past initialization with `values` set in Initialization Mode."""
    i = fmu.instance(fmu_type=0 if me else 1)
    assert i.lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 0, 0.0) == OK
    assert i.lib.fmi2EnterInitializationMode(i.c) == OK
    assert set_values(fmu, i, values) == [OK] * len(values), i.log[-1:]
    assert i.lib.fmi2ExitInitializationMode(i.c) == OK, i.last
    return i


def reals(fmu: Fmu, i: Instance, names: list[str]) -> list[float]:
    st, y = i.get_real([fmu.vr[n] for n in names])
    assert st == OK, i.last
    return y


def open_loop(fmu: Fmu, i: Instance, k0: int, k1: int, names: list[str]) -> np.ndarray:
    """The plant driven by hover-ish voltages that vary with time; the recorded outputs."""
    rec = []
    vp, vy = fmu.vr["Vp"], fmu.vr["Vy"]
    for k in range(k0, k1):
        assert i.set_real([vp, vy], [0.6 + 0.4 * math.sin(3e-3 * k), 3.0 + math.cos(2e-3 * k)]) == OK
        rec.append(reals(fmu, i, names))
        assert i.do_step(k * H, H) == OK, i.last
    return np.array(rec)


# ---- effects off: today's results -------------------------------------------------------------

def test_effects_off_reproduce_todays_runs_bit_for_bit(results: Path) -> None:
    """The reference hashes were taken before any rig effect existed (see _about in the file);
    the runs now go through the sensor outputs and the new code paths' "off" branches."""
    ref = json.loads((DATA / "effects_off_sha256.json").read_text())
    assert len(ref["runs"]) == 8
    for run, cols in ref["runs"].items():
        names, data = read_csv(results / f"{run}.csv")
        for col, digest in cols.items():
            assert col in names, (run, col)
            got = hashlib.sha256(np.ascontiguousarray(data[:, names.index(col)], dtype="<f8").tobytes()).hexdigest()
            assert got == digest, f"{run}: column {col} differs from the run before the rig effects"


def test_sensor_outputs_are_the_states_when_off(plant: Fmu) -> None:
    i = started(plant, {"d_amp_theta": 0.75})
    y = open_loop(plant, i, 0, 300, ["theta", "psi", "dtheta", "dpsi", "theta_meas", "psi_meas", "dtheta_meas", "dpsi_meas"])
    assert np.array_equal(y[:, :4], y[:, 4:])
    i.free()


# ---- each effect ------------------------------------------------------------------------------

def test_amplifier_limits_are_per_axis(plant: Fmu) -> None:
    i = started(plant, {"Vp_max": 24.0, "Vy_max": 15.0})
    assert i.set_real([plant.vr["Vp"], plant.vr["Vy"]], [30.0, -20.0]) == OK
    assert reals(plant, i, ["Vp_applied", "Vy_applied", "Vp_thrust", "Vy_thrust"]) == [24.0, -15.0, 24.0, -15.0]
    i.free()


def test_motor_lag_is_the_first_order_step_response(plant: Fmu) -> None:
    tau = 0.02
    i = started(plant, {"tau_p": tau, "tau_y": 2 * tau})
    assert i.set_real([plant.vr["Vp"], plant.vr["Vy"]], [1.0, 2.0]) == OK
    for k in range(50):
        w = reals(plant, i, ["Vp_lag", "Vy_lag", "Vp_thrust"])
        t = k * H
        assert w[0] == pytest.approx(1.0 - math.exp(-t / tau), abs=1e-12)
        assert w[1] == pytest.approx(2.0 * (1.0 - math.exp(-t / (2 * tau))), abs=1e-12)
        assert w[2] == w[0]
        assert i.do_step(t, H) == OK
    i.free()


def test_dead_band_gives_no_torque_below_it(plant: Fmu) -> None:
    i = started(plant, {"dead_band_p": 0.5, "dead_band_y": 0.5})
    assert i.set_real([plant.vr["Vp"], plant.vr["Vy"]], [0.4, -2.0]) == OK
    assert reals(plant, i, ["Vp_thrust", "Vy_thrust"]) == pytest.approx([0.0, -1.5], abs=1e-15)
    i.free()


def test_encoder_reads_whole_counts_from_the_start_angle(plant: Fmu) -> None:
    i = started(plant, {"counts_theta": 4096, "counts_psi": 8192, "theta0": 0.1})
    y = open_loop(plant, i, 0, 400, ["theta", "psi", "theta_meas", "psi_meas"])
    for k, counts, origin in [(0, 4096, 0.1), (1, 8192, 0.0)]:
        q = 2 * math.pi / counts
        n = (y[:, 2 + k] - origin) / q
        assert np.allclose(n, np.round(n), atol=1e-6)
        err = y[:, k] - y[:, 2 + k]
        assert np.all(err >= -1e-12) and np.all(err < q + 1e-12)
        assert np.ptp(n) >= 3  # it moved over several counts
    i.free()


def test_pitch_stop_holds_a_plant_left_alone(plant: Fmu) -> None:
    free = started(plant, {})
    stopped = started(plant, {"pitch_stop": True, "theta_min": -0.5585, "restitution": 0.3})
    for k in range(3000):
        for i in (free, stopped):
            assert i.do_step(k * H, H) == OK
    assert reals(plant, free, ["theta"])[0] < -1.0
    theta, dtheta = reals(plant, stopped, ["theta", "dtheta"])
    assert theta == pytest.approx(-0.5585, abs=1e-3) and abs(dtheta) < 0.05
    hits = (C.c_int * 1)()
    assert stopped.lib.fmi2GetInteger(stopped.c, (C.c_uint * 1)(plant.vr["stop_hits"]), 1, hits) == OK and hits[0] > 0
    free.free()
    stopped.free()


def test_pitch_stop_bounces_with_the_restitution(plant: Fmu) -> None:
    i = started(plant, {"pitch_stop": True, "theta_min": -0.2, "restitution": 0.5, "dtheta0": -3.0})
    before = None
    for k in range(200):
        theta, dtheta = reals(plant, i, ["theta", "dtheta"])
        if theta == -0.2 and dtheta > 0:
            assert before is not None and dtheta == pytest.approx(-0.5 * before, rel=0.05)
            break
        before = dtheta
        assert i.do_step(k * H, H) == OK
    else:
        pytest.fail("the beam never reached the stop")
    i.free()


# ---- noise: seeds, independence, FMU state ----------------------------------------------------

NOISY = {"noise_theta": 1e-3, "noise_psi": 2e-3, "noise_dtheta": 0.05, "noise_dpsi": 0.1}
CHANNELS = ["theta", "psi", "dtheta", "dpsi"]
MEAS = [f"{c}_meas" for c in CHANNELS]


def noise_of(plant: Fmu, seed: int, steps: int = 2000) -> np.ndarray:
    i = started(plant, {**NOISY, "seed": seed})
    y = open_loop(plant, i, 0, steps, CHANNELS + MEAS)
    i.free()
    return y[:, 4:] - y[:, :4]


def test_same_seed_same_noise_bit_for_bit_and_seeds_are_independent(plant: Fmu) -> None:
    a, a2, b = noise_of(plant, 7), noise_of(plant, 7), noise_of(plant, 8)
    assert np.array_equal(a, a2)
    assert not np.array_equal(a, b)
    std = np.array([NOISY[f"noise_{c}"] for c in CHANNELS])
    assert np.allclose(a.std(axis=0) / std, 1.0, atol=0.06)
    # Neither across seeds nor across channels nor in time: |r| below 4 / sqrt(n).
    n = len(a)
    for k in range(4):
        assert abs(np.corrcoef(a[:, k], b[:, k])[0, 1]) < 4 / math.sqrt(n)
        assert abs(np.corrcoef(a[1:, k], a[:-1, k])[0, 1]) < 4 / math.sqrt(n)
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < 4 / math.sqrt(n)


def test_restored_noisy_run_continues_with_the_same_numbers(plant: Fmu) -> None:
    i = started(plant, {**NOISY, "seed": 11, "counts_theta": 4096})
    open_loop(plant, i, 0, 500, MEAS)
    st, s = i.get_state()
    st2, blob = i.serialize(s)
    assert st == OK and st2 == OK
    rest = open_loop(plant, i, 500, 1000, MEAS)
    # In place...
    assert i.lib.fmi2SetFMUstate(i.c, s) == OK
    assert np.array_equal(open_loop(plant, i, 500, 1000, MEAS), rest)
    # ...and in a fresh instance from the serialized bytes.
    j = plant.instance()
    st, s2 = j.deserialize(blob)
    assert st == OK and plant.lib.fmi2SetFMUstate(j.c, s2) == OK
    assert np.array_equal(open_loop(plant, j, 500, 1000, MEAS), rest)
    i.free()
    j.free()


# ---- the sampled controller ---------------------------------------------------------------------

def controller_run(ctrl: Fmu, i: Instance, k0: int, k1: int) -> np.ndarray:
    """The controller fed a moving measurement: Vp, Vy, dtheta_est, dpsi_est per point."""
    ins = [ctrl.vr[n] for n in CHANNELS]
    rec = []
    for k in range(k0, k1):
        t = k * H
        x = [0.3 * math.sin(2 * t), 0.5 * math.sin(t), 0.6 * math.cos(2 * t), 0.5 * math.cos(t)]
        assert i.set_real(ins, x) == OK
        rec.append(reals(ctrl, i, ["Vp", "Vy", "dtheta_est", "dpsi_est"]))
        assert i.do_step(t, H) == OK, i.last
    return np.array(rec)


SAMPLED = {"sample_period": 2e-3, "output_delay": 3, "velocity_source": 2}


def test_sampled_controller_holds_delays_and_estimates(ctrl: Fmu) -> None:
    ideal = controller_run(ctrl, started(ctrl, {}), 0, 400)
    held = controller_run(ctrl, started(ctrl, {"sample_period": 2e-3}), 0, 400)
    late = controller_run(ctrl, started(ctrl, {"output_delay": 3}), 0, 400)
    est = controller_run(ctrl, started(ctrl, {"velocity_source": 2}), 0, 1000)
    # Held between samples: every odd point repeats the even one before it.
    assert np.array_equal(held[1::2, :2], held[0::2, :2][: len(held[1::2])])
    assert not np.array_equal(held[:, :2], ideal[:, :2])
    # Three whole steps late, 0 V before the first output arrives (the adaptation makes later
    # outputs differ a little from the undelayed run's: it adapts on what it computed).
    assert np.array_equal(late[:3, :2], np.zeros((3, 2)))
    assert np.allclose(late[3:50, :2], ideal[:47, :2], rtol=1e-3, atol=1e-3)
    # The filtered derivative of the angle follows the true rate after its transient, late by the
    # filter's group delay at low frequency, 2 zeta / wc (13.5 ms at 20 Hz, damping 0.85).
    t = np.arange(1000) * H
    true = np.c_[0.6 * np.cos(2 * t), 0.5 * np.cos(t)]
    lag = 2 * 0.85 / (2 * math.pi * 20)
    assert np.allclose(est[500:, 2:], np.c_[0.6 * np.cos(2 * (t - lag)), 0.5 * np.cos(t - lag)][500:], atol=2e-3)
    assert not np.allclose(est[500:, 2:], true[500:], atol=2e-3)
    assert np.array_equal(ideal[:, 2:], true[:400])


def test_sampled_controller_restores_mid_hold(ctrl: Fmu) -> None:
    i = started(ctrl, SAMPLED)
    controller_run(ctrl, i, 0, 501)  # ends between two samples, with outputs in the delay line
    st, s = i.get_state()
    st2, blob = i.serialize(s)
    assert st == OK and st2 == OK
    rest = controller_run(ctrl, i, 501, 900)
    j = ctrl.instance()
    st, s2 = j.deserialize(blob)
    assert st == OK and ctrl.lib.fmi2SetFMUstate(j.c, s2) == OK
    assert np.array_equal(controller_run(ctrl, j, 501, 900), rest)
    i.free()
    j.free()


# ---- refusals -----------------------------------------------------------------------------------

@pytest.mark.parametrize("which,name,value", [
    *[("plant", n, v) for n, v in [("tau_p", -0.1), ("tau_y", 11.0), ("dead_band_p", -1.0), ("Vy_max", -1.0),
                                    ("counts_theta", -1), ("noise_psi", -1e-3), ("noise_dtheta", math.inf), ("seed", -5),
                                    ("restitution", 1.5), ("theta_min", -5.0)]],
    *[("ctrl", n, v) for n, v in [("sample_period", -1e-3), ("output_delay", -1), ("output_delay", 1001),
                                   ("velocity_cutoff", 0.0), ("velocity_damping", -1.0), ("velocity_source", 4),
                                   ("Vy_max", 0.0)]],
])
def test_out_of_range_parameters_are_refused_by_name(plant: Fmu, ctrl: Fmu, which: str, name: str, value: float) -> None:
    fmu = plant if which == "plant" else ctrl
    i = fmu.instance()
    assert i.lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 0, 0.0) == OK
    assert i.lib.fmi2EnterInitializationMode(i.c) == OK
    assert set_values(fmu, i, {name: value}) == [ERROR]
    assert name in i.last, i.last
    i.free()


def test_inconsistent_rig_settings_are_refused_at_initialization(plant: Fmu) -> None:
    for values, words in [({"pitch_stop": True, "theta_min": 0.5, "theta_max": 0.4}, "theta_min < theta_max"),
                          ({"tau_p": 1e-9}, "tau_p = 0.000000001 s must be 0 (no lag) or in [0.000001, 10]"),
                          ({"pitch_stop": True, "theta0": -0.7}, "theta0 = -0.7")]:
        i = plant.instance()
        assert i.lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 0, 0.0) == OK
        assert i.lib.fmi2EnterInitializationMode(i.c) == OK
        assert set_values(plant, i, values) == [OK] * len(values)
        assert i.lib.fmi2ExitInitializationMode(i.c) == ERROR
        assert words in i.last, i.last
        i.free()


@pytest.mark.parametrize("which,values,words", [
    ("plant", {"noise_theta": 1e-3}, "measurement noise"),
    ("plant", {"pitch_stop": True}, "pitch_stop"),
    ("ctrl", {"output_delay": 1}, "output_delay"),
    ("ctrl", {"velocity_source": 3}, "needs sample_period > 0"),
])
def test_model_exchange_refuses_sampled_effects_with_the_reason(plant: Fmu, ctrl: Fmu, which: str,
                                                                values: dict[str, Any], words: str) -> None:
    fmu = plant if which == "plant" else ctrl
    i = fmu.instance(fmu_type=0)
    assert i.lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 0, 0.0) == OK
    assert i.lib.fmi2EnterInitializationMode(i.c) == OK
    assert set_values(fmu, i, values) == [OK] * len(values)
    assert i.lib.fmi2ExitInitializationMode(i.c) == ERROR
    assert words in i.last and "Co-Simulation" in i.last, i.last
    i.free()


def test_sampled_controller_has_no_partial_derivatives_and_says_why(ctrl: Fmu) -> None:
    i = started(ctrl, {"output_delay": 1})
    out = (C.c_double * 1)()
    st = i.lib.fmi2GetDirectionalDerivative(i.c, (C.c_uint * 1)(ctrl.vr["Vp"]), 1, (C.c_uint * 1)(ctrl.vr["theta"]), 1,
                                            (C.c_double * 1)(1.0), out)
    assert st == ERROR and "sampled controller" in i.last
    i.free()


# ---- Model Exchange with the lag states ----------------------------------------------------------

def test_model_exchange_lag_states_and_their_derivatives(plant: Fmu) -> None:
    tau = (0.02, 0.05)
    i = started(plant, {"tau_p": tau[0], "tau_y": tau[1], "dead_band_p": 0.2}, me=True)
    assert plant.n_states == 6
    assert i.lib.fmi2NewDiscreteStates(i.c, C.create_string_buffer(64)) == OK
    assert i.lib.fmi2EnterContinuousTimeMode(i.c) == OK
    x = [0.1, 0.2, 0.3, -0.4, 1.5, 2.5]
    assert i.lib.fmi2SetContinuousStates(i.c, (C.c_double * 6)(*x), 6) == OK
    assert i.set_real([plant.vr["Vp"], plant.vr["Vy"]], [3.0, 30.0]) == OK
    dx = (C.c_double * 6)()
    assert i.lib.fmi2GetDerivatives(i.c, dx, 6) == OK
    assert dx[4] == pytest.approx((3.0 - 1.5) / tau[0]) and dx[5] == pytest.approx((24.0 - 2.5) / tau[1])
    assert reals(plant, i, ["Vp_thrust", "Vy_thrust"]) == pytest.approx([1.3, 2.5])
    i.free()


def test_model_exchange_partials_with_lag_and_dead_band_match_central_differences(plant: Fmu) -> None:
    from test_model_exchange import jacobian_fd, knowns_and_unknowns

    # Pitch lagged (its torque from the lag state), yaw not (from the input, through the dead band).
    i = started(plant, {"tau_p": 0.03, "dead_band_p": 0.4, "dead_band_y": 0.7}, me=True)
    assert i.lib.fmi2NewDiscreteStates(i.c, C.create_string_buffer(64)) == OK
    assert i.lib.fmi2EnterContinuousTimeMode(i.c) == OK
    x = [0.4, 0.3, -0.7, 1.3, 2.5, 0.0]
    assert i.lib.fmi2SetContinuousStates(i.c, (C.c_double * 6)(*x), 6) == OK
    assert i.set_real([plant.vr[n] for n in ("Vp", "Vy", "d_theta", "d_psi")], [2.0, 3.5, 0.1, -0.2]) == OK
    knowns, unknowns = knowns_and_unknowns(plant)
    exact, fd = jacobian_fd(plant, i, knowns, unknowns)
    scale = 1.0 + np.abs(fd)
    assert np.all(np.abs(exact - fd) <= 1e-5 * scale)
    col, row = knowns.index, unknowns.index
    # The lagged pitch torque depends on the lag state, not on Vp; the lag state on Vp.
    assert exact[row("ddtheta"), col("Vp")] == 0.0 and exact[row("ddtheta"), col("Vp_lag")] != 0.0
    assert exact[row("der_Vp_lag"), col("Vp")] == pytest.approx(1 / 0.03)
    assert exact[row("der_Vp_lag"), col("Vp_lag")] == pytest.approx(-1 / 0.03)
    assert exact[row("ddtheta"), col("Vy")] != 0.0 and exact[row("der_Vy_lag")].tolist() == [0.0] * len(knowns)
    i.free()


# ---- the sampled controller in Model Exchange ------------------------------------------------

def test_model_exchange_samples_at_time_events_and_holds_in_between(ctrl: Fmu) -> None:
    i = started(ctrl, {"sample_period": 2e-3, "velocity_source": 3}, me=True)
    info = C.create_string_buffer(64)
    ins = [ctrl.vr[n] for n in CHANNELS]
    assert i.set_real(ins, [0.01, 0.02, 0.0, 0.0]) == OK
    assert i.lib.fmi2NewDiscreteStates(i.c, info) == OK
    # fmi2EventInfo: newDiscreteStatesNeeded, terminateSimulation, nominalsOfContinuousStatesChanged,
    # valuesOfContinuousStatesChanged, nextEventTimeDefined, nextEventTime (after padding).
    defined, next_time = C.c_int.from_buffer(info, 16).value, C.c_double.from_buffer(info, 24).value
    assert defined and next_time == pytest.approx(2e-3)
    first = reals(ctrl, i, ["Vp", "Vy"])
    assert i.lib.fmi2EnterContinuousTimeMode(i.c) == OK
    # Between samples, new inputs change nothing the controller outputs.
    assert i.lib.fmi2SetTime(i.c, 1.5e-3) == OK
    assert i.set_real(ins, [0.05, 0.04, 0.3, 0.2]) == OK
    assert reals(ctrl, i, ["Vp", "Vy"]) == first
    # At the time event it samples them (the rates by backward difference of the angles).
    assert i.lib.fmi2SetTime(i.c, 2e-3) == OK
    assert i.lib.fmi2EnterEventMode(i.c) == OK
    assert i.lib.fmi2NewDiscreteStates(i.c, info) == OK
    assert C.c_double.from_buffer(info, 24).value == pytest.approx(4e-3)
    assert reals(ctrl, i, ["Vp", "Vy"]) != first
    assert reals(ctrl, i, ["dtheta_est", "dpsi_est"]) == pytest.approx([(0.05 - 0.01) / 2e-3, (0.04 - 0.02) / 2e-3])
    i.free()


def test_sampled_controller_is_the_same_through_model_exchange_and_cosimulation(fmu_dir: Path) -> None:
    """Both hold the voltage over the same 2-ms intervals, so the loops agree to the solvers'
    accuracy (RK4 at 1 ms against LSODA at rtol 1e-8), under the parameter variation of S3."""
    from dataclasses import replace

    from heli2dof.spec.config import load, runs
    from heli2dof.masters.cosim import simulate
    from heli2dof.masters.memaster import simulate_me

    from heli2dof.spec.config import DEFAULT_SCENARIOS

    data = load([DEFAULT_SCENARIOS])
    base = runs(data, ["S3"], ["srasmc"], False)[0]
    spec = replace(base, stop_time=3.0, controller={**base.controller, "sample_period": 2e-3})
    cs, me = simulate(spec, fmu_dir), simulate_me(spec, fmu_dir)
    for name, tol in (("theta", 1e-6), ("psi", 1e-6), ("Vp", 1e-3), ("Vy", 1e-3)):
        assert np.max(np.abs(cs.columns[name] - me.columns[name])) < tol, name
    # Not trivially: the sampled loop differs from the continuous-time one by much more.
    cont = simulate_me(replace(base, stop_time=3.0), fmu_dir)
    assert np.max(np.abs(cont.columns["Vp"] - me.columns["Vp"])) > 100 * np.max(np.abs(cs.columns["Vp"] - me.columns["Vp"]))


def test_the_shipped_pitch_stop_holds_a_move_past_it_in_closed_loop(tmp_path: Path, fmu_dir: Path, results: Path) -> None:
    """`rig_pitch_stop` is never reached in S1..S4 (its runs are the paper's, and the report says
    so). Asked for 0.7 rad, past the stop at 0.5585 rad, the same variant holds the beam on the
    stop, where without it the beam goes to 0.7 rad: this fails if the stops stop acting."""
    import subprocess
    import sys

    out = tmp_path / "past"
    r = subprocess.run([sys.executable, "-m", "heli2dof.scenarios", "--out", str(out), "--fmu-dir", str(fmu_dir),
                        "--no-progress", "--scenarios", "S1", "--laws", "srasmc", "--variants", "rig_pitch_stop",
                        "--set", "controller.theta_target=0.7", "--csv", "full", "--no-thresholds"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    def theta(name: str) -> np.ndarray:
        header, rows = read_csv(out / f"{name}.csv")
        return rows[:, header.index("theta")]

    free, stopped = theta("S1_srasmc"), theta("S1_rig_pitch_stop_srasmc")
    assert free.max() > 0.69
    assert stopped.max() == pytest.approx(0.5585, abs=1e-12)
    # It rests on the stop for most of the run, rather than touching it once.
    assert np.mean(stopped >= 0.5585 - 1e-9) > 0.5
    assert "rig_pitch_stop changes no run" not in (out / "report.md").read_text()
    # In the default job the report says the stop is never reached, instead of crediting it.
    assert "rig_pitch_stop changes no run here" in (results / "report.md").read_text()
