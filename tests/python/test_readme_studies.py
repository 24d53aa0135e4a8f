"""docs/studies.md's snippets, run exactly as printed (beside test_readme.py): the shipped
robustness map on the embedded cluster, its Python check, and the same study on a hand-started
scheduler and workers on 127.0.0.1, stopped by process group at the end."""

from __future__ import annotations

from pathlib import Path

import pytest

from readme_snippets import run, scratch, snippets

# About 60 s on 2 cores: started first (conftest.py).
pytestmark = pytest.mark.long(60)


def test_the_readme_studies_run_as_printed(fmu_dir: Path, tmp_path: Path) -> None:
    project = scratch(tmp_path / "project")
    pieces = snippets(("docs/studies.md",))
    # The scheduler and the workers, in the background.
    assert sum(ln.split("  #")[0].strip().endswith("&") for _, _, body in pieces for ln in body.splitlines()) == 2
    assert run(pieces, project) >= 4
    import pyarrow.parquet as pq

    # The study run on the embedded cluster and on the hand-started one give the same rows.
    a, b = (pq.read_table(project / "target" / d / "runs").sort_by("run").to_pylist() for d in ("demo-study", "demo-cluster"))
    assert len(a) == len(b) == 3362
    assert all(x == y or (x != x and y != y) for ra, rb in zip(a, b) for x, y in zip(ra.values(), rb.values()))
