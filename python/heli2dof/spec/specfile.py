"""What the study, tuning and (next) identification specs share: TOML values and tables checked
one key at a time, a spec named by its shipped name, the scenario files a spec layers over ours,
and the runs of a scenario variant; each failure one line naming the key, the value and what is
allowed."""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Any

from .config import RunSpec, load, runs
from .validate import Catalogue, UsageError, check_data, nearest


def spec_number(where: str, v: Any) -> float:
    """A finite number from a TOML spec (not a Boolean), or one line naming the key."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise UsageError(f"{where} = {v!r}: expected a finite number")
    return float(v)


def spec_count(where: str, v: Any, least: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < least:
        raise UsageError(f"{where} = {v!r}: expected an integer >= {least}")
    return v


def spec_table(where: str, table: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
    """A TOML table whose keys are all among `allowed` (the nearest one named for a misspelling)."""
    if not isinstance(table, dict):
        raise UsageError(f"{where}: expected a table, got {table!r}")
    for k in table:
        if k not in allowed:
            raise UsageError(f"{where}.{k}: unknown key{nearest(k, allowed)}; allowed: {', '.join(allowed)}")
    return table


def shipped_spec(text: str, folder: Path, what: str) -> Path:
    """A spec path, or the name of one shipped in `folder` (`what`: "study", "tuning")."""
    p = Path(text)
    if p.is_file() or p.suffix == ".toml" or os.sep in text:
        return p
    shipped = folder / f"{text}.toml"
    if shipped.is_file():
        return shipped
    names = sorted(x.stem for x in folder.glob("*.toml"))
    raise UsageError(f"spec {text!r}: no such file, and not a shipped {what}{nearest(text, names)}; shipped: {', '.join(names)}")


def scenario_files(spec_path: Path, d: dict[str, Any], builtin: Path, cat: Catalogue) -> tuple[list[Path], dict[str, Any]]:
    """Our scenarios.toml and the spec's `scenario_file` (a path relative to the spec) layered on
    it, checked against the FMUs: the files and what they hold."""
    files = [builtin]
    if "scenario_file" in d:
        f = d["scenario_file"]
        if not isinstance(f, str):
            raise UsageError(f"scenario_file = {f!r}: expected a path")
        p = (spec_path.parent / f).resolve()
        if not p.is_file():
            raise UsageError(f"scenario_file = {f!r}: no such file ({p})")
        files.append(p)
    try:
        data = load(files)
    except tomllib.TOMLDecodeError as e:
        raise UsageError(f"scenario_file: {e}") from None
    check_data(data, cat)
    return files, data


def variant_runs(data: dict[str, Any], scenarios: list[str], laws: list[str] | None, variant: Any) -> list[RunSpec]:
    """The runs of `scenarios` in `variant` ("" for none), the variant's name checked."""
    vnames = list(data.get("variant", {}))
    if not isinstance(variant, str) or (variant and variant not in vnames):
        raise UsageError(f"variant = {variant!r}: unknown{nearest(str(variant), vnames)}; allowed: {', '.join(vnames)}")
    return [r for r in runs(data, scenarios, laws, bool(variant), [variant] if variant else None) if r.variant == variant]
