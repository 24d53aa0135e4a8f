"""The samples of a study: values of every quantity per sample, from the spec's design and seed
(the same spec always gives the same samples), and the closed-loop runs they make."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .spec import Quantity, Spec


@dataclass(frozen=True)
class Samples:
    values: np.ndarray  # (n, quantities): the quantity's own value (a factor, or absolute)
    level: np.ndarray  # (n,): the design radius the sample was drawn in (NaN without radii)

    @property
    def n(self) -> int:
        return int(self.values.shape[0])


def _unit(kind: str, n: int, d: int, seed: int) -> np.ndarray:
    from scipy.stats import qmc

    if kind == "random":
        return np.random.default_rng(seed).random((n, d))
    if kind == "lhs":
        return qmc.LatinHypercube(d=d, seed=np.random.default_rng(seed)).random(n)
    if kind == "sobol":
        return qmc.Sobol(d=d, scramble=True, seed=np.random.default_rng(seed)).random_base2(int(n).bit_length() - 1)
    raise ValueError(kind)


def _grid_axis(q: Quantity, levels: int) -> np.ndarray:
    if q.distribution == "loguniform":
        return np.geomspace(q.low, q.high, levels)
    return np.linspace(q.low, q.high, levels)


def saltelli_problem(spec: Spec) -> dict[str, Any]:
    """SALib's problem over the unit cube; the quantities' distributions map it to values."""
    return {"num_vars": len(spec.quantities), "names": [q.name for q in spec.quantities],
            "bounds": [[0.0, 1.0]] * len(spec.quantities)}


def samples(spec: Spec) -> Samples:
    qs = spec.quantities
    d = len(qs)
    if spec.design == "grid":
        axes = [_grid_axis(q, lv) for q, lv in zip(qs, spec.levels)]
        mesh = np.meshgrid(*axes, indexing="ij")
        vals = np.stack([m.ravel() for m in mesh], axis=1)
        return Samples(vals, np.full(len(vals), np.nan))
    if spec.design == "saltelli":
        from SALib.sample import sobol as salib_sobol

        u = salib_sobol.sample(saltelli_problem(spec), spec.n, calc_second_order=False, scramble=True,
                               seed=spec.seed)
        u = np.clip(u, 1e-12, 1 - 1e-12)  # a normal's ppf is infinite at 0 and 1
        return Samples(np.stack([q.ppf(u[:, i]) for i, q in enumerate(qs)], axis=1), np.full(len(u), np.nan))
    if spec.radii:
        per = [len(a) for a in np.array_split(np.arange(spec.n), len(spec.radii))]
        # One stream per radius, so that adding a radius leaves the others' samples as they were.
        parts = [1.0 + r * (2.0 * _unit(spec.design, m, d, spec.seed * 1000 + k) - 1.0)
                 for k, (r, m) in enumerate(zip(spec.radii, per))]
        level = np.repeat(np.asarray(spec.radii), per)
        return Samples(np.concatenate(parts), level)
    u = np.clip(_unit(spec.design, spec.n, d, spec.seed), 1e-12, 1 - 1e-12)
    return Samples(np.stack([q.ppf(u[:, i]) for i, q in enumerate(qs)], axis=1), np.full(spec.n, np.nan))


def radius(spec: Spec, values: np.ndarray) -> np.ndarray:
    """Each sample's uniform uncertainty radius: the largest |factor - 1| over its quantities
    (NaN unless every quantity is a scale factor about 1)."""
    if not spec.all_scale:
        return np.full(values.shape[0], np.nan)
    return np.max(np.abs(values - 1.0), axis=1)


def run_for(spec: Spec, law: str, row: np.ndarray) -> dict[str, Any]:
    """One run as both engines take it: the base run with the sample's values applied."""
    b = spec.base
    plant: dict[str, Any] = dict(b.plant)
    scale: dict[str, float] = dict(b.plant_scale)
    ctrl: dict[str, Any] = dict(b.controller)
    for q, v in zip(spec.quantities, row):
        v = float(v)
        for p, base in zip(q.parameters, q.bases):
            if q.fmu == "controller":
                ctrl[p] = base * v if q.kind == "scale" else v
            elif q.kind == "absolute":
                plant[p] = v
                scale.pop(p, None)
            elif p in plant:
                plant[p] = float(plant[p]) * v
            else:
                scale[p] = scale.get(p, 1.0) * v
    return {"law": law, "step": b.step, "stop_time": b.stop_time, "plant": plant, "plant_scale": scale,
            "controller": ctrl}
