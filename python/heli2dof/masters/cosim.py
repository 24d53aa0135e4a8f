"""The fixed-step co-simulation master coupling the plant and the controller FMUs.

At each communication point t_k: read the plant's sensor outputs (`*_meas`: the true states
unless a rig effect such as an encoder or noise is on), set them as controller inputs, read
the controller output (a direct function of those inputs), set it as plant inputs, record,
then step both FMUs from t_k to t_k+1. The controller therefore acts on the current
measurement without delay, as a sampled controller with zero-order hold does.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..spec.config import RunSpec
from ..fmi.errors import FmuError
from ..fmi.fmi2 import open_instance

PLANT_ID = "Heli2DofPlant"
CONTROLLER_ID = "Heli2DofController"
# The plant's true states, which are also the names of the controller's inputs.
MEASURED = ["theta", "psi", "dtheta", "dpsi"]
# What the plant's sensors report: the feedback.
SENSORS = [f"{n}_meas" for n in MEASURED]
CONTROLLER_OUT = ["Vp", "Vy", "s_theta", "s_psi", "e_theta", "e_psi", "theta_d", "psi_d"]
ESTIMATES = [f"W_hat_{i}_{j}" for j in (1, 2) for i in range(1, 6)] + [f"g_hat_{i}_{j}" for j in (1, 2) for i in (1, 2)]
# The augmented error's auxiliary state: recorded always, written to a CSV only for runs that use it.
AUXILIARY = ["xi_theta", "xi_psi"]
FLAGS = ["adapting", "saturated"]
PLANT_IN = ["Vp", "Vy", "d_theta", "d_psi"]


@dataclass
class RunResult:
    spec: RunSpec
    columns: dict[str, np.ndarray]
    controller_params: dict[str, float]
    log: list[str]


def time_grid(start: float, stop: float, h: float) -> np.ndarray:
    """Communication points start, start+h, ..., stop (the last step shortened if needed)."""
    n = int(np.ceil((stop - start) / h - 1e-9))
    t = start + h * np.arange(n + 1)
    t[-1] = stop
    return t


def configure_plant(plant: Any, spec: RunSpec) -> None:
    plant.set(spec.plant_values({k: plant.start_value(k) for k in spec.plant_scale}))


# ref_duration_used: the move the controller tracks (a feasible reference stretches it).
REFERENCE_PARAMS = ["theta_target", "psi_target", "ref_start", "ref_duration", "Vp_max", "Vy_max", "ref_duration_used"]


def controller_params(ctrl: Any) -> dict[str, float]:
    """The controller's reference settings and limit, as the run used them (for the metrics)."""
    params = {name: float(v) for name, v in zip(REFERENCE_PARAMS, ctrl.get_real(ctrl.vrs(REFERENCE_PARAMS)))}
    params["reference"] = float(ctrl.get_integer(ctrl.vrs(["reference"]))[0])
    return params


# How often (in communication points) the master offers to say how far a run has come.
TICK_EVERY = 4096


def simulate(spec: RunSpec, fmu_dir: Path, fmi: int = 2, tick: Callable[[int, int], None] | None = None) -> RunResult:
    """The run through the FMUs' Co-Simulation interface of FMI `fmi` (2 or 3); `tick(k, n)` is
    called every TICK_EVERY points, for a long run's own progress."""
    t = time_grid(0.0, spec.stop_time, spec.step)
    with open_instance(fmu_dir, PLANT_ID, "plant", fmi) as plant, open_instance(fmu_dir, CONTROLLER_ID, "controller", fmi) as ctrl:
        for s in (plant, ctrl):
            s.instantiate()
            s.setup(0.0, spec.stop_time)
            s.enter_init()
        configure_plant(plant, spec)
        ctrl.set({**spec.controller, "law": spec.law})
        plant.exit_init()
        ctrl.exit_init()

        y_vr = plant.vrs(MEASURED + SENSORS)
        u_in_vr = plant.vrs(["Vp", "Vy"])
        c_in_vr = ctrl.vrs(MEASURED)
        rec_names = CONTROLLER_OUT + ESTIMATES + AUXILIARY
        rec_vr = ctrl.vrs(rec_names)
        flag_vr = ctrl.vrs(FLAGS)
        refused_vr = ctrl.vrs(["refused_updates"])
        d_vr = plant.vrs(["d_theta", "d_psi"])

        n = len(t)
        y = np.empty((n, len(MEASURED) + len(SENSORS)))
        rec = np.empty((n, len(rec_names)))
        flags = np.empty((n, len(FLAGS)), dtype=bool)
        refused = np.empty(n, dtype=np.int64)
        d_in = np.empty((n, 2))
        get_y, get_rec, get_d = plant.reader("Real", y_vr), ctrl.reader("Real", rec_vr), plant.reader("Real", d_vr)
        get_flags, get_refused = ctrl.reader("Boolean", flag_vr), ctrl.reader("Integer", refused_vr)
        set_c, set_u = ctrl.real_writer(c_in_vr), plant.real_writer(u_in_vr)
        for k in range(n):
            yk = get_y()
            ctrl.time = plant.time = float(t[k])
            set_c(yk[len(MEASURED):])
            rk = get_rec()
            set_u(rk[:2])
            y[k] = yk
            rec[k] = rk
            flags[k] = get_flags()
            refused[k] = get_refused()[0]
            d_in[k] = get_d()
            if tick is not None and k % TICK_EVERY == 0:
                tick(k, n)
            if k + 1 < n:
                h = float(t[k + 1] - t[k])
                ctrl.do_step(float(t[k]), h)
                plant.do_step(float(t[k]), h)
        params = controller_params(ctrl)
        log = plant.log + ctrl.log

    cols: dict[str, np.ndarray] = {"time": t}
    cols.update({name: y[:, i] for i, name in enumerate(MEASURED + SENSORS)})
    cols.update({name: rec[:, i] for i, name in enumerate(rec_names)})
    cols.update({name: flags[:, i] for i, name in enumerate(FLAGS)})
    cols["refused_updates"] = refused
    cols["d_theta"] = d_in[:, 0]
    cols["d_psi"] = d_in[:, 1]
    return RunResult(spec=spec, columns=cols, controller_params=params, log=log)


# Columns the fmpy master records with a type other than float.
_BOOL = set(FLAGS)
_INT = {"refused_updates"}


def run_dict(spec: RunSpec) -> dict[str, Any]:
    """A run as the native engine takes it."""
    return {"law": spec.law, "step": spec.step, "stop_time": spec.stop_time, "plant": dict(spec.plant),
            "plant_scale": dict(spec.plant_scale), "controller": dict(spec.controller)}


def simulate_native(spec: RunSpec, engine: Any) -> RunResult:
    """`simulate` through the native runner (`heli2dof_native`, FMI 2.0 CS): the same calls in
    the same order, so the same bits, at a fraction of the time. Its log stays empty (the fmpy
    master's log is only read for the Model Exchange statistics)."""
    try:
        columns, params = engine.simulate(run_dict(spec))
    except RuntimeError as e:
        raise FmuError(f"{spec.name} (native runner): {e}") from None
    cols: dict[str, np.ndarray] = {}
    for name, values in columns:
        a = np.asarray(values, dtype=float)
        cols[name] = a.astype(bool) if name in _BOOL else a.astype(np.int64) if name in _INT else a
    return RunResult(spec=spec, columns=cols, controller_params=dict(params), log=[])


@dataclass
class CoSimulation:
    """How a job runs its Co-Simulation runs: the fmpy master (`simulate`) always for the
    paper's runs, and for the rest (variants, rig studies, refinements) the native runner when
    it is installed and the job is on FMI 2.0, which it matches bit for bit (tested)."""

    fmu_dir: Path
    fmi: int = 2
    engine: Any = None
    tick: Callable[[int, int], None] | None = None  # the fmpy master's progress within a run

    @classmethod
    def for_job(cls, fmu_dir: Path, fmi: int, native: bool = True) -> "CoSimulation":
        import importlib.util

        engine = None
        if native and fmi == 2 and importlib.util.find_spec("heli2dof_native") is not None:
            import heli2dof_native

            engine = heli2dof_native.Engine(str(fmu_dir / f"{PLANT_ID}.fmu"), str(fmu_dir / f"{CONTROLLER_ID}.fmu"))
        return cls(fmu_dir, fmi, engine)

    def paper(self, spec: RunSpec) -> RunResult:
        return simulate(spec, self.fmu_dir, self.fmi, self.tick)

    def run(self, spec: RunSpec) -> RunResult:
        return simulate_native(spec, self.engine) if self.engine is not None else self.paper(spec)

    @property
    def runner(self) -> str:
        return "the native runner" if self.engine is not None else "fmpy"
