"""A tuning as data: the TOML spec, read and checked against the FMUs before any work starts.

Every mistake (an unknown key, scenario, variant, parameter, metric or sampler; an empty or
inverted range; a range outside what the FMU declares; a non-positive budget) is one
`UsageError` line naming the key, the value and what is allowed."""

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
from ..spec.validate import Catalogue, UsageError, check_run, check_value, nearest, read_spec

TOP_KEYS = ("title", "law", "laws", "scenarios", "variant", "scenario_file", "seed", "stop_time", "uncertainty", "parameter",
            "objectives", "constraints", "optimizer", "verify")
UNCERTAINTY_KEYS = ("n", "radius", "parameters")
PARAMETER_KEYS = ("name", "parameter", "parameters", "range", "scale", "choices")
OBJECTIVE_KEYS = ("tracking", "smoothness", "bound", "choose")
# Which design tuned.toml takes: the smoothest that meets the bound, else the knee of the front;
# or the most accurate feasible one.
CHOICES = ("knee", "accurate")
CONSTRAINT_KEYS = ("bounded", "max_time_saturated", "max_peak_voltage")
OPTIMIZER_KEYS = ("sampler", "trials", "batch", "population")
VERIFY_KEYS = ("scenarios", "studies", "monte_carlo_samples")
TRACKING = {"max_error": "max_error_pct", "rms_error": "rms_error_pct"}
SMOOTHNESS = {"total_variation": "total_variation_V", "peak_voltage": "peak_voltage_V", "hf_rms": "hf_rms_V"}
SAMPLERS = ("nsga2", "tpe")
SCALES = ("linear", "log")
STUDIES = ("robustness_map", "monte_carlo")
MAX_TRIALS = 100_000
# What acts on SRASMC's adaptation only: SMC reads c, K, eta, its limits and the rig settings. A
# spec that tunes both laws tunes these for SRASMC alone.
ADAPTATION = ("epsilon", "sigma", "g_law", "freeze_when_saturated", "dead_zone_ramp", "projection", "W_hat_radius",
              "g_hat_radius_fraction", "projection_tolerance", "augmented_error")


LOOP_GAINS = ("c_theta", "c_psi", "K_theta", "K_psi")


def adaptive_only(name: str) -> bool:
    return name.startswith(("Gamma1_", "Gamma2_")) or name in ADAPTATION


@dataclass(frozen=True)
class Param:
    """One tuned dimension: a Real range (linear or log) or a Boolean choice, applied to one or
    more controller parameters at once (K_theta and K_psi together, for example)."""

    name: str
    parameters: tuple[str, ...]
    kind: str  # "float" or "bool"
    low: float
    high: float
    log: bool
    paper: Any  # the value the base runs use (the paper's gain, or the variant's setting)


@dataclass(frozen=True)
class TuneSpec:
    path: Path
    title: str
    law: str
    scenarios: tuple[str, ...]
    variant: str
    scenario_files: tuple[Path, ...]  # ours, then the spec's scenario_file
    base: tuple[RunSpec, ...]  # one per scenario, with the variant applied
    seed: int
    uncertainty_n: int
    uncertainty_radius: float
    uncertainty_parameters: tuple[str, ...]
    params: tuple[Param, ...]
    tracking: str
    smoothness: str
    bound: float
    choose: str
    bounded: bool
    max_time_saturated: float
    max_peak_voltage: float
    sampler: str
    trials: int
    batch: int
    population: int
    verify_scenarios: bool
    verify_studies: tuple[str, ...]
    monte_carlo_samples: int  # 0: the shipped study's
    raw: dict[str, Any]
    laws: tuple[str, ...]  # every law the spec tunes (this one is `law`)
    loop_gains: tuple[tuple[str, float], ...]  # c and K of the base runs (theirs, else the FMU's start)

    @property
    def sha256(self) -> str:
        """What this law's trials depend on: the spec's content, the law and the base runs."""
        text = json.dumps({"spec": self.raw, "law": self.law, "base": [repr(b) for b in self.base]}, sort_keys=True,
                          default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def wants_hf(self) -> bool:
        """Whether the runs need the voltages' RMS above 10 Hz, which the engines compute on request."""
        return self.smoothness == "hf_rms"

    @property
    def study_name(self) -> str:
        """This law's study in the journal."""
        return f"heli2dof-tune-{self.law}"

    @property
    def suffix(self) -> str:
        """What this law's file names and variants carry, so that both laws' sit side by side."""
        return "_smc" if self.law == "smc" else ""

    @property
    def tracking_column(self) -> str:
        return TRACKING[self.tracking]

    @property
    def smoothness_column(self) -> str:
        return SMOOTHNESS[self.smoothness]

    @property
    def tuned_variant(self) -> str:
        """The chosen design on the base variant (`laboratory_rig_tuned`, `..._tuned_smc`)."""
        return (f"{self.variant}_tuned" if self.variant else "tuned") + self.suffix

    @property
    def paper_plant_variant(self) -> str:
        """The chosen controller settings on the paper's plant (with a base variant)."""
        return "tuned_gains" + self.suffix

    @property
    def paper_plant_tuned(self) -> str:
        """The variant that runs the tuned controller on the paper's plant."""
        return self.paper_plant_variant if self.variant else self.tuned_variant

def _choice(where: str, v: Any, allowed: tuple[str, ...] | dict[str, str]) -> str:
    if not isinstance(v, str) or v not in allowed:
        raise UsageError(f"{where} = {v!r}: unknown{nearest(str(v), allowed)}; allowed: {', '.join(allowed)}")
    return v


def _param(where: str, p: Any, base: RunSpec, cat: Catalogue) -> Param:
    p = _keys(where, p, PARAMETER_KEYS)
    if ("parameter" in p) == ("parameters" in p):
        raise UsageError(f"{where}: give exactly one of parameter = \"NAME\" or parameters = [\"NAME\", ...]")
    names = [p["parameter"]] if "parameter" in p else p["parameters"]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise UsageError(f"{where}.parameters = {names!r}: expected a non-empty list of controller parameter names")
    variables = [cat.variable(f"{where}.parameters: {n!r}", "controller", n) for n in names]
    types = {v.type for v in variables}
    if len(types) != 1:
        raise UsageError(f"{where}: {', '.join(names)} are of different types ({', '.join(sorted(types))}); tune them apart")
    typ = types.pop()
    name = p.get("name", names[0])
    if not isinstance(name, str) or not name.isidentifier():
        raise UsageError(f"{where}.name = {name!r}: expected a name made of letters, digits and _")
    paper = base.controller.get(names[0], variables[0].start)
    if typ == "Boolean":
        for k in ("range", "scale"):
            if k in p:
                raise UsageError(f"{where}.{k}: {names[0]} is Boolean; give choices = [false, true]")
        ch = p.get("choices", [False, True])
        if ch != [False, True] and ch != [True, False]:
            raise UsageError(f"{where}.choices = {ch!r}: a Boolean is tuned over [false, true]")
        if isinstance(paper, str):
            paper = paper.lower() == "true"
        return Param(name, tuple(names), "bool", 0.0, 1.0, False, bool(paper))
    if typ != "Real":
        raise UsageError(f"{where}: {names[0]} is {typ}; only Real and Boolean parameters can be tuned")
    if "choices" in p:
        raise UsageError(f"{where}.choices: {names[0]} is Real; give range = [LOW, HIGH]")
    r = p.get("range")
    if not isinstance(r, list) or len(r) != 2:
        raise UsageError(f"{where}.range = {r!r}: expected [LOW, HIGH]")
    low, high = _num(f"{where}.range[0]", r[0]), _num(f"{where}.range[1]", r[1])
    if not low < high:
        raise UsageError(f"{where}.range = {r!r}: empty; LOW must be < HIGH")
    scale = _choice(f"{where}.scale", p.get("scale", "linear"), SCALES)
    if scale == "log" and low <= 0:
        raise UsageError(f"{where}.range = {r!r}: a log scale needs LOW > 0")
    for v in variables:
        for end in (low, high):
            check_value(f"{where}: {v.name} at {end:g}", v, end)
    return Param(name, tuple(names), "float", low, high, scale == "log", float(paper))


def _base_runs(spec_path: Path, d: dict[str, Any], builtin: Path, cat: Catalogue, law: str
               ) -> tuple[tuple[RunSpec, ...], tuple[str, ...], str, tuple[Path, ...]]:
    files, data = scenario_files(spec_path, d, builtin, cat)
    names = list(data.get("scenario", {}))
    scen = d.get("scenarios", ["S1", "S2", "S3", "S4"])
    if not isinstance(scen, list) or not scen or len(set(map(str, scen))) != len(scen):
        raise UsageError(f"scenarios = {scen!r}: expected a non-empty list of distinct scenarios from {', '.join(names)}")
    for s in scen:
        if s not in names:
            raise UsageError(f"scenarios: unknown scenario {s!r}{nearest(str(s), names)}; allowed: {', '.join(names)}")
    variant = d.get("variant", "")
    found = variant_runs(data, list(scen), [law], variant)
    got = [r.scenario for r in found]
    missing = [s for s in scen if s not in got]
    if missing:
        raise UsageError(f"scenarios: {', '.join(missing)} has no {law} run{' in variant ' + variant if variant else ''}")
    if "stop_time" in d:
        st = _num("stop_time", d["stop_time"])
        found = [RunSpec(**{**r.__dict__, "stop_time": st}) for r in found]
    for r in found:
        check_run(f"scenario {r.scenario}: ", r.step, r.stop_time)
    return tuple(found), tuple(scen), variant, tuple(files)


def _trials(opt: dict[str, Any], laws: tuple[str, ...]) -> dict[str, int]:
    """`trials = N` for every law, or `trials = { srasmc = N, smc = M }` with one entry per law."""
    t = opt.get("trials", 200)
    if isinstance(t, dict):
        extra = [k for k in t if k not in laws]
        if extra:
            raise UsageError(f"optimizer.trials.{extra[0]}: not a law of this spec; allowed: {', '.join(laws)}")
        missing = [law for law in laws if law not in t]
        if missing:
            raise UsageError(f"optimizer.trials: no budget for {missing[0]}; give one per law ({', '.join(laws)})")
        out = {law: _count(f"optimizer.trials.{law}", t[law], 1) for law in laws}
    else:
        n = _count("optimizer.trials", t, 1)
        out = {law: n for law in laws}
    for law, n in out.items():
        if n > MAX_TRIALS:
            raise UsageError(f"optimizer.trials = {n} for {law}: allowed: at most {MAX_TRIALS}")
    return out


def _laws(d: dict[str, Any]) -> tuple[str, ...]:
    if "law" in d and "laws" in d:
        raise UsageError("laws: give law = \"NAME\" or laws = [\"NAME\", ...], not both")
    if "laws" in d:
        ls = d["laws"]
        if not isinstance(ls, list) or not ls or len(set(map(str, ls))) != len(ls):
            raise UsageError(f"laws = {ls!r}: expected a non-empty list of distinct laws from {', '.join(LAWS)}")
        return tuple(_choice("laws", v, LAWS) for v in ls)
    return (_choice("law", d.get("law", "srasmc"), LAWS),)


def read_layered(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A spec's TOML, layered over the spec it `extends` (a path relative to it): its tables
    merge into the base's, its other values (and lists: `[[parameter]]`) replace the base's."""
    from ..spec.config import deep_merge

    d = read_spec(path, "tuning spec")
    if "extends" not in d:
        return d
    base = d.pop("extends")
    if not isinstance(base, str):
        raise UsageError(f"extends = {base!r}: expected the path of a tuning spec, relative to {path.name}")
    target = (path.parent / base).resolve()
    if target in seen or target == path.resolve():
        raise UsageError(f"extends = {base!r}: {target} extends itself, through {len(seen) + 1} spec(s)")
    if not target.is_file():
        raise UsageError(f"extends = {base!r}: no such file ({target})")
    return deep_merge(read_layered(target, (*seen, path.resolve())), d)


def load_spec(path: Path, cat: Catalogue, builtin: Path) -> tuple[TuneSpec, ...]:
    """Read and check a tuning spec, one TuneSpec per law it tunes (in the spec's order);
    `builtin` is our scenarios.toml, layered under `scenario_file`."""
    d = read_layered(path)
    _keys("spec", d, TOP_KEYS)
    laws = _laws(d)
    opt = _keys("optimizer", d.get("optimizer", {}), OPTIMIZER_KEYS)
    budgets = _trials(opt, laws)
    return tuple(_load_law(path, d, cat, builtin, law, laws, budgets[law]) for law in laws)


def _load_law(path: Path, d: dict[str, Any], cat: Catalogue, builtin: Path, law: str, laws: tuple[str, ...],
              trials: int) -> TuneSpec:
    base, scen, variant, files = _base_runs(path, d, builtin, cat, law)
    seed = _count("seed", d.get("seed", 0), 0)

    unc = _keys("uncertainty", d.get("uncertainty", {}), UNCERTAINTY_KEYS)
    n_unc = _count("uncertainty.n", unc.get("n", 0), 0)
    radius = _num("uncertainty.radius", unc.get("radius", 0.2))
    if not 0 < radius < 1:
        raise UsageError(f"uncertainty.radius = {radius!r}: a scale factor's radius must be in (0, 1)")
    up = unc.get("parameters", ["m", "Jp", "Jy", "Kpp", "Kpy", "Kyp", "Kyy"])
    if not isinstance(up, list) or not up or not all(isinstance(x, str) for x in up):
        raise UsageError(f"uncertainty.parameters = {up!r}: expected a non-empty list of plant parameter names")
    for name in up:
        var = cat.variable(f"uncertainty.parameters: {name!r}", "plant", name)
        if var.type != "Real":
            raise UsageError(f"uncertainty.parameters: {name} is {var.type}; only Real parameters can be scaled")

    ps_raw = d.get("parameter", [])
    if not isinstance(ps_raw, list) or not ps_raw:
        raise UsageError("parameter: a tuning needs at least one [[parameter]]")
    every_param = [_param(f"parameter[{i}]", p, base[0], cat) for i, p in enumerate(ps_raw)]
    if law == "smc":
        for i, p in enumerate(every_param):
            adaptive = [x for x in p.parameters if adaptive_only(x)]
            if adaptive and laws == ("smc",):
                raise UsageError(f"parameter[{i}]: {adaptive[0]} acts on SRASMC's adaptation; SMC has none")
        every_param = [p for p in every_param if not any(adaptive_only(x) for x in p.parameters)]
        if not every_param:
            raise UsageError("parameter: none of the tuned parameters acts on SMC (it reads c, K, eta and the rig settings)")
    params = tuple(every_param)
    pnames = [p.name for p in params]
    dup = {n for n in pnames if pnames.count(n) > 1}
    if dup:
        raise UsageError(f"parameter: the name {sorted(dup)[0]!r} is used twice; give each its own name")
    every = [x for p in params for x in p.parameters]
    dup_p = {x for x in every if every.count(x) > 1}
    if dup_p:
        raise UsageError(f"parameter: {sorted(dup_p)[0]} is in two [[parameter]] entries; a parameter is tuned in one only")

    obj = _keys("objectives", d.get("objectives", {}), OBJECTIVE_KEYS)
    tracking = _choice("objectives.tracking", obj.get("tracking", "max_error"), TRACKING)
    smooth = _choice("objectives.smoothness", obj.get("smoothness", "total_variation"), SMOOTHNESS)
    bound = _num("objectives.bound", obj.get("bound", 0.4))
    choose = _choice("objectives.choose", obj.get("choose", "knee"), CHOICES)
    if bound <= 0:
        raise UsageError(f"objectives.bound = {bound!r}: must be > 0 (percent of the move)")

    con = _keys("constraints", d.get("constraints", {}), CONSTRAINT_KEYS)
    bounded = con.get("bounded", True)
    if not isinstance(bounded, bool):
        raise UsageError(f"constraints.bounded = {bounded!r}: expected true or false")
    max_sat = _num("constraints.max_time_saturated", con.get("max_time_saturated", 1.0))
    if not 0 <= max_sat <= 1:
        raise UsageError(f"constraints.max_time_saturated = {max_sat!r}: a fraction of the run, in [0, 1]")
    max_peak = _num("constraints.max_peak_voltage", con.get("max_peak_voltage", math.inf)) \
        if "max_peak_voltage" in con else math.inf
    if max_peak <= 0:
        raise UsageError(f"constraints.max_peak_voltage = {max_peak!r}: must be > 0 V")

    opt = d.get("optimizer", {})
    sampler = _choice("optimizer.sampler", opt.get("sampler", "nsga2"), SAMPLERS)
    batch = _count("optimizer.batch", opt.get("batch", 16), 1)
    population = _count("optimizer.population", opt.get("population", batch), 2)
    if sampler == "tpe" and "population" in opt:
        raise UsageError("optimizer.population: a TPE sampler has no population (NSGA-II's); remove it or use nsga2")

    ver = _keys("verify", d.get("verify", {}), VERIFY_KEYS)
    vs = ver.get("scenarios", True)
    if not isinstance(vs, bool):
        raise UsageError(f"verify.scenarios = {vs!r}: expected true or false")
    studies = ver.get("studies", [])
    if not isinstance(studies, list) or len(set(map(str, studies))) != len(studies):
        raise UsageError(f"verify.studies = {studies!r}: expected a list of distinct studies from {', '.join(STUDIES)}")
    for s in studies:
        _choice("verify.studies", s, STUDIES)
    mc_n = _count("verify.monte_carlo_samples", ver.get("monte_carlo_samples", 0), 0)
    if mc_n and mc_n < 10:
        raise UsageError(f"verify.monte_carlo_samples = {mc_n}: the Monte Carlo's 10 nested boxes need at least 10")
    if "monte_carlo_samples" in ver and "monte_carlo" not in studies:
        raise UsageError("verify.monte_carlo_samples: give it with studies = [\"monte_carlo\", ...]")
    title = d.get("title", path.stem)
    return TuneSpec(path, str(title), law, scen, variant, files, base, seed, n_unc, radius, tuple(up), params,
                    tracking, smooth, bound, choose, bounded, max_sat, max_peak, sampler, trials, batch, population, vs,
                    tuple(studies), mc_n, d, laws,
                    tuple((n, float(base[0].controller.get(n, cat.variable(n, "controller", n).start))) for n in LOOP_GAINS))
