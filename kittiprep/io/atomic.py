"""Atomic file writes under per-process temporary names, and the clean-up of dead runs' temporaries.

A file is written as ``.<name>.<pid>.tmp`` beside its final path and renamed over it, so
a file with the final name is always complete. The name carries the writer's process id,
so two runs never share a temporary, and it starts with a dot and ends in ``.tmp``, so no
``*.png``, ``*.npz`` or ``*.h5`` glob matches it. :func:`remove_dead_temporaries` removes
only the temporaries of processes that are gone: a live run's files are left alone.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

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


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename.

    Raises:
        OSError: the write failed (e.g. a full disk); the temporary file is removed and
            ``path`` is untouched.
    """
    path = Path(path)
    tmp = temporary_path(path)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def remove_dead_temporaries(folder: str | Path) -> list[Path]:
    """Delete the temporaries in ``folder`` left by processes that no longer exist.

    Returns:
        The paths removed.
    """
    removed = []
    for tmp in Path(folder).glob(f".*{TMP_SUFFIX}"):
        match = _TMP_NAME.match(tmp.name)
        if match and not pid_alive(int(match["pid"])):
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed
