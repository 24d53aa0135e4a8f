"""Ecos (the `ecospy` wheel, pinned), a third co-simulation engine beside fmpy's and ours, on the
shipped HeliClosedLoop_ecos.ssp: its `ecos` command and its Python API run every set the SSP
holds, and their results are our master's `simultaneous` coupling to Ecos's CSV precision (6
decimals) and to rounding through the API; fmpy's Jacobi master differs by what its missing first
exchange explains."""

from __future__ import annotations

import csv
import shutil
import stat
import subprocess
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from heli2dof.masters.sspmaster import run as our_master

SETS = ("S1", "S2", "S3", "S4")
# (Ecos's column, ours): the feedback signals both ways.
SIGNALS = [("plant::theta_meas[REAL]", "plant.theta_meas"), ("plant::psi_meas[REAL]", "plant.psi_meas"),
           ("plant::dtheta_meas[REAL]", "plant.dtheta_meas"), ("plant::dpsi_meas[REAL]", "plant.dpsi_meas"),
           ("controller::Vp[REAL]", "controller.Vp"), ("controller::Vy[REAL]", "controller.Vy")]
# Ecos writes 6 decimals: half a unit of the last, and a little for the value's own rounding.
CSV_PRECISION = 5.000001e-7


@pytest.fixture(scope="module")
def ecos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel's Linux `ecos` binary. pip installs it without its execute bit, so this runs a
    copy that has one."""
    import ecospy

    src = Path(ecospy.__file__).parent / "binaries" / "ecos"
    exe = tmp_path_factory.mktemp("ecos") / "ecos"
    shutil.copy(src, exe)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return exe


@pytest.fixture
def ecos_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A TMPDIR of the test's own for Ecos, in this process and its children. Ecos 0.7.2 unpacks
    the SSP into `$TMPDIR/ecos_ssp_<uuid>` and never removes it (1.8 MB a run; the FMUs' own folders
    it removes): the test checks that this is all it leaves, and removes it."""
    scratch = tmp_path / "ecos-tmp"
    scratch.mkdir()
    monkeypatch.setenv("TMPDIR", str(scratch))
    yield scratch
    left = sorted(p.name for p in scratch.iterdir())
    shutil.rmtree(scratch)
    assert all(n.startswith("ecos_ssp_") for n in left) and len(left) <= 1, left


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path) as f:
        rows = list(csv.reader(f))
    return [h.strip() for h in rows[0]], np.array([[float(x) for x in r] for r in rows[1:]])


def test_the_ecos_ssp_holds_the_sets_ecos_can_run_and_no_enumeration(results: Path) -> None:
    """Every set of HeliClosedLoop.ssp that sets an FMI 2.0 Enumeration away from its start (the
    SMC law, the rig's rate filter) is left out of the Ecos SSP, which Ecos could not set; the
    rest are bound on the components, by name, without their Enumeration values."""
    from fmpy.ssp.ssd import find_components, read_ssd

    std, eco = read_ssd(str(results / "HeliClosedLoop.ssp")), read_ssd(str(results / "HeliClosedLoop_ecos.ssp"))
    with zipfile.ZipFile(results / "HeliClosedLoop.ssp") as z:
        every = sorted(n[len("resources/"):-len(".ssv")] for n in z.namelist() if n.endswith(".ssv"))
    bound: dict[str, set[str]] = {}
    for c in find_components(eco.system):
        for b in c.parameterBindings:
            for ps in b.parameterValues:
                bound.setdefault(ps.name, set()).update(p.name for p in ps.parameters)
                assert all(p.type != "Enumeration" and p.name not in ("law", "reference", "velocity_source")
                           for p in ps.parameters)
    assert sorted(bound) == list(SETS)
    assert set(every) - set(bound) == {f"{s}{v}" for s in SETS for v in ("_smc", "_laboratory_rig", "_laboratory_rig_smc",
                                                                        "_laboratory_rig_compensation",
                                                                        "_laboratory_rig_compensation_smc")}
    assert {"m", "Jp", "Kpp"} <= bound["S4"]
    # Only the connected connectors: no system inputs, no unconnected component input.
    assert not eco.system.connectors and all(c.startElement for c in eco.system.connections)
    assert len(std.system.connections) > len(eco.system.connections) == 4 + 2  # the sensors, the voltages


@pytest.mark.parametrize("name", SETS)
def test_ecos_runs_the_shipped_ssp_as_our_simultaneous_master(results: Path, ecos: Path, ecos_tmp: Path,
                                                              tmp_path: Path, name: str) -> None:
    ssp = results / "HeliClosedLoop_ecos.ssp"
    r = subprocess.run([str(ecos), "simulate", "--path", str(ssp), "--stopTime", "10", "--stepSize", "0.001",
                        "--parameterSet", name], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    log = r.stdout + r.stderr
    assert r.returncode == 0, log[-3000:]
    assert "[warning]" not in log and "[error]" not in log, log[-3000:]  # every bound parameter was set
    head, ecos_rows = read_csv(tmp_path / "HeliClosedLoop_ecos.csv")
    ours = our_master(ssp, name, 10.0, 1e-3, "simultaneous")
    assert len(ecos_rows) == len(ours["time"]) == 10001
    for e, o in SIGNALS:
        worst = float(np.max(np.abs(ecos_rows[:, head.index(e)] - ours[o])))
        assert worst <= CSV_PRECISION, (name, o, worst)
    # The set took effect: the S3/S4 plant is twice as heavy.
    assert ecos_rows[-1, head.index("plant::m[REAL]")] == (2.15 if name in ("S3", "S4") else 1.075)
    # fmpy's Jacobi master (ours, `jacobi`, reproduces it to the bit: test_ssp_crosscheck.py)
    # starts its connectors at 0 and skips the first exchange: a real, explained difference.
    jac = our_master(results / "HeliClosedLoop.ssp", name, 10.0, 1e-3, "jacobi")
    n = min(len(jac["time"]), len(ecos_rows))
    apart = float(np.max(np.abs(ecos_rows[:n, head.index("plant::theta_meas[REAL]")] - jac["plant.theta_meas"][:n])))
    print(f"{name}: Ecos against our simultaneous master {CSV_PRECISION:.1e} at most; against fmpy's Jacobi {apart:.2e} rad")
    assert apart > 100 * CSV_PRECISION


def test_ecos_python_api_gives_our_simultaneous_master_to_rounding(results: Path, ecos: Path, ecos_tmp: Path) -> None:
    """Through `EcosSimulation` at full precision: the same loop, up to rounding (Ecos adds its
    time up step by step; we take k h)."""
    from ecospy import EcosSimulation

    ssp = results / "HeliClosedLoop_ecos.ssp"
    sim = EcosSimulation(step_size=1e-3, ssp_path=str(ssp))
    try:
        sim.init(parameter_set="S4")
        got = [[sim.get_real("plant::theta_meas"), sim.get_real("controller::Vp")]]
        for _ in range(10000):
            sim.step()
            got.append([sim.get_real("plant::theta_meas"), sim.get_real("controller::Vp")])
        sim.terminate()
    finally:
        sim.free()
    a = np.array(got)
    ours = our_master(ssp, "S4", 10.0, 1e-3, "simultaneous")
    assert float(np.max(np.abs(a[:, 0] - ours["plant.theta_meas"]))) <= 1e-12
    assert float(np.max(np.abs(a[:, 1] - ours["controller.Vp"]))) <= 1e-9
