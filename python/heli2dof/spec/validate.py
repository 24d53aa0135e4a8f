"""Checks of everything a user can get wrong, before any work starts: names against the FMUs' own
model descriptions (with the nearest valid name), values against their declared types and ranges,
and run settings against what a run can be. Each failure is one `UsageError` line."""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable


# A run is held in memory; beyond this many communication points it would not fit or finish.
MAX_POINTS = 10_000_000
# Inputs the master drives every step: a start value for them would be overwritten.
DRIVEN = {"plant": ("Vp", "Vy"), "controller": ("theta", "psi", "dtheta", "dpsi")}
RUN_KEYS = ("step", "stop_time", "laws")
TABLE_KEYS = ("plant", "plant_scale", "controller")
SECTION_KEYS = {"defaults": ("title", *RUN_KEYS, *TABLE_KEYS), "scenario": ("title", *RUN_KEYS, *TABLE_KEYS),
                "variant": ("title", "group", *RUN_KEYS, *TABLE_KEYS)}
# A variant's group says where the report shows it: "beyond" the paper (the default) or the
# effects of a real "rig".
GROUPS = ("beyond", "rig", "compensation")


class UsageError(ValueError):
    """A user error: the message is the whole story, printed as one line."""


def nearest(word: str, allowed: Iterable[str]) -> str:
    """' (did you mean X?)' for the closest allowed name, or ''."""
    names = list(allowed)
    by_case = [n for n in names if n.lower() == word.lower()]
    match = by_case or difflib.get_close_matches(word, names, n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match else ""


def choose(what: str, names: list[str], allowed: list[str]) -> list[str]:
    """Validate a comma-separated selection against the allowed names."""
    if not names or any(not n for n in names):
        raise UsageError(f"{what} {','.join(names)!r}: empty name; choose from {', '.join(allowed)}")
    for n in names:
        if n not in allowed:
            raise UsageError(f"{what} {n!r} is not defined{nearest(n, allowed)}; choose from {', '.join(allowed)}")
    return names


@dataclass(frozen=True)
class Variable:
    name: str
    type: str  # Real, Integer, Boolean, Enumeration
    causality: str
    min: float
    max: float
    start: Any
    items: tuple[str, ...]  # enumeration item names, in value order from 1
    unit: str = ""  # the declared unit (its own, or its type's), "" for none

    @property
    def range_text(self) -> str:
        if self.type == "Enumeration":
            return "one of " + ", ".join(self.items)
        if self.type == "Boolean":
            return "true or false"
        return f"[{_num(self.min)}, {_num(self.max)}]"


def _num(x: float) -> str:
    return "-inf" if x == -math.inf else "inf" if x == math.inf else f"{x:g}"


def _bound(v: Any, key: str, default: float) -> float:
    own = getattr(v, key, None)
    if own is None and v.declaredType is not None:
        own = getattr(v.declaredType, key, None)
    return default if own is None else float(own)


def settable_variables(fmu: Path, component: str) -> dict[str, Variable]:
    """The variables of an FMU that a scenario may set: parameters, and inputs the master does not drive."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)
    out: dict[str, Variable] = {}
    for v in md.modelVariables:
        if v.causality == "parameter" or (v.causality == "input" and v.name not in DRIVEN[component]):
            items = tuple(i.name for i in sorted(v.declaredType.items, key=lambda i: int(i.value))) if v.type == "Enumeration" else ()
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
            out[v.name] = Variable(v.name, v.type, v.causality, _bound(v, "min", -math.inf), _bound(v, "max", math.inf),
                                   v.start, items, unit)
    return out


def all_names(fmu: Path) -> list[str]:
    from fmpy import read_model_description

    return [v.name for v in read_model_description(str(fmu), validate=False).modelVariables]


def check_value(where: str, var: Variable, value: Any) -> Any:
    """The value converted to what the FMU takes, or a UsageError naming `where`, the value and the range."""
    if var.type == "Enumeration":
        if isinstance(value, str) and value in var.items:
            return value
        if isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= len(var.items):
            return value
        raise UsageError(f"{where} = {value!r}: not allowed{nearest(str(value), var.items)}; {var.range_text}")
    if var.type == "Boolean":
        if isinstance(value, bool):
            return value
        raise UsageError(f"{where} = {value!r}: not a boolean; allowed: true or false")
    if var.type == "Integer":
        if not isinstance(value, int) or isinstance(value, bool):
            raise UsageError(f"{where} = {value!r}: not an integer; allowed: an integer in {var.range_text}")
        x: float = value
    else:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UsageError(f"{where} = {value!r}: not a number; allowed: a number in {var.range_text}")
        x = float(value)
        if not math.isfinite(x):
            raise UsageError(f"{where} = {value!r}: not finite; allowed: a number in {var.range_text}")
    if not var.min <= x <= var.max:
        raise UsageError(f"{where} = {value!r}: outside the declared range {var.range_text}")
    return value


@dataclass(frozen=True)
class Catalogue:
    """What the two FMUs let a scenario set."""

    plant: dict[str, Variable]
    controller: dict[str, Variable]
    plant_all: list[str]
    controller_all: list[str]

    @classmethod
    def load(cls, plant_fmu: Path, controller_fmu: Path) -> "Catalogue":
        return cls(settable_variables(plant_fmu, "plant"), settable_variables(controller_fmu, "controller"),
                   all_names(plant_fmu), all_names(controller_fmu))

    def variable(self, where: str, table: str, name: str) -> Variable:
        vars_ = self.plant if table in ("plant", "plant_scale") else self.controller
        every = self.plant_all if table in ("plant", "plant_scale") else self.controller_all
        if table == "controller" and name == "law":
            raise UsageError(f"{where}: the law is chosen with --laws (srasmc, smc) or a scenario's `laws`, not set directly")
        if name in vars_:
            return vars_[name]
        fmu = "Heli2DofPlant" if table != "controller" else "Heli2DofController"
        if name in every:
            raise UsageError(f"{where}: {name!r} is not settable in {fmu} (an output, a driven input or a local); "
                             f"settable: {', '.join(vars_)}")
        raise UsageError(f"{where}: {fmu} has no variable {name!r}{nearest(name, vars_)}; settable: {', '.join(vars_)}")

    def check_table(self, where: str, table: str, values: Any) -> None:
        if not isinstance(values, dict):
            raise UsageError(f"{where}: expected a table of NAME = VALUE, got {values!r}")
        for name, value in values.items():
            var = self.variable(f"{where}.{name}", table, name)
            if table == "plant_scale":
                if var.type != "Real":
                    raise UsageError(f"{where}.{name}: only Real parameters can be scaled; {name} is {var.type}")
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
                    raise UsageError(f"{where}.{name} = {value!r}: a scale factor must be a finite number")
                check_value(f"{where}.{name} = {value!r} x {var.start}, so plant.{name}", var, float(var.start) * float(value))
            else:
                check_value(f"{where}.{name}", var, value)


def check_data(data: dict[str, Any], cat: Catalogue) -> None:
    """Every key of the layered scenario data: sections, run settings and variable tables."""
    for top in data:
        if top not in SECTION_KEYS:
            raise UsageError(f"scenario data: unknown section [{top}]{nearest(top, SECTION_KEYS)}; allowed: "
                             + ", ".join(SECTION_KEYS))
    entries: list[tuple[str, dict[str, Any]]] = [("defaults", data.get("defaults", {}))]
    for section in ("scenario", "variant"):
        entries += [(f"{section}.{name}", body) for name, body in data.get(section, {}).items()]
    for where, body in entries:
        if not isinstance(body, dict):
            raise UsageError(f"[{where}]: expected a table")
        allowed = SECTION_KEYS[where.split(".")[0]]
        for key, value in body.items():
            if key not in allowed:
                raise UsageError(f"{where}.{key}: unknown key{nearest(key, allowed)}; allowed: {', '.join(allowed)}")
            if key in TABLE_KEYS:
                cat.check_table(f"{where}.{key}", key, value)
            elif key in ("step", "stop_time"):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise UsageError(f"{where}.{key} = {value!r}: must be a number of seconds")
            elif key == "group":
                if value not in GROUPS:
                    raise UsageError(f"{where}.group = {value!r}: allowed: {', '.join(GROUPS)}")
            elif key == "laws":
                if not isinstance(value, list) or not value:
                    raise UsageError(f"{where}.laws = {value!r}: expected a non-empty list of srasmc, smc")
                choose(f"{where}.laws: law", [str(v) for v in value], ["srasmc", "smc"])


def check_run(where: str, step: float, stop_time: float) -> None:
    if not math.isfinite(stop_time) or stop_time <= 0:
        raise UsageError(f"{where}stop time {stop_time!r} s: must be a finite number > 0")
    if not math.isfinite(step) or step <= 0:
        raise UsageError(f"{where}step {step!r} s: must be a finite number > 0")
    if step > stop_time:
        raise UsageError(f"{where}step {step!r} s is longer than the run (stop time {stop_time!r} s); "
                         f"allowed: 0 < step <= stop time")
    if stop_time / step > MAX_POINTS:
        raise UsageError(f"{where}stop time {stop_time!r} s at step {step!r} s is {stop_time / step:.3g} points; "
                         f"allowed: at most {MAX_POINTS:.0e} per run")


def read_spec(path: Path, what: str) -> dict[str, Any]:
    """A spec file's TOML (`what`: "study spec", "tuning spec"): a missing or malformed file is
    one UsageError line."""
    import tomllib

    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise UsageError(f"{what} {str(path)!r}: no such file") from None
    except IsADirectoryError:
        raise UsageError(f"{what} {path}: is a folder; expected a TOML file") from None
    except OSError as e:
        raise UsageError(f"{what} {path}: cannot be read: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise UsageError(f"{what} {path}: not a text file (not UTF-8); expected TOML") from None
    except tomllib.TOMLDecodeError as e:
        raise UsageError(f"{what} {path}: not valid TOML: {e}") from None


def check_archive(where: str, path: Path, kind: str, member: str, shown: str | None = None) -> None:
    """A zip archive that a command reads (`kind` "FMU" or "SSP", `member` the file it must hold):
    missing, not a zip, truncated, damaged or without `member` is one UsageError line naming the
    file (`where`, then `shown` or the path), before any work. Reading every entry's CRC costs a
    few milliseconds for our 2-MB files and catches a copy that broke in transit, which would
    otherwise fail deep inside a run."""
    import zipfile
    import zlib

    name = f"{where} {shown or path}".strip()
    if not path.exists():
        raise UsageError(f"{name}: no such file")
    if not path.is_file():
        raise UsageError(f"{name}: not a file; expected an {kind} (a zip archive)")
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            # A truncated archive can still show a zip: the last one stored inside it (an SSP's
            # FMU), whose entries then start past the file's first byte, where ours never do.
            if z.infolist() and min(i.header_offset for i in z.infolist()) > 0:
                raise zipfile.BadZipFile("its last complete part is an archive stored inside it")
            damaged = z.testzip()
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as e:
        raise UsageError(f"{name}: not a readable {kind}: not a zip archive, or truncated ({e})") from None
    except OSError as e:
        raise UsageError(f"{name}: cannot be read: {e.strerror or e}") from None
    if damaged is not None:
        raise UsageError(f"{name}: damaged {kind}: {damaged} fails its CRC check (copy the file again)")
    if member not in names:
        raise UsageError(f"{name}: a zip archive without {member}, so not an {kind}")


def check_fmu(where: str, path: Path, shown: str | None = None) -> None:
    """An FMU that a command will load: a sound archive with a model description that parses."""
    check_archive(where, path, "FMU", "modelDescription.xml", shown)
    # fmpy at call time: the commands' `--help` answers before set-up, from the standard library.
    from fmpy import read_model_description

    try:
        read_model_description(str(path), validate=False)
    except Exception as e:  # noqa: BLE001 - lxml's, fmpy's and the XML's own errors: all mean "not an FMU we can read"
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise UsageError(f"{where} {shown or path}".strip() + f": its modelDescription.xml cannot be read: {first}") from None


def _unwritable(path: Path) -> str | None:
    """Why a folder cannot be made and written, found by doing it (permission bits do not tell
    root, /proc or a read-only mount apart), leaving nothing behind: the folders this made are
    removed again. None when it can."""
    import tempfile

    if path.exists() and not path.is_dir():
        return "exists and is not a folder"
    made: list[Path] = []
    missing = path
    while not missing.exists() and missing.parent != missing:
        made.append(missing)
        missing = missing.parent
    try:
        for d in reversed(made):
            d.mkdir()
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as e:
        return f"cannot be made or written ({e.strerror or e})"
    finally:
        for d in made:
            try:
                d.rmdir()
            except OSError:
                pass
    return None


def check_writable_dir(where: str, path: Path) -> None:
    """An output folder that can be made and written, or one UsageError line."""
    why = _unwritable(path)
    if why is not None:
        raise UsageError(f"{where} {path}: {why}")


def check_writable_file(where: str, path: Path) -> None:
    """An output file whose folder can be made and written (the file itself is not made)."""
    if path.is_dir():
        raise UsageError(f"{where} {path}: is a folder; give a file name")
    why = _unwritable(path.parent if str(path.parent) else Path("."))
    if why is not None:
        raise UsageError(f"{where} {path}: its folder {why}")
