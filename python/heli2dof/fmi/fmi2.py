"""One FMU instance driven through fmpy, with names instead of value references, the FMU's
log captured, and every failure turned into an error that names the FMU, the call and the time."""

from __future__ import annotations

import shutil
import ctypes
from ctypes import byref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2ValueReference
from fmpy import calloc, free  # type: ignore[attr-defined]
from fmpy.logging import addLoggerProxy

from .errors import FmuError
from .unpack import load_unpacked


def _route_log(env: Any, name: bytes, status: int, category: bytes, message: bytes) -> None:
    if env:
        target = ctypes.cast(env, ctypes.POINTER(ctypes.py_object)).contents.value
        target.append(f"[{category.decode(errors='replace')}] {message.decode(errors='replace')}")


@dataclass
class Slave:
    """One instance, for Co-Simulation (`model_exchange=False`) or Model Exchange."""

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
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.time = 0.0
        cls = FMU2Model if self.model_exchange else FMU2Slave
        self._unzipped, self._fmu = load_unpacked(self.path, 2, lambda folder: cls(
            guid=self.md.guid,
            unzipDirectory=str(folder),
            modelIdentifier=self.model_identifier,
            instanceName=self.instance_name,
        ))
        # Keep the callback objects alive as long as the instance.
        # fmpy's native logger proxy (needed to expand the variadic message) forwards every
        # instance's messages to the Python logger registered last; the component environment
        # carries each instance's own log list, so messages still land where they belong.
        self._logger = fmi2CallbackLoggerTYPE(_route_log)
        self._log_ref = ctypes.py_object(self.log)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        self._callbacks.componentEnvironment = ctypes.cast(ctypes.pointer(self._log_ref), ctypes.c_void_p)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self._callbacks))
        self._instantiated = False

    def call(self, what: str, fn: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except FMICallException as e:
            last = self.log[-1] if self.log else "(nothing logged)"
            raise FmuError(f"{self.model_identifier} ({self.instance_name}): {what} failed at t = {self.time:g}: {e}; FMU log: {last}") from e

    def vrs(self, names: Sequence[str]) -> list[int]:
        try:
            return [self.variables[n].valueReference for n in names]
        except KeyError as e:
            raise FmuError(f"{self.model_identifier} has no variable {e.args[0]!r}") from None

    def instantiate(self, logging_on: bool = False) -> None:
        try:
            self._fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception as e:  # fmpy raises a bare Exception when fmi2Instantiate returns NULL
            raise FmuError(f"{self.model_identifier}: fmi2Instantiate failed: {self.log[-1] if self.log else e}") from e
        self._instantiated = True

    def set(self, values: dict[str, Any]) -> None:
        """Set variables by name, converting enumeration item names and booleans."""
        reals: dict[int, float] = {}
        ints: dict[int, int] = {}
        bools: dict[int, bool] = {}
        for name, value in values.items():
            v = self.variables.get(name)
            if v is None:
                raise FmuError(f"{self.model_identifier} has no variable {name!r}")
            if v.type == "Real":
                reals[v.valueReference] = float(value)
            elif v.type == "Enumeration":
                ints[v.valueReference] = self._enum_value(v, value)
            elif v.type == "Integer":
                ints[v.valueReference] = int(value)
            elif v.type == "Boolean":
                bools[v.valueReference] = bool(value)
        if reals:
            self.call(f"fmi2SetReal({list(reals)})", self._fmu.setReal, list(reals), list(reals.values()))
        if ints:
            self.call(f"fmi2SetInteger({list(ints)})", self._fmu.setInteger, list(ints), list(ints.values()))
        if bools:
            self.call(f"fmi2SetBoolean({list(bools)})", self._fmu.setBoolean, list(bools), list(bools.values()))

    def _enum_value(self, v: Any, value: Any) -> int:
        if isinstance(value, str):
            items = {i.name: int(i.value) for i in v.declaredType.items}
            if value not in items:
                raise FmuError(f"{self.model_identifier}.{v.name}: {value!r} is not one of {sorted(items)}")
            return items[value]
        return int(value)

    def start_value(self, name: str) -> float:
        v = self.variables[name]
        return float(v.start)

    def get_real(self, vrs: list[int]) -> list[float]:
        return self.call("fmi2GetReal", self._fmu.getReal, vrs)

    def get_integer(self, vrs: list[int]) -> list[int]:
        return self.call("fmi2GetInteger", self._fmu.getInteger, vrs)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        return self.call("fmi2GetBoolean", self._fmu.getBoolean, vrs)

    def set_real(self, vrs: list[int], values: Sequence[float]) -> None:
        self.call("fmi2SetReal", self._fmu.setReal, vrs, list(values))

    # Prepared calls for a master's loop: the same FMI call as get_real & co. (fmpy's binding of
    # it, with its status check), the value-reference and value arrays made once instead of at
    # every call, which was most of the fmpy masters' time per step.
    def reader(self, kind: str, vrs: list[int]) -> Callable[[], list[Any]]:
        """Reads `vrs` (kind "Real", "Integer" or "Boolean") at every call. Make it after
        `instantiate`."""
        ctype = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean}[kind]
        fn, comp, what = getattr(self._fmu, f"fmi2Get{kind}"), self._fmu.component, f"fmi2Get{kind}"
        n = len(vrs)
        vr, buf = (fmi2ValueReference * n)(*vrs), (ctype * n)()

        def read() -> list[Any]:
            self.call(what, fn, comp, vr, n, buf)
            return buf[:]

        return read

    def real_writer(self, vrs: list[int]) -> Callable[[Sequence[float]], None]:
        """Sets `vrs` to the values it is given at every call. Make it after `instantiate`."""
        fn, comp = self._fmu.fmi2SetReal, self._fmu.component
        n = len(vrs)
        vr, buf = (fmi2ValueReference * n)(*vrs), (fmi2Real * n)()

        def write(values: Sequence[float]) -> None:
            buf[:] = [float(v) for v in values]
            self.call("fmi2SetReal", fn, comp, vr, n, buf)

        return write

    def setup(self, start: float, stop: float | None) -> None:
        self.time = start
        self.call("fmi2SetupExperiment", self._fmu.setupExperiment, startTime=start, stopTime=stop)

    def enter_init(self) -> None:
        self.call("fmi2EnterInitializationMode", self._fmu.enterInitializationMode)

    def exit_init(self) -> None:
        self.call("fmi2ExitInitializationMode", self._fmu.exitInitializationMode)

    def do_step(self, t: float, h: float) -> None:
        self.time = t
        self.call("fmi2DoStep", self._fmu.doStep, currentCommunicationPoint=t, communicationStepSize=h)

    # -- Model Exchange (the names the masters use for both standards) --------------------------
    def n_states(self) -> int:
        return len(self.md.derivatives)

    def n_indicators(self) -> int:
        return int(self.md.numberOfEventIndicators)

    def set_time(self, t: float) -> None:
        self.time = t
        self.call("fmi2SetTime", self._fmu.setTime, t)

    def set_states(self, ptr: Any, n: int) -> None:
        self.call("fmi2SetContinuousStates", self._fmu.setContinuousStates, ptr, n)

    def get_states(self, ptr: Any, n: int) -> None:
        self.call("fmi2GetContinuousStates", self._fmu.getContinuousStates, ptr, n)

    def get_derivatives(self, ptr: Any, n: int) -> None:
        self.call("fmi2GetDerivatives", self._fmu.getDerivatives, ptr, n)

    def get_indicators(self, ptr: Any, n: int) -> None:
        self.call("fmi2GetEventIndicators", self._fmu.getEventIndicators, ptr, n)

    def get_nominals(self, ptr: Any, n: int) -> None:
        self.call("fmi2GetNominalsOfContinuousStates", self._fmu.getNominalsOfContinuousStates, ptr, n)

    def enter_event_mode(self) -> None:
        self.call("fmi2EnterEventMode", self._fmu.enterEventMode)

    def enter_continuous_time_mode(self) -> None:
        self.call("fmi2EnterContinuousTimeMode", self._fmu.enterContinuousTimeMode)

    def update_discrete_states(self) -> tuple[bool, bool, float | None]:
        """(another pass needed, terminate, next event time or None)."""
        needed, terminate, _, _, defined, t_next = self.call("fmi2NewDiscreteStates", self._fmu.newDiscreteStates)
        return bool(needed), bool(terminate), (float(t_next) if defined else None)

    @property
    def raw(self) -> Any:
        """The fmpy object (FMU2Slave or FMU2Model) for calls this class does not wrap."""
        return self._fmu

    def close(self) -> None:
        if self._instantiated:
            try:
                self._fmu.terminate()
            except FMICallException:
                pass  # terminate is not allowed from every state (e.g. Error); free anyway
            self._fmu.freeInstance()
            self._instantiated = False
        shutil.rmtree(self._unzipped, ignore_errors=True)

    def __enter__(self) -> "Slave":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_instance(fmu_dir: Path, model_id: str, name: str, fmi: int = 2, model_exchange: bool = False) -> Any:
    """An instance of `model_id` from `fmu_dir` (FMI 2.0) or `fmu_dir/fmi3` (FMI 3.0)."""
    if fmi == 3:
        from .fmi3 import Slave3

        return Slave3(fmu_dir / "fmi3" / f"{model_id}.fmu", name, model_exchange=model_exchange)
    return Slave(fmu_dir / f"{model_id}.fmu", name, model_exchange=model_exchange)
