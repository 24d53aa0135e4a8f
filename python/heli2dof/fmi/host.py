"""Our C host (`fmuhost.c`), compiled for Linux with gcc, for Windows with mingw-w64 (run under
wine) and for ARM64 Linux with Debian's aarch64 cross gcc (run under qemu-user), driving the
binaries inside the packaged FMUs with one script of FMI calls.

The transcripts of one script are compared line by line: statuses, log messages and values
(reals as the bits of the double, so no C library's number formatting takes part). This is how
the Windows DLLs and the ARM64 binaries are tested here, and how the win64 cross-check set is
recorded. It is wine, not a real Windows: the DLLs run in wine's implementation of the Windows
API and msvcrt; and qemu-user, not an ARM64 machine: the binaries' instructions are emulated (the
floating point to IEEE 754, as the hardware does it), the system calls are the host kernel's.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import struct
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import fmpy
from fmpy import read_model_description

SOURCE = Path(__file__).with_name("fmuhost.c")
WINE = Path("/usr/lib/wine/wine64")
WINESERVER = Path("/usr/lib/wine/wineserver")
MINGW = "x86_64-w64-mingw32-gcc"
AARCH64_GCC = "aarch64-linux-gnu-gcc"
QEMU_AARCH64 = "qemu-aarch64"
# The arm64 C library qemu-user loads the ARM64 host and the FMU's binary against
# (Debian's libc6-arm64-cross, which gcc-aarch64-linux-gnu brings).
AARCH64_SYSROOT = Path("/usr/aarch64-linux-gnu")
# Where the binary of each platform sits in an FMU: FMI 2.0 and FMI 3.0 names (FMI 2.0 has
# none for ARM64), suffix.
PLATFORMS: dict[str, tuple[str | None, str, str]] = {
    "linux": ("linux64", "x86_64-linux", ".so"),
    "windows": ("win64", "x86_64-windows", ".dll"),
    "arm64": (None, "aarch64-linux", ".so"),
}


class HostError(RuntimeError):
    """The host could not be built or run (a missing compiler or wine, a crashed host)."""


def work_dir() -> Path:
    """Where the hosts are built and wine keeps its prefix between runs
    (`$HELI2DOF_HOST_DIR`, default a folder in the system's temporary directory). Its wineserver
    exits by itself a few seconds after the last wine process."""
    return Path(os.environ.get("HELI2DOF_HOST_DIR", Path(tempfile.gettempdir()) / "heli2dof-host"))


def real(x: float) -> str:
    """A real as the script writes it: the bits of the double."""
    return "x" + struct.pack(">d", float(x)).hex()


def unreal(word: str) -> float:
    return float(struct.unpack(">d", bytes.fromhex(word[1:]))[0])


def windows_path(p: Path) -> str:
    """A path as a Windows program under wine sees it (wine maps / to drive Z:)."""
    return "Z:" + str(p.resolve()).replace("/", "\\")


def build(out_dir: Path) -> dict[str, Path]:
    """Compile the host for every platform into `out_dir` (skipped when the source is the same),
    against the standard's own headers as fmpy ships them."""
    include = Path(fmpy.__file__).parent / "c-code"
    tag = hashlib.sha256(SOURCE.read_bytes()).hexdigest()[:16]
    out_dir.mkdir(parents=True, exist_ok=True)
    exes = {"linux": out_dir / f"fmuhost-{tag}", "windows": out_dir / f"fmuhost-{tag}.exe",
            "arm64": out_dir / f"fmuhost-{tag}-aarch64"}
    compilers = {
        "linux": ["gcc", "-D_POSIX_C_SOURCE=200809L", "-ldl", "-lm"],
        "windows": [MINGW, "-static"],
        "arm64": [AARCH64_GCC, "-D_POSIX_C_SOURCE=200809L", "-ldl", "-lm"],
    }
    for platform, exe in exes.items():
        if exe.exists():
            continue
        cc, *extra = compilers[platform]
        if shutil.which(cc) is None:
            raise HostError(f"{cc} is not installed (cargo xtask setup installs it)")
        tmp = exe.with_name(f"{exe.name}.{os.getpid()}.tmp")  # two processes building at once
        cmd = [cc, "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{include}", str(SOURCE), "-o", str(tmp)]
        # Libraries after the source, for the linker's order.
        cmd += [a for a in extra if not a.startswith("-l")] + [a for a in extra if a.startswith("-l")]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise HostError(f"{cc} failed on {SOURCE.name}: {r.stderr.strip()}")
        tmp.replace(exe)
    return exes


@dataclass
class Fmu:
    """One packaged FMU, unpacked: its model description and where each platform's binary is."""

    path: Path
    md: Any = None
    folder: Path = Path()
    version: int = 2
    vars: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.md = read_model_description(str(self.path), validate=False)
        self.version = 3 if self.md.fmiVersion.startswith("3") else 2
        self.folder = Path(fmpy.extract(str(self.path)))
        self.vars = {v.name: v for v in self.md.modelVariables}

    @property
    def model_id(self) -> str:
        part = self.md.coSimulation or self.md.modelExchange
        return str(part.modelIdentifier)

    @property
    def token(self) -> str:
        return str(self.md.guid if self.version == 2 else self.md.instantiationToken)

    def binary(self, platform: str) -> Path:
        fmi2_dir, fmi3_dir, suffix = PLATFORMS[platform]
        folder = fmi2_dir if self.version == 2 else fmi3_dir
        if folder is None:
            raise HostError(f"FMI {self.version}.0 has no binaries folder for {platform}")
        return self.folder / "binaries" / folder / f"{self.model_id}{suffix}"

    def platforms(self) -> list[str]:
        return [p for p, dirs in PLATFORMS.items() if dirs[self.version - 2] is not None and self.binary(p).is_file()]

    def vr(self, name: str) -> int:
        return int(self.vars[name].valueReference)

    def kind(self, name: str) -> str:
        """The host's type letter: r (Real/Float64), i (Integer/Int32), b (Boolean), e
        (Enumeration)."""
        t = self.vars[name].type
        return {"Real": "r", "Float64": "r", "Integer": "i", "Int32": "i", "Boolean": "b", "Enumeration": "e"}[t]

    def encode(self, name: str, value: Any) -> str:
        v = self.vars[name]
        if v.type == "Enumeration" and isinstance(value, str):
            items = {it.name: it.value for it in v.declaredType.items}
            return str(int(items[value]))
        if v.type in ("Real", "Float64"):
            return real(value)
        return str(int(value))

    def set_lines(self, slot: int, values: dict[str, Any]) -> list[str]:
        """`set` commands for `values`, one per type."""
        by_kind: dict[str, list[str]] = {}
        for name, value in values.items():
            by_kind.setdefault(self.kind(name), []).append(f"{self.vr(name)}={self.encode(name, value)}")
        return [f"set {slot} {k} {' '.join(words)}" for k, words in by_kind.items()]

    def close(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


@dataclass
class Host:
    """Runs scripts through the host of one platform; `windows` under wine, in a prefix of its
    own (created on first use, about 10 s), whose wineserver `close` stops; `arm64` under
    qemu-user."""

    exes: dict[str, Path]
    prefix: Path

    def path(self, platform: str, p: Path) -> str:
        return windows_path(p) if platform == "windows" else str(p)

    def env(self) -> dict[str, str]:
        return {**os.environ, "WINEPREFIX": str(self.prefix), "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml="}

    def resolve(self, platform: str, script: str) -> str:
        """The script with its BIN:<path> and FILE:<path> words in the platform's form."""
        lines = []
        for line in script.splitlines():
            words = [self.path(platform, Path(w.split(":", 1)[1])) if w.startswith(("BIN:", "FILE:")) else w
                     for w in line.split()]
            lines.append(" ".join(words))
        return "\n".join(lines) + "\n"

    def run(self, platform: str, script: str, timeout: float = 600) -> list[str]:
        """The transcript of `script` (BIN:<path> words are the binaries, FILE:<path> words
        files, both written in the platform's form)."""
        with tempfile.TemporaryDirectory() as d:
            f = Path(d) / "script.txt"
            f.write_text(self.resolve(platform, script))
            if platform == "windows":
                if not WINE.exists():
                    raise HostError(f"{WINE} is missing (Debian package wine64; cargo xtask setup installs it)")
                self.prefix.mkdir(parents=True, exist_ok=True)
                cmd = [str(WINE), str(self.exes["windows"]), windows_path(f)]
            elif platform == "arm64":
                if shutil.which(QEMU_AARCH64) is None:
                    raise HostError(f"{QEMU_AARCH64} is missing (Debian package qemu-user; cargo xtask setup installs it)")
                cmd = [QEMU_AARCH64, "-L", str(AARCH64_SYSROOT), str(self.exes["arm64"]), str(f)]
            else:
                cmd = [str(self.exes["linux"]), str(f)]
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=self.env())
        if r.returncode != 0:
            raise HostError(f"the {platform} host exited with {r.returncode}: {r.stdout[-500:]} {r.stderr[-500:]}")
        return [ln.rstrip("\r") for ln in r.stdout.splitlines()]

    def close(self) -> None:
        if WINESERVER.exists() and self.prefix.exists():
            subprocess.run([str(WINESERVER), "-k"], env=self.env(), capture_output=True, timeout=60)


def open_host(work: Path) -> Iterator[Host]:
    """A host built into `work` with a wine prefix of its own there, whose wineserver is
    stopped at the end (a generator, for pytest fixtures and `contextlib.contextmanager`)."""
    h = Host(build(work), work / "wineprefix")
    try:
        yield h
    finally:
        h.close()


def rows(lines: list[str]) -> list[list[float]]:
    """The `row` lines of a `loop`, as numbers."""
    return [[unreal(w) for w in ln.split()[1:]] for ln in lines if ln.startswith("row ")]


def closed_loop_script(plant: Fmu, ctrl: Fmu, platform: str, stop: float, h: float, every: int,
                       plant_values: dict[str, Any], ctrl_values: dict[str, Any]) -> str:
    """The closed loop of `cosim.py` in the host: the plant's sensors to the controller, its
    voltages back, the controller stepped first; theta, psi, dtheta, dpsi, Vp, Vy recorded."""
    n = int(round(stop / h))
    lines = [
        f"load 0 {plant.version} BIN:{plant.binary(platform)}",
        f"load 1 {ctrl.version} BIN:{ctrl.binary(platform)}",
        f"inst 0 cs plant {plant.token}",
        f"inst 1 cs controller {ctrl.token}",
        f"init 0 0 {real(stop)}",
        f"init 1 0 {real(stop)}",
        *plant.set_lines(0, plant_values),
        *ctrl.set_lines(1, ctrl_values),
        "exitinit 0",
        "exitinit 1",
    ]
    for name in ("theta", "psi", "dtheta", "dpsi"):
        lines.append(f"wire 0 {plant.vr(name + '_meas')} 1 {ctrl.vr(name)}")
    for name in ("Vp", "Vy"):
        lines.append(f"wire 1 {ctrl.vr(name)} 0 {plant.vr(name)}")
    for name in ("theta", "psi", "dtheta", "dpsi"):
        lines.append(f"record 0 {plant.vr(name)}")
    for name in ("Vp", "Vy"):
        lines.append(f"record 1 {ctrl.vr(name)}")
    lines.append(f"loop {n} {real(h)} {every} 0 1 0")
    return "\n".join(lines)
