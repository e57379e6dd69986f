"""Names of new rerun recordings (.rrd files), shared by `tasks` and `imitq`: an existing recording is never
overwritten. A new one takes the next free part name beside it (`imitq train --rerun`: a resumed run's next part) or
is refused (`python -m tasks.rerun_world --out`). Only paths are checked here; nothing is created."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

from robosapien_io.atomic import check_writable

SUFFIX = ".rrd"


def check_name(path: str | os.PathLike) -> Path:
    """`path` as a Path if it can name a recording file: it ends in .rrd and is not a folder; else ValueError."""
    p = Path(path)
    if p.suffix != SUFFIX:
        raise ValueError(f"{p}: a rerun recording's path must end in {SUFFIX}")
    if p.is_dir():
        raise ValueError(f"{p} is a directory, expected an {SUFFIX} file path")
    return p


def new_recording(path: str | os.PathLike, *, parts: bool = False) -> Path:
    """The file a new recording asked for at `path` is written to (`check_name`'s checks first).

    An existing file is kept: with `parts` the first free `<stem>.part<k>.rrd` beside it is returned, otherwise
    FileExistsError names it and what to do instead. A place no file can be written (a file above it, a folder that
    takes no entry) is a ValueError now, not rerun's error at its first write."""
    p = check_name(path)
    if p.exists() and not parts:
        raise FileExistsError(f"{p} already exists and is not overwritten; choose another name or delete it")
    out = _part(p, len(existing_parts(p)))
    check_writable(out, "recording", choose="choose another path")
    return out


def file_recording_id(path: str | os.PathLike, namespace: str) -> str:
    """The rerun recording id of a one-off recording named by its file: derived from the resolved path, so the same
    command at the same place writes the same recording, and same-named files in two folders are two recordings (the
    viewer merges files that share an id). `namespace` keeps the commands' ids apart ("imitq", "robosapien")."""
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"{namespace}-file:{Path(path).resolve()}"))


def existing_parts(path: str | os.PathLike) -> list[Path]:
    """The files a recording asked for at `path` already has, in order: `path` itself, then `<stem>.part1.rrd`, ...
    up to the first missing one (the name `new_recording(path, parts=True)` takes next)."""
    p = Path(path)
    found: list[Path] = []
    while _part(p, len(found)).exists():
        found.append(_part(p, len(found)))
    return found


def _part(path: Path, k: int) -> Path:
    return path if k == 0 else path.with_name(f"{path.stem}.part{k}{SUFFIX}")
