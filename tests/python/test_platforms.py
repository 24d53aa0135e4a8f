"""The Windows and ARM64 binaries inside the packaged FMUs against the x86-64 Linux ones: the
Windows DLLs run under wine by our C host compiled with mingw-w64, the ARM64 binaries (FMI 3.0
only) under qemu-user by the same host compiled with Debian's aarch64 cross gcc, the Linux
binaries by it compiled with gcc: one script, two transcripts, compared line by line (statuses
and log messages exactly, values to the rounding level). Wine is not a real Windows and qemu-user
not an ARM64 machine: these tests show that the binaries load, link only against system
libraries and compute what the Linux binaries compute."""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest

from heli2dof.fmi import host as hostmod
from heli2dof.spec.config import load, runs
from heli2dof.fmi.host import Fmu, Host, closed_loop_script, real, rows, unreal
from heli2dof.spec.config import DEFAULT_SCENARIOS

# About 120 s on 2 cores: started first (conftest.py).
pytestmark = pytest.mark.long(120)

IDS = ("Heli2DofPlant", "Heli2DofController")
# Windows system DLLs: present on every Windows, nothing to ship beside the FMU.
SYSTEM_DLLS = {"advapi32.dll", "bcrypt.dll", "kernel32.dll", "msvcrt.dll", "userenv.dll", "ws2_32.dll", "ntdll.dll"}
# Different compilers (rustc 1.95 and 1.63, their LLVMs) and maths libraries (glibc's libm and
# the mingw/msvcrt one; glibc's x86-64 and aarch64 ones) may round a last bit differently; more
# than this is not rounding. ARM64 is held to what the issue that added it asked: 1e-12 rad.
ROUNDING = {"windows": 1e-9, "arm64": 1e-12}
# The other platform each FMI version carries besides x86-64 Linux.
OTHERS = [(2, "windows"), (3, "windows"), (3, "arm64")]


@pytest.fixture(scope="module")
def host(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Host]:
    yield from hostmod.open_host(tmp_path_factory.mktemp("host"))


@pytest.fixture(scope="module")
def fmus(fmu_dir: Path) -> Iterator[dict[tuple[int, str], Fmu]]:
    out = {(2, i): Fmu(fmu_dir / f"{i}.fmu") for i in IDS}
    out.update({(3, i): Fmu(fmu_dir / "fmi3" / f"{i}.fmu") for i in IDS})
    yield out
    for f in out.values():
        f.close()


def both(host: Host, script_for: Any, other: str) -> dict[str, list[str]]:
    """The transcripts of the script `script_for(platform)` on Linux and on `other` (under wine
    or qemu-user)."""
    return {p: host.run(p, script_for(p)) for p in ("linux", other)}


def numbers(line: str) -> list[float]:
    return [unreal(w) for w in line.split() if re.fullmatch(r"x[0-9a-f]{16}", w)]


def assert_alike(t: dict[str, list[str]], other: str) -> float:
    """Same lines, same statuses and messages; values equal to the rounding level. Returns the
    largest difference of a value."""
    lin, win = t["linux"], t[other]
    assert len(lin) == len(win), (lin[-3:], win[-3:])
    worst = 0.0
    for a, b in zip(lin, win):
        words_a = [w for w in a.split() if not re.fullmatch(r"x[0-9a-f]{16}", w)]
        words_b = [w for w in b.split() if not re.fullmatch(r"x[0-9a-f]{16}", w)]
        assert words_a == words_b, (a, b)
        na, nb = np.array(numbers(a)), np.array(numbers(b))
        if na.size:
            assert np.all(np.isfinite(na) == np.isfinite(nb)), (a, b)
            d = np.abs(na - nb)[np.isfinite(na)]
            if d.size:
                worst = max(worst, float(d.max()))
    return worst


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("fmu_id", IDS)
def test_every_fmu_carries_every_platform(fmus: dict[tuple[int, str], Fmu], version: int, fmu_id: str) -> None:
    f = fmus[(version, fmu_id)]
    assert f.platforms() == {2: ["linux", "windows"], 3: ["linux", "windows", "arm64"]}[version]
    names = zipfile.ZipFile(f.path).namelist()
    expected = {2: ["linux64", "win64"], 3: ["x86_64-linux", "x86_64-windows", "aarch64-linux"]}[version]
    assert sorted(n.split("/")[1] for n in names if n.startswith("binaries/")) == sorted(expected)
    doc = (f.folder / "documentation" / "index.html").read_text()
    assert f"Platforms (binaries inside): {', '.join(f'<code>{e}</code>' for e in expected)}." in doc
    # The model description says so too, in its place for tool-specific data.
    md = (f.folder / "modelDescription.xml").read_text()
    assert re.findall(r'<Platform name="([^"]+)"/>', md) == expected


def header_functions(version: int) -> set[str]:
    import fmpy
    text = (Path(fmpy.__file__).parent / "c-code" / f"fmi{version}Functions.h").read_text()
    return set(re.findall(rf"FMI{version}_Export\s+fmi{version}\w+TYPE\s+(fmi{version}\w+)\s*;", text))


def pe_table(dll: Path) -> tuple[set[str], set[str]]:
    """The DLL's exported names and imported DLLs, as mingw's objdump reads its PE tables."""
    text = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(dll)], capture_output=True, text=True, check=True).stdout
    imports = {m.lower() for m in re.findall(r"DLL Name: (\S+)", text)}
    table = text.split("[Ordinal/Name Pointer] Table", 1)[1].split("\n\n", 1)[0]
    exports = set(re.findall(r"\]\s+(\S+)\s*$", table, flags=re.M))
    return exports, imports


@pytest.mark.parametrize("fmu_id", IDS)
def test_the_dll_exports_every_fmi_function_and_nothing_else(fmus: dict[tuple[int, str], Fmu], fmu_id: str) -> None:
    fmi2, fmi3 = header_functions(2), header_functions(3)
    assert len(fmi2) == 44 and len(fmi3) > 60
    for version in (2, 3):
        exports, imports = pe_table(fmus[(version, fmu_id)].binary("windows"))
        assert exports == fmi2 | fmi3, sorted(exports ^ (fmi2 | fmi3))
        assert imports <= SYSTEM_DLLS, sorted(imports - SYSTEM_DLLS)


def paper_runs() -> list[Any]:
    return runs(load([DEFAULT_SCENARIOS]), ["S1", "S2", "S3", "S4"], ["srasmc", "smc"], variants=False)


def loop_values(f: Fmu, spec: Any) -> dict[str, Any]:
    starts = {k: float(f.vars[k].start) for k in spec.plant_scale}
    return spec.plant_values(starts)


@pytest.mark.parametrize(("version", "other"), OTHERS)
def test_the_paper_closed_loop_on_another_platform_is_the_linux_one(
        host: Host, fmus: dict[tuple[int, str], Fmu], version: int, other: str) -> None:
    plant, ctrl = fmus[(version, IDS[0])], fmus[(version, IDS[1])]
    worst, identical = {}, 0
    specs = paper_runs()
    # The eight runs in one script per platform, each on fresh instances and wires: a process of
    # wine takes 2.7 s to start, the run itself a tenth of that.
    t = both(host, lambda p: "\nfree 0\nfree 1\nunwire\n".join(closed_loop_script(
        plant, ctrl, p, spec.stop_time, spec.step, 1,
        loop_values(plant, spec), {**spec.controller, "law": spec.law}) for spec in specs), other)
    assert len(specs) == 8

    def per_run(lines: list[str]) -> list[list[str]]:
        out: list[list[str]] = [[]]
        for ln in lines:
            out[-1].append(ln)
            if ln.startswith("unwire"):
                out.append([])
        return out

    runs_lin, runs_other = per_run(t["linux"]), per_run(t[other])
    assert len(runs_lin) == len(runs_other) == len(specs)
    for spec, lin, oth in zip(specs, runs_lin, runs_other):
        loop_lin = [ln for ln in lin if ln.startswith("loop")]
        assert loop_lin == [ln for ln in oth if ln.startswith("loop")] == ["loop 0"]
        a, b = np.array(rows(lin)), np.array(rows(oth))
        assert a.shape == b.shape == (10001, 7)
        worst[spec.name] = float(np.max(np.abs(a[:, 1:5] - b[:, 1:5])))
        identical += int(np.array_equal(a, b))
        # The loop tracks: the paper's claims are the Linux suite's business, but a loop that
        # agreed with a diverging Linux one would be no evidence.
        assert np.all(np.abs(a[:, 1]) < 1.0)
    print(f"FMI {version}.0 CS, largest |Linux - {other}| of theta, psi, rates per run: {worst}; "
          f"{identical} of {len(worst)} runs bit-identical in every column")
    assert max(worst.values()) <= ROUNDING[other], worst


def me_script(f: Fmu, n_states: int, n_z: int, platform: str, inputs: dict[str, float], points: int = 5) -> str:
    """Model Exchange: initialize, then at a few states off the initial one, the derivatives,
    event indicators and directional derivatives (one column per known), an event update with
    its next time event, and the continuous-time mode again."""
    md = f.md
    ders = md.derivatives
    der_vrs = [int(d.variable.valueReference) for d in ders]
    state_vrs = [int(d.variable.derivative.valueReference) for d in ders]
    input_vrs = [f.vr(k) for k in inputs]
    sizes = [int(np.prod([int(dim.start) for dim in d.variable.dimensions])) if getattr(d.variable, "dimensions", None) else 1 for d in ders]
    lines = [f"load 0 {f.version} BIN:{f.binary(platform)}", f"inst 0 me m {f.token} log", f"init 0 0 {real(10)}",
             *f.set_lines(0, inputs), "exitinit 0", "update 0", "enterct 0", f"getx 0 {n_states}"]
    rng = np.random.default_rng(7)
    for k in range(points):
        t = 0.05 + 0.23 * k
        lines.append(f"settime 0 {real(t)}")
        x = rng.normal(0.0, 0.05, n_states)
        lines.append("setx 0 " + " ".join(real(v) for v in x))
        lines += f.set_lines(0, {name: v * (1 + 0.1 * k) for name, v in inputs.items()})
        lines += [f"getdx 0 {n_states}", f"getz 0 {n_z}"]
        knowns = [(vr, size) for vr, size in zip(state_vrs, sizes)] + [(vr, 1) for vr in input_vrs]
        for vr, size in knowns:
            seeds = " ".join(real(1.0) for _ in range(size))
            lines.append(f"dd 0 {len(der_vrs)} {' '.join(map(str, der_vrs))} 1 {vr} {size} {seeds} {n_states}")
    lines += ["enterevent 0", "update 0", "enterct 0", f"getdx 0 {n_states}", "terminate 0", "free 0"]
    return "\n".join(lines)


@pytest.mark.parametrize(("version", "other"), OTHERS)
@pytest.mark.parametrize("fmu_id", IDS)
def test_model_exchange_on_another_platform_is_the_linux_one(
        host: Host, fmus: dict[tuple[int, str], Fmu], version: int, other: str, fmu_id: str) -> None:
    fmi2 = fmus[(2, fmu_id)]
    n_states, n_z = len(fmi2.md.derivatives), fmi2.md.numberOfEventIndicators
    inputs = {"Vp": 0.3, "Vy": 3.0} if fmu_id == IDS[0] else {"theta": 0.01, "psi": 0.02, "dtheta": 0.1, "dpsi": -0.1}
    t = both(host, lambda p: me_script(fmus[(version, fmu_id)], n_states, n_z, p, inputs), other)
    worst = assert_alike(t, other)
    lin = t["linux"]
    # One column per known (an FMI 3.0 array is one known) at each of the 5 points.
    knowns = len(fmus[(version, fmu_id)].md.derivatives) + len(inputs)
    assert sum(ln.startswith("dd 0 ") for ln in lin) == 5 * knowns
    assert not any(ln.split()[1] not in ("0", "ok") for ln in lin if ln.split()[0] in ("getdx", "dd", "setx", "update", "enterct")), lin
    nonzero = [numbers(ln) for ln in lin if ln.startswith("dd 0 ")]
    assert any(any(v != 0.0 for v in row) for row in nonzero)
    if fmu_id == IDS[1]:
        # The reference's corner is a time event: the update announces it.
        updates = [ln for ln in lin if ln.startswith("update ")]
        assert any(ln.split()[5] == "1" for ln in updates), updates
    print(f"FMI {version}.0 ME {fmu_id}: largest |Linux - {other}| {worst:.3g}")
    assert worst <= ROUNDING[other]


def test_fmu_state_blobs_cross_platforms(host: Host, fmus: dict[tuple[int, str], Fmu], tmp_path: Path) -> None:
    """A state saved by any binary restores in every other and continues as it would have."""
    spec = next(s for s in paper_runs() if s.name == "S4_srasmc")
    h = real(1e-3)
    for version in (2, 3):
        plant, ctrl = fmus[(version, IDS[0])], fmus[(version, IDS[1])]
        platforms = plant.platforms()

        def head(p: str) -> str:
            full = closed_loop_script(plant, ctrl, p, 1.0, 1e-3, 50, loop_values(plant, spec), {**spec.controller, "law": spec.law})
            return full.rsplit("\n", 1)[0]

        def blob(p: str, s: int) -> Path:
            return tmp_path / f"{p}{version}_{s}.bin"

        def saving(p: str) -> str:
            saves = [f"getstate {s}\nsave {s} FILE:{blob(p, s)}" for s in (0, 1)]
            return "\n".join([head(p), f"loop 500 {h} 100 0 1 0", *saves, f"loop 500 {h} 50 {real(0.5)} 1 0"])

        straight = {p: host.run(p, saving(p)) for p in platforms}
        for p in platforms:
            assert straight[p][-1] == "loop 0", straight[p][-5:]
            assert all(blob(p, s).stat().st_size > 16 for s in (0, 1))
        for p, other in ((p, o) for p in platforms for o in platforms if p != o):
            restores = [f"restore {s} FILE:{blob(other, s)}" for s in (0, 1)]
            got = host.run(p, "\n".join([head(p), *restores, f"loop 500 {h} 50 {real(0.5)} 1 0"]))
            assert [ln for ln in got if ln.startswith("restore")] == ["restore 0", "restore 0"], got  # both statuses OK
            cont = np.array(rows(got))
            ref = np.array(rows(straight[p]))[-len(cont):]
            assert cont.shape == (11, 7) and abs(cont[0, 0] - 0.5) < 1e-12
            bound = min(ROUNDING[q] for q in (p, other) if q in ROUNDING)
            assert np.max(np.abs(cont - ref)) <= bound, (p, other, np.max(np.abs(cont - ref)))
        same = {q: all(blob("linux", s).read_bytes() == blob(q, s).read_bytes() for s in (0, 1)) for q in platforms[1:]}
        print(f"FMI {version}.0: blob sizes {[blob('linux', s).stat().st_size for s in (0, 1)]}, "
              f"blobs byte-identical to Linux's: {same}")


def bad_input_script(f: Fmu, platform: str, corrupt: Path) -> str:
    """Calls that must be refused, with logging on so that every message shows: a step before
    initialization, an out-of-range parameter, a NaN input, a corrupt state blob; and a call
    that must still work after each."""
    is_plant = f.model_id == IDS[0]
    param, bad = ("m", -1.0) if is_plant else ("eta", -1.0)
    inp = "Vp" if is_plant else "theta"
    return "\n".join([
        f"load 0 {f.version} BIN:{f.binary(platform)}",
        f"inst 0 cs x {f.token} log",
        f"step 0 0 {real(1e-3)}",
        f"init 0 0 {real(1)}",
        f"set 0 r {f.vr(param)}={real(bad)}",
        f"set 0 r {f.vr(inp)}=nan",
        "exitinit 0",
        f"set 0 r {f.vr(inp)}=nan",
        f"step 0 0 {real(1e-3)}",
        "getstate 0",
        f"restore 0 FILE:{corrupt}",
        f"step 0 {real(1e-3)} {real(1e-3)}",
        f"get 0 r {f.vr(inp)}",
        "reset 0",
        "free 0",
    ])


@pytest.mark.parametrize(("version", "other"), OTHERS)
@pytest.mark.parametrize("fmu_id", IDS)
def test_bad_input_is_refused_alike(host: Host, fmus: dict[tuple[int, str], Fmu], version: int, other: str, fmu_id: str,
                                    tmp_path: Path) -> None:
    f = fmus[(version, fmu_id)]
    good = tmp_path / "good.bin"
    host.run("linux", "\n".join([f"load 0 {f.version} BIN:{f.binary('linux')}", f"inst 0 cs x {f.token}", f"init 0 0 {real(1)}",
                                 "exitinit 0", "getstate 0", f"save 0 FILE:{good}"]))
    blob = bytearray(good.read_bytes())
    blob[len(blob) // 2] ^= 0x10
    corrupt = tmp_path / "corrupt.bin"
    corrupt.write_bytes(bytes(blob))
    t = both(host, lambda p: bad_input_script(f, p, corrupt), other)
    assert t["linux"] == t[other], [(a, b) for a, b in zip(t["linux"], t[other]) if a != b]
    lin = t["linux"]
    status = {ln.split()[0] + str(i): ln.split()[1] for i, ln in enumerate(lin) if not ln.startswith("log ")}
    refused = [ln for ln in lin if ln.startswith("log 3 ")]
    # Each bad call refused with a message naming it: the step before initialization, the
    # out-of-range parameter, the NaN input twice, the corrupt blob.
    assert len(refused) >= 5, lin
    assert any("state Instantiated" in ln or "Instantiated" in ln for ln in refused)
    assert any("nan" in ln.lower() for ln in refused)
    assert any("outside" in ln or "range" in ln for ln in refused)
    assert lin[-2] == "reset 0" or lin[-2].startswith("reset 0") or "reset 0" in lin
    steps = [v for k, v in status.items() if k.startswith("step")]
    assert steps[0] == "3" and steps[-1] == "0", lin
    print(f"FMI {version}.0 {fmu_id}: {len(refused)} refusals, identical transcripts on Linux and {other}")


def test_host_has_wine_mingw_qemu_and_the_aarch64_compiler() -> None:
    """What the set-up installs for these tests (a missing one would skip nothing: it fails)."""
    assert hostmod.WINE.exists() and shutil.which(hostmod.MINGW)
    assert shutil.which(hostmod.QEMU_AARCH64) and shutil.which(hostmod.AARCH64_GCC)
    assert (hostmod.AARCH64_SYSROOT / "lib" / "libc.so.6").exists()
