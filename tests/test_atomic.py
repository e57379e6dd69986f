"""The project's one atomic writer (robosapien_io.atomic), reached from imitq as imitq.atomic."""

from __future__ import annotations

import json
import os
import stat
import threading
from pathlib import Path

import pytest

from imitq import atomic as imitq_atomic
from robosapien_io import atomic


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.mark.skipif(os.name != "posix", reason="POSIX permissions")
@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_new_files_get_the_umask_permissions(tmp_path, umask):
    old = os.umask(umask)
    try:
        a = atomic.write_text(tmp_path / "a.txt", "x")
        b = atomic.write_json(tmp_path / "sub" / "b.json", {"k": 1})
        with atomic.replacing(tmp_path / "c.bin") as tmp:
            tmp.write_bytes(b"c")
        ref = tmp_path / "ref.txt"
        ref.write_text("plain open()")
    finally:
        os.umask(old)
    assert _mode(a) == _mode(b) == _mode(tmp_path / "c.bin") == _mode(ref) == 0o666 & ~umask


def test_file_and_folder_are_fsynced(tmp_path, monkeypatch):
    events = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append("fsync folder" if stat.S_ISDIR(os.fstat(fd).st_mode) else "fsync file")
        return real_fsync(fd)

    def replace(src, dst):
        events.append("rename")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    # The file's data before its new name, and the folder after the rename: a folder synced before it would not hold
    # the new name after a power cut.
    atomic.write_bytes(tmp_path / "f.bin", b"1")
    assert events == ["fsync file", "rename", "fsync folder"]
    events.clear()
    with atomic.replacing(tmp_path / "g.png") as tmp:
        tmp.write_bytes(b"2")
    assert events == ["fsync file", "rename", "fsync folder"]


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path):
    target = tmp_path / "metrics.csv"
    atomic.write_text(target, "old\n")

    class Boom(Exception):
        pass

    def rows():
        yield {"a": 1}
        raise Boom

    with pytest.raises(Boom):
        atomic.write_csv(target, ["a"], rows())
    with pytest.raises(Boom), atomic.replacing(target) as tmp:
        tmp.write_text("half")
        raise Boom
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.csv"]


def test_concurrent_writers_use_distinct_temp_files(tmp_path):
    target = tmp_path / "summary.json"
    seen: list[str] = []
    errors: list[BaseException] = []

    def writer(k):
        try:
            with atomic.replacing(target) as tmp:
                seen.append(tmp.name)
                tmp.write_text(json.dumps({"writer": k}))
        except BaseException as e:  # reported below
            errors.append(e)

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(set(seen)) == 8
    assert json.loads(target.read_text())["writer"] in range(8)
    assert all(n.endswith(".tmp.json") for n in seen)  # the target's suffix stays last, for format detection


def test_imitq_atomic_is_the_shared_writer():
    assert imitq_atomic.write_json is atomic.write_json and imitq_atomic.write_npz is atomic.write_npz


@pytest.mark.skipif(os.name != "posix", reason="POSIX permissions")
def test_a_replaced_folder_gets_the_umask_and_replaces_the_old_one_whole(tmp_path, monkeypatch):
    target = tmp_path / "dataset"
    target.mkdir()
    (target / "old.txt").write_text("old")
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(stat.S_ISDIR(os.fstat(fd).st_mode)), real(fd))[1])
    old = os.umask(0o027)
    try:
        with atomic.replacing_dir(target) as tmp:
            (tmp / "sub").mkdir()
            (tmp / "sub" / "new.txt").write_text("new")
    finally:
        os.umask(old)
    assert _mode(target) == 0o750
    assert sorted(p.name for p in target.rglob("*")) == ["new.txt", "sub"]
    assert synced[0] is False and synced.count(False) == 1 and synced[-1] is True  # the file, then its folders
    assert [p.name for p in tmp_path.iterdir()] == ["dataset"]


def test_a_failed_folder_write_keeps_the_old_folder(tmp_path):
    target = tmp_path / "dataset"
    target.mkdir()
    (target / "old.txt").write_text("old")
    with pytest.raises(RuntimeError), atomic.replacing_dir(target) as tmp:
        (tmp / "half.txt").write_text("half")
        raise RuntimeError("the writer failed")
    assert (target / "old.txt").read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["dataset"]


def test_an_output_folder_that_cannot_be_made_is_named_with_its_reason(tmp_path):
    from robosapien_io.atomic import OutputPathError, check_writable, make_folder

    assert make_folder(tmp_path / "a" / "b", "run folder").is_dir()
    (tmp_path / "f").write_text("mine")
    with pytest.raises(OutputPathError, match="a file is in the way of this run folder"):
        make_folder(tmp_path / "f" / "run", "run folder")
    with pytest.raises(OutputPathError, match="is a file, so no dataset can be written there"):
        check_writable(tmp_path / "f" / "deeper" / "data", "dataset")
    check_writable(tmp_path / "new" / "data", "dataset")  # the nearest existing folder takes entries
    check_writable(tmp_path / "f", "file")  # an existing file is replaced through a temporary one beside it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "f"]  # the check left nothing behind
    if not os.path.isdir("/proc/self"):
        pytest.skip("no procfs: nothing here refuses a new folder even to root")
    # procfs refuses every new entry, even to root (which ignores a folder's permission bits).
    with pytest.raises(OutputPathError, match=r"/proc/run: cannot make this run folder \("):
        make_folder("/proc/run", "run folder")
    with pytest.raises(OutputPathError, match=r"no dataset can be written in /proc \("):
        check_writable("/proc/data", "dataset")


def test_a_refused_write_names_the_file_asked_for_not_its_temporary_name(tmp_path, monkeypatch):
    """A read-only or full file system refuses the temporary file: the message (`imitq: error: FILE: ...`) names the
    file the user knows."""
    import errno

    def read_only(name, *args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system", str(name))

    monkeypatch.setattr(atomic.os, "open", read_only)
    with pytest.raises(OSError) as refused:
        atomic.write_text(tmp_path / "config.json", "{}")
    assert refused.value.filename == str(tmp_path / "config.json") and refused.value.errno == errno.EROFS
