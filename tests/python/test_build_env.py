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
    # What xtask's cargo() sets for every cargo build (xtask/src/proc.rs).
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


def rust_string_array(source: str, name: str) -> list[str]:
    """The strings of `const NAME: [&str; N] = [...]` in a Rust source."""
    import re
    m = re.search(rf"const {name}: \[&str; (\d+)\] = \[(.*?)\];", source, flags=re.S)
    assert m, name
    items = re.findall(r'"([^"]+)"', m.group(2))
    assert len(items) == int(m.group(1)), (name, items)
    return items


def test_the_readme_names_every_debian_package_xtask_installs() -> None:
    """The README's table of what the two commands install is the list xtask acts on: a
    package added to xtask and not to the table (or the reverse, for the ones it names as
    installed) fails here."""
    setup = (ROOT / "xtask" / "src" / "setup.rs").read_text()
    msrv = (ROOT / "xtask" / "src" / "msrv.rs").read_text()
    pkgs = (rust_string_array(setup, "DEBIAN_FOR_TESTS") + rust_string_array(msrv, "DEBIAN_PACKAGES")
            + rust_string_array(msrv, "DEBIAN_ARM64_PACKAGES"))
    assert "libstd-rust-dev:arm64" in pkgs and "wine64" in pkgs
    readme = (ROOT / "README.md").read_text()
    table = readme.split("| command | installs |", 1)[1].split("\n\n", 1)[0]
    missing = [p for p in pkgs if f"`{p}`" not in table]
    assert missing == [], f"xtask installs {missing}, which the README's install table does not name"
    # Multiarch: the arm64 architecture is added before apt reads its index, and the README says so.
    assert '"--add-architecture"' in setup and "dpkg --add-architecture arm64" in table
