"""What the hosts leave in the temporary directory: nothing, even when killed. A Dask worker is
killed at a cluster's close without unwinding, so an engine's folder of unpacked FMUs, removed
only on close, stayed behind after every study (about 2 MB a FMU). Both engines now delete each
unpacked binary as soon as it is loaded (POSIX keeps a loaded library mapped)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from heli2dof.fmi.fmi2 import Slave
from heli2dof.fmi.fmi3 import Slave3


def copy_fmu(src: Path, dst: Path, keep: bool = True, extra: dict[str, str] | None = None) -> Path:
    """A copy of the FMU `src` at `dst`: every entry (or, without `keep`, the model description
    alone) and the `extra` entries."""
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w") as b:
        for item in a.infolist():
            if keep or item.filename == "modelDescription.xml":
                b.writestr(item, a.read(item))
        for name, text in (extra or {}).items():
            b.writestr(name, text)
    return dst


@pytest.mark.parametrize("engine", ["native", "fmpy"])
def test_a_study_engine_killed_with_its_fmus_loaded_leaves_nothing_behind(
        fmu_dir: Path, tmp_path: Path, engine: str) -> None:
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    code = (
        "import sys\n"
        "from pathlib import Path\n"
        "from heli2dof.study.engines import open_engine\n"
        f"e = open_engine({engine!r}, Path({str(fmu_dir)!r}))\n"
        "run = {'law': 'srasmc', 'step': 1e-3, 'stop_time': 0.1, 'plant': {}, 'plant_scale': {}, 'controller': {}}\n"
        "print(e.run_chunk([run])[0][0], flush=True)\n"
        "sys.stdin.read()\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                         env={**os.environ, "TMPDIR": str(tmp)}, text=True)
    try:
        assert p.stdout is not None and p.stdout.readline().strip() == "ok"   # loaded, one run done
        maps = Path(f"/proc/{p.pid}/maps").read_text()
        for fmu in ("Heli2DofPlant.so", "Heli2DofController.so"):
            assert f"{fmu} (deleted)" in maps, f"{fmu} is not mapped from a deleted file"
        assert list(tmp.iterdir()) == []
    finally:
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=30)
    assert list(tmp.iterdir()) == []


@pytest.mark.parametrize("cls", [Slave, Slave3])
def test_the_fmpy_host_unpacks_only_this_platforms_binary_and_keeps_resources_while_open(
        fmu_dir: Path, tmp_path: Path, cls: type) -> None:
    src = fmu_dir / "Heli2DofPlant.fmu" if cls is Slave else fmu_dir / "fmi3" / "Heli2DofPlant.fmu"
    plain = cls(src, "plain")
    try:
        assert not Path(plain._unzipped).exists()      # loaded, and its folder already gone
        plain.instantiate()
    finally:
        plain.close()
    # With resources the folder stays for the instance's life, without the other platforms'
    # binaries, and goes at close.
    with_res = copy_fmu(src, tmp_path / "Heli2DofPlant.fmu", extra={"resources/table.txt": "1 2 3\n"})
    s = cls(with_res, "resources")
    try:
        folder = Path(s._unzipped)
        assert (folder / "resources" / "table.txt").read_text() == "1 2 3\n"
        assert [p.name for p in (folder / "binaries").iterdir()] == ["linux64" if cls is Slave else "x86_64-linux"]
        assert not (folder / "documentation").exists()
        s.instantiate()
    finally:
        s.close()
    assert not folder.exists()


@pytest.mark.parametrize("cls", [Slave, Slave3])
def test_an_fmu_that_fails_to_load_leaves_nothing_behind(fmu_dir: Path, tmp_path: Path, cls: type,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    import tempfile

    src = fmu_dir / "Heli2DofPlant.fmu" if cls is Slave else fmu_dir / "fmi3" / "Heli2DofPlant.fmu"
    broken = copy_fmu(src, tmp_path / "Heli2DofPlant.fmu", keep=False)   # no binaries
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    with pytest.raises(Exception, match="Cannot find shared library"):
        cls(broken, "broken")
    assert list(tmp.iterdir()) == []
