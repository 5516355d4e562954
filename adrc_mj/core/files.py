"""Files written whole or not at all: an output is written under a hidden name beside its destination and renamed
over it once complete, so a full disk, Ctrl-C or SIGTERM leaves the previous file (or none), never part of one."""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

__all__ = ["atomic_path", "check_writable"]


def check_writable(folder) -> Path:
    """``folder``, made if missing, if a file can be written into it; else OSError naming it (checked before a
    long run, not after it)."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OSError(f"{str(folder)!r} is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError as err:
        raise OSError(f"cannot write into {str(folder)!r}: {err.strerror or err}") from None
    return folder


@contextlib.contextmanager
def atomic_path(path, mode: int = 0o644):
    """A temporary path beside ``path`` to write the whole file to; on a clean exit it replaces ``path`` (with
    permissions ``mode``), on any exception it is removed. The destination must not be a folder or a device."""
    path = Path(path)
    if path.exists() and not path.is_file():  # a folder, or a device such as a link to /dev/full
        raise OSError(f"{str(path)!r} exists and is not a regular file")
    part = path.with_name(f".{path.name}.part{path.suffix}")  # same folder: the rename is atomic
    try:
        yield part
        os.chmod(part, mode)
        os.replace(part, path)
    finally:
        part.unlink(missing_ok=True)
