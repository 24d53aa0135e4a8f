"""The one error of the FMI access: raised by the FMI 2.0 and FMI 3.0 instances alike, so that
the masters catch one type whichever standard they drive."""

from __future__ import annotations


class FmuError(RuntimeError):
    """An FMI call failed; the message says which FMU, which call, at what time, and what the
    FMU logged."""
