"""The packaged FMUs as files: schema, static checks, exported symbols, dependencies, docs."""

from __future__ import annotations

import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

COMMON_CS = """GetTypesPlatform GetVersion SetDebugLogging Instantiate FreeInstance SetupExperiment
EnterInitializationMode ExitInitializationMode Terminate Reset GetReal GetInteger GetBoolean GetString
SetReal SetInteger SetBoolean SetString GetFMUstate SetFMUstate FreeFMUstate SerializedFMUstateSize
SerializeFMUstate DeSerializeFMUstate GetDirectionalDerivative SetRealInputDerivatives
GetRealOutputDerivatives DoStep CancelStep GetStatus GetRealStatus GetIntegerStatus GetBooleanStatus
GetStringStatus""".split()
ME_FUNCTIONS = """EnterEventMode NewDiscreteStates EnterContinuousTimeMode CompletedIntegratorStep SetTime
SetContinuousStates GetDerivatives GetEventIndicators GetContinuousStates GetNominalsOfContinuousStates""".split()
SYSTEM_LIBS = re.compile(r"^(linux-vdso|libc|libm|libgcc_s|ld-linux-x86-64|libpthread|libdl|librt)\.so")

FMUS = ["Heli2DofPlant", "Heli2DofController"]


@pytest.fixture(params=FMUS)
def fmu(request: pytest.FixtureRequest, fmu_dir: Path) -> Path:
    return fmu_dir / f"{request.param}.fmu"


@pytest.fixture(params=[(v, m) for v in ("2.0", "3.0") for m in FMUS], ids=lambda p: f"{p[1]}-FMI{p[0]}")
def any_fmu(request: pytest.FixtureRequest, fmu_dir: Path) -> Path:
    version, model = request.param
    return fmu_dir / ("fmi3" if version == "3.0" else "") / f"{model}.fmu"


# Every Linux binary an FMU carries: x86-64 in both standards, ARM64 in FMI 3.0 (FMI 2.0 has no
# platform name for it).
LINUX_BINARIES = [("2.0", "linux64"), ("3.0", "x86_64-linux"), ("3.0", "aarch64-linux")]


@pytest.fixture(params=[(v, d, m) for v, d in LINUX_BINARIES for m in FMUS], ids=lambda p: f"{p[2]}-FMI{p[0]}-{p[1]}")
def linux_binary(request: pytest.FixtureRequest, fmu_dir: Path, tmp_path: Path) -> Path:
    """One Linux binary, taken out of its FMU."""
    version, folder, model = request.param
    fmu = fmu_dir / ("fmi3" if version == "3.0" else "") / f"{model}.fmu"
    with zipfile.ZipFile(fmu) as z:
        name = f"binaries/{folder}/{model}.so"
        z.extract(name, tmp_path)
    return tmp_path / name


def is_fmi3(fmu: Path) -> bool:
    return fmu.parent.name == "fmi3"


def test_fmpy_validate_finds_no_problems(any_fmu: Path) -> None:
    assert validate_fmu(str(any_fmu)) == []


def test_fmu_manipulation_toolbox_check_passes(any_fmu: Path) -> None:
    fmutool = Path(sys.executable).parent / "fmutool"
    r = subprocess.run([str(fmutool), "-input", str(any_fmu), "-check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    version = "3.0" if is_fmi3(any_fmu) else "2.0"
    assert f"compliant with FMI-{version}" in r.stdout + r.stderr
    assert f"No semantic error against the FMI-{version[0]} standard" in r.stdout + r.stderr


def test_exports_exactly_both_apis(linux_binary: Path) -> None:
    """One binary serves both FMUs: every function of both standards' headers, nothing else."""
    import fmpy
    from fmi3_abi import header_functions

    so = linux_binary
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    symbols = {line.split()[-1] for line in out.splitlines() if line.strip()}
    fmi3 = header_functions(Path(fmpy.__file__).parent / "c-code" / "fmi3Functions.h")
    assert symbols == {f"fmi2{n}" for n in COMMON_CS + ME_FUNCTIONS} | fmi3
    assert len(COMMON_CS) == 34 and len(ME_FUNCTIONS) == 10


def test_binary_depends_only_on_system_libraries(linux_binary: Path) -> None:
    """The libraries the binary names (its NEEDED entries: objdump reads them for either
    architecture, where ldd would have to run the arm64 loader)."""
    out = subprocess.run(["objdump", "-p", str(linux_binary)], capture_output=True, text=True, check=True).stdout
    libs = re.findall(r"^\s*NEEDED\s+(\S+)", out, flags=re.M)
    assert "libc.so.6" in libs, out
    assert all(SYSTEM_LIBS.match(lib) for lib in libs), libs


# The oldest glibc the Linux binaries load on (the README's platform table says so; xtask's
# GLIBC_BASELINE builds for it).
GLIBC_BASELINE = (2, 17)


def glibc_versions(so: Path) -> set[tuple[int, ...]]:
    """Every GLIBC_x.y symbol version the binary needs, from its dynamic symbol table."""
    out = subprocess.run(["objdump", "-T", str(so)], capture_output=True, text=True, check=True).stdout
    return {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_([0-9.]+)", out)}


def test_the_linux_binary_needs_nothing_newer_than_the_glibc_baseline(linux_binary: Path) -> None:
    """FMU vendors and the Reference-FMUs target glibc 2.17 (manylinux2014): a binary that asks
    for a newer symbol version does not load on RHEL 8 (2.28) or Ubuntu 20.04 (2.31). 2.17 is
    also the first glibc with ARM64."""
    versions = glibc_versions(linux_binary)
    assert versions, "no GLIBC symbol versions: not a glibc binary?"
    too_new = sorted(v for v in versions if v > GLIBC_BASELINE)
    assert too_new == [], f"needs {['.'.join(map(str, v)) for v in too_new]}, newer than glibc 2.17"
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    assert "glibc 2.17" in readme


def test_fmi3_archive_layout(fmu_dir: Path) -> None:
    for model in FMUS:
        with zipfile.ZipFile(fmu_dir / "fmi3" / f"{model}.fmu") as z:
            names = z.namelist()
            assert names == sorted(names)
            assert set(names) == {"modelDescription.xml", "documentation/index.html", f"binaries/x86_64-linux/{model}.so",
                                  f"binaries/x86_64-windows/{model}.dll", f"binaries/aarch64-linux/{model}.so",
                                  "terminalsAndIcons/terminalsAndIcons.xml"}
            assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in z.infolist())
            binary = z.read(f"binaries/x86_64-linux/{model}.so")
            dll = z.read(f"binaries/x86_64-windows/{model}.dll")
            # Each folder holds its machine's code: the ELF header's e_machine (62 x86-64,
            # 183 AArch64), the PE header's machine (0x8664).
            arm = z.read(f"binaries/aarch64-linux/{model}.so")
            assert arm[:4] == binary[:4] == b"\x7fELF"
            assert int.from_bytes(binary[18:20], "little") == 62 and int.from_bytes(arm[18:20], "little") == 183
            pe = int.from_bytes(dll[0x3C:0x40], "little")
            assert dll[pe:pe + 4] == b"PE\0\0" and int.from_bytes(dll[pe + 4:pe + 6], "little") == 0x8664
            doc = z.read("documentation/index.html").decode()
            token = read_model_description(str(fmu_dir / "fmi3" / f"{model}.fmu")).guid
            assert f"instantiationToken <code>{token}</code>. FMI 3.0" in doc
            assert ("<code>W_hat</code> (5x2, row-major)" in doc) == (model == "Heli2DofController")
        # The same binary as the FMI 2.0 FMU.
        with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as z2:
            assert binary == z2.read(f"binaries/linux64/{model}.so")
            assert dll == z2.read(f"binaries/win64/{model}.dll")


def test_archive_layout_is_deterministic_and_documented(fmu: Path) -> None:
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
        assert names == sorted(names)
        assert {"modelDescription.xml", "documentation/index.html", f"binaries/linux64/{fmu.stem}.so"} <= set(names)
        assert all(not n.startswith(("/", "./")) and "\\" not in n for n in names)
        assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in z.infolist())
        doc = z.read("documentation/index.html").decode()
    md = read_model_description(str(fmu))
    for v in md.modelVariables:
        assert f"<code>{v.name}</code>" in doc, v.name
    assert "Equations" in doc


def test_metadata_is_complete(fmu: Path) -> None:
    md = read_model_description(str(fmu))
    assert re.fullmatch(r"\{[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}\}", md.guid)
    assert md.generationTool and md.generationDateAndTime
    assert md.defaultExperiment.stopTime == "10" and md.defaultExperiment.stepSize == "0.001"
    cs, me = md.coSimulation, md.modelExchange
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate and cs.canHandleVariableCommunicationStepSize
    assert not cs.canInterpolateInputs and cs.providesDirectionalDerivative
    # One binary, one model description, both interfaces.
    assert me is not None and me.modelIdentifier == cs.modelIdentifier
    assert me.canGetAndSetFMUstate and me.canSerializeFMUstate and me.providesDirectionalDerivative
    assert not me.needsCompletedIntegratorStep
    assert md.derivatives and all(d.variable.derivative is not None for d in md.derivatives)
    for d in md.derivatives:
        state = d.variable.derivative
        assert state.variability == "continuous" and float(state.nominal or 1.0) > 0, state.name
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real" and not v.name.startswith(("W_hat", "der_W_hat", "Gamma")):
            unit = v.unit or (v.declaredType.unit if v.declaredType else None)
            assert unit, f"{v.name} has no unit"
    assert {c.name for c in md.logCategories} >= {"logEvents", "logStatusWarning", "logStatusError", "logFmiCalls"}


def test_guids_differ_between_the_fmus(fmu_dir: Path) -> None:
    guids = {read_model_description(str(fmu_dir / f"{f}.fmu")).guid for f in FMUS}
    assert len(guids) == 2
