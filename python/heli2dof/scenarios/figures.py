"""Figures in the paper's layout: a) system output response, b) control signals."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ..masters.cosim import RunResult  # noqa: E402

import numpy as np  # noqa: E402

# One look per controller in every figure: SMC red and thin, SRASMC as printed blue; the SRASMC
# variants of "beyond the paper" each their own colour, dashed. The thin SMC line is drawn over
# the thicker ones and the reference under all, so that a run that tracks still shows.
STYLE = {"srasmc": dict(color="tab:blue", lw=1.4, label="SRASMC", zorder=3),
         "smc": dict(color="tab:red", lw=0.6, alpha=0.85, label="SMC", zorder=4)}
VARIANT_STYLE = {
    "SMC": STYLE["smc"],
    "SRASMC as printed": {**STYLE["srasmc"], "label": "SRASMC as printed"},
    "SRASMC transposed": dict(color="tab:green", lw=1.1, ls="--", label="SRASMC transposed", zorder=3),
    "SRASMC freeze": dict(color="tab:purple", lw=1.1, ls="--", label="SRASMC freeze", zorder=3),
    "SRASMC transposed+freeze": dict(color="tab:orange", lw=1.1, ls="-.", label="SRASMC transposed+freeze", zorder=3),
}
# A log axis cannot show an exact zero: errors below this are drawn on it, and the title says so.
ERROR_FLOOR = 1e-12
# The output axes show the reference's range with this much margin (of the move) either side;
# a run that leaves it is marked where and when it does.
MARGIN = 0.6


ROWS = [("theta", "Vp", r"pitch $\theta$ [rad]", r"$V_p$ [V]"), ("psi", "Vy", r"yaw $\psi$ [rad]", r"$V_y$ [V]")]


DPI = 110


def write_png(fig: plt.Figure, path: Path) -> None:
    """The figure as a 256-colour PNG, and freed: line plots on white lose nothing visible, and
    the file is about a third of matplotlib's true-colour one (a job writes dozens)."""
    from PIL import Image

    fig.set_dpi(DPI)
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())  # type: ignore[attr-defined]
    Image.fromarray(rgba).convert("RGB").quantize(colors=256, method=Image.Quantize.FASTOCTREE).save(path, optimize=True)
    plt.close(fig)


def _save(fig: plt.Figure, bottom: Any, title: str, path: Path) -> None:
    """Time axis labels on the bottom row, the title, and the PNG; the figure is freed."""
    for axis in bottom:
        axis.set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    write_png(fig, path)


def _window(desired: np.ndarray, starts: list[float], bounded: Sequence[np.ndarray] = ()) -> tuple[float, float]:
    """The reference's range, from where the runs start, with a margin of the move either side,
    widened to hold every bounded run whole: only a run that diverges may leave the axes (and is
    marked where it does)."""
    finite = [x for x in starts if np.isfinite(x)]
    lo, hi = float(min(np.min(desired), *finite)), float(max(np.max(desired), *finite))
    span = max(hi - lo, 0.1)
    lo, hi = lo - MARGIN * span, hi + MARGIN * span
    for x in bounded:
        pad = 0.05 * (max(hi, float(np.max(x))) - min(lo, float(np.min(x))))
        lo, hi = min(lo, float(np.min(x)) - pad), max(hi, float(np.max(x)) + pad)
    return lo, hi


def is_bounded(run: RunResult) -> bool:
    """The metrics' rule: finite throughout and both angles within BOUND_ANGLE."""
    from .metrics import BOUND_ANGLE

    c = run.columns
    x = np.r_[c["theta"], c["psi"]]
    return bool(np.all(np.isfinite(x)) and np.max(np.abs(x)) < BOUND_ANGLE)


def _mark_exit(a: plt.Axes, t: np.ndarray, x: np.ndarray, window: tuple[float, float], style: dict) -> str | None:
    """Mark where a run leaves the output window (diverges); return the words for its legend
    entry (a note in the axes could sit on the marker or the curves; the legend finds room)."""
    outside = np.flatnonzero(~((x >= window[0]) & (x <= window[1])))
    if outside.size == 0:
        return None
    k = int(outside[0])  # the runs start inside the window, so this is where one leaves it
    y = window[1] if (not np.isfinite(x[k]) or x[k] > window[1]) else window[0]
    a.plot([t[k]], [y], marker="X", ms=9, color=style.get("color", "k"), zorder=6, clip_on=False)
    return f"leaves the axes at {t[k]:.2f} s (X)"


def _paper_layout(curves: list[tuple[RunResult, dict]], desired: RunResult, title: str, path: Path,
                  voltage_style: dict | None = None) -> None:
    """2 x 2: a) outputs against the desired trajectory, b) control signals."""
    fig, ax = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    t = desired.columns["time"]
    for row, (x, u, xl, ul) in enumerate(ROWS):
        a, b = ax[row, 0], ax[row, 1]
        window = _window(desired.columns[f"{x}_d"], [float(run.columns[x][0]) for run, _ in curves],
                         [run.columns[x] for run, _ in curves if is_bounded(run)])
        a.plot(t, desired.columns[f"{x}_d"], "k--", lw=1.2, label="Desired", zorder=1)
        for run, style in curves:
            note = _mark_exit(a, t, run.columns[x], window, style)
            a.plot(t, run.columns[x], **{**style, "label": f"{style.get('label', 'run')}, {note}" if note else style.get("label")})
            volts = {**style, **(voltage_style or {})}
            if volts.get("label") == "SMC":
                volts["zorder"] = 2  # its chattering band under the smooth laws' voltages, not over them
            b.plot(t, run.columns[u], **volts)
        a.set_ylim(*window)
        a.set_ylabel(xl)
        b.set_ylabel(ul)
        for axis in (a, b):
            axis.grid(True, alpha=0.3)
            axis.legend(loc="best", fontsize=7)
    ax[0, 0].set_title("a) System output response")
    ax[0, 1].set_title("b) Control signals")
    _save(fig, ax[1], title, path)


def scenario_figure(runs: dict[str, RunResult], title: str, path: Path) -> None:
    """`runs` maps law -> result for one scenario (the paper's figures 2-5)."""
    curves = [(runs[law], STYLE[law]) for law in ("smc", "srasmc") if law in runs]
    _paper_layout(curves, next(iter(runs.values())), title, path)


def comparison_figure(runs: list[tuple[str, RunResult]], title: str, path: Path) -> None:
    """Outputs and voltages of several variants of one scenario (for 'beyond the paper')."""
    curves = [(r, VARIANT_STYLE.get(label, dict(lw=1.0, label=label))) for label, r in runs]
    _paper_layout(curves, runs[0][1], title, path, voltage_style=dict(lw=0.6, alpha=0.6))


def errors_figure(runs: dict[str, RunResult], title: str, path: Path) -> None:
    """What a reader of an SMC paper looks at next: the sliding variables s and the tracking
    errors e = x - x_d of both laws, on a linear scale and as |e| on a log scale."""
    fig, ax = plt.subplots(2, 3, figsize=(15, 7), sharex=True)
    for row, ch, name in ((0, "theta", r"\theta"), (1, "psi", r"\psi")):
        for law in ("smc", "srasmc"):
            if law not in runs:
                continue
            c = runs[law].columns
            t = c["time"]
            st = STYLE[law]
            ax[row, 0].plot(t, c[f"s_{ch}"], **st)
            ax[row, 1].plot(t, c[f"e_{ch}"], **st)
            ax[row, 2].semilogy(t, np.maximum(np.abs(c[f"e_{ch}"]), ERROR_FLOOR), **st)
        ax[row, 0].set_ylabel(rf"$s_{name}$ [rad/s]")
        ax[row, 1].set_ylabel(rf"$e_{name}$ [rad]")
        ax[row, 2].set_ylabel(rf"$|e_{name}|$ [rad]")
        for a in ax[row]:
            a.grid(True, alpha=0.3)
            a.legend(loc="best", fontsize=7)
    ax[0, 0].set_title("sliding variable s = c e + de/dt")
    ax[0, 1].set_title("tracking error e = x - x_d")
    ax[0, 2].set_title(f"|e| (log scale; below {ERROR_FLOOR:g} drawn at {ERROR_FLOOR:g})")
    _save(fig, ax[1], title, path)


def estimates_figure(r: RunResult, path: Path) -> None:
    c = r.columns
    t = c["time"]
    fig, ax = plt.subplots(1, 2, figsize=(12, 4))
    for j in (1, 2):
        for i in range(1, 6):
            ax[0].plot(t, c[f"W_hat_{i}_{j}"], lw=1, label=rf"$\hat W_{{{i}{j}}}$")
        for i in (1, 2):
            ax[1].plot(t, c[f"g_hat_{i}_{j}"], lw=1, label=rf"$\hat g_{{0,{i}{j}}}$")
    ax[0].set_title(r"$\hat W$ (eq. 11)")
    ax[1].set_title(r"$\hat g_0$ [rad/(s$^2$ V)]")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, ncol=2)
    _save(fig, ax, f"Parameter estimates, {r.spec.name}", path)


def interfaces_figure(curves: dict[str, Any], step: float, path: Path) -> None:
    """|x_ME - x_CS| over time per scenario, for the co-simulation at its step and at a quarter of
    it: where the curves drop by the step ratio, the hold of the voltage is the difference."""
    scen = sorted(curves)
    fig, ax = plt.subplots(2, len(scen), figsize=(4 * len(scen), 6.5), sharex=True, squeeze=False)
    for j, s in enumerate(scen):
        c = curves[s]
        t = c.me.columns["time"]
        for row, ch, name in ((0, "theta", r"\theta"), (1, "psi", r"\psi")):
            a = ax[row, j]
            for run, label, color in ((c.cs, f"CS h = {step:g} s", "tab:red"), (c.cs_fine, f"CS h = {step / 4:g} s", "tab:green")):
                other = np.interp(t, run.columns["time"], run.columns[ch])
                a.semilogy(t, np.maximum(np.abs(c.me.columns[ch] - other), ERROR_FLOOR), color=color, lw=0.9, label=label)
            a.set_ylabel(rf"$|{name}_{{ME}} - {name}_{{CS}}|$ [rad]")
            a.grid(True, alpha=0.3)
            a.legend(loc="best", fontsize=7)
        ax[0, j].set_title(f"{s} (SRASMC)")
    _save(fig, ax[1], f"Model Exchange (solve_ivp) against co-simulation; below {ERROR_FLOOR:g} drawn at {ERROR_FLOOR:g}", path)


def rig_summary_figure(by: dict[tuple[str, str, str], dict[str, Any]], variants: list[str], bound_pct: float,
                       path: Path) -> None:
    """Per rig effect, both laws side by side: the S1 and S3 errors after the move against the
    paper's 0.4 % bound, and the S1 voltages' RMS above 10 Hz (log scales)."""
    from .metrics import worst

    def hf(m: dict[str, Any]) -> float:
        vals = [m[ch].get("hf_rms_V") for ch in ("theta", "psi")]
        return max(float("nan") if v is None else float(v) for v in vals)

    panels = [("S1", lambda m: worst(m, "max_error_after_move_pct"), "S1: max error after the move [%]"),
              ("S3", lambda m: worst(m, "max_error_after_move_pct"), "S3 (parameter variation): max error after the move [%]"),
              ("S1", hf, "S1: RMS of the voltages above 10 Hz [V]")]
    fig, ax = plt.subplots(1, 3, figsize=(16, 6.5), sharey=True)
    y = np.arange(len(variants))
    for a, (scen, value, label) in zip(ax, panels):
        for k, law in enumerate(("srasmc", "smc")):
            vals = [value(by[(scen, v, law)]) if (scen, v, law) in by else np.nan for v in variants]
            vals = [max(x, 1e-12) if np.isfinite(x) else np.nan for x in vals]
            a.barh(y + (0.2 if law == "srasmc" else -0.2), vals, height=0.38, color=STYLE[law]["color"],
                   label=STYLE[law]["label"])
        if "error" in label:
            a.axvline(bound_pct, color="k", ls="--", lw=1, label=f"the paper's {bound_pct:g} % bound")
        a.set_xscale("log")
        a.set_xlabel(label)
        a.grid(True, axis="x", alpha=0.3)
    ax[0].set_yticks(y, [v or "none (the paper)" for v in variants])
    ax[0].invert_yaxis()
    handles, labels = ax[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=9)
    fig.suptitle("Rig effects one at a time and all together (laboratory_rig), both laws")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    write_png(fig, path)
