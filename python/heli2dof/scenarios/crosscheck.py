"""A reference set laid out and made the way the FMI Cross-Check rules ask, so that a
cross-check importer (fmpy's `python -m fmpy.cross_check --simulate`, or any tool vendor's) can
replay each FMU alone and compare:

    crosscheck/fmus/2.0/cs/{linux64,win64}/<tool>/<version>/<model>/
        <model>.fmu  <model>_in.csv  <model>_ref.csv  <model>_ref.opt  ReadMe.txt

The win64 set is the same FMU and the same inputs, its `_ref.csv` recorded through the FMU's
Windows binary (our C host, compiled with mingw-w64, under wine).

The rules, and how they are met:
- The FMU runs at its *default* start values: the set is recorded from a closed loop of both FMUs
  with nothing set but the law the controller defaults to (the paper's scenario 1, SRASMC).
- `_in.csv` has every input of the FMU (the disturbance and reference inputs too, at 0), the value
  it received at each communication point in the closed loop.
- `_ref.csv` has the outputs the FMU gives when driven the way cross-check importers drive it: the
  row-k inputs set at t_k and held over the step, the outputs read at the end of the step, before
  the next row's inputs are set (row 0 at the start). For the plant (no direct feedthrough) these
  are the closed loop's values; for the controller, whose voltages depend directly on the
  measurement, they are the output at t_k+1 for the measurement of t_k.
- Files below 1 MB (FMUs below 10 MB), CSV headers quoted variable names, time first.
- An importer steps a Co-Simulation FMU at the model description's DefaultExperiment stepSize
  (1 ms) and, like fmpy, doubles it while a run would have more than 1000 steps: the set therefore
  covers 1 s (the whole move), 1000 steps of exactly the recording's 1 ms.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..fmi import host as hostmod
from ..spec.config import RunSpec
from ..masters.cosim import CONTROLLER_ID, PLANT_ID, RunResult, simulate
from ..fmi.fmi2 import Slave
from ..cmdline.output import Staging, read_csv, write_csv

TOOL = "heli2dof-fmus"
STOP_TIME = 1.0
STEP = 1e-3
OUTPUTS = {
    PLANT_ID: ["theta", "psi", "dtheta", "dpsi"],
    CONTROLLER_ID: ["Vp", "Vy", "s_theta", "s_psi", "e_theta", "e_psi", "theta_d", "psi_d"],
}

README = """{id}: reference results for importer testing (FMI Cross-Check layout)
Recorded by the Heli2DOF FMUs' own co-simulation master{how}: both FMUs coupled, every parameter at
its default start value (the paper's scenario 1 with SRASMC), fixed step {h:g} s, {stop:g} s.
{id}_in.csv   every input of the FMU at each communication point (held over the step)
{id}_ref.csv  the outputs at each communication point, read at the end of the step that
              started from the previous row's inputs (before this row's inputs are set)
{id}_ref.opt  StartTime, StopTime, StepSize, RelTol
Replay: instantiate, setupExperiment(0, {stop:g}), enter and exit initialization mode with
nothing set; get the outputs (row 0); then for each row k: set its inputs, doStep(t_k, StepSize),
get the outputs (row k+1).
"""


PLATFORMS = ("linux64", "win64")
HOW = {"linux64": "", "win64": ";\n{id}_ref.csv replayed through the Windows binary (win64) under wine"}


def model_dir(root: Path, fmu_id: str, version: str, platform: str = "linux64") -> Path:
    return root / "fmus" / "2.0" / "cs" / platform / TOOL / version / fmu_id


def defaults_run(fmu_dir: Path) -> RunResult:
    spec = RunSpec(scenario="defaults", variant="", law="srasmc", title="defaults", step=STEP, stop_time=STOP_TIME)
    return simulate(spec, fmu_dir)


def reference_outputs(fmu_path: Path, in_names: list[str], inp: np.ndarray, out_names: list[str]) -> np.ndarray:
    """The FMU alone, at its defaults, driven by `inp` as cross-check importers drive it."""
    stop = float(inp[-1, 0])
    ref = np.empty((len(inp), len(out_names)))
    with Slave(fmu_path, "crosscheck") as s:
        s.instantiate()
        s.setup(0.0, stop)
        s.enter_init()
        s.exit_init()
        in_vr, out_vr = s.vrs(in_names), s.vrs(out_names)
        ref[0] = s.get_real(out_vr)
        for k in range(len(inp) - 1):
            s.set_real(in_vr, inp[k, 1:])
            s.do_step(float(inp[k, 0]), float(inp[k + 1, 0] - inp[k, 0]))
            ref[k + 1] = s.get_real(out_vr)
    return ref


def host_outputs(h: hostmod.Host, fmu_path: Path, in_names: list[str], inp: np.ndarray, out_names: list[str]) -> np.ndarray:
    """`reference_outputs` through the FMU's Windows binary, driven by our C host under wine."""
    f = hostmod.Fmu(fmu_path)
    try:
        in_vr = [f.vr(n) for n in in_names]
        outs = "get 0 r " + " ".join(str(f.vr(n)) for n in out_names)
        lines = [f"load 0 2 BIN:{f.binary('windows')}", f"inst 0 cs crosscheck {f.token}",
                 f"init 0 0 {hostmod.real(float(inp[-1, 0]))}", "exitinit 0", outs]
        for k in range(len(inp) - 1):
            lines.append("set 0 r " + " ".join(f"{vr}={hostmod.real(v)}" for vr, v in zip(in_vr, inp[k, 1:])))
            lines.append(f"step 0 {hostmod.real(inp[k, 0])} {hostmod.real(inp[k + 1, 0] - inp[k, 0])}")
            lines.append(outs)
        got = h.run("windows", "\n".join(lines))
    finally:
        f.close()
    bad = [ln for ln in got if ln.split()[0] in ("set", "step", "get", "init", "exitinit") and ln.split()[1] != "0"]
    if bad or got[:2] != ["load 0", "inst ok"]:
        raise hostmod.HostError(f"{fmu_path.name} under wine: {(bad or got[:2])[0]}")
    return np.array([[hostmod.unreal(w) for w in ln.split()[2:]] for ln in got if ln.startswith("get ")])


def cache_key(fmu_dir: Path) -> str:
    """What the set is made of: the two FMUs, this module and the C host. Nothing a job sets
    enters it (it runs the FMUs at their defaults)."""
    h = hashlib.sha256()
    for f in (Path(__file__), hostmod.SOURCE, fmu_dir / f"{PLANT_ID}.fmu", fmu_dir / f"{CONTROLLER_ID}.fmu"):
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


class _Folder:
    """`Staging.path` into a plain folder: where the set is recorded before it is kept."""

    def __init__(self, root: Path) -> None:
        self.root = root

    def path(self, name: str) -> Path:
        p = self.root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        return p


def write(st: Staging, fmu_dir: Path, keep: Path | None = None) -> None:
    """The sets for both FMUs and both platforms under `crosscheck/` of the staging folder.

    The set is a function of the FMUs alone, and recording it (wine's start included) takes
    seconds: it is recorded once per build of the FMUs into the hosts' work folder, under a name
    made of what it depends on (`cache_key`), and copied into every job from there (`keep`:
    another folder to keep it in)."""
    work = keep or hostmod.work_dir()
    kept = work / f"crosscheck-{cache_key(fmu_dir)}"
    if not kept.is_dir():
        work.mkdir(parents=True, exist_ok=True)
        # One recording at a time: jobs side by side would build the host and start wine in the
        # same prefix at once (one such run failed to load the DLL under wine), and the second
        # job takes the first one's set.
        import fcntl  # POSIX, as the wine-driven recording is

        with open(work / "crosscheck.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not kept.is_dir():
                tmp = Path(tempfile.mkdtemp(dir=work, prefix=".crosscheck-"))
                try:
                    record(_Folder(tmp), fmu_dir)
                    os.rename(tmp, kept)
                finally:
                    shutil.rmtree(tmp, ignore_errors=True)
    for f in sorted(kept.rglob("*")):
        if f.is_file():
            shutil.copyfile(f, st.path(str(f.relative_to(kept))))


def record(st: Staging | _Folder, fmu_dir: Path) -> None:
    """Record both FMUs' sets, for both platforms, under `crosscheck/` of `st`."""
    h = hostmod.Host(hostmod.build(hostmod.work_dir()), hostmod.work_dir() / "wineprefix")
    r = defaults_run(fmu_dir)
    c = r.columns
    n = len(c["time"])
    for fmu_id in (PLANT_ID, CONTROLLER_ID):
        with Slave(fmu_dir / f"{fmu_id}.fmu", "crosscheck") as s:
            inputs = [v.name for v in s.md.modelVariables if v.causality == "input"]
            version = s.md.version or "0"
        # Inputs the master does not drive are at their start value, 0, throughout.
        ins = {"time": c["time"], **{k: c[k] if k in c else np.zeros(n) for k in inputs}}
        inp = np.column_stack([ins[k] for k in ["time", *inputs]])
        for platform in PLATFORMS:
            rel = model_dir(Path("crosscheck"), fmu_id, version, platform)
            write_csv(st.path(str(rel / f"{fmu_id}_in.csv")), ins, ["time", *inputs], quoted=True)
            if platform == "linux64":
                ref = reference_outputs(fmu_dir / f"{fmu_id}.fmu", inputs, inp, OUTPUTS[fmu_id])
            else:
                ref = host_outputs(h, fmu_dir / f"{fmu_id}.fmu", inputs, inp, OUTPUTS[fmu_id])
            outs = {"time": c["time"], **{k: ref[:, i] for i, k in enumerate(OUTPUTS[fmu_id])}}
            write_csv(st.path(str(rel / f"{fmu_id}_ref.csv")), outs, ["time", *OUTPUTS[fmu_id]], quoted=True)
            st.path(str(rel / f"{fmu_id}_ref.opt")).write_text(
                f"StartTime, 0.0\nStopTime, {STOP_TIME!r}\nStepSize, {STEP!r}\nRelTol, 1e-10\n")
            st.path(str(rel / "ReadMe.txt")).write_text(
                README.format(id=fmu_id, h=STEP, stop=STOP_TIME, how=HOW[platform].format(id=fmu_id)))
            shutil.copyfile(fmu_dir / f"{fmu_id}.fmu", st.path(str(rel / f"{fmu_id}.fmu")))


def replay(fmu_path: Path, folder: Path) -> float:
    """Replay <id>_in.csv into the FMU alone, at its defaults, the cross-check way; return the
    largest |output - reference| (0.0: the set is exactly what the FMU computes)."""
    fmu_id = fmu_path.stem
    in_names, inp = read_csv(folder / f"{fmu_id}_in.csv")
    out_names, ref = read_csv(folder / f"{fmu_id}_ref.csv")
    got = reference_outputs(fmu_path, in_names[1:], inp, out_names[1:])
    return float(np.max(np.abs(got - ref[:, 1:])))
