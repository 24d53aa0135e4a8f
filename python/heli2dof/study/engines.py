"""The two engines a worker runs a chunk with, behind one call: `run_chunk(runs)` returns one
`(status, message, metrics)` per run, the metrics in the order of `METRIC_COLUMNS`.

- `native`: the `heli2dof_native` extension (PyO3, the `cosim` crate): the whole chunk runs
  through the FMUs in Rust, the metrics computed as each run goes.
- `fmpy`: the pattern of fmpy's parameter-variation example (one instance per FMU, reset
  between runs), the coupling of `cosim.simulate` and the metrics below in numpy. It is the
  independent check of the native engine, and the fallback where the extension is not built.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..masters.cosim import CONTROLLER_ID, MEASURED, PLANT_ID, SENSORS, time_grid
from ..scenarios.metrics import BOUND_ANGLE, hf_rms, settling_time

ENGINES = ("native", "fmpy")
METRIC_COLUMNS = (
    "max_error_pct", "max_error_theta_pct", "max_error_psi_pct",
    "rms_error_pct", "rms_error_theta_pct", "rms_error_psi_pct",
    "settling_time_s", "settling_time_theta_s", "settling_time_psi_s",
    "total_variation_V", "total_variation_Vp_V", "total_variation_Vy_V",
    "peak_voltage_V", "peak_Vp_V", "peak_Vy_V",
    "hf_rms_V", "hf_rms_Vp_V", "hf_rms_Vy_V",
    "saturated_fraction", "refused_updates", "bounded",
)
Row = tuple[str, str, list[float]]
MINIMUM_JERK, STEP = 1, 2


class Engine(Protocol):
    def run_chunk(self, runs: list[dict[str, Any]], hf: bool = False) -> list[Row]: ...


def native_engine(plant: Path, controller: Path) -> Engine:
    import heli2dof_native

    if tuple(heli2dof_native.METRICS) != METRIC_COLUMNS:
        raise RuntimeError("heli2dof_native is out of date with the heli2dof package (its METRICS differ); "
                           "rebuild it with `cargo xtask setup`")
    return heli2dof_native.Engine(str(plant), str(controller))  # type: ignore[no-any-return]


def _worst(a: float, b: float) -> float:
    return float("nan") if np.isnan(a) or np.isnan(b) else max(a, b)


def metrics(t: np.ndarray, x: np.ndarray, xd: np.ndarray, u: np.ndarray, saturated: np.ndarray,
            refused: int, ref: dict[str, float], hf: bool = False) -> list[float]:
    """The study's metrics of a bounded run, as the report's `metrics.run_metrics` defines them;
    `x`, `xd`, `u` are (points, 2): theta/psi, their references, Vp/Vy. The RMS above 10 Hz
    only with `hf` (NaN otherwise), as the native engine."""
    kind, t0, dur = int(ref["reference"]), ref["ref_start"], ref["ref_duration"]
    after_t = t0 + max(dur, 1.0) if kind == STEP else t0 + dur if kind == MINIMUM_JERK else t0
    after = t >= after_t
    per: list[list[float]] = []
    for i, target in enumerate((ref["theta_target"], ref["psi_target"])):
        amp = abs(target) if target != 0 else 1.0
        e = x[:, i] - xd[:, i]
        mx = float(np.max(np.abs(e[after])) / amp * 100) if after.any() else float("nan")
        rms = float(np.sqrt(np.mean(e[after] ** 2)) / amp * 100) if after.any() else float("nan")
        if kind in (MINIMUM_JERK, STEP) and target != 0:
            s = settling_time(t, x[:, i], target, 0.02, t0)
            st = float("nan") if s is None else s
        else:
            st = float("nan")
        h = hf_rms(t, u[:, i]) if hf else None
        per.append([mx, rms, st, float(np.sum(np.abs(np.diff(u[:, i])))), float(np.max(np.abs(u[:, i]))),
                    float("nan") if h is None else h])
    a, b = per
    return [_worst(a[0], b[0]), a[0], b[0], _worst(a[1], b[1]), a[1], b[1], _worst(a[2], b[2]), a[2], b[2],
            a[3] + b[3], a[3], b[3], max(a[4], b[4]), a[4], b[4], _worst(a[5], b[5]), a[5], b[5],
            float(np.mean(saturated)), float(refused), 1.0]


class FmpyEngine:
    """fmpy's parameter-variation pattern: each FMU extracted and instantiated once, reset per run."""

    def __init__(self, plant: Path, controller: Path) -> None:
        self.paths = (plant, controller)
        self._open()

    def _open(self) -> None:
        from ..fmi.fmi2 import Slave

        self.plant = Slave(self.paths[0], "plant")
        self.ctrl = Slave(self.paths[1], "controller")
        for s in (self.plant, self.ctrl):
            s.instantiate()
        self.fresh = True

    def close(self) -> None:
        self.plant.close()
        self.ctrl.close()

    def _restart(self) -> None:
        """After a failed run the instances may be in the Error state, where reset is not
        allowed: free them and start again."""
        self.close()
        self._open()

    def run_chunk(self, runs: list[dict[str, Any]], hf: bool = False) -> list[Row]:
        from ..fmi.errors import FmuError

        out: list[Row] = []
        for run in runs:
            try:
                out.append(self._run(run, hf))
            except FmuError as e:
                out.append(("error", str(e), [float("nan")] * len(METRIC_COLUMNS)))
                self._restart()
        return out

    def _run(self, run: dict[str, Any], hf: bool) -> Row:
        plant, ctrl = self.plant, self.ctrl
        if not self.fresh:
            plant.call("fmi2Reset", plant.raw.reset)
            ctrl.call("fmi2Reset", ctrl.raw.reset)
        self.fresh = False
        plant.time = ctrl.time = 0.0
        for s in (plant, ctrl):
            s.setup(0.0, run["stop_time"])
            s.enter_init()
        values = {k: plant.start_value(k) * f for k, f in run["plant_scale"].items()}
        values.update(run["plant"])
        plant.set(values)
        ctrl.set({**run["controller"], "law": run["law"]})
        plant.exit_init()
        ctrl.exit_init()
        # The move the controller tracks: a feasible reference stretches ref_duration.
        names = ["ref_start", "ref_duration_used", "theta_target", "psi_target"]
        ref = dict(zip(["ref_start", "ref_duration", "theta_target", "psi_target"], ctrl.get_real(ctrl.vrs(names))))
        ref["reference"] = float(ctrl.get_integer(ctrl.vrs(["reference"]))[0])

        t = time_grid(0.0, run["stop_time"], run["step"])
        y_vr = plant.vrs(MEASURED + SENSORS)
        u_vr = plant.vrs(["Vp", "Vy"])
        c_in = ctrl.vrs(MEASURED)
        c_out = ctrl.vrs(["Vp", "Vy", "theta_d", "psi_d"])
        sat_vr = ctrl.vrs(["saturated"])
        n = len(t)
        x = np.empty((n, 2))
        rec = np.empty((n, 4))
        sat = np.empty(n, dtype=bool)
        for k in range(n):
            tk = float(t[k])
            plant.time = ctrl.time = tk
            y = plant.get_real(y_vr)
            if not all(np.isfinite(y)) or abs(y[0]) >= BOUND_ANGLE or abs(y[1]) >= BOUND_ANGLE:
                msg = f"left |angle| < {BOUND_ANGLE} rad at t = {tk!r} s (theta = {y[0]!r}, psi = {y[1]!r})"
                return "diverged", msg, [float("nan")] * (len(METRIC_COLUMNS) - 1) + [0.0]
            ctrl.set_real(c_in, y[4:])
            r = ctrl.get_real(c_out)
            plant.set_real(u_vr, r[:2])
            sat[k] = ctrl.get_boolean(sat_vr)[0]
            x[k] = y[:2]
            rec[k] = r
            if k + 1 < n:
                h = float(t[k + 1]) - tk
                ctrl.do_step(tk, h)
                plant.do_step(tk, h)
        refused = int(ctrl.get_integer(ctrl.vrs(["refused_updates"]))[0])
        return "ok", "", metrics(t, x, rec[:, 2:], rec[:, :2], sat, refused, ref, hf)


def open_engine(kind: str, fmu_dir: Path) -> Engine:
    plant, ctrl = fmu_dir / f"{PLANT_ID}.fmu", fmu_dir / f"{CONTROLLER_ID}.fmu"
    if kind == "native":
        return native_engine(plant, ctrl)
    return FmpyEngine(plant, ctrl)
