"""Atomic file writes under per-process temporary names, and the clean-up of dead runs' temporaries.

A file is written as ``.<name>.<pid>.tmp`` beside its path and renamed over it: a file with
the final name is complete, two runs never share a temporary, and no ``*.png``/``*.h5`` glob
matches one. ``durable`` adds an ``fsync`` of the file and its folder (checkpoints).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import IO

TMP_SUFFIX = ".tmp"
_TMP_NAME = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.tmp$")


def temporary_path(path: str | Path, pid: int | None = None) -> Path:
    """``<folder>/.<name>.<pid>.tmp``: where ``path`` is written before its rename."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid() if pid is None else pid}{TMP_SUFFIX}")


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this machine (a zombie counts as gone)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    try:  # a killed child not yet reaped by its parent
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[-1].split()[0] != b"Z"
    except OSError:
        return True


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_path(path: str | Path, durable: bool = False) -> Iterator[Path]:
    """``with atomic_path(p) as tmp:`` write a file or folder at ``tmp``, renamed to ``p`` on success
    (a folder ``p`` must be absent or empty), removed on any exception (``p`` untouched)."""
    path = Path(path)
    tmp = temporary_path(path)
    _remove(tmp)  # this process's own leftover (a recycled pid)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        _remove(tmp)
        raise
    if durable:  # the rename itself, on disk
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "wb", durable: bool = False, **open_args) -> Iterator[IO]:
    """``with atomic_write(p, "w", encoding="utf-8") as fh:`` a file that becomes ``p`` (:func:`atomic_path`)."""
    with atomic_path(path, durable) as tmp, open(tmp, mode, **open_args) as fh:
        yield fh
        if durable:
            fh.flush()
            os.fsync(fh.fileno())


def write_bytes_atomic(path: str | Path, data: bytes, durable: bool = False) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename (on OSError ``path`` is untouched)."""
    with atomic_write(path, "wb", durable) as fh:
        fh.write(data)


def write_text_atomic(path: str | Path, text: str, durable: bool = False) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file and a rename."""
    write_bytes_atomic(path, text.encode("utf-8"), durable)


def remove_dead_temporaries(folder: str | Path) -> list[Path]:
    """Delete (and return) the temporaries in ``folder`` of processes that no longer exist."""
    removed = []
    for tmp in Path(folder).glob(f".*{TMP_SUFFIX}"):
        match = _TMP_NAME.match(tmp.name)
        if match and not pid_alive(int(match["pid"])):
            _remove(tmp)
            removed.append(tmp)
    return removed
