"""The Model Exchange closed loop: both FMUs' states as one ODE system, integrated by SciPy's
variable-step `solve_ivp`, with the FMUs' time and state events.

This is the continuous-time closed loop the paper's Simulink model is: at every right-hand-side
evaluation the plant's states give its outputs, those are the controller's inputs, and the
controller's voltages (a direct function of its inputs, states and time) are the plant's inputs.
Nothing is held over a step. Between events the integration runs in Continuous-Time Mode; at a
time event (the FMUs' `nextEventTime`) or a state event (a sign change of an event indicator,
located by the solver) both FMUs enter Event Mode, update their modes and the loop restarts.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..spec.config import RunSpec
from .cosim import AUXILIARY, CONTROLLER_ID, CONTROLLER_OUT, ESTIMATES, FLAGS, MEASURED, PLANT_ID, SENSORS, RunResult, configure_plant, controller_params, time_grid
from ..fmi.errors import FmuError
from ..fmi.fmi2 import open_instance

DOUBLE_P = ctypes.POINTER(ctypes.c_double)
# A state event inside this distance of the previous one is one event seen twice.
EVENT_RESOLUTION = 1e-12
# More events than this in one run is a solver grinding through a chattering switch.
MAX_EVENTS = 100_000


@dataclass(frozen=True)
class Solver:
    method: str = "LSODA"
    rtol: float = 1e-8


def _buf(n: int) -> tuple[np.ndarray, Any]:
    a = np.zeros(n)
    return a, a.ctypes.data_as(DOUBLE_P)


class Loop:
    """The two ME instances and the coupling, evaluated at (t, y)."""

    def __init__(self, plant: Any, ctrl: Any) -> None:
        self.plant, self.ctrl = plant, ctrl
        self.np = plant.n_states()
        self.nc = ctrl.n_states()
        self.nz = ctrl.n_indicators()
        if plant.n_indicators():
            raise FmuError(f"{PLANT_ID}: the master expects a plant without event indicators")
        self.y_vr = plant.vrs(MEASURED)
        self.m_vr = plant.vrs(SENSORS)
        self.u_vr = plant.vrs(["Vp", "Vy"])
        self.c_in_vr = ctrl.vrs(MEASURED)
        self.c_out_vr = ctrl.vrs(["Vp", "Vy"])
        self.xp, self.xp_p = _buf(self.np)
        self.xc, self.xc_p = _buf(self.nc)
        self.dp, self.dp_p = _buf(self.np)
        self.dc, self.dc_p = _buf(self.nc)
        self.z, self.z_p = _buf(max(self.nz, 1))
        self._at: tuple[float, bytes] | None = None
        # The coupling's FMI calls, prepared once (the instances are instantiated before the loop).
        self._get_m, self._set_c = plant.reader("Real", self.m_vr), ctrl.real_writer(self.c_in_vr)
        self._get_u, self._set_u = ctrl.reader("Real", self.c_out_vr), plant.real_writer(self.u_vr)
        self.evaluations = 0

    def states(self) -> np.ndarray:
        self.plant.get_states(self.xp_p, self.np)
        self.ctrl.get_states(self.xc_p, self.nc)
        return np.concatenate([self.xp, self.xc])

    def nominals(self) -> np.ndarray:
        self.plant.get_nominals(self.xp_p, self.np)
        self.ctrl.get_nominals(self.xc_p, self.nc)
        return np.concatenate([self.xp, self.xc])

    def couple(self) -> None:
        """Plant sensor outputs to controller inputs, controller voltages to plant inputs."""
        self._set_c(self._get_m())
        self._set_u(self._get_u())

    def load(self, t: float, y: np.ndarray) -> None:
        """Put (t, y) into both FMUs and couple them (skipped if they already hold it)."""
        key = (t, y.tobytes())
        if self._at == key:
            return
        for s in (self.plant, self.ctrl):
            s.set_time(t)
        self.xp[:] = y[: self.np]
        self.xc[:] = y[self.np :]
        self.plant.set_states(self.xp_p, self.np)
        self.ctrl.set_states(self.xc_p, self.nc)
        self.couple()
        self._at = key

    def invalidate(self) -> None:
        self._at = None

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        self.load(t, y)
        self.evaluations += 1
        self.plant.get_derivatives(self.dp_p, self.np)
        self.ctrl.get_derivatives(self.dc_p, self.nc)
        return np.concatenate([self.dp, self.dc])

    def indicators(self, t: float, y: np.ndarray) -> np.ndarray:
        self.load(t, y)
        self.ctrl.get_indicators(self.z_p, self.nz)
        return self.z[: self.nz].copy()

    def event_iteration(self) -> float | None:
        """Both FMUs in Event Mode: update until neither needs another pass; return the next
        time event."""
        next_time: float | None = None
        for _ in range(100):
            self.couple()
            again = False
            for s in (self.plant, self.ctrl):
                needed, terminate, t_next = s.update_discrete_states()
                if terminate:
                    raise FmuError(f"{s.model_identifier}: requested termination at t = {s.time:g}; log: {s.log[-1] if s.log else ''}")
                again |= needed
                if t_next is not None:
                    next_time = t_next if next_time is None else min(next_time, t_next)
            if not again:
                self.couple()
                self.invalidate()
                return next_time
        raise FmuError(f"the event iteration at t = {self.plant.time:g} did not converge in 100 passes")


def _event_functions(loop: Loop) -> list[Callable[[float, np.ndarray], float]]:
    def make(i: int) -> Callable[[float, np.ndarray], float]:
        def f(t: float, y: np.ndarray) -> float:
            return float(loop.indicators(t, y)[i])

        f.terminal = True  # type: ignore[attr-defined]
        return f

    return [make(i) for i in range(loop.nz)]


def simulate_me(spec: RunSpec, fmu_dir: Path, solver: Solver = Solver(), fmi: int = 2) -> RunResult:
    """The run through the FMUs' Model Exchange interface of FMI `fmi` (2 or 3)."""
    from scipy.integrate import solve_ivp

    grid = time_grid(0.0, spec.stop_time, spec.step)
    with open_instance(fmu_dir, PLANT_ID, "plant", fmi, True) as plant, open_instance(
        fmu_dir, CONTROLLER_ID, "controller", fmi, True
    ) as ctrl:
        for s in (plant, ctrl):
            s.instantiate()
            s.setup(0.0, spec.stop_time)
            s.enter_init()
        configure_plant(plant, spec)
        ctrl.set({**spec.controller, "law": spec.law})
        loop = Loop(plant, ctrl)
        loop.couple()
        plant.exit_init()
        ctrl.exit_init()
        next_time = loop.event_iteration()
        for s in (plant, ctrl):
            s.enter_continuous_time_mode()
        atol = solver.rtol * loop.nominals()
        events = _event_functions(loop)

        rec_names = CONTROLLER_OUT + ESTIMATES + AUXILIARY
        rec_vr = ctrl.vrs(rec_names)
        flag_vr = ctrl.vrs(FLAGS)
        refused_vr = ctrl.vrs(["refused_updates"])
        d_vr = plant.vrs(["d_theta", "d_psi"])
        n = len(grid)
        cols = {name: np.empty(n) for name in MEASURED + rec_names + ["d_theta", "d_psi"]}
        flags = {name: np.empty(n, dtype=bool) for name in FLAGS}
        refused = np.empty(n, dtype=np.int64)

        get_y, get_rec, get_d = plant.reader("Real", loop.y_vr), ctrl.reader("Real", rec_vr), plant.reader("Real", d_vr)
        get_flags, get_refused = ctrl.reader("Boolean", flag_vr), ctrl.reader("Integer", refused_vr)

        def record(k: int, t: float, y: np.ndarray) -> None:
            loop.load(t, y)
            for name, v in zip(MEASURED, get_y()):
                cols[name][k] = v
            for name, v in zip(rec_names, get_rec()):
                cols[name][k] = v
            for name, v in zip(FLAGS, get_flags()):
                flags[name][k] = v
            refused[k] = get_refused()[0]
            for name, v in zip(["d_theta", "d_psi"], get_d()):
                cols[name][k] = v

        t = 0.0
        y = loop.states()
        k = 0
        record(0, t, y)
        k = 1
        n_events = 0
        stop = spec.stop_time
        while t < stop:
            t_end = min(next_time, stop) if next_time is not None and next_time > t else stop
            sol = solve_ivp(
                loop.rhs, (t, t_end), y, method=solver.method, rtol=solver.rtol, atol=atol,
                events=events, dense_output=True,
            )
            if sol.status == -1:
                raise FmuError(f"solve_ivp ({solver.method}) failed at t = {sol.t[-1]:g}: {sol.message}")
            t_hit = float(sol.t[-1])
            # A grid point at an event is recorded after it (the values from then on), as the
            # co-simulation records a communication point after the FMUs took their new inputs.
            at_event = 1e-12 * max(1.0, abs(t_hit))
            while k < n and (grid[k] < t_hit - at_event or t_hit >= stop):
                if grid[k] > t_hit:
                    break
                record(k, float(grid[k]), sol.sol(grid[k]))
                k += 1
            t, y = t_hit, sol.y[:, -1]
            if t >= stop:
                break
            # A time event or a state event: Event Mode for both, then back to continuous time.
            n_events += 1
            if n_events > MAX_EVENTS:
                raise FmuError(f"more than {MAX_EVENTS} events by t = {t:g}: the switching chatters")
            loop.load(t, y)
            for s in (plant, ctrl):
                s.enter_event_mode()
            next_time = loop.event_iteration()
            for s in (plant, ctrl):
                s.enter_continuous_time_mode()
            y = loop.states()
            while k < n and grid[k] <= t + at_event:
                record(k, float(grid[k]), y)
                k += 1
            if sol.status == 1:
                # Step off the located root so that the solver does not find it again at once.
                t = t + EVENT_RESOLUTION * max(1.0, abs(t))
        while k < n:
            record(k, float(grid[k]), y)
            k += 1
        params = controller_params(ctrl)
        log = plant.log + ctrl.log + [f"[memaster] FMI {fmi}, {solver.method} rtol {solver.rtol:g}: {loop.evaluations} right-hand sides, {n_events} events"]

    out: dict[str, np.ndarray] = {"time": grid}
    out.update(cols)
    out.update(flags)
    out["refused_updates"] = refused
    return RunResult(spec=spec, columns=out, controller_params=params, log=log)
