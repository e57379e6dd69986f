"""Declaring config options once: a dataclass field's default, help text and allowed values, and the checks and
flattening that the configs (`imitq.config`, `imitq.features.FeatureConfig`) and the command line (`imitq.flags`)
share. Standard library only."""

from __future__ import annotations

import math
import numbers
from dataclasses import MISSING, field, fields, is_dataclass
from typing import Any


def option(default: Any, help: str, *, choices: tuple | None = None, low: float | None = None,  # noqa: A002
           high: float | None = None, low_open: bool = False) -> Any:
    """A config field: default, help text and allowed values (choices, or a range [low, high], (low, high] with
    low_open). Numbers must be finite; a field whose default is a whole number takes whole numbers only."""
    whole = isinstance(default, int) and not isinstance(default, bool)
    return field(default=default, metadata={"help": help, "choices": choices, "low": low, "high": high,
                                            "low_open": low_open, "whole": whole})


def allowed(meta: dict, *, many: bool = False) -> str:
    """The allowed values of a field, in words (for error messages and help); `many`: of a tuple field, whose range
    is each item's."""
    if meta.get("choices"):
        return "one of " + ", ".join(map(str, meta["choices"]))
    lo, hi = meta.get("low"), meta.get("high")
    if many:
        bounds = (f" in [{lo:g}, {hi:g}]" if hi is not None else f" >= {lo:g}") if lo is not None else ""
        return f"one or more different whole numbers{bounds}"
    number = "a whole number" if meta.get("whole") else "a number"
    if lo is not None and hi is not None:
        return f"{number} in {'(' if meta.get('low_open') else '['}{lo:g}, {hi:g}]"
    if lo is not None:
        return f"{'a whole' if meta.get('whole') else 'a finite'} number {'>' if meta.get('low_open') else '>='} {lo:g}"
    return "a whole number" if meta.get("whole") else "a finite number"


def check_value(name: str, meta: dict, value: Any) -> None:
    """Raise ValueError("NAME must be ALLOWED, got VALUE") if `value` is not allowed for the field."""
    ok = True
    if meta.get("choices"):
        ok = value in meta["choices"]
    elif isinstance(value, bool):
        ok = True
    elif isinstance(value, numbers.Real):  # numpy's scalars too
        lo, hi = meta.get("low"), meta.get("high")
        ok = math.isfinite(value)
        if ok and lo is not None:
            ok = value > lo if meta.get("low_open") else value >= lo
        if ok and hi is not None:
            ok = value <= hi
    elif isinstance(value, tuple):
        lo, hi = meta.get("low"), meta.get("high")
        ok = bool(value) and len(set(value)) == len(value) and all(
            isinstance(v, int) and (lo is None or v >= lo) and (hi is None or v <= hi) for v in value)
    if not ok:
        raise ValueError(f"{name} must be {allowed(meta, many=isinstance(value, tuple))}, got {value!r}")


def _number(value: Any) -> bool:
    """A real number (numpy's scalars too), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _whole(value: Any) -> bool:
    """A whole number (numpy's integers too), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def validate(obj: Any, prefix: str = "") -> None:
    """Check every field of a config dataclass (and of nested ones) against its declaration; a field whose default
    is a whole number takes whole numbers only (1.5 or True would otherwise run as 1), one whose default is a number
    takes numbers only, and a numpy scalar is kept as the plain number (config.json holds only those)."""
    for f in fields(obj):
        value = getattr(obj, f.name)
        if is_dataclass(value):
            validate(value, prefix=f"{prefix}{f.name}.")
        elif "help" in f.metadata:
            name = prefix + f.name
            if _whole(f.default) and not _whole(value):
                raise ValueError(f"{name} must be a whole number, got {value!r} ({type(value).__name__})")
            if _number(f.default) and not _number(value):
                raise ValueError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
            check_value(name, f.metadata, value)
            if _number(value) and type(value) not in (int, float):
                object.__setattr__(obj, f.name, int(value) if _whole(value) else float(value))


def leaf_fields(cls: type, prefix: str = "") -> list[tuple[str, Any]]:
    """(dotted path, field) of every option of a config dataclass, nested ones flattened ("features.unique_subsets")."""
    out: list[tuple[str, Any]] = []
    for f in fields(cls):
        if f.default_factory is not MISSING and is_dataclass(f.default_factory):
            out.extend(leaf_fields(f.default_factory, prefix=f"{prefix}{f.name}."))
        else:
            out.append((prefix + f.name, f))
    return out
