"""An FMU unpacked for loading through fmpy: only what a host needs (the model description, this
platform's binary folder, the resources), and gone as soon as the binary is loaded where the
platform allows it, so that a process killed without unwinding (a Dask worker at a cluster's
close, `kill -9`) leaves nothing in the temporary directory."""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Callable, TypeVar

import fmpy

T = TypeVar("T")


def _extract(path: Path, fmi_version: int) -> Path:
    """Unpack the FMU at `path` into a new temporary folder, without other platforms' binaries,
    the documentation or the sources."""
    here = f"binaries/{fmpy.platform_tuple if fmi_version == 3 else fmpy.platform}/"

    def wanted(name: str) -> bool:
        skipped = name.startswith(("binaries/", "documentation/", "sources/"))
        return not skipped or name.startswith(here)

    return Path(fmpy.extract(str(path), include=wanted))


def _release(folder: Path) -> None:
    """Remove `folder` once its binary is loaded, if nothing needs it any more: on POSIX a loaded
    library stays mapped after its file is gone (not so on Windows), and an FMU without resources
    reads nothing else from it."""
    if os.name == "posix" and not (folder / "resources").exists():
        shutil.rmtree(folder, ignore_errors=True)


def load_unpacked(path: Path, fmi_version: int, load: Callable[[Path], T]) -> tuple[Path, T]:
    """Unpack the FMU at `path`, `load` it from the folder (fmpy's FMU class, which loads the
    binary), and release the folder: (folder, what `load` returned). A load that fails removes
    the folder before the error goes on."""
    folder = _extract(path, fmi_version)
    try:
        loaded = load(folder)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    _release(folder)
    return folder, loaded
