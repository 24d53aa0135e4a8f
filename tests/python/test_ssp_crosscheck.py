"""The SSP package under fmpy's master, under our own, and the cross-check set under fmpy's own
cross-check tools."""

from __future__ import annotations

import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.cross_check.validate_vendor_repo import validate_test_fmu
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssd, read_ssv
from heli2dof.scenarios import crosscheck
from heli2dof.masters import sspmaster
from heli2dof.cmdline.output import read_csv

SIGNALS = ["theta", "psi", "dtheta", "dpsi", "Vp", "Vy", "d_theta", "d_psi"]


def csv(path: Path) -> dict[str, np.ndarray]:
    data = np.genfromtxt(path, delimiter=",", names=True, deletechars="")
    return {n: data[n] for n in data.dtype.names}


def test_ssp_is_valid_with_units_and_names_omsimulators_fixed_step_master(results: Path) -> None:
    ssp = results / "HeliClosedLoop.ssp"
    read_ssd(str(ssp), validate=True)
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        text = z.read("SystemStructure.ssd").decode()
    assert {"SystemStructure.ssd", "resources/Heli2DofPlant.fmu", "resources/Heli2DofController.fmu"} <= names
    assert {f"resources/S{i}{rig}{law}.ssv" for i in range(1, 5) for rig in ("", "_laboratory_rig", "_laboratory_rig_compensation")
            for law in ("", "_smc")} <= names
    assert 'type="org.openmodelica"' in text and "oms:FixedStepMaster" in text
    assert '<ssd:DefaultExperiment startTime="0" stopTime="10.0"' in text
    assert 'unit="1"' not in text
    assert re.search(r'name="theta" kind="output"><ssc:Real unit="rad"/>', text)
    assert re.search(r'name="Vp" kind="input"><ssc:Real unit="V"/>', text)
    assert '<ssc:Unit name="rad/s"><ssc:BaseUnit s="-1" rad="1"/></ssc:Unit>' in text


def test_every_component_input_has_a_source(results: Path) -> None:
    ssd = read_ssd(str(results / "HeliClosedLoop.ssp"))
    ends = {(c.endElement, c.endConnector) for c in ssd.system.connections}
    for comp in ssd.system.elements:
        for c in comp.connectors:
            if c.kind == "input":
                assert (comp.name, c.name) in ends, f"{comp.name}.{c.name} unconnected"


def test_the_readmes_fmpy_line_gives_the_scenario_up_to_the_master_delay(results: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The README's `simulate_ssp` line as printed (S1: every parameter at its default). fmpy's
    master is Jacobi: each FMU steps on the other's values of the step before, and a row holds
    the values after its step. Our master's `jacobi` coupling reproduces it to the bit, so the
    difference from the scenario CSV is exactly what the one-step delay explains, for every
    recorded signal, voltages and disturbance inputs included."""
    monkeypatch.chdir(results.parent)
    if not Path("results").exists():
        Path("results").symlink_to(results.name)
    r = simulate_ssp("results/HeliClosedLoop.ssp", stop_time=10, step_size=1e-3)
    jac = sspmaster.run(results / "HeliClosedLoop.ssp", None, 10.0, 1e-3, "jacobi")
    assert len(r) == len(jac["time"]) == 10_001
    for name in r.dtype.names:
        if "." in name or name == "time":
            assert np.array_equal(r[name], jac[name]), name
        else:  # the system's own inputs, undriven
            assert np.all(r[name] == 0.0), name
    assert {n for n in r.dtype.names if "." in n} == {n for n in jac if n != "time"}
    ref = csv(results / "S1_srasmc.csv")
    # Measured: 5.7e-4 / 9.5e-4 rad, 3.5e-3 / 2.9e-3 rad/s, 0.034 / 0.40 V at most (during the
    # move, where a 1-ms delay matters), and below 1e-7 after 2 s; disturbance inputs exactly 0.
    during = {"theta": 1e-3, "psi": 2e-3, "dtheta": 6e-3, "dpsi": 6e-3, "Vp": 0.06, "Vy": 0.6}
    after = {"theta": 1e-8, "psi": 1e-8, "dtheta": 1e-7, "dpsi": 1e-7, "Vp": 1e-6, "Vy": 1e-6}
    for s in SIGNALS:
        diff = np.abs(r[f"plant.{s}"][:-1] - ref[s][1:])  # fmpy's row k holds the values after its step
        if s.startswith("d_"):
            assert np.all(r[f"plant.{s}"] == 0.0) and np.all(ref[s] == 0.0), s
        else:
            assert 0 < diff.max() < during[s], (s, diff.max())
            assert diff[2000:].max() < after[s], (s, diff[2000:].max())
    assert np.all(r["controller.theta_ref"] == 0.0)


def test_fmpy_takes_the_parameter_sets_the_way_the_readme_says(results: Path) -> None:
    ssp = str(results / "HeliClosedLoop.ssp")
    r = simulate_ssp(ssp, stop_time=10, step_size=1e-3, parameter_set=read_ssv(ssp, resource="resources/S4.ssv"))
    jac = sspmaster.run(results / "HeliClosedLoop.ssp", "S4", 10.0, 1e-3, "jacobi")
    assert np.array_equal(r["plant.theta"], jac["plant.theta"])
    ref = csv(results / "S4_srasmc.csv")
    assert np.max(np.abs(r["plant.theta"][:-1] - ref["theta"][1:])) < 5e-3


def test_our_ssp_master_gives_every_scenario_bit_for_bit(results: Path, tmp_path: Path) -> None:
    for name, run in (("S4", "S4_srasmc"), ("S3_smc", "S3_smc"), ("S1", "S1_srasmc"),
                      ("S2_laboratory_rig", "S2_laboratory_rig_srasmc"), ("S3_laboratory_rig_smc", "S3_laboratory_rig_smc")):
        out = tmp_path / f"{name}.csv"
        p = subprocess.run([sys.executable, "-m", "heli2dof", "ssp", str(results / "HeliClosedLoop.ssp"),
                            "--parameter-set", name, "--out", str(out)], capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
        got, want = csv(out), csv(results / f"{run}.csv")
        for s in SIGNALS:
            assert np.array_equal(got[f"plant.{s}"], want[s]), (name, s)
        for s in ("s_theta", "e_psi", "theta_d"):
            assert np.array_equal(got[f"controller.{s}"], want[s]), (name, s)


def test_our_ssp_master_refuses_a_bad_parameter_set_in_one_line(results: Path, tmp_path: Path) -> None:
    p = subprocess.run([sys.executable, "-m", "heli2dof", "ssp", str(results / "HeliClosedLoop.ssp"),
                        "--parameter-set", "S5", "--out", str(tmp_path / "x.csv")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "available: S1, " in p.stderr and "S1_laboratory_rig_smc" in p.stderr
    assert not (tmp_path / "x.csv").exists()


def model_dirs(results: Path, platform: str = "linux64") -> list[Path]:
    return sorted((results / "crosscheck" / "fmus" / "2.0" / "cs" / platform).glob("*/*/*"))


@pytest.mark.parametrize("platform", ["linux64", "win64"])
def test_cross_check_set_passes_fmpys_repository_validator(results: Path, platform: str) -> None:
    dirs = model_dirs(results, platform)
    assert [d.name for d in dirs] == ["Heli2DofController", "Heli2DofPlant"]
    for d in dirs:
        assert validate_test_fmu(str(d)) == [], d
        assert (d / "ReadMe.txt").is_file() and (d / f"{d.name}.fmu").is_file()


def test_the_win64_set_is_recorded_through_the_windows_binary(results: Path) -> None:
    """The same FMU and inputs as the linux64 set; the references recorded under wine agree
    with the Linux ones to the last bits (a different compiler and maths library)."""
    worst = 0.0
    for lin, win in zip(model_dirs(results), model_dirs(results, "win64")):
        assert (lin / f"{lin.name}.fmu").read_bytes() == (win / f"{win.name}.fmu").read_bytes()
        assert (lin / f"{lin.name}_in.csv").read_text() == (win / f"{win.name}_in.csv").read_text()
        assert "under wine" in (win / "ReadMe.txt").read_text()
        _, a = read_csv(lin / f"{lin.name}_ref.csv")
        _, b = read_csv(win / f"{win.name}_ref.csv")
        assert a.shape == b.shape == (1001, len(crosscheck.OUTPUTS[lin.name]) + 1)
        worst = max(worst, float(np.max(np.abs(a - b))))
    print(f"largest |linux64 - win64| reference difference: {worst:.3g}")
    assert worst <= 1e-12


def test_cross_check_set_passes_fmpys_cross_check_simulation(results: Path, tmp_path: Path) -> None:
    """`python -m fmpy.cross_check --simulate`: an importer running each FMU at its defaults with
    the `_in.csv` inputs; every model must be reported at 100 %."""
    p = subprocess.run([sys.executable, "-m", "fmpy.cross_check", "--fmus_dir", str(results / "crosscheck" / "fmus"),
                        "--simulate"], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert p.returncode == 0, p.stderr
    html = (tmp_path / "report.html").read_text()
    rows = html.split("<tr><td>")[1:]
    # Both sets: fmpy runs the FMU's Linux binary against the win64 references too.
    assert len(rows) == 4
    for row in rows:
        assert 'label-success">100 %<' in row, row[:200]
        assert "label-danger" not in row


def test_cross_check_sets_replay_exactly_at_the_defaults(results: Path, fmu_dir: Path) -> None:
    for d in model_dirs(results):
        assert crosscheck.replay(fmu_dir / f"{d.name}.fmu", d) == 0.0


def test_the_cross_check_set_is_recorded_once_per_build_of_the_fmus(results: Path, fmu_dir: Path, tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """The set depends on the two FMUs alone: the first job records it, the next ones copy it, to
    the byte what a job records; other FMU bytes are another set."""
    from heli2dof.cmdline.output import Staging

    recorded: list[Path] = []
    record = crosscheck.record

    def counted(st: object, d: Path) -> None:
        recorded.append(d)
        record(st, d)  # type: ignore[arg-type]

    monkeypatch.setattr(crosscheck, "record", counted)
    keep = tmp_path / "keep"
    for job in ("first", "second"):
        with Staging(tmp_path / job) as st:
            crosscheck.write(st, fmu_dir, keep)
    assert recorded == [fmu_dir] and len(list(keep.glob("crosscheck-*"))) == 1

    def files(root: Path) -> dict[Path, bytes]:
        return {p.relative_to(root): p.read_bytes() for p in (root / "crosscheck").rglob("*") if p.is_file()}

    first = files(tmp_path / "first")
    assert len(first) == 20 and first == files(tmp_path / "second") == files(results)
    other = tmp_path / "other"
    other.mkdir()
    for f in fmu_dir.glob("*.fmu"):
        (other / f.name).write_bytes(f.read_bytes() + (b" " if f.stem == crosscheck.CONTROLLER_ID else b""))
    assert crosscheck.cache_key(other) != crosscheck.cache_key(fmu_dir)
