"""Every code snippet in the README runs in the suite, exactly as printed. This file runs the
sections up to the rig effects (the two commands, using the FMUs, the interfaces, the rig), in
order; test_readme_studies.py and test_readme_tuning.py run the Studies and Tuning sections beside
it. Each must succeed, and the Python snippets check their own results with asserts."""

from __future__ import annotations

from pathlib import Path

import pytest

from readme_snippets import APART, PIECES, ROOT, RUNNABLE, run, scratch, snippets

# About 280 s on 2 cores: started first (conftest.py).
pytestmark = pytest.mark.long(280)


def test_the_readme_has_the_snippets_these_tests_run() -> None:
    every = [(s, lang) for s, lang, _ in snippets()]
    kinds = [lang for _, lang in every]
    assert kinds.count("sh") >= 3 and kinds.count("python") >= 2
    other = [lang for lang in kinds if lang not in RUNNABLE]
    assert other == [], f"snippets in a language these tests cannot run: {other}"
    # Every snippet is some file's: this one's, or a section another file runs.
    mine, apart = snippets(apart=True), snippets(APART)
    assert len(mine) + len(apart) == len(every) and all(s in APART for s, _, _ in apart)
    assert {s for s, _, _ in apart} == set(APART), "a section another file runs has no snippet any more"
    assert len(PIECES.findall((ROOT / "README.md").read_text())) > len(every)


def test_the_readme_snippets_up_to_the_rig_effects_run_as_printed(fmu_dir: Path, tmp_path: Path) -> None:
    project = scratch(tmp_path / "project")
    ran = run(snippets(apart=True), project)
    assert ran >= 9
    # What the README says the default run writes, and how large it is.
    results = project / "results"
    size = sum(p.stat().st_size for p in results.rglob("*") if p.is_file())
    assert size < 40e6, f"default results are {size / 1e6:.1f} MB (at most 40 MB)"
    assert len(list(results.glob("S*_*.csv"))) == 112 and (results / "report.md").is_file()
    assert (project / "target" / "demo" / "S5_srasmc.csv").is_file()
    assert (project / "target" / "demo" / "ssp_S4.csv").is_file()
    assert "100 %" in (project / "target" / "crosscheck-report.html").read_text()


def test_the_readme_commands_write_into_the_scratch_project_not_the_users(fmu_dir: Path, tmp_path: Path) -> None:
    """`cargo xtask test` runs the README's commands in a scratch copy of the project: what they
    write lands there, and a user's own results/ and target/demo* are never replaced."""
    project = scratch(tmp_path / "project")
    name = f"probe-{tmp_path.name}"
    cmd = f"cargo xtask scenarios --out target/{name} --scenarios S1 --laws srasmc --no-variants --stop-time 1 --csv none"
    assert run([("probe", "sh", cmd + "\n")], project) == 1
    assert (project / "target" / name / "report.md").is_file()
    assert not (ROOT / "target" / name).exists()
    assert (project / "target" / "fmu").resolve() == (ROOT / "target" / "fmu").resolve()
