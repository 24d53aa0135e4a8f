"""Every user error at the command line: one line naming the argument, the value and what is
allowed (the nearest valid name for a misspelling), exit status 2, nothing written, no traceback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# (arguments, words the one line must contain)
CASES: list[tuple[list[str], list[str]]] = [
    (["--step", "0"], ["step 0.0 s", "> 0"]),
    (["--step", "-1e-3"], ["step -0.001 s", "> 0"]),
    (["--step", "abc"], ["--step", "'abc' is not a number"]),
    (["--step", "nan"], ["step nan s", "finite"]),
    (["--step", "20"], ["step 20.0 s is longer than the run", "stop time 10.0 s"]),
    (["--stop-time", "-1"], ["stop time -1.0 s", "> 0"]),
    (["--stop-time", "0"], ["stop time 0.0 s", "> 0"]),
    (["--stop-time", "inf"], ["stop time inf s", "finite"]),
    (["--stop-time", "1e9"], ["points", "at most"]),
    (["--set", "plant_scale.foo=2"], ["plant_scale.foo", "no variable 'foo'", "settable:"]),
    (["--set", "plant_scale.mm=2"], ["'mm'", "did you mean 'm'"]),
    (["--set", "controller.K_theta=abc"], ["controller.K_theta = 'abc'", "not a number"]),
    (["--set", "controller.K_thta=3"], ["did you mean 'K_theta'"]),
    (["--set", "foo=1"], ["--set foo=1", "unknown key 'foo'", "allowed: step, stop_time"]),
    (["--set", "foo.bar=1"], ["--set foo.bar=1", "unknown table 'foo'"]),
    (["--set", "plant.m.x=1"], ["expected KEY or TABLE.NAME"]),
    (["--set", "controller.law=pid"], ["controller.law", "--laws"]),
    (["--set", "laws=srasmc"], ["--laws"]),
    (["--set", "plant.m=-1"], ["plant.m = -1", "declared range [1e-09, inf]"]),
    (["--set", "plant.m=0"], ["plant.m = 0", "declared range [1e-09, inf]"]),
    (["--set", "plant_scale.m=-2"], ["plant_scale.m = -2", "declared range"]),
    (["--set", "plant.theta=1"], ["'theta' is not settable", "output"]),
    (["--set", "plant.Vp=1"], ["'Vp' is not settable"]),
    (["--set", "controller.reference=ramp"], ["controller.reference = 'ramp'", "one of minimum_jerk, step, sine, external"]),
    (["--set", "controller.freeze_when_saturated=3"], ["not a boolean"]),
    (["--set", "plant.integrator=rk5"], ["did you mean 'rk4'"]),
    (["--set", "K_theta"], ["expected KEY=VALUE"]),
    (["--set", "step=fast"], ["step must be a number of seconds"]),
    (["--scenarios", "S9"], ["scenario 'S9' is not defined", "choose from S1, S2, S3, S4"]),
    (["--scenarios", "s1"], ["did you mean 'S1'"]),
    (["--scenarios", "S1,,S2"], ["empty name"]),
    (["--laws", "pid"], ["law 'pid' is not defined", "choose from srasmc, smc"]),
    (["--laws", "srasm"], ["did you mean 'srasmc'"]),
    (["--variants", "stepp"], ["did you mean 'step'"]),
    (["--variants", "step", "--no-variants"], ["choose one"]),
    (["--csv", "all"], ["--csv", "invalid choice: 'all'"]),
    (["--bogus"], ["unrecognized arguments: --bogus"]),
    (["--scenario-file", "/nonexistent/my.toml"], ["--scenario-file /nonexistent/my.toml", "no such file"]),
    (["--fmu-dir", "/nonexistent"], ["--fmu-dir /nonexistent", "not found"]),
]


@pytest.fixture(scope="module", autouse=True)
def xtask_built() -> None:
    """xtask built before these tests call it: a stale xtask is rebuilt first, and the
    launcher says so (a line or two before the command's own one line, by design)."""
    r = subprocess.run(["cargo", "xtask", "--help"], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]


def run(args: list[str], cwd: Path, *cmd: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "HELI2DOF_FMU_DIR"}
    env["HELI2DOF_FMU_DIR"] = str(ROOT / "target" / "fmu")
    return subprocess.run([*(cmd or (sys.executable, "-m", "heli2dof.scenarios")), "--out", "out", "--no-progress", *args],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=120)


def assert_one_line_error(r: subprocess.CompletedProcess[str], words: list[str], cwd: Path) -> None:
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not (cwd / "out").exists(), "a refused command wrote output"
    assert r.stdout == ""


@pytest.mark.parametrize("args,words", CASES, ids=[" ".join(a) for a, _ in CASES])
def test_user_error_is_one_clear_line(tmp_path: Path, fmu_dir: Path, args: list[str], words: list[str]) -> None:
    assert_one_line_error(run(args, tmp_path), words, tmp_path)


def test_bad_scenario_file_contents_are_refused_by_name(tmp_path: Path, fmu_dir: Path) -> None:
    cases = {
        'scenario.S5.plant = { mm = 2 }\n': ["scenario.S5.plant.mm", "did you mean 'm'"],
        '[scenario.S5]\nlaw = ["smc"]\n': ["scenario.S5.law: unknown key", "did you mean 'laws'"],
        '[scenario.S5]\nlaws = ["pd"]\n': ["law 'pd' is not defined"],
        '[scenario.S5]\nstep = "1ms"\n': ["scenario.S5.step = '1ms'", "number of seconds"],
        '[scenarios.S5]\ntitle = "x"\n': ["unknown section [scenarios]", "did you mean 'scenario'"],
        '[scenario.S5\n': ["not valid TOML"],
    }
    for text, words in cases.items():
        f = tmp_path / "my.toml"
        f.write_text(text)
        assert_one_line_error(run(["--scenario-file", str(f)], tmp_path), words, tmp_path)


def test_the_console_command_and_the_module_agree(tmp_path: Path, fmu_dir: Path) -> None:
    exe = Path(sys.executable).parent / "heli2dof"
    assert_one_line_error(run(["--step", "0"], tmp_path, str(exe), "scenarios"), ["step 0.0 s"], tmp_path)
    r = subprocess.run([str(exe), "scenarioz"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "did you mean 'scenarios'" in r.stderr and "Traceback" not in r.stderr


def test_help_is_instant_and_exits_0() -> None:
    for cmd in ([sys.executable, "-m", "heli2dof.scenarios", "--help"], [sys.executable, "-m", "heli2dof", "--help"]):
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        assert r.returncode == 0 and "usage" in r.stdout.lower()


def test_xtask_passes_the_one_line_error_through(tmp_path: Path) -> None:
    r = subprocess.run(["cargo", "xtask", "scenarios", "--out", str(tmp_path / "out"), "--step", "0"],
                       capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 2, r.stderr
    last = [line for line in r.stderr.splitlines() if line.strip()][-1]
    assert "step 0.0 s" in last and "Traceback" not in r.stderr and "xtask: error" not in r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args,words", [
    (["frobnicate"], ["unrecognized subcommand 'frobnicate'", "commands: setup"]),
    (["bench", "--reps", "0"], ["--reps", "0 is not in 1..=1000"]),
    (["cosim", "run", "--scenarioz", "S1"], ["'--scenarioz'", "similar argument exists: '--scenarios'"]),
])
def test_xtask_bad_arguments_are_one_line_before_any_work(args: list[str], words: list[str]) -> None:
    r = subprocess.run(["cargo", "xtask", *args], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 2, r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and all(w in lines[0] for w in words), r.stderr


def test_xtask_help_describes_every_command_without_building() -> None:
    r = subprocess.run(["cargo", "xtask", "--help"], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0
    for cmd in ("setup", "fmus", "test", "scenarios", "cosim", "bench"):
        assert f"  {cmd} " in r.stdout
    r = subprocess.run(["cargo", "xtask", "cosim", "--help"], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0 and "accuracy" in r.stdout and "build" not in r.stderr.lower()


def test_cargo_xtask_says_when_it_waits_for_the_build_lock(tmp_path: Path) -> None:
    """While another cargo command holds the build lock of target/ (a release build here),
    `cargo xtask fmus` does not sit silent: xtask itself builds in target/xtask, and the build it
    runs says cargo's "Blocking waiting for file lock"; once the lock is free it goes on."""
    import fcntl
    import threading
    import time
    subprocess.run(["cargo", "xtask", "--help"], cwd=ROOT, capture_output=True, timeout=600)  # xtask built
    # A debug build elsewhere (cargo test, cargo build) holds target/debug: xtask does not wait
    # for it at all.
    debug_lock = ROOT / "target" / "debug" / ".cargo-lock"
    debug_lock.parent.mkdir(parents=True, exist_ok=True)
    with open(debug_lock, "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        try:
            r = subprocess.run(["cargo", "xtask", "--help"], cwd=ROOT, capture_output=True, text=True, timeout=60)
        finally:
            fcntl.flock(held, fcntl.LOCK_UN)
    assert r.returncode == 0 and "cargo xtask" in r.stdout
    lock = ROOT / "target" / "release" / ".cargo-lock"
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        p = subprocess.Popen(["cargo", "xtask", "fmus", "--platforms", "linux"], cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
        said: list[str] = []
        # A reader thread, so that a silent cargo cannot hang the test: it waits 120 s at most.
        reader = threading.Thread(target=lambda: said.extend(iter(p.stderr.readline, "")), daemon=True)  # type: ignore[union-attr]
        reader.start()
        try:
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and "Blocking" not in "".join(said):
                time.sleep(0.2)
            assert "Blocking waiting for file lock" in "".join(said), said
            assert p.poll() is None, "it waits for the lock rather than failing"
        finally:
            fcntl.flock(held, fcntl.LOCK_UN)
            try:
                p.wait(timeout=600)
            finally:
                if p.poll() is None:
                    p.kill()
    assert p.returncode == 0, "".join(said)[-2000:]
    # It rebuilt Linux-only FMUs into target/fmu: put the full set back for the tests after this.
    r = subprocess.run(["cargo", "xtask", "fmus"], cwd=ROOT, capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-2000:]
