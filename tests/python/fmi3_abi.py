"""The FMI 3.0 binaries through their raw C ABI (ctypes), with the exact signatures of
fmi3FunctionTypes.h, a per-instance logger, and helpers that bring an instance into each state of
the FMI 3.0 Co-Simulation and Model Exchange state machines."""

from __future__ import annotations

import ctypes as C
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from fmpy import read_model_description

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
inst_t = C.c_void_p
vr_p = C.POINTER(C.c_uint32)
f64_p = C.POINTER(C.c_double)
bool_t = C.c_uint8
bool_p = C.POINTER(C.c_uint8)
size_p = C.POINTER(C.c_size_t)

LOG = C.CFUNCTYPE(None, C.c_void_p, C.c_int, C.c_char_p, C.c_char_p)


def _get(t: Any) -> tuple[Any, list[Any]]:
    return (C.c_int, [inst_t, vr_p, C.c_size_t, C.POINTER(t), C.c_size_t])


NUMERIC = {"Float32": C.c_float, "Float64": C.c_double, "Int8": C.c_int8, "UInt8": C.c_uint8, "Int16": C.c_int16,
           "UInt16": C.c_uint16, "Int32": C.c_int32, "UInt32": C.c_uint32, "Int64": C.c_int64, "UInt64": C.c_uint64,
           "Boolean": C.c_uint8, "String": C.c_char_p}

SIGNATURES: dict[str, tuple[Any, list[Any]]] = {
    "fmi3GetVersion": (C.c_char_p, []),
    "fmi3SetDebugLogging": (C.c_int, [inst_t, bool_t, C.c_size_t, C.POINTER(C.c_char_p)]),
    "fmi3InstantiateModelExchange": (inst_t, [C.c_char_p, C.c_char_p, C.c_char_p, bool_t, bool_t, C.c_void_p, LOG]),
    "fmi3InstantiateCoSimulation": (inst_t, [C.c_char_p, C.c_char_p, C.c_char_p, bool_t, bool_t, bool_t, bool_t, vr_p,
                                             C.c_size_t, C.c_void_p, LOG, C.c_void_p]),
    "fmi3InstantiateScheduledExecution": (inst_t, [C.c_char_p, C.c_char_p, C.c_char_p, bool_t, bool_t, C.c_void_p, LOG,
                                                   C.c_void_p, C.c_void_p, C.c_void_p]),
    "fmi3FreeInstance": (None, [inst_t]),
    "fmi3EnterInitializationMode": (C.c_int, [inst_t, bool_t, C.c_double, C.c_double, bool_t, C.c_double]),
    "fmi3ExitInitializationMode": (C.c_int, [inst_t]),
    "fmi3EnterEventMode": (C.c_int, [inst_t]),
    "fmi3Terminate": (C.c_int, [inst_t]),
    "fmi3Reset": (C.c_int, [inst_t]),
    **{f"fmi3Get{n}": _get(t) for n, t in NUMERIC.items()},
    **{f"fmi3Set{n}": _get(t) for n, t in NUMERIC.items()},
    "fmi3GetBinary": (C.c_int, [inst_t, vr_p, C.c_size_t, size_p, C.POINTER(C.c_void_p), C.c_size_t]),
    "fmi3SetBinary": (C.c_int, [inst_t, vr_p, C.c_size_t, size_p, C.POINTER(C.c_void_p), C.c_size_t]),
    "fmi3GetClock": (C.c_int, [inst_t, vr_p, C.c_size_t, bool_p]),
    "fmi3SetClock": (C.c_int, [inst_t, vr_p, C.c_size_t, bool_p]),
    "fmi3GetNumberOfVariableDependencies": (C.c_int, [inst_t, C.c_uint32, size_p]),
    "fmi3GetVariableDependencies": (C.c_int, [inst_t, C.c_uint32, size_p, vr_p, size_p, C.POINTER(C.c_int), C.c_size_t]),
    "fmi3GetFMUState": (C.c_int, [inst_t, C.POINTER(C.c_void_p)]),
    "fmi3SetFMUState": (C.c_int, [inst_t, C.c_void_p]),
    "fmi3FreeFMUState": (C.c_int, [inst_t, C.POINTER(C.c_void_p)]),
    "fmi3SerializedFMUStateSize": (C.c_int, [inst_t, C.c_void_p, size_p]),
    "fmi3SerializeFMUState": (C.c_int, [inst_t, C.c_void_p, C.c_char_p, C.c_size_t]),
    "fmi3DeserializeFMUState": (C.c_int, [inst_t, C.c_char_p, C.c_size_t, C.POINTER(C.c_void_p)]),
    "fmi3GetDirectionalDerivative": (C.c_int, [inst_t, vr_p, C.c_size_t, vr_p, C.c_size_t, f64_p, C.c_size_t, f64_p, C.c_size_t]),
    "fmi3GetAdjointDerivative": (C.c_int, [inst_t, vr_p, C.c_size_t, vr_p, C.c_size_t, f64_p, C.c_size_t, f64_p, C.c_size_t]),
    "fmi3EnterConfigurationMode": (C.c_int, [inst_t]),
    "fmi3ExitConfigurationMode": (C.c_int, [inst_t]),
    "fmi3GetIntervalDecimal": (C.c_int, [inst_t, vr_p, C.c_size_t, f64_p, C.POINTER(C.c_int)]),
    "fmi3GetIntervalFraction": (C.c_int, [inst_t, vr_p, C.c_size_t, C.POINTER(C.c_uint64), C.POINTER(C.c_uint64), C.POINTER(C.c_int)]),
    "fmi3GetShiftDecimal": (C.c_int, [inst_t, vr_p, C.c_size_t, f64_p]),
    "fmi3GetShiftFraction": (C.c_int, [inst_t, vr_p, C.c_size_t, C.POINTER(C.c_uint64), C.POINTER(C.c_uint64)]),
    "fmi3SetIntervalDecimal": (C.c_int, [inst_t, vr_p, C.c_size_t, f64_p]),
    "fmi3SetIntervalFraction": (C.c_int, [inst_t, vr_p, C.c_size_t, C.POINTER(C.c_uint64), C.POINTER(C.c_uint64)]),
    "fmi3SetShiftDecimal": (C.c_int, [inst_t, vr_p, C.c_size_t, f64_p]),
    "fmi3SetShiftFraction": (C.c_int, [inst_t, vr_p, C.c_size_t, C.POINTER(C.c_uint64), C.POINTER(C.c_uint64)]),
    "fmi3EvaluateDiscreteStates": (C.c_int, [inst_t]),
    "fmi3UpdateDiscreteStates": (C.c_int, [inst_t, bool_p, bool_p, bool_p, bool_p, bool_p, f64_p]),
    "fmi3EnterContinuousTimeMode": (C.c_int, [inst_t]),
    "fmi3CompletedIntegratorStep": (C.c_int, [inst_t, bool_t, bool_p, bool_p]),
    "fmi3SetTime": (C.c_int, [inst_t, C.c_double]),
    "fmi3SetContinuousStates": (C.c_int, [inst_t, f64_p, C.c_size_t]),
    "fmi3GetContinuousStateDerivatives": (C.c_int, [inst_t, f64_p, C.c_size_t]),
    "fmi3GetEventIndicators": (C.c_int, [inst_t, f64_p, C.c_size_t]),
    "fmi3GetContinuousStates": (C.c_int, [inst_t, f64_p, C.c_size_t]),
    "fmi3GetNominalsOfContinuousStates": (C.c_int, [inst_t, f64_p, C.c_size_t]),
    "fmi3GetNumberOfEventIndicators": (C.c_int, [inst_t, size_p]),
    "fmi3GetNumberOfContinuousStates": (C.c_int, [inst_t, size_p]),
    "fmi3EnterStepMode": (C.c_int, [inst_t]),
    "fmi3GetOutputDerivatives": (C.c_int, [inst_t, vr_p, C.c_size_t, C.POINTER(C.c_int32), f64_p, C.c_size_t]),
    "fmi3DoStep": (C.c_int, [inst_t, C.c_double, C.c_double, bool_t, bool_p, bool_p, bool_p, f64_p]),
    "fmi3ActivateModelPartition": (C.c_int, [inst_t, C.c_uint32, C.c_double]),
}


def header_functions(header: Path) -> set[str]:
    """The function names `fmi3Functions.h` declares."""
    import re

    return set(re.findall(r"FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+);", header.read_text()))


class Library:
    def __init__(self, fmu: Path, workdir: Path) -> None:
        with zipfile.ZipFile(fmu) as z:
            z.extractall(workdir)
        self.path = workdir / "binaries" / "x86_64-linux" / f"{fmu.stem}.so"
        self.dll = C.CDLL(str(self.path))
        for name, (res, args) in SIGNATURES.items():
            f = getattr(self.dll, name)
            f.restype = res
            f.argtypes = args

    def __getattr__(self, name: str) -> Any:
        return getattr(self.dll, name)


@dataclass
class Instance3:
    lib: Library
    token: str
    me: bool = False
    log: list[tuple[int, str, str]] = field(default_factory=list)
    state: str = ""

    def __post_init__(self) -> None:
        self._log = LOG(lambda env, st, cat, msg: self.log.append((st, cat.decode(), msg.decode(errors="replace"))))
        if self.me:
            self.c = self.lib.fmi3InstantiateModelExchange(b"inst", self.token.encode(), None, 0, 0, None, self._log)
        else:
            self.c = self.lib.fmi3InstantiateCoSimulation(b"inst", self.token.encode(), None, 0, 0, 0, 0, None, 0, None,
                                                          self._log, None)
        if not self.c:
            raise RuntimeError(f"instantiation returned NULL: {self.log}")

    @property
    def last(self) -> str:
        return self.log[-1][2] if self.log else ""

    def free(self) -> None:
        if self.c:
            self.lib.fmi3FreeInstance(self.c)
            self.c = None

    def get_f64(self, vrs: list[int], n: int) -> tuple[int, list[float]]:
        v = (C.c_double * n)()
        st = self.lib.fmi3GetFloat64(self.c, (C.c_uint32 * len(vrs))(*vrs), len(vrs), v, n)
        return st, list(v)

    def set_f64(self, vrs: list[int], vals: list[float]) -> int:
        return self.lib.fmi3SetFloat64(self.c, (C.c_uint32 * len(vrs))(*vrs), len(vrs), (C.c_double * len(vals))(*vals), len(vals))

    def do_step(self, t: float, h: float) -> int:
        flags = [C.c_uint8() for _ in range(3)]
        last = C.c_double()
        return self.lib.fmi3DoStep(self.c, t, h, 1, *(C.byref(f) for f in flags), C.byref(last))

    def update_discrete(self) -> tuple[int, bool, float]:
        b = [C.c_uint8() for _ in range(5)]
        t = C.c_double()
        st = self.lib.fmi3UpdateDiscreteStates(self.c, *(C.byref(x) for x in b), C.byref(t))
        return st, bool(b[4].value), t.value


class Fmu3:
    def __init__(self, fmu: Path, workdir: Path) -> None:
        self.path = fmu
        self.md = read_model_description(str(fmu))
        self.token = self.md.guid
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.lib = Library(fmu, workdir)
        self.plant = "Plant" in fmu.name

    def instance(self, me: bool = False) -> Instance3:
        return Instance3(self.lib, self.token, me)

    def size(self, name: str) -> int:
        v = self.vars[name]
        n = 1
        for d in v.dimensions or []:
            n *= int(d.start)
        return n

    def n_states(self) -> int:
        return sum(self.size(d.variable.derivative.name) for d in self.md.derivatives)


CS_STATES = ["Instantiated", "InitializationMode", "StepMode", "Terminated", "Error", "AfterReset"]
ME_STATES = ["Instantiated", "InitializationMode", "EventMode", "ContinuousTimeMode", "Terminated", "Error", "AfterReset"]


def bring_to(fmu: Fmu3, state: str, error_maker: Callable[[Instance3], None], me: bool) -> Instance3:
    i = fmu.instance(me)
    i.state = state
    lib = i.lib
    if state in ("Instantiated", "AfterReset"):
        if state == "AfterReset":
            assert lib.fmi3EnterInitializationMode(i.c, 0, 0.0, 0.0, 1, 10.0) == OK
            assert lib.fmi3ExitInitializationMode(i.c) == OK
            assert lib.fmi3Reset(i.c) == OK
        return i
    assert lib.fmi3EnterInitializationMode(i.c, 0, 0.0, 0.0, 1, 10.0) == OK, i.last
    if state == "InitializationMode":
        return i
    assert lib.fmi3ExitInitializationMode(i.c) == OK, i.last
    if me:
        if state == "EventMode":
            return i
        assert i.update_discrete()[0] == OK
        assert lib.fmi3EnterContinuousTimeMode(i.c) == OK
    if state in ("StepMode", "ContinuousTimeMode"):
        return i
    if state == "Terminated":
        assert lib.fmi3Terminate(i.c) == OK
        return i
    if state == "Error":
        error_maker(i)
        return i
    raise ValueError(state)
