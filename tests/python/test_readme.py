"""Every code snippet in the README and the docs runs in the suite, exactly as printed. This file
runs the README's and the docs' up to the rig effects (the two commands, the scenario job, using
the FMUs, the interfaces, the platforms, the rig), in order; test_readme_studies.py and
test_readme_tuning.py run docs/studies.md's and docs/tuning.md's beside it. Each must succeed,
and the Python snippets check their own results with asserts. It also holds the documents' links:
every relative link names a file that exists, and an anchor that file has."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from readme_snippets import APART, DOCS, PIECES, ROOT, RUNNABLE, run, scratch, snippets

# About 280 s on 2 cores: started first (conftest.py).
pytestmark = pytest.mark.long(280)


def test_the_readme_has_the_snippets_these_tests_run() -> None:
    every = [(d, lang) for d, lang, _ in snippets()]
    kinds = [lang for _, lang in every]
    assert kinds.count("sh") >= 3 and kinds.count("python") >= 2
    other = [lang for lang in kinds if lang not in RUNNABLE]
    assert other == [], f"snippets in a language these tests cannot run: {other}"
    # Every snippet is some file's: this one's, or a document another file runs.
    mine, apart = snippets(apart=True), snippets(APART)
    assert len(mine) + len(apart) == len(every) and all(d in APART for d, _, _ in apart)
    assert {d for d, _, _ in apart} == set(APART), "a document another file runs has no snippet any more"
    assert len(PIECES.findall((ROOT / "README.md").read_text())) > 1
    # Every document with a snippet is run: one added under docs/ and not to DOCS would be skipped.
    fenced = {str(p.relative_to(ROOT)) for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
              if "\n```" in "\n" + p.read_text()}
    assert fenced <= set(DOCS), f"documents with snippets no test runs: {sorted(fenced - set(DOCS))}"
    assert {d for d, _ in every} == set(DOCS)


def anchors(text: str) -> set[str]:
    """The anchors GitHub gives a document's headings: lower case, punctuation but hyphens and
    underscores dropped, spaces as hyphens; a repeated heading gets -1, -2, ..."""
    out: set[str] = set()
    for h in re.findall(r"^#+ (.+)$", re.sub(r"(?ms)^```.*?^```", "", text), flags=re.M):
        a = re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-")
        n, base = 0, a
        while a in out:
            n += 1
            a = f"{base}-{n}"
        out.add(a)
    return out


def test_every_relative_link_of_the_documents_resolves() -> None:
    docs = [ROOT / "README.md", ROOT / "BENCHMARKS.md", *sorted((ROOT / "docs").glob("*.md"))]
    bad = []
    for doc in docs:
        text = doc.read_text()
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if target.startswith(("http://", "https://", "mailto:")):
                continue
            path, _, anchor = target.partition("#")
            f = (doc.parent / path).resolve() if path else doc
            if not f.exists():
                bad.append(f"{doc.name}: {target} (no such file)")
            elif anchor and f.suffix == ".md" and anchor not in anchors(f.read_text()):
                bad.append(f"{doc.name}: {target} (no such heading)")
    assert bad == [], bad
    assert len(docs) >= 10


def test_the_readme_snippets_up_to_the_rig_effects_run_as_printed(readme_project: Path, results: Path) -> None:
    # The README's own snippets ran in `readme_project` (conftest.py; the `results` fixture is
    # made from that run); the docs' follow in the same project, in order.
    project = readme_project
    readme = snippets(("README.md",))
    rest = [piece for piece in snippets(apart=True) if piece[0] != "README.md"]
    assert snippets(apart=True) == readme + rest
    ran = run(rest, project)
    assert ran >= 8
    # What the README says the default run writes, and how large it is.
    results = project / "results"
    size = sum(p.stat().st_size for p in results.rglob("*") if p.is_file())
    assert size < 45e6, f"default results are {size / 1e6:.1f} MB (at most 45 MB)"
    assert len(list(results.glob("S*_*.csv"))) == 120 and (results / "report.md").is_file()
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
