"""What bounds the error when no design meets the bound, measured rather than argued.

The most accurate design's loop is made faster and slower by scaling its c and K together by a
factor f (the sliding surface's pole c and the reaching rate K set the loop's bandwidth; at low
frequency the error is about the disturbance over c K, so it falls as 1/f^2 while nothing lags).
Its base runs are run at each f as they are (the rig), then with the rig's effects taken out one
group more at a time: the loop's lag sources (motor lag, output delay, sampling, filtered rates:
rates come from the rate inputs), the sensor effects (encoder counts, noise), the dead band, the
pitch stops, and the amplifier limits below the paper's 24 V, which leaves the paper's plant; and
the other way round, the paper's plant behind the rig's lag sources alone. Where the lag-free loop meets
the bound and the rig does not, the lag is what bounds it; the phase the rig's lag sources cost at
the bandwidth the bound needs says by how much. The sweep runs on the tuning's cluster, one task
per (condition, f), through the native engine like every trial."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..study.execute import Cluster, FmuShipment
from .optimize import score_tasks
from .spec import TuneSpec
from .trials import candidate_runs, plant_samples

FACTORS = tuple(float(2.0 ** (k / 2)) for k in range(-4, 11))  # 0.25 .. 32
# The rig's effects in groups, taken out one more at a time: each condition is the base runs with
# the settings of every group up to its own on top (a key absent from a run is left alone).
GROUPS: tuple[tuple[str, str, dict[str, Any], dict[str, Any]], ...] = (
    ("no_lag", "the lag sources (motor lag, output delay, sampling, filtered rates)",
     {"tau_p": 0.0, "tau_y": 0.0}, {"output_delay": 0, "sample_period": 0.0, "velocity_source": "inputs"}),
    ("no_sensors", "the sensor effects (encoder counts, noise)",
     {"counts_theta": 0, "counts_psi": 0, "noise_theta": 0.0, "noise_psi": 0.0}, {}),
    ("no_dead_band", "the motor dead band", {"dead_band_p": 0.0, "dead_band_y": 0.0}, {}),
    ("no_stops", "the pitch stops", {"pitch_stop": False}, {}),
    ("paper_plant", "the amplifier limits below the paper's +-24 V (which leaves the paper's plant)",
     {"Vp_max": 24.0, "Vy_max": 24.0}, {"Vp_max": 24.0, "Vy_max": 24.0}),
)


def _conditions() -> tuple[tuple[str, str, dict[str, Any], dict[str, Any]], ...]:
    out = [("rig", "the base runs as they are", {}, {})]
    plant: dict[str, Any] = {}
    ctrl: dict[str, Any] = {}
    for name, what, p, c in GROUPS:
        plant, ctrl = {**plant, **p}, {**ctrl, **c}
        out.append((name, f"without {what}", dict(plant), dict(ctrl)))
    # And the other way round: every group out but the lag, the paper's plant behind the rig's
    # lag sources, which says what the lag alone costs.
    lag_p, lag_c = GROUPS[0][2], GROUPS[0][3]
    out.append(("lag_only", "with the lag sources alone (every other group out)",
                {k: v for k, v in plant.items() if k not in lag_p}, {k: v for k, v in ctrl.items() if k not in lag_c}))
    return tuple(out)


CONDITIONS = _conditions()
# A setting's value when a run does not name it (the FMUs' start values).
OFF: dict[str, Any] = {"velocity_source": "inputs", "Vp_max": 24.0, "Vy_max": 24.0, "pitch_stop": False}


@dataclass(frozen=True)
class Point:
    condition: str
    factor: float
    worst_error: float  # inf when a run diverged
    diverged: int


def _override(run: dict[str, Any], plant: dict[str, Any], controller: dict[str, Any], f: float,
              gains: dict[str, float]) -> dict[str, Any]:
    out = dict(run)
    out["plant"] = {**run["plant"], **plant}
    ctrl = {**run["controller"], **controller}
    for name, v in gains.items():
        ctrl[name] = f * float(ctrl.get(name, v))
    out["controller"] = ctrl
    return out


def _effective(runs: list[dict[str, Any]]) -> list[tuple[Any, ...]]:
    """What the runs do, for telling conditions apart: every setting a group names, with the
    FMUs' start value where a run does not name it (the conditions change nothing else)."""
    keys = [(t, k) for _n, _w, p, c in GROUPS for t, d in (("plant", p), ("controller", c)) for k in d]
    return [tuple(r[t].get(k, OFF.get(k, 0)) for t, k in keys) for r in runs]


def sweep(spec: TuneSpec, values: dict[str, Any], cluster: Cluster, ship: FmuShipment, key: str) -> list[Point]:
    samples = plant_samples(spec)
    base = candidate_runs(spec, values, samples)
    gains = dict(spec.loop_gains)
    tasks, where = [], []
    last: list[tuple[Any, ...]] | None = None
    for name, _what, plant, controller in CONDITIONS:
        # A condition that takes out nothing the previous one had (a preset without stops) is not run.
        now = _effective([_override(r, plant, controller, 1.0, {}) for r in base])
        if now == last:
            continue
        last = now
        for f in FACTORS:
            tasks.append((f"heli2dof-bounds-{key}-{name}-{f:g}", [_override(r, plant, controller, f, gains) for r in base]))
            where.append((name, f))
    scores = score_tasks(cluster, ship, spec, tasks)
    return [Point(name, f, math.inf if s.diverged else s.worst_error, s.diverged) for (name, f), s in zip(where, scores)]


def lag_phase(spec: TuneSpec, values: dict[str, Any], omega: float) -> dict[str, float]:
    """The phase [rad] each lag source of the design's loop (the base runs' rig with the design's
    settings, its rate filter's cut-off among them) costs at omega [rad/s]: the slower axis's
    first-order motor lag, the rate filter's lag behind the true rate, the output delay and the
    zero-order hold of sampling (half a period)."""
    b = spec.base[0]
    ctrl = _design(spec, values)
    out: dict[str, float] = {}
    tau = max(float(b.plant.get("tau_p", 0) or 0), float(b.plant.get("tau_y", 0) or 0))
    if tau > 0:
        out["motor lag"] = math.atan(omega * tau)
    if ctrl.get("velocity_source") == "filtered":
        wc = 2 * math.pi * float(ctrl.get("velocity_cutoff", 20.0))
        z = float(ctrl.get("velocity_damping", 0.85))
        out["rate filter"] = math.atan2(2 * z * omega / wc, 1 - (omega / wc) ** 2)
    d = int(ctrl.get("output_delay", 0) or 0) * b.step
    if d > 0:
        out["output delay"] = omega * d
    t = float(ctrl.get("sample_period", 0) or 0)
    if t > 0:
        out["sampling"] = omega * t / 2
    return out


def bandwidth(spec: TuneSpec, values: dict[str, Any], f: float) -> float:
    """The loop's fastest pole [rad/s] at factor f: the largest of c and K over both axes."""
    ctrl = _design(spec, values)
    return f * max(float(ctrl.get(k, v)) for k, v in spec.loop_gains)


def _design(spec: TuneSpec, values: dict[str, Any]) -> dict[str, Any]:
    """The design's controller settings: the base runs' with its tuned values on top."""
    from .trials import controller_values

    return {**spec.base[0].controller, **controller_values(spec, values)}


def first_meeting(points: list[Point], condition: str, bound: float) -> float | None:
    fs = [p.factor for p in points if p.condition == condition and p.worst_error <= bound]
    return min(fs) if fs else None


def best_point(points: list[Point], condition: str) -> Point | None:
    ps = [p for p in points if p.condition == condition and math.isfinite(p.worst_error)]
    return min(ps, key=lambda p: (p.worst_error, p.factor)) if ps else None


def first_diverging(points: list[Point], condition: str) -> float | None:
    fs = [p.factor for p in points if p.condition == condition and p.diverged]
    best = best_point(points, condition)
    fs = [f for f in fs if best is None or f > best.factor]
    return min(fs) if fs else None


def summary(spec: TuneSpec, values: dict[str, Any], points: list[Point]) -> list[str]:
    """The measured account, as Markdown lines: per condition the least error and where the
    bound is met, then the phase the rig's lag sources cost at the bandwidth the bound needs."""
    lines = ["| runs (down to the paper's plant, each row takes one more group of rig effects out; the last row "
             "keeps the lag alone) | least worst error (at f) | the bound met from f (bandwidth) | runs diverge from f |",
             "|---|---|---|---|"]
    need_at = None
    for name, what, _p, _c in CONDITIONS:
        if not any(p.condition == name for p in points):
            continue
        best = best_point(points, name)
        need = first_meeting(points, name, spec.bound)
        div = first_diverging(points, name)
        if need is not None and need_at is None and name != "rig":
            need_at = (what, need)
        lines.append(f"| {what} | " + (f"{best.worst_error:.3g} % (f = {best.factor:.3g})" if best else "every run diverged")
                     + " | " + (f"{need:.3g} ({bandwidth(spec, values, need):.3g} rad/s)" if need is not None else "not met")
                     + " | " + (f"{div:.3g}" if div is not None else "none") + " |")
    lines.append("")
    rig = best_point(points, "rig")
    least = [(what, best_point(points, name)) for name, what, _p, _c in CONDITIONS
             if name != "lag_only" and any(p.condition == name for p in points)]
    steps = [f"{pt.worst_error:.3g} % {_short(what)}" for what, pt in least[1:] if pt is not None]
    if steps and least[0][1] is not None:
        lines.append(f"Taken out one group at a time, the least error goes from {least[0][1].worst_error:.3g} % on the "
                     "rig to " + ", to ".join(steps) + ".")
    lag_at = lambda w: lag_phase(spec, values, w)  # noqa: E731
    if need_at is None:
        lines.append("Scaling c and K does not reach the bound under any of these conditions, even without the rig "
                     "effects: the design's other settings bound it there, and the rig's effects add to that.")
        return lines
    what, need = need_at
    w = bandwidth(spec, values, need)
    ph = lag_at(w)
    parts = ", ".join(f"{k} {math.degrees(v):.0f}" for k, v in ph.items())
    text = (f"The bound is first met {_short(what)}, from a loop bandwidth of {w:.3g} rad/s "
            f"({w / (2 * math.pi):.2g} Hz; f = {need:.3g}).")
    if ph:
        text += (f" At that bandwidth the rig's lag sources cost {math.degrees(sum(ph.values())):.0f} deg of phase "
                 f"({parts})")
        if rig is not None:
            wr = bandwidth(spec, values, rig.factor)
            text += (f"; at the bandwidth where the rig does best ({wr:.3g} rad/s, {rig.worst_error:.3g} %) they cost "
                     f"{math.degrees(sum(lag_at(wr).values())):.0f} deg")
        text += "."
    lines.append(text)
    lag_only = best_point(points, "lag_only")
    if lag_only is not None:
        met = first_meeting(points, "lag_only", spec.bound)
        div = first_diverging(points, "lag_only")
        lines.append(
            f"With the lag sources alone (the paper's plant behind them) the least error is {lag_only.worst_error:.3g} % "
            f"(f = {lag_only.factor:.3g}, {bandwidth(spec, values, lag_only.factor):.3g} rad/s, where they cost "
            f"{math.degrees(sum(lag_at(bandwidth(spec, values, lag_only.factor)).values())):.0f} deg)"
            + (f" and runs diverge from f = {div:.3g}" if div is not None else "")
            + (": the lag alone keeps the error above the bound at every bandwidth." if met is None else
               f"; the bound is met from f = {met:.3g}: the lag alone does not bound it, the rig's other effects do "
               "together with it."))
    return lines


def write_points(sweeps: dict[str, tuple[dict[str, Any], list[Point]]], path: Path) -> None:
    """Every point of the sweep (an infinite error, a diverged run, is null)."""
    data = {law: {"design": values, "points": [
        {"condition": p.condition, "factor": p.factor, "worst_error_pct": p.worst_error if math.isfinite(p.worst_error) else None,
         "diverged": p.diverged} for p in points]} for law, (values, points) in sweeps.items()}
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)


def _short(what: str) -> str:
    """`without the motor dead band` from a condition's description, without its parenthesis."""
    return what.split(" (")[0]


# One colour and one marker per condition, none shared.
STYLES = {"rig": ("tab:red", "o", "-"), "no_lag": ("tab:blue", "s", "-"), "no_sensors": ("tab:green", "^", "-"),
          "no_dead_band": ("tab:purple", "D", "-"), "no_stops": ("tab:orange", "P", "-"),
          "paper_plant": ("black", "v", "-"), "lag_only": ("tab:brown", "*", "--")}


def same_curves(points: list[Point]) -> dict[str, str]:
    """For each condition whose curve equals an earlier condition's (the same factors, the same
    errors to 1e-9 relative, the same divergences), the first such condition: drawn one over the
    other, the later curve would hide the earlier one, so the legend says so."""
    curves: dict[str, dict[float, float]] = {}
    for p in points:
        curves.setdefault(p.condition, {})[p.factor] = p.worst_error
    out: dict[str, str] = {}
    names = [n for n, *_ in CONDITIONS if n in curves]
    for i, name in enumerate(names):
        for earlier in names[:i]:
            a, b = curves[name], curves[earlier]
            if a.keys() == b.keys() and all(
                    (math.isinf(a[f]) and math.isinf(b[f])) or math.isclose(a[f], b[f], rel_tol=1e-9) for f in a):
                out[name] = out.get(earlier, earlier)
                break
    return out


def figure(specs: tuple[TuneSpec, ...], sweeps: dict[str, tuple[dict[str, Any], list[Point]]], path: Path) -> None:
    """Worst error against f, a panel per law, a curve per condition, each in its own colour and
    marker; a curve equal to an earlier one is drawn hollow around it and named "same as" in the
    legend; diverged points sit in a band above the axis, labelled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..scenarios.figures import write_png

    shown = [s for s in specs if s.law in sweeps]
    fig = plt.figure(figsize=(6.4 * len(shown), 6.4), layout="constrained")
    grid = fig.add_gridspec(2, len(shown), height_ratios=(1, 9))
    what_of = {n: w for n, w, *_ in CONDITIONS}
    for col, spec in enumerate(shown):
        band = fig.add_subplot(grid[0, col])
        ax = fig.add_subplot(grid[1, col], sharex=band)
        values, points = sweeps[spec.law]
        same = same_curves(points)
        any_diverged = False
        for name, what, _p, _c in CONDITIONS:
            ps = sorted((p for p in points if p.condition == name), key=lambda p: p.factor)
            if not ps:
                continue
            colour, marker, line = STYLES[name]
            f = np.array([p.factor for p in ps])
            e = np.array([p.worst_error for p in ps])
            ok = np.isfinite(e)
            label = what if name not in same else f"{what} (same as: {what_of[same[name]]})"
            hollow = {"mfc": "none", "ms": 9, "mew": 1.4} if name in same else {"ms": 4}
            ax.plot(f[ok], e[ok], line, marker=marker, c=colour, label=label, **hollow)  # type: ignore[arg-type]
            if (~ok).any():
                any_diverged = True
                band.scatter(f[~ok], np.zeros(int((~ok).sum())), marker=marker, c=colour, s=30)
        band.set_ylim(-1, 1)
        band.set_yticks([])
        band.set_ylabel("diverged", rotation=0, ha="right", va="center", fontsize=8)
        band.tick_params(labelbottom=False)
        band.set_title(f"{spec.law.upper()}" + ("" if any_diverged else " (no run diverged)"), fontsize=10)
        band.grid(True, axis="x", which="both", alpha=0.3)
        ax.axhline(spec.bound, ls="--", c="0.3", lw=1, label=f"{spec.bound:g} % bound")
        ax.axvline(1.0, ls=":", c="0.5", lw=1)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        sec = band.secondary_xaxis("top", functions=(lambda f, s=spec, v=values: f * bandwidth(s, v, 1.0),
                                                     lambda w, s=spec, v=values: w / bandwidth(s, v, 1.0)))
        sec.set_xlabel("loop bandwidth max(c, K) [rad/s]", fontsize=8)
        ax.set_xlabel("f: c and K of the most accurate design scaled by f")
        ax.set_ylabel("worst max error after the move [%]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=1, frameon=False)
    fig.suptitle(f"{specs[0].title}: what bounds the error", fontsize=10)
    write_png(fig, path)
    plt.close(fig)
