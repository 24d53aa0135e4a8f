"""`python -m heli2dof.dist --out DIR` (also `cargo xtask dist`): the release archive a lab hands
around, for users who do not build: `heli2dof-fmus-<version>.zip` with both FMUs in both
standards, the two SSPs, the FMI Cross-Check set, the docs, `SHA256SUMS` and `MANIFEST.json`
(the version, each FMU's platforms, the glibc baseline its Linux binaries need, the commit).

The archive is deterministic: sorted entries, fixed timestamps, so the same FMUs give the same
bytes. It is written next to its final name and renamed into place, all or nothing."""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
import zipfile
from pathlib import Path

from ..spec.validate import UsageError, check_fmu, check_writable_dir

ROOT = Path(__file__).resolve().parents[3]
ZIP_TIME = (1980, 1, 1, 0, 0, 0)
FMUS = ("Heli2DofPlant", "Heli2DofController")
# The oldest glibc the Linux binaries may need (xtask's GLIBC_BASELINE builds for it).
GLIBC_BASELINE = (2, 17)
# The README, BENCHMARKS.md and every page and figure of docs/, as in the repository.
DOCS = ("README.md", "BENCHMARKS.md", *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").rglob("*") if p.is_file()))


def version() -> str:
    with open(ROOT / "Cargo.toml", "rb") as f:
        return str(tomllib.load(f)["workspace"]["package"]["version"])


def commit() -> str:
    r = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else "unknown"


def glibc_needed(so: bytes) -> tuple[int, ...]:
    """The newest GLIBC_x.y symbol version a Linux binary needs (`objdump -T`)."""
    with tempfile.NamedTemporaryFile(suffix=".so") as f:
        f.write(so)
        f.flush()
        out = subprocess.run(["objdump", "-T", f.name], capture_output=True, text=True, check=True).stdout
    found = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_([0-9.]+)", out)}
    return max(found) if found else ()


# The platforms every FMU of the archive carries, per standard: a lab hands it to Windows and
# ARM64 users (FMI 2.0 has no platform name for ARM64).
REQUIRED = {"fmi2": {"linux64", "win64"}, "fmi3": {"x86_64-linux", "x86_64-windows", "aarch64-linux"}}
WHY = {"win64": "the Windows build needs Debian's Rust 1.63 and mingw-w64",
       "x86_64-windows": "the Windows build needs Debian's Rust 1.63 and mingw-w64",
       "aarch64-linux": "the ARM64 build needs Debian's libstd-rust-dev:arm64",
       "linux64": "the Linux build failed", "x86_64-linux": "the Linux build failed"}


def fmu_entry(path: Path, standard: str) -> dict[str, object]:
    """An FMU's platforms, and for its Linux binaries the glibc they need."""
    with zipfile.ZipFile(path) as z:
        bins = sorted(n for n in z.namelist() if n.startswith("binaries/") and not n.endswith("/"))
        platforms = sorted({n.split("/")[1] for n in bins})
    missing = sorted(REQUIRED[standard] - set(platforms))
    if missing:
        why = "; ".join(sorted({WHY[m] for m in missing}))
        raise UsageError(f"{path}: no binaries/{', binaries/'.join(missing)} ({why}; `cargo xtask setup` installs "
                         "it); an archive for others carries every platform")
    with zipfile.ZipFile(path) as z:
        glibc = [glibc_needed(z.read(n)) for n in bins if n.endswith(".so")]
    worst = max(glibc) if glibc else ()
    if worst > GLIBC_BASELINE:
        raise UsageError(f"{path}: its Linux binary needs glibc {'.'.join(map(str, worst))}, newer than the "
                         f"baseline {'.'.join(map(str, GLIBC_BASELINE))} (build the FMUs with `cargo xtask fmus`)")
    return {"platforms": platforms, "glibc_needed": ".".join(map(str, worst)) if worst else None}


def gather(fmu_dir: Path, stage: Path) -> dict[str, Path]:
    """Every file of the archive, by its name in it: the FMUs as built, the SSPs and the
    cross-check set made from them (as the scenario job makes them), the docs."""
    from ..scenarios import crosscheck, ssp
    from ..spec.config import load
    from ..cmdline.output import Staging
    from ..spec.config import DEFAULT_SCENARIOS

    files: dict[str, Path] = {}
    for fid in FMUS:
        files[f"fmus/fmi2/{fid}.fmu"] = fmu_dir / f"{fid}.fmu"
        files[f"fmus/fmi3/{fid}.fmu"] = fmu_dir / "fmi3" / f"{fid}.fmu"
    sets = ssp.scenario_sets(load([DEFAULT_SCENARIOS]))
    ssp.build(fmu_dir, stage / "HeliClosedLoop.ssp", sets)
    ssp.build(fmu_dir, stage / "HeliClosedLoop_ecos.ssp", sets, ecos=True)
    files["ssp/HeliClosedLoop.ssp"] = stage / "HeliClosedLoop.ssp"
    files["ssp/HeliClosedLoop_ecos.ssp"] = stage / "HeliClosedLoop_ecos.ssp"
    with Staging(stage / "cc") as st:
        crosscheck.write(st, fmu_dir)
        names = list(st.files)
    for n in names:
        files[n] = stage / "cc" / n
    for d in DOCS:
        # As in the repository, so that the README's links to docs/ hold.
        files[d] = ROOT / d
    return files


def write_archive(files: dict[str, Path], manifest: dict[str, object], out: Path) -> Path:
    sums = {name: hashlib.sha256(p.read_bytes()).hexdigest() for name, p in sorted(files.items())}
    manifest = {**manifest, "files": len(sums)}
    top = f"heli2dof-fmus-{manifest['version']}"
    target = out / f"{top}.zip"
    tmp = out / f".{top}.zip.{os.getpid()}.tmp"
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            for name in sorted(files):
                z.writestr(zipfile.ZipInfo(f"{top}/{name}", ZIP_TIME), files[name].read_bytes(), zipfile.ZIP_DEFLATED)
            z.writestr(zipfile.ZipInfo(f"{top}/MANIFEST.json", ZIP_TIME), json.dumps(manifest, indent=1, sort_keys=True) + "\n",
                       zipfile.ZIP_DEFLATED)
            z.writestr(zipfile.ZipInfo(f"{top}/SHA256SUMS", ZIP_TIME), "".join(f"{h}  {n}\n" for n, h in sums.items()),
                       zipfile.ZIP_DEFLATED)
        tmp.replace(target)
    finally:
        tmp.unlink(missing_ok=True)
    return target


def main(argv: list[str] | None = None, prog: str = "heli2dof dist") -> int:
    from ..cmdline.args import OneLineParser
    from ..cmdline.signals import INTERRUPTED, terminate_as_interrupt

    p = OneLineParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("target/dist"), help="folder for the archive (default: target/dist)")
    p.add_argument("--fmu-dir", type=Path, default=Path(os.environ.get("HELI2DOF_FMU_DIR", "target/fmu")),
                   help="folder with the built FMUs (default: target/fmu)")
    args = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        with terminate_as_interrupt():
            fmus = [args.fmu_dir / f"{f}.fmu" for f in FMUS] + [args.fmu_dir / "fmi3" / f"{f}.fmu" for f in FMUS]
            for f in fmus:
                check_fmu("--fmu-dir", f)
            check_writable_dir("--out", args.out)
            manifest = {"name": "heli2dof-fmus", "version": version(), "commit": commit(),
                        "glibc_baseline": ".".join(map(str, GLIBC_BASELINE)),
                        "fmus": {str(f.relative_to(args.fmu_dir)): fmu_entry(f, "fmi3" if f.parent.name == "fmi3" else "fmi2")
                                 for f in fmus}}
            print(f"{prog}: the SSPs and the cross-check set from {args.fmu_dir}", file=sys.stderr, flush=True)
            stage = Path(tempfile.mkdtemp(prefix="heli2dof-dist-"))
            try:
                files = gather(args.fmu_dir, stage)
                args.out.mkdir(parents=True, exist_ok=True)
                target = write_archive(files, manifest, args.out)
            finally:
                shutil.rmtree(stage, ignore_errors=True)
    except UsageError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted; nothing was written to {args.out}", file=sys.stderr)
        return INTERRUPTED
    print(f"wrote {target} ({target.stat().st_size / 1e6:.1f} MB, {manifest['version']}, "
          f"platforms {', '.join(sorted({x for e in manifest['fmus'].values() for x in e['platforms']}))}, "  # type: ignore[attr-defined]
          f"glibc {manifest['glibc_baseline']} and newer)")
    return 0

