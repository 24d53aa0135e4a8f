"""The builds of the extension do not undo each other: maturin's (the set-up) and cargo's (the
native runner's stage, a developer's `cargo build`) see the same PyO3 configuration when xtask
runs them, so neither recompiles pyo3 after the other."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_runner_build_after_the_set_up_recompiles_no_pyo3() -> None:
    configs = sorted((ROOT / "target" / "maturin").glob("pyo3-config-*.txt"))
    assert len(configs) == 1, configs
    # What xtask's cargo() sets for every cargo build (xtask/src/main.rs).
    env = {**os.environ, "PYO3_PYTHON": sys.executable, "PYO3_CONFIG_FILE": str(configs[0])}
    r = subprocess.run(["cargo", "build", "--release", "-p", "heli-cosim", "-p", "heli2dof-native", "--message-format", "json"],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    fresh = {}
    for line in r.stdout.splitlines():
        m = json.loads(line)
        if m.get("reason") == "compiler-artifact":
            fresh[m["target"]["name"]] = m["fresh"]
    assert fresh.get("pyo3") is True and fresh.get("pyo3_ffi") is True, fresh
    assert fresh.get("heli2dof_native") is True, fresh
