"""Argument types shared by the project's command lines (argparse `type=`): a bad value is argparse's one-line usage
error naming the option, with the same wording in every command."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def int_at_least(low: int) -> Callable[[str], int]:
    """A whole number >= `low`: `type=int_at_least(1)` for counts, `int_at_least(0)` for trial numbers."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {low}, got {text!r}")
        return value

    parse.__name__ = f"whole number >= {low}"  # argparse names the type in some messages
    return parse


def positive_number(text: str) -> float:
    """A finite number > 0 (seconds, a speed-up)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not 0 < value < math.inf:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value
