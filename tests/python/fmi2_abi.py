"""The FMU binaries through their raw C ABI (ctypes), the way any host sees them: every
function with its exact signature, a logger that records what the FMU says per instance, and
helpers that bring an instance into each state of the FMI 2.0 Co-Simulation and Model Exchange
state machines."""

from __future__ import annotations

import ctypes as C
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from fmpy import read_model_description

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
comp_t = C.c_void_p
vr_p = C.POINTER(C.c_uint)
real_p = C.POINTER(C.c_double)
int_p = C.POINTER(C.c_int)
str_p = C.POINTER(C.c_char_p)

# The FMU always logs with format "%s" and the text as the single variadic argument; on x86-64
# that argument arrives like a sixth fixed one, so ctypes can receive it (and the test can check
# that the format really is "%s").
LOGGER = C.CFUNCTYPE(None, C.c_void_p, C.c_char_p, C.c_int, C.c_char_p, C.c_char_p, C.c_char_p)
ALLOC = C.CFUNCTYPE(C.c_void_p, C.c_size_t, C.c_size_t)
FREE = C.CFUNCTYPE(None, C.c_void_p)
STEP_FINISHED = C.CFUNCTYPE(None, C.c_void_p, C.c_int)


class Callbacks(C.Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOC), ("freeMemory", FREE),
                ("stepFinished", STEP_FINISHED), ("componentEnvironment", C.c_void_p)]


SIGNATURES: dict[str, tuple[Any, list[Any]]] = {
    "fmi2GetTypesPlatform": (C.c_char_p, []),
    "fmi2GetVersion": (C.c_char_p, []),
    "fmi2SetDebugLogging": (C.c_int, [comp_t, C.c_int, C.c_size_t, str_p]),
    "fmi2Instantiate": (comp_t, [C.c_char_p, C.c_int, C.c_char_p, C.c_char_p, C.POINTER(Callbacks), C.c_int, C.c_int]),
    "fmi2FreeInstance": (None, [comp_t]),
    "fmi2SetupExperiment": (C.c_int, [comp_t, C.c_int, C.c_double, C.c_double, C.c_int, C.c_double]),
    "fmi2EnterInitializationMode": (C.c_int, [comp_t]),
    "fmi2ExitInitializationMode": (C.c_int, [comp_t]),
    "fmi2Terminate": (C.c_int, [comp_t]),
    "fmi2Reset": (C.c_int, [comp_t]),
    "fmi2GetReal": (C.c_int, [comp_t, vr_p, C.c_size_t, real_p]),
    "fmi2GetInteger": (C.c_int, [comp_t, vr_p, C.c_size_t, int_p]),
    "fmi2GetBoolean": (C.c_int, [comp_t, vr_p, C.c_size_t, int_p]),
    "fmi2GetString": (C.c_int, [comp_t, vr_p, C.c_size_t, str_p]),
    "fmi2SetReal": (C.c_int, [comp_t, vr_p, C.c_size_t, real_p]),
    "fmi2SetInteger": (C.c_int, [comp_t, vr_p, C.c_size_t, int_p]),
    "fmi2SetBoolean": (C.c_int, [comp_t, vr_p, C.c_size_t, int_p]),
    "fmi2SetString": (C.c_int, [comp_t, vr_p, C.c_size_t, str_p]),
    "fmi2GetFMUstate": (C.c_int, [comp_t, C.POINTER(C.c_void_p)]),
    "fmi2SetFMUstate": (C.c_int, [comp_t, C.c_void_p]),
    "fmi2FreeFMUstate": (C.c_int, [comp_t, C.POINTER(C.c_void_p)]),
    "fmi2SerializedFMUstateSize": (C.c_int, [comp_t, C.c_void_p, C.POINTER(C.c_size_t)]),
    "fmi2SerializeFMUstate": (C.c_int, [comp_t, C.c_void_p, C.c_char_p, C.c_size_t]),
    "fmi2DeSerializeFMUstate": (C.c_int, [comp_t, C.c_char_p, C.c_size_t, C.POINTER(C.c_void_p)]),
    "fmi2GetDirectionalDerivative": (C.c_int, [comp_t, vr_p, C.c_size_t, vr_p, C.c_size_t, real_p, real_p]),
    "fmi2SetRealInputDerivatives": (C.c_int, [comp_t, vr_p, C.c_size_t, int_p, real_p]),
    "fmi2GetRealOutputDerivatives": (C.c_int, [comp_t, vr_p, C.c_size_t, int_p, real_p]),
    "fmi2DoStep": (C.c_int, [comp_t, C.c_double, C.c_double, C.c_int]),
    "fmi2CancelStep": (C.c_int, [comp_t]),
    "fmi2GetStatus": (C.c_int, [comp_t, C.c_int, int_p]),
    "fmi2GetRealStatus": (C.c_int, [comp_t, C.c_int, real_p]),
    "fmi2GetIntegerStatus": (C.c_int, [comp_t, C.c_int, int_p]),
    "fmi2GetBooleanStatus": (C.c_int, [comp_t, C.c_int, int_p]),
    "fmi2GetStringStatus": (C.c_int, [comp_t, C.c_int, str_p]),
    "fmi2EnterEventMode": (C.c_int, [comp_t]),
    "fmi2NewDiscreteStates": (C.c_int, [comp_t, C.c_void_p]),
    "fmi2EnterContinuousTimeMode": (C.c_int, [comp_t]),
    "fmi2CompletedIntegratorStep": (C.c_int, [comp_t, C.c_int, int_p, int_p]),
    "fmi2SetTime": (C.c_int, [comp_t, C.c_double]),
    "fmi2SetContinuousStates": (C.c_int, [comp_t, real_p, C.c_size_t]),
    "fmi2GetDerivatives": (C.c_int, [comp_t, real_p, C.c_size_t]),
    "fmi2GetEventIndicators": (C.c_int, [comp_t, real_p, C.c_size_t]),
    "fmi2GetContinuousStates": (C.c_int, [comp_t, real_p, C.c_size_t]),
    "fmi2GetNominalsOfContinuousStates": (C.c_int, [comp_t, real_p, C.c_size_t]),
}


def extract(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest / "binaries" / "linux64" / f"{fmu.stem}.so"


class Library:
    """One loaded copy of an FMU's shared library."""

    def __init__(self, so: Path) -> None:
        self.path = so
        self.dll = C.CDLL(str(so))
        for name, (res, args) in SIGNATURES.items():
            f = getattr(self.dll, name)
            f.restype = res
            f.argtypes = args

    def __getattr__(self, name: str) -> Any:
        return getattr(self.dll, name)

    def unload(self) -> None:
        handle = self.dll._handle
        del self.dll
        C.CDLL(None).dlclose.argtypes = [C.c_void_p]
        C.CDLL(None).dlclose(C.c_void_p(handle))


@dataclass
class Instance:
    lib: Library
    guid: str
    name: str = "inst"
    logging_on: bool = False
    log: list[tuple[int, str, str]] = field(default_factory=list)
    formats: set[bytes] = field(default_factory=set)
    state: str = ""  # the state the test brought it to (see bring_to)
    fmu_type: int = 1  # fmi2CoSimulation; 0 is fmi2ModelExchange

    def __post_init__(self) -> None:
        self._logger = LOGGER(self._on_log)
        self._alloc = ALLOC(lambda n, s: None)
        self._free = FREE(lambda p: None)
        self.cb = Callbacks(self._logger, self._alloc, self._free, STEP_FINISHED(0), None)
        self.c = self.lib.fmi2Instantiate(self.name.encode(), self.fmu_type, self.guid.encode(), b"file:///tmp", C.byref(self.cb), 0, int(self.logging_on))
        if not self.c:
            raise RuntimeError(f"fmi2Instantiate returned NULL: {self.log}")

    def _on_log(self, env: Any, name: bytes, status: int, category: bytes, fmt: bytes, msg: bytes) -> None:
        self.formats.add(fmt)
        self.log.append((status, category.decode(), msg.decode(errors="replace")))

    @property
    def last(self) -> str:
        return self.log[-1][2] if self.log else ""

    def free(self) -> None:
        if self.c:
            self.lib.fmi2FreeInstance(self.c)
            self.c = None

    # -- convenience wrappers ------------------------------------------------------------------
    def get_real(self, vrs: list[int]) -> tuple[int, list[float]]:
        v = (C.c_double * len(vrs))()
        st = self.lib.fmi2GetReal(self.c, (C.c_uint * len(vrs))(*vrs), len(vrs), v)
        return st, list(v)

    def set_real(self, vrs: list[int], vals: list[float]) -> int:
        return self.lib.fmi2SetReal(self.c, (C.c_uint * len(vrs))(*vrs), len(vrs), (C.c_double * len(vals))(*vals))

    def set_integer(self, vrs: list[int], vals: list[int]) -> int:
        return self.lib.fmi2SetInteger(self.c, (C.c_uint * len(vrs))(*vrs), len(vrs), (C.c_int * len(vals))(*vals))

    def do_step(self, t: float, h: float) -> int:
        return self.lib.fmi2DoStep(self.c, t, h, 1)

    def get_state(self) -> tuple[int, C.c_void_p]:
        s = C.c_void_p()
        return self.lib.fmi2GetFMUstate(self.c, C.byref(s)), s

    def serialize(self, s: C.c_void_p) -> tuple[int, bytes]:
        n = C.c_size_t()
        st = self.lib.fmi2SerializedFMUstateSize(self.c, s, C.byref(n))
        if st != OK:
            return st, b""
        buf = C.create_string_buffer(n.value)
        st = self.lib.fmi2SerializeFMUstate(self.c, s, buf, n.value)
        return st, buf.raw

    def deserialize(self, blob: bytes) -> tuple[int, C.c_void_p]:
        s = C.c_void_p()
        return self.lib.fmi2DeSerializeFMUstate(self.c, blob, len(blob), C.byref(s)), s


class Fmu:
    """A packaged FMU: its library, GUID and variables."""

    def __init__(self, fmu: Path, workdir: Path) -> None:
        self.path = fmu
        self.md = read_model_description(str(fmu))
        self.guid = self.md.guid
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.so = extract(fmu, workdir)
        self.lib = Library(self.so)
        self.n_states = len(self.md.derivatives)
        self.n_indicators = self.md.numberOfEventIndicators

    def instance(self, **kw: Any) -> Instance:
        return Instance(self.lib, self.guid, **kw)


STATES = ["Instantiated", "InitializationMode", "StepComplete", "Terminated", "Error", "AfterReset"]
ME_STATES = ["Instantiated", "InitializationMode", "EventMode", "ContinuousTimeMode", "Terminated", "Error", "AfterReset"]


def bring_to(fmu: Fmu, state: str, error_maker: Callable[[Instance], None], me: bool = False) -> Instance:
    """A fresh instance in `state`. `error_maker` drives a StepComplete (Co-Simulation) or
    ContinuousTimeMode (Model Exchange) instance into Error."""
    if me:
        return _bring_me_to(fmu, state, error_maker)
    i = fmu.instance()
    i.state = state
    if state in ("Instantiated", "AfterReset"):
        if state == "AfterReset":
            _to_step_complete(i)
            assert i.do_step(0.0, 1e-3) == OK
            assert i.lib.fmi2Reset(i.c) == OK
        return i
    assert i.lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 1, 10.0) == OK
    assert i.lib.fmi2EnterInitializationMode(i.c) == OK
    if state == "InitializationMode":
        return i
    assert i.lib.fmi2ExitInitializationMode(i.c) == OK
    if state == "StepComplete":
        return i
    if state == "Terminated":
        assert i.lib.fmi2Terminate(i.c) == OK
        return i
    if state == "Error":
        error_maker(i)
        return i
    raise ValueError(state)


def _to_step_complete(i: Instance) -> None:
    assert i.lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 1, 10.0) == OK
    assert i.lib.fmi2EnterInitializationMode(i.c) == OK
    assert i.lib.fmi2ExitInitializationMode(i.c) == OK


def _bring_me_to(fmu: Fmu, state: str, error_maker: Callable[[Instance], None]) -> Instance:
    i = fmu.instance(fmu_type=0)
    i.state = state
    lib = i.lib
    if state in ("Instantiated", "AfterReset"):
        if state == "AfterReset":
            _to_continuous_time(i)
            assert lib.fmi2Reset(i.c) == OK
        return i
    assert lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 1, 10.0) == OK
    assert lib.fmi2EnterInitializationMode(i.c) == OK
    if state == "InitializationMode":
        return i
    assert lib.fmi2ExitInitializationMode(i.c) == OK
    if state == "EventMode":
        return i
    assert lib.fmi2NewDiscreteStates(i.c, C.create_string_buffer(64)) == OK
    assert lib.fmi2EnterContinuousTimeMode(i.c) == OK
    if state == "ContinuousTimeMode":
        return i
    if state == "Terminated":
        assert lib.fmi2Terminate(i.c) == OK
        return i
    if state == "Error":
        error_maker(i)
        return i
    raise ValueError(state)


def _to_continuous_time(i: Instance) -> None:
    lib = i.lib
    assert lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 1, 10.0) == OK
    assert lib.fmi2EnterInitializationMode(i.c) == OK
    assert lib.fmi2ExitInitializationMode(i.c) == OK
    assert lib.fmi2NewDiscreteStates(i.c, C.create_string_buffer(64)) == OK
    assert lib.fmi2EnterContinuousTimeMode(i.c) == OK
