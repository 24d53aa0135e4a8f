"""An identification as data: the TOML spec, read and checked against the plant FMU and the
records before any work starts. Every mistake is one `UsageError` line naming the key, the value
and what is allowed.

    title = "..."
    [estimate]                  # the parameters to fit: start and bounds, within the FMU's range
    Kpp = { start = 0.1, min = 0.01, max = 1.0 }
    [fixed]                     # known values (the mass from a scale, the amplifiers); the rest
    m = 1.3872                  # keep the plant FMU's start values (the paper's)
    per_experiment = ["dead_band_y"]   # estimated once per experiment instead of shared
    [[experiment]]              # one per record; role "fit" (default) or "validate"
    name = "move"
    file = "move.csv"           # relative to the spec
    initial = { theta0 = -0.5, dtheta0 = 0.0 }   # optional: the known start (else estimated)
    [sensors]                   # the records' encoders, counts per revolution (0 or absent: exact),
    counts_theta = 4096         # and their noise [rad] (what a design expects; a fit measures it)
    counts_psi = 8192
    noise_theta = 4.4e-4
    [[design]]                  # `identify --design`: an experiment to run on the rig, our controller
    name = "sine"               # tracking the reference its settings give, about a hover
    stop_time = 8.0
    controller = { reference = "sine", sine_amp_theta = 0.2, sine_amp_psi = 0.6, sine_omega = 2.0 }
    [fit]
    window = 0.5                # [s] multiple-shooting window
    starts = 4                  # multi-start: the spec's start and 3 more
    bootstrap = 8               # parametric-bootstrap refits: the encoders' bias and the intervals
    seed = 1
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..spec.specfile import spec_count, spec_number, spec_table
from ..spec.validate import UsageError, Variable, check_value, nearest, read_spec
from .record import Record, read

TOP_KEYS = ("title", "estimate", "fixed", "per_experiment", "experiment", "sensors", "fit", "design")
SENSOR_KEYS = ("counts_theta", "counts_psi", "noise_theta", "noise_psi")
DESIGN_KEYS = ("name", "stop_time", "law", "controller")
LAWS = ("smc", "srasmc")
BOUND_KEYS = ("start", "min", "max")
EXPERIMENT_KEYS = ("name", "file", "role", "initial")
FIT_KEYS = ("window", "starts", "bootstrap", "seed")
ROLES = ("fit", "validate")
# What eq. (1) and the rig's motors are made of: what can be estimated.
ESTIMABLE = ("m", "g", "l", "Jp", "Dp", "Jy", "Dy", "Kpp", "Kpy", "Kyp", "Kyy", "tau_p", "tau_y", "dead_band_p",
             "dead_band_y")
# What a replay may also be told: the amplifiers (the record's voltages are checked against them)
# and the integrator.
FIXABLE = ESTIMABLE + ("Vp_max", "Vy_max", "integrator", "h_max")
# Not for a replay: it simulates the true angles, without the sensors, the disturbance or the
# stops (a record that hits a stop is not a record of eq. 1).
NOT_REPLAYED = {
    **{k: "the replay simulates the true angles; the records' encoders and noise are described in [sensors]"
       for k in ("counts_theta", "counts_psi")},
    **{k: "the replay simulates the true angles; the records' encoders and noise are described in [sensors]"
       for k in ("noise_theta", "noise_psi", "noise_dtheta", "noise_dpsi", "seed")},
    **{k: "an identification record has no modelled disturbance" for k in ("d_amp_theta", "d_amp_psi", "d_omega")},
    **{k: "the replay has no stops: cut a record where the beam hits one" for k in ("pitch_stop", "theta_min", "theta_max",
                                                                                     "restitution")},
    **{k: "the window starts are the identification's own; a known start of a record is its experiment's `initial`"
       for k in ("theta0", "psi0", "dtheta0", "dpsi0", "Vp_lag0", "Vy_lag0")},
}
INITIAL = ("theta0", "psi0", "dtheta0", "dpsi0")
MAX_STARTS = 64
MAX_BOOTSTRAP = 1000
MAX_COUNTS = 1 << 30


@dataclass(frozen=True)
class Estimated:
    name: str
    start: float
    lo: float
    hi: float
    per_experiment: bool


@dataclass(frozen=True)
class Experiment:
    record: Record
    role: str
    initial: dict[str, float]


@dataclass(frozen=True)
class Design:
    """An experiment to design: the lab's controller (ours) tracking a reference about a hover."""

    name: str
    stop_time: float
    law: str
    controller: dict[str, Any]


@dataclass(frozen=True)
class IdentifySpec:
    path: Path
    title: str
    estimate: tuple[Estimated, ...]
    fixed: dict[str, Any]
    experiments: tuple[Experiment, ...]
    counts: tuple[int, int]
    noise: tuple[float, float]
    designs: tuple[Design, ...]
    window: float
    starts: int
    bootstrap: int
    seed: int
    raw: dict[str, Any]

    @property
    def fitted(self) -> tuple[Experiment, ...]:
        return tuple(e for e in self.experiments if e.role == "fit")

    @property
    def validated(self) -> tuple[Experiment, ...]:
        return tuple(e for e in self.experiments if e.role == "validate")

    @property
    def sha256(self) -> str:
        return hashlib.sha256(json.dumps(self.raw, sort_keys=True, default=str).encode()).hexdigest()


def _variable(where: str, name: str, plant: dict[str, Variable], allowed: tuple[str, ...]) -> Variable:
    if name in NOT_REPLAYED:
        raise UsageError(f"{where}.{name}: not for an identification: {NOT_REPLAYED[name]}")
    if name not in allowed or name not in plant:
        raise UsageError(f"{where}.{name}: not a plant parameter an identification sets{nearest(name, allowed)}; "
                         f"allowed: {', '.join(allowed)}")
    return plant[name]


def _estimated(name: str, v: Any, var: Variable) -> tuple[float, float, float]:
    where = f"estimate.{name}"
    t = spec_table(where, v, BOUND_KEYS)
    for k in BOUND_KEYS:
        if k not in t:
            raise UsageError(f"{where}: missing `{k}`; expected {{ start = ..., min = ..., max = ... }}")
    start, lo, hi = (spec_number(f"{where}.{k}", t[k]) for k in BOUND_KEYS)
    if not lo < hi:
        raise UsageError(f"{where}: min = {lo:g} must be below max = {hi:g}")
    if not lo <= start <= hi:
        raise UsageError(f"{where}.start = {start:g}: outside [min, max] = [{lo:g}, {hi:g}]")
    for k, x in (("min", lo), ("max", hi)):
        check_value(f"{where}.{k}", var, x)
    if name in ("tau_p", "tau_y") and 0 < lo < 1e-6:
        raise UsageError(f"{where}.min = {lo:g}: a lag is 0 (none) or at least 1e-6 s; allowed: 0 or >= 1e-6")
    return start, lo, hi


def load(path: Path, plant: dict[str, Variable], controller: dict[str, Variable], designing: bool = False) -> IdentifySpec:
    """The spec in `path`, checked against the FMUs' variables and its records (not read when
    `designing`: a design makes the records)."""
    d = read_spec(path, "identification spec")
    spec_table("identification spec", d, TOP_KEYS)
    title = d.get("title", path.stem)
    if not isinstance(title, str):
        raise UsageError(f"title = {title!r}: expected a string")

    est_raw = spec_table("estimate", d.get("estimate", {}), FIXABLE + tuple(NOT_REPLAYED))
    if not est_raw:
        raise UsageError(f"estimate: no parameter to estimate; allowed: {', '.join(ESTIMABLE)}")
    fixed_raw = spec_table("fixed", d.get("fixed", {}), FIXABLE + tuple(NOT_REPLAYED))
    fixed: dict[str, Any] = {}
    for k, v in fixed_raw.items():
        fixed[k] = check_value(f"fixed.{k}", _variable("fixed", k, plant, FIXABLE), v)
        if k in est_raw:
            raise UsageError(f"fixed.{k}: also in [estimate]; a parameter is estimated or fixed, not both")
    per = d.get("per_experiment", [])
    if not isinstance(per, list) or not all(isinstance(x, str) for x in per):
        raise UsageError(f"per_experiment = {per!r}: expected a list of names from [estimate]")
    for x in per:
        if x not in est_raw:
            raise UsageError(f"per_experiment: {x!r} is not estimated{nearest(x, list(est_raw))}; allowed: {', '.join(est_raw)}")
    estimate = []
    for k, v in est_raw.items():
        var = _variable("estimate", k, plant, ESTIMABLE)
        estimate.append(Estimated(k, *_estimated(k, v, var), per_experiment=k in per))

    fit = spec_table("fit", d.get("fit", {}), FIT_KEYS)
    window = spec_number("fit.window", fit.get("window", 0.5))
    starts = spec_count("fit.starts", fit.get("starts", 4), 1)
    bootstrap = spec_count("fit.bootstrap", fit.get("bootstrap", 8), 0)
    sens = spec_table("sensors", d.get("sensors", {}), SENSOR_KEYS)
    counts = tuple(spec_count(f"sensors.{k}", sens.get(k, 0), 0) for k in SENSOR_KEYS[:2])
    noise = tuple(spec_number(f"sensors.{k}", sens.get(k, 0.0)) for k in SENSOR_KEYS[2:])
    for k, c in zip(SENSOR_KEYS, (*counts, *noise)):
        check_value(f"sensors.{k}", plant[k], c)
    designs = []
    if not isinstance(d.get("design", []), list):
        raise UsageError("design: expected [[design]] tables (an array of tables), got a single table")
    for i, e in enumerate(d.get("design", [])):
        where = f"design[{i}]"
        e = spec_table(where, e, DESIGN_KEYS)
        name = e.get("name", f"design{i + 1}")
        if not isinstance(name, str) or not name.isidentifier():
            raise UsageError(f"{where}.name = {name!r}: expected a name of letters, digits and _")
        stop = spec_number(f"{where}.stop_time", e.get("stop_time", 8.0))
        if not window <= stop <= 600:
            raise UsageError(f"{where}.stop_time = {stop:g} s: allowed {window:g} (fit.window) to 600 s")
        law = e.get("law", "smc")
        if law not in LAWS:
            raise UsageError(f"{where}.law = {law!r}: not a law{nearest(str(law), LAWS)}; allowed: {', '.join(LAWS)}")
        ctrl = spec_table(f"{where}.controller", e.get("controller", {}), tuple(controller))
        for k, v in ctrl.items():
            check_value(f"{where}.controller.{k}", controller[k], v)
        designs.append(Design(name, stop, law, dict(ctrl)))
    seed = spec_count("fit.seed", fit.get("seed", 1), 0)
    if starts > MAX_STARTS:
        raise UsageError(f"fit.starts = {starts}: at most {MAX_STARTS}")
    if bootstrap > MAX_BOOTSTRAP:
        raise UsageError(f"fit.bootstrap = {bootstrap}: at most {MAX_BOOTSTRAP}")

    def limit(name: str) -> float:
        return float(fixed.get(name, plant[name].start))

    exps_raw = d.get("experiment", [])
    if designing:
        if not designs:
            raise UsageError("design: no [[design]] table; --design needs the experiments to design")
        exps_raw = []
    elif not isinstance(exps_raw, list) or not exps_raw:
        raise UsageError("experiment: no experiment; expected [[experiment]] tables with name and file")
    experiments: list[Experiment] = []
    names: set[str] = set()
    for i, e in enumerate(exps_raw):
        where = f"experiment[{i}]"
        e = spec_table(where, e, EXPERIMENT_KEYS)
        name = e.get("name", f"experiment{i + 1}")
        if not isinstance(name, str) or not name or name in names:
            raise UsageError(f"{where}.name = {name!r}: expected a name not used by another experiment")
        names.add(name)
        f = e.get("file")
        if not isinstance(f, str):
            raise UsageError(f"{where}.file = {f!r}: expected the path of a CSV record (relative to the spec)")
        role = e.get("role", "fit")
        if role not in ROLES:
            raise UsageError(f"{where}.role = {role!r}: not a role{nearest(str(role), ROLES)}; allowed: {', '.join(ROLES)}")
        init = spec_table(f"{where}.initial", e.get("initial", {}), INITIAL)
        initial = {k: spec_number(f"{where}.initial.{k}", v) for k, v in init.items()}
        rec = read(name, (path.parent / f).resolve(), limit("Vp_max"), limit("Vy_max"))
        if rec.duration < window:
            raise UsageError(f"{where}: the record lasts {rec.duration:g} s, shorter than fit.window = {window:g} s; "
                             "a record must hold at least one window")
        experiments.append(Experiment(rec, role, initial))
    if not designing and not any(e.role == "fit" for e in experiments):
        raise UsageError("experiment: every experiment validates; at least one must have role = \"fit\"")
    dts = [e.record.dt for e in experiments] or [2e-3]
    if window < 10 * max(dts):
        raise UsageError(f"fit.window = {window:g} s: shorter than 10 samples of the coarsest record ({max(dts):g} s); "
                         "a window must hold enough samples to fit its own start")
    return IdentifySpec(path, title, tuple(estimate), fixed, tuple(experiments), (counts[0], counts[1]),
                        (noise[0], noise[1]), tuple(designs), window, starts, bootstrap, seed, d)
