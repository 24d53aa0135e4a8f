"""The native runner (`heli-cosim run`, Rust, fmi crate) and the fmpy master produce the same
numbers, to the last bit, for every run of the paper's scenarios."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def native(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    exe = ROOT / "target" / "release" / "heli-cosim"
    if not exe.exists():
        subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "heli-cosim"], cwd=ROOT, check=True)
    out = tmp_path_factory.mktemp("native")
    subprocess.run([str(exe), "--fmu-dir", str(fmu_dir), "--scenario-file", str(ROOT / "python/heli2dof/scenarios.toml"),
                    "run", "--out", str(out)], check=True, capture_output=True)
    return out


@pytest.mark.parametrize("run", [f"S{s}_{law}" for s in range(1, 5) for law in ("srasmc", "smc")])
def test_native_runner_equals_fmpy_master_bit_for_bit(results: Path, native: Path, run: str) -> None:
    a_head = (results / f"{run}.csv").read_text().splitlines()[0]
    b_head = (native / f"{run}.csv").read_text().splitlines()[0]
    assert a_head == b_head
    a = np.loadtxt(results / f"{run}.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(native / f"{run}.csv", delimiter=",", skiprows=1)
    assert a.shape == b.shape and a.shape[0] == 10_001
    assert a.tobytes() == b.tobytes(), f"max difference {np.abs(a - b).max()}"
