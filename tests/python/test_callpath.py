"""The call-path benchmark's C floor (`cosim/benches/callpath.c`) is the FMU's arithmetic: its
RK4 of eq. (1) ends where the plant FMU's Co-Simulation steps end, to the bit, in both standards,
and its eq. (1) gives the FMU's Model Exchange derivatives. Otherwise a ratio against it would
compare different work."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from heli2dof.bench.callpath import compile_floor, run
from heli2dof.fmi.host import Fmu

ROOT = Path(__file__).resolve().parents[2]


def test_the_c_floor_does_the_fmus_arithmetic(fmu_dir: Path, tmp_path: Path) -> None:
    exe = compile_floor(tmp_path)
    p2, p3 = Fmu(fmu_dir / "Heli2DofPlant.fmu"), Fmu(fmu_dir / "fmi3" / "Heli2DofPlant.fmu")
    try:
        env = {**os.environ, "CALLPATH_VRS": f"{p2.vr('Vp')} {p2.vr('Vy')} {p2.vr('theta_meas')}"}
        floor = run([str(exe), "floor", "3000"], env)[1]
        eq1 = run([str(exe), "eq1", "3000"], env)[1]
        assert float(floor) != 0.0 and float(eq1) != 0.0
        for mode, p in (("cs2", p2), ("cs3", p3)):
            assert run([str(exe), mode, str(p.binary("linux")), p.token, "3000"], env)[1] == floor, mode
        for mode, p in (("me2", p2), ("me3", p3)):
            assert run([str(exe), mode, str(p.binary("linux")), p.token, "3000"], env)[1] == eq1, mode
    finally:
        p2.close()
        p3.close()


def test_a_bad_argument_is_one_line() -> None:
    r = subprocess.run([sys.executable, "-m", "heli2dof.bench.callpath", "--reps", "zero"], capture_output=True, text=True,
                       cwd=ROOT, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "--reps" in r.stderr and "zero" in r.stderr, r.stderr
