"""Worker processes that die with their parent, however the parent died.

A worker pool's processes (joblib/loky, a DataLoader's, the processes ``torchrun``
starts) outlive a parent killed with SIGKILL, by the OOM killer or a closed terminal:
nothing tells them, and loky's workers wait for work that never comes, each holding its
memory, with loky's resource tracker beside them. :func:`die_with_parent`, run first in
each worker, closes that gap with what the platform gives:

- Linux: ``prctl(PR_SET_PDEATHSIG, sig)``; the kernel sends ``sig`` the moment the parent
  (strictly, the parent's thread that started the worker) ends;
- elsewhere, or where the call fails: a daemon thread that polls ``os.getppid()`` every
  :data:`POLL_SECONDS` and ends the process when the parent changed.

Either way a parent that died before the call is caught by comparing ``os.getppid()``
with the pid the parent passed. Once the workers are gone, loky's and Python's resource
trackers read end-of-file on their pipe and exit by themselves (measured in
``bench/results/reliability.md``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
POLL_SECONDS = 0.5  # the fallback watcher's period: how late it notices


def _set_pdeathsig(sig: int) -> bool:
    """``prctl(PR_SET_PDEATHSIG, sig)``; False where the platform has no such call."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _end(sig: int) -> None:
    if sig == signal.SIGKILL:
        os._exit(128 + sig)  # what SIGKILL would give, without signalling ourselves from a thread
    os.kill(os.getpid(), sig)


def _watch(parent: int, sig: int) -> None:
    while os.getppid() == parent:
        time.sleep(POLL_SECONDS)
    _end(sig)


def die_with_parent(parent: int, sig: int = signal.SIGKILL) -> str:
    """End this process with ``sig`` when process ``parent`` (its parent) ends.

    Args:
        parent: the pid of the process that started this one, as *it* saw itself
            (``os.getpid()`` there, passed along); if this process's parent is already
            another one, the parent is gone and this process ends now.
        sig: the signal to end with: SIGKILL for pool workers (nothing of theirs needs
            finishing), SIGTERM for a process that checkpoints on it.

    Returns:
        ``"prctl"`` or ``"watcher"``: how the parent's death will be noticed.

    Raises:
        ValueError: ``parent`` is not a positive pid.
    """
    if int(parent) <= 0:
        raise ValueError(f"parent: expected the parent's pid (a positive integer), got {parent!r}")
    how = "prctl" if _set_pdeathsig(sig) else "watcher"
    if os.getppid() != parent:  # died before the signal was armed
        _end(sig)
    if how == "watcher":
        threading.Thread(target=_watch, args=(parent, sig), name="die-with-parent", daemon=True).start()
    return how


@dataclass(frozen=True)
class WorkerStart:
    """A pool's worker start function (``DataLoader(worker_init_fn=...)``) that first binds the
    worker's life to its parent's (:func:`die_with_parent`), then calls ``then`` (if any) with
    the arguments the pool gives. Picklable, for pools that spawn their workers.

    Attributes:
        parent: the pid of the process that starts the workers (``os.getpid()`` there).
        then: the pool's own start function, or None.
        sig: the signal a worker ends with.
    """

    parent: int
    then: Callable | None = None
    sig: int = signal.SIGKILL

    def __call__(self, *args) -> None:
        die_with_parent(self.parent, self.sig)
        if self.then is not None:
            self.then(*args)
