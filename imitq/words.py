"""Counts in messages and reports: "1 episode", "2 episodes". Standard library only."""

from __future__ import annotations


def noun(n: int, singular: str, plural: str | None = None) -> str:
    """`singular` for one, else `plural` (default: `singular` + "s")."""
    return singular if n == 1 else plural or f"{singular}s"


def count(n: int, singular: str, plural: str | None = None) -> str:
    """`n` and the noun in its number: count(1, "episode") is "1 episode", count(0, "episode") "0 episodes"."""
    return f"{n} {noun(n, singular, plural)}"
