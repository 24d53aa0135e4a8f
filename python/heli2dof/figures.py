"""Figures in the paper's layout: a) system output response, b) control signals."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .cosim import RunResult  # noqa: E402

STYLE = {"srasmc": dict(color="tab:blue", lw=1.4, label="SRASMC", zorder=3),
         "smc": dict(color="tab:red", lw=0.6, alpha=0.75, label="SMC", zorder=2)}


ROWS = [("theta", "Vp", r"pitch $\theta$ [rad]", r"$V_p$ [V]"), ("psi", "Vy", r"yaw $\psi$ [rad]", r"$V_y$ [V]")]


def _paper_layout(curves: list[tuple[RunResult, dict]], desired: RunResult, title: str, path: Path,
                  voltage_style: dict | None = None) -> None:
    """2 x 2: a) outputs against the desired trajectory, b) control signals."""
    fig, ax = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    t = desired.columns["time"]
    for row, (x, u, xl, ul) in enumerate(ROWS):
        a, b = ax[row, 0], ax[row, 1]
        a.plot(t, desired.columns[f"{x}_d"], "k--", lw=1.2, label="Desired", zorder=4)
        for run, style in curves:
            a.plot(t, run.columns[x], **style)
            b.plot(t, run.columns[u], **{**style, **(voltage_style or {})})
        a.set_ylabel(xl)
        b.set_ylabel(ul)
        for axis in (a, b):
            axis.grid(True, alpha=0.3)
            axis.legend(loc="best", fontsize=7)
    ax[0, 0].set_title("a) System output response")
    ax[0, 1].set_title("b) Control signals")
    for axis in ax[1]:
        axis.set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def scenario_figure(runs: dict[str, RunResult], title: str, path: Path) -> None:
    """`runs` maps law -> result for one scenario (the paper's figures 2-5)."""
    curves = [(runs[law], STYLE[law]) for law in ("smc", "srasmc") if law in runs]
    _paper_layout(curves, next(iter(runs.values())), title, path)


def comparison_figure(runs: list[tuple[str, RunResult]], title: str, path: Path) -> None:
    """Outputs and voltages of several variants of one scenario (for 'beyond the paper')."""
    curves = [(r, dict(lw=1.0, label=label)) for label, r in runs]
    _paper_layout(curves, runs[0][1], title, path, voltage_style=dict(lw=0.6, alpha=0.6))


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
        a.set_xlabel("time [s]")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, ncol=2)
    fig.suptitle(f"Parameter estimates, {r.spec.name}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
