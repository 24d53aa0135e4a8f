"""The plant FMU's call path against a hand-written C floor, measured side by side in one run:
instructions per exported function from callgrind (the primary measure: they do not drift),
and wall-clock medians of interleaved rounds.

    python -m heli2dof.bench.callpath [--fmu-dir target/fmu] [--reps 5]

The floor (`cosim/benches/callpath.c`, gcc -O2) is classical RK4 of eq. (1) at the FMU's default
setting (one RK4 step per 1-ms communication step), so it reaches the same accuracy: its final
state after the timed run is compared with the FMU's to the bit. Each FMI function's own
instructions are its inclusive count minus the model's hooks it calls (`FmuModel::do_step`,
`calculate`, `calculate_derived`: the arithmetic the floor also does, or the FMU's outputs).
Prints `key=value` lines and Markdown tables.
"""

from __future__ import annotations

import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from ..fmi.host import Fmu
from ..cmdline.args import OneLineParser

SOURCE = Path(__file__).resolve().parents[3] / "cosim" / "benches" / "callpath.c"
CALLS = 20_000
TIMED = 400_000
# The model's code inside an FMI function: its FmuModel hooks, and `Plant::rates`, the
# arithmetic of the direct right-hand side, counted where the compiler inlined `derivatives`.
MODEL_HOOK = re.compile(r"<heli2dofplant::Plant as fmi_export::model::FmuModel>::(\w+)|heli2dofplant::Plant::(rates)")
# mode -> (the FMI functions it calls in its loop, what it is)
MODES: dict[str, tuple[tuple[str, ...], str]] = {
    "cs2": (("fmi2SetReal", "fmi2DoStep"), "plant `fmi2SetReal`(Vp, Vy) + `fmi2DoStep`(1 ms)"),
    "cs3": (("fmi3SetFloat64", "fmi3DoStep"), "plant `fmi3SetFloat64`(Vp, Vy) + `fmi3DoStep`(1 ms)"),
    "me2": (("fmi2SetContinuousStates", "fmi2GetDerivatives"), "ME right-hand side, FMI 2.0"),
    "me3": (("fmi3SetContinuousStates", "fmi3GetContinuousStateDerivatives"), "ME right-hand side, FMI 3.0"),
    "get2": (("fmi2GetReal",), "`fmi2GetReal` of the 4 measured outputs"),
    "get3": (("fmi3GetFloat64",), "`fmi3GetFloat64` of the 4 measured outputs"),
}


@dataclass(frozen=True)
class Counts:
    """Instructions per loop iteration: each FMI function's inclusive count and its own
    (without the model's hooks), and the hooks'."""

    inclusive: dict[str, float]
    own: dict[str, float]
    hooks: dict[str, float]


def compile_floor(out: Path) -> Path:
    exe = out / "callpath"
    cmd = ["gcc", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", str(SOURCE), "-o", str(exe), "-ldl", "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"gcc failed on {SOURCE.name}: {r.stderr.strip()}")
    return exe


def run(cmd: list[str], env: dict[str, str]) -> tuple[float, str]:
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {r.returncode}: {r.stderr.strip()}")
    m = re.search(r"ns_per_iter=([\d.]+) checksum=(\S+)", r.stdout)
    if not m:
        raise RuntimeError(f"no figures from {' '.join(cmd)}: {r.stdout!r}")
    return float(m.group(1)), m.group(2)


def inclusive(cmd: list[str], env: dict[str, str], work: Path) -> dict[str, float]:
    """Inclusive instructions of every function of one run, from callgrind_annotate."""
    out = work / "cg.out"
    r = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", *cmd],
                       capture_output=True, text=True, env=env, timeout=900)
    if r.returncode != 0:
        raise RuntimeError(f"callgrind failed: {r.stderr[-500:]}")
    ann = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(out)],
                         capture_output=True, text=True, timeout=300).stdout
    found: dict[str, float] = {}
    for line in ann.splitlines():
        m = re.match(r"\s*([\d,]+)\s+\([\s\d.]+%\)\s+\S*?:(.+?)(?: \[.*\])?$", line)
        if m:
            name = m.group(2).strip()
            found[name] = found.get(name, 0.0) + float(m.group(1).replace(",", ""))
    return found


def counts(exe: Path, args: list[str], env: dict[str, str], work: Path, functions: tuple[str, ...]) -> Counts:
    """Per iteration, from two runs that differ only in their length (the set-up cancels)."""
    lo = inclusive([str(exe), *args, str(CALLS)], env, work)
    hi = inclusive([str(exe), *args, str(3 * CALLS)], env, work)
    per = {k: (hi.get(k, 0.0) - lo.get(k, 0.0)) / (2 * CALLS) for k in hi}
    hooks = {m.group(1) or m.group(2): v for k, v in per.items() if (m := MODEL_HOOK.search(k)) and v > 0}
    if "derivatives" in hooks:
        hooks.pop("rates", None)  # inside it
    inc = {f: per.get(f, 0.0) for f in functions}
    # The hooks are called only by the last function of each loop (DoStep, the derivatives'
    # getter, GetReal): the setters store values and mark them dirty, the last one computes.
    own = dict(inc)
    own[functions[-1]] -= sum(hooks.values())
    return Counts(inc, own, hooks)


def main(argv: list[str] | None = None) -> int:
    ap = OneLineParser(prog="heli2dof.bench.callpath", description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", type=Path, default=Path("target/fmu"))
    ap.add_argument("--reps", type=int, default=5)
    a = ap.parse_args(argv)
    if a.reps < 1:
        print(f"heli2dof.bench.callpath: --reps {a.reps}: must be at least 1", file=sys.stderr)
        return 2
    p2, p3 = Fmu(a.fmu_dir / "Heli2DofPlant.fmu"), Fmu(a.fmu_dir / "fmi3" / "Heli2DofPlant.fmu")
    env = {**os.environ, "CALLPATH_VRS": f"{p2.vr('Vp')} {p2.vr('Vy')} {p2.vr('theta_meas')}"}
    if [p3.vr(n) for n in ("Vp", "Vy", "theta_meas", "psi_meas", "dtheta_meas", "dpsi_meas")] != [
            p2.vr(n) for n in ("Vp", "Vy")] + [p2.vr("theta_meas") + k for k in range(4)]:
        raise RuntimeError("the measured outputs are not four consecutive references in both standards")
    args = {m: [m, str(p.binary("linux")), p.token] for m, p in
            (("cs2", p2), ("me2", p2), ("get2", p2), ("cs3", p3), ("me3", p3), ("get3", p3))}
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        exe = compile_floor(work)
        ns: dict[str, list[float]] = {k: [] for k in ["floor", "eq1", *MODES]}
        sums: dict[str, str] = {}
        for rep in range(a.reps):
            print(f"callpath: timing round {rep + 1} of {a.reps}", file=sys.stderr, flush=True)
            for key in ns:
                cmd = [str(exe), *(args.get(key) or [key]), str(TIMED)]
                t, s = run(cmd, env)
                ns[key].append(t)
                sums[key] = s
        if sums["floor"] != sums["cs2"] or sums["cs2"] != sums["cs3"]:
            raise RuntimeError(f"the floor and the FMU end in different states: {sums}")
        instr: dict[str, Counts] = {}
        floor_ins: dict[str, float] = {}
        if shutil.which("valgrind") is not None:
            for key, (functions, _) in MODES.items():
                print(f"callpath: callgrind, {key}", file=sys.stderr, flush=True)
                instr[key] = counts(exe, args[key], env, work, functions)
            for key, fn in (("floor", "floor_step"), ("eq1", "eq1")):
                lo = inclusive([str(exe), key, str(CALLS)], env, work)
                hi = inclusive([str(exe), key, str(3 * CALLS)], env, work)
                floor_ins[key] = (hi.get(fn, 0.0) - lo.get(fn, 0.0)) / (2 * CALLS)
    p2.close()
    p3.close()
    med = {k: statistics.median(v) for k, v in ns.items()}
    for k, v in med.items():
        print(f"{k}_ns={v:.1f}")
    for k, c in instr.items():
        for f in c.inclusive:
            print(f"{k}_{f}_instructions={c.inclusive[f]:.0f}\n{k}_{f}_own_instructions={c.own[f]:.0f}")
        for h, v in c.hooks.items():
            print(f"{k}_hook_{h}_instructions={v:.0f}")
    for k, v in floor_ins.items():
        print(f"{k}_instructions={v:.0f}")
    print(f"\nThe floor and both CS runs end in the same state, to the bit (checksum {sums['floor']}).\n")
    print(f"| line (medians of {a.reps} interleaved rounds of {TIMED} iterations) | ns | instructions | vs. floor (ns, instructions) |")
    print("|---|---|---|---|")
    floor_i = floor_ins.get("floor", float("nan"))
    eq1_i = floor_ins.get("eq1", float("nan"))
    print(f"| C floor: one RK4 step of eq. (1) (gcc -O2) | {med['floor']:.1f} | {floor_i:.0f} | 1.00x |")
    print(f"| C: eq. (1) evaluated once | {med['eq1']:.1f} | {eq1_i:.0f} | |")
    for key, (_, label) in MODES.items():
        total = sum(instr[key].inclusive.values()) if key in instr else float("nan")
        ref_ns, ref_i = (med["floor"], floor_i) if key.startswith("cs") else (med["eq1"], eq1_i)
        ratio = f"{med[key] / ref_ns:.2f}x, {total / ref_i:.2f}x" if not key.startswith("get") else ""
        print(f"| {label} | {med[key]:.1f} | {total:.0f} | {ratio} |")
    if instr:
        print("\n| FMI function | instructions per call | of which the FMI layer's own | the model's hooks inside |")
        print("|---|---|---|---|")
        for key, c in instr.items():
            for f in c.inclusive:
                inside = ", ".join(f"{h} {v:.0f}" for h, v in c.hooks.items()) if f == list(c.inclusive)[-1] else ""
                print(f"| `{f}` ({key}) | {c.inclusive[f]:.0f} | {c.own[f]:.0f} | {inside} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
