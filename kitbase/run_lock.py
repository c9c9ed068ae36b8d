"""One writer per output: an exclusive ``flock`` on a lock file that records the holder's pid
and start time. A second run is refused naming them; a dead holder's lock is taken over
(the kernel drops its ``flock``, which a recycled pid cannot fool).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import time
from collections.abc import Iterator
from pathlib import Path

from kitbase.errors import KittiFormatError

LOCK_SUFFIX = ".lock"


class OutputLockedError(KittiFormatError):
    """Another live run holds the output's lock."""


def lock_path_for(out: str | Path) -> Path:
    """The lock file of an output file: ``<out>.lock`` beside it (matches no ``*.h5`` glob)."""
    out = Path(out)
    return out.with_name(out.name + LOCK_SUFFIX)


def _holder(fd: int) -> str:
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(float(info["since"])))
        return f"pid {int(info['pid'])}, since {since}"
    except (ValueError, KeyError, TypeError, UnicodeDecodeError):
        return "pid unknown, since unknown"


@contextlib.contextmanager
def run_lock(path: str | Path, out: str | Path) -> Iterator[Path]:
    """Hold the lock file ``path`` (in an existing folder) for writing ``out``; OutputLockedError if held."""
    path = Path(path)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise OutputLockedError(out, f"another run ({holder}) is writing {out}; wait for it to finish") from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the holder released and removed it between our open and flock: retry
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps({"pid": os.getpid(), "since": time.time()}).encode(), 0)
        yield path
    finally:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        os.close(fd)
