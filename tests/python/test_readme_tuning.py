"""docs/tuning.md's snippets, run exactly as printed (beside test_readme.py): the shipped
tuning of both laws for the laboratory rig on a tenth of its trial budget, with its verification
(the full budget runs in `cargo xtask bench`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from readme_snippets import run, scratch, snippets

# About 150 s on 2 cores: started first (conftest.py).
pytestmark = pytest.mark.long(150)


def test_the_readme_tuning_runs_as_printed(fmu_dir: Path, tmp_path: Path) -> None:
    project = scratch(tmp_path / "project")
    tune = project / "target" / "demo-tune"
    assert run(snippets(("docs/tuning.md",)), project) >= 1
    import pyarrow.parquet as pq

    laws = pq.read_table(tune / "trials.parquet").column("law").to_pylist()
    assert laws.count("srasmc") == 96 and laws.count("smc") == 48
    md = (tune / "tune.md").read_text()
    assert "### Verification" in md and "| SRASMC | " in md and "| SMC | " in md and (tune / "tuned.toml").is_file()
    assert "## What bounds it" in md and (tune / "bandwidth.png").is_file()
