"""The least-squares problem of an identification: multiple shooting over short windows.

The pitch axis is open-loop unstable about most operating points and the yaw axis integrates,
so a simulation of a whole record from its first sample drifts away from it for any parameters
but the true ones, and a fit of that error has no useful gradient. Each record is therefore cut
into windows (`fit.window` seconds); each window is replayed through the plant FMU from its own
start state, which the fit estimates with the parameters (four nuisance values per window: the
angles and the rates at its first sample; Bock's multiple shooting without the continuity
constraints, so the windows are independent and a poor window cannot pull its neighbours). The
motors' lag states at a window's start are not free: they are the record's voltages through the
lag (with the current `tau` estimates) from rest at the record's first sample, as the rig's own
motors filter them. The residuals are the recorded angles minus the replayed ones, per channel
over its noise level.

The Jacobian is by forward differences, computed in one batch of window replays in Rust
(`heli2dof_native.Replay`): a window's start state moves only that window, so the four start
components of every window are perturbed at once (a column group per component, not per
window), and a parameter estimated per experiment moves only its experiment's windows."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .spec import Experiment, IdentifySpec

START = ("theta0", "psi0", "dtheta0", "dpsi0")
# Nuisance scales [rad, rad, rad/s, rad/s]: the forward-difference steps and the first guesses'
# spread.
START_SCALE = np.array([0.1, 0.1, 0.5, 0.5])
# A window whose replay fails (the FMU refused the values or diverged) adds this residual per
# sample and channel: the fit goes on around it (a failed simulation must not end a fit).
FAILED_RESIDUAL = 1e3
MIN_TAU = 1e-6
# Forward-difference step per unit of the scaled parameter.
FD_STEP = 1e-6


@dataclass(frozen=True)
class Window:
    experiment: int  # index into Layout.experiments
    start: int  # first sample
    stop: int  # one past the last sample


@dataclass(frozen=True)
class Param:
    """One fitted dimension: a shared parameter, or a per-experiment one for one experiment."""

    name: str
    experiment: int | None  # None: shared by every experiment
    start: float
    lo: float
    hi: float
    scale: float

    @property
    def label(self) -> str:
        return self.name if self.experiment is None else f"{self.name}[{self.experiment}]"


@dataclass(frozen=True)
class Layout:
    """The vector the optimiser moves: the parameters (scaled by `Param.scale`), then four start
    values per window (in their units); the start values an experiment gives are held."""

    experiments: tuple[Experiment, ...]
    params: tuple[Param, ...]
    windows: tuple[Window, ...]
    fixed: dict[str, Any]
    sigma: tuple[float, float]
    held: dict[int, float] = field(default_factory=dict)  # index in the start block -> value
    # Residuals at every stride-th sample of a window (a coarse first pass; 1 for the fit itself).
    stride: int = 1

    def samples(self, w: Window) -> slice:
        return slice(w.start, w.stop, self.stride)

    def n_samples(self, w: Window) -> int:
        return len(range(w.start, w.stop, self.stride))

    @property
    def n_params(self) -> int:
        return len(self.params)

    @property
    def n(self) -> int:
        return self.n_params + 4 * len(self.windows)

    def start_index(self, w: int, c: int) -> int:
        return self.n_params + 4 * w + c


def layout(spec: IdentifySpec, experiments: tuple[Experiment, ...], sigma: tuple[float, float] = (1e-3, 1e-3)) -> Layout:
    params: list[Param] = []
    for e in spec.estimate:
        scale = max(abs(e.start), (e.hi - e.lo) / 10.0)
        if e.per_experiment:
            params += [Param(e.name, i, e.start, e.lo, e.hi, scale) for i in range(len(experiments))]
        else:
            params.append(Param(e.name, None, e.start, e.lo, e.hi, scale))
    windows: list[Window] = []
    for i, ex in enumerate(experiments):
        n = len(ex.record.time)
        per = max(10, int(round(spec.window / ex.record.dt)))
        k = 0
        while k + per <= n:
            # The last window takes the remainder when it is shorter than half a window.
            stop = n if n - (k + per) < per // 2 else k + per
            windows.append(Window(i, k, stop))
            k = stop
    held: dict[int, float] = {}
    first = {w.experiment: j for j, w in reversed(list(enumerate(windows)))}
    np_ = len(params)
    for i, ex in enumerate(experiments):
        for c, name in enumerate(START):
            if name in ex.initial and i in first:
                held[np_ + 4 * first[i] + c] = ex.initial[name]
    return Layout(experiments, tuple(params), tuple(windows), dict(spec.fixed), sigma, held)


def first_guess(lay: Layout) -> np.ndarray:
    """The spec's starts, and each window's start state from its record: the angles at its first
    sample, the rates from a straight line through its first 20 ms (at least 5 samples)."""
    x = np.empty(lay.n)
    for j, p in enumerate(lay.params):
        x[j] = p.start / p.scale
    for w, win in enumerate(lay.windows):
        rec = lay.experiments[win.experiment].record
        k = max(5, int(round(0.02 / rec.dt)))
        sl = slice(win.start, min(win.stop, win.start + k))
        t = rec.time[sl] - rec.time[win.start]
        rates = [np.polyfit(t, y[sl], 1)[0] for y in (rec.theta, rec.psi)]
        x[lay.start_index(w, 0):lay.start_index(w, 0) + 4] = [rec.theta[win.start], rec.psi[win.start], *rates]
    for i, v in lay.held.items():
        x[i] = v
    return x


def bounds(lay: Layout) -> tuple[np.ndarray, np.ndarray]:
    lo = np.full(lay.n, -np.inf)
    hi = np.full(lay.n, np.inf)
    for j, p in enumerate(lay.params):
        lo[j], hi[j] = p.lo / p.scale, p.hi / p.scale
    return lo, hi


def lag_states(rec: Any, tau: float, v_max: float, volts: np.ndarray) -> np.ndarray:
    """The motor's lag state at every sample: the clamped voltages, held between samples, through
    the exact first-order lag from rest (0 V) at the record's first sample."""
    w = np.zeros(len(volts))
    if tau <= 0:
        return w
    u = np.clip(volts, -v_max, v_max)
    a = np.exp(-np.diff(rec.time) / tau)
    acc = 0.0
    for k in range(len(u) - 1):
        acc = u[k] + (acc - u[k]) * a[k]
        w[k + 1] = acc
    return w


class Problem:
    """Residuals and Jacobian of a layout, through a `Replay` of its windows."""

    def __init__(self, lay: Layout, replay: Any, nominal: dict[str, float]) -> None:
        self.lay = lay
        self.replay = replay
        self.nominal = nominal  # the plant FMU's start values
        self.failures = 0
        self._lag_cache: dict[tuple[int, str, float, float], np.ndarray] = {}
        self.n_residuals = 2 * sum(lay.n_samples(w) for w in lay.windows)

    # --- values --------------------------------------------------------------------------
    def params_of(self, x: np.ndarray, experiment: int) -> dict[str, float]:
        """The plant's values for one experiment at `x`: fixed, then estimated."""
        out: dict[str, float] = {k: float(v) for k, v in self.lay.fixed.items() if isinstance(v, (int, float))}
        for j, p in enumerate(self.lay.params):
            if p.experiment is None or p.experiment == experiment:
                out[p.name] = float(x[j] * p.scale)
        for k in ("tau_p", "tau_y"):
            if k in out and out[k] < MIN_TAU:
                out[k] = 0.0
        return out

    def value(self, vals: dict[str, float], name: str) -> float:
        return float(vals.get(name, self.nominal[name]))

    def _lag(self, e: int, axis: str, tau: float, vmax: float) -> np.ndarray:
        key = (e, axis, tau, vmax)
        if key not in self._lag_cache:
            if len(self._lag_cache) > 64:
                self._lag_cache.clear()
            rec = self.lay.experiments[e].record
            self._lag_cache[key] = lag_states(rec, tau, vmax, rec.vp if axis == "p" else rec.vy)
        return self._lag_cache[key]

    def window_values(self, x: np.ndarray, w: int) -> dict[str, float]:
        win = self.lay.windows[w]
        vals = self.params_of(x, win.experiment)
        i = self.lay.start_index(w, 0)
        vals.update(zip(START, (float(v) for v in x[i:i + 4])))
        for axis, tau, vmax, name in (("p", "tau_p", "Vp_max", "Vp_lag0"), ("y", "tau_y", "Vy_max", "Vy_lag0")):
            t = self.value(vals, tau)
            if t > 0:
                vals[name] = float(self._lag(win.experiment, axis, t, self.value(vals, vmax))[win.start])
        return vals

    # --- residuals -----------------------------------------------------------------------
    def _residual(self, w: int, out: tuple[str, list[float], list[float]]) -> np.ndarray:
        win = self.lay.windows[w]
        msg, th, ps = out
        if msg or len(th) != win.stop - win.start or not (np.all(np.isfinite(th)) and np.all(np.isfinite(ps))):
            self.failures += 1
            return np.full(2 * self.lay.n_samples(win), FAILED_RESIDUAL)
        rec = self.lay.experiments[win.experiment].record
        st, sp = self.lay.sigma
        k = self.lay.stride
        sl = self.lay.samples(win)
        return np.concatenate([(np.asarray(th)[::k] - rec.theta[sl]) / st, (np.asarray(ps)[::k] - rec.psi[sl]) / sp])

    def residuals(self, x: np.ndarray) -> np.ndarray:
        jobs = [(w, self.window_values(x, w)) for w in range(len(self.lay.windows))]
        outs = self.replay.run(jobs)
        return np.concatenate([self._residual(w, o) for w, o in enumerate(outs)])

    def window_slices(self) -> list[slice]:
        out, k = [], 0
        for win in self.lay.windows:
            n = 2 * self.lay.n_samples(win)
            out.append(slice(k, k + n))
            k += n
        return out

    def simulated(self, x: np.ndarray) -> list[tuple[np.ndarray, np.ndarray] | None]:
        """Each window's replayed angles at `x` (None where the replay failed)."""
        outs = self.replay.run([(w, self.window_values(x, w)) for w in range(len(self.lay.windows))])
        return [None if o[0] else (np.asarray(o[1]), np.asarray(o[2])) for o in outs]

    def jacobian(self, x: np.ndarray, r0: np.ndarray | None = None) -> np.ndarray:
        """Forward differences, one batch of replays: each parameter moves its windows; each of
        the four start components moves every window at once (each only its own residuals).
        A sparse matrix: a window's rows have a value only in the parameters' columns and its own
        four (the solver's trust-region steps then cost iterations of LSMR, not an SVD)."""
        lay = self.lay
        if r0 is None:
            r0 = self.residuals(x)
        slices = self.window_slices()
        hi = bounds(lay)[1]
        jobs: list[tuple[int, dict[str, float]]] = []
        index: list[tuple[int, int, float]] = []  # (column, window, step)
        for j, p in enumerate(lay.params):
            h = FD_STEP * max(1.0, abs(x[j]))
            if x[j] + h > hi[j]:
                h = -h  # step back from an upper bound
            xp = x.copy()
            xp[j] += h
            for w, win in enumerate(lay.windows):
                if p.experiment is None or win.experiment == p.experiment:
                    jobs.append((w, self.window_values(xp, w)))
                    index.append((j, w, h))
        for c in range(4):
            h = FD_STEP * float(START_SCALE[c])
            xp = x.copy()
            cols = [(w, lay.start_index(w, c)) for w in range(len(lay.windows)) if lay.start_index(w, c) not in lay.held]
            for _, i in cols:
                xp[i] += h
            for w, i in cols:
                jobs.append((w, self.window_values(xp, w)))
                index.append((i, w, h))
        J = np.zeros((len(r0), lay.n))
        for (col, w, h), o in zip(index, self.replay.run(jobs)):
            sl = slices[w]
            J[sl, col] = (self._residual(w, o) - r0[sl]) / h
        return J


def noise_levels(lay: Layout, r: np.ndarray, slices: list[slice]) -> tuple[float, float]:
    """Each channel's RMS residual, in rad (the residuals are over the current sigma)."""
    th, ps = [], []
    for win, sl in zip(lay.windows, slices):
        n = lay.n_samples(win)
        seg = r[sl]
        th.append(seg[:n])
        ps.append(seg[n:])
    st, sp = lay.sigma
    return (float(np.sqrt(np.mean(np.concatenate(th) ** 2))) * st, float(np.sqrt(np.mean(np.concatenate(ps) ** 2))) * sp)
