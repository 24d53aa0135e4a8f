"""Timings of the FMU binaries through our C host, side by side in one run: the Linux binary of
the FMUs (current Rust), the same crates built for Linux by Rust 1.63 (the Windows build's
compiler, to tell the compiler's share from the platform's), and the Windows DLL under wine.

    python -m heli2dof.bench.hostbench --fmu-dir target/fmu [--msrv-linux DIR] [--reps 7]

Prints one `key=value` line per figure and a Markdown table (for BENCHMARKS.md).
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from ..fmi.host import Fmu, Host, build, real

STEPS = 200_000
H = 1e-3
HOVER = {"Vp": 0.29916, "Vy": 3.0867}


def plant_script(plant: Fmu, plant_bin: Path, steps: int) -> list[str]:
    """The plant's SetReal+DoStep at hover, on a fresh instance."""
    return [f"load 0 2 BIN:{plant_bin}", f"inst 0 cs plant {plant.token}", f"init 0 0 {real(steps * H * 2)}",
            *plant.set_lines(0, HOVER), "exitinit 0", f"timestep {steps} {real(H)} 0 {plant.vr('Vp')} {plant.vr('Vy')}",
            "free 0"]


def loop_script(plant: Fmu, ctrl: Fmu, plant_bin: Path, ctrl_bin: Path, steps: int) -> list[str]:
    """A closed-loop point: the six coupling calls and both steps, on fresh instances."""
    stop = real(steps * H * 2)
    lines = [f"load 0 2 BIN:{plant_bin}", f"load 1 2 BIN:{ctrl_bin}"]
    for n in ("theta", "psi", "dtheta", "dpsi"):
        lines.append(f"wire 0 {plant.vr(n + '_meas')} 1 {ctrl.vr(n)}")
    for n in ("Vp", "Vy"):
        lines.append(f"wire 1 {ctrl.vr(n)} 0 {plant.vr(n)}")
    return lines + [f"inst 0 cs plant {plant.token}", f"inst 1 cs controller {ctrl.token}", f"init 0 0 {stop}",
                    f"init 1 0 {stop}", "exitinit 0", "exitinit 1", f"time {steps} {real(H)} 0 1", "free 0", "free 1"]


def timed(lines: list[str], kind: str) -> float:
    for ln in lines:
        w = ln.split()
        if w[0] == kind:
            if w[1] != "0":
                raise RuntimeError(f"a timed call failed: {ln}")
            return float(w[2])
    raise RuntimeError(f"no {kind} line in {lines[-3:]}")


def instructions(host: Host, lines: list[str], work: Path) -> float | None:
    """Instructions of the host's whole run under callgrind (None without valgrind)."""
    if shutil.which("valgrind") is None:
        return None
    f = work / "script.txt"
    f.write_text(host.resolve("linux", "\n".join(lines)))
    out = work / "callgrind.out"
    r = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", str(host.exes["linux"]), str(f)],
                       capture_output=True, text=True, timeout=600)
    m = re.search(r"refs:\s+([\d,]+)", r.stderr)
    return float(m.group(1).replace(",", "")) if m else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="heli2dof.bench.hostbench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", type=Path, default=Path("target/fmu"))
    ap.add_argument("--msrv-linux", type=Path, help="folder with the Rust 1.63 Linux build (libheli2dof*.so)")
    ap.add_argument("--reps", type=int, default=7)
    a = ap.parse_args(argv)
    plant, ctrl = Fmu(a.fmu_dir / "Heli2DofPlant.fmu"), Fmu(a.fmu_dir / "Heli2DofController.fmu")
    binaries: list[tuple[str, str, str, Path, Path]] = [
        ("linux", "linux", "Linux .so, current Rust (what ships)", plant.binary("linux"), ctrl.binary("linux"))]
    if a.msrv_linux:
        binaries.append(("linux_msrv", "linux", "Linux .so, Rust 1.63 (the Windows build's compiler)",
                         a.msrv_linux / "libheli2dofplant.so", a.msrv_linux / "libheli2dofcontroller.so"))
    binaries.append(("windows", "windows", "Windows .dll, Rust 1.63, under wine", plant.binary("windows"), ctrl.binary("windows")))
    with tempfile.TemporaryDirectory() as d:
        host = Host(build(Path(d)), Path(d) / "wineprefix")
        try:
            step: dict[str, list[float]] = {b[0]: [] for b in binaries}
            point: dict[str, list[float]] = {b[0]: [] for b in binaries}
            # Interleaved, so that the machine's drift falls on every binary alike.
            for rep in range(a.reps):
                print(f"hostbench: round {rep + 1} of {a.reps}", file=sys.stderr, flush=True)
                for key, platform, _, pb, cb in binaries:
                    step[key].append(timed(host.run(platform, "\n".join(plant_script(plant, pb, STEPS))), "timestep"))
                    point[key].append(timed(host.run(platform, "\n".join(loop_script(plant, ctrl, pb, cb, STEPS))), "time"))
            instr: dict[str, tuple[float, float] | None] = {}
            for key, platform, _, pb, cb in binaries:
                if platform != "linux":
                    instr[key] = None
                    continue
                print(f"hostbench: callgrind, {key}", file=sys.stderr, flush=True)
                per = []
                for script in (lambda n: plant_script(plant, pb, n), lambda n: loop_script(plant, ctrl, pb, cb, n)):
                    lo, hi = instructions(host, script(2000), Path(d)), instructions(host, script(12000), Path(d))
                    per.append((hi - lo) / 10000 if lo is not None and hi is not None else float("nan"))
                instr[key] = (per[0], per[1])
        finally:
            host.close()
            plant.close()
            ctrl.close()
    med = {k: (statistics.median(step[k]), statistics.median(point[k])) for k in step}
    for k, (s_ns, p_ns) in med.items():
        print(f"{k}_plant_step_ns={s_ns:.1f}\n{k}_loop_point_ns={p_ns:.1f}")
        if instr.get(k):
            print(f"{k}_plant_step_instructions={instr[k][0]:.0f}\n{k}_loop_point_instructions={instr[k][1]:.0f}")  # type: ignore[index]
    base = med["linux"]
    print(f"\n| binary (our C host, FMI 2.0 CS, h = 1 ms, medians of {a.reps} interleaved rounds) "
          "| plant SetReal+DoStep [ns] | closed-loop point [ns] | vs. what ships | instructions (callgrind: plant, point) |")
    print("|---|---|---|---|---|")
    for key, _, label, _, _ in binaries:
        s_ns, p_ns = med[key]
        ins = instr.get(key)
        ins_text = f"{ins[0]:.0f}, {ins[1]:.0f}" if ins else "(valgrind does not run under wine)"
        print(f"| {label} | {s_ns:.0f} | {p_ns:.0f} | {s_ns / base[0]:.2f}x, {p_ns / base[1]:.2f}x | {ins_text} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
