"""The parser and argument types shared by the project's command lines (argparse `type=`): a bad value is one line
naming the option, with the same wording in every command; and `run_script`, how a `python -m` script ends on
Ctrl-C."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from typing import Any, NoReturn, TypeVar

T = TypeVar("T")

INTERRUPTED = 130  # the shell's status for a command ended by SIGINT (128 + 2), as `imitq` returns it


def run_script(main: Callable[[], int | None]) -> int:
    """`main()`'s exit status, and on Ctrl-C one line (`python -m tasks.x: interrupted`) and 130 instead of a
    traceback: what the script writes is atomic, so an interrupted one has left its earlier files as they were."""
    try:
        return int(main() or 0)
    except KeyboardInterrupt:
        spec = getattr(main, "__globals__", {}).get("__spec__")  # the module `main` is defined in, run with -m
        prog = f"python -m {spec.name}" if spec is not None else sys.argv[0]
        print(f"{prog}: interrupted", file=sys.stderr)
        return INTERRUPTED


class Parser(argparse.ArgumentParser):
    """The parser of every command and script of the project: a flag counts only spelt out in full. argparse's default takes
    a prefix for the flag it begins, so `train --teacher keyboard` (a flag of `teach`) ran as `--teacher-data
    keyboard` and `--trial 1` as `--trials 1`, silently. `add_subparsers` makes its parsers of the parent's class, so
    every subcommand refuses prefixes too."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **{"allow_abbrev": False, **kwargs})

    def parse_args(self, args: Any = None, namespace: Any = None) -> argparse.Namespace:  # type: ignore[override]
        argv = list(sys.argv[1:] if args is None else args)
        ns, extra = self.parse_known_args(argv, namespace)
        if extra:  # said by the parser whose part of the line holds it: a subcommand's --help lists its own flags
            self._parser_for_word(argv, argv.index(extra[0]), ns).error(f"unrecognized arguments: {' '.join(extra)}")
        return ns

    def _parser_for_word(self, argv: list[str], at: int, ns: argparse.Namespace) -> argparse.ArgumentParser:
        """The parser of the subcommand that word `at` of `argv` comes after (innermost), or this one."""
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                name = getattr(ns, action.dest, None)
                chosen = action.choices.get(name or "")
                if chosen is not None and name in argv[:at]:
                    return chosen._parser_for_word(argv, at, ns) if isinstance(chosen, Parser) else chosen
        return self

    def error(self, message: str) -> NoReturn:
        # One line: argparse's default puts the whole usage first, 16 lines for `imitq reproduce`, above the one that
        # says what is wrong; --help is named for the rest.
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def int_at_least(low: int) -> Callable[[str], int]:
    """A whole number >= `low`: `type=int_at_least(1)` for counts, `int_at_least(0)` for trial numbers."""
    return int_in(low, None)


def int_in(low: int, high: int | None) -> Callable[[str], int]:
    """A whole number in [low, high] (`high` None: no upper bound): `type=int_in(0, 9)`."""
    expected = f"whole number >= {low}" if high is None else f"whole number in [{low}, {high}]"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {expected}, got {text!r}") from None
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected a {expected}, got {text!r}")
        return value

    parse.__name__ = expected  # argparse names the type in some messages
    return parse


# A seed that reaches a dm_control task's numpy RandomState (`tasks.load(seed=...)`, gymnasium's `reset(seed=...)`),
# which takes 32 bits: outside them numpy's own error names no option. `SEED_MAX` is that bound, for the checks that
# take a seed in Python rather than from a command line (`tasks.soccer.check_seed`).
SEED_MAX = 2**32 - 1
ENV_SEED = int_in(0, SEED_MAX)


def positive_number(text: str) -> float:
    """A finite number > 0 (seconds, a speed-up)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not 0 < value < math.inf:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def comma_separated(item: Callable[[str], T]) -> Callable[[str], list[T]]:
    """One or more `item`s separated by commas: `type=comma_separated(SEED)` for `--seeds 10,11,12`."""

    def parse(text: str) -> list[T]:
        try:
            return [item(part.strip()) for part in text.split(",")]
        except (argparse.ArgumentTypeError, ValueError) as exc:
            raise argparse.ArgumentTypeError(f"{exc} (in the comma-separated list {text!r})") from None

    parse.__name__ = f"comma-separated {getattr(item, '__name__', 'value')}s"  # argparse names the type in some messages
    return parse


def number_in(low: float, high: float, *, low_open: bool = False, high_open: bool = False) -> Callable[[str], float]:
    """A number in [low, high], an end left out with `low_open` / `high_open`: `type=number_in(0.0, 3.6,
    low_open=True)` for (0, 3.6]."""
    span = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number in {span}, got {text!r}") from None
        if not ((low < value) if low_open else (low <= value)) or not ((value < high) if high_open else (value <= high)):
            # nan fails both
            raise argparse.ArgumentTypeError(f"expected a number in {span}, got {text!r}")
        return value

    parse.__name__ = f"number in {span}"  # argparse names the type in some messages
    return parse
