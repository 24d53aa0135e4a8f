"""Shared fixtures: the packaged FMUs (built by `cargo xtask fmus`) and one scenario run."""

from __future__ import annotations

import fcntl
import inspect
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Callable

import pytest

ROOT = Path(__file__).resolve().parents[2]
# About how long the README's default job takes inside the suite on 2 cores.
DEFAULT_JOB_SECONDS = 100.0
# The heli2dof package is installed into .venv (editable) by `cargo xtask setup`.


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "long(seconds): a test file that takes about this long on 2 cores; the suite "
                                       "starts the longest files first")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Longest files first. `cargo xtask test` hands files to its workers in this order
    (`--dist loadfile --no-loadscope-reorder`), so the files that take minutes start at once on
    different workers; by xdist's own order (most tests first) they would start last, one worker
    running them alone at the end."""
    def seconds(item: pytest.Item) -> float:
        m = item.get_closest_marker("long")
        return float(m.args[0]) if m is not None and m.args else 0.0

    # A file that reads the shared default job (`results`) without making it would start by
    # waiting for it: it ranks as if it were that much shorter, so that a worker spends the wait
    # on a file that needs nothing shared.
    reads: set[str] = set()
    makes: set[str] = set()
    for item in items:
        f = item.nodeid.split("::")[0]
        if "results" in getattr(item, "fixturenames", ()):
            reads.add(f)
        fn = getattr(item, "function", None)
        if fn is not None and "readme_project" in inspect.signature(fn).parameters:
            makes.add(f)
    waits = reads - makes

    def rank(item: pytest.Item) -> float:
        return seconds(item) - (DEFAULT_JOB_SECONDS if item.nodeid.split("::")[0] in waits else 0.0)

    items.sort(key=lambda item: -rank(item))  # stable: a file's tests keep their order


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    d = Path(os.environ.get("HELI2DOF_FMU_DIR", ROOT / "target" / "fmu"))
    for name in ("Heli2DofPlant.fmu", "Heli2DofController.fmu"):
        if not (d / name).is_file():
            pytest.fail(f"{d / name} missing: run `cargo xtask fmus` first")
    return d


@pytest.fixture(scope="session")
def plant_fmu(fmu_dir: Path) -> Path:
    return fmu_dir / "Heli2DofPlant.fmu"


@pytest.fixture(scope="session")
def controller_fmu(fmu_dir: Path) -> Path:
    return fmu_dir / "Heli2DofController.fmu"


def run_scenarios(out: Path, fmu_dir: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "heli2dof.scenarios", "--out", str(out), "--fmu-dir", str(fmu_dir), "--no-progress", *args],
        capture_output=True, text=True, cwd=ROOT,
    )


def shared(base: Path, name: str, make: Callable[[Path], None]) -> Path:
    """`base/name`, made once per test run by `make`: under pytest-xdist the workers share it (the
    first to ask makes it, under a lock; the others wait and read it). A failure is kept, so that
    the others fail with it at once instead of making it again."""
    out, done, failed = base / name, base / f"{name}.done", base / f"{name}.failed"
    with open(base / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if failed.exists():
            pytest.fail(failed.read_text(), pytrace=False)
        if not done.exists():
            shutil.rmtree(out, ignore_errors=True)
            try:
                make(out)
            except BaseException as e:
                failed.write_text(f"making {name} failed: {e}"[:20000])
                raise
            done.touch()
    return out


def session_base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@pytest.fixture(scope="session")
def readme_project(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    """A scratch project in which the README's snippets (its `cargo xtask scenarios`, the default
    job) ran as printed, once per test run; test_readme.py goes on with the docs' snippets in it.
    The job is told (writer.FULL_COPY_ENV) to also write its CSVs at full precision into
    `results-full/` beside it, for the `results` fixture: the suite runs the default job once."""
    from heli2dof.scenarios.writer import FULL_COPY_ENV
    from readme_snippets import run, scratch, snippets

    def make(project: Path) -> None:
        scratch(project)
        ran = run(snippets(("README.md",)), project, {FULL_COPY_ENV: str(project / "results-full")})
        assert ran >= 1

    return shared(session_base(tmp_path_factory), "readme_project", make)


@pytest.fixture(scope="session")
def results(tmp_path_factory: pytest.TempPathFactory, readme_project: Path) -> Path:
    """The default job with full CSVs: the README's run (`readme_project`), copied before any
    later snippet runs in that project, its CSVs replaced by their full-precision twins."""
    def make(out: Path) -> None:
        shutil.copytree(readme_project / "results", out, symlinks=True)
        full = sorted((readme_project / "results-full").glob("*.csv"))
        decimated = sorted(p.name for p in out.glob("*.csv"))
        assert [p.name for p in full] == decimated, "the full-precision CSVs are not the job's CSVs"
        for p in full:
            shutil.copyfile(p, out / p.name)

    return shared(session_base(tmp_path_factory), "results", make)


@pytest.fixture(scope="session")
def identify_project(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    """A scratch project in which docs/identify.md's snippets (the lab's workflow on the shipped
    example: design, identify, tune, scenarios) ran as printed, once per test run: the page's test
    and test_identify.py's checks of the shipped example read the same run."""
    from readme_snippets import run, scratch, snippets

    def make(project: Path) -> None:
        scratch(project)
        assert run(snippets(("docs/identify.md",)), project) >= 1

    return shared(session_base(tmp_path_factory), "identify_project", make)
