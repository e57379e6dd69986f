"""Counts in messages and reports: "1 episode", "2 episodes". Standard library only."""

from __future__ import annotations


def noun(n: int, singular: str, plural: str | None = None) -> str:
    """`singular` for one, else `plural` (default: `singular` + "s")."""
    return singular if n == 1 else plural or f"{singular}s"


def count(n: int, singular: str, plural: str | None = None) -> str:
    """`n` and the noun in its number: count(1, "episode") is "1 episode", count(0, "episode") "0 episodes"."""
    return f"{n} {noun(n, singular, plural)}"


def listed(items: list[str] | tuple[str, ...]) -> str:
    """Items in words: "ii", "ii and iv", "i, ii and iv"."""
    items = [str(x) for x in items]
    return items[0] if len(items) == 1 else f"{', '.join(items[:-1])} and {items[-1]}"
