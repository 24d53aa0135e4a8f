"""A C host (tests/leakcheck/leakcheck.c) runs instantiate / run / FMU-state round trip /
refused calls / free cycles and unloads the library, under valgrind's leak checker: no leak,
no invalid access."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    exe = tmp_path_factory.mktemp("leak") / "leakcheck"
    cc = shutil.which("gcc") or shutil.which("cc")
    assert cc, "a C compiler is needed (cargo xtask setup installs gcc)"
    subprocess.run([cc, "-O1", "-g", "-Wall", "-Werror", "-o", str(exe), str(ROOT / "tests/leakcheck/leakcheck.c"), "-ldl"], check=True)
    return exe


@pytest.mark.parametrize("fmu_id,input_name", [("Heli2DofPlant", "Vp"), ("Heli2DofController", "theta")])
def test_no_leaks_under_valgrind(host: Path, fmu_dir: Path, tmp_path: Path, fmu_id: str, input_name: str) -> None:
    valgrind = shutil.which("valgrind")
    assert valgrind, "valgrind is needed (cargo xtask setup installs it)"
    fmu = fmu_dir / f"{fmu_id}.fmu"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(tmp_path)
    md = read_model_description(str(fmu))
    vr = next(v.valueReference for v in md.modelVariables if v.name == input_name)
    so = tmp_path / "binaries" / "linux64" / f"{fmu_id}.so"
    r = subprocess.run([valgrind, "-q", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
                        "--error-exitcode=9", str(host), str(so), md.guid, str(vr), "20"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "cycles 20, status bits 0" in r.stdout
