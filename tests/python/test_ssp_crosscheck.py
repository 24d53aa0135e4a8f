"""The SSP package with fmpy's own SSP master, and the cross-check reference set replayed."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssd, read_ssv
from heli2dof import crosscheck


def test_ssp_is_valid_and_names_omsimulators_fixed_step_master(results: Path) -> None:
    ssp = results / "HeliClosedLoop.ssp"
    read_ssd(str(ssp), validate=True)
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        text = z.read("SystemStructure.ssd").decode()
    assert {"SystemStructure.ssd", "resources/Heli2DofPlant.fmu", "resources/Heli2DofController.fmu",
            "resources/S1.ssv", "resources/S4.ssv"} <= names
    assert 'type="org.openmodelica"' in text and "oms:FixedStepMaster" in text
    assert '<ssd:DefaultExperiment startTime="0" stopTime="10.0"' in text


def test_fmpy_runs_the_ssp_close_to_the_scripts_master(results: Path) -> None:
    """fmpy's SSP master steps every FMU with the connector values of the previous step
    (Jacobi), so the plant sees the controller's output one step late and the controller's
    output is read after its step; the two runs therefore agree closely but not exactly."""
    ssp = results / "HeliClosedLoop.ssp"
    params = read_ssv(str(ssp), resource="resources/S4.ssv")
    r = simulate_ssp(str(ssp), stop_time=10.0, step_size=1e-3, parameter_set=params)
    script = np.loadtxt(results / "S4_srasmc.csv", delimiter=",", skiprows=1)
    header = (results / "S4_srasmc.csv").read_text().splitlines()[0].split(",")
    n = min(len(r), len(script))
    col = {name: i for i, name in enumerate(header)}
    # fmpy records after the step: its row k holds the state at t_k + h.
    theta_ssp = r["plant.theta"][: n - 1]
    theta_script = script[1:n, col["theta"]]
    diff = np.abs(theta_ssp - theta_script)
    assert abs(theta_ssp[-1] - 0.3) < 0.003
    # Measured: 4.9e-3 rad at most (during the move, from the one-step delay), 1.4e-3 rad after 2 s.
    assert 0 < diff.max() < 1e-2, diff.max()
    assert diff[2000:].max() < 3e-3, diff[2000:].max()


def test_cross_check_sets_replay_exactly(results: Path, fmu_dir: Path) -> None:
    ref = results / "crosscheck"
    s4 = {"d_amp_theta": 0.75, "d_amp_psi": 0.75, "d_omega": 2.5, "m": 2.15, "Jp": 0.043, "Jy": 0.0474,
          "Kpy": 0.8 * 0.0221, "Kpp": 0.8 * 0.022, "Kyp": 0.8 * -0.0227, "Kyy": 0.8 * 0.0022}
    for fmu, params in (("Heli2DofPlant", s4), ("Heli2DofController", {})):
        folder = ref / fmu
        for suffix in ("_in.csv", "_ref.csv", "_ref.opt"):
            assert (folder / f"{fmu}{suffix}").is_file()
        assert (folder / "ReadMe.txt").is_file()
        header = (folder / f"{fmu}_in.csv").read_text().splitlines()[0]
        assert header.startswith('"time",')
        assert crosscheck.replay(fmu_dir / f"{fmu}.fmu", folder, params) == 0.0
