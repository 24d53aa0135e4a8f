"""What one candidate is: its closed-loop runs (every base run on the nominal plant and on each
uncertainty sample) and the objectives and constraints its runs' metrics give."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..study.engines import METRIC_COLUMNS
from .spec import TuneSpec

# What a run that did not finish (diverged, or refused by the FMU) scores: worse than any
# finished run, finite so that the optimizer can still rank it.
PENALTY_ERROR = 1e4
PENALTY_SMOOTHNESS = 1e7


def plant_samples(spec: TuneSpec) -> np.ndarray:
    """Scale factors (samples, parameters): the nominal plant first, then a Latin hypercube of
    `uncertainty.n` samples in 1 +- radius (the same spec always gives the same samples)."""
    from scipy.stats import qmc

    d = len(spec.uncertainty_parameters)
    rows = [np.ones(d)]
    if spec.uncertainty_n:
        u = qmc.LatinHypercube(d=d, seed=np.random.default_rng(spec.seed)).random(spec.uncertainty_n)
        rows += list(1.0 + spec.uncertainty_radius * (2.0 * u - 1.0))
    return np.asarray(rows)


def controller_values(spec: TuneSpec, values: dict[str, Any]) -> dict[str, Any]:
    """A candidate's values per controller parameter (a tied dimension sets all of its own)."""
    out: dict[str, Any] = {}
    for p in spec.params:
        v = values[p.name]
        for name in p.parameters:
            out[name] = bool(v) if p.kind == "bool" else float(v)
    return out


def candidate_runs(spec: TuneSpec, values: dict[str, Any], samples: np.ndarray) -> list[dict[str, Any]]:
    """The runs that judge a candidate, as the study engines take them."""
    ctrl = controller_values(spec, values)
    out = []
    for b in spec.base:
        for row in samples:
            scale = dict(b.plant_scale)
            plant = dict(b.plant)
            for name, f in zip(spec.uncertainty_parameters, row):
                if name in plant:
                    plant[name] = float(plant[name]) * float(f)
                else:
                    scale[name] = scale.get(name, 1.0) * float(f)
            out.append({"law": spec.law, "step": b.step, "stop_time": b.stop_time, "plant": plant,
                        "plant_scale": scale, "controller": {**b.controller, **ctrl}})
    return out


@dataclass(frozen=True)
class Score:
    """A candidate's objectives (to minimise), its constraint values (feasible when all <= 0)
    and the worst of each metric over its runs."""

    tracking: float
    smoothness: float
    constraints: tuple[float, ...]
    diverged: int
    worst_error: float
    worst_smoothness: float
    worst_saturated: float
    worst_peak: float
    message: str

    @property
    def feasible(self) -> bool:
        return all(c <= 0.0 for c in self.constraints)

    @property
    def objectives(self) -> tuple[float, float]:
        return (self.tracking, self.smoothness)


def score(spec: TuneSpec, rows: list[tuple[str, str, list[float]]]) -> Score:
    col = {c: i for i, c in enumerate(METRIC_COLUMNS)}
    ok = [r for r in rows if r[0] == "ok" and r[2][col["bounded"]] == 1.0]
    diverged = len(rows) - len(ok)

    def worst(name: str) -> float:
        vals = [r[2][col[name]] for r in ok]
        vals = [v for v in vals if not math.isnan(v)]
        return max(vals) if vals else math.nan

    err, smooth = worst(spec.tracking_column), worst(spec.smoothness_column)
    sat, peak = worst("saturated_fraction"), worst("peak_voltage_V")
    tracking = PENALTY_ERROR if diverged or math.isnan(err) else err
    smoothness = PENALTY_SMOOTHNESS if diverged or math.isnan(smooth) else smooth
    cons = [float(diverged) if spec.bounded else 0.0,
            (0.0 if math.isnan(sat) else sat) - spec.max_time_saturated if math.isfinite(spec.max_time_saturated) else 0.0,
            (0.0 if math.isnan(peak) else peak) - spec.max_peak_voltage if math.isfinite(spec.max_peak_voltage) else 0.0]
    first_bad = next((r[1] for r in rows if r[0] != "ok"), "")
    return Score(tracking, smoothness, tuple(cons), diverged, err, smooth, sat, peak, first_bad)
