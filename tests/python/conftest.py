"""Shared fixtures: the packaged FMUs (built by `cargo xtask fmus`) and one scenario run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# The heli2dof package is installed into .venv (editable) by `cargo xtask setup`.


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    d = Path(os.environ.get("HELI2DOF_FMU_DIR", ROOT / "target" / "fmu"))
    for name in ("Heli2DofPlant.fmu", "Heli2DofController.fmu"):
        if not (d / name).is_file():
            pytest.fail(f"{d / name} missing: run `cargo xtask fmus` first")
    return d


@pytest.fixture(scope="session")
def plant_fmu(fmu_dir: Path) -> Path:
    return fmu_dir / "Heli2DofPlant.fmu"


@pytest.fixture(scope="session")
def controller_fmu(fmu_dir: Path) -> Path:
    return fmu_dir / "Heli2DofController.fmu"


def run_scenarios(out: Path, fmu_dir: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "heli2dof.scenarios", "--out", str(out), "--fmu-dir", str(fmu_dir), "--no-progress", *args],
        capture_output=True, text=True, cwd=ROOT,
    )


@pytest.fixture(scope="session")
def results(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    out = tmp_path_factory.mktemp("results")
    r = run_scenarios(out, fmu_dir, "--csv", "full")
    assert r.returncode == 0, r.stderr
    return out
