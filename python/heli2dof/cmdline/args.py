"""Argument parsing for every command: argparse whose usage errors are one line naming the
argument, and the values that look like options glued to theirs."""

from __future__ import annotations

import argparse
from typing import NoReturn
# Options taking a value that may look like a negative number ("--step -1e-3"): argparse would
# take "-1e-3" for an option and hide the real problem, so such values are glued to their option.
VALUE_OPTIONS = ("--step", "--stop-time", "--set")


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line naming the argument (and exit 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} (see --help)\n")


def glue_values(argv: list[str]) -> list[str]:
    out: list[str] = []
    i = 0
    while i < len(argv):
        if argv[i] in VALUE_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
