"""The study's figures: robustness maps (grid of two quantities), the criterion along a grid of
one quantity, CDFs of the criterion (sampled designs), the passing share against the
uncertainty radius, and Sobol indices."""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import matplotlib.patheffects as pe  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from .analysis import Headline, Sobol, law_rows, wilson  # noqa: E402
from .spec import Quantity, Spec  # noqa: E402

LABEL = {"srasmc": "SRASMC", "smc": "SMC"}
FLOOR = 1e-4  # % : errors below this are drawn at it on the log colour scale


# The bound's contour: white with a black edge, readable on every colour of the map.
BOUND_STYLE = {"color": "white", "lw": 1.6, "path_effects": [pe.withStroke(linewidth=3.2, foreground="black")]}


# The criterion's metric in words, with its unit, for an axis.
METRIC_WORDS = {
    "max_error": "largest tracking error after the move, worse axis [% of the target]",
    "rms_error": "RMS tracking error after the move, worse axis [% of the target]",
    "settling_time": "2 % settling time, worse axis [s]",
    "total_variation": "total variation of the voltage, worse axis [V]",
    "peak_voltage": "peak voltage, worse axis [V]",
    "hf_rms": "high-frequency RMS of the voltage, worse axis [V]",
}


def metric_words(spec: Spec) -> str:
    return METRIC_WORDS.get(spec.criterion_metric, spec.criterion_column)


def _qlabel(q: Quantity, width: int = 48) -> str:
    return textwrap.fill(q.label, width)


def _legend(ax: plt.Axes, **kw: object) -> None:
    """A legend only where something is labelled (an empty one is a box and a warning)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


def edges(q: Quantity, levels: np.ndarray) -> np.ndarray:
    """Cell edges for grid levels: halfway between neighbours (geometrically on a log scale), the
    outer ones at the quantity's range, so that each cell is centred on its level and the axis
    ends where the range does."""
    lv = np.asarray(levels, dtype=float)
    log = q.distribution == "loguniform"
    mid = np.sqrt(lv[:-1] * lv[1:]) if log else (lv[:-1] + lv[1:]) / 2
    lo = q.low if q.distribution != "normal" else (lv[0] - (mid[0] - lv[0]) if len(mid) else lv[0] - 0.5)
    hi = q.high if q.distribution != "normal" else (lv[-1] + (lv[-1] - mid[-1]) if len(mid) else lv[-1] + 0.5)
    return np.concatenate([[lo], mid, [hi]])


def _axis(ax: plt.Axes, q: Quantity, which: str, levels: np.ndarray) -> None:
    """The quantity's scale (log for a loguniform one), its range and its label."""
    e = edges(q, levels)
    if which == "x":
        ax.set_xscale("log" if q.distribution == "loguniform" else "linear")
        ax.set_xlim(e[0], e[-1])
        ax.set_xlabel(_qlabel(q))
    else:
        ax.set_yscale("log" if q.distribution == "loguniform" else "linear")
        ax.set_ylim(e[0], e[-1])
        ax.set_ylabel(_qlabel(q, 40))


def _save(fig: plt.Figure, path: Path, tight: bool = True) -> Path:
    if tight:
        fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


def robustness_map(spec: Spec, rows: dict[str, np.ndarray], path: Path) -> Path:
    """The criterion over the grid, one panel per law, one colour scale, the bound as a contour."""
    qa, qb = spec.quantities
    na, nb = spec.levels
    col = spec.criterion_column
    fig, axes = plt.subplots(1, len(spec.laws), figsize=(5.6 * len(spec.laws), 4.8), squeeze=False)
    vals = [np.asarray(law_rows(rows, law)[col], dtype=float) for law in spec.laws]
    finite = np.concatenate([v[np.isfinite(v)] for v in vals]) if vals else np.array([1.0])
    vmax = max(float(np.max(finite)) if finite.size else 1.0, spec.bound * 10)
    norm = LogNorm(vmin=FLOOR, vmax=vmax)
    im = None
    for ax, law, v in zip(axes[0], spec.laws, vals):
        r = law_rows(rows, law)
        a = r[qa.name].reshape(na, nb)
        b = r[qb.name].reshape(na, nb)
        z = v.reshape(na, nb)
        failed = ~np.isfinite(z)
        # Rows of the image are b's levels, columns a's; cells between the edges.
        im = ax.pcolormesh(edges(qa, a[:, 0]), edges(qb, b[0, :]), np.maximum(np.where(failed, np.nan, z), FLOOR).T,
                           norm=norm, cmap="viridis", shading="flat")
        if failed.any():
            ax.scatter(a[failed], b[failed], marker="x", color="red", s=14, lw=0.8,
                       label=f"diverged or failed ({int(failed.sum())})")
        zz = np.where(failed, vmax * 10, z)
        if np.nanmin(zz) <= spec.bound <= np.nanmax(zz) and min(na, nb) > 1:
            ax.contour(a, b, zz, levels=[spec.bound], colors=[BOUND_STYLE["color"]], linewidths=BOUND_STYLE["lw"]).set(
                path_effects=BOUND_STYLE["path_effects"])
            ax.add_line(Line2D([], [], label=f"the {spec.bound:g} % bound", **BOUND_STYLE))  # type: ignore[arg-type]
        for m in spec.marks:
            if qa.name in m.at and qb.name in m.at:
                ax.plot(m.at[qa.name], m.at[qb.name], marker="*", ms=14, color="orange", mec="black",
                        ls="none", label=m.label)
        npass = int(np.sum(r["passed"]))
        ax.set_title(f"{LABEL.get(law, law)}: {npass} of {len(z.ravel())} grid points meet {spec.bound:g} %")
        _axis(ax, qa, "x", a[:, 0])
        _axis(ax, qb, "y", b[0, :])
        _legend(ax, loc="lower left", fontsize=8, framealpha=0.85)
    if im is not None:
        fig.colorbar(im, ax=list(axes[0]), label=textwrap.fill(f"{metric_words(spec)}, log scale", 50), shrink=0.9)
    fig.suptitle(textwrap.fill(f"{spec.title} ({spec.base.scenario} base run)", 110), fontsize=10)
    fig.set_layout_engine("constrained")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sweep(spec: Spec, rows: dict[str, np.ndarray], path: Path) -> Path:
    """A grid of one quantity: the criterion against it, both laws in one panel, the bound; runs
    that diverged or failed have no value to draw, so they sit in a labelled band above the
    axis, where they cannot be read as the best runs."""
    (q,) = spec.quantities
    col = spec.criterion_column
    fig, (band, ax) = plt.subplots(2, 1, figsize=(6.6, 4.9), sharex=True, gridspec_kw={"height_ratios": (1, 8)},
                                   layout="constrained")
    band.set_label("diverged band")
    colors = {"srasmc": "tab:blue", "smc": "tab:red"}
    markers = {"srasmc": "o", "smc": "s"}
    levels = np.array([])
    lost = 0
    for i, law in enumerate(spec.laws):
        r = law_rows(rows, law)
        x = np.asarray(r[q.name], dtype=float)
        v = np.asarray(r[col], dtype=float)
        order = np.argsort(x)
        x, v = x[order], v[order]
        levels = x
        ok = np.isfinite(v)
        # NaN where a run has no value: the line breaks there instead of bridging the gap.
        ax.plot(x, np.where(ok, np.maximum(np.where(ok, v, 1.0), FLOOR), np.nan), marker=markers.get(law, "o"), ms=3,
                color=colors.get(law), label=LABEL.get(law, law))
        if (~ok).any():
            lost += int((~ok).sum())
            band.scatter(x[~ok], np.full(int((~ok).sum()), i), marker="x", s=30, color=colors.get(law),
                         label=f"{LABEL.get(law, law)}: {int((~ok).sum())} diverged or failed")
    band.set_ylim(-0.8, len(spec.laws) - 0.2)
    band.set_yticks([])
    band.set_ylabel("diverged\nor failed", rotation=0, ha="right", va="center", fontsize=8)
    band.grid(True, axis="x", alpha=0.3)
    if lost:
        _legend(band, fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    else:
        band.text(0.5, 0.5, "none", transform=band.transAxes, ha="center", va="center", fontsize=8, color="0.4")
    ax.axhline(spec.bound, color="black", ls="--", lw=1, label=f"the {spec.bound:g} % bound")
    ax.set_yscale("log")
    _axis(ax, q, "x", levels)
    band.tick_params(labelbottom=False)
    ax.set_ylabel(textwrap.fill(metric_words(spec), 38), fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    _legend(ax, fontsize=8, loc="best")
    band.set_title(textwrap.fill(f"{spec.title} ({spec.base.scenario} base run)", 80), fontsize=9)
    return _save(fig, path, tight=False)


def cdfs(spec: Spec, rows: dict[str, np.ndarray], path: Path) -> Path:
    """Empirical CDF of the criterion per law; one curve per radius in a nested design."""
    col = spec.criterion_column
    fig, axes = plt.subplots(1, len(spec.laws), figsize=(5.6 * len(spec.laws), 4.2), squeeze=False, sharey=True)
    for ax, law in zip(axes[0], spec.laws):
        r = law_rows(rows, law)
        groups = [(f"+-{lv * 100:g} %", r["level"] == lv) for lv in spec.radii] if spec.radii else [("all", np.ones(len(r[col]), bool))]
        cmap = plt.get_cmap("plasma")
        for k, (name, sel) in enumerate(groups):
            v = np.asarray(r[col], dtype=float)[sel]
            v = np.where(np.isfinite(v), np.maximum(v, FLOOR), np.inf)
            xs = np.sort(v)
            ys = np.arange(1, len(xs) + 1) / len(xs)
            share = float(np.mean(r["passed"][sel]))
            ax.step(xs[np.isfinite(xs)], ys[np.isfinite(xs)], where="post",
                    color=cmap(k / max(1, len(groups) - 1) * 0.85), lw=1.3, label=f"{name}: {share * 100:.1f} % pass")
        ax.axvline(spec.bound, color="black", ls="--", lw=1)
        ax.axhline(0.95, color="gray", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_xlabel(f"{col} (worst axis)")
        ax.set_title(LABEL.get(law, law))
        ax.grid(True, which="both", alpha=0.3)
        # Below the panel: over it, the legend would hide the curves it names.
        _legend(ax, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=min(3, len(groups)), frameon=False)
    axes[0][0].set_ylabel("share of samples with at most this error")
    fig.suptitle(textwrap.fill(f"{spec.title} (dashed: the {spec.bound:g} % bound; diverged runs never reach 1)", 130),
                 fontsize=10)
    fig.set_layout_engine("constrained")
    return _save(fig, path, tight=False)


def radius_share(spec: Spec, heads: dict[str, Headline], path: Path) -> Path:
    """The share of samples within each radius that meets the bound, per law, with 95 % intervals."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    colors = {"srasmc": "tab:blue", "smc": "tab:red"}
    for law, h in heads.items():
        rr = np.array([row.radius for row in h.table]) * 100
        sh = np.array([row.share for row in h.table])
        ci = np.array([wilson(row.passed, row.inside) for row in h.table])
        ax.plot(rr, sh * 100, marker="o", color=colors.get(law), label=LABEL.get(law, law))
        ax.fill_between(rr, ci[:, 0] * 100, ci[:, 1] * 100, color=colors.get(law), alpha=0.15)
    ax.axhline(95, color="gray", ls=":", lw=1)
    ax.set_xlabel("uniform uncertainty radius: every factor within 1 +- r [%]")
    ax.set_ylabel(f"samples meeting {spec.bound:g} % [%]")
    ax.set_ylim(-3, 103)
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title(textwrap.fill(spec.title, 80), fontsize=9)
    return _save(fig, path)


def sobol_bars(spec: Spec, res: dict[str, Sobol], path: Path) -> Path:
    fig, axes = plt.subplots(1, len(res), figsize=(5.8 * len(res), 4.2), squeeze=False, sharey=True)
    for ax, (law, s) in zip(axes[0], res.items()):
        x = np.arange(len(s.names))
        ax.bar(x - 0.2, s.s1, 0.4, yerr=s.s1_conf, capsize=2, label="first order S1", color="tab:cyan")
        ax.bar(x + 0.2, s.st, 0.4, yerr=s.st_conf, capsize=2, label="total order ST", color="tab:purple")
        ax.set_xticks(x, s.names, rotation=45, ha="right")
        ax.axhline(0, color="black", lw=0.6)
        ax.set_title(f"{LABEL.get(law, law)}" + (f" ({s.replaced} runs without a figure set to the worst)" if s.replaced else ""))
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    metric = ("log10 " if spec.sensitivity_log else "") + spec.sensitivity_metric
    axes[0][0].set_ylabel(f"Sobol index of {metric} (95 % intervals)")
    fig.suptitle(textwrap.fill(spec.title, 130), fontsize=10)
    return _save(fig, path)
