"""What the data determine, at the optimum: the parameters' covariance from the Jacobian, the
directions the data cannot see, and the combinations of eq. (1) they do determine.

- The windows' start states are nuisance values: each window's own four columns are projected out
  of its rows (the Schur complement of the Fisher matrix, window by window), which leaves the
  reduced Jacobian `Jr` of the parameters alone.
- `Jr` is taken per relative change of each parameter (d r / d ln p, or per unit of the spec's
  scale for a parameter at 0), so that its singular vectors read as "these parameters scaled
  together". A singular value below NULL_RATIO times the largest is a direction the data do not
  determine at all (eq. 1 from angles and voltages fixes only ratios to the inertias: scaling the
  mass, the inertias, the dampings and the thrust gains together changes nothing).
- A parameter that moves along such a direction gets no interval: it is reported as not
  identifiable, with the direction, and the fix (hold one of its parameters). The covariance of
  the rest is the pseudo-inverse over the determined subspace, which is their covariance with the
  undetermined direction held at its estimate.
- A combination (a ratio of eq. 1) whose gradient has no component along an undetermined
  direction is determined; its interval is by the delta method.

The residuals are not independent in time: an encoder's rounding error stays the same while the
beam holds still, and any model error is smooth. The covariance is therefore the cluster-robust
sandwich (Liang and Zeger, 1986) with the windows as clusters: it allows any correlation within
a window and assumes none between windows; an interval from the plain inverse of the Fisher
matrix would be several times too narrow on encoder data. The window bootstrap (fit.bootstrap)
is the check on it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .model import Layout

# A singular value of the relative reduced Jacobian below this fraction of the largest is a
# direction the data do not determine. Forward differences leave exact invariances at about
# 1e-8 of the largest; the weakest determined direction of the shipped example is at 1e-3.
NULL_RATIO = 1e-6
# A parameter is not identifiable when an undetermined direction moves it by more than this
# (the directions are unit vectors of relative changes).
IN_NULL = 0.05
Z95 = 1.959963984540054


def _pitch_inertia(p: dict[str, float]) -> float:
    return p["Jp"] + p["m"] * p["l"] ** 2


# The ratios eq. (1) is made of: what angles and voltages can determine.
COMBINATIONS: dict[str, tuple[str, Callable[[dict[str, float]], float]]] = {
    "Kpp/(Jp+m l^2)": ("1/(V s^2)", lambda p: p["Kpp"] / _pitch_inertia(p)),
    "Kpy/(Jp+m l^2)": ("1/(V s^2)", lambda p: p["Kpy"] / _pitch_inertia(p)),
    "m g l/(Jp+m l^2)": ("1/s^2", lambda p: p["m"] * p["g"] * p["l"] / _pitch_inertia(p)),
    "Dp/(Jp+m l^2)": ("1/s", lambda p: p["Dp"] / _pitch_inertia(p)),
    "m l^2/(Jp+m l^2)": ("1", lambda p: p["m"] * p["l"] ** 2 / _pitch_inertia(p)),
    "Kyp/Jy": ("1/(V s^2)", lambda p: p["Kyp"] / p["Jy"]),
    "Kyy/Jy": ("1/(V s^2)", lambda p: p["Kyy"] / p["Jy"]),
    "Dy/Jy": ("1/s", lambda p: p["Dy"] / p["Jy"]),
    "m l^2/Jy": ("1", lambda p: p["m"] * p["l"] ** 2 / p["Jy"]),
}


@dataclass(frozen=True)
class Direction:
    """An undetermined direction: relative changes per parameter label (a unit vector)."""

    ratio: float
    weights: dict[str, float]


@dataclass(frozen=True)
class Combination:
    name: str
    unit: str
    value: float
    half95: float | None  # None: not determined


@dataclass(frozen=True)
class Stats:
    labels: tuple[str, ...]
    values: np.ndarray
    identifiable: np.ndarray  # bool per parameter
    half95: np.ndarray  # NaN where not identifiable
    correlation: np.ndarray  # NaN rows/columns where not identifiable
    singular: np.ndarray  # relative, largest first
    null: tuple[Direction, ...]
    combinations: tuple[Combination, ...]
    dof: int
    sigma: tuple[float, float]


@dataclass(frozen=True)
class Subspace:
    """What a relative reduced Jacobian determines: its singular values over the largest, the
    determined directions (Vd, Sd) and the undetermined ones (Vn, `null`), and which parameters
    no undetermined direction moves."""

    ratio: np.ndarray
    Vd: np.ndarray
    Sd: np.ndarray
    Vn: np.ndarray
    null: tuple[Direction, ...]
    identifiable: np.ndarray


def subspace(Jr: np.ndarray, labels: tuple[str, ...]) -> Subspace:
    _U, S, Vt = np.linalg.svd(Jr, full_matrices=False)
    ratio = S / S[0] if S.size and S[0] > 0 else np.zeros_like(S)
    det = ratio >= NULL_RATIO
    V = Vt.T
    null = tuple(Direction(float(ratio[i]), {labels[j]: float(V[j, i]) for j in range(len(labels)) if abs(V[j, i]) >= 0.01})
                 for i in np.flatnonzero(~det))
    Vn = V[:, ~det]
    identifiable = np.linalg.norm(Vn, axis=1) < IN_NULL if Vn.size else np.ones(len(labels), dtype=bool)
    return Subspace(ratio, V[:, det], S[det], Vn, null, identifiable)


def relative_scale(lay: Layout, x: np.ndarray) -> np.ndarray:
    """Per parameter: the unit of its relative change (its value, or 1e-3 of its scale at 0)."""
    vals = np.array([x[j] * p.scale for j, p in enumerate(lay.params)])
    floor = np.array([1e-3 * p.scale for p in lay.params])
    return np.where(np.abs(vals) > floor, np.abs(vals), floor)


def reduced(lay: Layout, J: np.ndarray, slices: list[slice]) -> np.ndarray:
    """The parameters' columns with each window's own start columns projected out of its rows."""
    npar = lay.n_params
    out = np.empty((J.shape[0], npar))
    for w, sl in enumerate(slices):
        cols = [lay.start_index(w, c) for c in range(4) if lay.start_index(w, c) not in lay.held]
        A = J[sl, :npar]
        if cols:
            N = J[sl][:, cols]
            coef, *_ = np.linalg.lstsq(N, A, rcond=None)
            A = A - N @ coef
        out[sl] = A
    return out


def analyse(lay: Layout, x: np.ndarray, r: np.ndarray, J: np.ndarray, slices: list[slice],
            nominal: dict[str, float]) -> Stats:
    npar = lay.n_params
    n_free = npar + sum(1 for w in range(len(lay.windows)) for c in range(4) if lay.start_index(w, c) not in lay.held)
    dof = max(1, len(r) - n_free)
    rel = relative_scale(lay, x)
    unit = np.array([p.scale for p in lay.params])
    # d r / d x_j = d r / d p_j * scale_j; per relative change: * rel_j / scale_j.
    Jr = reduced(lay, J, slices) * (rel / unit)
    labels = tuple(p.label for p in lay.params)
    sub = subspace(Jr, labels)
    ratio, identifiable, null, Vn = sub.ratio, sub.identifiable, sub.null, sub.Vn
    Vd, Sd = sub.Vd, sub.Sd
    # Windows as clusters: A^+ B A^+ with A = Jr^T Jr over the determined subspace and B the sum
    # of each window's score (Jr_w^T r_w) outer itself.
    a_inv = (Vd / Sd**2) @ Vd.T
    scores = np.array([Jr[sl].T @ r[sl] for sl in slices])
    n_w = len(slices)
    # The small-sample factor of the cluster-robust estimator (Stata's, CR1).
    corr_f = n_w / max(1, n_w - 1) * (len(r) - 1) / dof
    cov_rel = corr_f * a_inv @ (scores.T @ scores) @ a_inv
    sd_rel = np.sqrt(np.clip(np.diag(cov_rel), 0, None))
    half = np.where(identifiable, Z95 * sd_rel * rel, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_rel / np.outer(sd_rel, sd_rel)
    corr[~identifiable, :] = np.nan
    corr[:, ~identifiable] = np.nan
    values = np.array([x[j] * p.scale for j, p in enumerate(lay.params)])
    combos = combinations(lay, values, rel, Vn, cov_rel, nominal)
    return Stats(labels, values, identifiable, half, corr, ratio, null, combos, dof, lay.sigma)


def combinations(lay: Layout, values: np.ndarray, rel: np.ndarray, Vn: np.ndarray, cov_rel: np.ndarray,
                 nominal: dict[str, float]) -> tuple[Combination, ...]:
    """The ratios of eq. (1) that involve an estimated, shared parameter: determined or not, and
    their intervals (delta method over relative changes)."""
    shared = [j for j, p in enumerate(lay.params) if p.experiment is None]
    base = {**nominal, **{k: float(v) for k, v in lay.fixed.items() if isinstance(v, (int, float))},
            **{lay.params[j].name: float(values[j]) for j in shared}}
    out = []
    for name, (unit, f) in COMBINATIONS.items():
        c0 = f(base)
        g = np.zeros(len(lay.params))
        for j in shared:
            h = 1e-6
            b = dict(base)
            b[lay.params[j].name] = base[lay.params[j].name] + h * rel[j]
            g[j] = (f(b) - c0) / h
        if not np.any(g != 0) or c0 == 0:
            continue
        along = float(np.linalg.norm(Vn.T @ g)) / float(np.linalg.norm(g)) if Vn.size else 0.0
        half = None if along >= 1e-3 else Z95 * float(np.sqrt(max(g @ cov_rel @ g, 0.0)))
        out.append(Combination(name, unit, c0, half))
    return tuple(out)
