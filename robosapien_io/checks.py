"""What counts as a number in the project's parameter checks (configs, calibration files, the world's parameters),
decided once: a real number, numpy's scalars too, never a bool (True would run as 1). Standard library only.

Two rules, for the two ways a number is used:
- `finite_number`: compared against bounds. An int is finite however long (JSON reads 400 digits as one, which no
  float holds) and compares exactly, so the caller's bound refuses it before it becomes a float;
- `finite_float`: computed with in floats (a gait, a field's geometry). An int beyond a float's range is as infinite
  to it as JSON's 1e400.
"""

from __future__ import annotations

import math
import numbers
from typing import Any


def _real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def finite_number(value: Any) -> bool:
    """A real number (not a bool) that is finite; an int of any length is."""
    return _real(value) and (isinstance(value, numbers.Integral) or math.isfinite(value))


def finite_float(value: Any) -> bool:
    """A real number (not a bool) that a float holds finitely."""
    if not _real(value):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an int beyond a float's range
        return False
