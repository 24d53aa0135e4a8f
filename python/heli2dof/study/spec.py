"""A study as data: the TOML spec, read and checked against the FMUs before any work starts.

Every mistake (an unknown key, parameter, design, distribution or metric; an empty or inverted
range; a non-positive count) is one `UsageError` line naming the key, the value and what is
allowed."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..spec.config import LAWS, RunSpec
from ..spec.specfile import scenario_files, variant_runs
from ..spec.specfile import spec_count as _count
from ..spec.specfile import spec_number as _num
from ..spec.specfile import spec_table as _keys
from ..spec.validate import Catalogue, UsageError, check_run, nearest, read_spec

DESIGNS = ("grid", "random", "lhs", "sobol", "saltelli")
DISTRIBUTIONS = ("uniform", "loguniform", "triangular", "normal")
KINDS = ("scale", "absolute")
FMUS = ("plant", "controller")
# A metric name in the spec and the columns it writes (the worst channel first).
METRICS: dict[str, tuple[str, ...]] = {
    "max_error": ("max_error_pct", "max_error_theta_pct", "max_error_psi_pct"),
    "rms_error": ("rms_error_pct", "rms_error_theta_pct", "rms_error_psi_pct"),
    "settling_time": ("settling_time_s", "settling_time_theta_s", "settling_time_psi_s"),
    "total_variation": ("total_variation_V", "total_variation_Vp_V", "total_variation_Vy_V"),
    "peak_voltage": ("peak_voltage_V", "peak_Vp_V", "peak_Vy_V"),
    "hf_rms": ("hf_rms_V", "hf_rms_Vp_V", "hf_rms_Vy_V"),
    "time_saturated": ("saturated_fraction",),
    "refused_updates": ("refused_updates",),
    "bounded": ("bounded",),
}
# The criterion is judged on the worst channel of one of these.
CRITERION_METRICS = ("max_error", "rms_error", "settling_time", "total_variation", "peak_voltage", "hf_rms")
TOP_KEYS = ("title", "scenario", "variant", "scenario_file", "laws", "seed", "chunk_size", "metrics",
            "design", "criterion", "quantity", "mark", "sensitivity")
DESIGN_KEYS = ("kind", "n", "levels", "radii")
QUANTITY_KEYS = ("name", "fmu", "parameter", "parameters", "kind", "distribution", "range", "mode", "mean",
                 "std", "nominal")
MAX_RUNS = 10_000_000


@dataclass(frozen=True)
class Quantity:
    """One uncertain quantity: one or more parameters of one FMU moved together."""

    name: str
    fmu: str
    parameters: tuple[str, ...]
    kind: str
    distribution: str
    low: float  # bounds (uniform, loguniform, triangular); mean - 4 std .. mean + 4 std for normal's plots
    high: float
    mode: float
    mean: float
    std: float
    nominal: float  # the base run's value: 1 for a scale factor
    bases: tuple[float, ...]  # each parameter's value in the base run
    unit: str = ""  # of an absolute quantity whose parameters share one, as the FMU declares it

    @property
    def label(self) -> str:
        """How an axis names it: the quantity, which parameters, and its unit or that it is a
        factor on the base run's value."""
        same = self.parameters == (self.name,)
        what = self.name if same else f"{self.name} ({', '.join(self.parameters)})"
        if self.kind == "scale":
            return f"{what}, factor on the base value"
        return f"{what} [{self.unit}]" if self.unit else what

    def ppf(self, u: Any) -> Any:
        """Unit-cube coordinates to values of the quantity (the inverse of its distribution)."""
        import numpy as np
        from scipy import stats

        u = np.asarray(u, dtype=float)
        if self.distribution == "uniform":
            return self.low + u * (self.high - self.low)
        if self.distribution == "loguniform":
            return np.exp(np.log(self.low) + u * (np.log(self.high) - np.log(self.low)))
        if self.distribution == "triangular":
            c = (self.mode - self.low) / (self.high - self.low)
            return stats.triang.ppf(u, c, loc=self.low, scale=self.high - self.low)
        return stats.norm.ppf(u, loc=self.mean, scale=self.std)


@dataclass(frozen=True)
class Mark:
    label: str
    at: dict[str, float]


@dataclass(frozen=True)
class Spec:
    path: Path
    title: str
    base: RunSpec  # the base scenario's run for the first law (the law is set per run)
    laws: tuple[str, ...]
    seed: int
    chunk_size: int | None
    metrics: tuple[str, ...]
    design: str
    n: int  # samples (saltelli: base samples N)
    levels: tuple[int, ...]  # grid only, one per quantity
    radii: tuple[float, ...]  # nested boxes (random, lhs): the n samples split evenly between them
    criterion_metric: str
    bound: float
    quantities: tuple[Quantity, ...]
    marks: tuple[Mark, ...]
    sensitivity_metric: str
    sensitivity_log: bool
    raw: dict[str, Any]

    @property
    def columns(self) -> tuple[str, ...]:
        """The metric columns written, the criterion's always among them."""
        names = list(self.metrics)
        for m in (self.sensitivity_metric, self.criterion_metric):
            if m not in names:
                names.insert(0, m)
        return tuple(c for m in names for c in METRICS[m])

    @property
    def wants_hf(self) -> bool:
        """Whether a column written is the RMS above 10 Hz, which the engines compute on request."""
        return any(c.startswith("hf_rms") for c in self.columns)

    @property
    def criterion_column(self) -> str:
        return METRICS[self.criterion_metric][0]

    @property
    def sha256(self) -> str:
        """What the results depend on: the spec's content and the base run it resolved to."""
        text = json.dumps({"spec": self.raw, "base": repr(self.base)}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def all_scale(self) -> bool:
        """Every quantity a scale factor about 1: then each sample has a radius."""
        return all(q.kind == "scale" and q.nominal == 1.0 for q in self.quantities)








def _base_value(base: RunSpec, cat: Catalogue, fmu: str, name: str) -> float:
    """The parameter's value in the base run: the scenario's, or the FMU's start value."""
    var = cat.variable(f"{fmu}.{name}", fmu, name)
    if fmu == "plant":
        if name in base.plant:
            return float(base.plant[name])
        return float(var.start) * base.plant_scale.get(name, 1.0)
    return float(base.controller.get(name, var.start))


def _quantity(where: str, q: Any, base: RunSpec, cat: Catalogue) -> Quantity:
    q = _keys(where, q, QUANTITY_KEYS)
    fmu = q.get("fmu", "plant")
    if fmu not in FMUS:
        raise UsageError(f"{where}.fmu = {fmu!r}: allowed: {', '.join(FMUS)}")
    if ("parameter" in q) == ("parameters" in q):
        raise UsageError(f"{where}: give exactly one of parameter = \"NAME\" or parameters = [\"NAME\", ...]")
    params = [q["parameter"]] if "parameter" in q else q["parameters"]
    if not isinstance(params, list) or not params or not all(isinstance(p, str) for p in params):
        raise UsageError(f"{where}.parameters = {params!r}: expected a non-empty list of parameter names")
    kind = q.get("kind", "scale")
    if kind not in KINDS:
        raise UsageError(f"{where}.kind = {kind!r}: allowed: {', '.join(KINDS)}")
    dist = q.get("distribution", "uniform")
    if dist not in DISTRIBUTIONS:
        raise UsageError(f"{where}.distribution = {dist!r}: unknown{nearest(str(dist), DISTRIBUTIONS)}; "
                         f"allowed: {', '.join(DISTRIBUTIONS)}")
    for p in params:
        var = cat.variable(f"{where}.parameters: {p!r}", fmu, p)
        if var.type != "Real":
            raise UsageError(f"{where}: {p} is {var.type}; only Real parameters can be uncertain")
    low = high = mode = mean = std = math.nan
    if dist == "normal":
        for k in ("range", "mode"):
            if k in q:
                raise UsageError(f"{where}.{k}: a normal distribution takes mean and std, not {k}")
        mean, std = _num(f"{where}.mean", q.get("mean")), _num(f"{where}.std", q.get("std"))
        if std <= 0:
            raise UsageError(f"{where}.std = {std!r}: must be > 0")
        low, high = mean - 4 * std, mean + 4 * std
    else:
        r = q.get("range")
        if not isinstance(r, list) or len(r) != 2:
            raise UsageError(f"{where}.range = {r!r}: expected [LOW, HIGH]")
        low, high = _num(f"{where}.range[0]", r[0]), _num(f"{where}.range[1]", r[1])
        if not low < high:
            raise UsageError(f"{where}.range = {r!r}: empty; LOW must be < HIGH")
        if dist == "loguniform" and low <= 0:
            raise UsageError(f"{where}.range = {r!r}: a loguniform range must be > 0")
        if dist == "triangular":
            mode = _num(f"{where}.mode", q.get("mode"))
            if not low <= mode <= high:
                raise UsageError(f"{where}.mode = {mode!r}: must lie in the range [{low:g}, {high:g}]")
    nominal = 1.0 if kind == "scale" else _base_value(base, cat, fmu, params[0])
    nominal = _num(f"{where}.nominal", q.get("nominal", nominal))
    # Both ends of the range must be values the FMU accepts (samples of a normal may still fall
    # outside: they become rows with the FMU's refusal, as on a real import).
    if dist != "normal":
        from ..spec.validate import check_value
        for p in params:
            var = cat.variable(p, fmu, p)
            for end in (low, high):
                v = end * _base_value(base, cat, fmu, p) if kind == "scale" else end
                check_value(f"{where}: {p} at {end:g}{' x base' if kind == 'scale' else ''}", var, v)
    name = q.get("name", params[0])
    if not isinstance(name, str) or not name.isidentifier():
        raise UsageError(f"{where}.name = {name!r}: expected a name made of letters, digits and _")
    bases = tuple(_base_value(base, cat, fmu, p) for p in params)
    units = {cat.variable(p, fmu, p).unit for p in params}
    unit = units.pop() if kind == "absolute" and len(units) == 1 else ""
    return Quantity(name, fmu, tuple(params), kind, dist, low, high, mode, mean, std, nominal, bases, unit)


def _base_run(spec_path: Path, d: dict[str, Any], builtin: Path, cat: Catalogue) -> RunSpec:
    _, data = scenario_files(spec_path, d, builtin, cat)
    scen = d.get("scenario")
    names = list(data.get("scenario", {}))
    if not isinstance(scen, str) or scen not in names:
        raise UsageError(f"scenario = {scen!r}: unknown{nearest(str(scen), names)}; allowed: {', '.join(names)}")
    variant = d.get("variant", "")
    found = variant_runs(data, [scen], None, variant)
    if not found:
        raise UsageError(f"scenario {scen!r}{' variant ' + repr(variant) if variant else ''}: no run for any law")
    check_run(f"scenario {scen}: ", found[0].step, found[0].stop_time)
    return found[0]


def load_spec(path: Path, cat: Catalogue, builtin: Path) -> Spec:
    """Read and check a spec; `builtin` is our scenarios.toml, layered under `scenario_file`."""
    d = read_spec(path, "study spec")
    _keys("spec", d, TOP_KEYS)
    base = _base_run(path, d, builtin, cat)
    laws = d.get("laws", list(LAWS))
    if not isinstance(laws, list) or not laws or any(law not in LAWS for law in laws) or len(set(laws)) != len(laws):
        raise UsageError(f"laws = {laws!r}: expected a non-empty list of distinct laws from {', '.join(LAWS)}")
    seed = _count("seed", d.get("seed", 0), 0)
    chunk = d.get("chunk_size")
    chunk = None if chunk is None else _count("chunk_size", chunk, 1)
    # By default every metric but the RMS above 10 Hz, which costs about 15 % of a run.
    metrics = d.get("metrics", [m for m in METRICS if m != "hf_rms"])
    if not isinstance(metrics, list) or not metrics:
        raise UsageError(f"metrics = {metrics!r}: expected a non-empty list from {', '.join(METRICS)}")
    for m in metrics:
        if m not in METRICS:
            raise UsageError(f"metrics: unknown metric {m!r}{nearest(str(m), METRICS)}; allowed: {', '.join(METRICS)}")

    design = _keys("design", d.get("design", {}), DESIGN_KEYS)
    kind = design.get("kind")
    if kind not in DESIGNS:
        raise UsageError(f"design.kind = {kind!r}: unknown design{nearest(str(kind), DESIGNS)}; allowed: {', '.join(DESIGNS)}")
    qs_raw = d.get("quantity", [])
    if not isinstance(qs_raw, list) or not qs_raw:
        raise UsageError("quantity: a study needs at least one [[quantity]]")
    qs = tuple(_quantity(f"quantity[{i}]", q, base, cat) for i, q in enumerate(qs_raw))
    names = [q.name for q in qs]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise UsageError(f"quantity: the name {sorted(dup)[0]!r} is used twice; give each quantity its own name")
    params = [(q.fmu, p) for q in qs for p in q.parameters]
    dup_p = {p for p in params if params.count(p) > 1}
    if dup_p:
        fmu, p = sorted(dup_p)[0]
        raise UsageError(f"quantity: {fmu}.{p} is in two quantities; a parameter can vary in one only")

    levels: tuple[int, ...] = ()
    n = 0
    if kind == "grid":
        if "n" in design or "radii" in design:
            raise UsageError("design: a grid takes levels (points per quantity), not n or radii")
        lv = design.get("levels")
        lv_list = [lv] * len(qs) if isinstance(lv, int) and not isinstance(lv, bool) else lv
        if not isinstance(lv_list, list) or len(lv_list) != len(qs):
            raise UsageError(f"design.levels = {lv!r}: expected an integer >= 2, or one per quantity ({len(qs)})")
        levels = tuple(_count("design.levels", x, 2) for x in lv_list)
        for q in qs:
            if q.distribution == "normal":
                raise UsageError(f"quantity {q.name}: a grid spans a range; a normal distribution has none")
        n = math.prod(levels)
    else:
        if "levels" in design:
            raise UsageError(f"design.levels: only a grid takes levels; a {kind} design takes n")
        n = _count("design.n", design.get("n"), 1)
        if kind == "sobol" and n & (n - 1):
            raise UsageError(f"design.n = {n}: a Sobol sequence keeps its balance at powers of 2; "
                             f"allowed: {2 ** max(0, n.bit_length() - 1)} or {2 ** n.bit_length()}, ...")
        if kind == "saltelli" and (n < 2 or n & (n - 1)):
            raise UsageError(f"design.n = {n}: Saltelli's base sample count must be a power of 2 >= 2")
    radii: tuple[float, ...] = ()
    if "radii" in design:
        if kind not in ("random", "lhs"):
            raise UsageError(f"design.radii: nested boxes are for random and lhs designs, not {kind}")
        rr = design["radii"]
        if not isinstance(rr, list) or not rr:
            raise UsageError(f"design.radii = {rr!r}: expected a non-empty list of radii")
        radii = tuple(_num("design.radii", r) for r in rr)
        if any(r <= 0 for r in radii) or list(radii) != sorted(set(radii)):
            raise UsageError(f"design.radii = {rr!r}: expected increasing radii > 0")
        for q in qs:
            if q.kind != "scale" or q.distribution != "uniform":
                raise UsageError(f"design.radii: quantity {q.name} must be a uniform scale factor (radii shrink "
                                 "every range about 1)")
            if radii[-1] > min(1.0 - q.low, q.high - 1.0) + 1e-12:
                raise UsageError(f"design.radii: {radii[-1]:g} reaches outside quantity {q.name}'s range "
                                 f"[{q.low:g}, {q.high:g}] about 1")
        if n < len(radii):
            raise UsageError(f"design.n = {n}: fewer samples than the {len(radii)} radii")
    if kind == "saltelli":
        total = n * (len(qs) + 2)
    else:
        total = n
    if total * len(laws) > MAX_RUNS:
        raise UsageError(f"design: {total * len(laws)} runs; allowed: at most {MAX_RUNS}")

    crit = _keys("criterion", d.get("criterion", {}), ("metric", "bound"))
    cm = crit.get("metric", "max_error")
    if cm not in CRITERION_METRICS:
        raise UsageError(f"criterion.metric = {cm!r}{nearest(str(cm), CRITERION_METRICS)}; allowed: {', '.join(CRITERION_METRICS)}")
    bound = _num("criterion.bound", crit.get("bound", 0.4))
    if bound <= 0:
        raise UsageError(f"criterion.bound = {bound!r}: must be > 0")

    marks = []
    for i, m in enumerate(d.get("mark", [])):
        m = _keys(f"mark[{i}]", m, ("label", *names))
        label = m.get("label", f"mark {i}")
        at = {k: _num(f"mark[{i}].{k}", v) for k, v in m.items() if k != "label"}
        if not at:
            raise UsageError(f"mark[{i}]: give the point as quantity = value ({', '.join(names)})")
        marks.append(Mark(str(label), at))

    sens = _keys("sensitivity", d.get("sensitivity", {}), ("metric", "log"))
    if sens and kind != "saltelli":
        raise UsageError(f"sensitivity: Sobol indices need design.kind = \"saltelli\", not {kind!r}")
    sm = sens.get("metric", "max_error")
    if sm not in CRITERION_METRICS:
        raise UsageError(f"sensitivity.metric = {sm!r}{nearest(str(sm), CRITERION_METRICS)}; allowed: {', '.join(CRITERION_METRICS)}")
    slog = sens.get("log", True)
    if not isinstance(slog, bool):
        raise UsageError(f"sensitivity.log = {slog!r}: expected true or false")
    title = d.get("title", path.stem)
    return Spec(path, str(title), base, tuple(laws), seed, chunk, tuple(metrics), kind, n, levels, radii, cm, bound,
                qs, tuple(marks), sm, slog, d)
