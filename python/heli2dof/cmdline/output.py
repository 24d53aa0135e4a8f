"""Writing results without leaving half-written files: everything goes to a staging folder
first and is moved into place only when the whole job succeeded."""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from types import TracebackType

import numpy as np


class Staging:
    """The staging folder lives inside the output folder, so that moving a file into place is a
    rename on one file system. A job that fails or is interrupted leaves the output folder as it
    found it: its staging folder goes, and so do the folders it had to make for it."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.dir = out_dir / f".staging-{os.getpid()}"
        self.files: list[str] = []
        self.made: list[Path] = []

    def __enter__(self) -> "Staging":
        missing = self.out_dir
        while not missing.exists() and missing.parent != missing:
            self.made.append(missing)
            missing = missing.parent
        self.out_dir.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(self.dir, ignore_errors=True)
        self.dir.mkdir()
        return self

    def path(self, name: str) -> Path:
        self.files.append(name)
        p = self.dir / name
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        try:
            if exc_type is None:
                for name in self.files:
                    dest = self.out_dir / name
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    if dest.is_dir():
                        shutil.rmtree(dest)
                    os.replace(self.dir / name, dest)
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)
            if exc_type is not None:
                for d in self.made:
                    try:
                        d.rmdir()  # only if still empty: nothing of anyone else's goes
                    except OSError:
                        break


def write_csv(path: Path, columns: dict[str, np.ndarray], names: list[str], quoted: bool = False, digits: int = 17) -> None:
    """CSV with `digits` significant digits (17: values read back bit-identically)."""
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    header = ",".join(f'"{n}"' if quoted else n for n in names)
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt=f"%.{digits}g")


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path) as f:
        header = [h.strip().strip('"') for h in f.readline().strip().split(",")]
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
