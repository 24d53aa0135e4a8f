"""The code snippets of the README and the docs, and how to run them exactly as printed, the way
a user following them runs them from the project root: in a scratch copy of that root
(`scratch`), so that the suite never replaces a user's own `results/` or `target/demo*`. The
snippet tests are split by document so that the suite's workers run them side by side; together
they run every snippet (test_readme.py holds that), each file its documents' in order."""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PIECES = re.compile(r"(^## [^\n]*$)|(^```(\w+)\n(.*?)^```)", re.S | re.M)
RUNNABLE = ("sh", "python")
# Every document with snippets, in the order a reader runs them: the README's default job first
# (the later pages read its results/).
DOCS = ("README.md", "docs/scenarios.md", "docs/using.md", "docs/interfaces.md", "docs/platforms.md",
        "docs/rig-effects.md", "docs/studies.md", "docs/tuning.md", "docs/identify.md")
# The documents another file runs (test_readme_studies.py, test_readme_tuning.py,
# test_readme_identify.py); the rest are test_readme.py's.
APART = ("docs/studies.md", "docs/tuning.md", "docs/identify.md")


def snippets(docs: tuple[str, ...] | None = None, apart: bool = False) -> list[tuple[str, str, str]]:
    """(document, language, body) of every fenced snippet, in order: those of `docs`, or, with
    `apart`, of every document not in APART."""
    out = []
    for doc in DOCS:
        chosen = (doc not in APART) if apart else (docs is None or doc in docs)
        if not chosen:
            continue
        for m in PIECES.finditer((ROOT / doc).read_text()):
            if m.group(2):
                out.append((doc, m.group(3), m.group(4)))
    return out


# What a scratch project does not take from the real one: the outputs the snippets write (results/,
# target/demo*, ...), cargo's configuration (written anew, below) and the history.
NOT_SHARED = ("results", "target", ".cargo", ".git")
ALIAS = 'xtask = "run --quiet --package xtask-launch --target-dir target/xtask --"'


def scratch(where: Path) -> Path:
    """A folder that looks like the project root to the snippets: every entry of the root linked,
    but for the outputs, and `target/fmu` linked alone inside a `target/` of its own. Its
    `.cargo/config.toml` is the project's, with the `cargo xtask` alias pointing at the project's
    own manifest and xtask build, so that `cargo xtask ...` runs the same build of xtask (nothing
    is rebuilt for the other path) with this folder as its working directory: what the commands
    write lands here."""
    where.mkdir(parents=True, exist_ok=True)
    for entry in ROOT.iterdir():
        if entry.name not in NOT_SHARED:
            (where / entry.name).symlink_to(entry)
    (where / "target").mkdir()
    (where / "target" / "fmu").symlink_to(ROOT / "target" / "fmu")
    config = (ROOT / ".cargo" / "config.toml").read_text()
    assert ALIAS in config, "the cargo xtask alias changed: update readme_snippets.ALIAS"
    (where / ".cargo").mkdir()
    (where / ".cargo" / "config.toml").write_text(config.replace(ALIAS, ALIAS.replace(
        "--package", f"--manifest-path {ROOT / 'Cargo.toml'} --package").replace("target/xtask", str(ROOT / "target" / "xtask"))))
    return where


def user_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != "HELI2DOF_FMU_DIR"}


def run(pieces: list[tuple[str, str, str]], cwd: Path, extra_env: dict[str, str] | None = None) -> int:
    """Run the snippets in order in `cwd` (a `scratch` folder); commands ending in `&` (a
    scheduler, workers) run in the background, each in its own session, and are stopped at the
    end by their process group. `extra_env` is added to the user's environment. What the
    foreground commands print on stderr is appended to `cwd/snippets.stderr`. Returns how many
    commands and Python snippets ran."""
    env = {**user_env(), **(extra_env or {})}
    background: list[subprocess.Popen[bytes]] = []
    try:
        ran = _run(pieces, env, background, cwd)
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
    assert all(p.poll() is not None for p in background)
    return ran


def _run(pieces: list[tuple[str, str, str]], env: dict[str, str], background: list[subprocess.Popen[bytes]], cwd: Path) -> int:
    ran = 0
    for _section, lang, body in pieces:
        if lang == "python":
            r = subprocess.run([sys.executable, "-c", body], cwd=cwd, capture_output=True, text=True, env=env, timeout=600)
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
                background.append(subprocess.Popen(shlex.split(cmd[:-1]), cwd=cwd, env=env, start_new_session=True,
                                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
                ran += 1
                continue
            r = subprocess.run(shlex.split(cmd), cwd=cwd, capture_output=True, text=True, env=env, timeout=900)
            with open(cwd / "snippets.stderr", "a") as log:
                log.write(f"$ {cmd}\n{r.stderr}")
            assert r.returncode == 0, f"README command failed: {cmd}\n{r.stderr[-3000:]}"
            ran += 1
    return ran
