"""What the limit command writes: limit.json (every optimum, its replay and its cost), limit.md
(the table per scenario and measure, and what the optimum leaves out), a figure per scenario and
the optimal voltages as CSV."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from ..cmdline.output import Staging, write_csv
from .model import minimum_jerk

ABOUT = ("The least worst tracking error any controller could reach on this rig, with perfect knowledge of "
         "the plant and of the reference ahead: the amplifier voltages optimised over eq. (1) with the "
         "amplifiers' limits, the motors' lag and dead band, the controller's sampling and output delay and "
         "the pitch stops (CasADi, direct multiple shooting, IPOPT), then replayed open loop through the plant "
         "FMU. Left out, and paid by any real controller on top: the encoders' quantisation and the "
         "measurement noise.")


def record(pr: Any, sol: Any, replayed: float, tolerance: float) -> dict[str, Any]:
    return {
        "scenario": pr.scenario, "measure": pr.measure,
        "limit_pct": sol.gamma_pct, "replayed_pct": replayed,
        "reproduced": bool(abs(replayed - sol.gamma_pct) <= tolerance),
        "status": sol.status, "iterations": sol.iterations, "seconds": round(sol.seconds, 2),
        "peak_Vp_V": float(np.max(np.abs(sol.commands[:, 0]))), "peak_Vy_V": float(np.max(np.abs(sol.commands[:, 1]))),
        "stop_time_s": float(sol.time[-1]),
    }


def table(rows: list[dict[str, Any]]) -> list[str]:
    out = ["| scenario | measure | limit (% of the move) | replayed through the plant FMU | peak Vp / Vy [V] | IPOPT |",
           "|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['scenario']} | {r['measure'].replace('_', ' ')} | {r['limit_pct']:.3g} % | {r['replayed_pct']:.3g} %"
                   f"{'' if r['reproduced'] else ' (**not reproduced**)'} | {r['peak_Vp_V']:.3g} / {r['peak_Vy_V']:.3g} "
                   f"| {r['status']}, {r['iterations']} iterations, {r['seconds']:.0f} s |")
    return out


def figure(path: Any, scenario: str, items: list[tuple[Any, Any, Any, float]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for pr, sol, angles, _rep in items:
        t, task = sol.time, pr.task
        for a, name in enumerate(("theta", "psi")):
            ref = minimum_jerk(t, task.ref_start, task.ref_duration, task.target[a])
            ax[0].plot(t, (angles[:, a] - ref) / abs(task.target[a]) * 100, lw=0.9,
                       label=f"{name}, {pr.measure.replace('_', ' ')} optimum ({sol.gamma_pct:.3g} %)")
        ax[1].step(t[:-1], sol.applied[:, 0], where="post", lw=0.8, label=f"Vp, {pr.measure.replace('_', ' ')}")
        ax[2].step(t[:-1], sol.applied[:, 1], where="post", lw=0.8, label=f"Vy, {pr.measure.replace('_', ' ')}")
    ax[0].set_ylabel("error [% of the move]")
    ax[1].set_ylabel("pitch voltage [V]")
    ax[2].set_ylabel("yaw voltage [V]")
    ax[2].set_xlabel("time [s]")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="upper right")
    ax[0].set_title(f"{scenario}: the physical limit (FMU replay of the optimal voltages)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(st: Staging, results: list[tuple[Any, Any, Any, float]], tolerance: float) -> None:
    rows = [record(pr, sol, rep, tolerance) for pr, sol, _a, rep in results]
    st.path("limit.json").write_text(json.dumps({"about": ABOUT, "tolerance_pct": tolerance, "optima": rows}, indent=1) + "\n")
    lines = ["# The physical limit", "", ABOUT, "", *table(rows), "",
             f"Each optimum's voltages are replayed through the plant FMU; the replay must give the same worst error "
             f"within {tolerance} % of the move (the FMU's exact dead band against the optimiser's, rounded over "
             f"1 mV; rounding, amplified by the open-loop pitch axis).", ""]
    for scen in dict.fromkeys(pr.scenario for pr, *_ in results):
        items = [x for x in results if x[0].scenario == scen]
        figure(st.path(f"limit_{scen}.png"), scen, items)
        lines.append(f"![{scen}](limit_{scen}.png)")
        for pr, sol, _a, _r in items:
            write_csv(st.path(f"voltages_{scen}_{pr.measure}.csv"),
                      {"time": sol.time[:-1], "Vp": sol.applied[:, 0], "Vy": sol.applied[:, 1]}, ["time", "Vp", "Vy"])
    st.path("limit.md").write_text("\n".join(lines) + "\n")
