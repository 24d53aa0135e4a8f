"""What an identification writes: identify.md (the estimates with their intervals, what the data
determine and what they do not, the fit and the validation), identify.json, estimates.toml (the
calibrated plant as a scenario variant `identified`, the controller's model set to it),
identified.ssv (the same as an SSP parameter set), tune.toml (a tuning spec that tunes on it) and a figure per experiment."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..cmdline.output import Staging
from .run import Result, t_quantile, values_by_name
from .spec import IdentifySpec
from .stats import COMBINATIONS
from .synth import EQ1

VARIANT = "identified"


def _g(x: float, d: int = 5) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{d}g}"


def combination_table(res: Result) -> list[tuple[str, str, float, float | None]]:
    """(name, unit, value, 95 % half-width or None): bias-corrected with the bootstrap."""
    names = list(COMBINATIONS)
    out = []
    b = len(res.combo_boot)
    for c in res.stats.combinations:
        j = names.index(c.name)
        if b >= 2 and c.half95 is not None:
            col = res.combo_boot[:, j]
            value = 2 * c.value - float(np.mean(col))
            half: float | None = t_quantile(b - 1) * float(np.std(col, ddof=1)) * math.sqrt(1 + 1 / b)
        else:
            value, half = c.value, c.half95
        out.append((c.name, c.unit, value, half))
    return out


def markdown(res: Result) -> str:
    spec, st, lay = res.spec, res.stats, res.layout
    L: list[str] = [f"# Identification: {spec.title}", ""]
    n_id = int(np.sum(st.identifiable))
    boot = len(res.boot)
    L += [f"{len(spec.fitted)} experiment{'s' if len(spec.fitted) > 1 else ''} fitted, {len(spec.validated)} validating; "
          f"{lay.n_params} parameters estimated, {n_id} identifiable from these records; "
          f"{len(res.fits)} start{'s' if len(res.fits) > 1 else ''}, {boot} bootstrap replicates; {res.seconds:.0f} s.", ""]
    if st.null:
        L += ["**Not identifiable from these records:** " + "; ".join(_direction(d.weights) for d in st.null)
              + ". Hold one parameter of each such direction at a value known otherwise (the mass, from a scale) "
              "and the rest can be determined; until then they get no interval below.", ""]
    L += ["## The experiments", "", "| experiment | role | samples | interval [s] | duration [s] | file |", "|---|---|---|---|---|---|"]
    for e in spec.experiments:
        r = e.record
        L.append(f"| {r.name} | {e.role} | {len(r.time)} | {r.dt:.6g} | {r.duration:.6g} | `{r.path.name}` |")
    L += ["", "## The estimates", ""]
    if boot >= 2:
        L += [f"95 % intervals from {boot} parametric-bootstrap replicates (t quantile with {boot - 1} degrees of freedom), "
              "the estimate with the replicates' bias taken off; the cluster-robust interval from the Jacobian beside it.", ""]
    else:
        L += ["95 % intervals from the Jacobian (cluster-robust, the windows as clusters). Without a bootstrap the "
              "encoders' bias is not taken off (fit.bootstrap).", ""]
    L += ["| parameter | estimate | 95 % interval | raw estimate | Jacobian interval | start | bounds |", "|---|---|---|---|---|---|---|"]
    for j, p in enumerate(lay.params):
        if st.identifiable[j]:
            est, half = res.corrected[j], res.half95[j]
            iv = f"[{_g(est - half)}, {_g(est + half)}]"
            jac = f"+-{_g(st.half95[j], 3)}"
        else:
            est, iv, jac = st.values[j], "not identifiable", "-"
        at = " (at a bound)" if math.isclose(st.values[j], p.lo, abs_tol=1e-9 * p.scale) or math.isclose(st.values[j], p.hi, abs_tol=1e-9 * p.scale) else ""
        L.append(f"| {p.label} | {_g(est)}{at} | {iv} | {_g(st.values[j])} | {jac} | {_g(p.start)} | [{_g(p.lo)}, {_g(p.hi)}] |")
    L += ["", "## What the data determine", "",
          "Eq. (1) from angles and voltages fixes ratios to the inertias. Each ratio below is determined when no "
          "undetermined direction changes it.", "", "| ratio | unit | value | 95 % interval |", "|---|---|---|---|"]
    for name, unit, value, half in combination_table(res):
        iv = "not determined" if half is None else f"[{_g(value - half)}, {_g(value + half)}]"
        L.append(f"| {name} | {unit} | {_g(value)} | {iv} |")
    L += ["", "Singular values of the relative sensitivity (largest first, relative to it): "
          + ", ".join(f"{s:.2e}" for s in st.singular) + f"; a direction below {1e-6:.0e} is undetermined.", ""]
    ids = [j for j in range(lay.n_params) if st.identifiable[j]]
    if len(ids) > 1:
        L += ["Correlations of the identifiable estimates (from the Jacobian):", "",
              "| | " + " | ".join(lay.params[j].label for j in ids) + " |", "|---|" + "---|" * len(ids)]
        for a in ids:
            L.append(f"| {lay.params[a].label} | " + " | ".join(f"{st.correlation[a, b]:+.2f}" for b in ids) + " |")
        L.append("")
    L += ["## Fit and validation", "",
          f"Windows of {spec.window:g} s, each replayed through the plant FMU from its own fitted start (multiple "
          "shooting). Residuals are recorded minus replayed angles.", "",
          "| experiment | role | theta RMS [rad] | theta worst [rad] | psi RMS [rad] | psi worst [rad] |", "|---|---|---|---|---|---|"]
    for name, (a, b, c, d) in res.fit_quality.items():
        L.append(f"| {name} | fit | {a:.3g} | {b:.3g} | {c:.3g} | {d:.3g} |")
    for name, (a, b, c, d) in res.validation.items():
        L.append(f"| {name} | validate | {a:.3g} | {b:.3g} | {c:.3g} | {d:.3g} |")
    L += ["", "Validation holds every parameter at its estimate and fits only the windows' starts.", "",
          "## Starts", "", "Best first: the least product of the two channels' residual levels after the first pass "
          "(the likelihood with each level estimated); only the best goes on to the second pass.", "", "| start | theta level [mrad] | psi level [mrad] | evaluations | status |",
          "|---|---|---|---|---|"]
    for k, f in enumerate(res.fits):
        status = f.message if f.refined else f"first pass: {f.message}; not refined (it ranks below the best)"
        L.append(f"| {k + 1} | {1e3 * f.sigma[0]:.6g} | {1e3 * f.sigma[1]:.6g} | {f.nfev} | {status} |")
    L += ["", "## Using the calibrated plant", "",
          f"- `estimates.toml`: a scenario variant `{VARIANT}` (the plant's values, and the controller's model set to "
          "them): `cargo xtask scenarios --scenario-file DIR/estimates.toml --variants identified`.",
          "- `identified.ssv`: the same values as an SSP parameter set.",
          "- `tune.toml`: a tuning spec on the calibrated plant: `cargo xtask tune DIR/tune.toml`.", ""]
    return "\n".join(L)


def _direction(w: dict[str, float]) -> str:
    big = sorted(w.items(), key=lambda kv: -abs(kv[1]))
    up = [k for k, v in big if v > 0]
    down = [k for k, v in big if v < 0]
    if up and down:
        return f"{', '.join(up)} up with {', '.join(down)} down (relative changes {', '.join(f'{k} {v:+.2f}' for k, v in big)})"
    return f"{', '.join(up or down)} scaled together (relative changes {', '.join(f'{k} {v:+.2f}' for k, v in big)})"


def variant_toml(res: Result, source: str) -> str:
    vals = values_by_name(res)
    plant = {k: v for k, v in vals.items()}
    controller = {f"{k}_nom": v for k, v in vals.items() if k in EQ1}
    for k in ("Vp_max", "Vy_max"):
        if k in vals:
            controller[k] = vals[k]

    def table(d: dict[str, Any]) -> str:
        return "{ " + ", ".join(f"{k} = {v!r}" for k, v in d.items()) + " }"

    lines = [f"# The plant calibrated by `heli2dof identify` from {source}: the estimates (bias taken off),",
             "# the fixed values, and the controller's model set to them. Per-experiment estimates at their mean.",
             f"[variant.{VARIANT}]", f'title = "Calibrated plant ({res.spec.title})"', f"plant = {table(plant)}",
             f"controller = {table(controller)}", ""]
    return "\n".join(lines)


def to_json(res: Result) -> dict[str, Any]:
    st = res.stats
    return {
        "title": res.spec.title, "seconds": res.seconds, "sigma_rad": list(st.sigma),
        "parameters": [{"name": p.label, "estimate": float(c), "half95": None if not math.isfinite(h) else float(h),
                        "raw": float(v), "jacobian_half95": None if not math.isfinite(jh) else float(jh),
                        "identifiable": bool(ok)}
                       for p, c, h, v, jh, ok in zip(res.layout.params, res.corrected, res.half95, st.values, st.half95,
                                                     st.identifiable)],
        "combinations": [{"name": n, "unit": u, "value": v, "half95": h} for n, u, v, h in combination_table(res)],
        "undetermined": [{"ratio": d.ratio, "relative_changes": d.weights} for d in st.null],
        "singular_values": [float(s) for s in st.singular],
        "fit": {k: dict(zip(("theta_rms", "theta_worst", "psi_rms", "psi_worst"), v)) for k, v in res.fit_quality.items()},
        "validation": {k: dict(zip(("theta_rms", "theta_worst", "psi_rms", "psi_worst"), v)) for k, v in res.validation.items()},
        "starts": [{"sigma_rad": list(f.sigma), "cost": f.cost, "nfev": f.nfev, "message": f.message,
                    "refined": f.refined} for f in res.fits],
        "bootstrap": res.boot.tolist(),
        "values": values_by_name(res),
    }


def figure(res: Result, name: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e = next(x for x in res.spec.experiments if x.record.name == name)
    r = e.record
    fig, ax = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True, constrained_layout=True)
    ax[0].plot(r.time, r.theta, color="0.75", lw=3.0, label="recorded")
    ax[1].plot(r.time, r.psi, color="0.75", lw=3.0, label="recorded")
    for k, (start, th, ps) in enumerate(res.simulated.get(name, [])):
        t = r.time[start:start + len(th)]
        ax[0].plot(t, th, color="C0", lw=1.0, label="replayed, each window from its fitted start" if k == 0 else None)
        ax[1].plot(t, ps, color="C0", lw=1.0)
        ax[2].plot(t, 1e3 * (r.theta[start:start + len(th)] - th), color="C1", lw=0.6, label="theta" if k == 0 else None)
        ax[2].plot(t, 1e3 * (r.psi[start:start + len(ps)] - ps), color="C2", lw=0.6, label="psi" if k == 0 else None)
    ax[0].set_ylabel("theta [rad]")
    ax[1].set_ylabel("psi [rad]")
    ax[2].set_ylabel("recorded - replayed [mrad]")
    ax[2].set_xlabel("time [s]")
    ax[0].legend(loc="best", fontsize=8)
    ax[2].legend(loc="best", fontsize=8)
    ax[0].set_title(f"{res.spec.title}: {name} ({e.role}), the calibrated plant against the record")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(st: Staging, res: Result, plant_fmu: Path, controller_fmu: Path, spec: IdentifySpec) -> None:
    from fmpy import read_model_description

    from ..scenarios.ssp import parameter_set

    st.path("identify.md").write_text(markdown(res))
    st.path("identify.json").write_text(json.dumps(to_json(res), indent=1))
    st.path("estimates.toml").write_text(variant_toml(res, spec.path.name))
    vals = values_by_name(res)
    mds = {"plant": read_model_description(str(plant_fmu), validate=False),
           "controller": read_model_description(str(controller_fmu), validate=False)}
    ssv = {f"plant.{k}": v for k, v in vals.items()}
    ssv.update({f"controller.{k}_nom": v for k, v in vals.items() if k in EQ1})
    st.path("identified.ssv").write_text(parameter_set(VARIANT, mds, ssv))
    tunings = Path(__file__).resolve().parent.parent / "tunings"
    st.path("tune.toml").write_text(
        "# The shipped laboratory-rig tuning (a tenth of its budget) on the calibrated plant:\n"
        "# `cargo xtask tune DIR/tune.toml`. Edit freely; `extends` layers this file over the shipped one.\n"
        f'extends = "{tunings / "laboratory_rig_quick.toml"}"\n'
        f'title = "SRASMC and SMC on the calibrated plant ({spec.title})"\n'
        'scenario_file = "estimates.toml"\n'
        f'variant = "{VARIANT}"\n\n'
        "# The shipped tuning's +-20 % samples scale the plant FMU's start values (the paper's), which the\n"
        "# calibrated plant's own values override: they would all be the calibrated plant. The intervals in\n"
        "# identify.md say how far the calibrated plant can be trusted.\n"
        "[uncertainty]\nn = 0\n")
    for e in spec.experiments:
        figure(res, e.record.name, st.path(f"fit_{e.record.name}.png"))
