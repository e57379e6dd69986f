"""Atomic file writes for imitq's results: the project's one writer, `robosapien_io.atomic` (umask honoured, file and
folder fsynced, unique temporary names). Kept under this name so imitq's modules write through `imitq.atomic`."""

from robosapien_io.atomic import (
    OutputPathError,
    check_writable,
    make_folder,
    remove_leftovers,
    replacing,
    replacing_dir,
    write_bytes,
    write_csv,
    write_json,
    write_npz,
    write_text,
)

__all__ = ["OutputPathError", "check_writable", "make_folder", "remove_leftovers", "replacing", "replacing_dir", "write_bytes",
           "write_csv", "write_json", "write_npz", "write_text"]
