"""Atomic file writes: write a temporary file in the target's folder, fsync it, rename it over the target, fsync the folder.

A crash leaves either the old file or the new one, never half of one (which is what lets long runs resume), and after
the call returns the new file survives a power cut. The file gets the permissions any new file would get, 0o666 less
the umask (like `open(path, "w")`): the temporary file is created with mode 0o666 and the kernel applies the umask.
Temporary names are unique (`.<name>.<random>.tmp`, created with O_EXCL), so concurrent writers of one target never
share a temporary file; the last rename wins.

    write_text(path, text); write_bytes(path, data); write_json(path, obj); write_csv(path, fields, rows)
    write_npz(path, arrays)
    with replacing(path) as tmp:        # for libraries that write to a file name themselves (matplotlib, OpenCV)
        fig.savefig(tmp)
    with replacing_dir(path) as tmp:    # for libraries that write a whole folder (Minari)
        write_dataset_into(tmp)
    make_folder(path, "run folder")     # mkdir -p, or one line saying why not (OutputPathError)
    check_writable(path, "dataset")     # before a long recording that will write `path` at its end
    check_writable_file(path)           # the same for a file, and no folder in its place
    remove_leftovers(folder)            # the temporary files killed writers left in a folder one owns
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import re
import secrets
import shutil
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

_NEW_FILE_MODE = 0o666  # before the umask, as open() uses
_NEW_DIR_MODE = 0o777  # before the umask, as os.mkdir uses (tempfile.mkdtemp would give 0o700 whatever the umask)


class OutputPathError(ValueError):
    """An output folder or file that cannot be made or written, with the path and the reason in one line."""


def make_folder(path: str | os.PathLike, what: str, *, choose: str = "choose a new folder") -> Path:
    """Make `path` (and the folders above it) unless it exists; an OutputPathError names it and why not."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):  # `path`, or a folder above it, is a file
        raise OutputPathError(f"{path}: a file is in the way of this {what}; {choose}") from None
    except OSError as e:  # no permission, a read-only or full file system, a path the system will not make
        raise OutputPathError(f"{path}: cannot make this {what} ({e.strerror or e}); {choose}") from None
    return path


def check_writable(path: str | os.PathLike, what: str, *, choose: str = "choose another path") -> None:
    """Raise OutputPathError unless `path` (a file or a folder, new or to be replaced) can later be written: the
    nearest folder that exists above it takes a new entry, as the atomic writers' temporary one beside `path`. Nothing
    is left behind, so a long recording can check before it starts."""
    path = Path(path)  # named as given; searched from its absolute form
    full = path.absolute()
    above = next((a for a in full.parents if a.exists()), None)
    if above is None or not above.is_dir():
        raise OutputPathError(f"{path}: {above} is a file, so no {what} can be written there; {choose}")
    try:
        probe = above / f".{path.name}.{secrets.token_hex(6)}.probe"
        probe.mkdir(mode=_NEW_DIR_MODE)
        probe.rmdir()
    except OSError as e:
        raise OutputPathError(f"{path}: no {what} can be written in {above} ({e.strerror or e}); {choose}") from None


def check_writable_file(path: str | os.PathLike, *, choose: str = "choose another path") -> None:
    """`check_writable` for a file to be written at `path`, refusing a folder there (a name was left off)."""
    if Path(path).is_dir():
        raise OutputPathError(f"{path}: is a folder; give a file name")
    check_writable(path, "file", choose=choose)


def _temp_name(path: Path) -> Path:
    # Keep the suffix last: libraries that pick a format from the name (savefig, cv2.imwrite) see the target's.
    return path.with_name(f".{path.stem}.{secrets.token_hex(6)}.tmp{path.suffix}")


_TEMP_FILE = re.compile(r"\..+\.[0-9a-f]{12}\.tmp(\.[^.]+)?")  # `_temp_name`'s files


def remove_leftovers(folder: str | os.PathLike) -> list[Path]:
    """Delete the temporary files that writers into `folder` left when their process died between creating one and
    renaming it (`.<name>.<random>.tmp<suffix>`); returns them. For a caller that owns the folder (a run resuming its
    own): a writer still at work there would lose its temporary file."""
    found = [p for p in Path(folder).glob(".*.tmp*") if _TEMP_FILE.fullmatch(p.name) and p.is_file()]
    for p in found:
        p.unlink(missing_ok=True)
    return found


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # a platform that cannot open folders (Windows): the rename is as durable as it gets there
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems refuse fsync on folders; the data itself was synced
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _commit(tmp: Path, path: Path) -> None:
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _write(path: str | os.PathLike, writer: Callable[[IO[bytes]], Any]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_name(path)
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), _NEW_FILE_MODE)
    except OSError as e:  # named by the file asked for: the temporary name means nothing to whoever reads the error
        raise OSError(e.errno, e.strerror, str(path)) from None
    try:
        with os.fdopen(fd, "wb") as f:
            writer(f)
            f.flush()
            os.fsync(f.fileno())
        _commit(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


@contextlib.contextmanager
def replacing(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a unique temporary path beside `path`; on a clean exit it is fsynced and renamed over `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_name(path)
    try:
        yield tmp
        if not tmp.is_file():
            raise FileNotFoundError(f"nothing was written to {tmp} for {path}")
        _fsync_file(tmp)
        _commit(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def replacing_dir(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a new empty folder beside `path`; on a clean exit everything in it is fsynced and it takes `path`'s place.

    The folder gets the permissions of any new folder (0o777 less the umask), the files whatever their writer gives.
    An existing `path` is renamed aside, the new folder renamed in, and the old one deleted: a crash between the two
    renames leaves the old folder as `.<name>.<random>.old` beside it. On an error the new folder is removed and `path`
    is untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
    tmp.mkdir(mode=_NEW_DIR_MODE)
    try:
        yield tmp
        for p in sorted(tmp.rglob("*"), key=lambda p: len(p.parts), reverse=True):  # contents before their folders
            if p.is_dir():
                _fsync_dir(p)
            else:
                _fsync_file(p)
        _fsync_dir(tmp)
        old = path.with_name(f".{path.name}.{secrets.token_hex(6)}.old") if path.exists() else None
        if old is not None:
            path.rename(old)
        try:
            tmp.rename(path)
        except BaseException:
            if old is not None:
                old.rename(path)
            raise
        _fsync_dir(path.parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None and old.is_dir():
        shutil.rmtree(old)
    elif old is not None:
        old.unlink()


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    return _write(path, lambda f: f.write(data))


def write_text(path: str | os.PathLike, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, obj: Any, *, sort_keys: bool = True, indent: int = 2) -> Path:
    return write_text(path, json.dumps(obj, indent=indent, sort_keys=sort_keys, allow_nan=True) + "\n")


def write_npz(path: str | os.PathLike, arrays: Mapping[str, Any]) -> Path:
    import numpy as np  # only this writer needs numpy

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return write_bytes(path, buf.getvalue())


def write_csv(path: str | os.PathLike, fieldnames: Sequence[str], rows: Iterable[dict[str, Any]]) -> Path:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(fieldnames), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    return write_text(path, buf.getvalue())
