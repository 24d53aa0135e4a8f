"""Scenario definitions: the TOML file, user files layered on top, and command-line overrides."""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .validate import TABLE_KEYS, Catalogue, UsageError, nearest

# The paper's scenarios, and the variants the report compares them with; every command starts
# from it.
DEFAULT_SCENARIOS = Path(__file__).resolve().parent / "scenarios.toml"

LAWS = ("srasmc", "smc")


@dataclass(frozen=True)
class RunSpec:
    """Everything one closed-loop run needs."""

    scenario: str
    variant: str  # "" for the paper's main runs
    law: str
    title: str
    step: float
    stop_time: float
    plant: dict[str, Any] = field(default_factory=dict)
    plant_scale: dict[str, float] = field(default_factory=dict)
    controller: dict[str, Any] = field(default_factory=dict)

    def plant_values(self, start: dict[str, float]) -> dict[str, Any]:
        """What this run sets on the plant: scale factors on the FMU's start values, then
        absolute values."""
        values: dict[str, Any] = {k: start[k] * f for k, f in self.plant_scale.items()}
        values.update(self.plant)
        return values

    @property
    def name(self) -> str:
        """`S1_smc`, `S1_rig_lag_srasmc`; a variant that names its law already (the tuning's
        `laboratory_rig_tuned_smc`) is not given it twice: `S1_laboratory_rig_tuned_smc`."""
        if self.variant.endswith(f"_{self.law}"):
            return f"{self.scenario}_{self.variant}"
        return f"{self.scenario}_{self.variant + '_' if self.variant else ''}{self.law}"


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def load(paths: list[Path], what: str = "--scenario-file") -> dict[str, Any]:
    """The scenario files layered in order; one that cannot be read or parsed is one UsageError
    line naming it."""
    from .validate import read_spec

    data: dict[str, Any] = {}
    for p in paths:
        data = deep_merge(data, read_spec(p, what))
    return data


def parse_value(text: str) -> Any:
    """`--set` values: TOML scalars (numbers, true/false, quoted strings) or bare words."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], sets: list[str], cat: Catalogue) -> dict[str, Any]:
    """`--set plant.m=2.15`, `--set controller.K_theta=30`, `--set plant_scale.Jp=1.5`,
    `--set step=5e-4`: checked against the FMUs, then applied to the defaults and so to every
    scenario and variant (a value on the command line wins over the scenarios' own settings)."""
    out = copy.deepcopy(data)
    for s in sets:
        key, sep, text = s.partition("=")
        where = f"--set {s}"
        if not sep or not key.strip():
            raise UsageError(f"{where}: expected KEY=VALUE")
        parts = key.strip().split(".")
        value = parse_value(text.strip())
        if len(parts) == 1:
            if parts[0] == "laws":
                raise UsageError(f"{where}: the laws are chosen with --laws")
            if parts[0] not in ("step", "stop_time"):
                raise UsageError(f"{where}: unknown key {parts[0]!r}{nearest(parts[0], ('step', 'stop_time'))}; allowed: "
                                 "step, stop_time, plant.NAME, plant_scale.NAME, controller.NAME")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise UsageError(f"{where}: {parts[0]} must be a number of seconds, got {text.strip()!r}")
        elif len(parts) == 2:
            table, name = parts
            if table not in TABLE_KEYS:
                raise UsageError(f"{where}: unknown table {table!r}{nearest(table, TABLE_KEYS)}; allowed: "
                                 "plant.NAME, plant_scale.NAME, controller.NAME")
            cat.check_table("--set " + table, table, {name: value})
        else:
            raise UsageError(f"{where}: expected KEY or TABLE.NAME before '=', got {key.strip()!r}")
        node = out.setdefault("defaults", {})
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
        for section in ("scenario", "variant"):
            for entry in out.get(section, {}).values():
                n = entry
                for p in parts[:-1]:
                    if not isinstance(n.get(p), dict):
                        break
                    n = n[p]
                else:
                    if parts[-1] in n:
                        n[parts[-1]] = value
    return out


def runs(data: dict[str, Any], scenarios: list[str] | None, laws: list[str] | None, variants: bool,
         variant_names: list[str] | None = None) -> list[RunSpec]:
    defaults = data.get("defaults", {})
    all_scen = data.get("scenario", {})
    chosen = scenarios or list(all_scen)
    var_items: list[tuple[str, dict[str, Any]]] = [("", {})]
    if variants:
        all_var = data.get("variant", {})
        names = variant_names if variant_names is not None else list(all_var)
        var_items += [(n, all_var[n]) for n in names]
    out: list[RunSpec] = []
    for vname, var in var_items:
        for sname in chosen:
            merged = deep_merge(deep_merge(defaults, all_scen[sname]), {k: v for k, v in var.items() if k not in ("title", "laws", "group")})
            run_laws = [law for law in (laws or merged.get("laws", LAWS)) if law in var.get("laws", LAWS)]
            for law in run_laws:
                title = all_scen[sname].get("title", sname) + (f" -- {var['title']}" if vname else "")
                out.append(RunSpec(
                    scenario=sname,
                    variant=vname,
                    law=law,
                    title=title,
                    step=float(merged.get("step", 1e-3)),
                    stop_time=float(merged.get("stop_time", 10.0)),
                    plant=dict(merged.get("plant", {})),
                    plant_scale={k: float(v) for k, v in merged.get("plant_scale", {}).items()},
                    controller=dict(merged.get("controller", {})),
                ))
    seen: dict[str, RunSpec] = {}
    for r in out:
        other = seen.setdefault(r.name, r)
        if other is not r:
            raise UsageError(f"variants {other.variant or '(none)'!r} ({other.law}) and {r.variant!r} ({r.law}) both name "
                             f"their run {r.name}; allowed: variant names that do not end in another variant's name "
                             "and a law, or laws = [...] that keep them apart")
    return out
