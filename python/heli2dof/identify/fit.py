"""One fit of a layout: `scipy.optimize.least_squares` (dogbox: a rectangular trust region within the bounds of the
spec, the Jacobian of `Problem.jacobian`), in two passes: the first with a nominal noise level
per channel, the second from its optimum with each channel weighted by its own residual level
(so that neither angle dominates by its units, and the covariance is in units of the data)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .model import Layout, Problem, bounds, noise_levels

MAX_NFEV = 100
# The first pass fits every COARSE_STRIDE-th sample: most of its iterations are far from the
# optimum, where a quarter of the data points the same way at a sixteenth of the solver's cost.
COARSE_STRIDE = 4
# The noise level never taken below this [rad] (a perfect record would divide by zero).
SIGMA_FLOOR = 1e-6


@dataclass(frozen=True)
class Fit:
    x: np.ndarray
    cost: float
    nfev: int
    status: int
    message: str
    sigma: tuple[float, float]
    failures: int
    # False for a start left at its first pass: it ranked below the best, which alone is refined.
    refined: bool = True

    @property
    def score(self) -> float:
        """What tells starts apart: each fit weights the channels by its own residual levels, so
        its cost is about half the residuals' count whatever the fit; with the levels estimated,
        the likelihood is maximised by the least product of the two channels' levels."""
        return float(np.log(self.sigma[0]) + np.log(self.sigma[1]))


def coarse_rows(lay: Layout) -> np.ndarray:
    """Which of the fit's residuals the coarse pass keeps (for a bootstrap's weights)."""
    out, k = [], 0
    for w in lay.windows:
        n = lay.n_samples(w)
        for ch in range(2):
            out.append(k + ch * n + np.arange(0, n, COARSE_STRIDE))
        k += 2 * n
    return np.concatenate(out)


def open_replay(plant_fmu: Path, lay: Layout) -> Any:
    import heli2dof_native

    wins = []
    for w in lay.windows:
        rec = lay.experiments[w.experiment].record
        sl = slice(w.start, w.stop)
        wins.append((rec.time[sl].tolist(), rec.vp[sl].tolist(), rec.vy[sl].tolist()))
    return heli2dof_native.Replay(str(plant_fmu), wins)


def solve(problem: Problem, x0: np.ndarray, weights: np.ndarray | None = None, max_nfev: int = MAX_NFEV) -> Any:
    """least_squares on `problem` from `x0`; `weights` (one per residual) for a bootstrap."""
    from scipy.optimize import least_squares

    lo, hi = bounds(problem.lay)
    x0 = np.clip(x0, lo, hi)
    cache: dict[str, Any] = {}

    def fun(x: np.ndarray) -> np.ndarray:
        r = problem.residuals(x)
        cache["x"], cache["r"] = x.copy(), r
        return r if weights is None else r * weights

    def jac(x: np.ndarray) -> np.ndarray:
        r0 = cache["r"] if "x" in cache and np.array_equal(cache["x"], x) else None
        J = problem.jacobian(x, r0)
        return J if weights is None else J * weights[:, None]

    # dogbox, a rectangular trust region within the bounds: on the example it reaches the optimum
    # in a quarter of the Jacobians of the trust-region-reflective method. It can stall along a
    # nearly flat direction (a dead band that one record barely crosses, fitted per experiment):
    # such a fit ends on its evaluation budget, and the report's table of starts says so.
    return least_squares(fun, x0, jac=jac, bounds=(lo, hi), method="dogbox", x_scale=1.0, max_nfev=max_nfev,
                         xtol=1e-8, ftol=1e-8, gtol=1e-8)


def coarse(plant_fmu: Path, lay: Layout, nominal: dict[str, float], x0: np.ndarray, weights: np.ndarray | None = None,
           replay: Any = None) -> Fit:
    """The first pass from `x0`: every COARSE_STRIDE-th sample at a nominal level per channel. Its
    residual levels are the fit's `sigma` (the second pass weights by them and keeps them), so a
    start's score is known here, before it is refined."""
    replay = replay if replay is not None else open_replay(plant_fmu, lay)
    lay_c = replace(lay, stride=COARSE_STRIDE)
    p = Problem(lay_c, replay, nominal)
    first = solve(p, x0, None if weights is None else weights[coarse_rows(lay)])
    sig = noise_levels(lay_c, p.residuals(first.x), p.window_slices())
    return Fit(first.x, float(first.cost), int(first.nfev), int(first.status), str(first.message),
               (max(sig[0], SIGMA_FLOOR), max(sig[1], SIGMA_FLOOR)), p.failures, refined=False)


def refine(plant_fmu: Path, lay: Layout, nominal: dict[str, float], first: Fit, weights: np.ndarray | None = None,
           replay: Any = None) -> Fit:
    """The second pass from a first pass's optimum: every sample, each channel weighted by the first
    pass's residual level."""
    replay = replay if replay is not None else open_replay(plant_fmu, lay)
    p2 = Problem(replace(lay, sigma=first.sigma), replay, nominal)
    second = solve(p2, first.x, weights)
    return Fit(second.x, float(second.cost), first.nfev + int(second.nfev), int(second.status), str(second.message),
               first.sigma, first.failures + p2.failures)


def fit(plant_fmu: Path, lay: Layout, nominal: dict[str, float], x0: np.ndarray, weights: np.ndarray | None = None,
        replay: Any = None) -> Fit:
    """Both passes from `x0`."""
    replay = replay if replay is not None else open_replay(plant_fmu, lay)
    return refine(plant_fmu, lay, nominal, coarse(plant_fmu, lay, nominal, x0, weights, replay), weights, replay)
