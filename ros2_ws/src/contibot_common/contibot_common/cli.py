"""What the command lines of contibot's tools share: one range-checked number type."""
from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def number(kind: type, lo: float, hi: float, what: str, open_lo: bool = False) -> Callable[[str], float]:
    """An argparse ``type``: ``kind(text)`` within [lo, hi] ((lo, hi] with ``open_lo``), finite;
    otherwise "must be WHAT, got TEXT"."""
    def convert(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
        if not math.isfinite(value) or value < lo or value > hi or (open_lo and value == lo):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
        return value
    return convert
