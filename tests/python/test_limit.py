"""The physical limit (`heli2dof limit`): the optimiser's worst error is reproduced by the plant
FMU driven open loop by its voltages, it respects the amplifiers, and no controller of the
default job does better on the same rig (a lower bound that can fail: a controller below it
would show the optimum is not one); bad arguments are one line and exit status 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from heli2dof.cmdline.output import read_csv

# S3's yaw move asks for more than the 15-V yaw amplifier gives: the whole-run limit is not zero.
ARGS = ["--variant", "rig_amplifiers", "--scenarios", "S3", "--measures", "whole_run", "--stop-time", "1.0"]


def limit(out: Path, fmu_dir: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "heli2dof.limit", "--out", str(out), "--fmu-dir", str(fmu_dir), *args],
                          capture_output=True, text=True, timeout=900)


def test_the_limit_is_reproduced_by_the_fmu_and_no_controller_beats_it(fmu_dir: Path, results: Path, tmp_path: Path) -> None:
    r = limit(tmp_path / "limit", fmu_dir, *ARGS)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "S3 whole_run: optimising" in r.stderr  # progress, per problem
    got = json.loads((tmp_path / "limit" / "limit.json").read_text())
    (o,) = got["optima"]
    assert o["status"] == "solved" and o["reproduced"]
    assert abs(o["replayed_pct"] - o["limit_pct"]) <= got["tolerance_pct"]
    assert o["limit_pct"] > 1.0, o  # infeasible: the yaw amplifier saturates
    head, v = read_csv(tmp_path / "limit" / "voltages_S3_whole_run.csv")
    assert head == ["time", "Vp", "Vy"] and len(v) == 1000
    assert np.max(np.abs(v[:, 1])) <= 24.0 + 1e-6 and np.max(np.abs(v[:, 2])) <= 15.0 + 1e-6  # rig_amplifiers: 24 / 15 V
    assert np.max(np.abs(v[:, 2])) > 14.9  # the yaw amplifier is the limit
    # Every controller of the default job on the same rig errs at least this much over its run.
    metrics = {m["run"]: m for m in json.loads((results / "metrics.json").read_text())["runs"]}
    for law in ("srasmc", "smc"):
        m = metrics[f"S3_rig_amplifiers_{law}"]
        worst = max(m["theta"]["max_error_whole_run_pct"], m["psi"]["max_error_whole_run_pct"])
        assert worst >= o["limit_pct"], (law, worst, o["limit_pct"])
    assert (tmp_path / "limit" / "limit_S3.png").stat().st_size > 10_000


@pytest.mark.parametrize("args, says", [
    (["--measures", "after_move,best"], "--measures: 'best' is not a measure"),
    (["--variant", "no_such_rig"], "no_such_rig"),
    (["--stop-time", "-1"], "--stop-time -1: must be > 0"),
    (["--scenarios", "S9"], "S9"),
])
def test_a_bad_argument_is_one_line_and_writes_nothing(fmu_dir: Path, tmp_path: Path, args: list[str], says: str) -> None:
    r = limit(tmp_path / "out", fmu_dir, *args)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and says in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "out").exists()


def test_an_interrupted_limit_writes_nothing(fmu_dir: Path, tmp_path: Path) -> None:
    """SIGTERM while IPOPT iterates ends the command as Ctrl-C does (exit 130, one line, no
    output folder): IPOPT's iteration callback raises it, and it is not taken for an optimum."""
    import signal
    import time

    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "heli2dof.limit", "--out", str(out), "--fmu-dir", str(fmu_dir),
                          "--variant", "laboratory_rig", "--scenarios", "S1", "--measures", "whole_run"],
                         stderr=subprocess.PIPE, text=True)
    try:
        assert p.stderr is not None
        line = p.stderr.readline()
        assert "optimising the voltages" in line, line
        time.sleep(1.0)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=30)
    assert p.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err, err
    assert not out.exists()
