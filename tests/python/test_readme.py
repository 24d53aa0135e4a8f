"""Every code snippet in the README, run exactly as printed, in order, from the project root, the
way a user following the README runs them; each must succeed, and the Python snippets check their
own results with asserts."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BLOCK = re.compile(r"^```(\w+)\n(.*?)^```", re.S | re.M)


def snippets() -> list[tuple[str, str]]:
    return [(lang, body) for lang, body in BLOCK.findall((ROOT / "README.md").read_text()) if lang in ("sh", "python")]


def test_the_readme_has_the_snippets_this_test_runs() -> None:
    kinds = [lang for lang, _ in snippets()]
    assert kinds.count("sh") >= 3 and kinds.count("python") >= 2
    other = [lang for lang, _ in BLOCK.findall((ROOT / "README.md").read_text()) if lang not in ("sh", "python")]
    assert other == [], f"snippets in a language this test cannot run: {other}"


def test_every_readme_snippet_runs_as_printed(fmu_dir: Path) -> None:
    shutil.rmtree(ROOT / "target" / "demo", ignore_errors=True)
    env = {k: v for k, v in os.environ.items() if k != "HELI2DOF_FMU_DIR"}
    shutil.rmtree(ROOT / "target" / "demo-study", ignore_errors=True)
    shutil.rmtree(ROOT / "target" / "demo-cluster", ignore_errors=True)
    shutil.rmtree(ROOT / "target" / "demo-tune", ignore_errors=True)
    # Commands ending in `&` (a scheduler, workers) run in the background, each in its own
    # session, and are stopped at the end by their process group.
    background: list[subprocess.Popen[bytes]] = []
    try:
        ran = run_snippets(env, background)
    finally:
        for p in background:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in background:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
    assert background and all(p.poll() is not None for p in background)
    assert ran >= 7
    # What the README says the default run writes, and how large it is.
    results = ROOT / "results"
    size = sum(p.stat().st_size for p in results.rglob("*") if p.is_file())
    assert size < 40e6, f"default results are {size / 1e6:.1f} MB (at most 40 MB)"
    assert len(list(results.glob("S*_*.csv"))) == 112 and (results / "report.md").is_file()
    assert (ROOT / "target" / "demo" / "S5_srasmc.csv").is_file()
    assert (ROOT / "target" / "demo" / "ssp_S4.csv").is_file()
    # The study run on the embedded cluster and on the hand-started one give the same rows.
    import pyarrow.parquet as pq

    a, b = (pq.read_table(ROOT / "target" / d / "runs").sort_by("run").to_pylist() for d in ("demo-study", "demo-cluster"))
    assert len(a) == len(b) == 3362
    # The shipped tuning: its trials, its chosen design and its verification.
    tune = ROOT / "target" / "demo-tune"
    assert len(pq.read_table(tune / "trials.parquet")) == 960
    assert "## Verification" in (tune / "tune.md").read_text() and (tune / "tuned.toml").is_file()
    assert all(x == y or (x != x and y != y) for ra, rb in zip(a, b) for x, y in zip(ra.values(), rb.values()))


def run_snippets(env: dict[str, str], background: list[subprocess.Popen[bytes]]) -> int:
    ran = 0
    for lang, body in snippets():
        if lang == "python":
            r = subprocess.run([sys.executable, "-c", body], cwd=ROOT, capture_output=True, text=True, env=env, timeout=600)
            assert r.returncode == 0, f"README snippet failed:\n{body}\n{r.stderr[-3000:]}"
            ran += 1
            continue
        for line in body.splitlines():
            cmd = line.split("  #")[0].strip()
            if not cmd:
                continue
            if cmd == "cargo xtask test":
                # This suite is that command's last stage: it is running it.
                assert os.environ.get("HELI2DOF_XTASK_TEST") == "1" or "PYTEST_CURRENT_TEST" in os.environ
                continue
            if cmd.endswith("&"):
                background.append(subprocess.Popen(shlex.split(cmd[:-1]), cwd=ROOT, env=env, start_new_session=True,
                                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
                ran += 1
                continue
            r = subprocess.run(shlex.split(cmd), cwd=ROOT, capture_output=True, text=True, env=env, timeout=900)
            assert r.returncode == 0, f"README command failed: {cmd}\n{r.stderr[-3000:]}"
            ran += 1
    return ran
