"""An identification from its checked spec to its results, on Dask: the multi-start fits and the
parametric-bootstrap refits are tasks on the workers (each opens the plant FMU from the study
engine's shipment and replays its windows in Rust); the statistics, the validation and the
report are on the client.

The parametric bootstrap: each replicate is the fitted model's own replay of every window,
read through the records' encoders (the plant FMU's rule, on a grid of random phase) with
Gaussian noise at the level the residuals leave after the encoders' rounding, and fitted again
from the estimate. The replicates' mean minus the estimate is the estimator's bias (an encoder
that reads the last count passed biases the weak terms of eq. 1 by several %), which is taken
off; their spread, with the t quantile of the replicates' count, is the interval."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .fit import Fit, coarse, fit, open_replay, refine
from .model import Layout, Problem, first_guess, layout
from .record import encoder
from .spec import IdentifySpec
from .stats import COMBINATIONS, Stats, analyse

Say = Callable[[str], None]


@dataclass(frozen=True)
class Result:
    spec: IdentifySpec
    layout: Layout
    fits: tuple[Fit, ...]  # every start, best first
    best: Fit
    stats: Stats
    nominal: dict[str, float]
    boot: np.ndarray  # replicates x parameters (empty without a bootstrap)
    corrected: np.ndarray  # the estimates, bias taken off (the estimates without a bootstrap)
    half95: np.ndarray  # of `corrected`; NaN where not identifiable
    combo_boot: np.ndarray  # replicates x combinations
    validation: dict[str, tuple[float, float, float, float]]  # experiment -> RMS, worst per channel [rad]
    fit_quality: dict[str, tuple[float, float, float, float]]
    simulated: dict[str, list[tuple[int, np.ndarray, np.ndarray]]]  # experiment -> (first sample, theta, psi)
    seconds: float


def starts(lay: Layout, n: int, seed: int) -> list[np.ndarray]:
    """The spec's start, and n - 1 more: a Latin hypercube over the parameters' bounds (scipy's
    qmc), each window's start state from its record."""
    from scipy.stats import qmc

    x0 = first_guess(lay)
    out = [x0]
    if n > 1 and lay.n_params:
        u = qmc.LatinHypercube(d=lay.n_params, seed=seed).random(n - 1)
        for row in u:
            x = x0.copy()
            for j, p in enumerate(lay.params):
                x[j] = (p.lo + row[j] * (p.hi - p.lo)) / p.scale
            out.append(x)
    return out


def _plugin_plant(plugin_name: str) -> Path:
    from distributed import get_worker

    plugin = get_worker().plugins[plugin_name]
    if plugin.dir is None:  # type: ignore[attr-defined]
        plugin.setup()  # type: ignore[attr-defined]
    return Path(plugin.dir) / "Heli2DofPlant.fmu"  # type: ignore[attr-defined]


def start_task(plugin_name: str, lay: Layout, nominal: dict[str, float], x0: np.ndarray) -> Fit:
    """One start's first pass, on a worker."""
    return coarse(_plugin_plant(plugin_name), lay, nominal, x0)


def refine_task(plugin_name: str, lay: Layout, nominal: dict[str, float], first: Fit) -> Fit:
    """The best start's second pass, on a worker."""
    return refine(_plugin_plant(plugin_name), lay, nominal, first)


def replicate(lay: Layout, problem: Problem, x: np.ndarray, counts: tuple[int, int], rng: np.random.Generator) -> Layout:
    """The layout with its records' angles replaced by the model's replay at `x`, read through
    the encoders (random grid phase) with the residuals' noise left after the rounding."""
    sims = problem.simulated(x)
    qs = [2 * math.pi / c if c > 0 else 0.0 for c in counts]
    noise = [math.sqrt(max(0.0, s * s - q * q / 12)) for s, q in zip(lay.sigma, qs)]
    exps = []
    for i, e in enumerate(lay.experiments):
        ang = [e.record.theta.copy(), e.record.psi.copy()]
        phase = [float(rng.uniform(0, q)) for q in qs]
        for w, win in enumerate(lay.windows):
            if win.experiment != i:
                continue
            sim = sims[w]
            if sim is None:
                continue
            for ch in range(2):
                a = sim[ch]
                read = encoder(a, counts[ch], phase[ch]) if counts[ch] > 0 else a
                ang[ch][win.start:win.stop] = read + noise[ch] * rng.standard_normal(len(a))
        exps.append(replace(e, record=replace(e.record, theta=ang[0], psi=ang[1])))
    return replace(lay, experiments=tuple(exps))


def replicate_task(plugin_name: str, lay: Layout, nominal: dict[str, float], x: np.ndarray, counts: tuple[int, int],
                   seed: int) -> np.ndarray:
    """One bootstrap replicate, made and fitted on a worker: its parameters."""
    plant = _plugin_plant(plugin_name)
    replay = open_replay(plant, lay)
    rep = replicate(lay, Problem(lay, replay, nominal), x, counts, np.random.default_rng(seed))
    return fit(plant, rep, nominal, x, replay=replay).x[:lay.n_params]


def quality(problem: Problem, x: np.ndarray) -> tuple[dict[str, tuple[float, float, float, float]],
                                                     dict[str, list[tuple[int, np.ndarray, np.ndarray]]]]:
    """Per experiment: the RMS and worst residual of theta and psi [rad], and the windows' replays."""
    lay = problem.lay
    sims = problem.simulated(x)
    q: dict[str, tuple[float, float, float, float]] = {}
    traces: dict[str, list[tuple[int, np.ndarray, np.ndarray]]] = {}
    for i, e in enumerate(lay.experiments):
        res: list[list[np.ndarray]] = [[], []]
        for w, win in enumerate(lay.windows):
            if win.experiment != i or sims[w] is None:
                continue
            th, ps = sims[w]  # type: ignore[misc]
            traces.setdefault(e.record.name, []).append((win.start, th, ps))
            res[0].append(e.record.theta[win.start:win.stop] - th)
            res[1].append(e.record.psi[win.start:win.stop] - ps)
        if res[0]:
            a, b = np.concatenate(res[0]), np.concatenate(res[1])
            q[e.record.name] = (float(np.sqrt(np.mean(a**2))), float(np.max(np.abs(a))),
                                float(np.sqrt(np.mean(b**2))), float(np.max(np.abs(b))))
    return q, traces


def held_layout(spec: IdentifySpec, lay: Layout, values: dict[str, float], experiments: tuple[Any, ...]) -> Layout:
    """A layout of `experiments` with every parameter held at `values` (per-experiment ones at
    their mean over the fitted experiments): only the windows' starts are fitted."""
    shared: dict[str, list[float]] = {}
    for p in lay.params:
        shared.setdefault(p.name, []).append(values[p.label])
    fixed = {**spec.fixed, **{k: float(np.mean(v)) for k, v in shared.items()}}
    base = layout(replace(spec, estimate=()), experiments, lay.sigma)
    return replace(base, params=(), fixed=fixed)


def identify(spec: IdentifySpec, plant_fmu: Path, nominal: dict[str, float], cluster: Any, ship: Any, say: Say) -> Result:
    from distributed import as_completed

    t0 = time.time()
    lay = layout(spec, spec.fitted)
    xs = starts(lay, spec.starts, spec.seed)
    say(f"fit: {len(xs)} start{'s' if len(xs) > 1 else ''}, {len(lay.windows)} windows of {spec.window:g} s, "
        f"{lay.n_params} parameters and {lay.n - lay.n_params - len(lay.held)} start values")
    futures = [cluster.client.submit(start_task, ship.name, lay, nominal, x, pure=False, retries=1) for x in xs]
    fits: list[Fit] = []
    for k, f in enumerate(as_completed(futures), 1):
        fits.append(f.result())
        f_ = fits[-1]
        say(f"fit: start {k}/{len(xs)}, first pass done, residual levels {1e3 * f_.sigma[0]:.4g} and "
            f"{1e3 * f_.sigma[1]:.4g} mrad ({f_.nfev} evaluations)")
    # A start's score is its first pass's residual levels, which the second pass keeps: the
    # ranking is known now, and only the best start is worth the second pass over every sample
    # (on the example, refining a start stuck at 30 times the best's levels took 50 s).
    fits.sort(key=lambda f: f.score)
    say("fit: the best start's second pass, every sample weighted by its levels")
    best = cluster.client.submit(refine_task, ship.name, lay, nominal, fits[0], pure=False, retries=1).result()
    fits[0] = best
    x = best.x
    lay_s = replace(lay, sigma=best.sigma)
    replay = open_replay(plant_fmu, lay_s)
    problem = Problem(lay_s, replay, nominal)
    r = problem.residuals(x)
    J = problem.jacobian(x, r)
    stats = analyse(lay_s, x, r, J, problem.window_slices(), nominal)
    boot = np.empty((0, lay.n_params))
    if spec.bootstrap:
        say(f"bootstrap: {spec.bootstrap} parametric replicates (the encoders' bias and the intervals)")
        rng = np.random.default_rng(spec.seed)
        seeds = rng.integers(0, 2**31, size=spec.bootstrap)
        futs = [cluster.client.submit(replicate_task, ship.name, lay_s, nominal, x, spec.counts, int(s), pure=False, retries=1)
                for s in seeds]
        rows = []
        for k, f in enumerate(as_completed(futs), 1):
            rows.append(f.result())
            say(f"bootstrap: replicate {k}/{spec.bootstrap} fitted")
        scale = np.array([p.scale for p in lay.params])
        boot = np.array(rows) * scale
    corrected, half = correct(stats, boot)
    combo_boot = combination_rows(lay_s, boot, nominal)
    fq, traces = quality(problem, x)
    val: dict[str, tuple[float, float, float, float]] = {}
    if spec.validated:
        say(f"validation: {len(spec.validated)} experiment{'s' if len(spec.validated) > 1 else ''}, the windows' starts "
            "fitted with the parameters held")
        est = dict(zip(stats.labels, corrected))
        vl = held_layout(spec, lay_s, est, spec.validated)
        vrep = open_replay(plant_fmu, vl)
        vfit = fit(plant_fmu, vl, nominal, first_guess(vl), replay=vrep)
        vq, vtr = quality(Problem(replace(vl, sigma=vfit.sigma), vrep, nominal), vfit.x)
        val = vq
        traces.update(vtr)
    return Result(spec, lay_s, tuple(fits), best, stats, nominal, boot, corrected, half, combo_boot, val, fq, traces,
                  time.time() - t0)


def t_quantile(dof: int) -> float:
    from scipy.stats import t

    return float(t.ppf(0.975, dof))


def correct(stats: Stats, boot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The estimates with the bootstrap's bias taken off and their 95 % half-widths (the
    cluster-robust ones without a bootstrap); NaN where not identifiable."""
    if len(boot) < 2:
        return stats.values.copy(), stats.half95.copy()
    b = len(boot)
    bias = boot.mean(axis=0) - stats.values
    sd = boot.std(axis=0, ddof=1)
    corrected = np.where(stats.identifiable, stats.values - bias, stats.values)
    half = np.where(stats.identifiable, t_quantile(b - 1) * sd * math.sqrt(1 + 1 / b), np.nan)
    return corrected, half


def combination_rows(lay: Layout, boot: np.ndarray, nominal: dict[str, float]) -> np.ndarray:
    """Each replicate's value of every ratio of eq. (1) (NaN where a ratio involves a parameter
    estimated per experiment only)."""
    out = np.full((len(boot), len(COMBINATIONS)), np.nan)
    for i, row in enumerate(boot):
        p = {**nominal, **{k: float(v) for k, v in lay.fixed.items() if isinstance(v, (int, float))}}
        p.update({q.name: float(v) for q, v in zip(lay.params, row) if q.experiment is None})
        for j, (_n, (_u, f)) in enumerate(COMBINATIONS.items()):
            out[i, j] = f(p)
    return out


def values_by_name(res: Result) -> dict[str, float]:
    """The plant's values a calibrated run takes: fixed, then the corrected estimates
    (per-experiment ones at their mean)."""
    per: dict[str, list[float]] = {}
    for p, v in zip(res.layout.params, res.corrected):
        per.setdefault(p.name, []).append(float(v))
    out = {k: v for k, v in res.spec.fixed.items()}
    out.update({k: float(np.mean(v)) for k, v in per.items()})
    return out

