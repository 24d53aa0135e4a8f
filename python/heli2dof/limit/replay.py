"""The check of an optimum: its amplifier voltages replayed open loop through the plant FMU
(fmpy, the rig's parameters of the run), and the measure taken on the angles the FMU gives."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..fmi.fmi2 import Slave


def replay(plant_fmu: Path, values: dict[str, Any], applied: np.ndarray, h: float) -> np.ndarray:
    """The true angles (theta, psi) at every communication point, the plant FMU driven by
    `applied[j]` over step j."""
    plant = Slave(plant_fmu, "plant")
    try:
        plant.instantiate()
        plant.setup(0.0, None)
        plant.set(values)
        plant.enter_init()
        plant.exit_init()
        u_vr, y_vr = plant.vrs(["Vp", "Vy"]), plant.vrs(["theta", "psi"])
        out = np.empty((len(applied) + 1, 2))
        for j, u in enumerate(applied):
            plant.set_real(u_vr, [float(u[0]), float(u[1])])
            out[j] = plant.get_real(y_vr)
            plant.do_step(j * h, h)
        out[-1] = plant.get_real(y_vr)
        return out
    finally:
        plant.close()
