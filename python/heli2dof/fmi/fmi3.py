"""One FMI 3.0 instance driven through fmpy, with the same methods as `fmu.Slave` (FMI 2.0), so
that the masters run either standard. Names are the FMI 2.0 ones: an element of an FMI 3.0
array is addressed as `W_hat_2_1` and read from the array `W_hat` (row-major)."""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3Boolean, fmi3Float64, fmi3LogMessageCallback, fmi3ValueReference

from .errors import FmuError
from .unpack import load_unpacked


@dataclass(frozen=True)
class Ref:
    """An element `index` of the FMI 3.0 variable with value reference `vr` (size `size`)."""

    vr: int
    index: int
    size: int
    type: str = "Float64"


@dataclass
class Slave3:
    path: Path
    instance_name: str
    log: list[str] = field(default_factory=list)
    model_exchange: bool = False

    def __post_init__(self) -> None:
        self.md = read_model_description(str(self.path), validate=False)
        part = self.md.modelExchange if self.model_exchange else self.md.coSimulation
        if part is None:
            raise FmuError(f"{self.path.name} has no {'Model Exchange' if self.model_exchange else 'Co-Simulation'} interface")
        self.model_identifier: str = part.modelIdentifier
        self.variables: dict[str, Any] = {}
        self._refs: dict[str, Ref] = {}
        for v in self.md.modelVariables:
            self.variables[v.name] = v
            dims = [int(d.start) for d in v.dimensions] if v.dimensions else []
            if not dims:
                self._refs[v.name] = Ref(v.valueReference, 0, 1, v.type)
                continue
            rows, cols = dims if len(dims) == 2 else (dims[0], 1)
            for i in range(rows):
                for j in range(cols):
                    name = f"{v.name}_{i + 1}_{j + 1}" if len(dims) == 2 else f"{v.name}_{i + 1}"
                    self._refs[name] = Ref(v.valueReference, i * cols + j, rows * cols, v.type)
                    self.variables[name] = v
        self.time = 0.0
        cls = FMU3Model if self.model_exchange else FMU3Slave
        self._unzipped, self._fmu = load_unpacked(self.path, 3, lambda folder: cls(
            guid=self.md.guid, unzipDirectory=str(folder), modelIdentifier=self.model_identifier,
            instanceName=self.instance_name))
        log = self.log

        def on_log(env: Any, status: int, category: bytes, message: bytes) -> None:
            log.append(f"[{category.decode(errors='replace')}] {message.decode(errors='replace')}")

        self._on_log = fmi3LogMessageCallback(on_log)
        self._instantiated = False

    def call(self, what: str, fn: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except FMICallException as e:
            last = self.log[-1] if self.log else "(nothing logged)"
            raise FmuError(f"{self.model_identifier} ({self.instance_name}, FMI 3.0): {what} failed at t = {self.time:g}: {e}; FMU log: {last}") from e

    def vrs(self, names: Sequence[str]) -> list[Ref]:
        try:
            return [self._refs[n] for n in names]
        except KeyError as e:
            raise FmuError(f"{self.model_identifier} has no variable {e.args[0]!r}") from None

    def instantiate(self, logging_on: bool = False) -> None:
        try:
            self._fmu.instantiate(loggingOn=logging_on, logMessage=self._on_log)
        except Exception as e:  # fmpy raises a bare Exception when instantiation returns NULL
            raise FmuError(f"{self.model_identifier}: FMI 3.0 instantiation failed: {self.log[-1] if self.log else e}") from e
        # fmpy keeps its own reference to the callback it wraps; keep ours too.
        self._instantiated = True

    def _vars(self, refs: list[Ref]) -> tuple[list[int], list[int]]:
        """The distinct value references to request (in first-use order) and, per ref, where its
        value sits in the flat answer."""
        order: list[int] = []
        sizes: dict[int, int] = {}
        for r in refs:
            if r.vr not in sizes:
                order.append(r.vr)
                sizes[r.vr] = r.size
        offsets: dict[int, int] = {}
        k = 0
        for vr in order:
            offsets[vr] = k
            k += sizes[vr]
        return order, [offsets[r.vr] + r.index for r in refs]

    def _get(self, what: str, fn: Any, refs: list[Ref]) -> list[Any]:
        order, pos = self._vars(refs)
        n = sum({r.vr: r.size for r in refs}.values())
        values = self.call(what, fn, order, n)
        return [values[p] for p in pos]

    def get_real(self, refs: list[Ref]) -> list[float]:
        return self._get("fmi3GetFloat64", self._fmu.getFloat64, refs)

    def get_integer(self, refs: list[Ref]) -> list[int]:
        """Int32 and Enumeration (Int64 in FMI 3.0) values, each through its own function."""
        out: dict[int, int] = {}
        for fn_name, fn, ty in (("fmi3GetInt32", self._fmu.getInt32, "Int32"), ("fmi3GetInt64", self._fmu.getInt64, "Enumeration")):
            idx = [k for k, r in enumerate(refs) if r.type == ty]
            if idx:
                for k, v in zip(idx, self._get(fn_name, fn, [refs[k] for k in idx])):
                    out[k] = int(v)
        if len(out) != len(refs):
            raise FmuError(f"{self.model_identifier}: not all of {refs} are Int32 or Enumeration variables")
        return [out[k] for k in range(len(refs))]

    def get_boolean(self, refs: list[Ref]) -> list[bool]:
        return self._get("fmi3GetBoolean", self._fmu.getBoolean, refs)

    # Prepared calls for a master's loop, as fmi2.Slave's: the arrays and the element positions
    # worked out once.
    def reader(self, kind: str, refs: list[Ref]) -> Callable[[], list[Any]]:
        """Reads `refs` (kind "Real", "Integer" or "Boolean") at every call. Make it after
        `instantiate`."""
        if kind == "Integer":  # Int32 and Enumeration go through a function each
            return lambda: self.get_integer(refs)
        ctype = {"Real": fmi3Float64, "Boolean": fmi3Boolean}[kind]
        name = {"Real": "fmi3GetFloat64", "Boolean": "fmi3GetBoolean"}[kind]
        fn, comp = getattr(self._fmu, name), self._fmu.component
        order, pos = self._vars(refs)
        n = sum({r.vr: r.size for r in refs}.values())
        vr, buf = (fmi3ValueReference * len(order))(*order), (ctype * n)()

        def read() -> list[Any]:
            self.call(name, fn, comp, vr, len(order), buf, n)
            return [buf[p] for p in pos]

        return read

    def real_writer(self, refs: list[Ref]) -> Callable[[Sequence[float]], None]:
        """Sets `refs` (scalars) to the values it is given at every call."""
        if any(r.size != 1 for r in refs):
            raise FmuError(f"{self.model_identifier}: setting array elements one by one is not supported here")
        fn, comp = self._fmu.fmi3SetFloat64, self._fmu.component
        n = len(refs)
        vr, buf = (fmi3ValueReference * n)(*[r.vr for r in refs]), (fmi3Float64 * n)()

        def write(values: Sequence[float]) -> None:
            buf[:] = [float(v) for v in values]
            self.call("fmi3SetFloat64", fn, comp, vr, n, buf, n)

        return write

    def set_real(self, refs: list[Ref], values: Sequence[float]) -> None:
        if any(r.size != 1 for r in refs):
            raise FmuError(f"{self.model_identifier}: setting array elements one by one is not supported here")
        self.call("fmi3SetFloat64", self._fmu.setFloat64, [r.vr for r in refs], list(values))

    def set(self, values: dict[str, Any]) -> None:
        """Set variables by name (FMI 2.0 names), converting enumeration item names and booleans."""
        for name, value in values.items():
            v = self.variables.get(name)
            if v is None:
                raise FmuError(f"{self.model_identifier} has no variable {name!r}")
            vr = [v.valueReference]
            if v.type == "Float64":
                self.call(f"fmi3SetFloat64({vr})", self._fmu.setFloat64, vr, [float(value)])
            elif v.type == "Enumeration":
                if isinstance(value, str):
                    items = {i.name: int(i.value) for i in v.declaredType.items}
                    if value not in items:
                        raise FmuError(f"{self.model_identifier}.{v.name}: {value!r} is not one of {sorted(items)}")
                    value = items[value]
                self.call(f"fmi3SetInt64({vr})", self._fmu.setInt64, vr, [int(value)])
            elif v.type == "Int32":
                self.call(f"fmi3SetInt32({vr})", self._fmu.setInt32, vr, [int(value)])
            elif v.type == "Boolean":
                self.call(f"fmi3SetBoolean({vr})", self._fmu.setBoolean, vr, [bool(value)])
            else:
                raise FmuError(f"{self.model_identifier}.{name}: type {v.type} is not settable here")

    def start_value(self, name: str) -> float:
        return float(self.variables[name].start)

    def setup(self, start: float, stop: float | None) -> None:
        # FMI 3.0 has no separate setup call: the experiment comes with fmi3EnterInitializationMode.
        self.time = start
        self._experiment = (start, stop)

    def enter_init(self) -> None:
        start, stop = getattr(self, "_experiment", (0.0, None))
        self.call("fmi3EnterInitializationMode", self._fmu.enterInitializationMode, startTime=start, stopTime=stop)

    def exit_init(self) -> None:
        self.call("fmi3ExitInitializationMode", self._fmu.exitInitializationMode)

    def do_step(self, t: float, h: float) -> None:
        self.time = t
        self.call("fmi3DoStep", self._fmu.doStep, currentCommunicationPoint=t, communicationStepSize=h)

    # -- Model Exchange --------------------------------------------------------------------------
    def n_states(self) -> int:
        return int(self.call("fmi3GetNumberOfContinuousStates", self._fmu.getNumberOfContinuousStates))

    def n_indicators(self) -> int:
        return int(self.call("fmi3GetNumberOfEventIndicators", self._fmu.getNumberOfEventIndicators))

    def set_time(self, t: float) -> None:
        self.time = t
        self.call("fmi3SetTime", self._fmu.setTime, t)

    def set_states(self, ptr: Any, n: int) -> None:
        self.call("fmi3SetContinuousStates", self._fmu.setContinuousStates, ptr, n)

    def get_states(self, ptr: Any, n: int) -> None:
        self.call("fmi3GetContinuousStates", self._fmu.getContinuousStates, ptr, n)

    def get_derivatives(self, ptr: Any, n: int) -> None:
        self.call("fmi3GetContinuousStateDerivatives", self._fmu.getContinuousStateDerivatives, ptr, n)

    def get_indicators(self, ptr: Any, n: int) -> None:
        self.call("fmi3GetEventIndicators", self._fmu.getEventIndicators, ptr, n)

    def get_nominals(self, ptr: Any, n: int) -> None:
        self.call("fmi3GetNominalsOfContinuousStates", self._fmu.getNominalsOfContinuousStates, ptr, n)

    def enter_event_mode(self) -> None:
        self.call("fmi3EnterEventMode", self._fmu.enterEventMode)

    def enter_continuous_time_mode(self) -> None:
        self.call("fmi3EnterContinuousTimeMode", self._fmu.enterContinuousTimeMode)

    def update_discrete_states(self) -> tuple[bool, bool, float | None]:
        needed, terminate, _, _, defined, t_next = self.call("fmi3UpdateDiscreteStates", self._fmu.updateDiscreteStates)
        return bool(needed), bool(terminate), (float(t_next) if defined else None)

    @property
    def raw(self) -> Any:
        return self._fmu

    def close(self) -> None:
        if self._instantiated:
            try:
                self._fmu.terminate()
            except FMICallException:
                pass  # terminate is not allowed from every state; free anyway
            self._fmu.freeInstance()
            self._instantiated = False
        shutil.rmtree(self._unzipped, ignore_errors=True)

    def __enter__(self) -> "Slave3":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
