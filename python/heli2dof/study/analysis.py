"""What a finished study says: counts per law, the uncertainty radius each law tolerates, and
Sobol indices (SALib) for a Saltelli design."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .spec import Spec

PASS_SHARE = 0.95
MIN_INSIDE = 20  # fewer samples than this inside a radius say too little about a 95 % share


def load_rows(out: Path) -> dict[str, np.ndarray]:
    """Every row of the dataset, in run order."""
    import pyarrow.parquet as pq

    t = pq.read_table(out / "runs").sort_by("run")
    return {name: t.column(name).to_numpy(zero_copy_only=False) for name in t.column_names}


def law_rows(rows: dict[str, np.ndarray], law: str) -> dict[str, np.ndarray]:
    keep = rows["law"] == law
    return {k: v[keep] for k, v in rows.items()}


@dataclass(frozen=True)
class Counts:
    runs: int
    ok: int
    diverged: int
    error: int
    passed: int

    @property
    def share(self) -> float:
        return self.passed / self.runs if self.runs else float("nan")


def counts(r: dict[str, np.ndarray]) -> Counts:
    st = r["status"]
    return Counts(len(st), int(np.sum(st == "ok")), int(np.sum(st == "diverged")), int(np.sum(st == "error")),
                  int(np.sum(r["passed"])))


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson interval of a share k/n."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return float(max(0.0, c - h)), float(min(1.0, c + h))


@dataclass(frozen=True)
class RadiusRow:
    radius: float
    inside: int
    passed: int

    @property
    def share(self) -> float:
        return self.passed / self.inside if self.inside else float("nan")


@dataclass(frozen=True)
class Headline:
    nearest_failure: float | None  # the smallest radius of a failing sample (None: none failed)
    largest: float  # the largest radius whose box the samples cover
    all_pass: float  # the largest evaluated radius within which every sample passes
    share_pass: float | None  # the largest evaluated radius within which >= 95 % pass (None: not even the first)
    table: list[RadiusRow]


def covered(spec: Spec) -> float:
    """The largest radius whose whole box lies inside every quantity's range: beyond it the
    samples within a radius no longer cover the box, and a share of them says nothing of it."""
    return min(min(1.0 - q.low, q.high - 1.0) for q in spec.quantities)


def evaluation_radii(spec: Spec, radius: np.ndarray) -> np.ndarray:
    if spec.radii:
        return np.asarray(spec.radii)
    top = covered(spec)
    uniq = np.unique(np.round(radius[np.isfinite(radius)], 12))
    uniq = uniq[(uniq > 0) & (uniq <= top + 1e-12)]
    if len(uniq) <= 40:
        return uniq
    return np.linspace(top / 12, top, 12)


def headline(spec: Spec, r: dict[str, np.ndarray]) -> Headline | None:
    """Radii from the samples themselves: a sample's radius is its largest |factor - 1|, and the
    samples within a radius are a uniform sample of that box (for a uniform or nested design;
    for a grid, the grid points in the box)."""
    # Only a grid or nested boxes sample every radius; a design spread over the whole box (Sobol,
    # Saltelli, one box) leaves the small radii empty in more than a few dimensions.
    nested = spec.design == "grid" or bool(spec.radii)
    if not nested or not spec.all_scale or "radius" not in r or covered(spec) <= 0:
        return None
    rad, ok = r["radius"], r["passed"]
    fail = rad[~ok]
    nearest = float(fail.min()) if len(fail) else None
    table = []
    for e in evaluation_radii(spec, rad):
        inside = rad <= e + 1e-12
        table.append(RadiusRow(float(e), int(inside.sum()), int(ok[inside].sum())))
    all_pass = 0.0
    for row in table:
        if not row.inside or row.passed < row.inside:
            break
        all_pass = row.radius
    share: float | None = None
    for row in table:
        if row.inside < MIN_INSIDE:
            continue
        if row.share < PASS_SHARE:
            break
        share = row.radius
    if not table:
        return None
    return Headline(nearest, min(float(np.max(rad)), covered(spec)), all_pass, share, table)


@dataclass(frozen=True)
class Sobol:
    names: list[str]
    s1: np.ndarray
    s1_conf: np.ndarray
    st: np.ndarray
    st_conf: np.ndarray
    replaced: int  # runs without the figure (diverged, failed), given the worst value seen


def sobol(spec: Spec, r: dict[str, np.ndarray]) -> Sobol | None:
    if spec.design != "saltelli":
        return None
    from SALib.analyze import sobol as salib_sobol

    from .design import saltelli_problem

    from .spec import METRICS

    y = np.asarray(r[METRICS[spec.sensitivity_metric][0]], dtype=float).copy()
    bad = ~np.isfinite(y)
    if bad.all():
        return None
    y[bad] = np.nanmax(y[~bad])
    if spec.sensitivity_log:
        y = np.log10(np.maximum(y, 1e-12))
    res: Any = salib_sobol.analyze(saltelli_problem(spec), y, calc_second_order=False, num_resamples=1000,
                                   conf_level=0.95, seed=spec.seed, print_to_console=False)
    return Sobol([q.name for q in spec.quantities], np.asarray(res["S1"]), np.asarray(res["S1_conf"]),
                 np.asarray(res["ST"]), np.asarray(res["ST_conf"]), int(bad.sum()))
