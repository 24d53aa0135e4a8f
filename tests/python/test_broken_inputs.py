"""What a user's broken files, unwritable folders and signals get from every command: one line
naming the file and what is wrong with it (exit 2), or, for Ctrl-C and SIGTERM, one line saying
what is kept and what to run next (exit 130); never a traceback, and nothing half-written."""

from __future__ import annotations

import io
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path
from typing import Callable

import pytest

ROOT = Path(__file__).resolve().parents[2]
PLANT, CONTROLLER = "Heli2DofPlant.fmu", "Heli2DofController.fmu"


def not_a_zip(real: bytes) -> bytes:
    return b"this is not an FMU\n" * 50


def truncated(real: bytes) -> bytes:
    return real[: len(real) // 2]


def without_model_description(real: bytes) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(real)) as src, zipfile.ZipFile(buf, "w") as dst:
        for n in src.namelist():
            if n != "modelDescription.xml":
                dst.writestr(n, src.read(n))
    return buf.getvalue()


def damaged(real: bytes) -> bytes:
    """A zip whose directory is intact but whose data is not: the CRC check finds it."""
    return damaged_member(real, "modelDescription.xml")


def damaged_member(real: bytes, member: str) -> bytes:
    """The archive stored uncompressed, one byte of `member`'s data flipped."""
    buf = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(real)) as src, zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as dst:
        for n in src.namelist():
            dst.writestr(n, src.read(n))
    data = bytearray(buf.getvalue())
    with zipfile.ZipFile(io.BytesIO(bytes(data))) as z:
        info = z.getinfo(member)
    data[info.header_offset + 30 + len(info.filename.encode()) + len(info.extra) + 10] ^= 0xFF
    return bytes(data)


BREAKS: dict[str, tuple[Callable[[bytes], bytes], str]] = {
    "not-a-zip": (not_a_zip, "not a zip archive, or truncated"),
    "truncated": (truncated, "not a zip archive, or truncated"),
    "no-model-description": (without_model_description, "without modelDescription.xml"),
    "damaged": (damaged, "fails its CRC check"),
}


def run(cmd: list[str], cwd: Path, **extra_env: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "HELI2DOF_FMU_DIR"} | extra_env
    return subprocess.run([sys.executable, "-m", "heli2dof", *cmd], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=300)


def assert_one_line(r: subprocess.CompletedProcess[str], words: list[str], code: int = 2) -> str:
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == code, r.stderr[-3000:]
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    assert len(lines) == 1, r.stderr[-3000:]
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def broken_fmu_dir(tmp_path: Path, fmu_dir: Path, which: str, how: str) -> Path:
    d = tmp_path / "fmus"
    d.mkdir()
    for name in (PLANT, CONTROLLER):
        shutil.copy(fmu_dir / name, d / name)
    (d / which).write_bytes(BREAKS[how][0]((fmu_dir / which).read_bytes()))
    return d


# Every command that reads the FMUs, with what keeps each cheap once the FMUs pass.
FMU_COMMANDS = {
    "scenarios": ["scenarios", "--scenarios", "S1", "--laws", "srasmc", "--no-variants", "--stop-time", "1"],
    "study": ["study", "robustness_map", "--workers", "1"],
    "tune": ["tune", "laboratory_rig", "--workers", "1"],
}


@pytest.mark.parametrize("how", list(BREAKS))
@pytest.mark.parametrize("command", list(FMU_COMMANDS))
def test_a_broken_fmu_is_one_line_naming_it(tmp_path: Path, fmu_dir: Path, command: str, how: str) -> None:
    for which in (PLANT, CONTROLLER):
        sub = tmp_path / which
        sub.mkdir()
        d = broken_fmu_dir(sub, fmu_dir, which, how)
        out = sub / "out"
        r = run([*FMU_COMMANDS[command], "--fmu-dir", str(d), "--out", str(out), "--no-progress"], sub)
        assert_one_line(r, [f"heli2dof {command}:", str(d / which), BREAKS[how][1]])
        assert not out.exists()


@pytest.mark.parametrize("command", list(FMU_COMMANDS))
def test_an_unwritable_out_is_one_line_naming_it(tmp_path: Path, fmu_dir: Path, command: str) -> None:
    for out in ("/proc/heli2dof-out", str(tmp_path / "a-file" / "out")):
        (tmp_path / "a-file").write_text("a file, not a folder\n")
        r = run([*FMU_COMMANDS[command], "--fmu-dir", str(fmu_dir), "--out", out, "--no-progress"], tmp_path)
        assert_one_line(r, [f"heli2dof {command}:", f"--out {out}", "cannot be made or written"])
        assert not Path(out).exists()


def test_scenarios_out_that_cannot_be_made_leaves_no_folders_behind(tmp_path: Path, fmu_dir: Path) -> None:
    """The folders made to check an --out are removed again when the check fails."""
    out = tmp_path / "new" / "deeper" / "out"
    r = run([*FMU_COMMANDS["scenarios"], "--fmu-dir", str(fmu_dir), "--out", str(out), "--step", "0"], tmp_path)
    assert_one_line(r, ["step 0.0 s"])
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("how", list(BREAKS))
def test_a_broken_ssp_is_one_line_naming_it(tmp_path: Path, results: Path, how: str) -> None:
    real = (results / "HeliClosedLoop.ssp").read_bytes()
    ssp = tmp_path / "broken.ssp"
    if how == "no-model-description":
        # For an SSP, the member it must hold is its SystemStructure.ssd.
        buf = io.BytesIO()
        with zipfile.ZipFile(io.BytesIO(real)) as src, zipfile.ZipFile(buf, "w") as dst:
            for n in src.namelist():
                if n != "SystemStructure.ssd":
                    dst.writestr(n, src.read(n))
        ssp.write_bytes(buf.getvalue())
        words = ["without SystemStructure.ssd"]
    elif how == "damaged":
        ssp.write_bytes(damaged_member(real, "SystemStructure.ssd"))
        words = ["fails its CRC check"]
    else:
        ssp.write_bytes(BREAKS[how][0](real))
        words = [BREAKS[how][1]]
    out = tmp_path / "out.csv"
    r = run(["ssp", str(ssp), "--out", str(out)], tmp_path)
    assert_one_line(r, ["heli2dof ssp:", str(ssp), *words])
    assert not out.exists() and list(tmp_path.iterdir()) == [ssp]


def test_an_ssp_holding_a_truncated_fmu_names_the_fmu(tmp_path: Path, results: Path) -> None:
    buf = io.BytesIO()
    with zipfile.ZipFile(results / "HeliClosedLoop.ssp") as src, zipfile.ZipFile(buf, "w") as dst:
        for n in src.namelist():
            body = src.read(n)
            dst.writestr(n, truncated(body) if n.endswith(f"/{PLANT}") else body)
    ssp = tmp_path / "inner.ssp"
    ssp.write_bytes(buf.getvalue())
    r = run(["ssp", str(ssp), "--out", str(tmp_path / "out.csv")], tmp_path)
    assert_one_line(r, [f"{ssp}: resources/{PLANT}", "not a zip archive, or truncated"])


def test_ssp_unwritable_out_is_one_line(tmp_path: Path, results: Path) -> None:
    r = run(["ssp", str(results / "HeliClosedLoop.ssp"), "--out", "/proc/heli2dof/x.csv"], tmp_path)
    assert_one_line(r, ["--out /proc/heli2dof/x.csv", "its folder cannot be made or written"])


def test_a_scenario_file_that_is_not_text_or_is_a_folder_is_one_line(tmp_path: Path, fmu_dir: Path) -> None:
    binary = tmp_path / "binary.toml"
    binary.write_bytes(bytes(range(256)))
    for f, words in ((binary, ["not a text file"]),):
        r = run([*FMU_COMMANDS["scenarios"], "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "out"),
                 "--scenario-file", str(f)], tmp_path)
        assert_one_line(r, [f"--scenario-file {f}", *words])
    spec = tmp_path / "spec-folder.toml"
    spec.mkdir()
    r = run(["study", str(spec), "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "out")], tmp_path)
    assert_one_line(r, [str(spec), "is a folder"])


def test_an_fmi2_only_folder_runs_and_says_what_it_leaves_out(tmp_path: Path, fmu_dir: Path) -> None:
    """A job needs only the FMUs it runs: with --fmi 2 and no fmi3/, the FMI 3.0 rows of the
    interface table are left out, said on the way and in the report; --fmi 3 is refused by name."""
    d = tmp_path / "fmi2"
    d.mkdir()
    for name in (PLANT, CONTROLLER):
        shutil.copy(fmu_dir / name, d / name)
    out = tmp_path / "out"
    r = run(["scenarios", "--fmu-dir", str(d), "--out", str(out), "--scenarios", "S1", "--no-variants", "--stop-time", "1"],
            tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "has no FMI 3.0 FMUs (fmi3/): the interface table leaves out its FMI 3.0 rows" in r.stderr
    report = (out / "report.md").read_text()
    assert "so the FMI 3.0 rows are left out" in report
    assert "| S1 | FMI 2 ME" in report and "FMI 3 CS" not in report
    r = run(["scenarios", "--fmu-dir", str(d), "--out", str(tmp_path / "out3"), "--fmi", "3"], tmp_path)
    assert_one_line(r, ["fmi3/Heli2DofPlant.fmu not found there", "or run with --fmi 2"])


def test_a_job_that_cannot_finish_in_reasonable_time_is_refused_with_its_estimate(tmp_path: Path, fmu_dir: Path) -> None:
    args = ["scenarios", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "out"), "--step", "1e-8", "--stop-time", "0.1",
            "--scenarios", "S1", "--no-variants"]
    line = assert_one_line(run(args, tmp_path), ["--step 1e-08 s", "the job's 2 runs and the report's own runs are about 1e+08 communication points", "--allow-long"])
    assert " h " in line or " min " in line
    assert not (tmp_path / "out").exists()


def test_a_long_run_says_how_far_it_has_come(tmp_path: Path, fmu_dir: Path) -> None:
    """A run on the fmpy master that takes more than a few seconds shows its simulated time,
    steps per second and the time left on the status line."""
    out = tmp_path / "out"
    r = run(["scenarios", "--fmu-dir", str(fmu_dir), "--out", str(out), "--step", "5e-4", "--stop-time", "10",
             "--scenarios", "S1", "--laws", "srasmc", "--no-variants", "--no-thresholds", "--csv", "none"], tmp_path,
            # Every 0.2 s rather than after 3 s, so that a run of a second or two (20 000 steps) shows
            # it: at 1e-4 the job's interface table alone took half a minute.
            HELI2DOF_PROGRESS_EVERY_S="0.2")
    assert r.returncode == 0, r.stderr[-3000:]
    ticks = [p for p in r.stderr.split("\r") if "S1_srasmc: t = " in p]
    assert ticks, r.stderr[-2000:]
    assert " of 10 s, " in ticks[0] and " steps/s, " in ticks[0] and " left" in ticks[0]


class Reader:
    """A process's stderr, read as it comes (the status line ends in \\r, not \\n)."""

    def __init__(self, p: subprocess.Popen[bytes]) -> None:
        self.text = ""
        self.thread = threading.Thread(target=self._read, args=(p,), daemon=True)
        self.thread.start()

    def _read(self, p: subprocess.Popen[bytes]) -> None:
        assert p.stderr is not None
        while chunk := p.stderr.read1(4096):  # type: ignore[attr-defined]
            self.text += chunk.decode(errors="replace")

    def wait_for(self, word: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while word not in self.text and time.monotonic() < deadline:
            time.sleep(0.05)
        assert word in self.text, self.text[-2000:]


def interrupt(cmd: list[str], cwd: Path, when: str, sig: int) -> tuple[int, str]:
    """Start `heli2dof CMD` in a process group of its own, wait until its output shows `when`,
    then signal the whole group, as a terminal's Ctrl-C does (the job's forked child too)."""
    env = {k: v for k, v in os.environ.items() if k != "HELI2DOF_FMU_DIR"}
    # A suite started in the background of a shell without job control inherits SIGINT ignored,
    # and Python keeps an ignored SIGINT ignored: the command gets Ctrl-C's default, as in a terminal.
    p = subprocess.Popen([sys.executable, "-m", "heli2dof", *cmd], cwd=cwd, env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        reader = Reader(p)
        reader.wait_for(when, 120)
        os.killpg(p.pid, sig)
        p.wait(timeout=60)
        reader.thread.join(timeout=10)
        return p.returncode, reader.text
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)


@pytest.mark.parametrize("sig, when", [(signal.SIGINT, "runs"), (signal.SIGTERM, "figure 2/"), (signal.SIGINT, "interface table")])
def test_scenarios_interrupted_keeps_nothing_half_written(tmp_path: Path, fmu_dir: Path, sig: int, when: str) -> None:
    out = tmp_path / "results"
    out.mkdir()
    (out / "mine.txt").write_text("a user's file\n")
    code, text = interrupt(["scenarios", "--fmu-dir", str(fmu_dir), "--out", str(out), "--scenarios", "S1,S2",
                            "--variants", "step", "--no-thresholds"], tmp_path, when, sig)
    assert code == 130, text[-3000:]
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text[-3000:]
    last = [ln for ln in text.replace("\r", "\n").splitlines() if ln.strip()][-1]
    assert last.startswith("heli2dof scenarios: interrupted after ") and "nothing was written" in last, last
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt"]


def test_scenarios_interrupted_into_a_new_folder_leaves_no_folder(tmp_path: Path, fmu_dir: Path) -> None:
    out = tmp_path / "new" / "results"
    code, text = interrupt(["scenarios", "--fmu-dir", str(fmu_dir), "--out", str(out), "--scenarios", "S1",
                            "--no-variants"], tmp_path, "runs", signal.SIGINT)
    assert code == 130 and "Traceback" not in text, text[-3000:]
    assert not (tmp_path / "new").exists()


def test_ssp_interrupted_writes_nothing(tmp_path: Path, results: Path) -> None:
    out = tmp_path / "out.csv"
    env = {k: v for k, v in os.environ.items() if k != "HELI2DOF_FMU_DIR"}
    p = subprocess.Popen([sys.executable, "-m", "heli2dof", "ssp", str(results / "HeliClosedLoop.ssp"), "--stop-time", "1000",
                          "--out", str(out)], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         start_new_session=True)
    try:
        reader = Reader(p)
        time.sleep(4)  # loading, then inside the run (1e6 steps: minutes)
        assert p.poll() is None, reader.text
        os.killpg(p.pid, signal.SIGTERM)
        p.wait(timeout=60)
        reader.thread.join(timeout=10)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)
    assert p.returncode == 130, reader.text[-3000:]
    assert "Traceback" not in reader.text and "interrupted; nothing was written" in reader.text
    assert list(tmp_path.iterdir()) == []


def test_the_native_runner_cli_refuses_broken_input_in_one_line_with_exit_2(tmp_path: Path, fmu_dir: Path) -> None:
    """`heli-cosim run` (also `cargo xtask cosim run`): a broken FMU, an --out that cannot be
    made, an unknown scenario or a missing scenario file is one line naming it, exit 2; a run
    writes its CSVs only when all have run."""
    exe = ROOT / "target" / "release" / "heli-cosim"
    assert exe.is_file(), "the native runner stage builds it"
    from heli2dof.spec.config import DEFAULT_SCENARIOS as scen

    def cosim(d: Path, *args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([str(exe), "--fmu-dir", str(d), "--scenario-file", str(scen), "run", *args],
                              capture_output=True, text=True, cwd=tmp_path, timeout=120)

    for how in BREAKS:
        sub = tmp_path / how
        sub.mkdir()
        d = broken_fmu_dir(sub, fmu_dir, PLANT, how)
        r = cosim(d, "--out", str(sub / "out"))
        line = assert_one_line(r, ["heli-cosim:", str(d / PLANT)])
        assert not (sub / "out").exists(), line
    assert_one_line(cosim(fmu_dir, "--out", "/proc/heli2dof-out"), ["--out /proc/heli2dof-out", "cannot be made"])
    assert_one_line(cosim(fmu_dir, "--out", str(tmp_path / "o"), "--scenarios", "S9"), ["unknown scenario S9"])
    assert not (tmp_path / "o").exists()
    r = subprocess.run([str(exe), "--scenario-file", str(tmp_path / "none.toml"), "run", "--out", "o"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert_one_line(r, [f"--scenario-file {tmp_path / 'none.toml'}"])
    r = cosim(fmu_dir, "--out", str(tmp_path / "ok"), "--scenarios", "S1", "--laws", "srasmc")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "ok").iterdir()) == ["S1_srasmc.csv"]


def test_an_interrupted_zipfile_constructor_leaves_no_traceback_after_the_line() -> None:
    """CI run 8: a Ctrl-C that lands inside `zipfile.ZipFile(...)` (fmpy reading an FMU during the
    interface table) left a half-made ZipFile whose `__del__` printed "Exception ignored ...
    Traceback ... AttributeError: '_writing'" after the command's one line. After an interrupt,
    that one message is dropped; any other unraisable exception still reaches the hook."""
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent('''
        import gc, sys, zipfile
        from heli2dof.cmdline.signals import terminate_as_interrupt

        class Cut(zipfile.ZipFile):
            def __init__(self, *a, **k):
                self.fp = open(__import__("os").devnull, "rb")
                raise KeyboardInterrupt  # a signal after the file is open, before _writing is set

        try:
            with terminate_as_interrupt():
                Cut("x.zip", "w")
        except KeyboardInterrupt:
            print("one line", file=sys.stderr)
        gc.collect()

        class Other:
            def __del__(self):
                raise ValueError("a real problem")

        Other()
        gc.collect()
    ''')
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "one line" in r.stderr and "_writing" not in r.stderr, r.stderr
    assert "a real problem" in r.stderr  # not silenced
    # Without the filter the same script shows the traceback: the test can fail.
    bare = script.replace("with terminate_as_interrupt():", "if True:")
    r = subprocess.run([sys.executable, "-c", bare], capture_output=True, text=True, timeout=60)
    assert "_writing" in r.stderr and "Traceback" in r.stderr, r.stderr
