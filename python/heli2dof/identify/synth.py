"""Synthetic laboratory records with known parameters: what the shipped example and the tests
identify. Each experiment is a closed-loop run of our two FMUs (the native engine) on a plant
with the `truth` values, the laboratory rig's encoders and noise on, the controller sampling at
500 Hz (its model set to the truth, as a lab's controller would be set to its best guess), and
is recorded as a lab records it: at the controller's samples, the commanded voltages (which the
plant holds until the next sample) and the encoders' angles."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .record import write

# The Quanser 2-DOF helicopter's published figures (docs/identify.md): thrust gains 10x the
# paper's, the centre of mass 26x further out; with a motor lag and a dead band on both axes.
QUANSER = {"m": 1.3872, "l": 0.186, "Jp": 0.0384, "Dp": 0.800, "Jy": 0.0432, "Dy": 0.318, "Kpp": 0.204,
           "Kpy": 0.0068, "Kyp": 0.0219, "Kyy": 0.072, "tau_p": 0.03, "tau_y": 0.05, "dead_band_p": 0.3,
           "dead_band_y": 0.6}
RIG = {"Vp_max": 24.0, "Vy_max": 15.0, "counts_theta": 4096, "counts_psi": 8192, "noise_theta": 4.4e-4,
       "noise_psi": 2.2e-4}
SAMPLE_PERIOD = 2e-3
STEP = 1e-3
EQ1 = ("m", "g", "l", "Jp", "Dp", "Jy", "Dy", "Kpp", "Kpy", "Kyp", "Kyy")


@dataclass(frozen=True)
class Experiment:
    name: str
    controller: dict[str, Any]  # the reference the lab's controller tracks
    stop_time: float
    seed: int


# What a lab would run: the paper's move, a pitch-and-yaw sine about the level beam at two
# frequencies, a step; the last one validates.
EXPERIMENTS = (
    Experiment("move", {"reference": "minimum_jerk", "theta_target": 0.3, "psi_target": 0.5}, 8.0, 1),
    Experiment("sine_slow", {"reference": "sine", "sine_amp_theta": 0.25, "sine_amp_psi": 0.8, "sine_omega": 1.5}, 8.0, 2),
    Experiment("sine_fast", {"reference": "sine", "sine_amp_theta": 0.15, "sine_amp_psi": 0.4, "sine_omega": 4.0}, 8.0, 3),
    Experiment("step", {"reference": "step", "theta_target": -0.2, "psi_target": -0.6}, 8.0, 4),
)


def run(engine: Any, truth: dict[str, float], ex: Experiment, law: str = "smc", rig: dict[str, Any] = RIG,
        states: bool = False) -> dict[str, np.ndarray]:
    """One experiment through the FMUs: the record's columns at the controller's samples (with
    `states`, the plant's true states too)."""
    plant = {**rig, **truth, "seed": ex.seed}
    nominal = {f"{k}_nom": v for k, v in truth.items() if k in EQ1}
    controller = {"Vp_max": plant["Vp_max"], "Vy_max": plant["Vy_max"], "sample_period": SAMPLE_PERIOD,
                  "velocity_source": "filtered", "velocity_cutoff": 20.0, "velocity_damping": 0.85,
                  **nominal, **ex.controller}
    cols, _ = engine.simulate({"law": law, "step": STEP, "stop_time": ex.stop_time, "plant": plant,
                               "controller": controller})
    c = dict(cols)
    every = int(round(SAMPLE_PERIOD / STEP))
    pick = slice(0, None, every)
    out = {"time": np.asarray(c["time"])[pick], "Vp": np.asarray(c["Vp"])[pick], "Vy": np.asarray(c["Vy"])[pick],
           "theta": np.asarray(c["theta_meas"])[pick], "psi": np.asarray(c["psi_meas"])[pick]}
    if states:
        out.update({f"true_{k}": np.asarray(c[k])[pick] for k in ("theta", "psi", "dtheta", "dpsi")})
    return out


def write_records(engine: Any, truth: dict[str, float], out: Path,
                  experiments: tuple[Experiment, ...] = EXPERIMENTS) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for ex in experiments:
        r = run(engine, truth, ex)
        p = out / f"{ex.name}.csv"
        write(p, r["time"], r["Vp"], r["Vy"], r["theta"], r["psi"])
        paths.append(p)
    return paths
