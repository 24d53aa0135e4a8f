"""`python -m heli2dof.dist` (`cargo xtask dist`): the release archive for users who do not build.
Deterministic, self-checking (SHA256SUMS), its manifest true to the FMUs it holds, refusing FMUs
a lab could not hand to Windows users or to an older Linux, and writing nothing when refused."""

from __future__ import annotations

import hashlib
import io
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from heli2dof.dist.archive import main

FMUS = ("Heli2DofPlant", "Heli2DofController")


def build(out: Path, fmu_dir: Path) -> Path:
    assert main(["--out", str(out), "--fmu-dir", str(fmu_dir)]) == 0
    (archive,) = out.glob("heli2dof-fmus-*.zip")
    return archive


def test_the_archive_is_deterministic_complete_and_checks_itself(tmp_path: Path, fmu_dir: Path) -> None:
    a = build(tmp_path / "a", fmu_dir)
    b = build(tmp_path / "b", fmu_dir)
    assert a.read_bytes() == b.read_bytes(), "the same FMUs give the same archive"
    with zipfile.ZipFile(a) as z:
        top = a.stem
        names = {n[len(top) + 1:]: n for n in z.namelist()}
        sums = dict(reversed(line.split("  ", 1)) for line in z.read(f"{top}/SHA256SUMS").decode().splitlines())
        assert set(sums) == set(names) - {"SHA256SUMS", "MANIFEST.json"}
        for name, digest in sums.items():
            assert hashlib.sha256(z.read(names[name])).hexdigest() == digest, name
        manifest = json.loads(z.read(f"{top}/MANIFEST.json"))
        for fid in FMUS:
            assert z.read(names[f"fmus/fmi2/{fid}.fmu"]) == (fmu_dir / f"{fid}.fmu").read_bytes()
            assert z.read(names[f"fmus/fmi3/{fid}.fmu"]) == (fmu_dir / "fmi3" / f"{fid}.fmu").read_bytes()
            assert manifest["fmus"][f"{fid}.fmu"]["platforms"] == ["linux64", "win64"]
            assert manifest["fmus"][f"fmi3/{fid}.fmu"]["platforms"] == ["aarch64-linux", "x86_64-linux", "x86_64-windows"]
        assert manifest["glibc_baseline"] == "2.17" and manifest["files"] == len(sums)
        assert all(tuple(map(int, e["glibc_needed"].split("."))) <= (2, 17) for e in manifest["fmus"].values())
        for n in ("ssp/HeliClosedLoop.ssp", "ssp/HeliClosedLoop_ecos.ssp", "README.md", "docs/rig.md",
                  "crosscheck/fmus/2.0/cs/win64/heli2dof-fmus/0.1.0/Heli2DofPlant/Heli2DofPlant_ref.csv"):
            assert n in names, n
        assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in z.infolist())
    assert [p.name for p in (tmp_path / "a").iterdir()] == [a.name]  # nothing half-written beside it


@pytest.mark.parametrize(("sub", "dropped", "why"), [("", "win64", "Windows build"), ("fmi3", "aarch64-linux", "ARM64 build")])
def test_fmus_without_a_platform_are_refused_in_one_line(tmp_path: Path, fmu_dir: Path, sub: str, dropped: str,
                                                          why: str) -> None:
    d = tmp_path / "fmus"
    (d / "fmi3").mkdir(parents=True)
    for fid in FMUS:
        for s in ("", "fmi3"):
            src_path, dst_path = fmu_dir / s / f"{fid}.fmu", d / s / f"{fid}.fmu"
            if s != sub:
                shutil.copy(src_path, dst_path)
                continue
            buf = io.BytesIO()
            with zipfile.ZipFile(src_path) as src, zipfile.ZipFile(buf, "w") as dst:
                for n in src.namelist():
                    if not n.startswith(f"binaries/{dropped}/"):
                        dst.writestr(n, src.read(n))
            dst_path.write_bytes(buf.getvalue())
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "heli2dof.dist", "--out", str(out), "--fmu-dir", str(d)],
                       capture_output=True, text=True, timeout=120)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and f"no binaries/{dropped} (the {why}" in lines[0], r.stderr
    assert not out.exists()


def test_a_bad_out_is_refused_in_one_line(fmu_dir: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "heli2dof.dist", "--out", "/proc/heli2dof-dist", "--fmu-dir", str(fmu_dir)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--out /proc/heli2dof-dist: cannot be made or written" in r.stderr and "Traceback" not in r.stderr
