"""argparse ``type=`` helpers that check a value's range, so a bad option fails with
argparse's one-line error naming the option (exit 2) instead of running something
else: ``--workers 0``, ``--max-steps -1``, ``--seconds nan``, ``--target ''``."""

from __future__ import annotations

import argparse
import math


def int_at_least(low: int):
    """An integer >= ``low``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {value}")
        return value
    parse.__name__ = f"integer >= {low}"  # what argparse names in its own messages
    return parse


def float_at_least(low: float, *, inclusive: bool = True):
    """A finite number >= ``low`` (> ``low`` when not ``inclusive``)."""
    bound = f"{'>=' if inclusive else '>'} {low:g}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number {bound}, got {text!r}") from None
        if not math.isfinite(value) or value < low or (value == low and not inclusive):
            raise argparse.ArgumentTypeError(f"expected a finite number {bound}, got {text!r}")
        return value
    parse.__name__ = f"number {bound}"
    return parse


def non_empty(text: str) -> str:
    """A string with something besides spaces in it."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a non-empty value")
    return text
