"""A lab's record of one experiment, read and checked: a CSV with a header row naming at least
`time`, `Vp`, `Vy`, `theta`, `psi` (SI units: s, V, rad), in any order, other columns ignored.
Any sample rate, but one rate: an interval longer than GAP_FACTOR times the record's median is a
gap, refused by name (a window across it would replay voltages nobody recorded)."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..spec.validate import UsageError

REQUIRED = ("time", "Vp", "Vy", "theta", "psi")
GAP_FACTOR = 1.5
# Fewer samples than this and no window of the record can determine anything.
MIN_SAMPLES = 20


@dataclass(frozen=True)
class Record:
    """One experiment's samples; the voltages are those applied from each sample to the next."""

    name: str
    path: Path
    time: np.ndarray
    vp: np.ndarray
    vy: np.ndarray
    theta: np.ndarray
    psi: np.ndarray

    @property
    def dt(self) -> float:
        return float(np.median(np.diff(self.time)))

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0])


def read(name: str, path: Path, vp_max: float, vy_max: float) -> Record:
    """The record in `path`, or one line naming the experiment, the file and what is wrong."""
    where = f"experiment {name!r} ({path})"
    try:
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(f"{where}: cannot read ({e})") from None
    if not rows:
        raise UsageError(f"{where}: empty file; expected a header row with {', '.join(REQUIRED)}")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise UsageError(f"{where}: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)}; "
                         f"the header has {', '.join(header) or 'nothing'}; required: {', '.join(REQUIRED)}")
    cols = {c: header.index(c) for c in REQUIRED}
    data = np.empty((len(rows) - 1, len(REQUIRED)))
    for i, row in enumerate(rows[1:]):
        for j, c in enumerate(REQUIRED):
            try:
                data[i, j] = float(row[cols[c]])
            except (IndexError, ValueError):
                cell = row[cols[c]] if cols[c] < len(row) else ""
                raise UsageError(f"{where}: line {i + 2}, column {c} = {cell!r}: expected a number") from None
    t, vp, vy, theta, psi = (data[:, j] for j in range(len(REQUIRED)))
    for c, x in zip(REQUIRED, (t, vp, vy, theta, psi)):
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise UsageError(f"{where}: line {bad[0] + 2}, column {c} = {float(x[bad[0]])}: not a finite number "
                             f"({bad.size} such value{'s' if bad.size > 1 else ''} in the column)")
    if len(t) < MIN_SAMPLES:
        raise UsageError(f"{where}: {len(t)} samples; at least {MIN_SAMPLES} are needed")
    d = np.diff(t)
    back = np.flatnonzero(d <= 0)
    if back.size:
        k = back[0]
        raise UsageError(f"{where}: line {k + 3}: time {float(t[k + 1])!r} s does not come after {float(t[k])!r} s; "
                         "the times must increase")
    med = float(np.median(d))
    gaps = np.flatnonzero(d > GAP_FACTOR * med)
    if gaps.size:
        k = gaps[0]
        raise UsageError(f"{where}: a gap of {d[k]:.6g} s after t = {float(t[k])!r} s (line {k + 2}), against a sample "
                         f"interval of {med:.6g} s ({gaps.size} gap{'s' if gaps.size > 1 else ''}); "
                         f"split the record into experiments at its gaps")
    for c, x, lim in (("Vp", vp, vp_max), ("Vy", vy, vy_max)):
        over = np.flatnonzero(np.abs(x) > lim * (1 + 1e-9))
        if over.size:
            k = over[0]
            raise UsageError(f"{where}: line {k + 2}, {c} = {float(x[k])!r} V is beyond the amplifier's {lim:g} V "
                             f"({'Vp_max' if c == 'Vp' else 'Vy_max'}); a rig cannot have applied it")
    return Record(name, path, t, vp, vy, theta, psi)


def write(path: Path, time: np.ndarray, vp: np.ndarray, vy: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> None:
    """A record in the format `read` takes, every value round-tripping (shortest repr)."""
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(REQUIRED)
        for row in zip(time, vp, vy, theta, psi):
            w.writerow([repr(float(x)) if math.isfinite(x) else "nan" for x in row])



def encoder(angle: np.ndarray, counts: int, phase: float) -> np.ndarray:
    """What an incremental encoder of `counts` per revolution reads (the plant FMU's rule: the
    last count passed, on a grid of phase `phase`)."""
    q = 2 * np.pi / counts
    return phase + q * np.floor((angle - phase) / q)
