"""The study figures read as a reader needs them, for the studies a user writes: long names,
one quantity, absolute quantities on a log scale, no passing point. Each figure is checked for
its axis scales, every piece of text inside the canvas, and no warning while it is drawn."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any, Iterator

import matplotlib.pyplot as plt
import pytest

from heli2dof.study.cli import main

SHORT = '[scenario.T]\ntitle = "S1, 3 s"\nstop_time = 3.0\n'
GAIN = """
title = "A gain study of both laws on a base run with a title long enough that it has to wrap somewhere"
[design]
kind = "grid"
levels = [7, 3]
[[quantity]]
name = "adaptation_gain"
fmu = "controller"
parameters = ["Gamma1_1", "Gamma1_2", "Gamma1_3", "Gamma1_4", "Gamma1_5"]
kind = "absolute"
distribution = "loguniform"
range = [10.0, 100000.0]
[[quantity]]
parameter = "K_theta"
fmu = "controller"
kind = "absolute"
range = [5.0, 40.0]
"""
LAG = """
title = "Motor lags"
[design]
kind = "grid"
levels = [5, 4]
[[quantity]]
parameter = "tau_p"
kind = "absolute"
range = [0.0, 0.08]
[[quantity]]
parameter = "tau_y"
kind = "absolute"
range = [0.0, 0.08]
[[mark]]
label = "a mark"
tau_p = 0.03
tau_y = 0.03
"""
ONE = """
title = "One quantity"
[design]
kind = "grid"
levels = [6]
[[quantity]]
parameter = "tau_p"
kind = "absolute"
range = [0.0, 0.08]
"""
DIVERGES = """
title = "One quantity, some runs diverge"
variant = "rig_lag"
[design]
kind = "grid"
levels = [7]
[[quantity]]
name = "motor_lag"
parameters = ["tau_p", "tau_y"]
kind = "absolute"
range = [0.0, 0.3]
"""
NONE_PASS = """
title = "Nothing meets the bound"
[criterion]
bound = 1e-9
[design]
kind = "grid"
levels = [3, 3]
[[quantity]]
parameter = "K_theta"
fmu = "controller"
kind = "absolute"
range = [5.0, 40.0]
[[quantity]]
parameter = "K_psi"
fmu = "controller"
kind = "absolute"
range = [5.0, 40.0]
"""
FIVE = """
title = "A quantity of five parameters, sampled"
[design]
kind = "random"
n = 40
radii = [0.1, 0.3]
[[quantity]]
name = "thrust_gains_and_mass"
parameters = ["Kpp", "Kpy", "Kyp", "Kyy", "m"]
range = [0.7, 1.3]
"""


@pytest.fixture
def kept_figures(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[Any]]:
    """The figures a study draws, kept open (plt.close recorded instead) for inspection."""
    kept: list[Any] = []
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))
    yield kept
    monkeypatch.undo()
    for f in kept:
        if f is not None:
            plt.close(f)


def run_study(tmp_path: Path, fmu_dir: Path, body: str) -> tuple[Path, list[warnings.WarningMessage]]:
    (tmp_path / "short.toml").write_text(SHORT)
    spec = tmp_path / "spec.toml"
    spec.write_text('scenario = "T"\nscenario_file = "short.toml"\n' + body)
    out = tmp_path / "out"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main([str(spec), "--out", str(out), "--fmu-dir", str(fmu_dir), "--no-progress", "--workers", "1"]) == 0
    return out, [w for w in caught if "matplotlib" in str(w.filename) or "artist" in str(w.message).lower()]


def texts_outside(fig: Any) -> list[str]:
    """What of the drawn figure (titles, labels, tick labels, legends, colour bar) reaches past
    the canvas: the union of the drawn artists' boxes against the figure's own."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    tight = fig.get_tightbbox(r)  # inches, of what is drawn
    w, h = fig.get_size_inches()
    eps = 1.0 / fig.dpi
    out = []
    if tight.x0 < -eps or tight.y0 < -eps or tight.x1 > w + eps or tight.y1 > h + eps:
        out.append(f"drawn {tight} in a {w} x {h} in canvas")
        for t in fig.findobj(lambda a: hasattr(a, "get_text") and hasattr(a, "get_window_extent")):
            if t.get_visible() and str(t.get_text()).strip() and t.get_window_extent(r).x0 < 0:
                out.append(repr(t.get_text()))
    return out


def axes_of(fig: Any) -> list[Any]:
    return [a for a in fig.axes if a.get_label() != "<colorbar>"]


@pytest.mark.parametrize("body, name, xscale", [(GAIN, "gain", "log"), (LAG, "lag", "linear"), (NONE_PASS, "none", "linear")])
def test_maps(tmp_path: Path, fmu_dir: Path, kept_figures: list[Any], body: str, name: str, xscale: str) -> None:
    out, caught = run_study(tmp_path, fmu_dir, body)
    assert caught == [], [str(w.message) for w in caught]
    (fig,) = [f for f in kept_figures if f is not None]
    maps = axes_of(fig)[:2]
    for ax in maps:
        assert ax.get_xscale() == xscale and ax.get_yscale() == "linear"
        lo, hi = ax.get_xlim()
        # The axis ends at the quantity's range: each cell centred on its level.
        assert (lo, hi) == ((10.0, 100000.0) if name == "gain" else (5.0, 40.0) if name == "none" else (0.0, 0.08))
        assert ":" not in ax.get_xlabel() and "=" not in ax.get_xlabel()
        has_legend = ax.get_legend() is not None
        assert has_legend == (name == "lag"), name  # marks and the bound's line there; nothing to list elsewhere
    if name == "gain":
        assert maps[0].get_xlabel().startswith("adaptation_gain (Gamma1_1") and maps[0].get_ylabel() == "K_theta [1/s]"
    assert texts_outside(fig) == []
    md = (out / "study.md").read_text()
    head = md[md.index("## Headline"):md.index("## Runs")]
    if name == "none":
        assert head.count("none of the 9 samples meets the bound. The closest:") == 2 and "x the bound, at K_theta = " in head
    else:
        assert "Best: max_error_pct" in head and "The passing samples span" in head


def sweep_axes(fig: Any) -> tuple[Any, Any]:
    """The sweep's band of diverged runs above its axis, and the axis."""
    band = [a for a in axes_of(fig) if a.get_label() == "diverged band"]
    main = [a for a in axes_of(fig) if a.get_label() != "diverged band"]
    assert len(band) == 1 and len(main) == 1, [a.get_label() for a in axes_of(fig)]
    return band[0], main[0]


def test_a_one_quantity_grid_is_a_sweep(tmp_path: Path, fmu_dir: Path, kept_figures: list[Any]) -> None:
    out, caught = run_study(tmp_path, fmu_dir, ONE)
    assert caught == [], [str(w.message) for w in caught]
    (fig,) = [f for f in kept_figures if f is not None]
    band, ax = sweep_axes(fig)
    assert ax.get_xlim() == (0.0, 0.08) and ax.get_yscale() == "log" and ax.get_xlabel() == "tau_p [s]"
    # The axis in words with its unit, not the column's name.
    assert "largest tracking error after the move" in ax.get_ylabel() and "[% of the target]" in ax.get_ylabel()
    assert "max_error_pct" not in ax.get_ylabel()
    assert texts_outside(fig) == []
    assert "![fig_sweep](fig_sweep.png)" in (out / "study.md").read_text()


def test_a_sweep_puts_diverged_runs_in_a_band_above_the_axis(tmp_path: Path, fmu_dir: Path, kept_figures: list[Any]) -> None:
    """A diverged run has no error to draw: it sits in the labelled band, never on the log axis
    among the best runs, and the law's curve breaks at it instead of bridging it."""
    import numpy as np
    import pyarrow.parquet as pq

    out, caught = run_study(tmp_path, fmu_dir, DIVERGES)
    assert caught == [], [str(w.message) for w in caught]
    rows = pq.read_table(out / "runs").to_pylist()
    lost = {(r["law"], r["motor_lag"]) for r in rows if r["status"] != "ok"}
    assert lost, "the spec no longer makes a run diverge: choose a longer lag"
    (fig,) = [f for f in kept_figures if f is not None]
    band, ax = sweep_axes(fig)
    in_band = sorted(float(x) for c in band.collections for x, _ in c.get_offsets())
    assert in_band == sorted(x for _, x in lost)
    assert "diverged" in band.get_ylabel() and any("diverged or failed" in t.get_text() for t in band.get_legend().get_texts())
    low = ax.get_ylim()[0]
    for line in ax.get_lines():
        xs, ys = (np.asarray(a, dtype=float) for a in line.get_data())
        for law, x in lost:
            if line.get_label().lower() == law:
                at = ys[np.isclose(xs, x)]
                assert at.size == 1 and np.isnan(at[0]), (law, x, at)
        assert not np.any(ys[np.isfinite(ys)] < low)
    assert texts_outside(fig) == []


def test_sampled_figures_with_a_five_parameter_quantity(tmp_path: Path, fmu_dir: Path, kept_figures: list[Any]) -> None:
    _, caught = run_study(tmp_path, fmu_dir, FIVE)
    assert caught == [], [str(w.message) for w in caught]
    figs = [f for f in kept_figures if f is not None]
    assert len(figs) == 2  # the CDFs and the radius share
    for fig in figs:
        assert texts_outside(fig) == []
    cdf = figs[0]
    for ax in axes_of(cdf):
        leg = ax.get_legend()
        assert leg is not None
        # Below the panel, not over the curves.
        cdf.canvas.draw()
        assert leg.get_window_extent().y1 <= ax.get_window_extent().y0 + 1


def test_the_paper_layout_holds_every_bounded_run_and_marks_only_a_diverging_one(tmp_path: Path, kept_figures: list[Any]) -> None:
    """fig_rig_S1.png clipped a bounded run's 0.56-rad overshoot at 0.48 rad: the output axes now
    hold every bounded run whole, and only a run that diverges (the metrics' rule: not finite,
    or an angle beyond 10 rad) leaves them, marked where it does."""
    import numpy as np

    from heli2dof.spec.config import RunSpec
    from heli2dof.masters.cosim import RunResult
    from heli2dof.scenarios.figures import scenario_figure

    t = np.linspace(0.0, 10.0, 1001)
    tau = np.clip(t, 0.0, 1.0)
    move = 10 * tau**3 - 15 * tau**4 + 6 * tau**5

    def result(law: str, theta: np.ndarray, psi: np.ndarray) -> RunResult:
        spec = RunSpec("S1", "laboratory_rig", law, "S1", 0.01, 10.0)
        cols = {"time": t, "theta": theta, "psi": psi, "theta_d": 0.3 * move, "psi_d": 0.5 * move,
                "Vp": np.sin(t), "Vy": np.cos(t)}
        return RunResult(spec, cols, {}, [])

    overshoot = 0.3 * move + 0.26 * np.exp(-((t - 3.4) ** 2) / 0.2)  # peaks at 0.56 rad
    diverging = np.where(t < 5.0, 0.5 * move, 0.5 + 40.0 * (t - 5.0) ** 2)  # off the axes at 5.1 s, past 10 rad at 5.5 s
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scenario_figure({"srasmc": result("srasmc", overshoot, 0.5 * move),
                         "smc": result("smc", 0.3 * move, 0.5 * move)}, "bounded", tmp_path / "a.png")
        scenario_figure({"srasmc": result("srasmc", overshoot, diverging)}, "diverging", tmp_path / "b.png")
    assert [str(w.message) for w in caught] == []
    bounded, div = [f for f in kept_figures if f is not None][:2]
    pitch = bounded.axes[0]
    lo, hi = pitch.get_ylim()
    assert hi >= float(np.max(overshoot)) and lo <= 0.0, (lo, hi)
    assert not any("leaves the axes" in t.get_text() for t in pitch.get_legend().get_texts())
    yaw = div.axes[2]
    assert any("leaves the axes at 5.0" in t.get_text() or "leaves the axes at 5.1" in t.get_text()
               for t in yaw.get_legend().get_texts())
    assert yaw.get_ylim()[1] < 2.0, "a diverging run does not stretch the axes"
    for fig in (bounded, div):
        assert texts_outside(fig) == []
