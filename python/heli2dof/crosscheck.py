"""An FMI cross-check style reference set: per FMU, the inputs it received in one run and the
outputs it produced, so a tool vendor can replay the FMU alone and compare.

Layout (per FMU): <id>/<id>_in.csv, <id>_ref.csv, <id>_ref.opt, ReadMe.txt. CSV rules of the
cross-check repository: quoted header names equal to the variable names, first column "time",
no units row, one row per communication point."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .cosim import CONTROLLER_OUT, MEASURED, PLANT_ID, CONTROLLER_ID, RunResult
from .fmu import Slave
from .output import read_csv, write_csv

SETS = {
    PLANT_ID: (["Vp", "Vy"], MEASURED),
    CONTROLLER_ID: (MEASURED, CONTROLLER_OUT),
}

README = """{id}: reference results for importer testing
Source run: scenario {scen}, law {law} (Heli2DOF FMUs, fmpy master, fixed step {h:g} s).
{id}_in.csv   inputs the FMU received at each communication point (held over the step)
{id}_ref.csv  outputs read at each communication point, after setting that row's inputs
{id}_ref.opt  StartTime, StopTime, StepSize, RelTol
Start values / parameters that differ from the model description: {params}
Replay: instantiate, setupExperiment(0, {stop:g}), set the parameters above in
initialization mode, then for each row: set inputs, get outputs, compare, doStep(t, StepSize).
"""


def write(dest: Path, r: RunResult, plant_params: dict[str, float]) -> None:
    c = r.columns
    for fmu, (ins, outs) in SETS.items():
        d = dest / fmu
        d.mkdir(parents=True, exist_ok=True)
        # Signal names as the FMU itself calls them.
        in_cols = {"time": c["time"], **{n: c[n] for n in ins}}
        write_csv(d / f"{fmu}_in.csv", in_cols, ["time", *ins], quoted=True)
        write_csv(d / f"{fmu}_ref.csv", {"time": c["time"], **{n: c[n] for n in outs}}, ["time", *outs], quoted=True)
        h = float(c["time"][1] - c["time"][0])
        (d / f"{fmu}_ref.opt").write_text(
            f"StartTime, 0.0\nStopTime, {float(c['time'][-1])!r}\nStepSize, {h!r}\nRelTol, 1e-10\n")
        params = plant_params if fmu == PLANT_ID else {"law": r.spec.law, **r.spec.controller}
        (d / "ReadMe.txt").write_text(README.format(id=fmu, scen=r.spec.scenario, law=r.spec.law, h=h,
                                                   stop=float(c["time"][-1]), params=params or "none"))


def replay(fmu_path: Path, folder: Path, params: dict[str, object]) -> float:
    """Replay <id>_in.csv into the FMU alone; return the largest |output - reference|."""
    fmu_id = fmu_path.stem
    in_names, inp = read_csv(folder / f"{fmu_id}_in.csv")
    out_names, ref = read_csv(folder / f"{fmu_id}_ref.csv")
    opt = dict(line.split(",", 1) for line in (folder / f"{fmu_id}_ref.opt").read_text().splitlines())
    stop = float(opt["StopTime"])
    with Slave(fmu_path, "replay") as s:
        s.instantiate()
        s.setup(0.0, stop)
        s.enter_init()
        s.set(dict(params))
        s.exit_init()
        in_vr = s.vrs(in_names[1:])
        out_vr = s.vrs(out_names[1:])
        worst = 0.0
        for k in range(len(inp)):
            s.set_real(in_vr, inp[k, 1:])
            got = np.array(s.get_real(out_vr))
            worst = max(worst, float(np.max(np.abs(got - ref[k, 1:]))))
            if k + 1 < len(inp):
                s.do_step(float(inp[k, 0]), float(inp[k + 1, 0] - inp[k, 0]))
    return worst
