"""Scenario definitions: the TOML file, user files layered on top, and command-line overrides."""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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

    @property
    def name(self) -> str:
        return f"{self.scenario}_{self.variant + '_' if self.variant else ''}{self.law}"


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def load(paths: list[Path]) -> dict[str, Any]:
    data: dict[str, Any] = {}
    for p in paths:
        with open(p, "rb") as f:
            data = deep_merge(data, tomllib.load(f))
    return data


def parse_value(text: str) -> Any:
    """`--set` values: TOML scalars (numbers, true/false, quoted strings) or bare words."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], sets: list[str]) -> dict[str, Any]:
    """`--set plant.m=2.15`, `--set controller.K_theta=30`, `--set plant_scale.Jp=1.5`,
    `--set step=5e-4`: applied to the defaults, so to every scenario and variant."""
    out = copy.deepcopy(data)
    for s in sets:
        key, sep, value = s.partition("=")
        if not sep:
            raise ValueError(f"--set {s!r}: expected KEY=VALUE")
        parts = key.strip().split(".")
        node = out.setdefault("defaults", {})
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = parse_value(value.strip())
        # A value set on the command line wins over the scenarios' own settings too.
        for section in ("scenario", "variant"):
            for entry in out.get(section, {}).values():
                n = entry
                for p in parts[:-1]:
                    if not isinstance(n.get(p), dict):
                        break
                    n = n[p]
                else:
                    if parts[-1] in n:
                        n[parts[-1]] = parse_value(value.strip())
    return out


def runs(data: dict[str, Any], scenarios: list[str] | None, laws: list[str] | None, variants: bool,
         variant_names: list[str] | None = None) -> list[RunSpec]:
    defaults = data.get("defaults", {})
    all_scen = data.get("scenario", {})
    chosen = scenarios or list(all_scen)
    unknown = [s for s in chosen if s not in all_scen]
    if unknown:
        raise ValueError(f"unknown scenario(s) {unknown}; defined: {list(all_scen)}")
    bad_laws = [law for law in (laws or []) if law not in LAWS]
    if bad_laws:
        raise ValueError(f"unknown law(s) {bad_laws}; choose from {LAWS}")
    var_items: list[tuple[str, dict[str, Any]]] = [("", {})]
    if variants:
        all_var = data.get("variant", {})
        names = variant_names if variant_names is not None else list(all_var)
        missing = [v for v in names if v not in all_var]
        if missing:
            raise ValueError(f"unknown variant(s) {missing}; defined: {list(all_var)}")
        var_items += [(n, all_var[n]) for n in names]
    out: list[RunSpec] = []
    for vname, var in var_items:
        for sname in chosen:
            merged = deep_merge(deep_merge(defaults, all_scen[sname]), {k: v for k, v in var.items() if k not in ("title", "laws")})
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
    return out
