"""Command-line flags generated from the config dataclasses: one flag per option, help and checks from its field.

A field `features.resolution_2d` becomes `--resolution-2d` (nested configs are flattened; their names are unique), a
bool field `--NAME/--no-NAME`. Every flag defaults to None, meaning "the preset's value", so only the flags given on
the command line override it. Standard library only, so building the parser imports no numba.
"""

from __future__ import annotations

import argparse
from typing import Any

from imitq.declare import check_value, leaf_fields
from robosapien_io.args import Parser  # noqa: F401 (re-exported: the parser of every imitq command)

DEST_PREFIX = "cfg__"


def flag_name(path: str) -> str:
    return "--" + path.rsplit(".", 1)[-1].replace("_", "-")


def _dest(path: str) -> str:
    return DEST_PREFIX + path.replace(".", "__")


_KINDS = {tuple: "whole numbers separated by commas (2,3)", int: "a whole number", float: "a number"}  # text never fails


def _parser_of(path: str, meta: dict, kind: type, label: str | None = None):
    def parse(text: str) -> Any:
        try:
            if kind is tuple:
                value: Any = tuple(int(x) for x in text.split(","))
            elif kind is int:
                value = int(text)
            elif kind is float:
                value = float(text)
            else:
                value = text
        except ValueError:
            raise argparse.ArgumentTypeError(f"{label or flag_name(path)} expects {_KINDS[kind]}, got {text!r}") from None
        try:
            check_value(path, meta, value)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return value
    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


def parse_option(cls: type, path: str, text: str) -> Any:
    """`text` as option `path` of `cls` takes it on the command line (its declared type, checked); a path that `cls`
    does not declare comes back as it is, for the config itself to reject with its own message."""
    found = dict(leaf_fields(cls)).get(path)
    if found is None:
        return text
    if isinstance(found.default, bool):
        if text.lower() not in ("true", "false"):
            raise ValueError(f"{path} expects true or false, got {text!r}")
        return text.lower() == "true"
    try:
        return _parser_of(path, found.metadata, type(found.default), label=path)(text)
    except argparse.ArgumentTypeError as exc:
        raise ValueError(str(exc)) from None


def option_type(cls: type, path: str):
    """An argparse `type=` for option `path` of `cls` in a script's own flag (`--gammas 0.98 0.99`): the value as
    parse_option takes it, a bad one argparse's one-line error naming that flag."""

    def parse(text: str) -> Any:
        try:
            return parse_option(cls, path, text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = path  # argparse names the type in some messages
    return parse


def add_config_flags(parser: argparse.ArgumentParser, cls: type, *, exclude: tuple[str, ...] = (),
                     required: tuple[str, ...] = (), title: str = "learner options") -> argparse._ArgumentGroup:
    """One flag per option of `cls` (except the dotted paths in `exclude`), in their own argument group. The paths in
    `required` are options the command insists on (it says so itself, in one line): their help names no default."""
    group = parser.add_argument_group(title, f"{cls.__name__} fields; unset flags keep the preset's value")
    for path, f in leaf_fields(cls):
        if path in exclude:
            continue
        meta, default = f.metadata, f.default
        shown = "required" if path in required else \
            f"default {default if not isinstance(default, tuple) else ','.join(map(str, default))}"
        text = f"{meta['help']} ({shown})"
        if isinstance(default, bool):
            group.add_argument(flag_name(path), dest=_dest(path), action=argparse.BooleanOptionalAction, default=None,
                               help=text)
        else:
            kind = type(default)
            group.add_argument(flag_name(path), dest=_dest(path), type=_parser_of(path, meta, kind), default=None,
                               choices=meta.get("choices"), help=text,
                               metavar=None if meta.get("choices") else path.rsplit(".", 1)[-1].upper())
    return group


def config_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """{dotted path: value} of the config flags given on the command line."""
    out = {}
    for dest, value in vars(args).items():
        if dest.startswith(DEST_PREFIX) and value is not None:
            out[dest[len(DEST_PREFIX):].replace("__", ".")] = value
    return out
