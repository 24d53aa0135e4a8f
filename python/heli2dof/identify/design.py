"""Designing the experiments before anyone runs them (`heli2dof identify SPEC --design`).

The pitch is open-loop unstable, so a lab excites its rig in closed loop: our controller, with its
model set to the lab's best guess (the spec's starts and fixed values), tracks a reference about a
hover, the built-in ones (a sine on both axes, a minimum-jerk move, a step), within the
amplifiers (the controller clamps to them) and the pitch stops. Each [[design]] is simulated
through the two FMUs on the plant of that guess, with the spec's encoders and noise, and gives:

- the record a lab should expect (its voltages are the input to apply, should a lab rather
  replay them open loop about a hover it holds otherwise), and the controller settings that
  produce it on the rig (excite.toml, a scenario variant per design);
- the intervals the fit would give: the expected Fisher matrix of the multiple-shooting problem
  at the guess (each window's start state projected out, as in the fit), with each channel's
  noise the spec's plus the encoder's rounding (q^2 / 12), and the directions it leaves
  undetermined. These are a design's intervals: they leave out the encoders' bias, which the fit's
  bootstrap takes off;
- identify.toml: the identification spec for the designed records, ready to run once the lab has
  replaced them with its own recordings."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .fit import open_replay
from .model import Layout, Problem, layout
from .record import Record, write
from .spec import Experiment, IdentifySpec
from .stats import Z95, reduced, relative_scale, subspace
from .synth import Experiment as Run
from .synth import run

PITCH_STOP = 0.5585  # the plant FMU's default stops [rad]


@dataclass(frozen=True)
class Designed:
    name: str
    record: dict[str, np.ndarray]
    peak: tuple[float, float]  # |Vp|, |Vy| [V]
    saturated: tuple[float, float]  # fraction of samples at the amplifier
    theta_range: tuple[float, float]


@dataclass(frozen=True)
class DesignResult:
    spec: IdentifySpec
    runs: tuple[Designed, ...]
    labels: tuple[str, ...]
    values: np.ndarray
    half95: np.ndarray  # NaN where not identifiable
    identifiable: np.ndarray
    singular: np.ndarray
    null: tuple[dict[str, float], ...]
    sigma: tuple[float, float]
    prior: dict[str, float]


def prior(spec: IdentifySpec, nominal: dict[str, float]) -> dict[str, float]:
    """The lab's best guess: the starts of what is estimated, the fixed values, the rest nominal."""
    out = {k: float(v) for k, v in spec.fixed.items() if isinstance(v, (int, float))}
    out.update({e.name: e.start for e in spec.estimate})
    return out


def design(spec: IdentifySpec, plant_fmu: Path, engine: Any, nominal: dict[str, float], out: Path) -> DesignResult:
    guess = prior(spec, nominal)
    rig = {"Vp_max": guess.get("Vp_max", nominal["Vp_max"]), "Vy_max": guess.get("Vy_max", nominal["Vy_max"]),
           "counts_theta": spec.counts[0], "counts_psi": spec.counts[1], "noise_theta": spec.noise[0],
           "noise_psi": spec.noise[1]}
    truth = {k: v for k, v in guess.items() if k not in ("Vp_max", "Vy_max")}
    runs: list[Designed] = []
    experiments: list[Experiment] = []
    true_states: list[dict[str, np.ndarray]] = []
    for i, d in enumerate(spec.designs):
        r = run(engine, truth, Run(d.name, d.controller, d.stop_time, spec.seed + i), d.law, rig, states=True)
        lim = (rig["Vp_max"], rig["Vy_max"])
        runs.append(Designed(d.name, r, (float(np.max(np.abs(r["Vp"]))), float(np.max(np.abs(r["Vy"])))),
                             tuple(float(np.mean(np.abs(r[c]) >= 0.999 * v)) for c, v in zip(("Vp", "Vy"), lim)),  # type: ignore[arg-type]
                             (float(np.min(r["true_theta"])), float(np.max(r["true_theta"])))))
        rec = Record(d.name, out / "records" / f"{d.name}.csv", r["time"], r["Vp"], r["Vy"], r["theta"], r["psi"])
        experiments.append(Experiment(rec, "fit", {}))
        true_states.append(r)
    qs = [2 * math.pi / c if c > 0 else 0.0 for c in spec.counts]
    sigma = tuple(max(1e-9, math.sqrt(n * n + q * q / 12)) for n, q in zip(spec.noise, qs))
    lay = layout(spec, tuple(experiments), (sigma[0], sigma[1]))
    x = np.empty(lay.n)
    for j, p in enumerate(lay.params):
        x[j] = guess[p.name] / p.scale
    for w, win in enumerate(lay.windows):
        st = true_states[win.experiment]
        i0 = lay.start_index(w, 0)
        x[i0:i0 + 4] = [st[f"true_{k}"][win.start] for k in ("theta", "psi", "dtheta", "dpsi")]
    problem = Problem(lay, open_replay(plant_fmu, lay), nominal)
    J = problem.jacobian(x)
    return _expected(spec, lay, x, J, problem, tuple(runs), (sigma[0], sigma[1]), guess)


def _expected(spec: IdentifySpec, lay: Layout, x: np.ndarray, J: np.ndarray, problem: Problem,
              runs: tuple[Designed, ...], sigma: tuple[float, float], guess: dict[str, float]) -> DesignResult:
    rel = relative_scale(lay, x)
    unit = np.array([p.scale for p in lay.params])
    Jr = reduced(lay, J, problem.window_slices()) * (rel / unit)
    labels = tuple(p.label for p in lay.params)
    sub = subspace(Jr, labels)
    cov = (sub.Vd / sub.Sd**2) @ sub.Vd.T
    half = np.where(sub.identifiable, Z95 * np.sqrt(np.clip(np.diag(cov), 0, None)) * rel, np.nan)
    identifiable, ratio = sub.identifiable, sub.ratio
    null = tuple(d.weights for d in sub.null)
    values = np.array([x[j] * p.scale for j, p in enumerate(lay.params)])
    return DesignResult(spec, runs, labels, values, half, identifiable, ratio, null, sigma, guess)


def markdown(res: DesignResult) -> str:
    spec = res.spec
    L = [f"# Experiment design: {spec.title}", "",
         f"{len(res.runs)} experiment{'s' if len(res.runs) > 1 else ''} designed on the lab's best guess of the plant "
         f"(the spec's starts), with encoders of {spec.counts[0]} / {spec.counts[1]} counts and noise "
         f"{spec.noise[0]:g} / {spec.noise[1]:g} rad; {int(np.sum(res.identifiable))} of {len(res.labels)} parameters "
         "identifiable from them.", ""]
    if res.null:
        L += ["**Not identifiable from this design:** " + "; ".join(", ".join(f"{k} {v:+.2f}" for k, v in d.items())
                                                                 for d in res.null)
              + " (relative changes that leave every angle as it is). Fix one of them, or add an experiment that moves it.", ""]
    L += ["## The experiments", "", "Our controller (its model set to the guess) tracks each reference; run it on the rig "
          "with the settings in `excite.toml`, record the voltages and the angles, and put the records where "
          "`identify.toml` expects them (`records/NAME.csv`).", "",
          "| experiment | law | reference settings | duration [s] | peak Vp / Vy [V] | at the amplifier Vp / Vy | pitch range [rad] |",
          "|---|---|---|---|---|---|---|"]
    for d, r in zip(spec.designs, res.runs):
        settings = ", ".join(f"{k} = {v}" for k, v in d.controller.items())
        inside = "" if max(abs(r.theta_range[0]), abs(r.theta_range[1])) < PITCH_STOP else " (reaches a stop)"
        L.append(f"| {d.name} | {d.law} | {settings} | {d.stop_time:g} | {r.peak[0]:.3g} / {r.peak[1]:.3g} | "
                 f"{100 * r.saturated[0]:.1f} % / {100 * r.saturated[1]:.1f} % | [{r.theta_range[0]:.3f}, {r.theta_range[1]:.3f}]{inside} |")
    L += ["", "## The intervals to expect", "",
          f"From the expected Fisher matrix at the guess (each window's start projected out; noise per channel "
          f"{1e3 * res.sigma[0]:.3g} / {1e3 * res.sigma[1]:.3g} mrad with the encoders' rounding). The fit's own "
          "intervals will be wider where the encoders bias it (its bootstrap measures that).", "",
          "| parameter | guess | expected 95 % half-width | relative |", "|---|---|---|---|"]
    for lab, v, h, ok in zip(res.labels, res.values, res.half95, res.identifiable):
        if ok:
            L.append(f"| {lab} | {v:.5g} | {h:.3g} | {100 * h / abs(v):.2f} % |" if v else f"| {lab} | {v:.5g} | {h:.3g} | - |")
        else:
            L.append(f"| {lab} | {v:.5g} | not identifiable | - |")
    L += ["", "Singular values of the relative sensitivity: " + ", ".join(f"{s:.2e}" for s in res.singular), ""]
    return "\n".join(L)


def spec_toml(res: DesignResult, source: Path) -> str:
    """The identification spec for the designed records: the source spec with its experiments
    replaced by the designs' (`records/NAME.csv`), its [[design]] tables left out."""
    import tomllib

    raw = tomllib.loads(source.read_text())
    lines = [f"# Written by `heli2dof identify {source.name} --design`: the identification of the designed",
             "# experiments. Replace records/*.csv by the rig's recordings (same columns), then run",
             "# `heli2dof identify` on this file.", f'title = "{res.spec.title}"', ""]

    def value(v: Any) -> str:
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, bool):
            return "true" if v else "false"
        return repr(v)

    for table in ("estimate", "fixed", "sensors", "fit"):
        if table in raw:
            lines.append(f"[{table}]")
            lines += [f"{k} = {value(v)}" for k, v in raw[table].items()]
            lines.append("")
    if "per_experiment" in raw:
        lines.insert(5, f"per_experiment = {value(raw['per_experiment'])}")
    for d in res.spec.designs:
        lines += ["[[experiment]]", f'name = "{d.name}"', f'file = "records/{d.name}.csv"', ""]
    return "\n".join(lines)


def excite_toml(res: DesignResult) -> str:
    """A scenario variant per design: what the lab's controller runs (and the scenario job can)."""
    from .synth import EQ1, SAMPLE_PERIOD

    lines = ["# The designed experiments as scenario variants: the controller's settings (its model the guess).",
             "# On the rig: these controller settings; here: --scenario-file excite.toml --variants excite_NAME."]
    g = res.prior
    for d in res.spec.designs:
        ctrl = {**{f"{k}_nom": g[k] for k in EQ1 if k in g}, "Vp_max": g.get("Vp_max", 24.0),
                "Vy_max": g.get("Vy_max", 24.0), "sample_period": SAMPLE_PERIOD, "velocity_source": "filtered",
                "velocity_cutoff": 20.0, "velocity_damping": 0.85, **d.controller}
        plant = {k: v for k, v in g.items()}
        lines += ["", f"[variant.excite_{d.name}]", f'title = "Excitation {d.name} (designed by heli2dof identify --design)"',
                  f'laws = ["{d.law}"]', "plant = { " + ", ".join(f"{k} = {v!r}" for k, v in plant.items()) + " }",
                  "controller = { " + ", ".join(f"{k} = {v!r}" if not isinstance(v, str) else f'{k} = "{v}"'
                                                for k, v in ctrl.items()) + " }"]
    return "\n".join(lines) + "\n"


def write_design(st: Any, res: DesignResult, source: Path) -> None:
    st.path("design.md").write_text(markdown(res))
    st.path("identify.toml").write_text(spec_toml(res, source))
    st.path("excite.toml").write_text(excite_toml(res))
    for r in res.runs:
        d = r.record
        write(st.path(f"records/{r.name}.csv"), d["time"], d["Vp"], d["Vy"], d["theta"], d["psi"])
