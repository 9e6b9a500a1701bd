"""The command line's value types and input error, shared by every front end.

Lowest layer on purpose: the per-command modules (modelgen/commands), the FMU options
(modelgen/fmi/cli.py) and the studies check values with the same rules and the same
words. Each type raises argparse.ArgumentTypeError (argparse then names the option and
exits 2); `vector` and the range checks raise InputError, which the CLI maps to exit 2.
"""
from __future__ import annotations

import argparse
import math


class InputError(Exception):
    """A command-line value is wrong; str() names the option and the value."""


def finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def nonneg(text: str) -> float:
    v = finite(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def positive(text: str) -> float:
    v = finite(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def int_in(lo: int, hi: int):
    def f(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be between {lo} and {hi}, got {v}")
        return v
    f.__name__ = "integer"
    return f


ANGLE_MAX = 1e3    # rad: the largest angle any input takes (about 160 turns)


def angle(text: str) -> float:
    """A joint angle [rad]: finite and within +-ANGLE_MAX (1000 rad, about 160 turns)."""
    v = finite(text)
    if abs(v) > ANGLE_MAX:
        raise argparse.ArgumentTypeError(f"{text!r} rad is not a joint angle (|theta| <= 1000)")
    return v


def vector(values, n: int, option: str, what: str):
    """A vector option given with the right number of entries, else InputError."""
    if values is None:
        return None
    if len(values) != n:
        raise InputError(f"{option}: needs {n} {what}, got {len(values)} "
                         f"({' '.join(f'{v:g}' for v in values)})")
    return list(values)
