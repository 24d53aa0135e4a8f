"""The same scenarios through the other interfaces, against the 1-ms co-simulation: how large
the differences are, and why.

The reason is checked, not asserted: the co-simulation holds the controller's output over each
step, so if that hold is what separates it from the continuous-time loop, halving and quartering
the step must shrink the difference in proportion. That is measured here with a finer-step
co-simulation of the same run.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from ..spec.config import RunSpec
from ..masters.cosim import RunResult, simulate
from ..masters.memaster import Solver, simulate_me
from ..masters.twoway import split_map

SIGNALS = ("theta", "psi", "Vp", "Vy")
FINE_STEP_FACTOR = 4


@dataclass(frozen=True)
class Difference:
    scenario: str
    interface: str
    max_abs: dict[str, float]
    at: dict[str, float]
    # The same comparison for a co-simulation at a quarter of the step (None if not run).
    fine_max_abs: dict[str, float] | None
    note: str


def max_differences(a: RunResult, b: RunResult) -> tuple[dict[str, float], dict[str, float]]:
    """Largest |a - b| per signal on the common grid, and where it occurs."""
    ta, tb = a.columns["time"], b.columns["time"]
    out, at = {}, {}
    for s in SIGNALS:
        vb = np.interp(ta, tb, b.columns[s]) if len(ta) != len(tb) or np.any(ta != tb) else b.columns[s]
        d = np.abs(a.columns[s] - vb)
        k = int(np.argmax(d))
        out[s], at[s] = float(d[k]), float(ta[k])
    return out, at


def _identical(a: RunResult, b: RunResult) -> bool:
    return all(np.array_equal(a.columns[k], b.columns[k]) for k in a.columns)


@dataclass
class Curves:
    """The runs behind one scenario's rows, for the figure."""

    cs: RunResult
    cs_fine: RunResult
    me: RunResult


def compare(specs: list[RunSpec], fmu_dir: Path, done: dict[str, RunResult], done_as: tuple[str, int],
            stage: Callable[[str], None], solver: Solver = Solver(),
            cs2: Callable[[RunSpec], RunResult] | None = None, fmi3: bool = True) -> tuple[list[Difference], dict[str, Curves]]:
    """Every interface against the FMI 2.0 co-simulation at the communication step, for `specs`
    (SRASMC): FMI 2 ME, FMI 3 CS and FMI 3 ME. `done` holds the runs already made through
    `done_as` (interface, FMI version); those are reused, the others run here, the FMI 2.0
    co-simulations (the finer step, sigma = 0) through `cs2` (default: the fmpy master). Without
    `fmi3` (a folder of FMI 2.0 FMUs only) the FMI 3.0 rows are left out."""
    run_cs2: Callable[[RunSpec], RunResult] = cs2 if cs2 is not None else (lambda s: simulate(s, fmu_dir))

    def scenario_rows(i: int) -> tuple[list[Difference], Curves]:
        spec = specs[i]
        runs: dict[tuple[str, int], RunResult] = {done_as: done[spec.name]}
        for key in (("cs", 2), ("me", 2), ("cs", 3), ("me", 3)):
            if key not in runs and (fmi3 or key[1] == 2):
                stage(f"interface table {i + 1}/{len(specs)}: {spec.name} through FMI {key[1]} {key[0].upper()}")
                runs[key] = (simulate_me(spec, fmu_dir, solver, fmi=key[1]) if key[0] == "me"
                             else run_cs2(spec) if key == ("cs", 2) else simulate(spec, fmu_dir, fmi=key[1]))
        rows: list[Difference] = []
        cs = runs[("cs", 2)]
        me = runs[("me", 2)]
        d, at = max_differences(cs, me)
        stage(f"co-simulation at {spec.step / FINE_STEP_FACTOR:g} s for the comparison: {spec.name}")
        ratio, fd, fine = _refinement(spec, run_cs2, me, d)
        note = (f"the co-simulation holds the voltage over each {spec.step:g}-s step; at a {FINE_STEP_FACTOR}x "
                f"finer step the pitch difference is {ratio:.2g}x smaller")
        if ratio > 0.75 * FINE_STEP_FACTOR:
            note += ": first order in the step, the hold accounts for it"
        else:
            stage(f"the same without the dead zone (sigma = 0): {spec.name}")
            off = replace(spec, controller={**spec.controller, "sigma": 0.0})
            me_off = simulate_me(off, fmu_dir, solver)
            d_off, _ = max_differences(run_cs2(off), me_off)
            ratio_off, _, _ = _refinement(off, run_cs2, me_off, d_off)
            note += (f", slower than first order; with the dead zone off (sigma = 0) it is {ratio_off:.2g}x, so the rest "
                     "comes from the co-simulation switching the dead zone once per step: where ||s|| stays near "
                     "sigma it chatters between adapting and not, and that converges slowly as the step shrinks")
        stats = me.log[-1].removeprefix("[memaster] FMI 2, ")
        rows.append(Difference(spec.scenario, f"FMI 2 ME ({stats})", d, at, fd, note))
        if not fmi3:
            return rows, Curves(cs, fine, me)
        cs3 = runs[("cs", 3)]
        d3, at3 = max_differences(cs, cs3)
        same = _identical(cs, cs3)
        rows.append(Difference(spec.scenario, "FMI 3 CS", d3, at3, None,
                               "bit-identical: the same binary and the same arithmetic behind the other ABI" if same
                               else "differs from FMI 2 CS although both run the same code: a defect to report"))
        me3 = runs[("me", 3)]
        dm, atm = max_differences(cs, me3)
        same_me = _identical(me, me3)
        rows.append(Difference(spec.scenario, f"FMI 3 ME ({me3.log[-1].removeprefix('[memaster] FMI 3, ')})", dm, atm, fd,
                               ("identical to FMI 2 ME (the same states and derivatives behind the other ABI), so "
                                "the same reason as FMI 2 ME") if same_me else
                               f"differs from FMI 2 ME by {max_differences(me, me3)[0]['theta']:.2e} rad: a defect to report"))
        return rows, Curves(cs, fine, me)

    # The scenarios' rows are independent: two at a time (`twoway`), in the order of `specs`.
    done_rows = split_map(scenario_rows, range(len(specs)))
    return ([r for rows, _ in done_rows for r in rows],
            {spec.scenario: c for spec, (_, c) in zip(specs, done_rows)})


def _refinement(spec: RunSpec, cs2: Callable[[RunSpec], RunResult], me: RunResult,
                d: dict[str, float]) -> tuple[float, dict[str, float], RunResult]:
    """How much smaller the pitch difference to `me` gets at a finer co-simulation step."""
    fine = cs2(replace(spec, step=spec.step / FINE_STEP_FACTOR))
    fd, _ = max_differences(me, fine)
    return (d["theta"] / fd["theta"] if fd["theta"] > 0 else float("inf")), fd, fine


def table(rows: list[Difference], fmi3: bool = True) -> list[str]:
    out = [] if fmi3 else [
        "The FMU folder of this job held no FMI 3.0 FMUs (`fmi3/`), so the FMI 3.0 rows are left out; "
        "`cargo xtask fmus` builds them.",
        "",
    ]
    out += [
        "| scenario | interface | max abs diff θ [rad] | ψ [rad] | Vp [V] | Vy [V] | θ at a 4x finer CS step [rad] | why |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cells = " | ".join(f"{r.max_abs[s]:.2e} (t = {r.at[s]:.3g} s)" for s in SIGNALS)
        fine = f"{r.fine_max_abs['theta']:.2e}" if r.fine_max_abs else "-"
        out.append(f"| {r.scenario} | {r.interface} | {cells} | {fine} | {r.note} |")
    return out
