"""FMU state robustness, lifecycle without leaks, reset determinism, and parallel instances."""

from __future__ import annotations

import ctypes as C
import os
import random
import struct
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from fmi2_abi import ERROR, OK, Fmu, Instance, Library

H = 1e-3


@pytest.fixture(scope="module", params=["Heli2DofPlant", "Heli2DofController"])
def fmu(request: pytest.FixtureRequest, fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Fmu:
    return Fmu(fmu_dir / f"{request.param}.fmu", tmp_path_factory.mktemp(request.param))


def drive(fmu: Fmu, i: Instance, k0: int, k1: int) -> list[float]:
    """An open-loop run with inputs that depend on time: the recorded outputs."""
    inp = [v.valueReference for v in fmu.md.modelVariables if v.causality == "input"][:2]
    outs = [v.valueReference for v in fmu.md.modelVariables if v.causality == "output"]
    rec: list[float] = []
    for k in range(k0, k1):
        t = k * H
        assert i.set_real(inp, [0.3 + 0.1 * ((k * 7919) % 13) / 13, 3.0 - 0.05 * (k % 17)]) == OK
        st, y = i.get_real(outs)
        assert st == OK
        rec += y
        assert i.do_step(t, H) == OK, i.log[-2:]
    return rec


def stepping(fmu: Fmu, **kw: object) -> Instance:
    i = fmu.instance(**kw)
    assert fmu.lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 0, 0.0) == OK
    assert fmu.lib.fmi2EnterInitializationMode(i.c) == OK
    if "Plant" in fmu.path.name:
        assert i.set_real([fmu.vr["d_amp_theta"]], [0.75]) == OK
    assert fmu.lib.fmi2ExitInitializationMode(i.c) == OK
    return i


def saved_blob(fmu: Fmu, steps: int = 500) -> tuple[bytes, list[float]]:
    i = stepping(fmu)
    drive(fmu, i, 0, steps)
    st, s = i.get_state()
    st2, blob = i.serialize(s)
    assert st == OK and st2 == OK
    rest = drive(fmu, i, steps, steps + 500)
    i.free()
    return blob, rest


def corruptions(blob: bytes, other: bytes) -> dict[str, bytes]:
    rnd = random.Random(1)
    out = {
        "zero length": b"",
        "one byte": blob[:1],
        "truncated header": blob[:10],
        "truncated payload": blob[: len(blob) // 2],
        "missing checksum": blob[:-4],
        "extra byte": blob + b"\0",
        "wrong version": blob[:8] + struct.pack("<I", 99) + blob[12:],
        "foreign GUID": blob[:16] + bytes([blob[16] ^ 1]) + blob[17:],
        "other FMU's blob": other,
        "random bytes": bytes(rnd.randrange(256) for _ in range(len(blob))),
        "all zeros": bytes(len(blob)),
    }
    for k in range(200):
        b = bytearray(blob)
        pos = rnd.randrange(len(b))
        b[pos] ^= 1 << rnd.randrange(8)
        out[f"bit flip {k} at {pos}"] = bytes(b)
    return out


def test_corrupt_blobs_are_refused_with_messages(fmu: Fmu, fmu_dir: Path, tmp_path: Path) -> None:
    blob, _ = saved_blob(fmu)
    other_id = "Heli2DofController" if "Plant" in fmu.path.name else "Heli2DofPlant"
    other = Fmu(fmu_dir / f"{other_id}.fmu", tmp_path)
    other_blob, _ = saved_blob(other, 10)
    i = fmu.instance()
    for what, bad in corruptions(blob, other_blob).items():
        n = len(i.log)
        st, _ = i.deserialize(bad)
        assert st == ERROR, what
        assert len(i.log) > n and ("serialized FMU state" in i.last or "0 bytes" in i.last), (what, i.last)
    # Still usable, and the good blob still restores.
    st, s = i.deserialize(blob)
    assert st == OK and fmu.lib.fmi2SetFMUstate(i.c, s) == OK
    i.free()


def test_restore_into_fresh_instance_continues_bit_identically(fmu: Fmu) -> None:
    blob, expected = saved_blob(fmu)
    i = fmu.instance()  # freshly instantiated: the state brings it to StepComplete
    st, s = i.deserialize(blob)
    assert st == OK and fmu.lib.fmi2SetFMUstate(i.c, s) == OK
    assert drive(fmu, i, 500, 1000) == expected
    assert fmu.lib.fmi2FreeFMUstate(i.c, C.byref(s)) == OK and not s.value
    assert fmu.lib.fmi2FreeFMUstate(i.c, C.byref(s)) == OK  # NULL state: ignored
    i.free()


def test_restore_in_another_process_continues_bit_identically(fmu: Fmu, tmp_path: Path) -> None:
    blob, expected = saved_blob(fmu)
    (tmp_path / "state.bin").write_bytes(blob)
    code = f"""
import sys, struct
sys.path[:0] = {[str(Path(__file__).parent), str(Path(__file__).parents[2] / 'python')]!r}
from pathlib import Path
from fmi2_abi import Fmu, OK
from test_conformance_lifecycle import drive
import ctypes as C
f = Fmu(Path({str(fmu.path)!r}), Path({str(tmp_path)!r}) / 'x')
i = f.instance()
st, s = i.deserialize(Path({str(tmp_path / 'state.bin')!r}).read_bytes())
assert st == OK and f.lib.fmi2SetFMUstate(i.c, s) == OK
sys.stdout.buffer.write(b''.join(struct.pack('<d', v) for v in drive(f, i, 500, 1000)))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True)
    assert r.returncode == 0, r.stderr.decode()
    got = list(struct.unpack(f"<{len(r.stdout) // 8}d", r.stdout))
    assert got == expected


def test_get_fmu_state_reuses_and_rejects_foreign_handles(fmu: Fmu) -> None:
    i = stepping(fmu)
    st, s = i.get_state()
    first = s.value
    assert fmu.lib.fmi2GetFMUstate(i.c, C.byref(s)) == OK and s.value == first  # overwritten in place
    bogus = C.c_void_p(0xDEAD0)
    assert fmu.lib.fmi2SetFMUstate(i.c, bogus) == ERROR and "not a live state" in i.last
    assert fmu.lib.fmi2GetFMUstate(i.c, C.byref(bogus)) == ERROR
    i.free()


def rss_kib() -> int:
    with open(f"/proc/{os.getpid()}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS"))


def test_many_saved_states_and_cycles_do_not_grow_memory(fmu: Fmu) -> None:
    def cycle() -> None:
        i = stepping(fmu)
        drive(fmu, i, 0, 20)
        for _ in range(20):
            st, s = i.get_state()
            assert st == OK
            assert fmu.lib.fmi2FreeFMUstate(i.c, C.byref(s)) == OK
        for _ in range(20):  # states the host forgets are released with the instance
            i.get_state()
        fmu.lib.fmi2Terminate(i.c)
        i.free()

    for _ in range(100):
        cycle()
    before = rss_kib()
    for _ in range(1000):
        cycle()
    growth = rss_kib() - before
    assert growth < 2048, f"RSS grew by {growth} KiB over 1000 instantiate/run/free cycles"


def test_repeated_load_unload_of_the_library(fmu: Fmu) -> None:
    def once() -> None:
        lib = Library(fmu.so)
        i = Instance(lib, fmu.guid)
        assert lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 0, 0.0) == OK
        i.free()
        lib.unload()

    for _ in range(10):
        once()
    before = rss_kib()
    for _ in range(100):
        once()
    assert rss_kib() - before < 4096


def test_reset_then_rerun_is_bit_identical(fmu: Fmu) -> None:
    i = stepping(fmu)
    first = drive(fmu, i, 0, 300)
    assert fmu.lib.fmi2Reset(i.c) == OK
    assert fmu.lib.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 0, 0.0) == OK
    assert fmu.lib.fmi2EnterInitializationMode(i.c) == OK
    if "Plant" in fmu.path.name:
        assert i.set_real([fmu.vr["d_amp_theta"]], [0.75]) == OK
    assert fmu.lib.fmi2ExitInitializationMode(i.c) == OK
    assert drive(fmu, i, 0, 300) == first
    i.free()


def test_eight_parallel_instances_match_sequential_runs(fmu: Fmu) -> None:
    sequential = []
    for _ in range(2):
        i = stepping(fmu)
        sequential.append(drive(fmu, i, 0, 2000))
        i.free()
    assert sequential[0] == sequential[1]
    results: dict[int, list[float]] = {}
    errors: list[BaseException] = []
    instances = [stepping(fmu, name=f"t{k}", logging_on=True) for k in range(8)]
    for k, inst in enumerate(instances):
        cats = (C.c_char_p * 1)(b"logFmiCalls")
        assert fmu.lib.fmi2SetDebugLogging(inst.c, 1, 1, cats) == OK

    def work(k: int) -> None:
        try:
            results[k] = drive(fmu, instances[k], 0, 2000)
        except BaseException as e:  # reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert all(results[k] == sequential[0] for k in range(8))
    for inst in instances:
        assert sum(1 for _, cat, _ in inst.log if cat == "logFmiCalls") >= 2000 * 3
        inst.free()
