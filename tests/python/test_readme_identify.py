"""docs/identify.md's snippets, run exactly as printed (beside test_readme.py): the lab's
workflow on the shipped example, the design, the identification with its multi-start and
bootstrap, a short tuning on the calibrated plant, and the scenario job on it. The run is the
`identify_project` fixture's (conftest.py), which test_identify.py also reads."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

# No `long` mark: the suite starts test_identify.py early, which makes the shared run (about
# 110 s on 2 cores), and this file late, to read it.


def test_the_lab_workflow_runs_as_printed(identify_project: Path) -> None:
    target = identify_project / "target"
    assert "13 of 13 parameters identifiable" in (target / "demo-design" / "design.md").read_text()
    got = json.loads((target / "demo-identify" / "identify.json").read_text())
    assert len(got["starts"]) == 3 and len(got["bootstrap"]) == 8 and all(p["identifiable"] for p in got["parameters"])
    # The page's table is this run's.
    page = (Path(__file__).resolve().parents[2] / "docs" / "identify.md").read_text()
    for p in got["parameters"]:
        assert f"| {p['name']} | " in page and f" | {p['estimate']:.5g} | " in page, p
    assert tomllib.loads((target / "demo-identify-tune" / "tuned.toml").read_text())["variant"]
    runs = {r["run"]: r for r in json.loads((target / "demo-calibrated" / "metrics.json").read_text())["runs"]}
    assert set(runs) == {"S1_smc", "S1_identified_smc"} and runs["S1_identified_smc"]["bounded"]
