"""From the told trials to what users take away: every trial as a Parquet row, the Pareto front
of tracking against smoothness, the chosen design, and the design written as a scenario variant
(a scenario file for `heli2dof scenarios --scenario-file`, which also puts it in the SSP) and as a
study fragment."""

from __future__ import annotations

import copy
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..spec.config import load
from .spec import TuneSpec
from .optimize import score_of
from .trials import Score, controller_values

TRIALS = "trials.parquet"
TUNED = "tuned.toml"


@dataclass(frozen=True)
class Row:
    law: str
    number: int
    values: dict[str, Any]
    tracking: float
    smoothness: float
    feasible: bool
    diverged: int
    worst_saturated: float
    worst_peak: float


def rows(spec: TuneSpec, study: Any) -> list[Row]:
    from optuna.trial import TrialState

    out = []
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        a = score_of(t)
        out.append(Row(spec.law, t.number, dict(t.params), float(t.values[0]), float(t.values[1]),
                       all(c <= 0 for c in a.get("constraints", [1.0])), int(a.get("diverged", 0)),
                       float(a.get("worst_saturated", math.nan)), float(a.get("worst_peak_V", math.nan))))
    return sorted(out, key=lambda r: r.number)


def write_trials(specs: tuple[TuneSpec, ...], studies: list[Any], out: Path) -> None:
    """Every law's trials, a row each, with the law in a column; a dimension a law does not tune
    (SRASMC's adaptation, for SMC) is null in its rows."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from optuna.trial import TrialState

    laws, ts = [], []
    for spec, study in zip(specs, studies):
        mine = sorted(study.get_trials(deepcopy=False), key=lambda t: t.number)
        laws += [spec.law] * len(mine)
        ts += mine
    data: dict[str, Any] = {"law": laws, "trial": [t.number for t in ts], "state": [t.state.name for t in ts]}
    dims = {p.name: p for spec in specs for p in spec.params}
    for p in dims.values():
        vals = [t.params.get(p.name) for t in ts]
        data[p.name] = pa.array([None if v is None else bool(v) for v in vals], pa.bool_()) if p.kind == "bool" else \
            pa.array([None if v is None else float(v) for v in vals], pa.float64())
    done = [t.state == TrialState.COMPLETE for t in ts]
    spec = specs[0]
    data[f"tracking_{spec.tracking_column}"] = [t.values[0] if d else None for t, d in zip(ts, done)]
    data[f"smoothness_{spec.smoothness_column}"] = [t.values[1] if d else None for t, d in zip(ts, done)]
    data["feasible"] = [all(c <= 0 for c in score_of(t).get("constraints", [1.0])) if d else None for t, d in zip(ts, done)]
    for k, typ in (("diverged", pa.int64()), ("worst_saturated", pa.float64()), ("worst_peak_V", pa.float64()),
                   ("message", pa.string())):
        data[k] = pa.array([score_of(t).get(k) for t in ts], typ)
    tmp = out / f".{TRIALS}.tmp"
    pq.write_table(pa.table(data), tmp)
    os.replace(tmp, out / TRIALS)


def pareto(rs: list[Row]) -> list[Row]:
    """The feasible trials no other feasible trial beats in both objectives, by tracking."""
    feas = sorted((r for r in rs if r.feasible), key=lambda r: (r.tracking, r.smoothness, r.number))
    front: list[Row] = []
    best_smooth = math.inf
    for r in feas:
        if r.smoothness < best_smooth:
            front.append(r)
            best_smooth = r.smoothness
    return front


def choose(spec: TuneSpec, rs: list[Row]) -> tuple[Row | None, str]:
    """The smoothest feasible design that meets the bound; if none does, the front's knee (the
    point farthest below the line between its ends, in log-log); or, with `choose = "accurate"`,
    the most accurate feasible design; and why."""
    front = pareto(rs)
    if not front:
        return None, "no feasible trial"
    if spec.choose == "accurate":
        return front[0], "the most accurate feasible design (choose = \"accurate\")"
    meeting = [r for r in front if r.tracking <= spec.bound]
    if meeting:
        r = min(meeting, key=lambda r: (r.smoothness, r.number))
        return r, f"the smoothest design that meets the {spec.bound:g} % bound"
    if len(front) <= 2:
        return front[0], f"no design meets the {spec.bound:g} % bound; the most accurate one"
    x = np.log10([r.tracking for r in front])
    y = np.log10([max(r.smoothness, 1e-12) for r in front])
    xn = (x - x.min()) / max(np.ptp(x), 1e-12)
    yn = (y - y.min()) / max(np.ptp(y), 1e-12)
    # The ends are (0, 1) and (1, 0); below the line x + y = 1 by (1 - x - y) / sqrt 2.
    k = int(np.argmax(1.0 - xn - yn))
    return front[k], f"no design meets the {spec.bound:g} % bound; the knee of the Pareto front"


def scenario_data(spec: TuneSpec) -> dict[str, Any]:
    return load(list(spec.scenario_files))


def tuned_variants(spec: TuneSpec, values: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The chosen design as scenario variants: on the base variant (`<variant>_tuned`) and, for a
    rig preset, the same controller on the paper's plant (`tuned_gains`; `_smc` for SMC)."""
    ctrl = controller_values(spec, values)
    data = scenario_data(spec)
    out: dict[str, dict[str, Any]] = {}
    if spec.variant:
        base = copy.deepcopy(data["variant"][spec.variant])
        base["title"] = f"{base.get('title', spec.variant)}, with the tuned {spec.law.upper()} settings"
        base["laws"] = [spec.law]
        base.setdefault("controller", {}).update(ctrl)
        base.pop("group", None)
        out[spec.tuned_variant] = base
        out[spec.paper_plant_variant] = {"title": f"The {spec.variant} tuning's {spec.law.upper()} settings on the paper's plant",
                              "laws": [spec.law], "controller": dict(ctrl)}
    else:
        out[spec.tuned_variant] = {"title": f"The tuned {spec.law.upper()} settings", "laws": [spec.law],
                                   "controller": dict(ctrl)}
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(type(v))


def toml_text(variants: dict[str, dict[str, Any]], header: str) -> str:
    lines = [f"# {line}" if line else "#" for line in header.splitlines()] + [""]
    for name, var in variants.items():
        lines.append(f"[variant.{name}]")
        for k, v in var.items():
            if not isinstance(v, dict):
                lines.append(f"{k} = {_toml_value(v)}")
        for k, v in var.items():
            if isinstance(v, dict):
                lines.append(f"{k} = {{ " + ", ".join(f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()) + " }")
        lines.append("")
    text = "\n".join(lines)
    tomllib.loads(text)  # what we write must read back
    return text


def fragment_name(spec: TuneSpec) -> str:
    return f"study_fragment{spec.suffix}.toml"


def write_design(specs: tuple[TuneSpec, ...], out: Path, chosen: dict[str, tuple[Row, str]]) -> dict[str, dict[str, Any]]:
    """Every law's chosen design in one tuned.toml (their variants' names differ by law), and a
    study fragment per law."""
    variants: dict[str, dict[str, Any]] = {}
    header = []
    for spec in specs:
        if spec.law not in chosen:
            continue
        row, why = chosen[spec.law]
        variants.update(tuned_variants(spec, row.values))
        header.append(f"{spec.law.upper()}: trial {row.number} ({why}).")
    names = ",".join(variants)
    text = (f"The designs chosen by `heli2dof tune {specs[0].path.name}`.\n" + "\n".join(header) + "\n"
            f"Use them with: heli2dof scenarios --scenario-file {out / TUNED} --variants {names}")
    _write(out / TUNED, toml_text(variants, text))
    for spec in specs:
        if spec.law not in chosen:
            continue
        frag = (f"# Paste into a study spec to study the tuned {spec.law.upper()} design (heli2dof study SPEC.toml).\n"
                f"laws = [{_toml_value(spec.law)}]\n"
                f"scenario_file = {_toml_value(str((out / TUNED).resolve()))}\n"
                f"variant = {_toml_value(spec.tuned_variant)}\n")
        tomllib.loads(frag)
        _write(out / fragment_name(spec), frag)
    return variants


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


COLOURS = {"srasmc": ("tab:blue", "tab:orange", "tab:red"), "smc": ("tab:purple", "tab:green", "tab:brown")}


def pareto_figure(specs: tuple[TuneSpec, ...], rows_by: dict[str, list[Row]], refs: dict[str, Score],
                  chosen: dict[str, tuple[Row, str]], path: Path) -> None:
    """Every law's trials and front on one pair of axes, with its paper's gains and its choice."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..scenarios.figures import write_png

    fig, ax = plt.subplots(figsize=(10.5, 5.6))
    bad = [r for rs in rows_by.values() for r in rs if not r.feasible and r.diverged == 0]
    if bad:
        ax.scatter([r.tracking for r in bad], [r.smoothness for r in bad], s=8, c="0.8",
                   label=f"infeasible ({len(bad)}: saturation or peak limit)")
    for spec in specs:
        rs = rows_by.get(spec.law, [])
        trials_c, front_c, pick_c = COLOURS[spec.law]
        name = spec.law.upper()
        feas = [r for r in rs if r.feasible]
        if feas:
            ax.scatter([r.tracking for r in feas], [r.smoothness for r in feas], s=10, c=trials_c, alpha=0.35,
                       label=f"{name}: feasible trials ({len(feas)})")
        front = pareto(rs)
        if front:
            ax.plot([r.tracking for r in front], [r.smoothness for r in front], "-o", c=front_c, ms=4,
                    label=f"{name}: Pareto front ({len(front)})")
        ref = refs.get(spec.law)
        if ref is not None and ref.diverged == 0:
            ax.scatter([ref.tracking], [ref.smoothness], marker="s" if spec.law == "srasmc" else "D", s=70, c="k",
                       zorder=5, label=f"{name}: the paper's gains (the base runs' own settings)")
        if spec.law in chosen:
            row = chosen[spec.law][0]
            ax.scatter([row.tracking], [row.smoothness], marker="*", s=240, c=pick_c, edgecolors="k", zorder=6,
                       label=f"{name}: chosen (trial {row.number})")
    spec = specs[0]
    ax.axvline(spec.bound, ls="--", c="k", lw=1, label=f"{spec.bound:g} % bound")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"worst {spec.tracking.replace('_', ' ')} after the move over the base runs [%]")
    ax.set_ylabel(f"worst {spec.smoothness.replace('_', ' ')} over the base runs [V]")
    n = sum(len(v) for v in rows_by.values())
    ax.set_title(f"{spec.title}: {', '.join(s.law.upper() for s in specs)}, {n} trials", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    write_png(fig, path)
    plt.close(fig)
