"""What every command shares: argparse value types and the refusal (exit 2)."""

from __future__ import annotations

import argparse
import math
import sys


def refused(command: str, exc: Exception | str) -> int:
    """Say why a command cannot run (no traceback) and return its exit status, 2."""
    print(f"ase-sheet {command}: error: {exc}", file=sys.stderr)
    return 2


def checked(kind, test, what):
    """An argparse ``type``: ``kind(text)``, refused (exit 2, option named) unless
    ``test(value)``."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not test(value):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
        return value

    parse.__name__ = kind.__name__
    return parse


positive = checked(float, lambda v: math.isfinite(v) and v > 0, "a positive number")
nonnegative = checked(int, lambda v: v >= 0, "an integer >= 0")
count = checked(int, lambda v: v >= 1, "an integer >= 1")
margin = checked(float, lambda v: math.isfinite(v) and v >= 0, "a length >= 0 (a)")
finite = checked(float, math.isfinite, "a finite number")
